"""``febkit solve``: run every analysis step of a Model and write FEBio-style outputs.

Outputs: the main log (per time step the iterations with their convergence norms, the step
size, and "N O R M A L   T E R M I N A T I O N" or the error), the ``<logfile>`` data files,
and a progress line per time step on the terminal. A failed run keeps what converged.
"""
from __future__ import annotations

import sys
import time as _time
from pathlib import Path

import numpy as np

from ..febio.errors import FebError
from ..febio.logfile import DataRecord
from ..model import Property, Value
from ..results.results import Results, State
from .nonlinear import SolverSettings, solve_step
from .problem import Problem, _num, step_bcs
from .system import MechanicsSystem
from .stepping import RunFailed, TimeStepperSettings, run_analysis_step


class MainLog:
    """FEBio-style main log file (a subset of FEBio's sections, same wording)."""

    def __init__(self, path, progress=True):
        self.f = open(path, "w") if path else None
        self.progress = progress

    def write(self, text):
        if self.f:
            self.f.write(text)

    def reformation(self, n):
        # no blank line before: FEBio puts it right after a warning box or an augmentation
        # report, one blank line after an iteration block, two after the time-step banner
        self.write(f"Reforming stiffness matrix: reformation #{n}\n\n")

    def max_updates(self):
        self.box("WARNING", ["Max nr of iterations reached.",
                             "Stiffness matrix will now be reformed."])

    def iteration_start(self, n):
        """The iteration's number, printed before it is solved (so a failure inside it, e.g. a
        negative Jacobian in its line search, follows the number as in FEBio's logs)."""
        self.write(f" {n}\n")

    def iteration(self, rec):
        Ri, R, Rr, Ei, Ec, Er, Ui, Uc, Ur = rec.norms
        self.write(f" Nonlinear solution status: time= {self.t:g}\n"
                   f"\tstiffness updates             = {rec.stiffness_updates}\n"
                   f"\tright hand side evaluations   = {rec.rhs_evals}\n"
                   f"\tstiffness matrix reformations = {rec.reformations}\n"
                   f"\tstep from line search         = {rec.line_search:.6f}\n"
                   "\tconvergence norms :     INITIAL         CURRENT         REQUIRED\n"
                   f"\t   residual            {Ri:e}    {R:e}    {Rr:e} \n"
                   f"\t   energy              {Ei:e}    {Ec:e}    {Er:e} \n"
                   f"\t   displacement        {Ui:e}    {Uc:e}    {Ur:e} \n")

    def augmentation(self, n, blocks):
        """FEBio's report of augmentation n of the time step: per interface (number, rows of
        (label, current, required or None))."""
        out = [f"\n........................ augmentation # {n}\n"]
        for k, rows in blocks:
            out.append(f" sliding interface # {k}\n                        CURRENT        REQUIRED\n")
            for label, cur, req in rows:
                tail = f"{req:15e}" if req is not None else "       ***"
                out.append(f"    {label} : {cur:15e}{tail}\n")
        self.write("".join(out))

    def step_information(self, time_steps, iterations, rhs_evals, reformations):
        """FEBio's totals at the end of an analysis step (one linear solve per iteration)."""
        avg = iterations / time_steps if time_steps else 0.0
        self.write("\n\n N O N L I N E A R   I T E R A T I O N   I N F O R M A T I O N\n\n"
                   f"\tNumber of time steps completed .................... : {time_steps}\n\n"
                   f"\tTotal number of equilibrium iterations ............ : {iterations}\n\n"
                   f"\tAverage number of equilibrium iterations .......... : {avg:g}\n\n"
                   f"\tTotal number of right hand evaluations ............ : {rhs_evals}\n\n"
                   f"\tTotal number of stiffness reformations ............ : {reformations}\n\n"
                   "\n L I N E A R   S O L V E R   S T A T S\n\n"
                   f"\tTotal calls to linear solver ........ : {iterations}\n\n"
                   "\tAvg iterations per solve ............ : 1\n\n")

    def warning(self, lines):
        self.box("WARNING", lines)

    def box(self, kind, lines):
        """FEBio's framed WARNING / ERROR message (kind None: a plain framed note)."""
        head = ""
        if kind:
            head = " *" + (" " * ((71 - len(kind)) // 2 - 1) + kind).ljust(71) + "*\n"
        self.write("\n " + "*" * 73 + "\n" + head
                   + "".join(f" * {t.ljust(70)}*\n" for t in lines) + " " + "*" * 73 + "\n")

    def failed(self, exc, t):
        """An increment that failed at time t, in FEBio's words (a negative Jacobian as its
        count of elements)."""
        from .problem import NegativeJacobianFailure
        if isinstance(exc, NegativeJacobianFailure):
            c = exc.count
            self.box("ERROR", ["Negative jacobian detected." if c == 1
                               else f"{c} negative jacobians detected."])
        else:
            self.box("ERROR", [exc.reason[:70]])
        self.write(f"\n\n------- failed to converge at time : {t:g}\n\n")

    def retry(self, exc, t, n, nmax, dt_new):
        """A failed increment at time t and its retry n of nmax with step dt_new."""
        self.failed(exc, t)
        self.write(f"Retrying time step. Retry attempt {n} of max {nmax}\n\n")
        self.stepper([f"AUTO STEPPER: retry step, dt = {dt_new:g}"])

    def stepper(self, lines):
        """The time stepper's messages after an increment (step size changes, must points)."""
        self.write("".join(f"\n{t}\n" for t in lines) + "\n")

    def close(self):
        if self.f:
            self.f.close()


def settings_from_control(ctl: dict | None, default: SolverSettings | None = None):
    """SolverSettings and TimeStepperSettings from a (4.0-layout) Control."""
    s = SolverSettings()
    ts = TimeStepperSettings()
    ctl = ctl or {}
    g = lambda d, k, dflt: _num(d.get(k), dflt) if d.get(k) is not None else dflt
    ts.time_steps = int(g(ctl, "time_steps", 10))
    ts.step_size = g(ctl, "step_size", 0.1)
    if ctl.get("final_time") is not None:
        ts.final_time = _num(ctl["final_time"])
    ts.output_stride = int(g(ctl, "output_stride", 1))
    solver = ctl.get("solver")
    if isinstance(solver, Property):
        p = solver.params
        for k in ("dtol", "etol", "rtol", "min_residual", "max_residual", "lstol", "lsmin"):
            setattr(s, k, g(p, k, getattr(s, k)))
        s.lsiter = int(g(p, "lsiter", s.lsiter))
        s.max_refs = int(g(p, "max_refs", s.max_refs))
        for k in ("diverge_reform", "reform_each_time_step", "reform_augment"):
            setattr(s, k, g(p, k, getattr(s, k)) != 0)
        sym = p.get("symmetric_stiffness")
        if sym is not None:
            v = str(sym.value)
            s.symmetric = v not in ("non-symmetric", "0", "0.0")
        qn = p.get("qn_method")
        if isinstance(qn, Property):
            s.qn_method = qn.type or "BFGS"
            s.max_ups = int(g(qn.params, "max_ups", 0 if s.qn_method == "full Newton" else 10))
            s.cmax = g(qn.params, "cmax", s.cmax)
    tsp = ctl.get("time_stepper")
    if isinstance(tsp, Property):
        ts.auto = True
        p = tsp.params
        ts.max_retries = int(g(p, "max_retries", 5))
        ts.opt_iter = int(g(p, "opt_iter", 11))
        ts.dtmin = g(p, "dtmin", 0.0)
        dm = p.get("dtmax")
        ts.dtmax = g(p, "dtmax", 0.1)
        if isinstance(dm, Value) and dm.lc is not None:
            ts.dtmax_curve = dm.lc
        ts.aggressiveness = int(g(p, "aggressiveness", 0))
        ts.cutback = g(p, "cutback", 0.5)
        ts.dtforce = g(p, "dtforce", 0) != 0
    if s.qn_method not in ("BFGS", "Broyden", "full Newton"):
        from ..febio.errors import UnsupportedFeature
        raise UnsupportedFeature(f"qn_method '{s.qn_method}' is not supported yet (BFGS, Broyden "
                                 "and full Newton are)")
    return s, ts


class _Driver:
    """solve_increment/save/restore for the time stepper over one analysis step."""

    def __init__(self, problem, bcs, settings, log):
        self.p, self.bcs, self.settings, self.log = problem, bcs, settings, log
        self.cache = {}
        self.last_system = None

    def save_state(self):
        return self.p.save_state()

    def restore_state(self, s):
        self.p.restore_state(s)

    def solve_increment(self, t, dt):
        self.log.t = t
        self.log.write(f"\n===== beginning time step {self.step_counter + 1} : {t:g} =====\n\n\n")
        system = MechanicsSystem(self.p, self.bcs, self.cache, t, self.settings.symmetric)
        system.log = self.log
        stats = solve_step(system, self.settings, self.log)
        self.last_system = system
        return stats


def solve(model, log=None, data_dir=None, linear_solver="auto", progress=False,
          on_state=None, exact_projection=False) -> Results:
    """Solve a Model (or a .feb path / FebDocument) → :class:`~febkit.results.results.Results`.

    log : path of the main log (None: no log). data_dir : where ``<logfile file=…>`` data files
    go (default: next to the input, or the working directory). exact_projection:
    sliding-node-on-facet projects paired nodes exactly (a smooth residual) instead of with
    FEBio's lag (the default, which reproduces FEBio's iterations). A run that stops early
    returns the converged states with ``termination == "error"`` and ``error`` saying where
    and why.
    """
    from ..febio.document import FebDocument, read
    if isinstance(model, (str, Path)):
        model = read(model).to_model()
    elif isinstance(model, FebDocument):
        model = model.to_model()
    t0 = _time.perf_counter()
    problem = Problem(model, linear_solver=linear_solver, exact_projection=exact_projection)
    base = Path(data_dir) if data_dir else (Path(model.source).parent if model.source else Path("."))
    mlog = MainLog(log, progress)
    records = [DataRecord(r, i + 1, model, base, model.source)
               for i, r in enumerate(model.output.logfile)]
    res = Results(model.mesh.node_ids)
    needs_kinematics = any(v in ("J", "sed") or v.startswith("F") for r in records for v in r.vars)

    def contact_output():
        """{primary surface: pressure/gap per facet} and per-interface totals."""
        surf, totals = {}, []
        for c in problem.active_contacts:
            o = c.output()
            surf[c.primary.name] = {"contact pressure": o["pressure"], "contact gap": o["gap"]}
            # the secondary surface: its own pass's values with two_pass, else zeros (as FEBio)
            sec = c.passes[0].M
            if len(c.passes) > 1:
                p1 = c.passes[1]
                surf[sec.name] = {"contact pressure": p1.per_facet(p1.tn),
                                  "contact gap": p1.per_facet(np.where(p1.facet >= 0, p1.gap, 0.0))}
            else:
                surf[sec.name] = {"contact pressure": np.zeros(sec.nf), "contact gap": np.zeros(sec.nf)}
            totals.append({"interface": c.name, "type": c.TYPE, "Fx": o["force"][0],
                           "Fy": o["force"][1], "Fz": o["force"][2], "active_points": o["active"]})
        return surf, totals

    def snapshot(step, local, astep, t, reactions, iters=0):
        stresses = problem.element_stresses()
        st = State(step, local, astep, t, problem.X, problem.u.copy(), reactions, stresses,
                   [b.ids for b in problem.blocks], iters,
                   problem.element_kinematics() if needs_kinematics else None,
                   problem.rigid_output())
        if problem.active_contacts:
            st.contact, st.contact_forces = contact_output()
        elif step == 0:     # before the first step: zeros on every contact surface, as FEBio
            zero = {}
            for c in model.all_components():
                sp = model.mesh.surface_pairs.get(c.refs.get("surface_pair", "")) if c.section == "Contact" else None
                for name in ((sp.primary, sp.secondary) if sp else ()):
                    nf = model.mesh.surfaces[name].nfacets
                    zero[name] = {"contact pressure": np.zeros(nf), "contact gap": np.zeros(nf)}
            st.contact = zero or None
            for f in st.contact_forces:
                mlog.write(f"contact {f['interface']} ({f['type']}): force on primary surface "
                           f"= {f['Fx']:.6e}, {f['Fy']:.6e}, {f['Fz']:.6e}; "
                           f"{f['active_points']} points in contact\n")
        res.states.append(st)
        for r in records:
            r.write(st, local, t, mlog)
        if on_state:
            on_state(st)
        return st

    snapshot(0, 0, 0, 0.0, np.zeros_like(problem.u))
    t = 0.0
    gstep = 0
    nsteps = 0
    from .linear import make_linear_solver
    backend = make_linear_solver(problem.linear_solver_name).name
    try:
        for k, step in enumerate(model.analysis_steps(), start=1):
            ctl = step.control if step.control is not None else model.control
            settings, ts = settings_from_control(ctl)
            if isinstance(ts.dtmax_curve, int):
                ts.dtmax_curve = problem.curves.curves[ts.dtmax_curve]
            comps = list(model.components) + list(step.components)
            t_end = (ts.final_time if ts.final_time is not None and ts.time_steps == -1
                     else t + ts.time_steps * ts.step_size)
            bcs = step_bcs(problem, comps, t_start=t, t_end=t_end)
            drv = _Driver(problem, bcs, settings, mlog)
            drv.step_counter = 0
            mlog.box(None, [f"Selecting linear solver {backend}"])   # (FEBio: every step)
            step_totals = dict(time_steps=0, iterations=0, rhs_evals=0, reformations=0)

            def converged(tn, dt, stats, local):
                nonlocal gstep
                gstep += 1
                drv.step_counter = local
                res.time_steps += 1
                res.iterations += stats.iterations
                res.rhs_evals += stats.rhs_evals
                res.reformations += stats.reformations
                step_totals["time_steps"] += 1
                step_totals["iterations"] += stats.iterations
                step_totals["rhs_evals"] += stats.rhs_evals
                step_totals["reformations"] += stats.reformations
                problem.t = tn
                mlog.write(f"\nconvergence summary\n    number of iterations   : {stats.iterations}\n"
                           f"    number of reformations : {stats.nref}\n\n"
                           f"------- converged at time : {tn:g}\n\n")
                reac = drv.last_system.reactions
                snapshot(gstep, local, k, tn, reac, stats.iterations)
                if progress:
                    print(f"step {k} time {tn:.6g} (dt {dt:.4g}): {stats.iterations} iterations, "
                          f"{stats.reformations} reformations", file=sys.stderr)

            t = run_analysis_step(drv, ts, t, converged, mlog)
            mlog.step_information(**step_totals)
            nsteps = k
    except RunFailed as e:
        res.termination = "error"
        res.error = f"{e.reason} at time {e.time:.6g} (analysis step {k})"
        if "max_refs" in e.reason and any(getattr(c, "lagged_projection", False)
                                          for c in problem.contacts.values()):
            res.error += (" (sliding-node-on-facet re-projects paired nodes with FEBio's lag; "
                          "exact_projection=True, --exact-projection, may converge)")
    res.wall_time = _time.perf_counter() - t0
    _write_summary(mlog, res, nsteps, problem.linear_solver_time)
    mlog.close()
    return res


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _write_summary(mlog, res, nsteps, t_linear=0.0):
    """The end of FEBio's log: the run's totals (after more than one analysis step), the
    time in the linear solver, elapsed time, and the termination banner (with the reason of
    an error)."""
    if nsteps > 1:
        mlog.write("\n\n N O N L I N E A R   I T E R A T I O N   S U M M A R Y\n\n"
                   f"\tNumber of time steps completed .................... : {res.time_steps}\n\n"
                   f"\tTotal number of equilibrium iterations ............ : {res.iterations}\n\n"
                   f"\tTotal number of right hand evaluations ............ : {res.rhs_evals}\n\n"
                   f"\tTotal number of stiffness reformations ............ : {res.reformations}\n\n")
    mlog.write(f"\tTime in linear solver: {_hms(t_linear)}\n\n"
               f"\n Elapsed time : {_hms(res.wall_time)}\n\n"
               " T I M I N G   I N F O R M A T I O N\n\n"
               f"\tSolve time ...................... : {_hms(res.wall_time)} "
               f"({res.wall_time:g} sec)\n\n"
               f"\t   time in linear solver ........ : {_hms(t_linear)} ({t_linear:g} sec)\n\n")
    if res.termination == "normal":
        mlog.write("\n N O R M A L   T E R M I N A T I O N\n\n")
    else:
        mlog.write(f"\n E R R O R   T E R M I N A T I O N\n\n {res.error}\n")


def solve_file(path, log=None, plot=None, vtu=None, linear_solver="auto", quiet=False,
               exact_projection=False) -> int:
    """CLI entry. Outputs default next to the input as FEBio's do (model.log, model.xplt); a
    failed run keeps the converged states in all of them and raises one FebError line."""
    import warnings

    from ..febio.document import read
    from ..results.plotfile import default_plot_path, make_writers
    path = Path(path)
    model = read(path).to_model()
    log = Path(log) if log else path.with_suffix(".log")
    plot = Path(plot) if plot else default_plot_path(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        writers = make_writers(model, plot=plot, vtu=vtu)
        try:
            res = solve(model, log=log, linear_solver=linear_solver, progress=not quiet,
                        exact_projection=exact_projection,
                        on_state=writers.write_state)
        finally:
            writers.close()
    for w in caught:
        print(f"febkit: warning: {w.message}", file=sys.stderr)
    outputs = ", ".join(str(p) for p in (log, plot, vtu) if p)
    if res.termination != "normal":
        raise FebError(f"solve stopped: {res.error}; {res.time_steps} converged time steps "
                       f"kept in {outputs}", file=str(path))
    if not quiet:
        print(f"N O R M A L   T E R M I N A T I O N: {res.time_steps} time steps, "
              f"{res.iterations} iterations, {res.wall_time:.2f} s; wrote {outputs}")
    return 0
