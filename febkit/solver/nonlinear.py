"""One time step's nonlinear solution: quasi-Newton (BFGS) or full Newton, FEBio's way.

The iteration, the convergence tests and the reformation policy are those of semantics §3.3–3.6:
BFGS after Matthies & Strang (1979) with a stiffness reformation at the start of every time
step, the line search of Bonet & Wood (2008, §9.5), and FEBio's norms (squared 2-norms; the
displacement test uses the increment accumulated in the current time step).

The solver talks to the physics through a :class:`System`: ``reform()`` factors the tangent
at the current configuration and returns the prescribed-displacement load ``F_d``;
``initial_residual()`` evaluates R = F_ext(t_n+1) − F_int at the previous configuration;
``residual(du)`` evaluates R at "step start + du" (free equations) with the prescribed values
of t_n+1 imposed, and keeps that configuration as the current one; ``solve(b)`` applies the
factored tangent; ``augment(stats)`` runs augmented-Lagrangian updates (True = iterate on);
``set_base(Ui)`` tells it the increment accepted at this iteration (rigid rotations compose
on it); ``accept(du)`` commits the converged step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class StepFailed(Exception):
    """The time step did not converge (the time stepper may retry with a smaller step)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass
class SolverSettings:
    """Control/solver parameters with FEBio 4's defaults (semantics §3.1)."""

    dtol: float = 0.001
    etol: float = 0.01
    rtol: float = 0.0
    min_residual: float = 1e-20
    max_residual: float = 0.0
    lstol: float = 0.9
    lsmin: float = 0.01
    lsiter: int = 5
    max_refs: int = 15
    diverge_reform: bool = True
    reform_each_time_step: bool = True
    reform_augment: bool = False
    qn_method: str = "BFGS"
    max_ups: int = 10
    cmax: float = 1e5
    symmetric: bool = True

    @property
    def full_newton(self) -> bool:
        return self.max_ups == 0 or self.qn_method == "full Newton"


@dataclass
class IterationRecord:
    """What FEBio prints per iteration (its 'convergence norms' table)."""

    iteration: int
    rhs_evals: int
    reformations: int          # since the step start or its last augmentation (FEBio's m_nref)
    stiffness_updates: int
    line_search: float
    norms: tuple  # (R_init, R_cur, R_req, E_init, E_cur, E_req, U_init, U_cur, U_req)


@dataclass
class StepStats:
    iterations: int = 0
    rhs_evals: int = 0
    reformations: int = 0
    augmentations: int = 0
    #: reformations since the step start or the last augmentation (FEBio's m_nref: what its
    #: log prints per iteration and in the step's convergence summary)
    nref: int = 0
    records: list = field(default_factory=list)


class BFGS:
    """Matthies–Strang BFGS updates of a factored stiffness (semantics §3.4)."""

    def __init__(self, max_ups: int, cmax: float):
        self.max_ups, self.cmax = max_ups, cmax
        self.v: list = []
        self.w: list = []

    def reset(self):
        self.v.clear()
        self.w.clear()

    @property
    def nups(self):
        return len(self.v)

    def update(self, s, ui, R0, R1) -> bool:
        """Add a rank-two update; False means rejected (the caller reforms)."""
        d = s * ui
        G = R0 - R1
        H = s * R0
        dg = d @ G
        dh = d @ H
        if dh == 0.0 or dg == 0.0:
            return False
        c = math.sqrt(abs(dg / dh))
        if c > self.cmax or self.nups >= self.max_ups - 1:
            return False
        self.v.append(-c * H - G)
        self.w.append(d / dg)
        return True

    def solve(self, system, b):
        tmp = b.copy()
        for v, w in zip(reversed(self.v), reversed(self.w)):
            tmp += v * (w @ tmp)
        x = system.solve(tmp)
        for v, w in zip(self.v, self.w):
            x += w * (v @ x)
        return x


class Broyden:
    """Broyden's ("good") rank-one updates of the inverse tangent, for non-symmetric systems
    (Broyden 1965; product form as in Engelman, Strang & Bathe 1981):
    H⁺ = H + (d − H y) dᵀH / (dᵀ H y), d = s·ui, y = R0 − R1 ≈ K d.
    Stored as H_k b = K⁻¹ b + Σ a_j (w_jᵀ b) with a_j = (d_j − H_j y_j)/ρ_j, w_j = H_jᵀ d_j
    (the same H_k as the product form H_k = (I + a_k d_kᵀ)…(I + a_1 d_1ᵀ) K⁻¹).
    One update after every iteration that does not reform, at most ``max_ups`` − 1 of them
    (the next one is refused and the caller reforms), all dropped at a reformation; ``cmax``
    is not used. These are FEBio's iterates: co46 (sliding-elastic friction, 100 steps) takes
    FEBio's 852 iterations step by step, and co52/co53 (tied-elastic, augmented Lagrangian)
    reproduce every printed norm of FEBio's 114 iterations to 7 digits when tied-elastic is
    integrated over the current surface with FEBio's tangent — with the reference-area tie
    they take 72, a gap that comes from the contact, not from this update.
    """

    def __init__(self, max_ups: int, cmax: float):
        self.max_ups, self.cmax = max_ups, cmax
        self.a: list = []
        self.w: list = []

    def reset(self):
        self.a.clear()
        self.w.clear()

    @property
    def nups(self):
        return len(self.a)

    def _apply(self, system, b):
        x = system.solve(b)
        for a, w in zip(self.a, self.w):
            x += a * (w @ b)
        return x

    def _apply_t(self, system, b):
        x = system.solve_transpose(b)
        for a, w in zip(self.a, self.w):
            x += w * (a @ b)
        return x

    def update(self, s, ui, R0, R1, system=None) -> bool:
        if self.nups >= self.max_ups - 1:
            return False
        d = s * ui
        y = R0 - R1
        Hy = self._apply(system, y)
        rho = d @ Hy
        if rho == 0.0 or not np.isfinite(rho):
            return False
        self.w.append(self._apply_t(system, d))
        self.a.append((d - Hy) / rho)
        return True

    def solve(self, system, b):
        return self._apply(system, b)


def line_search(system, ui, R0, Ui, settings: SolverSettings, stats: StepStats):
    """Bonet–Wood line search on r(s) = ui·R(Ui + s ui) (semantics §3.5). Returns (s, R1).

    At most ``lsiter`` residual evaluations s₀ = 1, s₁, …; each one with r > lstol gives the
    next step from the quadratic fit, but the step that follows the ``lsiter``-th evaluation is
    not evaluated: the search is then exhausted and takes the evaluated step with the smallest
    |ui·R|, evaluated once more (counted; lsiter + 1 evaluations in all). co13 step 49: FEBio's
    step and energy norm are those of the best point, not the last; co47 step 1 iterate 9:
    with the unevaluated sixth step among the candidates febkit took s = 0.088457 there, FEBio
    0.088339 (0.088332 without it). A step below ``lsmin`` that is evaluated (i.e. before the
    search is exhausted) is followed by a fall-back to s = 0.5 (its rhs counts: no fallback in
    the reference logs costs fewer than 3 evaluations; co47 step 1 iteration 5, mi03, mi30 and
    mi32 match FEBio's counts only so).
    """
    s = 1.0
    R1 = system.residual(Ui + s * ui)
    stats.rhs_evals += 1
    if settings.lstol <= 0:
        return s, R1
    r0 = ui @ R0
    n = 0
    smin, rmin = s, None
    while True:
        if n > 0:
            R1 = system.residual(Ui + s * ui)
            stats.rhs_evals += 1
            if s < settings.lsmin:
                s = 0.5
                R1 = system.residual(Ui + s * ui)
                stats.rhs_evals += 1
                return s, R1
        r1 = ui @ R1
        if rmin is None or abs(r1) < rmin:
            smin, rmin = s, abs(r1)
        r = 0.0 if abs(r1) < 1e-17 or r0 == 0 else abs(r1 / r0)
        if r > settings.lstol:
            a = r0 / r1
            A = 1.0 + a * (s - 1.0)
            B = a * s * s
            D = B * B - 4.0 * A * B
            if D >= 0:
                s = (B + math.sqrt(D)) / (2 * A)
                if s < 0:
                    s = (B - math.sqrt(D)) / (2 * A)
                if s < 0:
                    s = 0.0
            else:
                s = B / (2 * A)
            n += 1
        if not (r > settings.lstol and n < settings.lsiter):
            break
    if n >= settings.lsiter:
        s = smin
        R1 = system.residual(Ui + s * ui)
        stats.rhs_evals += 1
    return s, R1


def solve_step(system, settings: SolverSettings, log=None) -> StepStats:
    """Iterate one time step to convergence (semantics §3.3). Raises StepFailed."""
    stats = StepStats()
    qn = (Broyden if settings.qn_method == "Broyden" else BFGS)(settings.max_ups, settings.cmax)
    n = system.neq
    Ui = np.zeros(n)

    def reform():
        if stats.nref >= settings.max_refs:
            raise StepFailed(f"max_refs ({settings.max_refs}) stiffness reformations reached")
        Fd = system.reform()
        stats.reformations += 1
        stats.nref += 1
        qn.reset()
        if log:
            log.reformation(stats.nref)
        return Fd

    R = system.initial_residual()   # previous configuration, prescribed nodes not yet moved
    stats.rhs_evals += 1
    Fd = reform()
    R0 = R + Fd
    normRi = normEi = normUi = normEm = None
    while True:
        if not np.all(np.isfinite(R0)):
            raise StepFailed("NaN or infinite value in the residual")
        if log:
            log.iteration_start(stats.iterations + 1)
        ui = qn.solve(system, R0)
        if not np.all(np.isfinite(ui)):
            raise StepFailed("NaN or infinite value in the solution")
        s, R1 = line_search(system, ui, R0, Ui, settings, stats)
        if normRi is None:
            normRi = R0 @ R0
            normEi = abs(ui @ R0)
            normUi = ui @ ui
            normEm = normEi
        delta = s * ui
        Ui = Ui + delta
        system.set_base(Ui)
        normR1 = R1 @ R1
        normu = delta @ delta
        normU = Ui @ Ui
        normE1 = abs(delta @ R1)
        stats.iterations += 1
        ok = True
        if settings.rtol > 0 and normR1 > settings.rtol * normRi:
            ok = False
        if settings.dtol > 0 and normu > settings.dtol ** 2 * normU:
            ok = False
        if settings.etol > 0 and normE1 > settings.etol * normEi:
            ok = False
        if settings.lstol > 0 and s < settings.lsmin:
            ok = False
        if settings.diverge_reform and normE1 > normEm:
            ok = False
        no_force = not ok and normR1 < settings.min_residual
        if no_force:
            ok = True
        if settings.max_residual > 0 and normR1 >= settings.max_residual:
            raise StepFailed("residual exceeds max_residual")
        rec = IterationRecord(stats.iterations, stats.rhs_evals, stats.nref, qn.nups, s,
                              (normRi, normR1, settings.rtol * normRi,
                               normEi, normE1, settings.etol * normEi,
                               normUi, normu, settings.dtol ** 2 * normU))
        stats.records.append(rec)
        if log:
            log.iteration(rec)
            if no_force:
                log.warning(["No force acting on the system."])
        if ok:
            if system.augment(stats):
                stats.augmentations += 1
                stats.nref = 0
                R1 = system.residual(Ui)
                stats.rhs_evals += 1
                R0 = R1
                if settings.full_newton or settings.reform_augment:
                    R0 = R1 + reform()
                continue
            system.accept(Ui)
            return stats
        do_reform = settings.full_newton
        if settings.lstol > 0 and s < settings.lsmin:
            do_reform = True
        elif settings.diverge_reform and normE1 > normEm:
            normEm = normEi = normE1
            normRi = normR1
            do_reform = True
            if log:
                log.warning(["Problem is diverging. Stiffness matrix will now be reformed"])
        if not do_reform:
            ok_update = (qn.update(s, ui, R0, R1, system) if isinstance(qn, Broyden)
                         else qn.update(s, ui, R0, R1))
            if not ok_update:
                do_reform = True
                if log:
                    log.max_updates()
        R0 = R1
        if do_reform:
            R0 = R1 + reform()
