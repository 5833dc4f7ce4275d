"""Main-log and data-file readers."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from febkit.febio.errors import FebError
from febkit.febio.logread import ITER_COLUMNS, read_data_frame, read_log
from test_plotfile import REF, needs_ref

DATA = """*Step  = 0
*Time  = 0
*Data  = z;Fz
1 0.5 0
*Step  = 1
*Time  = 0.5
*Data  = z;Fz
1 0.45 -10.5
*Step  = 2
*Time  = 1
*Data  = z;Fz
1 0.4 -30
"""


def test_data_frame(tmp_path):
    p = tmp_path / "rb.txt"
    p.write_text(DATA)
    df = read_data_frame(p)
    assert list(df.columns) == ["step", "time", "item", "z", "Fz"]
    assert list(df["Fz"]) == [0, -10.5, -30] and list(df["time"]) == [0, 0.5, 1]
    p.write_text(DATA.replace(" ", ",").replace("*Step,,=,", "*Step  = ")
                 .replace("*Time,,=,", "*Time  = ").replace("*Data,,=,", "*Data  = "))
    assert list(read_data_frame(p)["z"]) == [0.5, 0.45, 0.4]       # delim=","
    with pytest.raises(FebError, match="no such file"):
        read_data_frame(tmp_path / "none.txt")
    (tmp_path / "empty.txt").write_text("")
    with pytest.raises(FebError, match="no data records"):
        read_data_frame(tmp_path / "empty.txt")


@needs_ref
@pytest.mark.parametrize("name", ["te01", "co21", "co52"])   # plain, retries, 2 steps + aug.
def test_main_log_matches_reference_iterations(name):
    log = read_log(REF / "results" / name / "febio.log.gz")
    ref = pd.read_csv(REF / "results" / name / "iterations.csv.gz")
    assert list(log.iterations.columns) == ITER_COLUMNS == list(ref.columns)
    assert len(log.iterations) == len(ref)
    for c in ref.columns:
        a = log.iterations[c].astype(float).to_numpy()
        b = ref[c].astype(float).to_numpy()
        assert np.allclose(np.nan_to_num(a, nan=-1), np.nan_to_num(b, nan=-1), rtol=1e-6), c
    import json
    summ = json.loads((REF / "results" / name / "summary.json").read_text())
    assert log.termination == "normal"
    assert log.totals["time_steps"] == summ["time_steps"] == len(log.steps)
    assert log.totals["equilibrium_iterations"] == summ["equilibrium_iterations"]
    assert "Solve time" in log.timings
    assert list(log.steps["iterations"]) == [s["iterations"] for s in summ["steps"]]
    assert list(log.steps["analysis_step"]) == [s["analysis_step"] for s in summ["steps"]]
    assert list(log.steps["failed_attempts_before"]) == [len(s["failed_attempts_before"])
                                                         for s in summ["steps"]]


@needs_ref
def test_febkit_log(tmp_path):
    import febkit
    res = febkit.solve(REF / "inputs" / "te01.feb", log=tmp_path / "te01.log")
    log = read_log(tmp_path / "te01.log")
    assert log.termination == "normal"
    assert len(log.steps) == res.time_steps
    assert log.totals["equilibrium_iterations"] == res.iterations == len(log.iterations)


def _augmentation_blocks(path):
    """The augmentation reports of a main log: per block the header and its rows
    (interface number, label, current, required or '***')."""
    import gzip
    import re
    opener = gzip.open if str(path).endswith(".gz") else open
    blocks, cur, iface = [], None, None
    with opener(path, "rt") as f:
        for line in f:
            m = re.match(r"\.{24} augmentation # (\d+)$", line.rstrip("\n"))
            if m:
                cur = [int(m.group(1))]
                blocks.append(cur)
                continue
            if cur is None:
                continue
            m = re.match(r" sliding interface # (\d+)$", line.rstrip("\n"))
            if m:
                iface = int(m.group(1))
                continue
            m = re.match(r"    (normal force|gap function|D multiplier|maximum gap ) : "
                         r"(.{15})(.{15}|       \*\*\*)$", line.rstrip("\n"))
            if m:
                req = m.group(3).strip()
                cur.append((iface, m.group(1), float(m.group(2)),
                            req if req == "***" else float(req)))
            elif "CURRENT" not in line:
                cur = None
    return blocks


@needs_ref
@pytest.mark.parametrize("name", ["co52", "co16"])
def test_febkit_log_prints_febio_augmentation_reports(name, tmp_path):
    """The augmentation blocks of febkit's log are FEBio's, line layout and numbers (co52:
    tied-elastic, all 21; co16: node-on-facet with friction, the 40 before the two codes'
    iterations part at step 23)."""
    import febkit
    febkit.solve(REF / "inputs" / f"{name}.feb", log=tmp_path / f"{name}.log")
    ours = _augmentation_blocks(tmp_path / f"{name}.log")
    ref = _augmentation_blocks(REF / "results" / name / "febio.log.gz")
    n = len(ref) if name == "co52" else 40
    assert len(ours) >= n and len(ref) >= n
    for a, b in zip(ours[:n], ref[:n]):
        assert a[0] == b[0] and len(a) == len(b) > 1
        for ra, rb in zip(a[1:], b[1:]):
            assert ra[:2] == rb[:2] and ra[3] == rb[3]
            assert ra[2] == pytest.approx(rb[2], rel=1e-5, abs=1e-12)
    log = read_log(tmp_path / f"{name}.log")          # and the reader counts them
    if name == "co52":
        refit = pd.read_csv(REF / "results" / name / "iterations.csv.gz")
        assert list(log.iterations["augmentation"]) == list(refit["augmentation"])


_EVENT = ("AUTO STEPPER", "MUST POINT", "failed to converge", "Retrying", "beginning time step",
          "negative jacobian", "Negative jacobian", "converged at time", "WARNING", "ERROR")


def _log_events(path):
    """Event lines of a main log from its first time step on: banners, stepper messages,
    failures and retries, and the text of every WARNING / ERROR box."""
    import gzip
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as f:
        lines = [line.rstrip() for line in f]
    first = next(i for i, t in enumerate(lines) if "beginning time step" in t)
    return [t for t in lines[first:] if any(k in t for k in _EVENT) or t.startswith(" * ")]


@needs_ref
@pytest.mark.parametrize("name", ["mi03", "co04", "co19", "kb10", "kb11", "co28"])
def test_febkit_log_time_stepper_messages_are_febio_s(name, tmp_path):
    """Time-step banners, the auto stepper's and must-point controller's messages, warning
    boxes (mi03: a diverging iteration and 74 BFGS update limits; co04, co19: no force
    acting), the linear solver note at each analysis step (kb10, kb11), a failed increment
    (co28: 124
    negative jacobians) and its retry: the same lines as FEBio's log, in the same order
    (problems whose iterations match FEBio's; kb11 has a second analysis step whose dtmax
    curve cuts its first step size)."""
    import febkit
    febkit.solve(REF / "inputs" / f"{name}.feb", log=tmp_path / f"{name}.log")
    ours = _log_events(tmp_path / f"{name}.log")
    ref = _log_events(REF / "results" / name / "febio.log.gz")
    assert ours == ref


@needs_ref
def test_febkit_log_totals_per_analysis_step(tmp_path):
    """Per analysis step FEBio's totals block (with the average), after several steps the
    run's summary, and the time in the linear solver (measured, within the solve time);
    kb10 has two analysis steps."""
    import re

    import febkit
    res = febkit.solve(REF / "inputs" / "kb10.feb", log=tmp_path / "m.log")
    text = (tmp_path / "m.log").read_text()
    blocks = re.findall(r"Number of time steps completed \.+ : (\d+)\n\n"
                        r"\tTotal number of equilibrium iterations \.+ : (\d+)\n\n"
                        r"\tAverage number of equilibrium iterations \.+ : (\S+)\n", text)
    assert len(blocks) == 2
    assert sum(int(b[0]) for b in blocks) == res.time_steps
    assert sum(int(b[1]) for b in blocks) == res.iterations
    for n, it, avg in blocks:
        assert float(avg) == pytest.approx(int(it) / int(n), rel=1e-5)
    assert "N O N L I N E A R   I T E R A T I O N   S U M M A R Y" in text
    assert text.count("Selecting linear solver") == 2
    lin = float(re.search(r"time in linear solver \.+ : \S+ \((\S+) sec\)", text).group(1))
    tot = float(re.search(r"Solve time \.+ : \S+ \((\S+) sec\)", text).group(1))
    assert 0 < lin < tot
    log = read_log(tmp_path / "m.log")
    assert log.totals["time_steps"] == res.time_steps
    assert log.totals["equilibrium_iterations"] == res.iterations
