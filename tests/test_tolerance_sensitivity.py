"""tools/tolerance_sensitivity.py: the tightened copies of a reference problem change the
contact augmentation and Newton tolerances and nothing else; the perturbed copies move node
coordinates by at most one unit in the last place."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
needs_shared = pytest.mark.skipif(not (SHARED / "febio-reference" / "inputs").is_dir(),
                                  reason="../shared/febio-reference is not present")


def _tool():
    spec = importlib.util.spec_from_file_location(
        "tolerance_sensitivity", ROOT / "tools" / "tolerance_sensitivity.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@needs_shared
def test_tightened_model_scales_only_the_tolerances():
    tool = _tool()
    given = tool.tightened_model("co20", 1.0, 1.0, None)
    tight = tool.tightened_model("co20", 0.1, 0.1, 100)
    (c0,) = [c for c in given.components if c.section == "Contact"]
    (c1,) = [c for c in tight.components if c.section == "Contact"]
    assert c0.params["tolerance"].value == 0.01
    assert c1.params["tolerance"].value == pytest.approx(0.001)
    assert c1.params["maxaug"].value == 100
    s0, s1 = given.control["solver"].params, tight.control["solver"].params
    assert s1["dtol"].value == pytest.approx(0.1 * s0["dtol"].value)
    assert s1["etol"].value == pytest.approx(0.1 * s0["etol"].value)
    assert s1["rtol"].value == s0["rtol"].value == 0.0          # 0 = off, stays off
    for k in ("penalty", "fric_coeff", "two_pass", "search_tol"):
        assert c1.params[k] == c0.params[k]
    for k in s0:
        if k not in ("dtol", "etol", "rtol"):
            assert s1[k] == s0[k], k
    assert given.output.logfile == []                       # no data files written


@needs_shared
def test_unknown_problem_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as e:
        _tool().main(["co99"])
    assert e.value.code == 2
    assert "no FEBio reference problem co99" in capsys.readouterr().err


@needs_shared
def test_perturbed_model_moves_coordinates_by_at_most_one_ulp():
    tool = _tool()
    given = tool.tightened_model("mi31", 1.0, 1.0, None)
    a, b = tool.perturbed_model("mi31", 1), tool.perturbed_model("mi31", 1)
    c0, c1 = given.mesh.coords, a.mesh.coords
    assert np.array_equal(c1, b.mesh.coords)                       # one seed, one copy
    assert not np.array_equal(c1, tool.perturbed_model("mi31", 2).mesh.coords)
    ulp = np.spacing(np.abs(c0))
    moved = c1 != c0
    assert np.all(np.abs(c1 - c0) <= ulp)
    assert 0.5 < moved.mean() < 0.8                               # about two in three move
    assert (c1 > c0).any() and (c1 < c0).any()
    assert np.all(c1[c0 == 0.0] == 0.0)                           # no denormals made up
    assert a.control["solver"].params == given.control["solver"].params
    assert a.output.logfile == []


@needs_shared
def test_perturbed_runs_follow_the_tolerance_variants():
    labels = [label for label, _ in _tool().variants("mi31", 2)]
    assert labels == ["as given", "aug tol / 10", "aug + Newton tol / 10",
                      "coordinates ± 1 ulp (seed 1)", "coordinates ± 1 ulp (seed 2)"]


@needs_shared
def test_negative_perturbation_count_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as e:
        _tool().main(["mi31", "--perturb", "-1"])
    assert e.value.code == 2
    assert "--perturb must be 0 or more, got -1" in capsys.readouterr().err
