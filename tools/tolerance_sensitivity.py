#!/usr/bin/env python
"""How well a reference problem's answer is defined at its own convergence tolerances.

Solves a FEBio reference problem as given, then with the contact augmentation tolerance
divided by ten (``maxaug`` raised to 100), then with the Newton tolerances (dtol, etol,
rtol) divided by ten as well, and prints for each run the difference from FEBio's final
state and from febkit's run at the given tolerances (max |Δu| / max |u|, max |Δσ| / max |σ|,
as in the parity tests). When tightening the tolerances moves febkit's own answer by as
much as it differs from FEBio's, the two answers are equally converged states of the
problem as posed, and a closer match than that cannot be asked of it.

``--perturb K`` adds K runs of the problem as given with every non-zero node coordinate
moved by one unit in the last place, up or down or not at all at random (seeds 1 … K): a
change of the input far below anything a mesh means, and the size of the round-off by which
any two codes' arithmetic differs. A problem whose time steps or iterations change under it
has a solution path decided by round-off (mi31: a slender cantilever solved with BFGS at
loose tolerances), so no code can be asked to repeat another's steps exactly there; the
spread of its final state over these runs is how closely the answer is defined.

Usage: python tools/tolerance_sensitivity.py co20 co48 ... [--perturb K]
(needs ../shared/febio-reference beside the checkout)
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

import febkit
from febkit.solver.parity import reference_dir, stress_floor

SHARED = Path(__file__).resolve().parents[2] / "shared"

#: (label, factor on the augmentation tolerance, factor on dtol/etol/rtol, maxaug)
VARIANTS = [("as given", 1.0, 1.0, None), ("aug tol / 10", 0.1, 1.0, 100),
            ("aug + Newton tol / 10", 0.1, 0.1, 100)]


def _scale(params, key, factor):
    v = params.get(key)
    if v is not None and isinstance(v.value, float) and v.value:
        params[key] = dataclasses.replace(v, value=v.value * factor)


def tightened_model(name: str, aug: float, newton: float, maxaug):
    m = febkit.read(SHARED / "febio-reference" / "inputs" / f"{name}.feb").to_model()
    m.output.logfile = []
    for c in m.components:
        if c.section == "Contact":
            _scale(c.params, "tolerance", aug)
            if maxaug is not None and "maxaug" in c.params:
                c.params["maxaug"] = dataclasses.replace(c.params["maxaug"], value=float(maxaug))
    controls = [m.control] + [getattr(s, "control", None) or {} for s in m.steps]
    for ctl in controls:
        if "solver" in ctl:
            for k in ("dtol", "etol", "rtol"):
                _scale(ctl["solver"].params, k, newton)
    return m


def perturbed_model(name: str, seed: int):
    """The problem as given, with each non-zero node coordinate moved to its next or previous
    floating-point value or left alone (equally likely, from ``seed``)."""
    m = tightened_model(name, 1.0, 1.0, None)
    c = m.mesh.coords
    d = np.random.default_rng(seed).integers(-1, 2, c.shape)
    d[c == 0.0] = 0
    m.mesh.coords = np.where(d > 0, np.nextafter(c, np.inf),
                             np.where(d < 0, np.nextafter(c, -np.inf), c))
    return m


def variants(name: str, perturb: int = 0):
    """(label, model) of each run: the tolerance variants, then ``perturb`` perturbed ones."""
    for label, aug, newton, maxaug in VARIANTS:
        yield label, tightened_model(name, aug, newton, maxaug)
    for seed in range(1, perturb + 1):
        yield f"coordinates ± 1 ulp (seed {seed})", perturbed_model(name, seed)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="+")
    ap.add_argument("--exact-projection", action="store_true",
                    help="node-on-facet contact re-projects with the exact closest point "
                         "(febkit solve --exact-projection) in every run")
    ap.add_argument("--perturb", type=int, default=0, metavar="K",
                    help="also solve K copies whose node coordinates are moved by one ulp")
    a = ap.parse_args(argv)
    if a.perturb < 0:
        ap.error(f"--perturb must be 0 or more, got {a.perturb}")
    inputs = SHARED / "febio-reference" / "inputs"
    missing = [n for n in a.names if not (inputs / f"{n}.feb").is_file()
               or not (SHARED / "febio-reference" / "results" / n).is_dir()]
    if missing:
        ap.error(f"no FEBio reference problem {', '.join(missing)} in {inputs.parent} "
                 "(expected inputs/NAME.feb and results/NAME/)")
    print("| problem | tolerances | term | steps | iters | vs FEBio du | ds | vs febkit as given du "
          "| ds | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in a.names:
        ref = reference_dir(SHARED, name)
        nodes = pd.read_csv(ref / "nodes.csv.gz")
        nodes = nodes[nodes.step == nodes.step.max()]
        els = pd.read_csv(ref / "elements.csv.gz")
        els = els[els.step == els.step.max()]
        u_ref = nodes[["ux", "uy", "uz"]].to_numpy()
        s_ref = els[["sx", "sy", "sz", "sxy", "syz", "sxz"]].to_numpy()
        base = None
        given = []               # (steps, iterations) of the runs of the problem as given
        for label, m in variants(name, a.perturb):
            t0 = time.perf_counter()
            r = febkit.solve(m, exact_projection=a.exact_projection)
            wall = time.perf_counter() - t0
            u = r.final.u[np.searchsorted(r.node_ids, nodes.node.to_numpy())]
            s = r.final.element_stress(els.element.to_numpy())
            su = max(np.abs(u_ref).max(), 1e-300)
            ss = max(np.abs(s_ref).max(), stress_floor(m))
            rel = f"{np.abs(u - base[0]).max() / su:.2e} | {np.abs(s - base[1]).max() / ss:.2e}" \
                if base is not None else "– | –"
            term = r.termination if r.termination == "normal" else f"{r.termination}: {r.error}"
            print(f"| {name} | {label} | {term} | {r.time_steps} | {r.iterations} | "
                  f"{np.abs(u - u_ref).max() / su:.2e} | {np.abs(s - s_ref).max() / ss:.2e} | "
                  f"{rel} | {wall:.1f} |", flush=True)
            if base is None:
                base = (u, s)
            if label == "as given" or label.startswith("coordinates"):
                given.append((r.time_steps, r.iterations))
        if len(given) > 1:
            st, it = zip(*given)
            ref = json.loads((reference_dir(SHARED, name) / "summary.json").read_text())
            print(f"\n{name}: as given and perturbed by one ulp, {len(given)} runs: time steps "
                  f"{min(st)}–{max(st)}, iterations {min(it)}–{max(it)} "
                  f"(FEBio: {ref['time_steps']}, {ref['equilibrium_iterations']})\n", flush=True)


if __name__ == "__main__":
    main()
