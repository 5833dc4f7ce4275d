#!/usr/bin/env python
"""Solver benchmark: wall time, iterations and peak memory per FEBio reference problem, the
febkit/FEBio time ratio, and the assembly throughput on a 100k-element hex8 mesh.

Usage:
    python tools/bench.py [NAME ...] [--runs 3] [--all] [--no-throughput] [--ne 100000]
    python tools/bench.py --throughput-only

Every run of a problem is a fresh Python process (so the one-time costs a user pays — loading
MKL and the compiled kernels — are included; interpreter start-up and ``import febkit`` are
not, they are shown once as "import s"). "wall s" is the median over the runs of reading the
file + ``febkit.solve``; "peak MB" the child's maximum RSS. FEBio's time is ``wall_time_s``
of the reference summary (FEBio 4.11, single-threaded, run on this machine kind while other
jobs were running), so the ratio is indicative only. The machine load (1-min load average)
before and after is printed: other jobs share this machine.

Throughput: internal force + tangent of a structured hex8 Mooney-Rivlin block in the
three-field formulation, evaluated and assembled as the solver does it for a symmetric linear
solver (the compiled kernel adds each element's upper triangle straight into the matrix's
upper-triangle storage) + the force vector; DOF/s = equations / seconds, median of 5 after a
warm-up. The element-matrix path (Ke written out, scattered into the full matrix) is timed
alternately with it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DEFAULT = ["fi04", "ri03", "mi03", "mi24", "te01", "kb09", "ma01", "oi11", "tu01", "kb02"]


def child(name: str) -> None:
    """One run in this (fresh) process; prints a JSON line."""
    import resource

    t0 = time.perf_counter()
    import febkit
    t_import = time.perf_counter() - t0
    inp = SHARED / "febio-reference" / "inputs" / f"{name}.feb"
    t0 = time.perf_counter()
    model = febkit.read(inp).to_model()
    model.output.logfile = []
    res = febkit.solve(model)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"name": name, "wall": wall, "import": t_import, "iters": res.iterations,
                      "steps": res.time_steps, "termination": res.termination, "rss_mb": rss}))


def mkl_threading() -> str:
    """The threading layer febkit runs MKL on here (what the child processes will choose)."""
    from febkit.solver import linear

    if not linear.pardiso_available():
        return "no MKL"
    t = linear.THREADING
    return t["layer"] + (f" ({t['reason']})" if t["reason"] else "")


def reference(name: str) -> dict:
    p = SHARED / "febio-reference" / "results" / name / "summary.json"
    return json.loads(p.read_text()) if p.exists() else {}


def run_problem(name: str, runs: int) -> dict:
    out = []
    for _ in range(runs):
        r = subprocess.run([sys.executable, __file__, "--child", name], capture_output=True,
                           text=True, cwd=ROOT)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        if r.returncode or not lines:
            return {"name": name, "error": (r.stderr.strip().splitlines() or ["?"])[-1]}
        out.append(json.loads(lines[-1]))
    d = dict(out[-1])
    d["wall"] = statistics.median(o["wall"] for o in out)
    d["walls"] = [o["wall"] for o in out]
    d["import"] = statistics.median(o["import"] for o in out)
    d["rss_mb"] = max(o["rss_mb"] for o in out)
    return d


def structured_hex8(nx: int, ny: int, nz: int, h: float = 0.1):
    import numpy as np

    x, y, z = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij")
    X = np.stack([x.ravel(), y.ravel(), z.ravel()], 1) * h
    nid = np.arange(len(X)).reshape(nx + 1, ny + 1, nz + 1)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz),
                                              indexing="ij"))
    conn = np.stack([nid[i, j, k], nid[i + 1, j, k], nid[i + 1, j + 1, k], nid[i, j + 1, k],
                     nid[i, j, k + 1], nid[i + 1, j, k + 1], nid[i + 1, j + 1, k + 1],
                     nid[i, j + 1, k + 1]], 1)
    return X, conn


def throughput(ne_target: int = 100_000, runs: int = 5) -> dict:
    """The solver's reformation work on a structured hex8 block: the internal force and the
    tangent evaluated and the tangent assembled as the solver does it for a symmetric linear
    solver — by the compiled kernel straight into the upper-triangle storage
    (``UpperLayout.target``) — plus the force vector. Also, alternately in the same runs,
    the element-matrix path (``Ke`` written out, then scattered into the full matrix), the
    one used without the compiled kernels or for an unsymmetric solver."""
    import numpy as np

    try:
        from febkit.mechanics import kernels
    except ImportError:          # a febkit without the compiled kernels (for comparisons)
        kernels = None
    from febkit.mechanics.domains import make_domain
    from febkit.mechanics.materials import create_material
    from febkit.solver.assembly import SparsePattern, assemble_vector

    n = round(ne_target ** (1 / 3))
    nx, ny = n, n
    nz = max(1, round(ne_target / (nx * ny)))
    X, conn = structured_hex8(nx, ny, nz)
    mat = create_material("Mooney-Rivlin", {"c1": 1.0, "c2": 0.1, "k": 100.0}, "bench")
    t0 = time.perf_counter()
    dom = make_domain(mat, "hex8", X[conn])
    dom.reuse_output_buffers = True                  # as the solver's domains do
    lm = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), -1)
    pat = SparsePattern.from_elements([lm], n=3 * len(X))
    t_setup = time.perf_counter() - t0
    x = (X + 0.01 * np.sin(3.0 * X[:, ::-1]))[conn]
    layout = pat.upper_layout()
    none = np.zeros(0, np.int64)
    direct = dom.can_assemble() and layout.target(0, layout.zeros(), none) is not None

    def solver_path():
        if not direct:
            data = layout.zeros()
            r = dom.evaluate(x, True)
            layout.assemble_matrix(0, r.Ke, data)
        else:
            data = layout.zeros()
            r = dom.evaluate(x, True, assemble=layout.target(0, data, none))
        assemble_vector(lm, r.fe, pat.n)
        return data

    def element_matrix_path():
        data = pat.zeros()
        r = dom.evaluate(x, True)
        t1 = time.perf_counter()
        pat.assemble_matrix(0, r.Ke, out=data)
        assemble_vector(lm, r.fe, pat.n)
        return t1

    t0 = time.perf_counter()
    solver_path()                                     # warm-up: compiled code, colours, maps
    element_matrix_path()
    t_first = time.perf_counter() - t0
    t_all, t_full, t_eval, t_res, c_all = [], [], [], [], []
    for _ in range(runs):
        c0 = time.process_time()
        t0 = time.perf_counter()
        solver_path()
        t_all.append(time.perf_counter() - t0)
        c_all.append(time.process_time() - c0)
        t0 = time.perf_counter()
        t1 = element_matrix_path()
        t_full.append(time.perf_counter() - t0)
        t_eval.append(t1 - t0)
        t0 = time.perf_counter()
        r = dom.evaluate(x, False)
        assemble_vector(lm, r.fe, pat.n)
        t_res.append(time.perf_counter() - t0)
        del r
    t = statistics.median(t_all)
    return {"ne": len(conn), "ndof": pat.n, "domain": type(dom).__name__,
            "kernel": getattr(dom, "_kernel_spec", lambda: None)() is not None,
            "threads": _threads(kernels), "direct": direct,
            "setup_s": t_setup, "first_s": t_first, "total_s": t, "dof_per_s": pat.n / t,
            "fastest_s": min(t_all),
            "full_s": statistics.median(t_full), "eval_s": statistics.median(t_eval),
            "residual_s": statistics.median(t_res), "cpu_s": statistics.median(c_all)}


def _threads(kernels):
    if getattr(kernels, "available", lambda: False)():
        import numba
        return numba.get_num_threads()
    return 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--all", action="store_true", help="every deformable-solid and rigid problem")
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--throughput-only", action="store_true")
    ap.add_argument("--ne", type=int, default=100_000, help="elements of the throughput mesh")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        return child(a.child)
    print(f"# load average before: {os.getloadavg()[0]:.2f}  ({os.cpu_count()} cores; "
          f"FEBKIT_THREADS={os.environ.get('FEBKIT_THREADS', 'unset')}, "
          f"FEBKIT_KERNELS={os.environ.get('FEBKIT_KERNELS', 'auto')}, "
          f"MKL threading: {mkl_threading()})")
    if not a.throughput_only:
        names = a.names
        if a.all:
            from febkit.solver.parity import RIGID_PROBLEMS, SOLID_PROBLEMS
            names = SOLID_PROBLEMS + RIGID_PROBLEMS
        names = names or DEFAULT
        print(f"\n| problem | wall s (median of {a.runs}) | runs | iters (FEBio) | peak MB | "
              "FEBio s | febkit/FEBio |")
        print("|---|---|---|---|---|---|---|")
        imports = []
        for n in names:
            d = run_problem(n, a.runs)
            ref = reference(n)
            if "error" in d:
                print(f"| {n} | error: {d['error'][:80]} | | | | | |", flush=True)
                continue
            imports.append(d["import"])
            fw = ref.get("wall_time_s") or ref.get("febio_total_elapsed_s")
            ratio = f"{d['wall'] / fw:.2f}" if fw else "—"
            term = "" if d["termination"] == "normal" else f" ({d['termination']})"
            print(f"| {n}{term} | {d['wall']:.2f} | {' '.join(f'{w:.2f}' for w in d['walls'])} | "
                  f"{d['iters']} ({ref.get('equilibrium_iterations', '?')}) | {d['rss_mb']:.0f} | "
                  f"{fw if fw else '—'} | {ratio} |", flush=True)
        if imports:
            print(f"\nimport febkit (not included above): {statistics.median(imports):.2f} s")
    if not (a.no_throughput):
        d = throughput(a.ne)
        print(f"\nassembly throughput, hex8 Mooney-Rivlin {d['domain']} (numba kernel: "
              f"{d['kernel']}, {d['threads']} thread(s)), {d['ne']} elements, {d['ndof']} DOF:")
        how = ("straight from the kernel into the upper triangle" if d["direct"] else
               "element matrices into the upper triangle")
        print(f"  force + tangent + assembly as the solver does it ({how}): {d['total_s']:.3f} s "
              f"-> {d['dof_per_s']:.3g} DOF/s (median of 5; fastest {d['fastest_s']:.3f} s)\n"
              f"  through written-out element matrices into the full matrix: {d['full_s']:.3f} s "
              f"-> {d['ndof'] / d['full_s']:.3g} DOF/s (evaluation alone {d['eval_s']:.3f} s)\n"
              f"  force only {d['residual_s']:.3f} s -> {d['ndof'] / d['residual_s']:.3g} DOF/s;  "
              f"one-time setup (domain + pattern/scatter map) {d['setup_s']:.2f} s, first "
              f"evaluations (maps, colours) {d['first_s']:.2f} s\n"
              f"  CPU time of the solver's force + tangent + assembly (all threads): "
              f"{d['cpu_s']:.3f} s (wall ≈ CPU / threads on an idle machine)")
    print(f"\n# load average after: {os.getloadavg()[0]:.2f}; host speed reference: "
          f"{host_reference():.3f} s for one np.sort of 4M doubles (single-threaded; "
          "compare runs taken at similar values)")


def host_reference(runs: int = 5) -> float:
    """Median wall time of sorting a fixed 4M-double array: a single-threaded yardstick of the
    host's speed at the moment, printed with the timings (this virtual machine's speed has
    varied by 1.7× within a session, so timings are comparable only at similar values)."""
    import numpy as np
    a = np.random.default_rng(0).random(4_000_000)
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        np.sort(a, kind="quicksort")
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


if __name__ == "__main__":
    main()
