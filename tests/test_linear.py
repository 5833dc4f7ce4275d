"""Sparse direct linear solvers: back ends agree, phases are reused, failures are clear."""
import numpy as np
import pytest
import scipy.sparse as sp

from febkit.solver.assembly import SparsePattern
from febkit.solver.linear import (LinearSolverError, available_backends, make_linear_solver,
                                  pardiso_available)

BACKENDS = available_backends()
needs_pardiso = pytest.mark.skipif(not pardiso_available(), reason="pypardiso not installed")


def _csr(A):
    A = sp.csr_matrix(A)
    A.sort_indices()
    return A


def spd(n, seed):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, 0.08, random_state=seed) + sp.eye(n)
    A = A @ A.T + sp.eye(n) * 0.1
    return _csr(A), rng.standard_normal(n)


def indefinite(n, seed):
    """Saddle-point-like symmetric indefinite matrix (a contact/Lagrange structure), with a
    zero diagonal block (not stored: the PARDISO back end must add the diagonal itself)."""
    K, b = spd(n, seed)
    m = n // 5
    rng = np.random.default_rng(seed + 100)
    B = sp.random(m, n, 0.2, random_state=seed + 1) + sp.eye(m, n)
    A = sp.bmat([[K, B.T], [B, None]], format="csr")
    A.sort_indices()
    return A, rng.standard_normal(n + m)


def nonsymmetric(n, seed):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, 0.1, random_state=seed) + sp.eye(n) * 3
    return _csr(A), rng.standard_normal(n)


@pytest.mark.parametrize("kind,sym", [("spd", True), ("indefinite", True),
                                      ("nonsymmetric", False)])
@pytest.mark.parametrize("seed", [0, 1])
def test_backends_agree(kind, sym, seed):
    A, b = {"spd": spd, "indefinite": indefinite, "nonsymmetric": nonsymmetric}[kind](60, seed)
    ref = np.linalg.solve(A.toarray(), b)
    for name in BACKENDS:
        ls = make_linear_solver(name, symmetric=sym)
        ls.factor(A)
        x = ls.solve(b)
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-10, err_msg=name)
        # multiple right-hand sides
        X = ls.solve(np.c_[b, 2 * b])
        np.testing.assert_allclose(X[:, 1], 2 * ref, rtol=1e-8, atol=1e-10, err_msg=name)


@pytest.mark.parametrize("name", BACKENDS)
def test_upper_triangle_input_for_symmetric(name):
    A, b = spd(40, 3)
    U = _csr(sp.triu(A))
    ls = make_linear_solver(name, symmetric=True)
    ls.factor(U)
    np.testing.assert_allclose(ls.solve(b), np.linalg.solve(A.toarray(), b), rtol=1e-9)


@needs_pardiso
def test_pardiso_analyses_once_per_pattern():
    c = np.array([[0, 1, 2, 3], [2, 3, 4, 5], [4, 5, 6, 7]])
    P = SparsePattern.from_elements([c], n=8)
    rng = np.random.default_rng(0)
    ls = make_linear_solver("pardiso", symmetric=True)
    for k in range(4):
        Ke = rng.standard_normal((3, 4, 4))
        Ke = Ke @ Ke.transpose(0, 2, 1) + 4 * np.eye(4)
        d = P.assemble_matrix(0, Ke)
        ls.factor(P.upper(d))
        b = rng.standard_normal(8)
        for _ in range(3):  # BFGS: several solves per factorisation
            np.testing.assert_allclose(P.csr(d) @ ls.solve(b), b, atol=1e-10)
    assert ls.stats["analyses"] == 1
    assert ls.stats["factorizations"] == 4
    assert ls.stats["solves"] == 12
    # a full matrix with the same pattern is recognised too (compared, not identical objects)
    d = P.assemble_matrix(0, np.broadcast_to(np.eye(4) * 2, (3, 4, 4)))
    ls.factor(P.upper(d.copy()))
    assert ls.stats["analyses"] == 1
    # a new pattern triggers a new analysis
    P2 = P.union(pairs=([0, 7], [7, 0]))
    ls.factor(P2.upper(P2.assemble_matrix(0, np.broadcast_to(np.eye(4) * 2, (3, 4, 4)))))
    assert ls.stats["analyses"] == 2


@needs_pardiso
def test_pardiso_inertia_and_threads():
    A, b = indefinite(50, 4)
    ls = make_linear_solver("pardiso", symmetric=True, threads=1)
    ls.factor(A)
    w = np.linalg.eigvalsh(A.toarray())
    assert ls.stats["negative"] == int((w < 0).sum())
    assert ls.stats["positive"] == int((w > 0).sum())
    np.testing.assert_allclose(A @ ls.solve(b), b, atol=1e-9)


@pytest.mark.parametrize("name", [n for n in BACKENDS if n != "pardiso"])
def test_scipy_singular_raises(name):
    A = _csr(np.array([[1.0, 1.0, 0], [1.0, 1.0, 0], [0, 0, 2.0]]))
    ls = make_linear_solver(name, symmetric=True)
    with pytest.raises(LinearSolverError, match="singular"):
        ls.factor(A)


@needs_pardiso
def test_pardiso_singular_behaviour():
    A = _csr(np.array([[1.0, 1.0, 0], [1.0, 1.0, 0], [0, 0, 2.0]]))
    # FEBio carries on with perturbed pivots; the count is reported
    ls = make_linear_solver("pardiso", symmetric=True)
    ls.factor(A)
    assert ls.stats["perturbed_pivots"] >= 1
    with pytest.raises(LinearSolverError, match="perturbed"):
        make_linear_solver("pardiso", symmetric=True, on_perturbed="raise").factor(A)
    # an empty row is reported before PARDISO sees it
    E = sp.csr_matrix((np.array([1.0]), np.array([0]), np.array([0, 1, 1])), shape=(2, 2))
    with pytest.raises(LinearSolverError, match="empty"):
        make_linear_solver("pardiso", symmetric=False).factor(E)
    # missing diagonal entries are added as explicit zeros for the symmetric type
    M = _csr(np.array([[0.0, 1.0], [1.0, 0.0]]))
    ls = make_linear_solver("pardiso", symmetric=True)
    ls.factor(M)
    np.testing.assert_allclose(ls.solve(np.array([1.0, 2.0])), [2.0, 1.0])


def test_errors_and_names():
    with pytest.raises(LinearSolverError):
        make_linear_solver("cholesky-magic")
    ls = make_linear_solver("scipy")
    with pytest.raises(LinearSolverError, match="before factor"):
        ls.solve(np.ones(3))
    A, b = spd(10, 0)
    ls.factor(A)
    with pytest.raises(LinearSolverError):
        ls.solve(np.ones(11))
    bad = A.copy()
    bad.data[0] = np.nan
    with pytest.raises(LinearSolverError, match="non-finite"):
        make_linear_solver("auto").factor(bad)
    assert make_linear_solver("auto").name == ("pardiso" if pardiso_available() else "scipy")
    assert make_linear_solver("SuperLU").name == "scipy"


def test_fe_stiffness_backends_agree():
    """A small hex8 'Laplacian' stiffness assembled by SparsePattern, both back ends."""
    nx = 4
    idx = np.arange((nx + 1) ** 3).reshape(nx + 1, nx + 1, nx + 1)
    c = np.stack([idx[:-1, :-1, :-1], idx[:-1, :-1, 1:], idx[:-1, 1:, 1:], idx[:-1, 1:, :-1],
                  idx[1:, :-1, :-1], idx[1:, :-1, 1:], idx[1:, 1:, 1:], idx[1:, 1:, :-1]],
                 -1).reshape(-1, 8)
    ID = np.arange(idx.size) - (nx + 1) ** 2  # bottom layer fixed
    ID[ID < 0] = -1
    lm = ID[c]
    ke = -np.ones((8, 8)) / 7.0
    np.fill_diagonal(ke, 1.0)
    P = SparsePattern.from_elements([lm])
    d = P.assemble_matrix(0, np.broadcast_to(ke, (len(c), 8, 8)))
    b = np.random.default_rng(0).standard_normal(P.n)
    xs = []
    for name in BACKENDS:
        ls = make_linear_solver(name, symmetric=True)
        ls.factor(P.upper(d) if name == "pardiso" else P.csr(d))
        xs.append(ls.solve(b))
    for x in xs[1:]:
        np.testing.assert_allclose(x, xs[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P.csr(d) @ xs[0], b, atol=1e-9)


@needs_pardiso
def test_pardiso_reuses_the_ordering_while_a_pattern_grows_a_little():
    """A contact pattern grows by a few couplings at a time: the re-analysis keeps the
    previous fill-reducing ordering (no new METIS run) while the fill stays within
    REUSE_FILL of the last fresh ordering, and orders afresh once it does not; every solve is
    exact either way."""
    nx = 6
    idx = np.arange((nx + 1) ** 3).reshape(nx + 1, nx + 1, nx + 1)
    c = np.stack([idx[:-1, :-1, :-1], idx[:-1, :-1, 1:], idx[:-1, 1:, 1:], idx[:-1, 1:, :-1],
                  idx[1:, :-1, :-1], idx[1:, :-1, 1:], idx[1:, 1:, 1:], idx[1:, 1:, :-1]],
                 -1).reshape(-1, 8)
    ke = -np.ones((8, 8)) / 7.0
    np.fill_diagonal(ke, 1.01)
    P = SparsePattern.from_elements([c])
    n = P.n
    ls = make_linear_solver("pardiso", symmetric=True)
    b = np.random.default_rng(1).standard_normal(n)

    def solve(pat, extra=()):
        d = pat.assemble_matrix(0, np.broadcast_to(ke, (len(c), 8, 8)))
        A = pat.csr(d).tolil()
        for i, j in extra:                      # weak symmetric couplings, diagonal dominant
            A[i, j] = A[j, i] = -1e-3
        A = _csr(A)
        ls.factor(sp.triu(A, format="csr"))
        np.testing.assert_allclose(A @ ls.solve(b), b, atol=1e-9)

    solve(P)
    assert ls.stats["analyses"] == 1 and ls.stats["orderings"] == 1
    near = [(0, 2 * (nx + 1) + 2)]                            # one new coupling, close by
    P1 = P.union(pairs=([0, near[0][1]], [near[0][1], 0]))
    solve(P1, near)
    assert ls.stats["analyses"] == 2 and ls.stats["orderings"] == 1
    rng = np.random.default_rng(2)
    far = [tuple(rng.choice(n, 2, replace=False)) for _ in range(300)]  # long-range fill
    r = [i for i, j in far] + [j for i, j in far]
    P2 = P1.union(pairs=(r, r[len(far):] + r[:len(far)]))
    solve(P2, near + far)
    assert ls.stats["analyses"] == 3 and ls.stats["orderings"] == 2


def test_solve_transpose_all_backends():
    import numpy as np
    import scipy.sparse as sp

    from febkit.solver.linear import available_backends, make_linear_solver
    rng = np.random.default_rng(3)
    A = sp.random(30, 30, density=0.2, random_state=4, format="csr") + sp.eye(30) * 5
    A = A.tocsr()
    b = rng.standard_normal(30)
    for name in [n for n in available_backends() if n != "scipy-factorized"]:
        ls = make_linear_solver(name, symmetric=False)
        ls.factor(A)
        np.testing.assert_allclose(A.T @ ls.solve_transpose(b), b, atol=1e-10)
        np.testing.assert_allclose(A @ ls.solve(b), b, atol=1e-10)


class _FakeMKL:
    """A stand-in for the loaded mkl_rt: its file name, and MKL_Set_Threading_Layer."""

    def __init__(self, path):
        self._name = str(path)
        self.calls = []

    def MKL_Set_Threading_Layer(self, v):
        self.calls.append(v)
        return v


def test_threading_layer_left_to_the_user_or_to_mkl_when_tbb_is_missing(tmp_path, monkeypatch):
    from febkit.solver import linear

    monkeypatch.setattr(linear, "THREADING", {"layer": None, "reason": ""})
    (tmp_path / "libmkl_rt.so.2").write_bytes(b"")
    lib = _FakeMKL(tmp_path / "libmkl_rt.so.2")
    monkeypatch.setenv("MKL_THREADING_LAYER", "INTEL")
    linear._select_threading_layer(lib)
    assert linear.THREADING == {"layer": "default", "reason": "MKL_THREADING_LAYER is set"}
    monkeypatch.delenv("MKL_THREADING_LAYER")
    for var in ("FEBKIT_THREADS", "MKL_NUM_THREADS"):   # a thread count MKL must honour
        monkeypatch.setenv(var, "1")
        linear._select_threading_layer(lib)
        assert linear.THREADING == {"layer": "default", "reason": f"{var} is set"}
        monkeypatch.delenv(var)
    linear._select_threading_layer(lib)                 # no TBB layer beside the library
    assert linear.THREADING["layer"] == "default"
    assert "no oneTBB layer" in linear.THREADING["reason"]
    # the files exist but libtbb does not load: MKL is not told to use a layer it would abort on
    (tmp_path / "libmkl_tbb_thread.so.2").write_bytes(b"")
    (tmp_path / "libtbb.so.12").write_bytes(b"not a library")
    linear._select_threading_layer(lib)
    assert linear.THREADING["layer"] == "default" and "not loadable" in linear.THREADING["reason"]
    assert lib.calls == []


@needs_pardiso
def test_pardiso_runs_on_the_tbb_layer_and_repeats_itself_bit_for_bit():
    import glob
    import os

    from febkit.solver import linear

    lib = linear._pardiso_lib()[0]
    libdir = os.path.dirname(os.path.realpath(lib._name))
    if (any(os.environ.get(v) for v in ("MKL_THREADING_LAYER", "FEBKIT_THREADS",
                                         "MKL_NUM_THREADS"))
            or not glob.glob(os.path.join(libdir, "libtbb.so.1*"))):
        pytest.skip("MKL's threading layer is the user's choice here, or oneTBB is absent")
    assert linear.THREADING["layer"] == "tbb", linear.THREADING
    A, b = spd(1000, 5)
    xs = []
    for _ in range(3):
        ls = make_linear_solver("pardiso", symmetric=True)
        ls.factor(A)
        xs.append(ls.solve(b))
    for x in xs[1:]:
        np.testing.assert_array_equal(x, xs[0])
    np.testing.assert_allclose(A @ xs[0], b, atol=1e-8 * np.abs(b).max())
