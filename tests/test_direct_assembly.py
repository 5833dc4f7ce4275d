"""Assembly into the symmetric solver's upper-triangle storage (febkit.solver.assembly.UpperLayout):
from element matrices through the position map, and straight from the compiled kernel
(UpperTarget) — the same matrix, bit for bit, as assembling the full matrix and taking its
upper triangle, which is what the solver factored before."""
from __future__ import annotations

import numpy as np
import pytest

import febkit
from contact_helpers import hex_block
from febkit.mechanics import kernels
from febkit.mechanics.domains import make_domain
from febkit.mechanics.materials import create_material
from febkit.solver.assembly import SparsePattern
from febkit.solver.linear import symmetric_triangle
from febkit.solver.system import MechanicsSystem

needs_kernels = pytest.mark.skipif(not kernels.available(), reason="numba kernels unavailable")


def grid_hex8(nx, ny, nz):
    """A structured block of unit hex8 elements: nodes (n, 3), connectivity (ne, 8)."""
    return hex_block(nx, ny, nz, (0.0, 0.0, 0.0), (float(nx), float(ny), float(nz)))


def upper_of_full(pat, data):
    src, _, _ = symmetric_triangle(pat.csr(data))
    return data if src is None else data[src]


@pytest.fixture
def colour_small_blocks(monkeypatch):
    """Colour (and so assemble directly) blocks of any size."""
    monkeypatch.setattr(SparsePattern, "PARALLEL_MIN_ELEMENTS", 0)


@pytest.mark.parametrize("compiled", [True, False])
def test_upper_assembly_of_element_matrices_is_the_full_matrix_upper_triangle(
        compiled, colour_small_blocks, monkeypatch):
    if compiled and not kernels.available():
        pytest.skip("numba kernels unavailable")
    if not compiled:
        monkeypatch.setattr(kernels, "available", lambda: False)
    rng = np.random.default_rng(3)
    X, conn = grid_hex8(6, 5, 4)
    lm = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    lm[rng.random(lm.shape) < 0.05] = -1               # some DOFs are no equations
    pat = SparsePattern.from_elements([lm, lm[::7]], n=3 * len(X))
    Ke = rng.standard_normal((len(lm), 24, 24))          # not symmetric: entries must not mix
    rows = np.sort(rng.choice(len(lm), len(lm[::7]), replace=False))
    full = pat.zeros()
    pat.assemble_matrix(0, Ke, out=full)
    pat.assemble_matrix(1, Ke, out=full, rows=rows)
    lay = pat.upper_layout()
    up = lay.zeros()
    lay.assemble_matrix(0, Ke, up)
    lay.assemble_matrix(1, Ke, up, rows=rows)
    np.testing.assert_array_equal(up, upper_of_full(pat, full))
    U = lay.csr(up)
    assert U.nnz == lay.nnz and (U.indices >= np.repeat(np.arange(U.shape[0]),
                                                       np.diff(U.indptr))).all()
    src, ptr, ind = symmetric_triangle(U)                # the solver takes it as it is
    assert src is None and ptr is lay.indptr and ind is lay.indices


def test_derived_patterns_share_the_layout():
    X, conn = grid_hex8(3, 3, 3)
    lm = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    pat = SparsePattern.from_elements([lm], n=3 * len(X))
    lay = pat.upper_layout()
    other = pat.with_blocks(1, [lm[:5]])
    assert other.upper_layout().indices is lay.indices
    assert other.upper_layout()._pattern is other


def test_unsymmetric_structure_has_no_direct_target(colour_small_blocks):
    if not kernels.available():
        pytest.skip("numba kernels unavailable")
    X, conn = grid_hex8(4, 4, 4)
    lm = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    pat = SparsePattern.from_elements([lm], n=3 * len(X), pairs=(np.array([0]),
                                                                  np.array([3 * len(X) - 1])))
    lay = pat.upper_layout()
    assert lay.target(0, lay.zeros(), []) is None
    sym = SparsePattern.from_elements([lm], n=3 * len(X)).upper_layout()
    assert sym.target(0, sym.zeros(), []) is not None


@needs_kernels
@pytest.mark.parametrize("case", ["hex8 Mooney-Rivlin three-field", "tet4 neo-Hookean",
                                  "hex8 Ogden pointwise"])
def test_kernel_adds_into_the_upper_triangle_bit_for_bit(case, colour_small_blocks):
    rng = np.random.default_rng(5)
    X, conn = grid_hex8(9, 8, 7)                          # 504 hex8: two colour chunks
    et, three = "hex8", None
    if case.startswith("tet4"):
        et = "tet4"
        conn = np.concatenate([conn[:, [0, 1, 3, 4]], conn[:, [1, 2, 3, 6]],
                               conn[:, [1, 3, 4, 6]], conn[:, [3, 4, 6, 7]],
                               conn[:, [1, 4, 5, 6]]])
    if "Mooney" in case:
        mat = create_material("Mooney-Rivlin", {"c1": 1.0, "c2": 0.1, "k": 100.0}, "m")
    elif "neo" in case:
        mat = create_material("neo-Hookean", {"E": 1.0, "v": 0.3}, "m")
    else:
        mat = create_material("Ogden", {"c1": 6.3, "m1": 1.3, "c2": 0.012, "m2": 5, "k": 100.0},
                              "m")
        three = False
    dom = make_domain(mat, et, X[conn], three_field=three)
    nd = 3 * conn.shape[1]
    lm = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    lm[:, :3][conn[:, 0] % 11 == 0] = -1                 # prescribed or fixed DOFs
    x = (X + 0.02 * rng.standard_normal(X.shape))[conn]
    pat = SparsePattern.from_elements([lm], n=3 * len(X))
    ref = dom.evaluate(x, True)
    fe, Ke, sig = ref.fe.copy(), ref.Ke.copy(), ref.sigma.copy()
    full = pat.zeros()
    pat.assemble_matrix(0, Ke, out=full)
    lay = pat.upper_layout()
    kept = np.array([0, 3, len(conn) - 1])
    data = lay.zeros()
    t = lay.target(0, data, kept)
    assert t is not None and t.chunk % kernels.BATCH == 0 and len(t.starts) > 2
    r = dom.evaluate(x, True, assemble=t)
    np.testing.assert_array_equal(data, upper_of_full(pat, full))
    assert r.Ke.shape == (len(kept), nd, nd)
    np.testing.assert_array_equal(r.Ke, Ke[kept])
    np.testing.assert_array_equal(r.fe, fe)
    np.testing.assert_array_equal(r.sigma, sig)
    with pytest.raises(ValueError, match="stiffness=True"):
        dom.evaluate(x, False, assemble=t)


CUBE = """<?xml version="1.0" encoding="ISO-8859-1"?>
<febio_spec version="4.0">
  <Module type="solid"/>
  <Control><analysis>STATIC</analysis><time_steps>3</time_steps><step_size>0.3333333333333333</step_size>
    <solver type="solid"><qn_method type="BFGS"><max_ups>10</max_ups></qn_method></solver></Control>
  <Material><material id="1" name="mat" type="Mooney-Rivlin"><c1>1</c1><c2>0.1</c2><k>50</k></material></Material>
  <Mesh>
    <Nodes name="all">{nodes}</Nodes>
    <Elements type="hex8" name="block">{elems}</Elements>
    <NodeSet name="bottom">{bottom}</NodeSet>
    <NodeSet name="top">{top}</NodeSet>
  </Mesh>
  <MeshDomains><SolidDomain name="block" mat="mat"/></MeshDomains>
  <Boundary>
    <bc node_set="bottom" type="zero displacement"><x_dof>1</x_dof><y_dof>1</y_dof><z_dof>1</z_dof></bc>
    <bc node_set="top" type="prescribed displacement"><dof>z</dof><value lc="1">-0.6</value><relative>0</relative></bc>
    <bc node_set="top" type="prescribed displacement"><dof>x</dof><value lc="1">0.3</value><relative>0</relative></bc>
  </Boundary>
  <LoadData><load_controller id="1" type="loadcurve"><interpolate>LINEAR</interpolate>
    <points><pt>0,0</pt><pt>1,1</pt></points></load_controller></LoadData>
</febio_spec>
"""


def block_model(tmp_path, nx=8, ny=7, nz=6):
    X, conn = grid_hex8(nx, ny, nz)
    X = X * np.array([1.0, 1.0, 0.5]) + 0.03 * np.sin(2.0 * X[:, ::-1])
    nodes = "".join(f'<node id="{i + 1}">{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}</node>' for i, p in enumerate(X))
    elems = "".join(f'<elem id="{e + 1}">{",".join(str(n + 1) for n in c)}</elem>'
                    for e, c in enumerate(conn))
    z = X[:, 2]
    ids = lambda m: ",".join(str(i + 1) for i in np.flatnonzero(m))
    p = tmp_path / "block.feb"
    p.write_text(CUBE.format(nodes=nodes, elems=elems, bottom=ids(z < 1e-9),
                             top=ids(z > z.max() - 0.05)))
    return p


@needs_kernels
def test_solve_with_direct_assembly_is_the_solve_without(tmp_path, colour_small_blocks,
                                                         monkeypatch):
    """A three-field Mooney-Rivlin block squeezed and sheared by prescribed displacements
    (F_d comes from the kept element matrices): the same iterates to the last bit."""
    a, b = solve_both_ways(block_model(tmp_path), monkeypatch)
    assert set(a.plans) == {(False,)} and set(b.plans) == {(True,)}
    assert len(b.plans) == a.reformations


def layered_on_bone(tmp_path, n=7, layers=(2, 3)):
    """Two Mooney-Rivlin cartilage layers on a fixed rigid bone block: the deep layer shares
    nodes with the bone (its elements are condensed onto the rigid body), the top layer
    does not; the top face is pressed down and sheared."""
    from contact_models import FebBuilder, _control, hex_block as grid

    nz = 1 + sum(layers)
    xs = np.linspace(0.0, 1.0, n + 1)
    X, conn, idx = grid(xs, xs, np.linspace(-0.2, 0.6, nz + 1))
    b = FebBuilder()
    b.add_nodes(X + 0.01 * np.sin(5.0 * X[:, ::-1]))
    k = np.arange(len(conn)) // (n * n)                   # element layer, bottom up
    b.material("bone", "rigid body", density=1, E=1000.0, v=0.3)
    b.material("deep", "Mooney-Rivlin", density=1, c1=1.0, c2=0.1, k=50.0)
    b.material("top", "Mooney-Rivlin", density=1, c1=0.6, c2=0.05, k=30.0)
    b.part("bone", "bone", conn[k == 0])
    b.part("deep", "deep", conn[(k >= 1) & (k <= layers[0])])
    b.part("top", "top", conn[k > layers[0]])
    b.nodeset("face", idx[-1])
    lc = b.curve([(0, 0), (1, 1)])
    b.prescribe("face", "z", -0.08, lc)
    b.prescribe("face", "x", 0.03, lc)
    b.fix("face", "y")
    b.rigid_fixed("bone")
    _control(b, 3, 1.0 / 3, symmetric_stiffness="symmetric")
    p = tmp_path / "layered.feb"
    p.write_text(b.text())
    return p


@needs_kernels
def test_blocks_on_a_rigid_body_keep_the_order_of_assembly(tmp_path, colour_small_blocks,
                                                           monkeypatch):
    """The deep layer (rigid nodes) is assembled from its element matrices, the top layer
    after it straight from the kernel: the same matrices and iterates to the last bit as
    with element matrices throughout."""
    a, b = solve_both_ways(layered_on_bone(tmp_path), monkeypatch)
    assert set(a.plans) == {(False, False)}
    assert set(b.plans) == {(False, True)}           # deep layer: rigid nodes; top: direct


def solve_both_ways(path, monkeypatch):
    """Solve ``path`` with element matrices throughout and with direct assembly wherever
    it can be used; check they give the same iterates to the last bit. Each result's
    ``plans`` lists, per reformation, which element blocks the kernel assembled."""
    plans = []
    orig = MechanicsSystem._direct_assembly

    def spy(self):
        d = orig(self)
        plans.append(tuple(t is not None for t in d.targets))
        return d

    monkeypatch.setattr(MechanicsSystem, "_direct_assembly", spy)
    out = []
    for threshold in (10**12, 0):                        # element matrices, then direct
        monkeypatch.setattr(MechanicsSystem, "DIRECT_MIN_ELEMENTS", threshold)
        plans = []
        model = febkit.read(path).to_model()
        model.output.logfile = []
        r = febkit.solve(model)
        assert r.termination == "normal"
        r.plans = plans
        out.append(r)
    a, b = out
    assert (a.iterations, a.time_steps, a.reformations) == (b.iterations, b.time_steps,
                                                            b.reformations)
    np.testing.assert_array_equal(np.asarray(a.displacements(-1)), np.asarray(b.displacements(-1)))
    np.testing.assert_array_equal(np.asarray(a.stresses(-1)), np.asarray(b.stresses(-1)))
    return a, b
