"""Compare a febkit run with FEBio's reference results (``../shared/febio-reference``).

Used by ``tests/parity`` and ``tools/parity_table.py``. The reference layout is described in
the reference folder's README: results/<name>/{nodes,elements}.csv.gz and summary.json.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

#: issue 3's problem set: deformable solids, no contact, no rigid bodies
SOLID_PROBLEMS = ["fi02", "fi04", "fi06", "fi08", "ma01", "ma02", "mi02", "mi03", "mi06", "mi09",
                  "mi16", "mi24", "mi25", "mi26", "mi27", "mi30", "mi31", "oi06", "oi08", "oi11",
                  "te01", "tu01", "ogden_cube_uniaxial", "ogden_unconstrained_cube_uniaxial",
                  "kb01", "kb02", "kb03", "kb04", "kb05", "kb06", "kb07", "kb08", "kb09", "kb12",
                  "kb13"]


STRESS_FLOOR = 1e-9
MODULI = ("E", "c1", "c2", "c3", "c4", "c5", "c6", "k", "cp")


def stress_floor(model) -> float:
    """Stress magnitude below which a stress field is zero to round-off: 1e-9 of the stiffest
    modulus (a strain of 1e-9). The relative stress tolerance (1e-3) then still demands
    agreement to 1e-12 of the modulus where the reference field is itself round-off (co04
    ends unloaded: |s| ≤ 8e-10 against c1 = 1e5 in both codes, 1.4e-9 apart — which a floor of
    1e-12 of the modulus counted as a 1e-2 miss)."""
    big = 0.0
    for m in model.materials.values():
        if m.type == "rigid body":
            continue
        for k in MODULI:
            v = m.get(k)
            if isinstance(v, float):
                big = max(big, abs(v))
    return max(STRESS_FLOOR, 1e-9 * big)


@dataclass
class Comparison:
    name: str
    termination: str
    du_rel: float
    ds_rel: float
    steps: int
    steps_ref: int
    iters: int
    iters_ref: int
    wall: float
    wall_ref: float
    error: str | None = None
    results: object = None

    @property
    def iter_ratio(self):
        return self.iters / self.iters_ref if self.iters_ref else float("nan")


def reference_dir(shared: Path, name: str) -> Path:
    return shared / "febio-reference" / "results" / name


def compare(name: str, shared: Path, linear_solver="auto", keep_results=False) -> Comparison:
    import febkit
    ref = reference_dir(shared, name)
    summary = json.loads((ref / "summary.json").read_text())
    inp = shared / "febio-reference" / "inputs" / f"{name}.feb"
    model = febkit.read(inp).to_model()
    model.output.logfile = []          # don't write the input's own data files
    t0 = time.perf_counter()
    res = febkit.solve(model, linear_solver=linear_solver)
    wall = time.perf_counter() - t0
    nodes = pd.read_csv(ref / "nodes.csv.gz")
    last = nodes[nodes.step == nodes.step.max()]
    U_ref = last[["ux", "uy", "uz"]].to_numpy()
    node_ids = last.node.to_numpy()
    fin = res.final
    idx = np.searchsorted(res.node_ids, node_ids)
    du = np.abs(fin.u[idx] - U_ref).max() / max(np.abs(U_ref).max(), 1e-300)
    ds = 0.0
    ef = ref / "elements.csv.gz"
    if ef.exists():
        el = pd.read_csv(ef)
        el = el[el.step == el.step.max()]
        S_ref = el[["sx", "sy", "sz", "sxy", "syz", "sxz"]].to_numpy()
        S = fin.element_stress(el.element.to_numpy())
        # stresses below the floor are round-off (mi06 moves rigidly: |s| ~ 1e-15; co04 ends
        # unloaded: |s| ~ 1e-10 next to a material with c1 = 1e5)
        ds = np.abs(S - S_ref).max() / max(np.abs(S_ref).max(), stress_floor(model))
    return Comparison(name, res.termination, du, ds, res.time_steps, summary["time_steps"],
                      res.iterations, summary["equilibrium_iterations"], wall,
                      float(summary.get("wall_time_s") or summary.get("febio_total_elapsed_s") or 0),
                      res.error, res if keep_results else None)

#: issue 4's rigid-body problems without contact
RIGID_PROBLEMS = ["ri01", "ri03", "ri07", "tu02"]


def compare_rigid(name: str, shared: Path, res) -> tuple[float, float, float]:
    """(position/rotation error, reaction error relative to max |reaction|, max |ref reaction|)
    at the final step for every rigid material."""
    ref = pd.read_csv(reference_dir(shared, name) / "rigid.csv.gz")
    last = ref[ref.step == ref.step.max()].sort_values("material_id")
    ours = res.rigid_bodies()
    ours = ours[ours.step == ours.step.max()].sort_values("material_id")
    pos = ["x", "y", "z", "thx", "thy", "thz"]
    f = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    dpos = np.abs(ours[pos].to_numpy() - last[pos].to_numpy()).max()
    fmax = np.abs(last[f].to_numpy()).max()
    df = np.abs(ours[f].to_numpy() - last[f].to_numpy()).max() / max(fmax, 1e-300)
    return dpos, df, fmax

#: issue 5's contact problems
CONTACT_PROBLEMS = ["co01", "co02", "co04", "co07", "co09", "co11", "co12", "co13", "co15", "co16",
                    "co17", "co18", "co19", "co20", "co21", "co22", "co26", "co28", "co29", "co31",
                    "co34", "co35", "co36", "co37", "co38", "co39", "co40", "co41", "co44", "co45",
                    "co46", "co47", "co48", "co52", "co53", "mi32", "kb10", "kb11"]
