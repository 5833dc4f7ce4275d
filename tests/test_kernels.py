"""The fused numba kernels (febkit.mechanics.kernels) against the numpy reference in
febkit.mechanics.domains: same fe, Ke, σ, J, J̄, p̄ to round-off, for every supported material,
element type and formulation. Skipped when numba is not installed."""
import numpy as np
import pytest

from febkit.mechanics import kernels
from febkit.mechanics.domains import NegativeJacobian, make_domain
from febkit.mechanics.elements import ELEMENTS
from febkit.mechanics.materials import create_material

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba kernels unavailable")

SOLIDS = ["hex8", "tet4", "penta6", "tet10", "hex20"]
MATS = {
    "nh": ("neo-Hookean", {"E": 10.0, "v": 0.3}),
    "iso": ("isotropic elastic", {"E": 10.0, "v": 0.3}),
    "cmr": ("coupled Mooney-Rivlin", {"c1": 1.0, "c2": 0.3, "k": 20.0}),
    "mr": ("Mooney-Rivlin", {"c1": 1.0, "c2": 0.3, "k": 50.0}),
    "mr0": ("Mooney-Rivlin", {"c1": 1.0, "c2": 0.0, "k": 50.0, "pressure_model": 1}),
    "mr2": ("Mooney-Rivlin", {"c1": 1.0, "c2": 0.2, "k": 50.0, "pressure_model": 2}),
    "og": ("Ogden", {"c1": 6.3, "m1": 1.3, "c2": 0.012, "m2": 5.0, "c3": 0.1, "m3": 2.0,
                     "k": 60.0}),
    "og1": ("Ogden", {"c1": 1.0, "m1": -2.0, "k": 30.0, "pressure_model": 1}),
    "ogu": ("Ogden unconstrained", {"cp": 20.0, "c1": 1.5, "m1": 2.5, "c2": 0.3, "m2": -1.5}),
    "ti": ("trans iso Mooney-Rivlin", {"c1": 1.0, "c2": 0.2, "c3": 0.05, "c4": 30.0, "c5": 20.0,
                                       "lam_max": 1.05, "k": 40.0}),
}


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


def _pair(name, spec, three, rng, ne=7, a0=None):
    et = ELEMENTS[name]
    X = et.nodes[None].repeat(ne, axis=0) + 0.08 * rng.standard_normal((ne, et.nn, 3))
    m = create_material(spec[0], spec[1], "test")
    kw = {"three_field": three, "a0": a0}
    fast = make_domain(m, name, X, **kw)
    ref = make_domain(m, name, X, **kw)
    ref.use_kernels = False
    return fast, ref, X


@pytest.mark.parametrize("name", SOLIDS)
@pytest.mark.parametrize("key", list(MATS))
@pytest.mark.parametrize("three", [False, True])
def test_kernel_matches_reference(name, key, three):
    spec = MATS[key]
    uncoupled = create_material(spec[0], spec[1], "t").uncoupled
    if three and (not uncoupled or name not in ("hex8", "tet4", "penta6")):
        pytest.skip("three-field needs an uncoupled material on a linear element")
    rng = np.random.default_rng(3)
    a0 = rng.standard_normal((7, 3)) if key == "ti" else None
    fast, ref, X = _pair(name, spec, three, rng, a0=a0)
    assert fast._kernel_spec() is not None
    # large stretches so that fibres are on both branches of the TIMR law
    for amp in (0.02, 0.15):
        x = X @ (np.eye(3) + amp * rng.standard_normal((3, 3))).T + 0.01 * rng.standard_normal(X.shape)
        if three:
            fast.lam[:] = ref.lam[:] = rng.uniform(-0.5, 0.5, fast.ne)
        for stiffness in (True, False):
            a, b = fast.evaluate(x, stiffness), ref.evaluate(x, stiffness)
            assert _rel(a.fe, b.fe) < 1e-12
            assert _rel(a.sigma, b.sigma) < 1e-12
            assert _rel(a.J, b.J) < 1e-13
            if stiffness:
                assert _rel(a.Ke, b.Ke) < 1e-12
                assert np.abs(a.Ke - np.swapaxes(a.Ke, 1, 2)).max() <= 1e-13 * np.abs(a.Ke).max()
            if three:
                assert _rel(a.Jbar, b.Jbar) < 1e-13
                assert _rel(a.p, b.p) < 1e-11
                assert _rel(fast.p, ref.p) < 1e-11


def test_global_fibre_and_negative_jacobian():
    rng = np.random.default_rng(5)
    fast, ref, X = _pair("hex8", MATS["ti"], True, rng)      # no a0: the material's fiber
    x = X * np.array([1.2, 0.95, 0.9])
    a, b = fast.evaluate(x), ref.evaluate(x)
    assert _rel(a.Ke, b.Ke) < 1e-12 and _rel(a.fe, b.fe) < 1e-12
    x = X.copy()
    x[2] *= np.array([-1.0, 1.0, 1.0])                        # mirror element 2: inverted
    with pytest.raises(NegativeJacobian) as exc:
        fast.evaluate(x)
    assert list(exc.value.elements) == [2]


def test_unsupported_material_uses_reference():
    """Kernels are chosen by exact class: a user's subclass (its own stress) falls back to
    the numpy path."""
    from febkit.mechanics.materials.neo_hookean import NeoHookean

    class Custom(NeoHookean):
        TYPE = "custom neo-Hookean (test)"

    m = create_material("neo-Hookean", {"E": 10.0, "v": 0.3}, "t")
    m.__class__ = Custom
    X = ELEMENTS["hex8"].nodes[None] * 1.0
    dom = make_domain(m, "hex8", X)
    assert kernels.material_spec(m) is None and dom._kernel_spec() is None
    assert np.isfinite(dom.evaluate(X * 1.1).Ke).all()


@pytest.mark.parametrize("mat", ["og", "mr"])
def test_nan_input_gives_nan_not_an_exception(mat):
    """A NaN position must come out as a flagged element (no fast-math in the kernels)."""
    rng = np.random.default_rng(7)
    fast, _, X = _pair("hex8", MATS[mat], True, rng)
    x = X.copy()
    x[0, 0, 0] = np.nan
    with pytest.raises(NegativeJacobian):            # J is NaN for element 0: flagged
        fast.evaluate(x)


def test_parameters_are_read_at_each_call():
    rng = np.random.default_rng(2)
    fast, ref, X = _pair("hex8", MATS["mr"], None, rng)     # the two share one material
    x = X @ np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).T   # shear
    before = fast.evaluate(x)
    fast.material.c1 = 2.5
    a, b = fast.evaluate(x), ref.evaluate(x)
    assert _rel(a.fe, b.fe) < 1e-12 and _rel(a.Ke, b.Ke) < 1e-12
    assert _rel(before.fe, a.fe) > 1e-3


@pytest.mark.parametrize("name,key,three", [("hex8", "mr", True), ("hex8", "ti", False),
                                            ("tet10", "og", False), ("penta6", "nh", False)])
def test_kernel_batches_are_independent_lanes(name, key, three):
    """The kernel evaluates 64 elements side by side (``_kernels_numba._BATCH``): each
    element's fe, Ke, σ must not depend on its batch or lane — the results for the elements
    of a block (two full batches and a partial one) in permuted order are the permuted
    results, bit for bit."""
    from febkit.mechanics import _kernels_numba as nb
    rng = np.random.default_rng(5)
    ne = 2 * nb._BATCH + 21
    et = ELEMENTS[name]
    X = et.nodes[None].repeat(ne, axis=0) + 0.03 * rng.standard_normal((ne, et.nn, 3))
    a0 = rng.standard_normal((ne, 3)) if key == "ti" else None
    d = make_domain(create_material(*MATS[key], "test"), name, X, three_field=three, a0=a0)
    x = X @ (np.eye(3) + 0.05 * rng.standard_normal((3, 3))).T + 0.01 * rng.standard_normal(X.shape)
    code, params = d._kernel_spec()
    fib = np.zeros((1, 1, 3)) if d.a0 is None else d.a0
    lam = d.lam if three else d.V

    def run(idx):
        f = fib if fib.shape[0] == 1 else fib[idx]
        return kernels.evaluate_block(code, params, et.dN, et.weights, d.J0inv[idx],
                                      d.detJ0[idx], d.V[idx], x[idx], f, lam[idx], three, True)

    perm = rng.permutation(ne)
    r, rp = run(np.arange(ne)), run(perm)
    for a, b in zip(rp[:4], r[:4]):                    # fe, Ke, σ, J
        assert np.array_equal(a, b[perm])


@pytest.mark.parametrize("name,three", [("hex8", True), ("penta6", True), ("tet4", False),
                                        ("hex8", False)])
def test_mooney_rivlin_lanes_are_the_scalar_point_bit_for_bit(name, three):
    """Mooney-Rivlin is evaluated for a whole batch side by side
    (``_kernels_numba.mooney_rivlin_lanes``), every other material point by point. With no
    fibre stress (c3 = c5 = 0) the trans iso Mooney-Rivlin point adds exact zeros to the
    Mooney-Rivlin point, so the two paths must give the same fe, Ke, σ bit for bit (the
    lanes' operations are the scalar point's, in its order)."""
    rng = np.random.default_rng(11)
    ne = 90                                            # a full batch and a partial one
    et = ELEMENTS[name]
    X = et.nodes[None].repeat(ne, axis=0) + 0.05 * rng.standard_normal((ne, et.nn, 3))
    mr = create_material("Mooney-Rivlin", {"c1": 1.0, "c2": 0.3, "k": 50.0}, "mr")
    ti = create_material("trans iso Mooney-Rivlin",
                         {"c1": 1.0, "c2": 0.3, "c3": 0.0, "c4": 30.0, "c5": 0.0,
                          "lam_max": 1.05, "k": 50.0}, "ti")
    d_mr = make_domain(mr, name, X, three_field=three)
    d_ti = make_domain(ti, name, X, three_field=three, a0=rng.standard_normal((ne, 3)))
    assert d_mr._kernel_spec()[0] == 3 and d_ti._kernel_spec()[0] == 4
    for amp in (0.03, 0.3):
        x = X @ (np.eye(3) + amp * rng.standard_normal((3, 3))).T
        a, b = d_mr.evaluate(x, True), d_ti.evaluate(x, True)
        for f in ("fe", "Ke", "sigma"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
