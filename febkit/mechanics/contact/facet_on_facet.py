"""``sliding-facet-on-facet`` (F2F, semantics §5.3) and the closest-point machinery it shares
with ``sliding-node-on-facet``.

Contact points: the Gauss points of the primary facets (QUAD4G4 / TRI3G3), x_p = Σ N_a(ξ) x_a.
Each is projected onto the secondary surface by closest-point projection (inside within
``search_tol`` in natural coordinates; which facet a point takes follows FEBio's rules, see
:class:`SlidingFacetOnFacet`); ν is the *secondary* normal at the projection,
g = −ν·(x_p − q) (> 0 = penetration), t_n = ⟨λ + ε g⟩, ε = penalty(t) · ε_facet (auto-penalty
of the point's primary facet, or 1). Forces are integrated over the *reference* primary
surface: f = t_n [N_a ν ; −M_b ν] |J₀| w (Puso & Laursen 2004 use the same segment-based
Gauss integration of the primary surface; Laursen 2002 §5 for the linearisation).

Augmented Lagrangian (laugon = 1): after convergence, normL0 = ‖λ‖, normL1 = ‖⟨λ + εg⟩‖ over all
points of both passes, lnorm = |normL1 − normL0| / normL1; converged if lnorm ≤ tolerance (when
> 0) and the rms of the positive gaps ≤ gaptol (when > 0), not before ``minaug`` and always at
``maxaug``; multipliers are updated to ⟨λ + εg⟩ only when not converged.

Friction: this class provides the hooks (``_friction`` after the normal kernel,
``_friction_norms`` / ``_friction_augment`` in the augmentation, the history's ``start`` and
``commit`` at the start and the end of an increment); sliding-node-on-facet implements them
(:mod:`.node_on_facet`). FEBio forces friction off for sliding-facet-on-facet.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ...febio.errors import UnsupportedFeature
from .base import ContactInterface, Pass
from . import geometry as G
from .kernels import closest_point_kernel, gap_closest
from .penalty import auto_penalty_facets, auto_penalty_nodes
from .search import FacetCloud, closest_point_search

__all__ = ["ClosestPointInterface", "SlidingFacetOnFacet"]


class ClosestPointInterface(ContactInterface):
    """Penalty / augmented-Lagrangian frictionless contact by closest-point projection."""

    relative_gap_criterion = False   # N2F: |rms − previous rms|; F2F: rms itself
    friction = False

    def __init__(self, component, model, problem):
        super().__init__(component, model, problem)
        self._check_friction()
        self.two_pass = bool(self.num("two_pass"))
        self.passes = [Pass(self.primary, self.secondary, self.nodal)]
        if self.two_pass:
            self.passes.append(Pass(self.secondary, self.primary, self.nodal))
        if bool(self.num("auto_penalty")):
            for p in self.passes:
                ef = auto_penalty_facets(p.S, problem)
                p.eps = auto_penalty_nodes(p.S, ef) if self.nodal else ef[p.S.ip_facet]
        self.search_tol = self.num("search_tol")
        self.search_radius = self.num("search_radius")
        self.seg_up = int(self.num("seg_up"))
        self.knmult = self.num("knmult")
        self.prev_rms = 0.0
        self._last_iter = 0
        self._init_friction()

    def _check_friction(self):
        mu = self.param("fric_coeff")
        if mu is not None and float(mu) > 0:
            raise UnsupportedFeature(f"contact '{self.name}' ({self.TYPE}): friction "
                                     f"(fric_coeff = {mu}) is not supported")

    def _init_friction(self):
        """Set ``self.friction`` and the per-pass friction state (subclasses)."""

    # ------------------------------------------------------------------ search
    def _project(self, p: Pass, x, research: bool):
        cloud = FacetCloud(x[p.M.conn4], p.M.is_tri, x[p.M.nodes])
        xp = p.points(x)
        R = self.search_radius
        max_dist = R if R > 0 else 4.0 * cloud.Rf
        if research:
            facet, rs, dist = closest_point_search(xp, cloud, self.search_tol, max_dist=max_dist)
        else:
            idx = np.nonzero(p.facet >= 0)[0]
            facet, rs, dist = closest_point_search(xp, cloud, self.search_tol,
                                                   pairs=(idx, p.facet[idx]))
        self._store_projection(p, x, xp, facet, rs, dist)

    def _store_projection(self, p: Pass, x, xp, facet, rs, dist, touch=None):
        """Keep the projections within ``search_radius`` (> 0), compute their gaps and store
        facet, ρ, gap in ``p`` (the multiplier of a point without a facet is dropped).
        ``touch`` (per-facet lengths, for the found points' facets): a gap within it is zero
        to round-off — the point touches (FEBio counts t_n = 0 as in contact)."""
        R = self.search_radius
        if R > 0:
            facet = np.where(dist <= R, facet, -1)
        found = facet >= 0
        gap = np.zeros(p.m)
        if np.any(found):
            f = facet[found]
            g, _ = gap_closest(xp[found], x[p.M.conn4[f]], rs[found], p.M.is_tri[f])
            if touch is not None:
                g[np.abs(g) <= touch(f)] = 0.0
            gap[found] = g
        p.facet, p.rs, p.gap = facet, rs, gap
        p.lam = np.where(found, p.lam, 0.0)

    def update(self, x, iteration) -> bool:
        self._last_x = np.array(x, dtype=float, copy=True)
        self._last_iter = int(iteration)
        research = self.seg_up == 0 or iteration < self.seg_up
        changed = False
        for p in self.passes:
            self._project(p, self._last_x, research)
            changed |= p.refresh_blocks()
        return changed

    # ------------------------------------------------------------------ forces
    def _tn(self, p: Pass):
        eps = p.eps * self.penalty_scale
        return np.where(p.facet >= 0, np.maximum(p.lam + eps * p.gap, 0.0), 0.0), eps

    def evaluate(self, x, stiffness: bool):
        x = self._current(x)
        out = []
        for p in self.passes:
            tn, eps = self._tn(p)
            p.tn = tn
            kp = p.Np.shape[1]
            k = 3 * (kp + 4)
            fe = np.zeros((p.m, k))
            Ke = np.zeros((p.m, k, k)) if stiffness else None
            # FEBio counts a point that just touches (λ + εg = 0, e.g. zero initial gap) as in
            # contact for the stiffness (kb10: the first iterate only matches that way)
            raw = p.lam + eps * p.gap
            act = np.nonzero((p.facet >= 0) & (raw >= 0))[0]
            if len(act):
                f = p.facet[act]
                xs = x[p.M.conn4[f]]
                xp = p.points(x)[act]
                fa, Ka = closest_point_kernel(p.Np[act], xp, xs, p.rs[act], p.M.is_tri[f],
                                              p.gap[act], tn[act], eps[act], p.A[act],
                                              stiffness, self.knmult)
                fe[act] = fa.reshape(len(act), k)
                if stiffness:
                    Ke[act] = Ka
            if self.friction:
                self._friction(p, x, act, tn, eps, fe, Ke)
            out.append((fe, Ke))
        return out

    # ------------------------------------------------------------------ friction hooks
    def _friction(self, p: Pass, x, act, tn, eps, fe, Ke):
        """Add the frictional forces (and stiffness) of the points ``act`` to fe, Ke."""

    def _friction_norms(self):
        """Tangential contributions (Σ old², Σ new²) to the augmentation's multiplier norms."""
        return 0.0, 0.0

    def _friction_augment(self, p: Pass):
        """Tangential multiplier update of pass p (after its normal multipliers)."""

    # ------------------------------------------------------------------ augmentation
    def augment(self, x, naug: int) -> bool:
        if self.laugon != 1:
            return True
        lam0 = np.concatenate([p.lam for p in self.passes])
        new = np.concatenate([self._tn(p)[0] for p in self.passes])
        gaps = np.concatenate([np.where(p.facet >= 0, p.gap, 0.0) for p in self.passes])
        L0sq, L1sq = float(np.sum(lam0 ** 2)), float(np.sum(new ** 2))
        if self.friction:
            f0, f1 = self._friction_norms()
            L0sq, L1sq = L0sq + f0, L1sq + f1
        L0, L1 = float(np.sqrt(L0sq)), float(np.sqrt(L1sq))
        lnorm = abs(L1 - L0) / L1 if L1 != 0 else abs(L1 - L0)
        pos = gaps > 0
        rms = float(np.sqrt(np.mean(gaps[pos] ** 2))) if np.any(pos) else 0.0
        gnorm = abs(rms - self.prev_rms) if self.relative_gap_criterion else rms
        tol, gaptol = self.num("tolerance"), self.num("gaptol")
        conv = True
        if tol > 0 and lnorm > tol:
            conv = False
        if gaptol > 0 and gnorm > gaptol:
            conv = False
        if naug < int(self.num("minaug")):
            conv = False
        if naug >= int(self.num("maxaug")):
            conv = True
        if not conv:
            for p in self.passes:
                p.lam = self._tn(p)[0]
                if self.friction:
                    self._friction_augment(p)
        self.prev_rms = rms
        self.last_augment = {"lnorm": lnorm, "gnorm": gnorm, "normL0": L0, "normL1": L1}
        return conv

    # ------------------------------------------------------------------ state
    #: per pass (facet, ρ) of the last converged increment (sticky pairing: FEBio restores it
    #: when an increment is retried, and node-on-facet's blind-zone rule reads it)
    _pair_committed = None

    def begin_increment(self, x, t):
        # the gap norm of a time step's first augmentation is its rms gap itself (FEBio's
        # logs: co16's first report of every step is rms, not its change since the last step)
        self.prev_rms = 0.0
        if self._pair_committed is not None:
            for p, (f, rs) in zip(self.passes, self._pair_committed):
                p.facet, p.rs = f.copy(), rs.copy()
        super().begin_increment(x, t)

    def accept(self, x):
        self._pair_committed = [(p.facet.copy(), p.rs.copy()) for p in self.passes]
        super().accept(x)


def node_facet_lists(M) -> tuple[np.ndarray, np.ndarray]:
    """Facets around every node of M (index into ``M.nodes``) in ascending facet order, as CSR
    (ptr (nn + 1,), facets)."""
    loc = M.node_local.copy()
    loc[M.is_tri, 3] = -1                    # a triangle's slot 3 repeats its node 2
    f = np.repeat(np.arange(M.nf), 4)
    n = loc.ravel()
    keep = n >= 0
    n, f = n[keep], f[keep]
    order = np.lexsort((f, n))
    n, f = n[order], f[order]
    ptr = np.searchsorted(n, np.arange(len(M.nodes) + 1))
    return ptr, f


class SlidingFacetOnFacet(ClosestPointInterface):
    """sliding-facet-on-facet. The projection of a contact point follows FEBio's rules, read off
    kb10 (quad4 Gauss points on a tri3 surface, where these choices decide; every printed norm
    of FEBio's 72 iterations is reproduced to 7 digits and every step to 1e-12):

    * a point that had a secondary facet keeps it as long as its projection onto that facet
      stays inside it within ``search_tol`` (even if another facet is now closer);
    * otherwise (and for a point without one) a new search, when segments are updated: the
      secondary node closest to the point, then among the facets around that node those whose
      projection lies inside within ``search_tol``, the one nearest to the point (ties — equal
      distances to round-off, e.g. coplanar facets at zero gap — go to the lowest facet index);
    * a gap that is zero to round-off counts as zero (kb10 starts with zero gap: FEBio's first
      iterate has every point in the stiffness, t_n = 0 counting as touching);
    * the multiplier belongs to the integration point and is kept when the point changes facet
      (reset only when the point loses its facet), and a retried increment starts from the
      facets of the last converged one (FEBio restores its whole state).
    """

    TYPE = "sliding-facet-on-facet"
    nodal = False
    DEFAULTS = {
        "laugon": 0, "penalty": 1.0, "auto_penalty": 0, "update_penalty": 0, "tolerance": 0.01,
        "two_pass": 0, "gaptol": 0.0, "minaug": 0, "maxaug": 10, "smooth_aug": 0,
        "search_tol": 0.01, "search_radius": 0.0, "seg_up": 0, "node_reloc": 0, "knmult": 1.0,
        "fric_coeff": 0.0, "fric_penalty": 0.0,
    }

    def _check_friction(self):
        # FEBio forces friction off for this interface (with a warning)
        pass

    # ------------------------------------------------------------------ search
    def _search(self, p: Pass, x, xp, idx):
        """New search for the points ``idx``: facet (len(idx),) (−1: none), ρ, distance."""
        M = p.M
        n = len(idx)
        facet = np.full(n, -1, dtype=np.int64)
        rs = np.zeros((n, 2))
        dist = np.full(n, np.inf)
        if n == 0 or M.nf == 0:
            return facet, rs, dist
        if getattr(p, "_node_facets", None) is None:
            p._node_facets = node_facet_lists(M)
        ptr, cols = p._node_facets
        xn = x[M.nodes]
        dn, kn = cKDTree(xn).query(xp[idx])
        xf_all = x[M.conn4]
        R = self.search_radius
        Rf = float(np.linalg.norm(xf_all - xf_all.mean(axis=1, keepdims=True), axis=-1).max())
        max_dist = R if R > 0 else 4.0 * Rf
        ok_pt = dn <= max_dist
        cnt = np.where(ok_pt, ptr[kn + 1] - ptr[kn], 0)
        pi = np.repeat(np.arange(n), cnt)
        if len(pi) == 0:
            return facet, rs, dist
        off = np.arange(len(pi)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        fi = cols[np.repeat(ptr[kn], cnt) + off]
        tri = M.is_tri[fi]
        xf = xf_all[fi]
        prs, conv = G.closest_point(xp[idx][pi], xf, tri)
        N, _, _ = G.shape(prs, tri)
        d = np.linalg.norm(xp[idx][pi] - G.surface_point(xf, N), axis=-1)
        d = np.where(conv & G.inside(prs, tri, self.search_tol), d, np.inf)
        dmin = np.full(n, np.inf)
        np.minimum.at(dmin, pi, d)
        # equal to round-off → the lowest facet index (pairs are in ascending facet order)
        tie = 1e-12 * max(Rf, 1e-300)
        best = np.isfinite(d) & (d <= dmin[pi] + tie)
        k = np.nonzero(best)[0]
        first = k[np.r_[True, pi[k][1:] != pi[k][:-1]]] if len(k) else k
        facet[pi[first]] = fi[first]
        rs[pi[first]] = prs[first]
        dist[pi[first]] = d[first]
        return facet, rs, dist

    def _project(self, p: Pass, x, research: bool):
        M = p.M
        xp = p.points(x)
        facet = np.full(p.m, -1, dtype=np.int64)
        rs = np.zeros((p.m, 2))
        dist = np.full(p.m, np.inf)
        # points that had a facet: re-project onto it, keep it while inside
        had = np.nonzero(p.facet >= 0)[0]
        if len(had):
            f = p.facet[had]
            tri = M.is_tri[f]
            xf = x[M.conn4[f]]
            prs, conv = G.closest_point(xp[had], xf, tri)
            ok = conv & G.inside(prs, tri, self.search_tol)
            N, _, _ = G.shape(prs, tri)
            d = np.linalg.norm(xp[had] - G.surface_point(xf, N), axis=-1)
            facet[had[ok]], rs[had[ok]], dist[had[ok]] = f[ok], prs[ok], d[ok]
        if research:
            idx = np.nonzero(facet < 0)[0]
            facet[idx], rs[idx], dist[idx] = self._search(p, x, xp, idx)

        def touch(f):           # 64 ulp of the facet's bounding-box diagonal
            xf = x[M.conn4[f]]
            return 64 * np.finfo(float).eps * np.linalg.norm(xf.max(axis=1) - xf.min(axis=1),
                                                             axis=-1)
        self._store_projection(p, x, xp, facet, rs, dist, touch)

