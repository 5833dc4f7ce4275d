"""Time stepping of one analysis step: fixed steps, or FEBio's automatic time stepper.

Semantics §3.7: ``t_end = t_start + time_steps·step_size``; loads are evaluated at the end of
each increment; after a converged increment with ``n`` iterations the next step size follows
``scale = sqrt(opt_iter / n)``; must points (x values of the ``dtmax`` load curve) clip the
step; a failed increment restores the last converged state and retries with
``dt − dt/(max_retries+1)`` (aggressiveness 0, the cut computed once at the first retry) or
``dt·cutback`` (aggressiveness 1). Without a ``<time_stepper>`` a failed increment ends the run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .nonlinear import StepFailed


@dataclass
class TimeStepperSettings:
    time_steps: int = 10
    step_size: float = 0.1
    final_time: float | None = None
    auto: bool = False
    max_retries: int = 5
    opt_iter: int = 11
    dtmin: float = 0.0
    dtmax: float = 0.1
    dtmax_curve: object = None   # callable load curve giving dtmax(t), with must_points()
    aggressiveness: int = 0
    cutback: float = 0.5
    dtforce: bool = False
    output_stride: int = 1


class RunFailed(Exception):
    """The analysis cannot continue (time step failed after all retries)."""

    def __init__(self, reason: str, time: float):
        super().__init__(f"{reason} at time {time:g}")
        self.reason, self.time = reason, time


def run_analysis_step(problem, ts: TimeStepperSettings, t_start: float, on_converged, log=None):
    """Advance ``problem`` from t_start to the step's end time.

    problem: ``save_state() -> state``, ``restore_state(state)``,
    ``solve_increment(t, dt) -> StepStats`` (raises StepFailed or NegativeJacobian-like
    errors derived from StepFailed).
    on_converged(t, dt, stats, local_step) is called after every converged increment.
    Returns the end time.
    """
    if ts.final_time is not None and ts.time_steps == -1:
        t_end = ts.final_time
    else:
        t_end = t_start + ts.time_steps * ts.step_size
    dt = ts.step_size
    must = np.zeros(0)
    dtmax = ts.dtmax
    if ts.auto:
        if ts.dtmax_curve is not None:
            must = np.asarray(ts.dtmax_curve.must_points(t_start, t_end + 1e-12), dtype=float)
            must = must[must > t_start + t_end * 1e-12]
            dtmax = float(ts.dtmax_curve(t_start))
        dt = _clamp(dt, ts.dtmin, dtmax)
        if log and dt != ts.step_size:      # (kb11's second step: step_size 0.1, dtmax 0.05)
            log.stepper([f"AUTO STEPPER: {'in' if dt > ts.step_size else 'de'}creasing time "
                         f"step, dt = {dt:g}"])
    dtp = dt                   # previous unclipped step size
    t = t_start
    local = 0
    eps = t_end * 1e-12
    if ts.auto and len(must):
        dt = _clip_to_must(t, dt, must, eps)
    dt = min(dt, t_end - t) if t + dt > t_end else dt
    while t_end - t > t_end * 1e-7:
        retries = 0
        ddt = None
        dt_try = dt
        state = problem.save_state()
        while True:
            try:
                stats = problem.solve_increment(t + dt_try, dt_try)
                break
            except StepFailed as e:
                problem.restore_state(state)
                if not ts.auto or retries >= ts.max_retries:
                    if log:
                        log.failed(e, t + dt_try)
                    raise RunFailed(e.reason, t + dt_try) from None
                retries += 1
                dt_old = dt_try
                if ts.aggressiveness == 0:
                    if ddt is None:
                        ddt = dt_try / (ts.max_retries + 1)
                    dt_try = dt_try - ddt
                else:
                    dt_try = dt_try * ts.cutback
                if log:
                    log.retry(e, t + dt_old, retries, ts.max_retries, dt_try)
                if ts.dtmin > 0 and dt_try < ts.dtmin * (1 - 1e-12):
                    raise RunFailed(f"{e.reason}; time step below dtmin", t) from None
        t += dt_try
        local += 1
        on_converged(t, dt_try, stats, local)
        if retries:
            dtp = dt_try
        msgs = []                  # the stepper's messages for the log, as FEBio prints them
        if ts.auto:
            dtmax = float(ts.dtmax_curve(t)) if ts.dtmax_curve is not None else ts.dtmax
            dtp = _next_dt(dtp, stats.iterations, ts, dtmax)
            dt = dtp
            if dtp != dt_try:
                msgs.append(f"AUTO STEPPER: {'in' if dtp > dt_try else 'de'}creasing time step, "
                            f"dt = {dtp:g}")
            if len(must):
                dt = _clip_to_must(t, dt, must, eps)
                if dt != dtp:
                    msgs.append(f"MUST POINT CONTROLLER: adjusting time step. dt = {dt:g}")
        else:
            dt = ts.step_size
        if t + dt > t_end - t_end * 1e-7 and t < t_end:
            if ts.auto and t + dt > t_end:      # the end is a must point (FEBio: if overshot)
                msgs.append(f"MUST POINT CONTROLLER: adjusting time step. dt = {t_end - t:g}")
            dt = t_end - t
        if log and msgs and t_end - t > t_end * 1e-7:       # none after the last increment
            log.stepper(msgs)
    return t


def _clamp(dt, dtmin, dtmax):
    if dtmax > 0:
        dt = min(dt, dtmax)
    if dtmin > 0:
        dt = max(dt, dtmin)
    return dt


def _next_dt(dtp, niter, ts: TimeStepperSettings, dtmax):
    if ts.dtforce:
        return dtmax
    scale = math.sqrt(ts.opt_iter / max(niter, 1))
    if scale >= 1:
        dt = dtp + (dtmax - dtp) * min(0.2, scale - 1)
        dt = min(dt, 5 * dtp)
        if dtmax > 0:
            dt = min(dt, dtmax)
    else:
        dt = dtp - (dtp - ts.dtmin) * (1 - scale)
        if ts.dtmin > 0:
            dt = max(dt, ts.dtmin)
        if dtmax > 0:
            dt = min(dt, dtmax)
    return dt


def _clip_to_must(t, dt, must, eps):
    ahead = must[must > t + eps]
    if len(ahead) and t + dt > ahead[0] - eps:
        return ahead[0] - t
    return dt
