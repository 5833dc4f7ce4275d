"""Degrees of freedom and equations: node DOFs, rigid-body DOFs, and how element arrays reach them.

Generalised DOFs are the 3·nn node DOFs followed by 6 per rigid body (Rx, Ry, Rz, Ru, Rv, Rw).
Equations are numbered over the free ones in that order — nodes first, then bodies, as FEBio
does (semantics §3.2, §4.3). A node that belongs to a rigid body has no DOFs of its own: a
force f on it acts on its body as (f, a × f), a = x_node − r_body, and a stiffness block K
between two such nodes becomes Tᵢᵀ K Tⱼ with T = [I, −[a]×] (semantics §4.3).

Element-like contributions (elements, surface loads, contact) come as ``lm`` arrays of node
DOFs (n, k). :class:`BlockMap` splits their rows into those that touch no rigid node (mapped
straight to equations) and those that do: these are condensed onto the distinct generalised
DOFs they reach (their free node DOFs and, per rigid body touched, its translations and
rotations), Kg = Tᵀ K T with T (k × W) from the coefficients above — for a tet4 with three
nodes on one body W = 9 instead of the 4k = 48 of one column per (node DOF, target), which
made the rigid-attached elements of the knee cost more than all the others together.
"""
from __future__ import annotations

import numpy as np

from ..mechanics.rigid import skew


class DofMap:
    """Status and equation numbers of all generalised DOFs for one analysis step.

    node_body : (nn,) body index of each node or −1.
    fixed, prescribed : (ng,) bool over generalised DOFs (node DOFs of rigid nodes must be
        False in both).
    """

    def __init__(self, nn: int, nb: int, node_body: np.ndarray, fixed: np.ndarray,
                 prescribed: np.ndarray):
        self.nn, self.nb = nn, nb
        self.ng = 3 * nn + 6 * nb
        self.node_body = node_body
        rigid_dof = np.repeat(node_body >= 0, 3)
        self.rigid_node_dof = np.concatenate([rigid_dof, np.zeros(6 * nb, bool)])
        self.fixed = fixed
        self.prescribed = prescribed
        self.free = ~(fixed | prescribed | self.rigid_node_dof)
        self.eq = -np.ones(self.ng, dtype=np.int64)
        self.free_index = np.nonzero(self.free)[0]
        self.eq[self.free_index] = np.arange(len(self.free_index))
        self.neq = len(self.free_index)
        # generalised targets of every node DOF: (3nn, 4) indices, −1 padded
        G = -np.ones((3 * nn, 4), dtype=np.int64)
        G[:, 0] = np.arange(3 * nn)
        rn = np.nonzero(node_body >= 0)[0]
        if len(rn):
            base = 3 * nn + 6 * node_body[rn]
            for c in range(3):
                d = 3 * rn + c
                G[d, 0] = base + c
                G[d, 1:] = base[:, None] + 3 + np.arange(3)
        self.G = G
        self.rigid_nodes = rn
        self.has_rigid = len(rn) > 0

    def coefficients(self, x: np.ndarray, body_r: np.ndarray) -> np.ndarray:
        """(3nn, 4) coefficients of the node-DOF → generalised-DOF map at positions x.

        Free node DOFs: (1, 0, 0, 0). Rigid node n of body b, component c: 1 for the body's
        translation c and −[a]×[c, :] for its rotations, a = x_n − r_b.
        """
        C = np.zeros((3 * self.nn, 4))
        C[:, 0] = 1.0
        rn = self.rigid_nodes
        if len(rn):
            a = x[rn] - body_r[self.node_body[rn]]
            S = -skew(a)                                   # (nr, 3, 3)
            for c in range(3):
                C[3 * rn + c, 1:] = S[:, c, :]
        return C

    def body_dofs(self, b: int) -> np.ndarray:
        return 3 * self.nn + 6 * b + np.arange(6)


class BlockMap:
    """How the rows of one element-like block (lm (n, k) node DOFs, −1 padded) reach equations."""

    def __init__(self, lm: np.ndarray, dm: DofMap):
        lm = np.asarray(lm, dtype=np.int64)
        self.lm = lm
        self.n, self.k = lm.shape
        valid = lm >= 0
        lm0 = np.where(valid, lm, 0)
        if dm.has_rigid:
            touch = (dm.rigid_node_dof[lm0] & valid).any(axis=1)
        else:
            touch = np.zeros(self.n, dtype=bool)
        self.pure = np.nonzero(~touch)[0]
        self.rig = np.nonzero(touch)[0]
        self.all_pure = len(self.rig) == 0
        self._tmap = None
        # pure rows: node DOF d is generalised DOF d
        self.eq_pure = np.where(valid[self.pure], dm.eq[lm0[self.pure]], -1)
        self.g_pure = np.where(valid[self.pure], lm0[self.pure], -1)
        if len(self.rig):
            self._condense(dm, lm0[self.rig], valid[self.rig])
        else:
            self.W = 0
            self.g_rig = np.zeros((0, 0), dtype=np.int64)
            self.eq_rig = np.zeros((0, 0), dtype=np.int64)
            self.pos_rig = np.zeros((0, self.k, 4), dtype=np.int64)

    def _condense(self, dm: "DofMap", lr: np.ndarray, vr: np.ndarray):
        """The distinct generalised DOFs of each rigid-touching row, ``g_rig`` (nr, W)
        (ascending, −1 padded), and where each (node DOF, target) of ``dm.G`` lands in that
        list, ``pos_rig`` (nr, k, 4) (W for none)."""
        nr, k = lr.shape
        Gc = dm.G[lr]                                      # (nr, k, 4)
        Gc = np.where(vr[..., None] & (Gc >= 0), Gc, -1).reshape(nr, 4 * k)
        srt = np.sort(Gc, axis=1)
        first = srt >= 0
        first[:, 1:] &= srt[:, 1:] != srt[:, :-1]
        W = int(first.sum(axis=1).max())
        rank = np.cumsum(first, axis=1) - 1
        pad = dm.ng                                        # sorts after every real DOF
        g = np.full((nr, W), pad, dtype=np.int64)
        rr = np.broadcast_to(np.arange(nr)[:, None], srt.shape)
        g[rr[first], rank[first]] = srt[first]
        # per-row search: keys row·(ng+1) + DOF are increasing over the flattened g
        span = pad + 1
        keys = (np.arange(nr)[:, None] * span + g).ravel()
        q = np.arange(nr)[:, None] * span + np.where(Gc >= 0, Gc, 0)
        pos = np.searchsorted(keys, q) - np.arange(nr)[:, None] * W
        pos[Gc < 0] = W
        self.W = W
        self.g_rig = np.where(g < pad, g, -1)
        self.eq_rig = np.where(self.g_rig >= 0, dm.eq[np.maximum(self.g_rig, 0)], -1)
        self.pos_rig = pos.reshape(nr, k, 4)

    def pattern_blocks(self) -> list:
        """Equation arrays for the sparse pattern (one or two blocks)."""
        return [self.eq_pure] if self.all_pure else [self.eq_pure, self.eq_rig]

    def rig_transform(self, C: np.ndarray) -> np.ndarray:
        """T (nr, k, W): node DOF i of a rigid-touching row = Σ_w T[i, w] · generalised DOF
        ``g_rig[w]``: C[lm[i], a] placed at ``pos_rig[i, a]`` (the entries that land somewhere
        are found once, then each call is one gather)."""
        nr, k, W = len(self.rig), self.k, self.W
        flat, _, src, _ = self._transform_map()
        T = np.zeros((nr, k, W + 1))
        T.reshape(-1)[flat] = np.ascontiguousarray(C).reshape(-1)[src]
        return T[:, :, :W]

    def _transform_map(self):
        """Where the entries of C that land in T go (flat into (nr, k, W + 1) and into
        ``pos_rig``'s (nr, k, 4)), where they come from (flat into C), and ``pos_rig`` with
        W for every entry that does not land: found once."""
        if self._tmap is None:
            nr, k, W = len(self.rig), self.k, self.W
            lr = self.lm[self.rig]
            pos = self.pos_rig                                 # (nr, k, 4)
            land = (pos < W) & (lr[..., None] >= 0)
            row = np.arange(nr)[:, None, None] * k + np.arange(k)[None, :, None]
            flat = (row * (W + 1) + pos)[land]
            src = (np.maximum(lr, 0)[..., None] * 4 + np.arange(4))[land]
            self._tmap = (flat, np.flatnonzero(land), src, np.where(land, pos, W))
        return self._tmap

    def rig_coefficients(self, C: np.ndarray):
        """T in sparse form: (pos, coef), both (nr, k, 4) — node DOF i of rigid-touching row
        e = Σ_a coef[e, i, a] · generalised DOF ``g_rig[e, pos[e, i, a]]`` (pos = W: none)."""
        _, at, src, pos = self._transform_map()
        coef = np.zeros(pos.shape)
        coef.reshape(-1)[at] = np.ascontiguousarray(C).reshape(-1)[src]
        return pos, coef

    def add_vector(self, Rg: np.ndarray, fe: np.ndarray, C: np.ndarray | None, sign=1.0):
        """Rg[generalised] += sign · Tᵀ fe."""
        g = self.g_pure
        m = g >= 0
        np.add.at(Rg, g[m], sign * fe[self.pure][m])
        if len(self.rig):
            v = np.einsum("niw,ni->nw", self.rig_transform(C), fe[self.rig])
            m = self.g_rig >= 0
            np.add.at(Rg, self.g_rig[m], sign * v[m])

    def rig_matrix(self, Ke: np.ndarray, C: np.ndarray) -> np.ndarray:
        """Tᵀ K T for the rows touching rigid nodes: (nr, W, W) — compiled with T's sparsity
        (at most 4 entries per node DOF) when the kernels are available, else dense."""
        from ..mechanics import kernels

        if kernels.available():
            pos, coef = self.rig_coefficients(C)
            out = kernels.rigid_condense(Ke, self.rig, pos, coef, self.W)
            if out is not None:
                return out
        return self.rig_matrix_dense(Ke, C)

    def rig_matrix_dense(self, Ke: np.ndarray, C: np.ndarray) -> np.ndarray:
        """Tᵀ K T by dense batched products (the numpy path, and the reference)."""
        T = self.rig_transform(C)
        return np.matmul(np.matmul(T.transpose(0, 2, 1), Ke[self.rig]), T)

    def matrices(self, Ke: np.ndarray, C: np.ndarray | None) -> list:
        """Blocks aligned with :meth:`pattern_blocks`: ``(K, rows)`` pairs — the block's
        element matrices are ``K[rows]`` (``rows`` None: all of ``K``), so the elements
        without rigid nodes are assembled straight from ``Ke`` without a copy."""
        if self.all_pure:
            return [(Ke, None)]
        return [(Ke, self.pure), (self.rig_matrix(Ke, C), None)]

    def generalised_indices(self) -> list:
        """Generalised DOF arrays aligned with :meth:`pattern_blocks`."""
        if self.all_pure:
            return [self.g_pure]
        return [self.g_pure, self.g_rig]
