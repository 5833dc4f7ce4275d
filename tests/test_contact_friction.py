"""Coulomb friction of sliding-node-on-facet and sliding-elastic against analytic results.

A 1 × 1 × 0.5 neo-Hookean block (2 × 2 × 1 hex8) rests on a fixed rigid flat; its top nodes
are pressed down, then moved along x. With the flat rigid (its metric is the reference one)
the frictional laws can be checked exactly:

* sliding: the tangential contact force equals μ times the normal one;
* sticking (node-on-facet, penalty): each node's frictional traction is −ε_T times its slip,
  so the tangential force is −ε_T Σ A_n u_x,n and stays below μ N;
* μ = 0 (or fric_penalty = 0 for node-on-facet) gives exactly the frictionless results;
* a retried increment starts from the friction history of the last converged one.
"""
from __future__ import annotations

import numpy as np
import pytest
from contact_helpers import assemble, make_setup, two_blocks
from contact_models import FebBuilder, _control, grid_face, hex_block

import febkit
from febkit.febio.document import FebDocument
from febkit.mechanics.contact import make_contact
from febkit.mechanics.contact.friction import FrictionHistory
from febkit.solver import run

MU = 0.3
PRESS = 0.02
N2F = {"laugon": 0, "penalty": 20.0, "tolerance": 0.01, "auto_penalty": 0, "two_pass": 0,
       "fric_coeff": MU, "fric_penalty": 5.0, "ktmult": 0, "knmult": 1, "search_tol": 0.01}
SE = {"laugon": 0, "penalty": 20.0, "auto_penalty": 0, "two_pass": 0, "search_tol": 0.01,
      "search_radius": 1, "symmetric_stiffness": 0, "tension": 0, "fric_coeff": MU,
      "knmult": 0}


def block_on_flat(ctype, drag, params, steps_press=2, steps_drag=4):
    """The block (E = 1, ν = 0.3) on a rigid flat; the top is pressed by PRESS, then dragged
    by ``drag``. Returns (text, info)."""
    b = FebBuilder()
    XB, cB, iB = hex_block([-1.0, 2.0], [-1.0, 2.0], [-0.2, 0.0])
    b.add_nodes(XB)
    XS, cS, iS = hex_block(np.linspace(0, 1, 3), np.linspace(0, 1, 3), [0.0, 0.5],
                           node0=len(XB))
    b.add_nodes(XS)
    b.material("flat", "rigid body", density=1, E=1.0, v=0.0)
    b.material("block", "neo-Hookean", density=1, E=1.0, v=0.3)
    b.part("flat", "flat", cB)
    b.part("block", "block", cS)
    b.nodeset("top", iS[-1])
    b.surface("bottom", grid_face(iS[0], False))
    b.surface("flat_top", grid_face(iB[-1], True))
    b.pair("fric", "bottom", "flat_top")
    b.rigid_fixed("flat")
    b.fix("top", "y")
    dt = 1.0 / (steps_press + steps_drag)
    tp = steps_press * dt
    lz = b.curve([(0, 0), (tp, 1)])
    lx = b.curve([(0, 0), (tp, 0), (1.0, 1)])
    b.prescribe("top", "z", -PRESS, lz)
    b.prescribe("top", "x", drag, lx)
    b.contacts.append(("fric", "fric", ctype, dict(params)))
    _control(b, steps_press + steps_drag, dt)
    return b.text(), {"bottom": iS[0].ravel(), "steps_press": steps_press}


class _RecordingProblem(run.Problem):
    last = None

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        _RecordingProblem.last = self


def solve(ctype, drag, exact_projection=True, **over):
    """Solve the block on the flat → (Results, info, the contact interface). Node-on-facet
    with the exact closest point unless ``exact_projection`` is False (FEBio's lagged
    re-projection: the friction laws then hold to its ~1e-5 lag in ρ)."""
    from febkit.mechanics.contact.node_on_facet import SlidingNodeOnFacet
    text, info = block_on_flat(ctype, drag, {**(N2F if "node" in ctype else SE), **over})
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(run, "Problem", _RecordingProblem)
        mp.setattr(SlidingNodeOnFacet, "lagged_projection", not exact_projection)
        res = febkit.solve(FebDocument.from_bytes(text.encode(), "fric.feb").to_model())
    assert res.termination == "normal", res.error
    return res, info, _RecordingProblem.last.active_contacts[0]


def forces(state):
    f = state.contact_forces[0]
    return np.array([f["Fx"], f["Fy"], f["Fz"]])


# nodal areas of the 3 × 3 bottom nodes of the unit square split 2 × 2
A_NODES = np.array([1, 2, 1, 2, 4, 2, 1, 2, 1]) / 16.0


def test_node_on_facet_sliding_force_is_mu_times_normal_force():
    res, _, ci = solve("sliding-node-on-facet", drag=0.3)
    F = forces(res.final)
    assert abs(F[2]) > 1e-2                                 # pressed
    assert F[0] < 0                  # F: the force on the block's bottom, against the drag
    assert abs(F[0]) == pytest.approx(MU * abs(F[2]), rel=1e-9)
    assert abs(F[1]) < 1e-9 * abs(F[2])
    p = ci.passes[0]
    assert p.fric.slip[p.tn > 0].all()


def test_node_on_facet_sliding_with_febio_s_lagged_projection():
    """FEBio's lagged re-projection of paired nodes (the default): sliding still carries μ times
    the normal force, to the lag's size (2e-9 here)."""
    res, _, ci = solve("sliding-node-on-facet", drag=0.3, exact_projection=False)
    exact, _, _ = solve("sliding-node-on-facet", drag=0.3)
    assert res.iterations > exact.iterations          # the lag slows Newton (21 vs 18)
    F = forces(res.final)
    assert F[0] < 0 and abs(F[0]) == pytest.approx(MU * abs(F[2]), rel=1e-8)
    p = ci.passes[0]
    assert p.fric.slip[p.tn > 0].all()


def test_warm_projection_lags_like_febio_s():
    """Newton from the previous ρ stops without applying a correction below |Δρ|² = 1e-10:
    a node moving less than that relative to its facet keeps ρ exactly, a larger move ends
    within the lag (1e-5) of the exact closest point; triangles are exact."""
    from febkit.mechanics.contact import geometry as G
    from febkit.mechanics.contact.node_on_facet import warm_projection
    quad = np.array([[[0, 0, 0], [1, 0, 0.1], [1.1, 1, 0], [0, 1, -0.1]]], dtype=float)
    rs0 = np.array([[0.2, -0.3]])
    y0 = G.surface_point(quad, G.shape(rs0, np.array([False]))[0])
    x = y0 + np.array([[0.0, 0.0, 0.05]])
    exact, _ = G.closest_point(x, quad, np.array([False]))
    start = warm_projection(x, quad, np.array([False]), exact)
    assert np.array_equal(start, exact)                      # converged: ρ is kept as it is
    small = warm_projection(x + [[2e-6, 0, 0]], quad, np.array([False]), exact)
    assert np.array_equal(small, exact)                      # moved < the lag: not re-projected
    big = warm_projection(x + [[0.3, 0.2, 0]], quad, np.array([False]), rs0)
    ref, _ = G.closest_point(x + [[0.3, 0.2, 0]], quad, np.array([False]))
    assert np.abs(big - ref).max() < 1e-5 and not np.array_equal(big, rs0)
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]]], dtype=float)
    xt = np.array([[0.2, 0.3, 0.1]])
    assert np.allclose(warm_projection(xt, tri, np.array([True]), np.zeros((1, 2))),
                       G.closest_point(xt, tri, np.array([True]))[0], atol=1e-14)


def test_sliding_elastic_slipping_tractions_lie_on_the_cone():
    """Every slipping Gauss point carries |t_τ| = μ t_n about its (primary) normal, against
    the motion of the block; the total force follows (the normals tilt a little)."""
    res, _, ci = solve("sliding-elastic", drag=0.3)
    F = forces(res.final)
    assert F[0] < 0 and abs(F[0]) == pytest.approx(MU * abs(F[2]), rel=2e-2)
    p = ci.passes[0]
    h = p.fric
    sl = h.slip & (p.tn > 0)
    assert sl.sum() >= 12
    nu = ci._normals(p, ci._last_x)[1][sl]
    tn = -np.einsum("mi,mi->m", h.cur_t[sl], nu)
    tt = h.cur_t[sl] + tn[:, None] * nu
    assert np.allclose(tn, p.tn[sl], rtol=1e-12)
    assert np.allclose(np.linalg.norm(tt, axis=1), MU * tn, rtol=1e-12)
    assert np.all(tt[:, 0] < 0)


def test_node_on_facet_sticks_with_the_penalty_law():
    """Small drag: stick. Each node carries t_T = −ε_T (its slip since first contact) on the
    rigid flat, so F_x = −ε_T Σ A_n u_x,n (the symmetric lateral expansion cancels in the
    sum) and |F_x| < μ |F_z|; the bottom slips elastically, much less than the top moves."""
    drag = 0.002
    res, info, ci = solve("sliding-node-on-facet", drag=drag)
    F = forces(res.final)
    ux = res.final.u[info["bottom"], 0]
    p = ci.passes[0]
    assert np.all(p.fric.stick[p.tn > 0])
    assert 0 < abs(F[0]) < MU * abs(F[2])
    assert F[0] == pytest.approx(-N2F["fric_penalty"] * np.sum(A_NODES * ux), rel=1e-6)
    assert 0 < np.sum(A_NODES * ux) < 0.25 * drag


def test_node_on_facet_stick_under_a_tiny_drag_needs_the_exact_point():
    """The lag of FEBio's re-projection (up to ~1e-5 in ρ) is a discontinuity of the residual:
    with drag 0.002 and dtol 1e-3 the corrections must fall below ~2e-7, and the lagged
    projection (default) stalls at max_refs in the first drag step, keeping the two converged
    press steps; the exact closest point (``solve(..., exact_projection=True)``, the CLI's
    ``--exact-projection``) converges."""
    from febkit.cli import build_parser
    text, _ = block_on_flat("sliding-node-on-facet", 0.002, N2F)
    res = febkit.solve(FebDocument.from_bytes(text.encode(), "fric.feb").to_model())
    assert res.termination != "normal" and "max_refs" in res.error and "0.5" in res.error
    assert "exact_projection=True" in res.error
    assert len(res.states) >= 2 and res.states[-1].time == pytest.approx(1.0 / 3.0)
    res = febkit.solve(FebDocument.from_bytes(text.encode(), "fric.feb").to_model(),
                       exact_projection=True)
    assert res.termination == "normal", res.error
    assert build_parser().parse_args(["solve", "m.feb", "--exact-projection"]).exact_projection


def test_cli_names_the_exact_projection_when_node_on_facet_stalls(tmp_path, capsys):
    from febkit.cli import main
    text, _ = block_on_flat("sliding-node-on-facet", 0.002, N2F)
    f = tmp_path / "stick.feb"
    f.write_text(text)
    assert main(["solve", str(f), "--silent"]) != 0
    err = capsys.readouterr().err
    assert "max_refs" in err and "--exact-projection, may converge" in err
    assert main(["solve", str(f), "--silent", "--exact-projection"]) == 0


def test_sliding_elastic_sticks_below_the_cone():
    drag = 0.002
    res, info, ci = solve("sliding-elastic", drag=drag)
    F = forces(res.final)
    p = ci.passes[0]
    assert np.all(p.fric.stick[p.tn > 0])
    assert 0 < abs(F[0]) < MU * abs(F[2])
    assert abs(np.sum(A_NODES * res.final.u[info["bottom"], 0])) < 0.25 * drag


@pytest.mark.parametrize("ctype,off", [("sliding-node-on-facet", {"fric_coeff": 0}),
                                       ("sliding-node-on-facet", {"fric_penalty": 0}),
                                       ("sliding-elastic", {"fric_coeff": 0})])
def test_frictionless_limit_is_exactly_frictionless(ctype, off):
    base = dict(N2F if "node" in ctype else SE)
    base.pop("fric_coeff")
    base.pop("fric_penalty", None)
    text0, _ = block_on_flat(ctype, 0.3, base)
    text1, _ = block_on_flat(ctype, 0.3, {**base, **off})
    r0 = febkit.solve(FebDocument.from_bytes(text0.encode(), "a.feb").to_model())
    r1 = febkit.solve(FebDocument.from_bytes(text1.encode(), "b.feb").to_model())
    assert r0.iterations == r1.iterations
    for s0, s1 in zip(r0.states, r1.states):
        assert np.array_equal(s0.u, s1.u)
    # and friction does change the answer
    r2, _, _ = solve(ctype, drag=0.3)
    assert not np.allclose(r2.final.u, r0.final.u, atol=1e-6)


@pytest.mark.parametrize("ctype,extra", [("sliding-node-on-facet", {"penalty": 5.0,
                                                                   "fric_penalty": 2.0}),
                                         ("sliding-node-on-facet", {"penalty": 5.0,
                                                                   "fric_penalty": 2.0,
                                                                   "laugon": 1,
                                                                   "tolerance": 1e-6}),
                                         ("sliding-elastic", {"penalty": 5.0}),
                                         ("sliding-elastic", {"penalty": 5.0, "laugon": 1,
                                                              "tolerance": 1e-6})])
def test_retry_restarts_from_the_committed_history(ctype, extra):
    """Converge a step (commit), then a failed attempt (iterates, an augmentation), then the
    retry: its first evaluations equal those of the failed attempt's start exactly, and the
    committed state is untouched."""
    X, blocks, prim, sec = two_blocks(pen=0.01)
    comp, model, prob = make_setup(X, blocks, prim, sec, ctype,
                                   {"fric_coeff": 0.4, "search_tol": 0.01, "tolerance": 0.01,
                                    **extra})
    ci = make_contact(comp, model, prob)
    up = np.unique(blocks[1][1])
    x1 = X.copy()
    x1[up, 0] += 0.01                      # step 1: the upper block moved a little
    ci.begin_increment(X, 0.0)
    ci.update(X, 0)
    ci.update(x1, 1)
    ci.evaluate(x1, True)
    ci.accept(x1)
    saved = [p.fric.state() for p in ci.passes]
    x2 = x1.copy()
    x2[up, 0] += 0.05

    def attempt():
        ci.begin_increment(x1, 1.0)
        ci.update(x1, 0)
        out0 = [fe.copy() for fe, _ in ci.evaluate(x1, True)]
        ci.update(x2, 1)
        out = [fe.copy() for fe, _ in ci.evaluate(x2, True)]
        return out0, out

    a0, a = attempt()
    ci.augment(x2, 0)                      # a failed attempt may have augmented
    ci.update(x2 + 0.003, 2)
    ci.evaluate(x2 + 0.003, True)
    b0, b = attempt()                       # the retry
    for u, v in zip(a0 + a, b0 + b):
        assert np.array_equal(u, v)
    assert any(np.abs(fe).max() > 0 for fe in a)
    for p, st in zip(ci.passes, saved):
        for u, v in zip(p.fric.state()[:5], st[:5]):
            assert np.array_equal(u, v)


def test_history_commit_and_restore():
    h = FrictionHistory(3, 2, al=True)
    h.cur_facet[:] = [0, 1, -1]
    h.cur_rs[:] = 0.25
    h.cur_t[:] = [[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]]
    h.cur_ttr[:] = h.cur_t * 2
    h.cur_vtr[:, :2] = h.cur_ttr
    h.cur_ntr[:] = np.linalg.norm(h.cur_ttr, axis=1)
    h.augment(np.array([1.0, 1.0, 1.0]))         # trial returned onto a cone of radius 1
    assert np.allclose(h.lam_n, [1.0, 1.0, 0.0])
    h.commit()
    st = h.state()
    h.cur_t[:] = 9.0
    h.augment(np.full(3, 5.0))
    h.restore(st)                                 # a retry
    assert np.allclose(h.lam_n, [1.0, 1.0, 0.0])
    assert np.array_equal(h.ref_facet, [0, 1, -1])


def test_ktmult_only_changes_the_path():
    """ktmult scales the consistent slip tangent (FEBio's default 0: none); the converged
    sliding state is the same either way, within the solver's tolerances."""
    r0, _, _ = solve("sliding-node-on-facet", drag=0.3, penalty=20.0)
    r1, _, _ = solve("sliding-node-on-facet", drag=0.3, penalty=20.0, ktmult=1.0)
    scale = np.abs(r0.final.u).max()
    assert np.abs(r1.final.u - r0.final.u).max() < 1e-3 * scale


def _fd_check(ctype, params, shift):
    """Relative error of the interface's stiffness against forward differences of
    its forces, after a converged step at rest and a tangential shift of the upper block."""
    X, blocks, prim, sec = two_blocks(pen=0.02)
    comp, model, prob = make_setup(X, blocks, prim, sec, ctype, params)
    ci = make_contact(comp, model, prob)
    ci.lagged_projection = False        # node-on-facet: differences need the exact point
    up = np.unique(blocks[1][1])
    ci.begin_increment(X, 0.0)
    ci.update(X, 0)
    ci.evaluate(X, True)
    ci.accept(X)
    ci.begin_increment(X, 1.0)
    ci.update(X, 0)
    x = X.copy()
    x[up, 0] += shift
    ci.update(x, 1)
    f0, K = assemble(ci, x)
    h = 1e-7
    Kfd = np.zeros_like(K)
    for d in range(x.size):
        xp = x.ravel().copy()
        xp[d] += h
        ci.update(xp.reshape(-1, 3), 1)
        Kfd[:, d] = (assemble(ci, xp.reshape(-1, 3), False)[0] - f0) / h
    ci.update(x, 1)
    ci.evaluate(x, False)
    fr = ci.passes[0].fric
    return np.abs(K - Kfd).max() / np.abs(Kfd).max(), fr.stick.sum(), fr.slip.sum()


def test_sliding_elastic_stick_tangent_is_exact_and_slip_tangent_close():
    err, nst, nsl = _fd_check("sliding-elastic", {"penalty": 5.0, "fric_coeff": 0.3}, 0.001)
    assert nst > 0 and nsl == 0 and err < 1e-6
    err, nst, nsl = _fd_check("sliding-elastic", {"penalty": 5.0, "fric_coeff": 0.3}, 0.05)
    assert nst == 0 and nsl > 0 and err < 3e-2       # dν of the slip direction left out


def test_node_on_facet_slip_tangent_with_ktmult():
    err, _, nsl = _fd_check("sliding-node-on-facet",
                            {"penalty": 5.0, "tolerance": 0.01, "fric_coeff": 0.3,
                             "fric_penalty": 2.0, "ktmult": 1.0}, 0.05)
    assert nsl > 0 and err < 3e-2                    # fixed-basis linearisation
