"""Contact interfaces: stiffness vs finite differences, force balance, patch tests,
augmentation and auto-penalty."""
import numpy as np
import pytest

from contact_helpers import assemble, make_setup, two_blocks
from febkit.febio.errors import UnsupportedFeature
from febkit.mechanics.contact import CONTACTS, make_contact
from febkit.mechanics.contact.penalty import auto_penalty_facets, modulus_along
from febkit.mechanics.materials import create_material

CASES = [
    ("sliding-facet-on-facet", {"penalty": 10.0}),
    ("sliding-node-on-facet", {"penalty": 10.0, "tolerance": 0.1}),
    ("sliding-elastic", {"penalty": 10.0, "knmult": 1}),   # the exact tangent (FEBio: 0)
    ("tied-node-on-facet", {"penalty": 10.0}),
    ("tied-elastic", {"penalty": 10.0}),
]


def build(ctype, params, pen=0.02, shift=(0.13, 0.07), tri=False, **kw):
    X, blocks, prim, sec = two_blocks(pen=pen, shift=shift, tri_secondary=tri, **kw)
    comp, model, prob = make_setup(X, blocks, prim, sec, ctype, params)
    ci = make_contact(comp, model, prob)
    ci.begin_increment(X, 1.0)
    if ctype.startswith("tied"):
        ci.update(X, 0)     # tie in the reference configuration; tests then move the nodes
    return ci, X


def fd_stiffness(ci, x, h=1e-7):
    # node-on-facet: the exact closest point (FEBio's lagged re-projection holds ρ while a
    # node moves less than ~1e-5 relative to its facet, so differences of 1e-7 see no change)
    ci.lagged_projection = False
    ci.update(x, 0)
    f, K = assemble(ci, x)
    dofs = np.unique(np.concatenate([b[b >= 0] for b in ci.dof_blocks()]))
    Kfd = np.zeros_like(K)
    for d in dofs:
        cols = []
        for s in (h, -h):
            xp = x.copy().ravel()
            xp[d] += s
            ci.update(xp.reshape(-1, 3), 0)
            cols.append(assemble(ci, xp.reshape(-1, 3), False)[0])
        Kfd[:, d] = (cols[0] - cols[1]) / (2 * h)
    ci.update(x, 0)
    return f, K, Kfd


@pytest.mark.parametrize("ctype,params", CASES)
@pytest.mark.parametrize("variant", ["quad", "tri", "two_pass"])
def test_stiffness_matches_finite_differences(ctype, params, variant):
    if variant == "two_pass":
        if ctype == "tied-node-on-facet":
            pytest.skip("no two_pass parameter")
        params = dict(params, two_pass=1)
    ci, X = build(ctype, params, tri=variant == "tri")
    x = X + 0.01 * np.random.default_rng(0).standard_normal(X.shape)
    f, K, Kfd = fd_stiffness(ci, x)
    assert ci.output()["active"] > 0
    assert np.abs(f).max() > 0
    assert np.abs(K - Kfd).max() <= 1e-7 * np.abs(Kfd).max()
    # deformable–deformable: the contact forces are self-equilibrated
    assert np.abs(f.reshape(-1, 3).sum(0)).max() <= 1e-12 * np.abs(f).max() * len(f)
    if ci.symmetric:
        assert np.abs(K - K.T).max() <= 1e-12 * np.abs(K).max()


@pytest.mark.parametrize("ctype", ["sliding-facet-on-facet", "sliding-node-on-facet",
                                   "sliding-elastic"])
def test_frictionless_point_forces_are_normal(ctype):
    params = dict(CASES[[c for c, _ in CASES].index(ctype)][1])
    ci, X = build(ctype, params)
    rng = np.random.default_rng(2)
    x = X + 0.01 * rng.standard_normal(X.shape)
    ci.update(x, 0)
    (fe, _), = ci.evaluate(x, False)
    p = ci.passes[0]
    act = p.tn > 0
    assert act.any()
    kp = p.Np.shape[1]
    fp = fe[act].reshape(act.sum(), kp + 4, 3)[:, :kp].sum(1)      # total on the primary point
    fs = fe[act].reshape(act.sum(), kp + 4, 3)[:, kp:].sum(1)
    assert np.allclose(fp + fs, 0, atol=1e-14)                       # each point balances
    if ctype == "sliding-elastic":
        from febkit.mechanics.contact.kernels import primary_point
        _, _, n = primary_point(x[p.pnodes_x[act]], p.Np[act], p.dNp[act])
    else:
        from febkit.mechanics.contact.kernels import gap_closest
        f = p.facet[act]
        _, n = gap_closest(p.points(x)[act], x[p.M.conn4[f]], p.rs[act], p.M.is_tri[f])
    n = n / np.linalg.norm(n, axis=1)[:, None]
    assert np.abs(np.cross(fp, n)).max() <= 1e-12 * np.abs(fp).max()


@pytest.mark.parametrize("ctype,params", CASES[:3])
@pytest.mark.parametrize("tri", [False, True])
def test_patch_test_uniform_pressure(ctype, params, tri):
    """Non-matching flat blocks, uniform interpenetration δ: pressure ε δ everywhere, total
    force ε δ A on the primary surface (frictionless, no auto-penalty)."""
    delta, eps = 0.01, params["penalty"]
    ci, X = build(ctype, params, pen=delta, shift=(0.0, 0.0), tri=tri, n_low=(3, 3, 1),
                  n_up=(4, 2, 1), up_size=(0.8, 0.8, 0.5))
    ci.update(X, 0)
    out = ci.output()
    p = ci.passes[0]
    assert np.all(p.facet >= 0)
    assert np.allclose(p.gap, delta, rtol=1e-12)
    assert np.allclose(p.tn, eps * delta, rtol=1e-12)
    assert np.allclose(out["pressure"], eps * delta, rtol=1e-12)
    A = 0.8 * 0.8
    assert np.allclose(out["force"], [0, 0, eps * delta * A], rtol=1e-12, atol=1e-14)


def test_augmented_lagrangian_facet_on_facet():
    ci, X = build("sliding-facet-on-facet", {"penalty": 10.0, "laugon": "AUGLAG",
                                             "tolerance": 0.01, "maxaug": 5},
                  pen=0.01, shift=(0, 0), n_low=(3, 3, 1), n_up=(4, 2, 1), up_size=(0.8, 0.8, 0.5))
    ci.update(X, 0)
    ci.evaluate(X, False)
    assert ci.augment(X, 0) is False                # λ = 0 → ⟨λ + εg⟩ = 0.1: not converged
    assert np.allclose(ci.passes[0].lam, 0.1)
    ci.update(X, 1)
    ci.evaluate(X, False)
    assert np.allclose(ci.passes[0].tn, 0.2)
    assert ci.augment(X, 1) is False                 # lnorm = 0.5
    assert ci.augment(X, 5) is True                  # maxaug reached
    pen = make_contact(*make_setup(*_blocks(), "sliding-facet-on-facet", {"penalty": 1.0}))
    assert pen.augment(X, 0) is True                 # penalty method: nothing to do


def _blocks():
    X, blocks, prim, sec = two_blocks()
    return X, blocks, prim, sec


def test_sliding_elastic_always_updates_and_releases():
    ci, X = build("sliding-elastic", {"penalty": 10.0, "laugon": 1, "tolerance": 0.1},
                  pen=0.01, shift=(0, 0), n_low=(3, 3, 1), n_up=(4, 2, 1), up_size=(0.8, 0.8, 0.5))
    ci.update(X, 0)
    ci.evaluate(X, False)
    assert ci.augment(X, 0) is False
    assert np.allclose(ci.passes[0].lam, 0.1)
    ci.evaluate(X, False)
    conv = ci.augment(X, 1)           # Σλ² 0.01·m → 0.04·m: lnorm = 0.75
    assert conv is False and np.allclose(ci.passes[0].lam, 0.2)
    # separate the blocks: the multipliers are released in update (no tension)
    x = X.copy()
    x[ci.primary.nodes, 2] += 0.5
    ci.update(x, 2)
    assert np.all(ci.passes[0].lam == 0)


def test_seg_up_keeps_pairing_after_n_iterations():
    ci, X = build("sliding-facet-on-facet", {"penalty": 10.0, "seg_up": 1})
    ci.update(X, 0)
    f0 = ci.passes[0].facet.copy()
    x = X.copy()
    x[ci.primary.nodes, 0] += 0.3             # slide: a new search would change facets
    ci.update(x, 1)
    f1 = ci.passes[0].facet
    assert np.all((f1 == f0) | (f1 == -1))
    ci.update(x, 0)
    assert np.any(ci.passes[0].facet != f0)


def test_dof_blocks_stable_and_changed_flag():
    ci, X = build("sliding-facet-on-facet", {"penalty": 10.0})
    assert ci.update(X, 0) is True                   # first pairing
    assert ci.update(X, 1) is False
    b0 = [b.copy() for b in ci.dof_blocks()]
    x = X.copy()
    x[ci.primary.nodes, 2] += 0.3                    # open the gap: points keep their blocks
    assert ci.update(x, 2) is False
    assert all(np.array_equal(a, b) for a, b in zip(b0, ci.dof_blocks()))
    assert ci.dof_blocks()[0].shape[1] == 24


def test_modulus_along_isotropic_is_E_in_every_direction():
    rng = np.random.default_rng(0)
    n = rng.standard_normal((20, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    for mat in (create_material("neo-Hookean", {"E": 3.0, "v": 0.3}),
                create_material("Mooney-Rivlin", {"c1": 1.0, "c2": 0.2, "k": 50.0})):
        c = np.broadcast_to(mat.tangent(np.eye(3)[None]), (20, 6, 6))
        En = modulus_along(c, n)
        assert np.allclose(En, En[0])
    c = create_material("neo-Hookean", {"E": 3.0, "v": 0.3}).tangent(np.eye(3)[None])
    assert np.allclose(modulus_along(np.broadcast_to(c, (20, 6, 6)), n), 3.0)


def test_auto_penalty_facet_values():
    """ε = E_n A / V: unit-ish hex elements, primary on E = 2, secondary on E = 1."""
    X, blocks, prim, sec = two_blocks(pen=0.0, shift=(0, 0))
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-facet-on-facet",
                                   {"penalty": 1.0, "auto_penalty": 1})
    ci = make_contact(comp, model, prob)
    ep = auto_penalty_facets(ci.primary, prob)
    es = auto_penalty_facets(ci.secondary, prob)
    # upper: 2×2×2 elements of 0.5×0.5×0.25 → A/V = 4; lower 3×3×2 of (1/3)²×0.25 → A/V = 4
    assert np.allclose(ep, 2.0 * 4.0) and np.allclose(es, 1.0 * 4.0)
    assert np.allclose(ci.passes[0].eps, 8.0)


def test_rigid_parent_auto_penalty():
    X, blocks, prim, sec = two_blocks(pen=0.0, shift=(0, 0))
    mats = {"low": ("rigid body", {"E": 5.0, "v": 0.5, "density": 1.0}),
            "up": ("neo-Hookean", {"E": 2.0, "v": 0.3})}
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-elastic",
                                   {"penalty": 1.0, "auto_penalty": 1, "two_pass": 1}, mats)
    ci = make_contact(comp, model, prob)
    assert np.allclose(ci.passes[1].eps, 5.0 / (1 - 0.25) * 4.0)


def test_unsupported_options():
    X, blocks, prim, sec = two_blocks()
    for ctype, extra in (("sliding-elastic", {"smooth_aug": 1}),
                         ("rigid_wall", {})):
        comp, model, prob = make_setup(X, blocks, prim, sec, ctype, extra)
        with pytest.raises(UnsupportedFeature):
            make_contact(comp, model, prob)
    # Coulomb friction is supported (tests/test_contact_friction.py); F2F ignores friction
    # (FEBio forces it to 0)
    for ctype, extra in (("sliding-node-on-facet", {"penalty": 1.0, "fric_coeff": 0.2,
                                                    "fric_penalty": 10.0}),
                         ("sliding-elastic", {"fric_coeff": 0.5})):
        comp, model, prob = make_setup(X, blocks, prim, sec, ctype, extra)
        make_contact(comp, model, prob)
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-facet-on-facet",
                                   {"fric_coeff": 0.3})
    make_contact(comp, model, prob)
    assert set(CONTACTS) == {"sliding-node-on-facet", "sliding-facet-on-facet", "sliding-elastic",
                             "tied-node-on-facet", "tied-elastic"}


def test_penalty_load_curve():
    from febkit.model.params import Value
    ci, X = build("sliding-node-on-facet", {"penalty": Value(4.0, lc=1), "tolerance": 0.1})
    ci.begin_increment(X, 0.5)
    assert ci.penalty_scale == 2.0
