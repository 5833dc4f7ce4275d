"""Global sparse pattern and scatter maps for assembling element arrays.

The pattern (a CSR structure with sorted column indices and every diagonal entry present) is
built once per model from the element equation arrays, together with one precomputed *scatter
map* per element block: ``map[e, i, j]`` is the position in the CSR ``data`` array that
``Ke[e, i, j]`` adds into (or ``nnz``, a dump slot, when row or column is not an equation).
Every assembly is then a single ``np.bincount`` over flat arrays — no COO→CSR conversion.

Conventions
-----------
* ``lm[e, i]`` is the global equation number of element dof ``i`` or a negative number for a
  dof that is not an equation (fixed, or anything the caller handles itself).  The solver loop
  is expected to give prescribed dofs their own equation numbers (FEBio does, semantics §3.2)
  and to use :class:`PrescribedEquations` after assembly.
* The fast path needs ``lm`` laid out node by node (``lm[e, a*g + d]`` = dof d of the element's
  a-th node, g dofs per node, same g for all blocks), each node's equations increasing with d,
  and the equations of different nodes not interleaved (true for FEBio's numbering: node by
  node, dof by dof).  The builder checks this; any other ``lm`` is still handled exactly, only
  more slowly (one dof per "node").
* Patterns are immutable.  Contact changes the pattern: build a new one with
  :meth:`SparsePattern.union` (element blocks keep their index, the new couplings are added as
  more blocks and/or loose ``(rows, cols)`` pairs); the element maps are remapped, not rebuilt.
* A symmetric solver factors the upper triangle only (:func:`febkit.solver.linear.
  symmetric_triangle`). :class:`UpperLayout` assembles that triangle directly — a full
  element matrix through the scatter map and a position map (the entries of the lower
  triangle dropped), or, from the compiled kernel, only each element matrix's own upper
  triangle (:class:`UpperTarget`: half the additions, and the element matrices are never
  stored). Either way each stored entry receives the same terms in the same order as when
  the full matrix is assembled and its upper triangle taken, so the factored matrix is the
  same bit for bit.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SparsePattern", "UpperLayout", "UpperTarget", "PrescribedEquations",
           "assemble_vector"]


def _as_lm(lm) -> np.ndarray:
    a = np.asarray(lm)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise ValueError(f"an lm array must have shape (n_elements, n_element_dofs), got {a.shape}")
    return a.astype(np.int64, copy=False)


_FAST_UFUNC_AT = tuple(int(v) for v in np.__version__.split(".")[:2]) >= (1, 25)


def assemble_vector(lm, fe, n: int, out=None) -> np.ndarray:
    """Assemble element vectors into a global vector.

    Parameters
    ----------
    lm : (ne, nd) int — equation numbers, negative = not an equation (skipped).
    fe : (ne, nd) float — element vectors.
    n : number of equations.
    out : optional (n,) array to accumulate into (returned).
    """
    lm = _as_lm(lm)
    fe = np.asarray(fe, dtype=float).reshape(lm.shape)
    # np.add.at adds in element order, as bincount does (the same sums to the bit); since
    # numpy 1.25 it runs 3-7x faster than bincount with its masked copies (2.4M entries:
    # 10 vs 30-70 ms), before that much slower
    if not _FAST_UFUNC_AT:
        ok = lm >= 0
        r = np.bincount(lm[ok], weights=fe[ok], minlength=n)
    else:
        r = np.zeros(n)
        if lm.size and lm.min() >= 0:
            np.add.at(r, lm.ravel(), fe.ravel())
        else:
            ok = lm >= 0
            np.add.at(r, lm[ok], fe[ok])
    if out is None:
        return r
    out += r
    return out


def _group_info(blocks, n, g):
    """Check that every block's lm is node-structured with g dofs per node; return
    ``(NE, EN, L_l)`` — the node equation table (NN, g), per block the element node numbers
    (ne, nn) (-1 for a node without equations) and the reshaped lm (ne, nn, g) — or None.
    A node is identified by its smallest equation."""
    keys_l, L_l = [], []
    big = np.iinfo(np.int64).max
    for lm in blocks:
        ne, nd = lm.shape
        if nd % g:
            return None
        L = lm.reshape(ne, nd // g, g)
        if g > 1:
            Lv = np.where(L >= 0, L, -1)
            # strictly increasing equations within a node (ignoring non-equations)
            prev = np.maximum.accumulate(Lv, axis=2)
            if np.any((Lv[:, :, 1:] >= 0) & (Lv[:, :, 1:] <= prev[:, :, :-1])):
                return None
            key = np.where(L >= 0, L, big).min(axis=2)
            key[key == big] = -1
        else:
            key = np.where(L[:, :, 0] >= 0, L[:, :, 0], -1)
        keys_l.append(key)
        L_l.append(L)
    T = np.full((n, g), -1, dtype=np.int64)
    for key, L in zip(keys_l, L_l):
        has = key >= 0
        T[key[has]] = L[has]
    if g > 1:
        # every occurrence of a node carries the same equations ...
        for key, L in zip(keys_l, L_l):
            has = key >= 0
            if not np.array_equal(T[key[has]], L[has]):
                return None
    marker = np.zeros(n, dtype=bool)
    for key in keys_l:
        marker[key[key >= 0]] = True
    node_keys = np.flatnonzero(marker)
    NE = T[node_keys]  # (NN, g)
    if g > 1 and len(node_keys):
        # ... no equation belongs to two nodes ...
        e = NE[NE >= 0]
        if len(e) and np.bincount(e, minlength=n).max() > 1:
            return None
        # ... and nodes' equation ranges do not interleave, so (node, dof) order == eq order
        mx = NE.max(axis=1)
        if np.any(mx[:-1] >= node_keys[1:]):
            return None
    node_of_key = np.cumsum(marker) - 1
    EN = [np.where(key >= 0, node_of_key[np.maximum(key, 0)], -1) for key in keys_l]
    return NE, EN, L_l


class SparsePattern:
    """A square CSR sparsity pattern with scatter maps for element blocks.

    Attributes
    ----------
    n : number of equations.
    indptr : (n+1,) int32; indices : (nnz,) int32 — canonical CSR (sorted, no duplicates,
        diagonal present in every row).
    nnz : number of stored entries.
    nblocks : number of element blocks (``block`` arguments index them in creation order).
    dofs_per_node : the g used by the fast path (1 if lm was not node-structured).
    """

    def __init__(self, n, indptr, indices, block_lms, block_maps, dofs_per_node=1):
        self.n = int(n)
        self.indptr = indptr
        self.indices = indices
        self.nnz = int(indices.shape[0])
        self._lms = block_lms
        self._maps = block_maps
        self.dofs_per_node = dofs_per_node
        self._rows = None
        self._upper = None
        self._diag = None
        self._colors = {}         # block -> (order, starts) for the parallel scatter, or None
        self._keys = None         # (nnz,) row·n + column, sorted (for with_blocks)
        self._upper_layout = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_elements(cls, blocks, n=None, pairs=None, dofs_per_node="auto",
                      chunk=20000, index_dtype=np.int32) -> "SparsePattern":
        """Build the pattern of element blocks (and optional extra couplings).

        Parameters
        ----------
        blocks : list of (ne, nd) int arrays ``lm`` (see module conventions).
        n : number of equations (default: largest equation in blocks/pairs + 1).
        pairs : optional ``(rows, cols)`` int arrays of extra couplings (both (r,c) and (c,r)
            should be given for a symmetric structure; they are added as given).
        dofs_per_node : g for the fast path, or ``"auto"`` (tries 3, 6, 2, then 1).
        chunk : elements processed at a time when building maps (bounds temporary memory).
        index_dtype : dtype of the scatter maps; ``np.int32`` (default: half the memory of
            int64 at the same speed — 0.066 vs 0.068 s to scatter 99 452 hex8 matrices) or
            ``np.int64``; int64 anyway when the positions would not fit in int32.
        """
        blocks = [_as_lm(b) for b in blocks]
        if n is None:
            n = 0
            for b in blocks:
                if b.size:
                    n = max(n, int(b.max()) + 1)
            if pairs is not None:
                for a in pairs:
                    a = np.asarray(a)
                    if a.size:
                        n = max(n, int(a.max()) + 1)
        n = int(n)
        for b in blocks:
            if b.size and b.max() >= n:
                raise ValueError(f"lm holds equation {int(b.max())} >= n = {n}")
        itype = np.dtype(index_dtype)
        cands = [dofs_per_node] if dofs_per_node != "auto" else [3, 6, 2, 1]
        info = None
        for g in cands:
            info = _group_info(blocks, n, int(g))
            if info is not None:
                break
        if info is None:  # requested g did not fit: exact generic path
            g = 1
            info = _group_info(blocks, n, 1)
        NE, EN, L_l = info
        g = NE.shape[1]
        NN = NE.shape[0]

        # node graph by a sparse product E E^T (E: node x element incidence)
        rows_l, cols_l, off = [], [], 0
        for en in EN:
            ne, nn = en.shape
            ok = en >= 0
            rows_l.append(en[ok])
            cols_l.append(np.broadcast_to(np.arange(off, off + ne)[:, None], en.shape)[ok])
            off += ne
        if NN and off:
            r = np.concatenate(rows_l)
            c = np.concatenate(cols_l)
            E = sp.csr_matrix((np.ones(len(r), dtype=np.float32), (r, c)), shape=(NN, off))
            G = (E @ E.T).tocsr()
            G.sort_indices()
            gptr = G.indptr.astype(np.int64)
            gidx = G.indices.astype(np.int64)
        else:
            gptr = np.zeros(NN + 1, dtype=np.int64)
            gidx = np.zeros(0, dtype=np.int64)
        nnzN = len(gidx)
        grow = np.repeat(np.arange(NN, dtype=np.int64), np.diff(gptr))

        nvalid = (NE >= 0).sum(axis=1)  # equations per node
        colfree = nvalid[gidx]
        excl_ext = np.zeros(nnzN + 1, dtype=np.int64)  # exclusive prefix over the node graph
        np.cumsum(colfree, out=excl_ext[1:])
        nodeprefix = excl_ext[:-1] - excl_ext[gptr[grow]]  # offset of node B inside row A
        rowfree = excl_ext[gptr[1:]] - excl_ext[gptr[:-1]]  # row length of node A's rows

        # equation rows: every equation of node A gets node A's column list
        node_of_eq = np.full(n, -1, dtype=np.int64)
        vmask = NE >= 0
        allvalid = bool(vmask.all())
        if allvalid:
            node_of_eq[NE.ravel()] = np.repeat(np.arange(NN), g)
        else:
            node_of_eq[NE[vmask]] = np.broadcast_to(np.arange(NN)[:, None], NE.shape)[vmask]
        covered = node_of_eq >= 0
        rowlen = np.zeros(n, dtype=np.int64)
        rowlen[covered] = rowfree[node_of_eq[covered]]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(rowlen, out=indptr[1:])
        nnz = int(indptr[-1])
        ctype = np.int32 if n < 2**31 else np.int64
        if not nnzN:
            cols_all = np.zeros(0, ctype)
        elif allvalid:
            cols_all = NE.astype(ctype)[gidx].ravel()
        else:
            cols_all = NE[gidx][vmask[gidx]].astype(ctype)
        if nnz:
            src0 = np.zeros(n, dtype=np.int64)
            src0[covered] = excl_ext[gptr[node_of_eq[covered]]]
            shift = src0 - indptr[:-1]
            atype = np.int32 if nnz < 2**31 and len(cols_all) < 2**31 else np.int64
            src = np.repeat(shift.astype(atype), rowlen)
            src += np.arange(nnz, dtype=atype)
            indices = cols_all[src]
            del src
        else:
            indices = np.zeros(0, dtype=ctype)

        # position of node pair (A, B) in the node graph: searched for A < B only, the
        # transpose by a permutation (the node graph is symmetric), the diagonal directly
        if nnzN:
            tperm = sp.csr_matrix((np.arange(1, nnzN + 1, dtype=np.float64), gidx, gptr),
                                  shape=(NN, NN)).tocsc()
            tperm.sort_indices()
            tperm = (tperm.data - 1).astype(np.int64)  # tperm[pos(A,B)] = pos(B,A)
            gkeys = grow * NN + gidx
            gdiag = np.flatnonzero(gidx == grow)
        if itype.itemsize < 8 and 3 * nnz + 8 >= 2**31:
            itype = np.dtype(np.int64)
        maps = []
        for en, L in zip(EN, L_l):
            ne, nn, _ = L.shape
            M = np.empty((ne, nn, g, nn, g), dtype=itype)
            iu, ju = np.triu_indices(nn, 1)
            for s in range(0, ne, chunk):
                Lc, enc = L[s:s + chunk], en[s:s + chunk]
                nc = len(Lc)
                valid = Lc >= 0
                A = np.maximum(enc, 0)
                P = np.empty((nc, nn, nn), dtype=np.int64)
                if nnzN:
                    q = A[:, iu] * NN + A[:, ju]
                    pu = np.searchsorted(gkeys, q)
                    np.minimum(pu, nnzN - 1, out=pu)
                    P[:, iu, ju] = pu
                    P[:, ju, iu] = tperm[pu]
                    P[:, np.arange(nn), np.arange(nn)] = gdiag[A]
                    pre = nodeprefix[P].astype(itype)
                else:
                    pre = np.zeros((nc, nn, nn), dtype=itype)
                # invalid rows/columns get offsets >= nnz and are clamped to the dump slot
                R = np.where(valid, indptr[np.where(valid, Lc, 0)], nnz).astype(itype)
                C = np.where(valid, np.cumsum(valid, axis=2) - valid, nnz).astype(itype)
                # column part (e, a, b*g+d') = prefix of node b in row a + rank of d' in node b
                colpart = np.repeat(pre, g, axis=2) + C.reshape(nc, 1, nn * g)
                out = M[s:s + nc].reshape(nc, nn, g, nn * g)
                np.add(R[:, :, :, None], colpart[:, :, None, :], out=out)
                if not valid.all():
                    np.minimum(out, nnz, out=out)
            maps.append(M.reshape(ne, nn * g, nn * g))

        pat = cls(n, indptr.astype(np.int32 if nnz < 2**31 else np.int64),
                  indices.astype(np.int32), [b for b in blocks], maps, dofs_per_node=g)
        missing_diag = np.flatnonzero(~covered)
        if pairs is not None or len(missing_diag):
            pr = [np.zeros(0, np.int64)] if pairs is None else [np.asarray(pairs[0], np.int64).ravel()]
            pc = [np.zeros(0, np.int64)] if pairs is None else [np.asarray(pairs[1], np.int64).ravel()]
            pat = pat.union(pairs=(np.concatenate(pr + [missing_diag]),
                                   np.concatenate(pc + [missing_diag])))
        return pat

    def union(self, blocks=(), pairs=None) -> "SparsePattern":
        """A new pattern = this one ∪ extra element blocks ∪ extra ``(rows, cols)`` couplings.

        The existing blocks keep their indices (their maps are remapped); the new blocks are
        appended after them (generic lm allowed, negative entries skipped).  Use it for contact:
        keep the element-only pattern and call ``base.union(contact_blocks)`` when the contact
        pairs change.
        """
        n = self.n
        new_lms = [_as_lm(b) for b in blocks]
        keys = []
        for b in new_lms:
            if b.size and b.max() >= n:
                raise ValueError(f"lm holds equation {int(b.max())} >= n = {n}")
            ok = b >= 0
            okp = ok[:, :, None] & ok[:, None, :]
            k = b[:, :, None] * n + b[:, None, :]
            keys.append(k[okp])
        if pairs is not None:
            r = np.asarray(pairs[0], np.int64).ravel()
            c = np.asarray(pairs[1], np.int64).ravel()
            if len(r) != len(c):
                raise ValueError("pairs: rows and cols differ in length")
            if r.size and (min(r.min(), c.min()) < 0 or max(r.max(), c.max()) >= n):
                raise ValueError("pairs hold an equation outside 0..n-1")
            keys.append(r * n + c)
        allk = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
        xr, xc = np.divmod(allk, n)
        X = sp.csr_matrix((np.full(len(allk), 2.0), (xr, xc)), shape=(n, n))
        X.sort_indices()
        B = sp.csr_matrix((np.ones(self.nnz), self.indices, self.indptr), shape=(n, n))
        B.has_sorted_indices = True
        U = (B + X).tocsr()
        U.sort_indices()
        d = U.data
        new_of_old = np.flatnonzero(d != 2.0)
        pos_extra = np.flatnonzero(d >= 2.0)
        unnz = len(d)
        itype = self._maps[0].dtype if self._maps else np.dtype(np.int32)
        if itype.itemsize < 8 and unnz + 1 >= 2**31 - 1:
            itype = np.dtype(np.int64)
        remap = np.append(new_of_old, unnz).astype(itype)
        maps = [remap[m] for m in self._maps]
        pos_extra_ext = np.append(pos_extra, unnz).astype(itype)
        for b in new_lms:
            ok = b >= 0
            okp = ok[:, :, None] & ok[:, None, :]
            k = b[:, :, None] * n + b[:, None, :]
            j = np.searchsorted(allk, np.where(okp, k, 0))
            j[~okp] = len(allk)
            maps.append(pos_extra_ext[j])
        out = SparsePattern(n, U.indptr.astype(np.int32 if unnz < 2**31 else np.int64),
                            U.indices.astype(np.int32), self._lms + new_lms, maps,
                            dofs_per_node=self.dofs_per_node)
        out._colors = dict(self._colors)          # same blocks, same lm: same colouring
        return out

    def with_blocks(self, nkeep: int, blocks=()) -> "SparsePattern | None":
        """A pattern with this one's structure (the very same ``indptr``/``indices`` arrays,
        so a linear solver keeps its symbolic factorisation), this pattern's first ``nkeep``
        blocks and ``blocks`` mapped into it — or None when a coupling of ``blocks`` is not
        in the structure (then use :meth:`union`). Rows of ``blocks[k]`` equal to those of
        this pattern's block ``nkeep + k`` keep their positions (contact: most points keep
        their facet pair from one change of the contact set to the next)."""
        n = self.n
        itype = self._maps[0].dtype if self._maps else np.dtype(np.int32)
        new_lms, maps = [], []
        for k, b in enumerate(blocks):
            b = _as_lm(b)
            old = nkeep + k
            if old < len(self._lms) and self._lms[old].shape == b.shape and len(b):
                new = np.flatnonzero((self._lms[old] != b).any(axis=1))
                if len(new) < len(b):
                    m = self._maps[old].copy()
                    if len(new):
                        sub = self._positions(b[new], itype)
                        if sub is None:
                            return None
                        m[new] = sub
                    maps.append(m)
                    new_lms.append(b)
                    continue
            m = self._positions(b, itype)
            if m is None:
                return None
            maps.append(m)
            new_lms.append(b)
        out = SparsePattern(n, self.indptr, self.indices, self._lms[:nkeep] + new_lms,
                            self._maps[:nkeep] + maps, dofs_per_node=self.dofs_per_node)
        out._rows, out._upper, out._diag, out._keys = self._rows, self._upper, self._diag, \
            self._keys
        out._colors = {b: c for b, c in self._colors.items() if b < nkeep}
        if self._upper_layout is not None:
            out._upper_layout = self._upper_layout.for_pattern(out, nkeep)
        return out

    def _lookup(self, b, itype):
        """``(positions, number missing)`` of block ``b``'s couplings in this structure:
        (ne, nd, nd) positions into the data array, ``nnz`` for a negative equation, −1 for a
        coupling the structure lacks."""
        from ..mechanics import kernels

        n = self.n
        if b.size and b.max() >= n:
            raise ValueError(f"lm holds equation {int(b.max())} >= n = {n}")
        r = kernels.block_positions(self.indptr, self.indices, b, self.nnz, itype)
        if r is not None:
            return r
        ok = b >= 0
        okp = ok[:, :, None] & ok[:, None, :]
        if self.nnz == 0:
            return np.where(okp, -1, 0).astype(itype), int(okp.sum())
        if self._keys is None:
            self._keys = self.rows.astype(np.int64) * n + self.indices
        k = np.where(okp, b[:, :, None] * n + b[:, None, :], 0)
        j = np.minimum(np.searchsorted(self._keys, k), self.nnz - 1)
        miss = okp & (self._keys[j] != k)
        return np.where(miss, -1, np.where(okp, j, self.nnz)).astype(itype), int(miss.sum())

    def _positions(self, b, itype):
        """The positions of :meth:`_lookup`, None when a coupling is missing."""
        pos, nmiss = self._lookup(b, itype)
        return None if nmiss else pos

    def missing_couplings(self, blocks) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the couplings of the blocks ``lm`` (ne, nd) that are not in
        this structure (each once, sorted by row then column) — what :meth:`union` must add
        for :meth:`with_blocks` to map them. Contact blocks repeat the same couplings many
        times (every point of a facet pair), so looking them up and adding only the few new
        ones is much cheaper than a union of all of them (the knee: 0.28 s per change)."""
        keys = []
        for b in blocks:
            b = _as_lm(b)
            pos, nmiss = self._lookup(b, np.int64)
            if nmiss:
                e, i, j = np.nonzero(pos < 0)
                keys.append(b[e, i] * self.n + b[e, j])
        k = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
        return np.divmod(k, self.n)

    # ------------------------------------------------------------------ properties
    @property
    def nblocks(self) -> int:
        return len(self._maps)

    def lm(self, block: int) -> np.ndarray:
        """The lm array of a block."""
        return self._lms[block]

    def scatter_map(self, block: int) -> np.ndarray:
        """(ne, nd, nd) positions into the data array (``nnz`` = dropped)."""
        return self._maps[block]

    @property
    def rows(self) -> np.ndarray:
        """(nnz,) row index of every stored entry."""
        if self._rows is None:
            self._rows = np.repeat(np.arange(self.n, dtype=np.int32), np.diff(self.indptr))
        return self._rows

    @property
    def diagonal_index(self) -> np.ndarray:
        """(n,) position of each diagonal entry in the data array."""
        if self._diag is None:
            self._diag = np.flatnonzero(self.indices == self.rows)
            assert len(self._diag) == self.n
        return self._diag

    # ------------------------------------------------------------------ assembly
    def zeros(self) -> np.ndarray:
        """A new zero data array (nnz,)."""
        return np.zeros(self.nnz)

    #: blocks with at least this many elements are scattered in parallel (by colour)
    PARALLEL_MIN_ELEMENTS = 4000

    def _block_colors(self, block: int):
        from ..mechanics import kernels
        if block not in self._colors:
            lm = self._lms[block]
            self._colors[block] = (kernels.element_colors(lm)
                                   if len(lm) >= self.PARALLEL_MIN_ELEMENTS else None)
        return self._colors[block]

    def assemble_matrix(self, block: int, Ke, out=None, rows=None, via=None) -> np.ndarray:
        """Add element matrices ``Ke`` (ne, nd, nd) of ``block`` into ``out`` (nnz,) and return
        it (a new array when ``out`` is None).  Rows/columns with negative lm are dropped.
        ``rows``: the block's elements are ``Ke[rows]`` (saves copying a subset of a larger
        Ke array). Large blocks are scattered in parallel, one colour of elements (no shared
        equations) at a time, when the compiled kernels are available. ``via`` (nnz + 1,):
        the positions of another storage ``out`` that this structure's positions (and its
        dump slot, the last) go to, ``len(out)`` = dropped (:class:`UpperLayout`)."""
        m = self._maps[block]
        Ke = np.asarray(Ke, dtype=float)
        if rows is None:
            ok = Ke.size == m.size
        else:
            rows = np.asarray(rows)
            ok = (len(rows) == m.shape[0] and Ke.ndim >= 1
                  and int(np.prod(Ke.shape[1:])) == int(np.prod(m.shape[1:])))
        if not ok:
            raise ValueError(f"block {block}: Ke has shape {Ke.shape}, expected {m.shape}"
                             + ("" if rows is None else f" (rows: {len(rows)})"))
        if rows is not None and Ke.ndim != 3:
            Ke = Ke.reshape(Ke.shape[0], *m.shape[1:])
        if out is None:
            out = np.zeros(self.nnz)
        from ..mechanics import kernels
        if kernels.available():
            colors = self._block_colors(block)
            if kernels.scatter_add(m, Ke, out, rows=rows, colors=colors, via=via):
                return out
        if rows is not None:
            Ke = Ke[rows]
        if kernels.scatter_add(m, Ke, out, via=via):    # compiled loop straight into out
            return out
        n = len(out)
        pos = m.ravel() if via is None else via[m.ravel()]
        out += np.bincount(pos, weights=Ke.ravel(), minlength=n + 1)[:n]
        return out

    def assemble_pairs(self, rows, cols, values, out=None) -> np.ndarray:
        """Add loose entries (rows, cols, values) that are part of the pattern (slow path:
        a search per entry; prefer blocks).  Raises KeyError for an entry not in the pattern."""
        rows = np.asarray(rows, np.int64).ravel()
        cols = np.asarray(cols, np.int64).ravel()
        vals = np.asarray(values, float).ravel()
        gk = self.rows.astype(np.int64) * self.n + self.indices
        q = rows * self.n + cols
        j = np.searchsorted(gk, q)
        if np.any(j >= self.nnz) or np.any(gk[np.minimum(j, self.nnz - 1)] != q):
            raise KeyError("assemble_pairs: an entry is not in the sparsity pattern")
        acc = np.bincount(j, weights=vals, minlength=self.nnz)
        if out is None:
            return acc
        out += acc
        return out

    def assemble_vector(self, lm, fe, out=None) -> np.ndarray:
        """Element vectors (ne, nd) into a global (n,) vector (see :func:`assemble_vector`)."""
        return assemble_vector(lm, fe, self.n, out)

    # ------------------------------------------------------------------ matrices
    def csr(self, data) -> sp.csr_matrix:
        """A ``scipy.sparse.csr_matrix`` sharing this pattern's arrays and ``data`` (no copy)."""
        return _csr(self.n, self.indptr, self.indices, data)

    def _upper_info(self):
        if self._upper is None:
            idx = np.flatnonzero(self.indices >= self.rows)
            cnt = np.bincount(self.rows[idx], minlength=self.n)
            ptr = np.zeros(self.n + 1, dtype=self.indptr.dtype)
            np.cumsum(cnt, out=ptr[1:])
            self._upper = (idx, ptr, self.indices[idx])
        return self._upper

    def upper_layout(self) -> "UpperLayout":
        """The upper-triangle storage of this structure (built once, shared with the
        patterns :meth:`with_blocks` derives)."""
        if self._upper_layout is None:
            self._upper_layout = UpperLayout(self)
        return self._upper_layout

    def upper(self, data) -> sp.csr_matrix:
        """Upper triangle (diagonal included) of the matrix ``data`` as CSR (data gathered,
        pattern arrays cached: repeated calls give the same indptr/indices objects)."""
        idx, ptr, ind = self._upper_info()
        return _csr(self.n, ptr, ind, np.asarray(data, float)[idx])

    def __repr__(self):
        return (f"SparsePattern(n={self.n}, nnz={self.nnz}, blocks={self.nblocks}, "
                f"dofs_per_node={self.dofs_per_node})")


class UpperLayout:
    """The upper triangle (diagonal included) of a :class:`SparsePattern`'s structure, in
    CSR storage with entries in the full structure's order, and the assembly into it.

    ``full_to_upper[p]`` (p ≤ the full structure's nnz, the last being its dump slot): the
    upper-storage position of the full structure's entry p, or ``nnz`` (dropped) for an
    entry below the diagonal and for the dump. A symmetric solver given :meth:`csr`
    factors exactly what it factors of the full matrix (its upper triangle).
    """

    def __init__(self, pattern: SparsePattern):
        idx, ptr, ind = pattern._upper_info()
        self.n = pattern.n
        self.indptr, self.indices = ptr, ind
        self.nnz = int(len(ind))
        itype = pattern.indices.dtype if self.nnz < 2**31 - 1 else np.dtype(np.int64)
        f2u = np.full(pattern.nnz + 1, self.nnz, dtype=itype)
        f2u[idx] = np.arange(self.nnz, dtype=itype)
        self.full_to_upper = f2u
        self._pattern = pattern
        self._sym = None          # full position -> upper position of it or its transpose
        self._maps = {}           # block -> (ne, nd(nd+1)/2) map of UpperTarget

    def for_pattern(self, pattern: SparsePattern, nkeep: int) -> "UpperLayout":
        """This layout for a pattern of the same structure whose first ``nkeep`` blocks are
        this one's (see :meth:`SparsePattern.with_blocks`)."""
        new = object.__new__(UpperLayout)
        new.__dict__.update(self.__dict__)
        new._pattern = pattern
        new._maps = {b: m for b, m in self._maps.items() if b < nkeep}
        return new

    def zeros(self) -> np.ndarray:
        return np.zeros(self.nnz)

    def csr(self, data) -> sp.csr_matrix:
        """The upper-triangle matrix with values ``data`` (nnz,), sharing this layout's
        structure arrays."""
        return _csr(self.n, self.indptr, self.indices, data)

    def assemble_matrix(self, block: int, Ke, out, rows=None) -> np.ndarray:
        """Add the upper-triangle entries of the full element matrices ``Ke`` of the
        pattern's ``block`` into ``out`` (nnz,) (``rows`` as in
        :meth:`SparsePattern.assemble_matrix`)."""
        return self._pattern.assemble_matrix(block, Ke, out, rows=rows, via=self.full_to_upper)

    def _symmetric_positions(self):
        """(nnz_full + 1,) the upper position of each full entry or of its transpose (the
        last slot: the dump), or None when the structure is not symmetric."""
        if self._sym is None:
            pat = self._pattern
            f2u = self.full_to_upper
            lower = np.flatnonzero(f2u[:-1] == self.nnz)
            U = sp.csr_matrix((np.arange(1, self.nnz + 1, dtype=np.int64), self.indices,
                               self.indptr), shape=(self.n, self.n))
            L = sp.tril(U.T.tocsr(), -1, format="csr")
            L.sort_indices()
            ok = (L.nnz == len(lower) and np.array_equal(L.indices, pat.indices[lower])
                  and np.array_equal(np.repeat(np.arange(self.n), np.diff(L.indptr)),
                                     pat.rows[lower]))
            if not ok:
                self._sym = False
            else:
                sym = f2u.copy()
                sym[lower] = L.data - 1
                self._sym = sym
        return None if self._sym is False else self._sym

    def target(self, block: int, out: np.ndarray, kept) -> "UpperTarget | None":
        """What :func:`febkit.mechanics.kernels.evaluate_block` needs to add the pattern's
        ``block`` straight into ``out``, keeping the element matrices of the elements
        ``kept`` — or None when the block cannot be assembled that way (the compiled
        kernels absent, too small a block to be coloured, an unsymmetric structure)."""
        from ..mechanics import kernels

        pat = self._pattern
        colors = pat._block_colors(block) if kernels.available() else None
        if colors is None or colors[0] % kernels.BATCH:
            return None
        mu = self._maps.get(block)
        if mu is None:
            sym = self._symmetric_positions()
            if sym is None:
                return None
            m = pat.scatter_map(block)
            r, c = np.triu_indices(m.shape[1])
            mu = np.ascontiguousarray(sym[m[:, r, c]])
            self._maps[block] = mu
        return UpperTarget(mu, out, kept, *colors)


class UpperTarget:
    """An element block's stiffness to be added by the compiled kernel straight into an
    upper-triangle storage ``out``: ``mu[e, t]`` is the position of the t-th pair r ≤ c (row
    by row) of element e's matrix, ``nnz`` = dropped; the elements run in the block's
    colour chunks (``chunk``, ``order``, ``starts``, see
    :func:`febkit.mechanics.kernels.element_colors`). The matrices of the elements
    ``kept`` are still returned (in that order), ``keep[e]`` being e's row among them or −1."""

    def __init__(self, mu, out, kept, chunk, order, starts):
        self.mu, self.out = mu, out
        self.kept = np.asarray(kept, dtype=np.int64)
        self.keep = np.full(len(mu), -1, dtype=np.int64)
        self.keep[self.kept] = np.arange(len(self.kept))
        self.chunk, self.order, self.starts = int(chunk), order, starts


def _csr(n, indptr, indices, data) -> sp.csr_matrix:
    """An n × n ``csr_matrix`` on the given canonical structure and ``data`` (no copies)."""
    data = np.asarray(data, dtype=float)
    if data.shape != indices.shape:
        raise ValueError(f"data must have shape ({len(indices)},), got {data.shape}")
    A = sp.csr_matrix((n, n))
    A.data, A.indices, A.indptr = data, indices, indptr
    A.has_sorted_indices = True
    A.has_canonical_format = True
    return A


class PrescribedEquations:
    """FEBio's treatment of prescribed equations (semantics §3.2), applied after assembly.

    Prescribed dofs keep an equation number.  After the full K is assembled,
    :meth:`apply` returns ``F_d`` with ``F_d[I] = -sum_J K_IJ du_J`` (I free, J prescribed,
    ``du`` the prescribed increments) and overwrites K so that prescribed rows and columns are
    zero with ``K_JJ = 1``.  The caller solves ``K x = R + F_d`` with ``R[J] = 0``, so ``x[J] = 0``
    and the prescribed values are imposed on the nodes directly.
    """

    def __init__(self, pattern: SparsePattern, eqs):
        self.pattern = pattern
        eqs = np.unique(np.asarray(eqs, dtype=np.int64).ravel())
        self.eqs = eqs
        n = pattern.n
        isp = np.zeros(n, dtype=bool)
        isp[eqs] = True
        self.is_prescribed = isp
        rows, cols = pattern.rows, pattern.indices
        rp, cp = isp[rows], isp[cols]
        self._couple = np.flatnonzero(~rp & cp)      # K_IJ entries, I free, J prescribed
        self._zero = np.flatnonzero(rp | cp)
        self._diag = pattern.diagonal_index[eqs]

    def apply(self, data, du=None) -> np.ndarray:
        """Modify ``data`` in place; return ``F_d`` (n,).  ``du`` is (n,) (only prescribed
        entries are read) or None for zero increments."""
        p = self.pattern
        Fd = np.zeros(p.n)
        if du is not None and len(self._couple):
            du = np.asarray(du, dtype=float)
            k = self._couple
            Fd = -np.bincount(p.rows[k], weights=data[k] * du[p.indices[k]], minlength=p.n)
        data[self._zero] = 0.0
        data[self._diag] = 1.0
        return Fd
