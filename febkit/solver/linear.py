"""Sparse direct linear solvers behind one interface.

Usage by the nonlinear solver (one object per model / pattern lifetime)::

    ls = make_linear_solver("auto", symmetric=True)
    ls.analyse(K)          # optional: symbolic analysis; done automatically when the pattern changes
    ls.factor(K)           # numeric factorisation at every stiffness reformation
    x = ls.solve(b)        # any number of right-hand sides per factorisation (BFGS)

``K`` is a ``scipy.sparse`` CSR matrix with sorted column indices (what
:class:`febkit.solver.assembly.SparsePattern` produces), either full or — for the symmetric
types — just its upper triangle.  The symmetric types factor the symmetric matrix made of
the upper triangle of a full ``K`` (:func:`symmetric_triangle`; all back ends alike).  A new analysis is done only when the
sparsity pattern differs from the last one (same ``indptr``/``indices`` objects are recognised
at once, other arrays are compared), so passing ``pattern.csr(data)`` or ``pattern.upper(data)``
every time is cheap.

Back ends
---------
``pardiso``  Intel MKL PARDISO (the mkl runtime that ``pypardiso`` installs, x86_64; loaded
             directly with ctypes, see :func:`_pardiso_lib`): explicit phases — 11 analysis
             (METIS ordering) once per pattern, 22 numeric factorisation per :meth:`factor`,
             33 solve per :meth:`solve`.  Symmetric problems use mtype −2 (real symmetric
             indefinite, Bunch–Kaufman pivoting with 1e-8 pivot perturbation; robust when a
             tangent loses definiteness) and the upper triangle; non-symmetric ones mtype 11.
``scipy``    SuperLU (``scipy.sparse.linalg.splu``): minimum-degree ordering on AᵀA+A
             (``MMD_AT_PLUS_A``, good for FE matrices with a symmetric structure); for symmetric
             matrices symmetric mode with a small diagonal pivot threshold, which keeps the
             fill of a Cholesky-like factorisation.  No separate analysis (SuperLU orders and
             factors in one call).
``scipy-factorized``  ``scipy.sparse.linalg.factorized`` (UMFPACK when scikit-umfpack is
             installed, SuperLU otherwise).

``auto`` picks ``pardiso`` when MKL's runtime loads, ``scipy`` otherwise.

Failures (structurally or numerically singular matrix, PARDISO error codes, a solution with
non-finite entries) raise :class:`LinearSolverError`.  With PARDISO's pivot perturbation a
singular symmetric matrix often factors "successfully"; the number of perturbed pivots and the
inertia are kept in :attr:`LinearSolver.stats` (``perturbed_pivots``, ``positive``,
``negative``) so the caller can decide.
"""
from __future__ import annotations

import ctypes
import glob
import os
import time
import warnings

import numpy as np
import scipy.sparse as sp

from febkit.febio.errors import FebError

__all__ = ["LinearSolverError", "LinearSolver", "PardisoSolver", "ScipySolver",
           "ScipyFactorizedSolver", "make_linear_solver", "available_backends",
           "pardiso_available"]


_PARDISO_LIB = None


class LinearSolverError(FebError):
    """The linear solver failed (singular matrix, factorisation or solve error)."""


_PARDISO_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem "
        "(the matrix is probably singular: check the boundary conditions)",
    -5: "unclassified (internal) error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow problem",
    -9: "not enough memory for out-of-core",
    -10: "error opening out-of-core files",
    -11: "read/write error with out-of-core files",
    -12: "pardiso_64 called from 32-bit library",
    -13: "interrupted by the (mkl_progress) callback",
    -15: "internal error",
}


def _mkl_candidates():
    """Paths of MKL's runtime library to try, cheapest first: ``PYPARDISO_MKL_RT``, then the
    library the mkl wheel (pypardiso's dependency) puts directly into ``sys.prefix``'s lib
    folder (or the user base's), newest soname first. No recursive search."""
    env = os.environ.get("PYPARDISO_MKL_RT")
    if env:
        return [env]
    import site
    import sys

    out = []
    for base in (sys.prefix, getattr(site, "USER_BASE", None) or ""):
        if not base:
            continue
        for pat in ("lib/libmkl_rt.so*", "lib/libmkl_rt*.dylib", "Library/bin/mkl_rt*.dll"):
            out += sorted(glob.glob(os.path.join(base, pat)), key=lambda p: (-len(p), p),
                          reverse=False)
    return out


def _pardiso_lib():
    """``(CDLL, pardiso function, (ctypes pt type, numpy pt type))``, cached. Loads mkl_rt
    directly (milliseconds); falls back to pypardiso's own search (which globs the whole of
    site-packages and takes a second or more) only when the library is not where the mkl
    wheel installs it. Raises ImportError/OSError when MKL is not available."""
    global _PARDISO_LIB
    if _PARDISO_LIB is not None:
        return _PARDISO_LIB
    lib = None
    for path in _mkl_candidates():
        try:
            lib = ctypes.CDLL(path)
            lib.pardiso  # noqa: B018 - check the symbol
            break
        except (OSError, AttributeError):
            lib = None
    if lib is None:
        import pypardiso

        ps = pypardiso.PyPardisoSolver()
        lib = ps.libmkl
    _select_threading_layer(lib)
    pt_type = (ctypes.c_int64, np.int64) if ctypes.sizeof(ctypes.c_void_p) == 8 else \
        (ctypes.c_int32, np.int32)
    f = lib.pardiso
    i32p = ctypes.POINTER(ctypes.c_int32)
    f.argtypes = [ctypes.POINTER(pt_type[0]), i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p,
                  i32p, i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p, ctypes.c_void_p, i32p]
    f.restype = None
    _PARDISO_LIB = (lib, f, pt_type)
    return _PARDISO_LIB


#: MKL_Set_Threading_Layer's value for oneTBB (mkl_service.h: INTEL 0, SEQUENTIAL 1, PGI 2,
#: GNU 3, TBB 4)
MKL_THREADING_TBB = 4
#: the threading layer :func:`_pardiso_lib` chose ("tbb", or "default": MKL's own choice,
#: Intel OpenMP) and why
THREADING = {"layer": None, "reason": ""}


def _select_threading_layer(lib) -> None:
    """Run MKL on oneTBB, the thread pool numba's parallel kernels use, instead of its default
    Intel OpenMP pool. With two pools on two cores the OpenMP worker kept running beside
    numba's (3.2 s of CPU in a 16 s solve of the layered knee, where PARDISO was set to one
    thread): one shared pool measured 20 % less wall time on the layered knee (medians of 5
    runs alternated with the old setting), 14 % on co07 and 7 % on co28, the same steps and
    iterations, and results that are again the same bit for bit from run to run. On oneTBB,
    MKL sizes PARDISO's parallelism by TBB's own pool: a solver's ``threads`` (and
    ``SMALL_N``) no longer apply. Called right after loading the library, before any MKL
    call fixes the layer. Left alone when ``MKL_THREADING_LAYER`` is set (the user's
    choice), when ``FEBKIT_THREADS`` or ``MKL_NUM_THREADS`` is (a thread
    count MKL must honour, which its TBB layer would not: Dask's worker processes, those of
    ``febkit sweep``, get ``MKL_NUM_THREADS=1``), or when MKL's TBB layer or libtbb is not
    next to the library: MKL aborts the process when it cannot load the layer it was told
    to use."""
    for var in ("MKL_THREADING_LAYER", "FEBKIT_THREADS", "MKL_NUM_THREADS"):
        if os.environ.get(var):
            THREADING.update(layer="default", reason=f"{var} is set")
            return
    try:
        libdir = os.path.dirname(os.path.realpath(lib._name))
        layer = glob.glob(os.path.join(libdir, "libmkl_tbb_thread.so*"))
        tbb = sorted(glob.glob(os.path.join(libdir, "libtbb.so.1*")))
        f = getattr(lib, "MKL_Set_Threading_Layer", None)
        if not (layer and tbb and f is not None):
            THREADING.update(layer="default", reason=f"no oneTBB layer in {libdir}")
            return
        ctypes.CDLL(tbb[0], mode=ctypes.RTLD_GLOBAL)     # found by MKL's own dlopen
        f.argtypes = [ctypes.c_int]
        f.restype = ctypes.c_int
        got = f(MKL_THREADING_TBB)
    except (OSError, TypeError, AttributeError) as e:
        THREADING.update(layer="default", reason=f"oneTBB not loadable: {e}")
        return
    THREADING.update(layer="tbb" if got == MKL_THREADING_TBB else "default",
                     reason="" if got == MKL_THREADING_TBB else f"MKL kept layer {got}")


def pardiso_available() -> bool:
    """True if MKL PARDISO can be loaded (the mkl runtime that ``pypardiso`` installs)."""
    try:
        _pardiso_lib()
    except Exception:  # ImportError, or OSError from a broken MKL
        return False
    return True


def available_backends() -> list:
    """Names accepted by :func:`make_linear_solver` that work here."""
    names = ["scipy", "scipy-factorized"]
    if pardiso_available():
        names.insert(0, "pardiso")
    return names


def make_linear_solver(name: str = "auto", symmetric: bool = True, **options) -> "LinearSolver":
    """Create a linear solver.

    Parameters
    ----------
    name : ``"auto"``, ``"pardiso"``, ``"scipy"`` (SuperLU) or ``"scipy-factorized"``
        (case-insensitive; ``"superlu"`` = ``"scipy"``, ``"mkl"`` = ``"pardiso"``).
    symmetric : whether the matrices are symmetric (then only the upper triangle of a full
        matrix is used, :func:`symmetric_triangle`; PARDISO mtype −2); ``False`` → general
        unsymmetric (mtype 11 / full LU).
    options : back-end options: PARDISO ``threads`` (None = one thread below
        ``PardisoSolver.SMALL_N`` equations and MKL's default above, else an int; the
        environment variable ``FEBKIT_THREADS`` is used when not given), ``mtype``,
        ``iparm`` (dict of 0-based index → value), ``on_perturbed`` ("ignore" — FEBio's
        behaviour —, "warn" or "raise" when pivots were perturbed); SuperLU ``permc_spec``,
        ``diag_pivot_thresh``.
    """
    key = str(name).strip().lower().replace("_", "-")
    if key == "auto":
        key = "pardiso" if pardiso_available() else "scipy"
    if key in ("pardiso", "mkl", "pypardiso"):
        if not pardiso_available():
            raise LinearSolverError("linear solver 'pardiso' needs the pypardiso package "
                                    "(pip install pypardiso; x86_64 only)",
                                    expected="one of " + ", ".join(available_backends()))
        return PardisoSolver(symmetric=symmetric, **options)
    if key in ("scipy", "superlu", "splu"):
        return ScipySolver(symmetric=symmetric, **options)
    if key in ("scipy-factorized", "factorized", "umfpack"):
        return ScipyFactorizedSolver(symmetric=symmetric, **options)
    raise LinearSolverError(f"unknown linear solver {name!r}",
                            expected="auto, " + ", ".join(available_backends()))


def _check_square_csr(K):
    if not sp.issparse(K):
        raise LinearSolverError(f"the linear solver needs a scipy.sparse matrix, got {type(K)}")
    if K.shape[0] != K.shape[1]:
        raise LinearSolverError(f"the matrix must be square, got shape {K.shape}")
    if K.format != "csr":
        K = K.tocsr()
    if not K.has_sorted_indices:
        K = K.copy()
        K.sort_indices()
    return K


def symmetric_triangle(K):
    """The symmetric matrix a symmetric solver factors for ``K`` (all back ends alike): its
    upper triangle, in CSR storage ``(src, indptr, indices)`` with the values
    ``K.data[src]`` (``src`` None: ``K`` holds only its upper triangle and is used as it is).
    FEBio's symmetric storage (``CompactSymmMatrix``) keeps the *lower* triangle; the
    mechanics system enters non-symmetric tangents transposed instead
    (:func:`febkit.solver.system.symmetric_storage`), which leaves every symmetric model's
    matrix bit for bit as it was."""
    n = K.shape[0]
    rows = np.repeat(np.arange(n, dtype=np.int32 if n < 2**31 else np.int64),
                     np.diff(K.indptr))
    up = K.indices >= rows
    if up.all():
        return None, K.indptr, K.indices
    src = np.flatnonzero(up)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows[src], minlength=n), out=ptr[1:])
    return src, ptr, K.indices[src]


def _symmetric_full(K):
    """The full symmetric matrix that :func:`symmetric_triangle` describes (CSR)."""
    src, ptr, ind = symmetric_triangle(K)
    U = sp.csr_matrix((K.data if src is None else K.data[src], ind, ptr), shape=K.shape)
    return (U + sp.triu(U, 1, format="csr").T).tocsr()


class LinearSolver:
    """Common interface: :meth:`analyse`, :meth:`factor`, :meth:`solve`.

    Attributes
    ----------
    name : back-end name.
    symmetric : matrices are symmetric.
    n : size of the last analysed matrix.
    stats : dict with counters (``analyses``, ``factorizations``, ``solves``), the times spent
        (``t_analyse``, ``t_factor``, ``t_solve``, seconds) and back-end information.
    """

    name = "base"

    def __init__(self, symmetric: bool = True):
        self.symmetric = bool(symmetric)
        self.n = None
        self._ptr = None
        self._ind = None
        self._factored = False
        self.stats = dict(analyses=0, orderings=0, factorizations=0, solves=0,
                          t_analyse=0.0, t_factor=0.0, t_solve=0.0)

    # -- pattern bookkeeping -------------------------------------------------------------
    def _same_pattern(self, K) -> bool:
        if self._ptr is None:
            return False
        if K.indptr is self._ptr and K.indices is self._ind:
            return True
        return (K.shape[0] == self.n and K.indices.shape == self._ind.shape
                and np.array_equal(K.indptr, self._ptr) and np.array_equal(K.indices, self._ind))

    def _remember_pattern(self, K):
        self.n = K.shape[0]
        self._ptr, self._ind = K.indptr, K.indices

    # -- interface -----------------------------------------------------------------------
    def analyse(self, K):
        """Symbolic analysis (ordering) for the pattern of ``K``."""
        raise NotImplementedError

    def factor(self, K):
        """Numeric factorisation of ``K`` (analyses first if its pattern is new)."""
        raise NotImplementedError

    def solve(self, b) -> np.ndarray:
        """Solve ``K x = b`` with the last factorisation; ``b`` (n,) or (n, k)."""
        raise NotImplementedError

    def factor_solve(self, K, b) -> np.ndarray:
        self.factor(K)
        return self.solve(b)

    def release(self):
        """Free the factorisation."""
        self._factored = False

    def _check_b(self, b):
        if not self._factored:
            raise LinearSolverError("solve() called before factor()")
        b = np.asarray(b, dtype=float)
        if b.shape[0] != self.n:
            raise LinearSolverError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        return b

    @staticmethod
    def _check_x(x):
        if not np.all(np.isfinite(x)):
            raise LinearSolverError("the linear solve produced non-finite values: the stiffness "
                                    "matrix is singular (check that the model is constrained)")
        return x


# ----------------------------------------------------------------------------------------
class PardisoSolver(LinearSolver):
    """MKL PARDISO with explicit phases (see module docstring)."""

    name = "pardiso"

    def __init__(self, symmetric=True, threads=None, mtype=None, iparm=None, msglvl=0,
                 on_perturbed="ignore"):
        super().__init__(symmetric)
        if on_perturbed not in ("ignore", "warn", "raise"):
            raise ValueError("on_perturbed must be 'ignore', 'warn' or 'raise'")
        # FEBio carries on with perturbed pivots (models held only by contact rely on it)
        self.on_perturbed = on_perturbed
        self.mtype = int(mtype) if mtype is not None else (-2 if symmetric else 11)
        if self.mtype in (2, -2) and not symmetric:
            raise LinearSolverError(f"PARDISO mtype {self.mtype} is for symmetric matrices")
        # MKL's pardiso is called directly (pypardiso's solve()/factorize() re-hash or copy
        # the matrix on every call and redo analysis+factorisation whenever values change)
        self._lib, self._pardiso, self._pt_type = _pardiso_lib()
        self.pt = np.zeros(64, dtype=self._pt_type[1])  # MKL's handle, kept between calls
        self.iparm = np.zeros(64, dtype=np.int32)
        try:
            init = self._lib.pardisoinit
            init.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32), ctypes.c_void_p]
            init.restype = None
            init(self.pt.ctypes.data, ctypes.byref(ctypes.c_int32(self.mtype)),
                 self.iparm.ctypes.data)
        except AttributeError:  # pragma: no cover - every mkl_rt has pardisoinit
            self.iparm[0] = 0
        if self.iparm[0] == 1:
            self.iparm[1] = 2      # METIS nested dissection ordering
            self.iparm[34] = 1     # zero-based ia/ja: pass scipy's arrays without copying
            self.iparm[17] = -1    # report nnz in factors
        self._zero_based = bool(self.iparm[34] == 1)
        for k, v in (iparm or {}).items():
            self.iparm[int(k)] = int(v)
        self.msglvl = int(msglvl)
        if threads is None and os.environ.get("FEBKIT_THREADS"):
            threads = int(os.environ["FEBKIT_THREADS"])
        self.threads = threads
        self._ia = self._ja = None
        self._a = None
        self._upper_idx = None
        self._analysed = False
        self._perm = None            # the fill-reducing ordering of the last analysis
        self._fresh_fill = None      # factor nnz of the last analysis with a fresh ordering

    #: a grown pattern (contact) is analysed with the previous ordering as long as the
    #: factor stays within this factor of the fill of the last fresh (METIS) ordering
    REUSE_FILL = 1.1

    # -- low level -----------------------------------------------------------------------
    #: below this many equations PARDISO runs single-threaded unless ``threads`` /
    #: FEBKIT_THREADS say otherwise: on these sizes a second thread gains little on an idle
    #: 2-core machine and loses 30–40 % when other jobs share it (measured on fi04, 3.5k eqs,
    #: with MKL's OpenMP layer). On the oneTBB layer (:func:`_select_threading_layer`, the
    #: default where the mkl wheel provides it) MKL ignores these counts: there fi04 took
    #: 1.52 s against 1.69 s (bench.py, median of 3), no small problem took longer
    SMALL_N = 20000

    def _set_threads(self):
        threads = self.threads
        if threads is None:
            # 0 = MKL's default for the PARDISO domain
            threads = 1 if (self.n or 0) < self.SMALL_N else 0
        for fname in ("MKL_Domain_Set_Num_Threads", "mkl_domain_set_num_threads"):
            f = getattr(self._lib, fname, None)
            if f is not None:
                f.argtypes = [ctypes.c_int, ctypes.c_int]
                f(int(threads), 4)  # MKL_DOMAIN_PARDISO = 4
                return
        if self.threads is None:
            return
        f = getattr(self._lib, "MKL_Set_Num_Threads", None)
        if f is not None:
            f.argtypes = [ctypes.c_int]
            f(int(self.threads))

    def _call(self, phase, a, b=None, x=None, nrhs=1):
        err = ctypes.c_int32(0)
        i32p = ctypes.POINTER(ctypes.c_int32)
        f64p = ctypes.POINTER(ctypes.c_double)
        if b is None:
            b = np.zeros(1)
            x = np.zeros(1)
        perm = self._perm if self._perm is not None else np.zeros(1, dtype=np.int32)
        self._pardiso(self.pt.ctypes.data_as(ctypes.POINTER(self._pt_type[0])),
                      ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(1)),
                      ctypes.byref(ctypes.c_int32(self.mtype)),
                      ctypes.byref(ctypes.c_int32(phase)),
                      ctypes.byref(ctypes.c_int32(self.n)),
                      a.ctypes.data_as(f64p), self._ia.ctypes.data_as(i32p),
                      self._ja.ctypes.data_as(i32p), perm.ctypes.data_as(i32p),
                      ctypes.byref(ctypes.c_int32(nrhs)), self.iparm.ctypes.data_as(i32p),
                      ctypes.byref(ctypes.c_int32(self.msglvl)),
                      b.ctypes.data_as(f64p), x.ctypes.data_as(f64p), ctypes.byref(err))
        if err.value != 0:
            what = {11: "analysis", 12: "analysis+factorization", 22: "factorization",
                    33: "solve"}.get(phase, f"phase {phase}")
            msg = _PARDISO_ERRORS.get(err.value, "unknown error")
            raise LinearSolverError(f"PARDISO {what} failed with error {err.value}: {msg}")

    def _values(self, K):
        """Data array in PARDISO's layout (for the symmetric types the upper-triangle storage
        of :func:`symmetric_triangle`)."""
        if self._upper_idx is None:
            # a private copy: PARDISO reads it again in the solve phase (iterative
            # refinement), and callers re-assemble into their data arrays in place
            a = np.array(K.data, dtype=np.float64, order="C", copy=True)
        else:
            a = np.ascontiguousarray(K.data[self._upper_idx], dtype=np.float64)
        if self._aug is not None:
            full = np.zeros(self._aug[1])
            full[self._aug[0]] = a
            a = full
        return a

    # -- interface -----------------------------------------------------------------------
    def analyse(self, K):
        K = _check_square_csr(K)
        t0 = time.perf_counter()
        if self._analysed:
            self._release_internal()
        self._remember_pattern(K)
        n = K.shape[0]
        if n == 0:
            raise LinearSolverError("the matrix has no equations")
        if self.mtype in (2, -2):
            self._upper_idx, ptr, ind = symmetric_triangle(K)
        else:
            self._upper_idx = None
            ptr, ind = K.indptr, K.indices
        self._aug = None
        if self.mtype in (2, -2):
            # PARDISO needs every diagonal entry stored for the symmetric types: add explicit
            # zeros where the pattern has none (FE patterns always have them)
            first = np.where(np.diff(ptr) > 0, ind[np.minimum(ptr[:-1], max(len(ind) - 1, 0))],
                             -1)
            missing = np.flatnonzero(first != np.arange(n))
            if len(missing):
                U = sp.csr_matrix((np.ones(len(ind)), ind, ptr), shape=(n, n))
                D = sp.csr_matrix((np.full(len(missing), 2.0), (missing, missing)), shape=(n, n))
                S = (U + D).tocsr()
                S.sort_indices()
                self._aug = (np.flatnonzero(S.data != 2.0), len(S.data))
                ptr, ind = S.indptr, S.indices
        if np.any(np.diff(ptr) == 0):
            r = int(np.flatnonzero(np.diff(ptr) == 0)[0])
            raise LinearSolverError(f"the matrix is singular: row {r} is empty")
        off = 0 if self._zero_based else 1
        self._ia = np.ascontiguousarray(ptr, dtype=np.int32) + off if off else \
            np.ascontiguousarray(ptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(ind, dtype=np.int32) + off if off else \
            np.ascontiguousarray(ind, dtype=np.int32)
        self._a = self._values(K)
        self._set_threads()
        self._order_and_analyse(n)
        self._analysed = True
        self._factored = False
        self.stats["analyses"] += 1
        self.stats["t_analyse"] += time.perf_counter() - t0
        self.stats["factor_nnz"] = int(self.iparm[17])

    def _order_and_analyse(self, n):
        """Phase 11. METIS's nested dissection dominates it on the contact models (the
        knee: 95 ms of an analysis, 24 ms for a factorisation), and a contact pattern only
        grows by a few couplings at a time, so a re-analysis of the same equations reuses the
        previous ordering (``iparm[4] = 1``) unless the fill then exceeds ``REUSE_FILL`` times
        that of the last fresh ordering (``iparm[4] = 2`` returns METIS's permutation)."""
        if self._perm is not None and len(self._perm) == n and self._fresh_fill:
            self.iparm[4] = 1
            self.iparm[17] = -1
            self._call(11, self._a)
            self.iparm[4] = 0
            if self.iparm[17] <= self.REUSE_FILL * self._fresh_fill:
                return
            self._call(-1, self._a)
        self._perm = np.zeros(n, dtype=np.int32)
        self.iparm[4] = 2
        self.iparm[17] = -1
        self._call(11, self._a)
        self.iparm[4] = 0
        self._fresh_fill = int(self.iparm[17])
        self.stats["orderings"] += 1

    def factor(self, K):
        K = _check_square_csr(K)
        if not (self._analysed and self._same_pattern(K)):
            self.analyse(K)
        t0 = time.perf_counter()
        self._a = self._values(K)
        if not np.all(np.isfinite(self._a)):
            raise LinearSolverError("the stiffness matrix has non-finite entries")
        self._set_threads()
        self._factored = False
        self._call(22, self._a)
        self._factored = True
        self.stats["factorizations"] += 1
        self.stats["t_factor"] += time.perf_counter() - t0
        self.stats["perturbed_pivots"] = int(self.iparm[13])
        if self.iparm[13] and self.on_perturbed != "ignore":
            msg = (f"PARDISO perturbed {int(self.iparm[13])} pivot(s): the stiffness matrix is "
                   "singular or nearly so (check the boundary conditions)")
            if self.on_perturbed == "raise":
                self._factored = False
                raise LinearSolverError(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
        if self.mtype in (-2, 2):
            self.stats["positive"] = int(self.iparm[21])
            self.stats["negative"] = int(self.iparm[22])
        self.stats["peak_memory_kb"] = int(max(self.iparm[14], self.iparm[15] + self.iparm[16]))

    def solve(self, b):
        b = self._check_b(b)
        t0 = time.perf_counter()
        nrhs = 1 if b.ndim == 1 else b.shape[1]
        bf = np.asfortranarray(b)
        x = np.zeros_like(bf, order="F")
        self._set_threads()
        self._call(33, self._a, bf, x, nrhs)
        self.stats["solves"] += 1
        self.stats["t_solve"] += time.perf_counter() - t0
        return self._check_x(np.ascontiguousarray(x))

    def solve_transpose(self, b):
        """Aᵀ x = b (iparm[11] = 2); symmetric types need no transpose."""
        if self.mtype in (1, 2, -2):
            return self.solve(b)
        old = self.iparm[11]
        self.iparm[11] = 2
        try:
            return self.solve(b)
        finally:
            self.iparm[11] = old

    def _release_internal(self):
        if self._analysed and self._ia is not None:
            try:
                self._call(-1, self._a if self._a is not None else np.zeros(1))
            except Exception:
                pass
        self._analysed = False
        self._factored = False

    def release(self):
        """Free PARDISO's memory (the next factor() analyses again)."""
        self._release_internal()
        self._ptr = self._ind = None

    def __del__(self):
        try:
            self._release_internal()
        except Exception:
            pass


# ----------------------------------------------------------------------------------------
class ScipySolver(LinearSolver):
    """SuperLU via ``scipy.sparse.linalg.splu``."""

    name = "scipy"

    def __init__(self, symmetric=True, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=None,
                 threads=None):
        super().__init__(symmetric)
        self.permc_spec = permc_spec
        if diag_pivot_thresh is None:
            diag_pivot_thresh = 0.001 if symmetric else 1.0
        self.diag_pivot_thresh = diag_pivot_thresh
        self._lu = None

    def analyse(self, K):
        # SuperLU orders and factors in one call; remember the pattern only
        K = _check_square_csr(K)
        self._remember_pattern(K)
        self.stats["analyses"] += 1

    def factor(self, K):
        from scipy.sparse.linalg import splu

        K = _check_square_csr(K)
        if not self._same_pattern(K):
            self.analyse(K)
        if not np.all(np.isfinite(K.data)):
            raise LinearSolverError("the stiffness matrix has non-finite entries")
        t0 = time.perf_counter()
        A = (_symmetric_full(K) if self.symmetric else K).tocsc()
        opts = dict(SymmetricMode=True) if self.symmetric else {}
        self._lu = None
        self._factored = False
        try:
            self._lu = splu(A, permc_spec=self.permc_spec,
                            diag_pivot_thresh=self.diag_pivot_thresh, options=opts)
        except RuntimeError as exc:
            raise LinearSolverError(f"SuperLU factorization failed: {exc} (the stiffness "
                                    "matrix is singular: check the boundary conditions)") from exc
        except MemoryError as exc:
            raise LinearSolverError("SuperLU ran out of memory; use the pardiso back end") from exc
        self._factored = True
        self.stats["factorizations"] += 1
        self.stats["t_factor"] += time.perf_counter() - t0
        self.stats["factor_nnz"] = int(self._lu.L.nnz + self._lu.U.nnz)

    def solve(self, b):
        b = self._check_b(b)
        t0 = time.perf_counter()
        x = self._lu.solve(np.ascontiguousarray(b))
        self.stats["solves"] += 1
        self.stats["t_solve"] += time.perf_counter() - t0
        return self._check_x(x)

    def solve_transpose(self, b):
        """Aᵀ x = b with the same LU factors."""
        b = self._check_b(b)
        return self._check_x(self._lu.solve(np.ascontiguousarray(b), trans="T"))

    def release(self):
        self._lu = None
        self._factored = False


class ScipyFactorizedSolver(ScipySolver):
    """``scipy.sparse.linalg.factorized`` (UMFPACK if scikit-umfpack is installed)."""

    name = "scipy-factorized"

    def factor(self, K):
        from scipy.sparse.linalg import factorized

        K = _check_square_csr(K)
        if not self._same_pattern(K):
            self.analyse(K)
        if not np.all(np.isfinite(K.data)):
            raise LinearSolverError("the stiffness matrix has non-finite entries")
        t0 = time.perf_counter()
        A = _symmetric_full(K) if self.symmetric else K
        self._factored = False
        try:
            self._lu = factorized(A.tocsc())
        except RuntimeError as exc:
            raise LinearSolverError(f"factorization failed: {exc} (the stiffness matrix is "
                                    "singular: check the boundary conditions)") from exc
        self._factored = True
        self.stats["factorizations"] += 1
        self.stats["t_factor"] += time.perf_counter() - t0

    def solve(self, b):
        b = self._check_b(b)
        t0 = time.perf_counter()
        if b.ndim == 1:
            x = self._lu(b)
        else:
            x = np.column_stack([self._lu(b[:, j]) for j in range(b.shape[1])])
        self.stats["solves"] += 1
        self.stats["t_solve"] += time.perf_counter() - t0
        return self._check_x(x)

    def solve_transpose(self, b):
        if self.symmetric:
            return self.solve(b)
        raise LinearSolverError("the 'scipy-factorized' solver cannot solve with the transpose",
                                expected="linear solver 'pardiso' or 'scipy' for Broyden")
