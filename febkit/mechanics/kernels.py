"""Fused element kernels (numba): kinematics + material + internal force + tangent in one pass
per element, parallel over the elements of a block.

This is an optional fast path of :mod:`febkit.mechanics.domains`; the numpy implementation
there is the reference and is used automatically when numba is not installed, when the
material has no kernel here, or when ``FEBKIT_KERNELS=numpy`` is set. The
kernel gives the same fe / Ke / σ as the reference to round-off (tests/test_kernels.py).

Supported materials (exact classes): neo-Hookean, isotropic elastic, coupled Mooney-Rivlin,
Mooney-Rivlin (uncoupled), trans iso Mooney-Rivlin, Ogden (uncoupled) and Ogden
unconstrained (principal stretches from LAPACK's symmetric eigensolver, as numpy's eigh) — in
the standard (elastic-solid) and, for the uncoupled ones, the three-field (mean dilatation)
domain, on any solid element type.

Threads: numba's thread count is set from ``FEBKIT_THREADS`` when given (else numba's
default, the number of cores). Compiled code is cached on disk (``cache=True``), so only the
first run on a machine pays the compilation (1–2 min on the 2-core test machine; later
processes load it in ~0.5 s).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["available", "material_spec", "evaluate_block", "element_colors", "scatter_add"]

_STATE = {"tried": False, "ok": False, "fn": None}

#: elements per batch of the compiled kernel (``_kernels_numba._BATCH``)
BATCH = 64

# material codes
NEO_HOOKEAN, ISO_ELASTIC, COUPLED_MR, MOONEY_RIVLIN, TIMR, OGDEN, OGDEN_UNCONSTRAINED = range(7)


def material_spec(material):
    """``(code, params (float64 array), uncoupled)`` for a material with a kernel, else None."""
    from .materials.isotropic_elastic import IsotropicElastic
    from .materials.mooney_rivlin import CoupledMooneyRivlin, MooneyRivlin
    from .materials.neo_hookean import NeoHookean
    from .materials.ogden import Ogden, OgdenUnconstrained
    from .materials.trans_iso_mooney_rivlin import TransIsoMooneyRivlin

    t = type(material)
    m = material
    if t is NeoHookean:
        return NEO_HOOKEAN, np.array([m.lam, m.mu]), False
    if t is IsotropicElastic:
        return ISO_ELASTIC, np.array([m.lam, m.mu]), False
    if t is CoupledMooneyRivlin:
        return COUPLED_MR, np.array([m.c1, m.c2, m.k]), False
    if t is MooneyRivlin:
        return MOONEY_RIVLIN, np.array([m.c1, m.c2, 0, 0, 0, 0, 0, m.k, m.pressure_model],
                                       dtype=float), True
    if t is Ogden or t is OgdenUnconstrained:
        p = np.zeros(21)
        p[9:15] = [getattr(m, f"c{i}") for i in range(1, 7)]
        p[15:21] = [getattr(m, f"m{i}") for i in range(1, 7)]
        if t is Ogden:
            p[7], p[8] = m.k, m.pressure_model
            return OGDEN, p, True
        p[0] = m.cp
        return OGDEN_UNCONSTRAINED, p, False
    if t is TransIsoMooneyRivlin:
        return TIMR, np.array([m.c1, m.c2, m._c3, m.c4, m.c5, m.lam_max, m._c6, m.k,
                               m.pressure_model], dtype=float), True
    return None


def _wanted() -> bool:
    return os.environ.get("FEBKIT_KERNELS", "auto").strip().lower() not in ("numpy", "off", "0",
                                                                             "no", "false")


def load_compiled(build, what: str):
    """``build()`` (which imports a numba module, compiles or loads it and checks it), or None
    when numba is not importable — or, with a warning naming ``what``, when it fails here."""
    try:
        return build()
    except ImportError:
        return None
    except Exception as exc:  # a numba that does not work here: say so, use numpy
        import warnings

        warnings.warn(f"febkit: {what} unavailable ({type(exc).__name__}: "
                      f"{str(exc).splitlines()[0][:200]}); using the numpy implementation",
                      RuntimeWarning, stacklevel=3)
        return None


def available() -> bool:
    """True if the numba kernels can be used (numba importable, not disabled)."""
    if not _wanted():
        return False
    if not _STATE["tried"]:
        _STATE["tried"] = True
        _STATE["fn"] = load_compiled(_build, "numba kernels")
        _STATE["ok"] = _STATE["fn"] is not None
    return _STATE["ok"]


def evaluate_block(code, params, dN, w, J0inv, detJ0, V, x, a0, lam, three_field, stiffness,
                   buffers=None, assemble=None):
    """Run the fused kernel. Returns ``(fe, Ke or None, sigma, J, Jbar, p)`` (Jbar/p are
    (ne,) arrays, meaningful for the three-field domain only). ``buffers``: a dict in which
    the fe, Ke, sigma and J arrays are kept and reused by the next call with the same
    shapes (saves allocating — and the kernel first touching — ~0.5 GB per reformation on
    a 100k-element block); the arrays returned are then overwritten by that call.

    ``assemble`` (with ``stiffness``): a :class:`febkit.solver.assembly.UpperTarget`; the
    stiffness is then added straight into its upper-triangle storage (``kernel_assemble``)
    and the Ke returned holds only the matrices of its ``kept`` elements, in that order."""
    fn = _STATE["fn"]
    ne, nn, _ = x.shape
    nq = dN.shape[0]

    def out(name, shape):
        a = buffers.get(name) if buffers is not None else None
        if a is None or a.shape != shape:
            a = np.empty(shape)
            if buffers is not None:
                buffers[name] = a
        return a

    fe = out("fe", (ne, 3 * nn))
    if stiffness and assemble is not None:
        Ke = out("Ke_kept", (len(assemble.kept), 3 * nn, 3 * nn))
    else:
        Ke = out("Ke", (ne, 3 * nn, 3 * nn)) if stiffness else np.empty((1, 1, 1))
    sigma = out("sigma", (ne, nq, 3, 3))
    J = out("J", (ne, nq))
    Jbar = np.empty(ne)
    p = np.empty(ne)
    if a0 is None:
        a0 = np.zeros((1, 1, 3))
    c = np.ascontiguousarray
    args = (int(code), c(params, dtype=np.float64), c(dN, dtype=np.float64),
            c(w, dtype=np.float64), c(J0inv), c(detJ0), c(V), c(x, dtype=np.float64),
            c(a0, dtype=np.float64), c(lam), bool(three_field), bool(stiffness),
            fe, Ke, sigma, J, Jbar, p)
    if stiffness and assemble is not None:
        a = assemble
        _STATE["assemble"](*args, a.mu, a.out, a.keep, a.chunk, a.order, a.starts)
    else:
        fn(*args)
    return fe, (Ke if stiffness else None), sigma, J, Jbar, p


def element_colors(lm, chunk=None):
    """``(chunk, order, starts)`` — the elements of ``lm`` (ne, nd) cut into consecutive
    chunks of ``chunk`` elements (default: about 16 chunks per thread, at least 256
    elements), the chunks grouped by a greedy colouring in which no two chunks of one colour
    share an equation (``order[starts[c]:starts[c+1]]`` are the chunks of colour c) — or
    None without the kernels or when more than 63 colours would be needed."""
    if not available():
        return None
    lm = np.ascontiguousarray(lm, dtype=np.int64)
    if lm.shape[0] == 0:
        return None
    if chunk is None:
        import numba
        chunk = max(256, -(-lm.shape[0] // (16 * numba.get_num_threads())))
        # whole element batches of the kernel, so that the kernel can assemble in the same
        # chunks (kernel_assemble) and add up in the same order as this scatter
        chunk = -(-chunk // BATCH) * BATCH
    color, nc = _STATE["colors"](lm, int(chunk), 63)
    if nc < 0:
        return None
    order = np.argsort(color, kind="stable").astype(np.int64)
    starts = np.searchsorted(color[order], np.arange(nc + 1)).astype(np.int64)
    return int(chunk), order, starts


def scatter_add(m, Ke, out, rows=None, colors=None, via=None) -> bool:
    """``out[m[i]] += Ke[rows[i]]`` (rows None: ``Ke[i]``; positions ≥ len(out) dropped) with
    the compiled loop — in parallel over the elements of one colour at a time when
    ``colors`` (from :func:`element_colors` of the map's elements) is given. ``via``: the
    positions are mapped through it first (``out[via[m[i]]]``; positions ≥ len(via)
    dropped). Returns False (doing nothing) when the kernels are unavailable or the arrays
    do not fit it."""
    if not available():
        return False
    if (Ke.dtype != np.float64 or out.dtype != np.float64 or not Ke.flags.c_contiguous
            or not m.flags.c_contiguous or not out.flags.c_contiguous or m.dtype.kind != "i"):
        return False
    via = np.zeros(0, m.dtype) if via is None else np.ascontiguousarray(via, dtype=m.dtype)
    if colors is not None:
        r = np.zeros(0, np.int64) if rows is None else np.ascontiguousarray(rows, np.int64)
        _STATE["scatter_colored"](m, Ke, r, colors[0], colors[1], colors[2], via, out)
        return True
    if rows is not None:
        return False
    _STATE["scatter"](m, Ke, via, out)
    return True


def block_positions(indptr, indices, lm, dump, dtype):
    """``(positions, number missing)``: the (ne, nd, nd) positions of the couplings of the
    element blocks ``lm`` (ne, nd) in a CSR structure with sorted column indices (``dump`` for
    negative equations, −1 for a coupling not in the structure; ``dtype`` signed), or None
    without the kernels (compiled: a binary search per row instead of a global search over
    all stored entries — the contact pattern is looked up at every change of the contact
    set)."""
    if not available():
        return None
    lm = np.ascontiguousarray(lm, dtype=np.int64)
    out = np.empty(lm.shape + (lm.shape[1],), dtype=dtype)
    nmiss = _STATE["positions"](np.ascontiguousarray(indptr), np.ascontiguousarray(indices), lm,
                                int(dump), out)
    return out, int(nmiss)


def rigid_condense(Ke, rows, pos, coef, W):
    """(nr, W, W) Tᵀ Ke[rows[e]] T per element row e, T given sparsely: coef[e, i, a] in
    column pos[e, i, a] (≥ W: none) of node DOF i's row (see
    :meth:`febkit.solver.dofs.BlockMap.rig_matrix`), or None without the kernels or when the
    arrays do not fit them."""
    if not available() or Ke.dtype != np.float64:
        return None
    out = np.empty((len(rows), W, W))
    _STATE["condense"](np.ascontiguousarray(Ke), np.ascontiguousarray(rows, np.int64),
                       np.ascontiguousarray(pos, np.int64), np.ascontiguousarray(coef), out)
    return out


def set_threads(n: int | None = None) -> None:
    """Set numba's thread count (FEBKIT_THREADS when n is None; nothing if unset)."""
    if n is None:
        v = os.environ.get("FEBKIT_THREADS")
        if not v:
            return
        n = int(v)
    import numba

    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


# ---------------------------------------------------------------------------------------------
def _build():
    from . import _kernels_numba as nb

    set_threads()
    assert nb._BATCH == BATCH
    # make sure the library actually compiles/loads here (raises otherwise)
    _smoke(nb.kernel)
    _STATE["scatter"] = nb.scatter_add
    _STATE["assemble"] = nb.kernel_assemble
    _STATE["scatter_colored"] = nb.scatter_add_colored
    _STATE["colors"] = nb.chunk_colors
    _STATE["positions"] = nb.block_positions
    _STATE["condense"] = nb.rigid_condense
    return nb.kernel


def _smoke(kernel):
    dN = np.zeros((1, 4, 3))
    dN[0, 1:, :] = np.eye(3)
    dN[0, 0, :] = -1.0
    x = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]])
    J0inv = np.eye(3)[None, None].copy()
    for code, mp in ((0, np.array([1.0, 1.0])), (3, np.array([1.0, 0.5, 0, 0, 0, 0, 0, 10, 0]))):
        for tf in (False, True):
            for st in (False, True):
                kernel(code, mp, dN, np.ones(1), J0inv, np.ones((1, 1)), np.ones(1), x,
                       np.zeros((1, 1, 3)), np.zeros(1), tf, st, np.empty((1, 12)),
                       np.empty((1, 12, 12)) if st else np.empty((1, 1, 1)),
                       np.empty((1, 1, 3, 3)), np.empty((1, 1)), np.empty(1), np.empty(1))
