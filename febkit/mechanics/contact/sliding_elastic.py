"""``sliding-elastic`` (SE, semantics §5.4; Zimmerman & Ateshian, J. Biomech. Eng. 140 (2018)
081013 for FEBio's formulation; Puso & Laursen, CMAME 193 (2004) 601 for facet-based
Gauss-point integration).

Contact points: the Gauss points of the primary facets (QUAD4G4 / TRI3G3). Each point is
projected along its *current primary* normal ν onto the secondary surface (ray intersection,
inside within ``search_tol``, facet facing the point, |g| ≤ ``search_radius``, a facet
counting only if the strict intersection of :func:`.geometry.ray_intersect_strict` meets it;
a point keeps its facet while its ray still meets it, else the intersection with the
largest gap wins — FEBio's rules, see below): q = x_p − g ν, g = ν·(x_p − q) + offset
(> 0 = penetration).
A point is
released (λ = 0, no contact) when it does not project, when g > search_radius (> 0), or —
without ``tension`` — when λ + ε g < 0. Traction t = −⟨λ + ε g⟩ ν, integrated over the *current*
primary surface: f = [N_a t ; −M_b t] |j| w. ε = penalty(t) · ε_facet · psf, with the
auto-penalty ε_facet of the point's own facet (computed for both surfaces, used by the pass
whose points lie on that surface) and psf = penalty_sf^naug (capped by max_penalty_sf).

Auto-penalty modulus (measured). ε_facet = E_n A/V as §5.1, but FEBio's E_n is *not* the
uniaxial modulus along n: it is 1/(m·S m) with S the plain inverse of the 6×6 Voigt tangent
and m = (n₁², n₂², n₃², 2n₁n₂, 2n₂n₃, 2n₁n₃) (:func:`.penalty.modulus_voigt`, used by every
interface's auto-penalty), i.e. the shear compliance enters 4× too large; for an isotropic material with ν = 0, E_n = E/(1 + 6 Σ_{i<j} n_i²n_j²). It
equals E for facets normal to a coordinate axis, which is why the flat single-pass problems
(co40, co46) matched with the true modulus and the cylinders did not. How it was found: at
FEBio's converged final state of co07, the nodal contact forces equilibrium needs (f_int at
the contact nodes) were fitted with one factor per angular column of primary facets on
febkit's point tractions; the fit (rel. residual 8e-4, the same from the cylinder's rows and
from the block's) gave factors 1, 0.910, 0.742, 0.587, 0.483, 0.425 at facet tilts 0°, 7°, 14°,
21°, 28°, 35.5° — independent of the gap along the cylinder axis, i.e. a per-facet penalty,
and ≈ 1/(1 + 6 sin²θ cos²θ). With this modulus:

* co07 (two-pass, cylinder E = 1e4, ν = 0): first iterate R·R 30.848739 and |Δu·R| 0.72597366
  (FEBio 3.084874e+01, 7.259737e-01; before 35.17, 0.7846); R·R at FEBio's converged state
  6.4e-8 (before 2.0e-2);
* co34 (two-pass, rigid interface): first iterate 0.11657625 / 3.6797899e-3 (FEBio
  1.165762e-01 / 3.679790e-03); R·R at FEBio's final state 1.3e-6 (before 5.1e-3).

The change of the pairing, two-pass weighting or gaps that the first two-pass
investigation looked for is not needed: the second pass of co07 (E = 1 block) carries
ε ≈ 0.05 and is irrelevant to the force balance (the fit gives it weight 0).

Tangent (measured on the second iterate, full Newton, line search 1 in FEBio's log):

* ``knmult`` = 1 (co34, non-symmetric solver): the exact linearisation — change of the
  current area and normal, of the gap along the moving ray and of the secondary shape
  functions at the moving intersection — reproduces FEBio's second iterate to 7 digits
  (R·R 4.904559e-6, |Δu·R| 1.886537e-5, Δu·Δu 5.053102e-4);
* ``knmult`` = 0: the reduced tangent of :func:`.kernels.ray_kernel` — ε j w 𝐍⊗𝐍 on the
  plain gap variation ν·(δx_p − Σ M_b δy_b), t_n w [N_a ; −M_b] ∂n (area-normal change) and
  −t_n w n ⊗ ∂M_b with the intersection moving by τ^α·(δx_p − Σ M_b δy_b) only. co07
  (symmetric matrix, lower triangle): 3.587463e-2 / 1.630204e-2 / 5.533665e-2, FEBio's
  numbers to all 7 printed digits (exact tangent 6.56e-2 / 2.31e-2 / 5.32e-2; without the
  shape-function term 3.587441e-2; with the exact ∂ρ in it 5.19e-2; main term alone
  3.565e-2). co07 then takes FEBio's 182 iterations, every step equal, and ends within
  2.4e-8 of FEBio's displacements. Same tangent with a non-symmetric matrix: kb11's first
  solve (contact active in the reference state) E 571.8627 / Δu·Δu 269.2290 vs FEBio's
  571.8624 / 269.2287 (without the shape-function term 571.8296 / 269.1763); co41 then takes
  FEBio's iteration count in all 10 steps; co40's second iterate is close but not exact
  (Δu·Δu 4.8073e-4 vs 4.8045e-4; without the term 4.691e-4, exact tangent 4.768e-4), 47
  iterations vs FEBio's 48 (41 with the exact tangent);
* friction makes knmult 1 (§5.4); without ``<knmult>`` it is FEBio's default 0.

With a symmetric global matrix (co07) only the lower triangle of the element matrices
reaches the solver, as in FEBio's symmetric storage
(:func:`febkit.solver.system.symmetric_storage`).

Augmented Lagrangian: multipliers are always updated, λ ← ⟨λ + εg⟩; then lnorm =
|normL1 − normL0| / normL1 with normL0, normL1 the *sums of squares* of the old and new
multipliers, and maxgap = max |g| over the points in contact; converged if lnorm < tolerance
(when > 0) and maxgap < gaptol (when > 0), not before ``minaug``, always at ``maxaug``. Skipped
(converged) when both tolerance and gaptol are ≤ 0.

Coulomb friction (``fric_coeff`` > 0; Zimmerman & Ateshian 2018, FEBio Theory Manual §7.1.9;
see :mod:`.friction`). The tangential penalty is the
normal one, ε. Stick: t^tr = λ⃗ − ε (x_p − y(ξₚ)), y(ξₚ) the current position of the
secondary point of reference; stick if |t_τ| ≤ μ|t_n| (t = t^tr), else slip,
t = −t_N ν + μ t_N t_τ/|t_τ| with t_N = ⟨λ + εg⟩ from the normal gap. Forces on the current
area, f = −w j [N_a t ; −M_b t], M_b taken at the reference point ξₚ for a sticking point and
at the current intersection for a slipping one; the stiffness is the exact derivative for
stick, and for slip the frictionless part plus the derivative of μ t_N j t̂ (normal coupling,
area change and the turning of t̂) — with these, co46's iteration counts equal FEBio's in all
100 steps. Read off FEBio's reference results:

* the reference point ξₚ is the intersection found by the evaluations of the *first*
  iteration of each time step (the initial residual and the first line search) at the
  points *in contact* there (not released: λ + εg ≥ 0); it is not carried across steps. A
  point without a reference — released or not projected in the first iteration — slips for
  the rest of the step ("slip upon first contact"), along FEBio's s₁, the tangential relative
  motion since the last converged state (:meth:`SlidingElastic._slip_tangent`). co47 step 1,
  iterate 7 (no contact at the base point or at small s; 8 points per pass in contact at
  the trial s ≈ 0.47, 4 of them separated in the first iteration): s = 0.083343, R·R
  1.702775e-04, energy 6.418010e-05, Δu·Δu 1.462992e-02, FEBio's numbers to all printed
  digits (before: 0.082444 with references set for every projected point and for later
  first contacts; 0.082124 with the references restricted but the friction of the
  reference-less points dropped, the converged-intersection direction being undefined in
  step 1) (co46: the recovered stick tractions measure the slip after the first iterate only,
  and with this rule co46 matches FEBio to 1e-12 with identical iteration counts);
* the stick reaction goes to the secondary at the reference point (co44, deformable
  secondary: FEBio's residuals at every iterate of the first sliding steps are reproduced to
  6 digits only that way);
* a point that only touches (g = 0) gets no stiffness (co45's first iterate);
* slip direction t̂: along the trial traction once the point has moved on the secondary
  surface since its reference was set; while its vector gap has no tangential part (the
  evaluations of a step's first iteration, which reset the reference, or a first contact)
  the friction opposes the point's tangential motion since the last converged state,
  t̂ = −(x_p − y(ξ_c))_τ/|…| with ξ_c the converged intersection, and gets no ∂t̂ stiffness —
  so at a step's initial residual (no motion yet) a slipping point carries the normal
  traction −t_N ν alone, even though |λ⃗_τ| > μ t_N. co45 (μ = 0.02, all points slip from
  step 11): restarted from FEBio's step 10, step 11's first iterate is R·R 1.661921e-05,
  |Δu·R| 7.500989e-05 and the second Δu·Δu 3.690354e-04, FEBio's numbers to all printed
  digits (no friction at these points: 1.335e-05; friction along the trial: 1.178e-05); the
  full run then reaches t = 1 (it stopped with a negative Jacobian at t = 0.24 before).
  Found first on co44, where the first points slip in step 38 and FEBio's step 39 starts "as
  if their tangential multipliers were dropped": in the full run step 39's initial residual
  is now R·R 4.626824e-05 and its first iterate 1.902043e-05, Δu·Δu 1.461904e-03 (FEBio
  4.626841e-05, 1.902051e-05, 1.461911e-03; before 5.12e-06 and 1.08e-06), the first four
  iterates of the step equal FEBio's, and at FEBio's converged state of step 39 the
  equilibrating tractions (least-squares fit of the elastic forces at the 4 contact points)
  are t = λ⃗ − ε (x − y(ξₚ)) with the *full* multiplier λ⃗ of step 38 and ξₚ the first
  iterate's intersection (anchor within 5e-5 in r, s) — the multiplier is kept, only the
  friction force of the reset evaluations differs. A slip direction from the vector gap
  (−g⃗_τ/|g⃗_τ|) in all evaluations also gives these numbers but not FEBio's last iterates of
  step 38, which the trial direction reproduces (all 13). co44 then stays within 4e-6 of
  FEBio's displacements in every step (2.3e-2 at the end before);
* augmented Lagrangian: active/passive update with both multipliers taken from the current
  traction, λ⃗ ← t, λ ← −t·ν; the convergence norms are sums of |λ⃗|² over the sticking
  points and of λ² (the normal multiplier, old and new) over the slipping ones: co44's step 38
  2.070824e-02, 1.459771e-02, 7.144235e-03 (FEBio 2.071340e-02, 1.459424e-02, 7.142264e-03;
  with |λ⃗|² for all 2.79e-2, 1.00e-2, 5.41e-3), co45's step 10 to all 7 printed digits;
* the multipliers λ⃗ persist across steps and carry the stick memory from step to step.

Ruled out (co44/co45, restarted from FEBio's converged states): resetting the reference only
at the initial residual (breaks co44 from step 26 on); the slipping points' stiffness at a
step's first reformation taken from the previous step's stick/slip state (co45's first Δu
1.01 vs FEBio's 0.372); dropping the tangential multiplier of slipping points in the
augmentation (co44's step-38 norms 4.4e-2, 9.4e-2). co45 departs in step 12 (FEBio: 27
iterations and 2 augmentations, febkit 12 and none; 1e-1 apart at the step's end, 1.4e-5 at
t = 1).

Projection rules (measured). *Largest gap*: in co48's second pass (block points onto a
faceted cylinder) points near the cylinder's facet edges have rays that meet both
neighbouring facets within ``search_tol``; FEBio keeps the intersection with the larger gap
(20 points at the first iterate, gaps 0.010301 vs 0.010264). With it co48's first three
iterates equal FEBio's to every printed digit (R·R 1.374237e-02, 5.286946e-03, 2.179197e-03;
before 1.374174e-02, 5.286712e-03). *Strict intersection*: co47's step 1, iterate 8 has a
line-search trial (s = 13.3) where two points per pass meet a strongly warped quad whose
intersection takes Newton 5 corrections from the triangle start; FEBio treats them as not
meeting that facet (they fall to a neighbour with gap −0.083 and are released, 78 instead of
80 points per pass in contact). *Kept facet*: a point that has a facet keeps it while its ray
still meets it (within ``search_tol``); only the others are searched for. The largest gap
without the kept facet makes the real knee (``openknee_samples/knee_tet_default``, tri3
facets) stall at t = 0.995: 5–40 points per search sit on facet edges and switch facets
between iterates (R·R stays at 1e-3 with energy and displacement converged) until negative
Jacobians stop it. Measured (``tools/parity_table.py``), nearest |g| → largest gap → largest
gap + strict → all three: co34 2.5e-5 → 8e-8 → 8e-8 → 4.7e-7 of max |u|; kb11 7.8e-6 →
2.5e-9 (all three rules); co40 47 → 48 (48) iterations; co47 2.4e-4 → 2.6e-3 → 2.0e-4 →
2.2e-4 (stresses), 255 / 256 (243) iterations; co48 unchanged (6e-3); co07, co41, co44–co46
unchanged; the knee 16 steps / 102 iterations with and without them.
"""
from __future__ import annotations

import numpy as np

from . import geometry as G
from .base import ContactInterface, Pass
from .friction import FrictionHistory
from .kernels import primary_point, ray_geometry, ray_kernel
from .penalty import auto_penalty_facets
from .search import FacetCloud, ray_search

__all__ = ["SlidingElastic"]


class SlidingElastic(ContactInterface):
    TYPE = "sliding-elastic"
    nodal = False
    symmetric = False
    DEFAULTS = {
        "laugon": 0, "tolerance": 0.1, "gaptol": 0.0, "penalty": 1.0, "auto_penalty": 0,
        "update_penalty": 0, "two_pass": 0, "knmult": 0.0, "search_tol": 0.01,
        "symmetric_stiffness": 1, "search_radius": 1.0, "seg_up": 0, "tension": 0,
        "minaug": 0, "maxaug": 10, "node_reloc": 0, "fric_coeff": 0.0, "smooth_aug": 0,
        "flip_primary": 0, "flip_secondary": 0, "shell_bottom_primary": 0,
        "shell_bottom_secondary": 0, "offset": 0.0, "penalty_sf": 1.0, "max_penalty_sf": 0.0,
        "fric_penalty": 0.0, "ktmult": 0.0,
    }

    #: which intersection wins when a ray meets several facets (see the module docstring):
    #: "largest_gap" (FEBio's) or "nearest" (smallest |g|)
    pick = "largest_gap"
    #: a point keeps its facet while its ray still meets it (FEBio's; see the module docstring)
    keep_facet = True
    #: the strict intersection test (:func:`.geometry.ray_intersect_strict`), FEBio's
    strict = True

    def __init__(self, component, model, problem):
        super().__init__(component, model, problem)
        self.mu = self.num("fric_coeff")
        # semantics §5.4: friction makes knmult 1, i.e. the full linearisation, which is what
        # the kernels compute anyway
        self.friction = self.mu > 0
        # knmult: 0 (FEBio's default) = FEBio's reduced tangent, 1 = exact
        # (:func:`.kernels.ray_kernel`); only the convergence path depends on it
        self.knmult = 1.0 if self.friction else self.num("knmult")
        if self.num("tension"):
            self.tension = True
        else:
            self.tension = False
        self.two_pass = bool(self.num("two_pass"))
        self.passes = [Pass(self.primary, self.secondary, nodal=False)]
        if self.two_pass:
            self.passes.append(Pass(self.secondary, self.primary, nodal=False))
        if bool(self.num("auto_penalty")):
            # semantics §5.1: SE computes the auto-penalty of both surfaces
            eps_p = auto_penalty_facets(self.primary, problem)
            eps_s = auto_penalty_facets(self.secondary, problem)
            self.passes[0].eps = eps_p[self.primary.ip_facet]
            if self.two_pass:
                self.passes[1].eps = eps_s[self.secondary.ip_facet]
        self.search_tol = self.num("search_tol")
        self.search_radius = self.num("search_radius")
        self.seg_up = int(self.num("seg_up"))
        self.offset = self.num("offset")
        self.psf = 1.0
        self._last_iter = 0
        for p in self.passes:
            p.fric = FrictionHistory(p.m, 3, al=self.laugon == 1) if self.friction else None

    def begin_increment(self, x, t):
        super().begin_increment(x, t)
        self._xprev = np.array(x, dtype=float, copy=True)
        # the kept facets of a retried increment are those of the last converged one
        if self._facet_committed is not None:
            for p, f in zip(self.passes, self._facet_committed):
                p.facet = np.array(f, copy=True)

    def accept(self, x):
        super().accept(x)
        self._facet_committed = [np.array(p.facet, copy=True) for p in self.passes]

    _facet_committed = None

    def _slip_tangent(self, p, act, x, nu, g):
        """FEBio's slip direction s₁ of the points ``act`` (unit, 0 where undefined): the
        tangential part of c(−g)·knmult + (x₁ − x₁ₚ) − (x₂ − x₂ₚ), with x₁ the primary point,
        x₂ the secondary point at the current intersection, subscript p their positions in the
        last converged state, and c = (I − νν) m/|j| the change m = Δg₁×g₂ + g₁×Δg₂ of the
        primary area normal since then (Zimmerman & Ateshian 2018)."""
        xprev = getattr(self, "_xprev", None)
        if xprev is None:
            xprev = x
        f = p.facet[act]
        xpn, xpn0 = x[p.pnodes_x[act]], xprev[p.pnodes_x[act]]
        x1, gc, _ = primary_point(xpn, p.Np[act], p.dNp[act])
        x1p, gcp, _ = primary_point(xpn0, p.Np[act], p.dNp[act])
        M, _, _ = G.shape(p.rs[act], p.M.is_tri[f])
        x2 = G.surface_point(x[p.M.conn4[f]], M)
        x2p = G.surface_point(xprev[p.M.conn4[f]], M)
        dgc = gc - gcp
        mvec = np.cross(dgc[:, 0], gc[:, 1]) + np.cross(gc[:, 0], dgc[:, 1])
        detJ = np.linalg.norm(np.cross(gc[:, 0], gc[:, 1]), axis=1)
        def Nh(v):
            return v - np.einsum("mi,mi->m", v, nu)[:, None] * nu
        c = Nh(mvec) / detJ[:, None]
        v = Nh(c * (-g)[:, None] * self.knmult + (x1 - x1p) - (x2 - x2p))
        nrm = np.linalg.norm(v, axis=1)
        return np.where((nrm > 0)[:, None], v / np.where(nrm > 0, nrm, 1.0)[:, None], 0.0)

    def _scale(self) -> float:
        return self.penalty_scale * self.psf

    def _normals(self, p: Pass, x):
        xp, _, n = primary_point(x[p.pnodes_x], p.Np, p.dNp)
        j = np.linalg.norm(n, axis=-1)
        return xp, n / np.where(j > 0, j, 1.0)[:, None]

    def update(self, x, iteration) -> bool:
        x = np.array(x, dtype=float, copy=True)
        self._last_x = x
        self._last_iter = int(iteration)
        research = self.seg_up == 0 or iteration < self.seg_up
        changed = False
        R = self.search_radius
        for p in self.passes:
            cloud = FacetCloud(x[p.M.conn4], p.M.is_tri, x[p.M.nodes])
            xp, nu = self._normals(p, x)
            facet, rs, g = self._project(p, xp, nu, cloud, research)
            g = g + self.offset
            found = facet >= 0
            if R > 0:
                found &= g <= R
            eps = p.eps * self._scale()
            lam = np.where(found, p.lam, 0.0)
            engaged = found.copy()       # not released: FEBio keeps the point's facet
            if not self.tension:
                engaged &= ~(lam + eps * g < 0)
                lam = np.where(lam + eps * g < 0, 0.0, lam)
            p.facet = np.where(found, facet, -1)
            p.rs, p.gap, p.lam = rs, np.where(found, g, 0.0), lam
            if self.friction:
                self._friction_reference(p, iteration, engaged)
            changed |= p.refresh_blocks()
        return changed

    def _project(self, p: Pass, xp, nu, cloud, research: bool):
        """Facet, ρ and g of every point of pass ``p`` (facet −1: none). Without ``research``
        (seg_up) only the current facets are tried; with it and :attr:`keep_facet` a point
        keeps its current facet while its ray still meets it and the others are searched
        for (:attr:`pick`, :attr:`strict`)."""
        kw = dict(pick=self.pick, strict=self.strict)
        R = self.search_radius
        idx = np.nonzero(p.facet >= 0)[0]
        if not research:
            return ray_search(xp, nu, cloud, self.search_tol, R, pairs=(idx, p.facet[idx]),
                              **kw)
        if not self.keep_facet or len(idx) == 0:
            return ray_search(xp, nu, cloud, self.search_tol, R, **kw)
        facet, rs, g = ray_search(xp, nu, cloud, self.search_tol, R,
                                  pairs=(idx, p.facet[idx]), **kw)
        lost = np.nonzero(facet < 0)[0]
        if len(lost):
            f2, rs2, g2 = ray_search(xp[lost], nu[lost], cloud, self.search_tol, R, **kw)
            facet[lost], rs[lost], g[lost] = f2, rs2, g2
        return facet, rs, g

    def _tn(self, p: Pass):
        eps = p.eps * self._scale()
        v = p.lam + eps * p.gap
        if not self.tension:
            v = np.maximum(v, 0.0)
        return np.where(p.facet >= 0, v, 0.0), eps

    def evaluate(self, x, stiffness: bool):
        x = self._current(x)
        out = []
        for p in self.passes:
            tn, eps = self._tn(p)
            p.tn = tn
            k = 3 * 8
            fe = np.zeros((p.m, k))
            Ke = np.zeros((p.m, k, k)) if stiffness else None
            act = np.nonzero(tn != 0)[0]
            if len(act):
                f = p.facet[act]
                fa, Ka = ray_kernel(p.Np[act], p.dNp[act], x[p.pnodes_x[act]], x[p.M.conn4[f]],
                                    p.rs[act], p.M.is_tri[f], p.gap[act] - self.offset,
                                    tn[act], eps[act], p.S.ip_w[act],
                                    stiffness, self.knmult)
                fe[act] = fa.reshape(len(act), k)
                if stiffness:
                    Ke[act] = Ka
            if self.friction:
                self._friction(p, x, act, tn, eps, fe, Ke)
            out.append((fe, Ke))
        return out

    # ------------------------------------------------------------------ friction
    def _friction_reference(self, p: Pass, iteration, engaged):
        h = p.fric
        if iteration == 0:
            # the evaluations of the first iteration (re)set the stick reference, for the
            # points in contact there only (a released point has no facet in FEBio); a point
            # without a reference slips for the rest of the step (co47 step 1, iterate 7)
            h.ref_facet = np.where(engaged, p.facet, -1)
            h.ref_rs = p.rs.copy()

    def _friction(self, p: Pass, x, act, tn, eps, fe, Ke):
        """Friction at the points in contact ``act``: replaces the frictionless force and
        stiffness of sticking points, adds the tangential part to slipping ones."""
        h = p.fric
        h.reset_working()
        h.cur_facet[act] = p.facet[act]
        h.cur_rs[act] = p.rs[act]
        if len(act) == 0:
            return
        a = len(act)
        kp = p.Np.shape[1]
        k = kp + 4
        f = p.facet[act]
        xs = x[p.M.conn4[f]]
        xpn = x[p.pnodes_x[act]]
        w = p.S.ip_w[act]
        ea, tna = eps[act], tn[act]
        geo = ray_geometry(p.Np[act], p.dNp[act], xpn, xs, p.rs[act], p.M.is_tri[f],
                           p.gap[act] - self.offset)
        nu, j, dn, M = geo["nu"], geo["j"], geo["dn"], geo["M"]
        xp = np.einsum("ma,mai->mi", p.Np[act], xpn)
        # stick trial: vector gap to the current position of the reference point
        hf = h.ref_facet[act]
        hist = hf >= 0
        hfs = np.maximum(hf, 0)
        Mp, _, _ = G.shape(h.ref_rs[act], p.M.is_tri[hfs])
        gvec = np.where(hist[:, None], xp - G.surface_point(x[p.M.conn4[hfs]], Mp), 0.0)
        lam = np.where((h.lam_facet[act] >= 0)[:, None], h.lam_t[act], 0.0) if h.al \
            else np.zeros((a, 3))
        t_tr = lam - ea[:, None] * gvec
        tn_tr = np.einsum("mi,mi->m", t_tr, nu)
        tt = t_tr - tn_tr[:, None] * nu
        ttn = np.linalg.norm(tt, axis=1)
        # a direction from round-off is no direction
        tiny = 1e-12 * ea * 2.0 * np.sqrt(j)
        stick = hist & (ttn <= self.mu * np.abs(tn_tr))
        slip = ~stick
        # slip direction: along the trial traction once the point has moved on the secondary
        # surface since its reference was set; while its vector gap has no tangential part
        # (the evaluations that reset the reference: the first iteration of a step, a first
        # contact) the friction opposes the point's tangential motion since the last
        # converged state instead — none if it has not moved (or was not in contact) — and
        # gets no ∂t̂ stiffness
        gvt = gvec - np.einsum("mi,mi->m", gvec, nu)[:, None] * nu
        moved = ea * np.linalg.norm(gvt, axis=1) > tiny
        has_dir = (ttn > tiny) & moved
        shat = np.where(has_dir[:, None], tt / np.where(ttn > 0, ttn, 1.0)[:, None], 0.0)
        cf = h.facet[act]
        cfs = np.maximum(cf, 0)
        Mc, _, _ = G.shape(h.rs[act], p.M.is_tri[cfs])
        gc = xp - G.surface_point(x[p.M.conn4[cfs]], Mc)
        gct = gc - np.einsum("mi,mi->m", gc, nu)[:, None] * nu
        gctn = np.linalg.norm(gct, axis=1)
        back = ~moved & (cf >= 0) & (ea * gctn > tiny)
        shat = np.where(back[:, None], -gct / np.where(gctn > 0, gctn, 1.0)[:, None], shat)
        # a point without a reference ("slip upon first contact") slips along −s₁, the
        # relative motion since the last converged state (:meth:`_slip_tangent`), with no ∂t̂
        # stiffness
        shat = np.where((~hist)[:, None], -self._slip_tangent(p, act, x, nu, p.gap[act]), shat)
        has_dir = has_dir & hist
        t = np.where(stick[:, None], t_tr,
                     -tna[:, None] * nu + (self.mu * tna)[:, None] * shat)
        h.cur_t[act] = h.cur_vec[act] = t
        h.cur_ttr[act] = h.cur_vtr[act] = t_tr
        h.cur_n[act] = np.linalg.norm(t - np.einsum("mi,mi->m", t, nu)[:, None] * nu, axis=1)
        h.cur_ntr[act] = ttn
        h.stick[act], h.slip[act] = stick, slip
        S = np.concatenate([p.Np[act], -M], axis=1)                      # (a, k)
        i_st, i_sl = np.nonzero(stick)[0], np.nonzero(slip)[0]
        fe_a = fe[act].reshape(a, k, 3)
        # stick: fe = −w j [N_a t ; −M_b t]
        # the stick reaction acts on the secondary at the reference point (exact while the
        # point stays on its facet; co44's iterates match FEBio's only this way)
        Mq = np.where((hf == f)[:, None], Mp, M)
        Sst = np.concatenate([p.Np[act], -Mq], axis=1)
        fe_a[i_st] = -((w * j)[i_st, None, None] * Sst[i_st, :, None] * t[i_st, None, :])
        # slip: the frictionless normal part is there, add −w j μ t_N [N_a t̂ ; −M_b t̂]
        fe_a[i_sl] += -((w * j * self.mu * tna)[i_sl, None, None] * S[i_sl, :, None]
                        * shat[i_sl, None, :])
        fe[act] = fe_a.reshape(a, 3 * k)
        if Ke is None:
            return
        I3 = np.eye(3)
        # ∂(x_p − y_p): the reference end on the current facet's slots
        dgv = np.zeros((a, 3, k, 3))
        dgv[:, :, :kp, :] = p.Np[act][:, None, :, None] * I3[None, :, None, :]
        dgv[:, :, kp:, :] = -Mq[:, None, :, None] * I3[None, :, None, :]
        dgv = dgv.reshape(a, 3, 3 * k)
        dj = np.einsum("mi,mik->mk", nu, dn)
        Sx = (S[:, :, None, None] * I3[None, None]).reshape(a, 3 * k, 3)
        Ka = Ke[act]
        # stick: ∂fe = −w (j S ⊗ ∂t + S t ⊗ ∂j), ∂t = −ε ∂g⃗ (S at the reference point)
        Sq = (Sst[:, :, None, None] * I3[None, None]).reshape(a, 3 * k, 3)
        dt_st = -ea[:, None, None] * dgv
        K_st = (-np.einsum("m,mkc,mcl->mkl", w * j, Sq, dt_st)
                - np.einsum("m,mkc,mc,ml->mkl", w, Sq, t, dj))
        Ka[i_st] = K_st[i_st]
        # slip: ∂(j t_N t̂) = t̂ ⊗ (t_N ∂j + j ε ∂g) + j t_N ∂t̂,
        # ∂t̂ = (I − t̂t̂)(I − νν)(−ε ∂g⃗)/|t_τ|
        dtn = ea[:, None] * geo["dg"]
        P = I3[None] - shat[:, :, None] * shat[:, None, :]
        Pn = I3[None] - nu[:, :, None] * nu[:, None, :]
        dshat = (np.einsum("mij,mjk,mkl->mil", P, Pn, -ea[:, None, None] * dgv)
                 / np.where(ttn > 0, ttn, 1.0)[:, None, None])
        dshat = np.where(has_dir[:, None, None], dshat, 0.0)
        d_jts = (shat[:, :, None] * (tna[:, None] * dj + j[:, None] * dtn)[:, None, :]
                 + (j * tna)[:, None, None] * dshat)
        K_sl = -np.einsum("m,mkc,mcl->mkl", w * self.mu, Sx, d_jts)
        Ka[i_sl] += K_sl[i_sl]
        Ke[act] = Ka

    def augment(self, x, naug: int) -> bool:
        if self.laugon != 1:
            return True
        tol, gaptol = self.num("tolerance"), self.num("gaptol")
        if tol <= 0 and gaptol <= 0:
            return True
        if self.friction:
            # the multipliers are traction vectors: norms of Σ |λ⃗|² over the sticking points,
            # Σ λ² (the normal multiplier) over the slipping ones
            L0 = float(sum(np.sum(np.where(p.fric.slip, p.lam ** 2,
                                           np.sum(p.fric.lam_vec ** 2, axis=1)))
                           for p in self.passes))
        else:
            L0 = float(sum(np.sum(p.lam ** 2) for p in self.passes))
        L1 = 0.0
        maxgap = 0.0
        for p in self.passes:
            new, _ = self._tn(p)
            act = new > 0
            if np.any(act):
                maxgap = max(maxgap, float(np.max(np.abs(p.gap[act]))))
            if self.friction:
                # active/passive update: sticking points update the vector multiplier from the
                # vector gap and take the normal one from it, slipping points the other way
                # round -- both amount to the current traction
                t = np.where(act[:, None], p.fric.cur_t, 0.0)
                nu = self._normals(p, x)[1]
                new = np.where(act, np.maximum(-np.einsum("mi,mi->m", t, nu), 0.0), 0.0)
                p.fric.set_multiplier(t)
                L1 += float(np.sum(np.where(p.fric.slip, new ** 2, np.sum(t ** 2, axis=1))))
            else:
                L1 += float(np.sum(new ** 2))
            p.lam = new
        lnorm = abs(L1 - L0) / L1 if L1 != 0 else abs(L1 - L0)
        conv = True
        if tol > 0 and lnorm >= tol:
            conv = False
        if gaptol > 0 and maxgap >= gaptol:
            conv = False
        if naug < int(self.num("minaug")):
            conv = False
        if naug >= int(self.num("maxaug")):
            conv = True
        sf, smax = self.num("penalty_sf"), self.num("max_penalty_sf")
        if sf != 1.0:
            self.psf = sf ** (naug + 1)
            if smax > 0:
                self.psf = min(self.psf, smax)
        self.last_augment = {"lnorm": lnorm, "maxgap": maxgap, "normL0": L0, "normL1": L1}
        return conv
