"""``sliding-node-on-facet`` (N2F, semantics §5.2; Laursen 2002 ch. 5 node-to-segment).

Contact points: the primary surface *nodes* (nodal integration). Each node's integration weight
is its share of the reference primary area, A_n = Σ_facets w_n |J₀(node)| (QUAD4NI weight 1,
TRI3NI 1/6). Each node is projected onto the secondary surface (closest point, inside within
``search_tol``); ν is the secondary normal at the projection, g = −ν·(x − q) (> 0 = penetration),
t_n = ⟨λ + ε g⟩ with ε = penalty(t) · ε_node (auto-penalty: facet values averaged over the
facets around the node) and the nodal force f = t_n A_n [ν ; −M_b ν]. A node that does not
project has g = 0 and λ = 0.

Pairing (which facet a node projects on) is sticky, as FEBio's: a node keeps its facet while it
projects inside it, is searched again only when it leaves it and segments are updated
(iterations 0 … ``seg_up``), keeps its facet's extended patch when they are not, goes to the
closest edge or vertex when it has slid into the blind zone between facets (preferring the
facet it had at the start of the step), and is released at the free boundary; ties between
facets at round-off distance (a node sitting on a secondary node) go to the highest facet index
(:meth:`SlidingNodeOnFacet._project`; with these rules co15 and co36 follow FEBio iteration by
iteration; without the tie rule co15 ends in the mirror image of FEBio's state).

Augmented Lagrangian: as sliding-facet-on-facet, but the gap criterion is the change of the
rms positive gap since the previous augmentation.

Coulomb friction (``fric_coeff`` · ``fric_penalty`` > 0; Laursen & Simo 1993, Laursen 2002
§5.2–5.4, see :mod:`.friction`): covariant trial traction
t_α^tr = λ_α − ε_T m_αβ (ξ − ξₙ)^β, ε_T = ``fric_penalty``, ξₙ the projection at the last
converged step, return map onto μ t_n, force f = A_n [t_T ; −M_b t_T] with
t_T = t_α m^αβ τ_β. What FEBio does where the literature leaves a choice was read off its
reference results (co16, co17, co18: the per-node contact forces recovered from FEBio's
displacements, and the augmentation norms printed in its logs):

* the norm of the friction cone uses the *reference* metric of the secondary facet,
  ‖t‖ = √(t_α m₀^αβ t_β) (co16: in full slip |t_T| / t_n = μ |τ₀|/|τ| at every step);
* before the first converged step, ξₙ is the projection at activation of the nodes that then
  project without being in contact; nodes in contact at activation (touching) have none and
  no friction until the first step has converged (co21's first iterate and first step, co16's
  first step; :meth:`SlidingNodeOnFacet._start_history`);
* penalty: λ_α is the converged traction of the last step (co17 matches to 1e-12);
* augmented Lagrangian: λ_α is a tangential multiplier carried from step to step and changed
  only by an augmentation, λ_α ← the trial traction returned onto the cone of the *updated*
  normal multiplier, μ λ_new; the slip is always measured from the last converged step, so an
  augmentation adds to the stick traction (co16's stick forces and its per-augmentation
  norms); the augmentation's multiplier norms include the tangential multipliers, the new
  ones returned onto μ λ_old (co16's printed norms match to 4–5 digits through stick and
  slip);
* stiffness: the stick part ε_T A T_γ ⊗ m^γβ T_β (fixed basis) where ‖t^tr‖ ≤ μ λ (the
  normal *multiplier*), nothing where it is larger (with penalty, λ = 0, no friction
  stiffness at all: co17's iterations match FEBio's exactly that way); ``ktmult`` (FEBio's
  default 0, as in every reference problem) scales the consistent slip tangent added there.
"""
from __future__ import annotations

import numpy as np

from . import geometry as G
from .base import Pass
from .facet_on_facet import ClosestPointInterface
from .friction import (
    FrictionHistory,
    carry_covariant,
    laursen_traction,
    remap_previous,
    tangential_basis,
)
from .search import FacetCloud, closest_point_search

__all__ = ["SlidingNodeOnFacet", "warm_projection"]


def warm_projection(x, xf, is_tri, rs0, tol2: float = 1e-10, nmax: int = 50):
    """Closest-point projection of x onto quad facets by Newton from the previous ρ (``rs0``),
    FEBio's re-projection of a paired node onto its facet (``FESurface::ProjectToSurface``,
    ``project2quad``): the iteration stops as soon as a Newton correction Δρ has
    |Δρ|² < ``tol2`` (1e-10), *without applying that correction*, so ρ lags the exact
    projection by up to 1e-5 and does not move at all while the node moves less than that
    relative to the facet. Triangles are projected exactly (FEBio: a direct formula), as are
    points where the iteration does not converge in ``nmax`` + 1 corrections (FEBio restarts
    those incrementally from the centre).

    With friction this is what FEBio's Newton iterations see: a frictional force that does not
    follow the last small tangential corrections, so the residual stalls at a floor. co16
    (compressed block, nodes in stick, symmetric to round-off): the round-off asymmetry then
    grows ~25× per time step from step 17 on (R·R floor of iteration 3: 1.7e-22, 8.5e-20,
    6.4e-17 at steps 21–23, FEBio 8.1e-22, 5.3e-19, 7.4e-16; the exact values follow the
    round-off seed: a 1e-16 shift of one node moves them by up to 10×), and in the sliding
    phase Newton stagnates as FEBio's does (step 26). co15 (frictionless) follows FEBio to
    9e-13 instead of 8e-9 with it.
    """
    x = np.asarray(x, dtype=float)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (len(x),))
    rs = np.array(rs0, dtype=float, copy=True)
    done = np.zeros(len(x), dtype=bool)
    act = np.nonzero(~is_tri)[0]
    for n in range(nmax + 2):
        if len(act) == 0:
            break
        xa, fa, ra = x[act], xf[act], rs[act]
        N, dN, d2N = G.shape(ra, False)
        y = G.surface_point(fa, N)
        tau = G.tangents(fa, dN)
        d = xa - y
        F = np.einsum("mai,mi->ma", tau, d)                     # (x − y)·y,α
        c = np.einsum("mi,mi->m", d, np.einsum("mb,mbi->mi", d2N, fa))  # (x − y)·y,rs
        A = np.einsum("mai,mbi->mab", tau, tau)
        A[:, 0, 1] -= c
        A[:, 1, 0] -= c
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
        det = np.where(det != 0, det, np.inf)
        du = np.stack([A[:, 1, 1] * F[:, 0] - A[:, 0, 1] * F[:, 1],
                       A[:, 0, 0] * F[:, 1] - A[:, 1, 0] * F[:, 0]], axis=1) / det[:, None]
        conv = np.einsum("ma,ma->m", du, du) < tol2
        done[act[conv]] = True
        go = ~conv
        if n > nmax:
            break
        rs[act[go]] = ra[go] + du[go]
        act = act[go]
    redo = np.nonzero(~done)[0]                                   # triangles, not converged
    if len(redo):
        rs[redo], _ = G.closest_point(x[redo], xf[redo], is_tri[redo])
    return rs


class SlidingNodeOnFacet(ClosestPointInterface):
    TYPE = "sliding-node-on-facet"
    nodal = True
    relative_gap_criterion = True
    # penalty and tolerance are uninitialised in FEBio's constructor (semantics §9.1):
    # no default here, a file must give them
    DEFAULTS = {
        "laugon": 0, "tolerance": None, "penalty": None, "auto_penalty": 0, "two_pass": 0,
        "gaptol": 0.0, "fric_coeff": 0.0, "fric_penalty": 0.0, "minaug": 0, "maxaug": 10,
        "search_tol": 0.01, "ktmult": 0.0, "knmult": 1.0, "node_reloc": 0, "seg_up": 0,
        "search_radius": 0.0, "update_penalty": 0,
    }

    #: FEBio's lagged re-projection of paired nodes (:func:`warm_projection`, default): Newton
    #: from the previous ρ stops without applying a correction below |Δρ|² = 1e-10, so a
    #: paired node's projection lags by up to ~1e-5 in ρ. It is what FEBio computes: co15
    #: follows FEBio to 8e-13 instead of 8e-9, co02 to 2e-9 instead of 2e-6, and co16's Newton
    #: stalls where FEBio's does (440 iterations, FEBio 516; 396 with the exact point). The
    #: lag is a discontinuity of the residual: a block stuck on a flat under a tiny drag
    #: (tests/test_contact_friction.py, drag 0.002 with dtol 1e-3) then stalls at max_refs
    #: where the exact point converges in 44 iterations. False: the exact closest point,
    #: whose residual is smooth (set ``SlidingNodeOnFacet.lagged_projection = False``)
    lagged_projection = True

    #: a gap within this fraction of the secondary facet's size is round-off: the node touches
    touch_tol = 1e-12

    def _check_friction(self):
        pass

    # ------------------------------------------------------------------ search
    def update(self, x, iteration) -> bool:
        """Segment updates in iterations 0 … ``seg_up`` of a step (FEBio: ``niter <= seg_up``,
        so seg_up + 1 iterations; co36, seg_up = 4: its 5th iteration re-pairs the nodes in its
        line search), not restarted by an augmentation."""
        self._last_x = np.array(x, dtype=float, copy=True)
        self._last_iter = int(iteration)
        research = self.seg_up == 0 or iteration <= self.seg_up
        changed = False
        for p in self.passes:
            self._project(p, self._last_x, research)
            changed |= p.refresh_blocks()
        if self.friction and not self._history_started:
            self._start_history()
        return changed

    #: whether the friction histories hold the projection at activation (:meth:`_start_history`)
    _history_started = False

    def _start_history(self):
        """Slip reference before the first converged increment: the first projection of the
        interface (at activation, iteration 0 of the first increment, in the configuration the
        analysis starts from) of every node that projects onto the secondary surface *without
        being in contact* (g < 0), as if it were a converged state without traction.

        Read off FEBio's reference results. co21 (two-pass, the cylinder starts above the
        block, no gap within 1e-6): with it, FEBio's first iterate is reproduced (energy norm
        2.848838e-02 and the line-search step of the second iteration 0.569441 to 7 and 6
        digits; without: 2.843749e-02, 0.569589), and the 11 augmentations of the first step
        follow FEBio's to 3–4 digits (first rms gap 1.089181e-02 against FEBio's 1.089078e-02;
        without: 1.091678e-02); over the whole run du 1.2e-2 → 8.4e-3. co16 (the nodes touch
        the secondary surface at t = 0, g = 0): FEBio's first step is the one without friction
        history (its iterations to 7 digits; a reference at the touching nodes departs from
        them in the 6th iteration), so nodes in contact at activation start without one, their
        slip measured from the end of the first increment, as before. The slip is then
        Δξ = ξ − ξ₀ from that projection (Laursen 2002 §5.2: the convected coordinates of the
        last converged state; at t = 0 that is the initial configuration)."""
        self._history_started = True
        for p in self.passes:
            h = p.fric
            sep = (p.facet >= 0) & (p.gap < 0)
            h.facet = np.where(sep, p.facet, -1)
            h.rs = np.where(sep[:, None], p.rs, 0.0)
            h.ref_facet, h.ref_rs = h.facet.copy(), h.rs.copy()

    def _project(self, p: Pass, x, research: bool):
        """Projection of the primary nodes onto the secondary surface (FEBio's pairing, read off
        its reference results: co15 and co36 follow it iteration by iteration).

        * A node paired with a facet keeps it as long as its projection onto that facet is
          inside (within ``search_tol``).
        * Without segment updates (``seg_up``) a paired node keeps its facet even when its
          projection leaves it: natural coordinates, point and normal of the facet's extended
          bilinear patch (co36, step 4 from its 6th iteration on); unpaired nodes stay unpaired.
        * With segment updates, a node whose projection left its facet is searched over all
          facets (:meth:`_search`).
        * A paired node that then projects inside no facet lies in the blind zone of a convex
          edge or vertex. It goes to the closest point of the secondary surface, on a facet
          that holds that point: the one it had at the start of the step if that one does,
          else its current one, else the highest index (co36: the nodes on the symmetry plane
          in step 1; in step 4 a node that slid across an edge goes back to the step's facet,
          in step 6 one near a vertex goes to the facet of the closest edge; FEBio's printed
          line-search steps to 6 digits). The facet normal there gives the gap, the
          multiplier is kept. If that point is on the free boundary the node is released
          (co04).
        * Unpaired nodes are searched only when segments are updated.
        * A node lying on the secondary surface to round-off (|g| ≤ ``touch_tol`` · facet
          size) has g = 0: it touches (co15: one node touches at t = 0, and FEBio counts it as
          in contact in the first stiffness). In the second pass of a two-pass interface such
          a node is *not* in contact (its gap is set just below zero, −``touch_tol`` · size):
          co20 (co15's tubes with friction and the surfaces swapped) has the same touching
          pair, the touching node now in the second pass, and FEBio's first iterate (energy
          norm 2.386564e-02, displacement norm 13.13280, 7 digits) is reproduced only without
          it in the stiffness (with it: 2.368358e-02, 10.17283); the touching nodes of co15
          and co16 are in the first pass. Which of round-off or the pass decides this in
          FEBio these three problems cannot tell apart.
        """
        cloud = FacetCloud(x[p.M.conn4], p.M.is_tri, x[p.M.nodes])
        xp = p.points(x)
        R = self.search_radius
        old = p.facet.copy()
        idx = np.nonzero(old >= 0)[0]
        if self.lagged_projection:              # FEBio's re-projection from the last ρ
            facet = np.full(p.m, -1, dtype=np.int64)
            rs = np.zeros((p.m, 2))
            dist = np.full(p.m, np.inf)
            if len(idx):
                f = old[idx]
                tri = cloud.is_tri[f]
                prs = warm_projection(xp[idx], cloud.xf[f], tri, p.rs[idx])
                y = G.surface_point(cloud.xf[f], G.shape(prs, tri)[0])
                rs[idx] = prs
                dist[idx] = np.linalg.norm(xp[idx] - y, axis=-1)
                facet[idx] = np.where(G.inside(prs, tri, self.search_tol), f, -1)
        else:
            facet, rs, dist = closest_point_search(xp, cloud, self.search_tol,
                                                   pairs=(idx, old[idx]))
        lost = np.nonzero((facet < 0) & (old >= 0))[0]
        if not research:
            if len(lost):                       # kept on the extended patch of its facet
                f = old[lost]
                tri = cloud.is_tri[f]
                if not self.lagged_projection:  # (lagged: rs already holds its projection)
                    rs[lost] = G.closest_point(xp[lost], cloud.xf[f], tri)[0]
                y = G.surface_point(cloud.xf[f], G.shape(rs[lost], tri)[0])
                facet[lost] = f
                dist[lost] = np.linalg.norm(xp[lost] - y, axis=-1)
        else:
            redo = np.nonzero(facet < 0)[0]
            if len(redo):
                max_dist = R if R > 0 else 4.0 * cloud.Rf
                facet[redo], rs[redo], dist[redo] = self._search(xp[redo], cloud, max_dist)
            stay = np.nonzero((facet < 0) & (old >= 0))[0]
            if len(stay):
                f = self._blind_zone_facet(p, cloud, xp[stay], old[stay], stay)
                rsc, _, dc = G.closest_point_on_facet(xp[stay], cloud.xf[f], cloud.is_tri[f])
                ok = self._interior(p.M, f, rsc)
                stay = stay[ok]
                facet[stay], rs[stay], dist[stay] = f[ok], rsc[ok], dc[ok]
        self._store_projection(p, x, xp, facet, rs, dist,
                               lambda f: self.touch_tol * cloud.radii[f])
        if p is not self.passes[0]:
            t0 = np.nonzero((p.facet >= 0) & (p.gap == 0.0))[0]
            p.gap[t0] = -self.touch_tol * cloud.radii[p.facet[t0]]

    def _blind_zone_facet(self, p: Pass, cloud: FacetCloud, xp, old, which) -> np.ndarray:
        """For points xp that project inside no facet: a facet holding the closest point of the
        surface (to round-off) — the point's facet at the start of the step if it is one of
        them, else its current facet ``old``, else the highest index."""
        dn = self._distance_to_surface(xp, cloud)
        pi, fi = cloud.ball(xp, dn + cloud.Rf * (1 + 1e-9) + 1e-12)
        _, _, d = G.closest_point_on_facet(xp[pi], cloud.xf[fi], cloud.is_tri[fi])
        near = d <= dn[pi] + self.touch_tol * cloud.radii[fi]
        pi, fi = pi[near], fi[near]
        committed = self._pair_committed
        start = (committed[self.passes.index(p)][0][which] if committed is not None
                 else np.full(len(xp), -1, dtype=np.int64))
        score = 2 * (fi == start[pi]) + (fi == old[pi])
        order = np.lexsort((-fi, -score, pi))          # per point: best score, highest index
        first = np.ones(len(order), dtype=bool)
        first[1:] = pi[order][1:] != pi[order][:-1]
        sel = order[first]
        out = old.copy()
        out[pi[sel]] = fi[sel]
        return out

    def _interior(self, M, f, rs) -> np.ndarray:
        """Whether the points ρ on the boundary of facets f lie on an interior edge (shared by
        two facets of M) or an interior vertex (on no free edge) rather than on M's free
        boundary."""
        cache = self.__dict__.setdefault("_topology", {})
        topo = cache.get(id(M))
        if topo is None:
            conn = M.conn_pad
            rows = []
            for k in range(4):
                a, b = conn[:, k], conn[:, (k + 1) % 4]
                if k == 2:                                     # tri edge 2-0 in slot 2
                    b = np.where(M.is_tri, conn[:, 0], b)
                rows.append(np.sort(np.column_stack([a, b]), axis=1))
            E = np.stack(rows, axis=1)                         # (nf, 4, 2), tri slot 3: junk
            valid = np.ones(E.shape[:2], dtype=bool)
            valid[M.is_tri, 3] = False
            keys, inv, cnt = np.unique(E[valid], axis=0, return_inverse=True,
                                       return_counts=True)
            shared = np.zeros(E.shape[:2], dtype=bool)
            shared[valid] = cnt[inv.ravel()] >= 2
            free_nodes = np.unique(keys[cnt == 1].ravel())
            topo = cache[id(M)] = (shared, free_nodes)
        shared, free_nodes = topo
        tri = M.is_tri[f]
        r, s = rs[:, 0], rs[:, 1]
        e = 1e-10
        on = np.where(tri[:, None],
                      np.column_stack([s <= e, r + s >= 1 - e, r <= e, np.zeros_like(r, bool)]),
                      np.column_stack([s <= -1 + e, r >= 1 - e, s >= 1 - e, r <= -1 + e]))
        n_on = on.sum(1)
        edge_ok = np.where(on, shared[f], True).all(1)
        # a vertex: the node shared by the two edges it lies on (edge k runs from node k to
        # node k + 1; on the first and the last edge: node 0)
        last = np.where(tri, 2, 3)
        first = np.argmax(on, axis=1)
        k2 = np.where(on[:, 0] & on[np.arange(len(f)), last], 0, (first + 1) % 4)
        vnode = M.conn4[f, k2]
        vertex_ok = ~np.isin(vnode, free_nodes)
        return np.where(n_on == 1, edge_ok, np.where(n_on >= 2, vertex_ok, True))

    @staticmethod
    def _distance_to_surface(xp, cloud: FacetCloud) -> np.ndarray:
        """Distance of each point to the secondary surface itself (facets restricted to their
        edges and vertices)."""
        dn, _ = cloud.node_tree.query(xp)
        pi, fi = cloud.ball(xp, dn + cloud.Rf * (1 + 1e-9) + 1e-12)
        _, _, d = G.closest_point_on_facet(xp[pi], cloud.xf[fi], cloud.is_tri[fi])
        dmin = np.full(len(xp), np.inf)
        np.minimum.at(dmin, pi, d)
        return dmin

    def _search(self, xp, cloud: FacetCloud, max_dist: float):
        """Closest inside projection of the points xp over all facets (as
        :func:`.search.closest_point_search`); facets whose distances differ by round-off only
        (≤ ``touch_tol`` · facet size, e.g. a node sitting on a secondary node or edge) are a
        tie, won by the highest facet index (co15: FEBio's pairing of the two nodes where the
        tubes touch at t = 0 is reproduced that way, and only that way, in both passes)."""
        m = len(xp)
        facet = np.full(m, -1, dtype=np.int64)
        rs = np.zeros((m, 2))
        dist = np.full(m, np.inf)
        if m == 0 or len(cloud) == 0:
            return facet, rs, dist
        dn, _ = cloud.node_tree.query(xp)
        r = dn + cloud.Rf * (1 + 1e-9) + 1e-12
        if max_dist is not None and max_dist > 0:
            r = np.where(dn <= max_dist, r, -1.0)
        pi, fi = cloud.ball(xp, r)
        if len(pi) == 0:
            return facet, rs, dist
        tri = cloud.is_tri[fi]
        prs, conv = G.closest_point(xp[pi], cloud.xf[fi], tri)
        d = np.linalg.norm(xp[pi] - G.surface_point(cloud.xf[fi], G.shape(prs, tri)[0]), axis=-1)
        ok = conv & G.inside(prs, tri, self.search_tol)
        if not np.any(ok):
            return facet, rs, dist
        pi, fi, prs, d = pi[ok], fi[ok], prs[ok], d[ok]
        dmin = np.full(m, np.inf)
        np.minimum.at(dmin, pi, d)
        tie = d <= dmin[pi] + self.touch_tol * cloud.radii[fi]
        pi, fi, prs, d = pi[tie], fi[tie], prs[tie], d[tie]
        order = np.lexsort((-fi, pi))                 # per point, the highest facet first
        first = np.ones(len(order), dtype=bool)
        first[1:] = pi[order][1:] != pi[order][:-1]
        sel = order[first]
        facet[pi[sel]], rs[pi[sel]], dist[pi[sel]] = fi[sel], prs[sel], d[sel]
        return facet, rs, dist

    def _init_friction(self):
        self.mu = self.num("fric_coeff")
        self.eps_t = self.num("fric_penalty")
        self.ktmult = self.num("ktmult")
        self.friction = self.mu * self.eps_t > 0
        self.X0 = np.asarray(self.problem.X, dtype=float)
        for p in self.passes:
            p.fric = FrictionHistory(p.m, 2, al=self.laugon == 1) if self.friction else None

    # ------------------------------------------------------------------ friction
    def _friction(self, p: Pass, x, act, tn, eps, fe, Ke):
        h = p.fric
        h.reset_working()
        found = p.facet >= 0
        # the next step's history: the projection of every projected node
        h.cur_facet = np.where(found, p.facet, -1)
        h.cur_rs = np.where(found[:, None], p.rs, 0.0)
        act = act[tn[act] > 0]
        if len(act) == 0:
            return
        a = len(act)
        f = p.facet[act]
        tri = p.M.is_tri[f]
        rs = p.rs[act]
        Ms, _, _, tau, met, minv = tangential_basis(x[p.M.conn4[f]], rs, tri)
        minv0 = tangential_basis(self.X0[p.M.conn4[f]], rs, tri)[5]
        # slip since the last converged step, in the current facet's coordinates
        hf = h.ref_facet[act]
        rs_p = remap_previous(x, p.M, f, hf, h.ref_rs[act])
        rs_p[hf < 0] = rs[hf < 0]
        # the trial state starts from the multiplier (converged traction / AL multiplier)
        lf = h.lam_facet[act]
        t_p = carry_covariant(x, p.M, h.lam_t[act], lf, h.lam_rs[act], f, tau)
        t_p[lf < 0] = 0.0
        eps_t = np.full(a, self.eps_t)
        t, t_tr, nrm, slip = laursen_traction(t_p, met, minv0, rs - rs_p, eps_t, self.mu,
                                              tn[act])
        tT = np.einsum("ma,mab,mbi->mi", t, minv, tau)      # t_T = t_α m^αβ τ_β
        h.cur_t[act], h.cur_vec[act] = t, tT
        h.cur_n[act] = np.where(slip, self.mu * tn[act], nrm)
        h.cur_ttr[act] = t_tr
        h.cur_vtr[act] = np.einsum("ma,mab,mbi->mi", t_tr, minv, tau)
        h.cur_ntr[act] = nrm
        h.stick[act], h.slip[act] = ~slip, slip
        kp = p.Np.shape[1]
        k = kp + 4
        A = p.A[act]
        S = np.concatenate([p.Np[act], -Ms], axis=1)                      # (a, k)
        fe[act] += -(A[:, None, None] * S[:, :, None] * tT[:, None, :]).reshape(a, 3 * k)
        if Ke is None:
            return
        # fe = −A t_α m^αβ T_β with T_β = [N_a τ_β ; −M_b τ_β]; main terms (fixed basis):
        # ∂fe = −A m^αβ T_β ⊗ ∂t_α, stick ∂t_α = −ε_T m_αγ D^γ, D = m⁻¹ T (= ∂ξ/∂u at g = 0)
        T = (S[:, None, :, None] * tau[:, :, None, :]).reshape(a, 2, 3 * k)
        D = np.einsum("mab,mbk->mak", minv, T)
        dttr = -eps_t[:, None, None] * np.einsum("mab,mbk->mak", met, D)
        stick_k = nrm <= self.mu * p.lam[act]
        dt = np.where(stick_k[:, None, None], dttr, 0.0)
        if self.ktmult:
            # consistent slip tangent ∂(μ t_n t̂): μ t̂ ⊗ ∂t_n + μ t_n/‖t^tr‖ (I − t̂ t̂ᵀm₀⁻¹) ∂t^tr
            nu, _ = G.normal(tau)
            Nf = (S[:, :, None] * nu[:, None, :]).reshape(a, 3 * k)
            inv = 1.0 / np.where(nrm > 0, nrm, 1.0)
            that = t_tr * inv[:, None]
            P = np.eye(2)[None] - np.einsum("ma,mb->mab", that,
                                            np.einsum("mbc,mc->mb", minv0, that))
            dsl = (-(self.mu * eps[act])[:, None, None] * that[:, :, None] * Nf[:, None, :]
                   + (self.mu * tn[act] * inv)[:, None, None]
                   * np.einsum("mab,mbk->mak", P, dttr))
            dt = dt + self.ktmult * np.where(stick_k[:, None, None], 0.0, dsl)
        Ke[act] += -np.einsum("m,mak,mal->mkl", A, D, dt)

    def _friction_norms(self):
        f0 = f1 = 0.0
        for p in self.passes:
            f0 += float(np.sum(p.fric.lam_n ** 2))
            f1 += float(np.sum(p.fric.augmented(self.mu * p.lam)[2] ** 2))
        return f0, f1

    def _friction_augment(self, p: Pass):
        # called after the normal multipliers were updated: the cone of the new λ
        p.fric.augment(self.mu * p.lam)
