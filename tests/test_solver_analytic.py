"""Solver against closed-form solutions, and clear failures on bad numerical input."""
from __future__ import annotations

import numpy as np
import pytest

import febkit
from febkit.febio.document import FebDocument
from febkit.febio.errors import FebError

from cube_models import cube

OGDEN = dict(c1=6.3, m1=1.3, c2=0.012, m2=5, c3=0.1, m3=2)


def solve_text(text, tmp_path=None, **kw):
    model = FebDocument.from_bytes(text.encode(), "cube.feb").to_model()
    return febkit.solve(model, **kw)


def uniaxial_stretches(res):
    return np.array([1.0 + s.u[1, 0] for s in res.states[1:]])


def sx(res):
    return np.array([s.element_stress([1])[0, 0] for s in res.states[1:]])


def ogden_closed_form(lam, c=OGDEN):
    return sum(c[f"c{i}"] / c[f"m{i}"] * (lam ** c[f"m{i}"] - lam ** (-c[f"m{i}"] / 2))
               for i in (1, 2, 3))


@pytest.mark.parametrize("u", [-0.5, 1.0])
def test_ogden_uniaxial_closed_form(u):
    """Thesis validation Ogden (k = 1e6): sigma = sum c_i/m_i (l^m_i - l^(-m_i/2)), l 0.5..2."""
    res = solve_text(cube("Ogden", dict(OGDEN, k=1e6), u))
    assert res.termination == "normal"
    lam = uniaxial_stretches(res)
    assert lam[-1] == pytest.approx(1 + u)
    s = sx(res)
    np.testing.assert_allclose(s, ogden_closed_form(lam), rtol=1e-5)
    # lateral stress free, homogeneous state
    last = res.final.element_stress([1])[0]
    assert np.all(np.abs(last[1:]) < 1e-6 * abs(last[0]))


@pytest.mark.parametrize("u", [-0.4, 1.0])
def test_mooney_rivlin_uniaxial_closed_form(u):
    c1, c2 = 1.0, 0.3
    res = solve_text(cube("Mooney-Rivlin", dict(c1=c1, c2=c2, k=1e6), u))
    lam = uniaxial_stretches(res)
    expected = 2 * (c1 + c2 / lam) * (lam ** 2 - 1 / lam)
    np.testing.assert_allclose(sx(res), expected, rtol=1e-5)


def test_neo_hookean_uniaxial_closed_form():
    """Compressible neo-Hookean: solve the lateral stretch l2 from sigma_yy = 0, compare sxx."""
    E, v = 10.0, 0.3
    mu, lmb = E / (2 * (1 + v)), v * E / ((1 + v) * (1 - 2 * v))
    res = solve_text(cube("neo-Hookean", dict(E=E, v=v), 0.6))
    for st in res.states[1:]:
        l1 = 1 + st.u[1, 0]
        l2 = 1 + st.u[7, 1]      # node 7 = (1,1,1): lateral stretch from its y displacement
        J = l1 * l2 * l2
        s11 = mu / J * (l1 ** 2 - 1) + lmb * np.log(J) / J
        s22 = mu / J * (l2 ** 2 - 1) + lmb * np.log(J) / J
        assert abs(s22) < 1e-8 * abs(s11)
        assert st.element_stress([1])[0, 0] == pytest.approx(s11, rel=1e-9)


def test_inverted_initial_element_is_reported():
    text = cube("neo-Hookean", dict(E=1, v=0.3), 0.1, conn="5,6,7,8,1,2,3,4")
    with pytest.raises(FebError, match=r"element 1 of domain 'cube' is inverted"):
        solve_text(text)


@pytest.mark.parametrize("mtype,params,pattern", [
    ("Mooney-Rivlin", dict(c1=1, c2=0, k=0), r"k"),
    ("Mooney-Rivlin", dict(c1=1, c2=0, k=-5), r"k"),
    ("neo-Hookean", dict(E=1, v=0.5), r"\bv\b"),
    ("neo-Hookean", dict(E=-1, v=0.3), r"\bE\b"),
])
def test_parameter_out_of_range(mtype, params, pattern):
    with pytest.raises(FebError, match=pattern) as exc:
        solve_text(cube(mtype, params, 0.1))
    assert "material 'mat'" in str(exc.value)
    assert "\n" not in str(exc.value)


def test_diverging_load_keeps_converged_steps(tmp_path):
    """A load curve that crushes the cube to zero volume: the run stops with a clear reason
    and keeps every converged step; the log says where it stopped."""
    text = cube("neo-Hookean", dict(E=1, v=0.3), -1.2, steps=10)
    log = tmp_path / "cube.log"
    res = solve_text(text, log=log)
    assert res.termination == "error"
    # no time stepper: the first failing increment (t = 0.9, volume -> 0) ends the run
    assert res.error == "negative jacobian in element 1 (domain cube) at time 0.9 (analysis step 1)"
    assert res.time_steps == 8
    assert len(res.states) == res.time_steps + 1
    assert res.states[-1].time == pytest.approx(0.1 * res.time_steps)
    text_log = log.read_text()
    assert "E R R O R   T E R M I N A T I O N" in text_log
    # FEBio's report of the failed increment: its error box, then where it failed
    assert (" * Negative jacobian detected." + " " * 43 + "*\n") in text_log
    assert "\n------- failed to converge at time : 0.9\n" in text_log


def test_cli_solve_failure_is_one_line(tmp_path, capsys):
    from febkit.cli import main
    f = tmp_path / "crush.feb"
    f.write_text(cube("neo-Hookean", dict(E=1, v=0.3), -1.2))
    assert main(["solve", str(f), "--silent"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "solve stopped" in err[0] and "converged time steps kept" in err[0]
    assert (tmp_path / "crush.log").exists()


def test_broyden_converges_to_the_same_state():
    """qn_method Broyden (FEBio's choice for non-symmetric problems) reaches the BFGS answer."""
    base = cube("Mooney-Rivlin", dict(c1=1.0, c2=0.3, k=100), 0.5).replace(
        '<qn_method type="BFGS"><max_ups>0</max_ups></qn_method>',
        '<qn_method type="QN"><max_ups>10</max_ups></qn_method>')
    assert 'type="QN"' in base
    bfgs = solve_text(base.replace('"QN"', '"BFGS"'))
    broy = solve_text(base.replace('"QN"', '"Broyden"'))
    assert bfgs.termination == broy.termination == "normal"
    np.testing.assert_allclose(broy.final.u, bfgs.final.u, rtol=0, atol=1e-6)
    assert broy.reformations < broy.iterations   # it really updated instead of reforming


def test_divergence_after_all_retries_with_auto_time_stepper(tmp_path):
    """With the automatic time stepper, a failing increment is retried with smaller steps
    (restoring the converged state); after max_retries the run stops, keeping what converged."""
    text = cube("neo-Hookean", dict(E=1, v=0.3), -1.2, steps=10).replace(
        "<step_size>0.1</step_size>",
        "<step_size>0.1</step_size>\n\t\t<time_stepper type=\"default\"><max_retries>3</max_retries>"
        "<opt_iter>10</opt_iter><dtmin>0</dtmin><dtmax>0.1</dtmax></time_stepper>")
    log = tmp_path / "crush.log"
    res = solve_text(text, log=log)
    assert res.termination == "error"
    t_last = res.states[-1].time
    assert t_last < 1 / 1.2                       # zero volume at t = 0.8333
    assert res.error.startswith("negative jacobian in element 1")
    # the last increment was retried max_retries = 3 times before the run stopped
    tail = log.read_text().split("------- converged at time")[-1]
    assert tail.count("Retrying time step") == 3 and "Retry attempt 3 of max 3" in tail
    assert tail.count("------- failed to converge at time") == 4      # and the last attempt
    assert tail.count("AUTO STEPPER: retry step, dt = ") == 3
    assert "E R R O R   T E R M I N A T I O N" in tail
    assert np.all(np.diff([s.time for s in res.states]) > 0)
    # the converged states are genuinely converged: uniaxial stretch = 1 + u(t)
    for s in res.states[1:]:
        assert 1 + s.u[1, 0] == pytest.approx(1 - 1.2 * s.time, rel=1e-9)
