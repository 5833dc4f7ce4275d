"""Tied interfaces: ``tied-node-on-facet`` (semantics §5.5) and ``tied-elastic``.

tied-node-on-facet: at activation (the first ``update`` call) every primary node is projected
onto the secondary surface (closest point, inside within ``search_tolerance``; nodes farther
than ``max_distance`` (> 0) stay free) and its facet and natural coordinates ρ₀ are stored for
good. Vector gap g = x − y(ρ₀), traction T = λ + ε g (no bracket), ε = penalty(t); nodal force
f = A_n [T ; −M_b(ρ₀) T] with the node's reference area A_n (nodal integration as
sliding-node-on-facet). The force is linear in x, Ke = ε A_n [I ; −M_b I]⊗[I ; −M_b I].
Augmentation (laugon = 1): pctn = |‖λ + εg‖ − ‖λ‖| / ‖λ + εg‖ over all nodes; converged if
pctn < tolerance (and naug ≥ minaug, or naug ≥ maxaug); otherwise λ ← λ + εg.

tied-elastic: the primary Gauss points are projected
along the primary normal (ray, as sliding-elastic) at activation; then the vector tie
g = x_p − y(ρ₀) − g₀ at the Gauss points, g₀ being the gap at activation (FEBio keeps an
initial gap instead of pulling it closed: co53 matches only that way), ε =
penalty · auto-penalty (if on); multipliers always updated with the sliding-elastic test
(sums of squares). The traction T = λ + ε g is integrated over the *current* primary surface,
f = [N_a T ; −M_b T] j w with j = |x,ξ × x,η| (as sliding-elastic): co52's first iterate after
the tie engages (step 11) reproduces FEBio's residual and energy norms to 7 digits only that
way (with the reference area they differ by 4e-3). The stiffness is ε j w S⊗S plus the exact
area-change term K[b, a] += w S_b T ⊗ ∂j/∂x_a (not symmetric). With a symmetric global matrix
the system enters it transposed (:func:`febkit.solver.system.symmetric_storage`: FEBio's
symmetric storage keeps the lower triangle), which reproduces every iterate of co52/co53 — all
21 steps to 7 digits, 114 iterations; read as the upper triangle the same tangent gives 102
iterations and a failed step, and leaving the term out 73.
"""
from __future__ import annotations

import numpy as np

from . import geometry as G
from .base import ContactInterface, Pass
from .kernels import primary_point, tied_kernel
from .penalty import auto_penalty_facets
from .search import FacetCloud, closest_point_search, ray_search

__all__ = ["TiedNodeOnFacet", "TiedElastic"]


class _Tied(ContactInterface):
    always_update = False

    def _setup_passes(self, passes):
        self.passes = passes
        for p in self.passes:
            p.lam = np.zeros((p.m, 3))
        self.initialised = False

    def _activate(self, x):
        raise NotImplementedError

    def update(self, x, iteration) -> bool:
        self._last_x = np.array(x, dtype=float, copy=True)
        if not self.initialised:
            self._activate(self._last_x)
            self.initialised = True
            changed = False
            for p in self.passes:
                changed |= p.refresh_blocks()
            return changed
        return False

    def _gvec(self, p: Pass, x):
        M, _, _ = G.shape(p.rs, p.M.is_tri[np.maximum(p.facet, 0)])
        y = G.surface_point(x[p.M.conn4[np.maximum(p.facet, 0)]], M)
        g = p.points(x) - y
        return np.where((p.facet >= 0)[:, None], g, 0.0), M

    def evaluate(self, x, stiffness: bool):
        x = np.asarray(x, dtype=float)
        if not self.initialised:
            self.update(x, 0)
        out = []
        eps0 = self.penalty_scale
        for p in self.passes:
            g, M = self._gvec(p, x)
            eps = p.eps * eps0
            kp = p.Np.shape[1]
            k = 3 * (kp + 4)
            fe = np.zeros((p.m, k))
            Ke = np.zeros((p.m, k, k)) if stiffness else None
            act = np.nonzero(p.facet >= 0)[0]
            if len(act):
                A, dA = self._area(p, x, act)
                fa, Ka = tied_kernel(p.Np[act], M[act], g[act], p.lam[act], eps[act], A,
                                     stiffness)
                fe[act] = fa.reshape(len(act), k)
                if stiffness:
                    if dA is not None:
                        # the exact area-change term (f_b / A) ⊗ ∂A/∂x_a (module docstring)
                        F = fa.reshape(len(act), k) / A[:, None]
                        Ka[:, :, :dA.shape[1]] += F[:, :, None] * dA[:, None, :]
                    Ke[act] = Ka
            T = p.lam + eps[:, None] * g
            p.gap = np.linalg.norm(g, axis=1)
            p.tn = np.where(p.facet >= 0, np.linalg.norm(T, axis=1), 0.0)
            out.append((fe, Ke))
        return out

    def _area(self, p: Pass, x, act):
        """Integration weights of the points ``act`` and their derivative (m, 3·kp) with
        respect to the primary nodes (None: constant weights)."""
        return p.A[act], None

    def augment(self, x, naug: int) -> bool:
        if self.laugon != 1:
            return True
        x = np.asarray(x, dtype=float)
        tol = self.num("tolerance")
        old, new = [], []
        maxgap = 0.0
        for p in self.passes:
            g, _ = self._gvec(p, x)
            on = p.facet >= 0
            if np.any(on):
                maxgap = max(maxgap, float(np.max(np.linalg.norm(g[on], axis=1))))
            old.append(p.lam)
            new.append(np.where((p.facet >= 0)[:, None], p.lam + (p.eps * self.penalty_scale)[:, None] * g, 0.0))
        o, n = np.concatenate(old), np.concatenate(new)
        if self.always_update:
            L0, L1 = float(np.sum(o ** 2)), float(np.sum(n ** 2))
        else:
            L0, L1 = float(np.sqrt(np.sum(o ** 2))), float(np.sqrt(np.sum(n ** 2)))
        pctn = abs(L1 - L0) / L1 if L1 != 0 else abs(L1 - L0)
        conv = not (tol > 0 and pctn >= tol)
        if naug < int(self.num("minaug")):
            conv = False
        if naug >= int(self.num("maxaug")):
            conv = True
        if self.always_update or not conv:
            for p, v in zip(self.passes, new):
                p.lam = v
        self.last_augment = {"pctn": pctn, "maxgap": maxgap, "normL0": L0, "normL1": L1}
        return conv


class TiedNodeOnFacet(_Tied):
    TYPE = "tied-node-on-facet"
    nodal = True
    DEFAULTS = {
        "laugon": 0, "tolerance": 0.01, "penalty": 1.0, "minaug": 0, "maxaug": 10,
        "search_tolerance": 1e-4, "offset_shells": 0, "max_distance": 0.0, "special": 1,
        "node_reloc": 0,
    }

    def __init__(self, component, model, problem):
        super().__init__(component, model, problem)
        self._setup_passes([Pass(self.primary, self.secondary, nodal=True)])

    def _activate(self, x):
        p = self.passes[0]
        cloud = FacetCloud(x[p.M.conn4], p.M.is_tri, x[p.M.nodes])
        dmax = self.num("max_distance")
        facet, rs, dist = closest_point_search(p.points(x), cloud, self.num("search_tolerance"),
                                               max_dist=dmax if dmax > 0 else None)
        if dmax > 0:
            facet = np.where(dist <= dmax, facet, -1)
        p.facet, p.rs = facet, rs


class TiedElastic(_Tied):
    TYPE = "tied-elastic"
    nodal = False
    always_update = True
    symmetric = False
    DEFAULTS = {
        "laugon": 0, "tolerance": 0.1, "gaptol": 0.0, "penalty": 1.0, "auto_penalty": 0,
        "update_penalty": 0, "two_pass": 0, "knmult": 1.0, "search_tol": 0.01,
        "symmetric_stiffness": 1, "search_radius": 1.0, "minaug": 0, "maxaug": 10,
        "flip_primary": 0, "flip_secondary": 0, "offset": 0.0,
    }

    def __init__(self, component, model, problem):
        super().__init__(component, model, problem)
        passes = [Pass(self.primary, self.secondary, nodal=False)]
        if bool(self.num("two_pass")):
            passes.append(Pass(self.secondary, self.primary, nodal=False))
        if bool(self.num("auto_penalty")):
            for p in passes:
                p.eps = auto_penalty_facets(p.S, problem)[p.S.ip_facet]
        self._setup_passes(passes)

    def _activate(self, x):
        for p in self.passes:
            cloud = FacetCloud(x[p.M.conn4], p.M.is_tri, x[p.M.nodes])
            xp, _, n = primary_point(x[p.pnodes_x], p.Np, p.dNp)
            nu = n / np.linalg.norm(n, axis=1)[:, None]
            facet, rs, _ = ray_search(xp, nu, cloud, self.num("search_tol"),
                                      self.num("search_radius"))
            p.facet, p.rs = facet, rs
            p.g0 = None
            p.g0 = self._gvec(p, x)[0]      # the gap at activation is kept, not closed

    def _gvec(self, p: Pass, x):
        g, M = super()._gvec(p, x)
        g0 = getattr(p, "g0", None)
        return (g if g0 is None else g - g0), M

    def _area(self, p: Pass, x, act):
        """A = j w on the current primary surface, j = |t₁ × t₂|, and ∂A/∂x_a =
        w (∂N_a/∂ξ t₂ × ν + ∂N_a/∂η ν × t₁), ν = t₁ × t₂ / j."""
        _, t, n = primary_point(x[p.pnodes_x[act]], p.Np[act], p.dNp[act])
        j = np.linalg.norm(n, axis=1)
        nu = n / j[:, None]
        w = p.S.ip_w[act]
        dN = p.dNp[act]
        dA = w[:, None, None] * (dN[:, :, 0, None] * np.cross(t[:, 1], nu)[:, None, :]
                                 + dN[:, :, 1, None] * np.cross(nu, t[:, 0])[:, None, :])
        return w * j, dA.reshape(len(act), -1)
