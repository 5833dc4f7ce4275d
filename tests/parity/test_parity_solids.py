"""FEBio parity for deformable solids (issue 3): final-step displacements and stresses, step
counts and iteration counts against ../shared/febio-reference. Skipped without ../shared."""
from __future__ import annotations

import pytest

from pathlib import Path

from febkit.solver.parity import SOLID_PROBLEMS, compare

SHARED = Path(__file__).resolve().parents[3] / "shared"
needs_shared = pytest.mark.skipif(not (SHARED / "febio-reference" / "inputs").is_dir(),
                                  reason="../shared/febio-reference is not present")

SLOW = {"mi31", "oi08", "kb01", "kb02", "kb03"}


@needs_shared
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
                                  for n in SOLID_PROBLEMS])
def test_matches_febio(name):
    c = compare(name, SHARED)
    assert c.termination == "normal", c.error
    # mi31: a slender cantilever whose BFGS path leaves FEBio's at round-off level after 7
    # identical iterations (the auto time stepper then takes one step fewer or more); the
    # converged answer agrees to 5e-7 … 8e-6 (7.1e-6 as given, on MKL's oneTBB layer) —
    # checked at 1e-5 with one step of slack. The
    # step count is itself round-off: PARDISO's iterative refinement of the linear solves
    # (iparm[7] = 1, 3, 5, 10, 20 steps) gives 61, 60, 61, 61, 61 steps and du 6.7e-7 … 4.7e-6;
    # moving the node coordinates by one ulp (tools/tolerance_sensitivity.py mi31 --perturb 8)
    # gives 60–62 steps, 728–755 iterations and moves febkit's own answer by up to 1.1e-5 of
    # max |u| and 6.2e-4 of max |σ| (mi24 under the same perturbation: by 2e-15 and 5e-14)
    du_tol, step_slack = (1e-5, 1) if name == "mi31" else (1e-6, 0)
    assert c.du_rel <= du_tol, f"max |du| / max |u| = {c.du_rel:.3g}"
    assert c.ds_rel <= 1e-5 if name != "mi31" else c.ds_rel <= 1e-3, f"max |ds| = {c.ds_rel:.3g}"
    assert abs(c.steps - c.steps_ref) <= step_slack
    assert abs(c.iters - c.iters_ref) <= 0.1 * c.iters_ref + 0.5, (c.iters, c.iters_ref)
