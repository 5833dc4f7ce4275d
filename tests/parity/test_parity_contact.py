"""FEBio parity for contact (issue 5): final-step displacements and stresses within 1e-3,
rigid reactions within 1e-3, time steps and iterations within 20 %. Long problems are slow."""
from __future__ import annotations

from pathlib import Path

import pytest

from febkit.solver.parity import CONTACT_PROBLEMS, compare, compare_rigid

SHARED = Path(__file__).resolve().parents[3] / "shared"
needs_shared = pytest.mark.skipif(not (SHARED / "febio-reference" / "inputs").is_dir(),
                                  reason="../shared/febio-reference is not present")

FAST = {"co01", "co02", "co26", "co35", "co16", "co17", "co18", "co44", "co45", "co46"}
#: Coulomb friction problems that still miss a tolerance (measured; see the docstrings of
#: febkit.mechanics.contact.node_on_facet / sliding_elastic for what was matched)
FRICTION_OFF = {
    "co20": "stresses 3.6e-3 off (displacements 1.8e-4; node-on-facet augmented Lagrangian "
            "two-pass friction, 53 vs 52 steps, 549 vs 569 iterations; the first iterate's "
            "residual already differs: 5.328e-3 vs FEBio's 5.624e-3). The answer is not defined "
            "more closely than that at the problem's tolerances: with the augmentation "
            "tolerance 0.01 -> 0.001 febkit's own stresses move by 1.8e-3 (and the Newton "
            "tolerances / 10 as well: 1.7e-3; tools/tolerance_sensitivity.py)",
    "co21": "1.2e-2 of max |u| (node-on-facet augmented Lagrangian two-pass friction: an "
            "augmentation norm of step 4 lands on the other side of the 0.01 tolerance, and "
            "the auto time steps drift from FEBio's from there, 55 vs 54 steps). Equally "
            "converged: with --exact-projection (du 7.1e-3 of FEBio's) the augmentation "
            "tolerance / 10 moves febkit's own answer by 1.4e-2 of max |u| (1e-1 in "
            "stresses); with the default lagged projection that tighter run stalls at "
            "max_refs (tools/tolerance_sensitivity.py)",
    "co48": "6e-3 of max |u|, 448 vs 540 iterations (sliding-elastic augmented Lagrangian "
            "two-pass friction: fewer augmentations than FEBio while pressing). With the "
            "opt-in largest-gap pick its first three iterates equal FEBio's to every printed "
            "digit; it departs at iterate 4 (accepted R·R 6.577168e-05 vs 6.290546e-05) and "
            "ends as far off. Equally converged: with the augmentation tolerance / 10 febkit's "
            "own answer moves by 1.8e-2 of max |u| (7e-2 in stresses), three times its "
            "distance from FEBio's (tools/tolerance_sensitivity.py)",
}
#: known to miss a tolerance (session 1 measurements; see the contact issue's notes)
KNOWN_OFF = {
    "co36": "rigid reaction Fx, My, Mz off by up to 3.7e-3 of max |F| (everything else equal "
            "to 7 digits: displacements 2.8e-7, stresses 6.4e-7, 145 (145) iterations): the "
            "model is mirror-symmetric about x = 0 and four primary nodes on that plane "
            "(x fixed) project onto a rigid edge between two mirror facets, an exact tie; "
            "the facet taken decides only the sign of their x-force on the rigid body. "
            "FEBio's pick changes with the round-off of its projection each time a node is "
            "searched again (flipping those terms reproduces its Fx/My/Mz at all 14 steps "
            "to 1.2e-8); no deterministic rule matches it",
    "co37": "path decided by round-off (facet-on-facet augmented Lagrangian): a 1e-10 change "
            "of the penalty gives either FEBio's 345 iterations and du 1e-7, or 348 and ds "
            "1.5e-3 (a near-miss displacement test at step 8). The linear solver's round-off "
            "decides it too: PARDISO on MKL's oneTBB layer (febkit's default) and PARDISO on "
            "one OpenMP thread throughout (MKL_NUM_THREADS=1, as FEBio's reference run) both "
            "give 348; only MKL's OpenMP layer with its default thread count gave 345",
    "co38": "7e-3 of max |u|, 14 (14) steps, 81 vs 84 iterations (sliding-elastic augmented "
            "Lagrangian, Ogden unconstrained billet between rigid dies; the surfaces start "
            "exactly touching, 80 points per contact with |g| < 1e-15). Both runs fail step 1 "
            "four times (negative Jacobians) and converge at t = 0.0333, but the very first "
            "residual already differs: R·R 4.153e-7 vs FEBio's 8.375e-8 (a ratio of 0.2016). "
            "Scaling the penalty by 0.449 matches that number, but not the first iterate's "
            "residual (7.8e-7 vs 5.86e-6). Consistent with FEBio counting about a fifth of "
            "the touching points as active at t = 0 (by the round-off sign of their gaps), "
            "if the dies' first motion reaches the residual through those points' contact "
            "stiffness; not verified",
}


def _param(name):
    marks = [] if name in FAST else [pytest.mark.slow]
    if name in FRICTION_OFF:
        marks.append(pytest.mark.xfail(strict=False, reason=FRICTION_OFF[name]))
    elif name in KNOWN_OFF:
        marks.append(pytest.mark.xfail(strict=False, reason=KNOWN_OFF[name]))
    return pytest.param(name, marks=marks)


@needs_shared
@pytest.mark.parametrize("name", [_param(n) for n in CONTACT_PROBLEMS])
def test_contact_matches_febio(name):
    c = compare(name, SHARED, keep_results=True)
    assert c.termination == "normal", c.error
    assert c.du_rel <= 1e-3, f"max |du| / max |u| = {c.du_rel:.3g}"
    assert c.ds_rel <= 1e-3, f"max |ds| / max |s| = {c.ds_rel:.3g}"
    assert abs(c.steps - c.steps_ref) <= 0.2 * c.steps_ref
    assert abs(c.iters - c.iters_ref) <= 0.2 * c.iters_ref, (c.iters, c.iters_ref)
    if c.results.states[-1].rigid:
        dpos, dF, _ = compare_rigid(name, SHARED, c.results)
        assert dF <= 1e-3, f"rigid reactions off by {dF:.3g} of max |F|"


@needs_shared
@pytest.mark.parametrize("name", ["co16", pytest.param("co15", marks=pytest.mark.slow)])
def test_node_on_facet_lagged_projection_is_febio_s(name, monkeypatch):
    """The lagged re-projection (SlidingNodeOnFacet.lagged_projection, default) is FEBio's:
    co15 follows FEBio to 1e-12 (8e-9 with the exact closest point), and co16's Newton
    stalls where FEBio's does (440 iterations, FEBio 516; 396 with the exact point, -23 %:
    outside the 20 %). co16 with the exact point is equal to FEBio iterate by iterate through
    step 22; after that FEBio's Newton converges linearly (step 23: R·R 7.4e-16, 4.3e-16)
    where the exact point's converges quadratically (2.4e-17, 1.3e-24)."""
    from febkit.mechanics.contact.node_on_facet import SlidingNodeOnFacet
    assert SlidingNodeOnFacet.lagged_projection is True
    c = compare(name, SHARED)
    assert c.termination == "normal", c.error
    assert c.steps == c.steps_ref
    if name == "co15":
        assert c.du_rel <= 1e-11 and c.ds_rel <= 1e-11 and c.iters == c.iters_ref
        monkeypatch.setattr(SlidingNodeOnFacet, "lagged_projection", False)
        assert compare(name, SHARED).du_rel > 1e-10        # the exact point: 8e-9
    else:
        assert c.du_rel <= 1e-3 and c.ds_rel <= 1e-3
        assert abs(c.iters - c.iters_ref) <= 0.2 * c.iters_ref, (c.iters, c.iters_ref)
        monkeypatch.setattr(SlidingNodeOnFacet, "lagged_projection", False)
        exact = compare(name, SHARED)
        assert exact.iters < c.iters, (exact.iters, c.iters)   # 396: quadratic after step 22


@needs_shared
@pytest.mark.parametrize("name", ["co34", pytest.param("kb11", marks=pytest.mark.slow)])
def test_sliding_elastic_projection_rules(name, monkeypatch):
    """FEBio's projection rules of sliding-elastic (kept facet, largest gap, strict
    intersection): co34 follows FEBio to 4.7e-7 of max |u|, kb11 to 2.5e-9 — with the nearest
    |g| and no kept facet 2.5e-5 and 7.8e-6."""
    from febkit.mechanics.contact.sliding_elastic import SlidingElastic
    c = compare(name, SHARED)
    assert c.termination == "normal", c.error
    assert c.steps == c.steps_ref and c.iters == c.iters_ref
    assert c.du_rel <= 1e-6 and c.ds_rel <= 1e-6, (c.du_rel, c.ds_rel)
    monkeypatch.setattr(SlidingElastic, "pick", "nearest")
    monkeypatch.setattr(SlidingElastic, "keep_facet", False)
    c2 = compare(name, SHARED)
    assert c2.du_rel > 10 * max(c.du_rel, 1e-7), (c2.du_rel, c.du_rel)
