"""Broyden's quasi-Newton updates (febkit.solver.nonlinear.Broyden): the stored form against the
dense "good" Broyden inverse update (Broyden 1965) and its product form, the secant condition,
the max_ups rule, and a small non-symmetric nonlinear problem through solve_step."""
from __future__ import annotations

import numpy as np
import pytest

from febkit.solver.nonlinear import Broyden, SolverSettings, solve_step


class DenseSystem:
    """Just what Broyden needs from a System: K⁻¹ b and K⁻ᵀ b with a dense K."""

    def __init__(self, K):
        self.K = K

    def solve(self, b):
        return np.linalg.solve(self.K, b)

    def solve_transpose(self, b):
        return np.linalg.solve(self.K.T, b)


def _random_case(n=7, seed=1):
    rng = np.random.default_rng(seed)
    K = np.eye(n) * 4 + rng.standard_normal((n, n))       # non-symmetric, well conditioned
    return rng, K, DenseSystem(K)


def test_stored_form_equals_dense_and_product_form():
    rng, K, system = _random_case()
    n = K.shape[0]
    qn = Broyden(max_ups=10, cmax=1e5)
    H = np.linalg.inv(K)
    factors = []
    for _ in range(5):
        s = rng.uniform(0.3, 1.0)
        ui = rng.standard_normal(n)
        R0 = rng.standard_normal(n)
        R1 = rng.standard_normal(n)
        d, y = s * ui, R0 - R1
        assert qn.update(s, ui, R0, R1, system)
        a = (d - H @ y) / (d @ H @ y)
        H = H + np.outer(a, d @ H)                          # H⁺ = H + (d − Hy) dᵀH / dᵀHy
        factors.append(np.eye(n) + np.outer(a, d))
        # secant condition H⁺ y = d
        np.testing.assert_allclose(qn.solve(system, y), d, rtol=1e-10, atol=1e-12)
    P = np.linalg.inv(K)
    for F in factors:
        P = F @ P
    b = rng.standard_normal(n)
    np.testing.assert_allclose(qn.solve(system, b), H @ b, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(H, P, rtol=1e-10, atol=1e-12)


def test_max_ups_and_reset():
    rng, K, system = _random_case(seed=2)
    n = K.shape[0]
    qn = Broyden(max_ups=4, cmax=1e5)
    ok = [qn.update(1.0, rng.standard_normal(n), rng.standard_normal(n),
                    rng.standard_normal(n), system) for _ in range(5)]
    assert ok == [True, True, True, False, False]           # at most max_ups − 1 updates
    assert qn.nups == 3
    qn.reset()
    assert qn.nups == 0
    b = rng.standard_normal(n)
    np.testing.assert_allclose(qn.solve(system, b), np.linalg.solve(K, b))


class CubicSystem:
    """R(u) = f − (A u + c u³) with a non-symmetric A; tangent A + 3c diag(u²) at reform."""

    def __init__(self, A, c, f):
        self.A, self.c, self.f = A, c, f
        self.neq = len(f)
        self.u = np.zeros(self.neq)          # start of the step
        self.cur = self.u.copy()
        self.Kf = None

    def _R(self, u):
        return self.f - (self.A @ u + self.c * u ** 3)

    def initial_residual(self):
        return self._R(self.u)

    def reform(self):
        self.Kf = self.A + np.diag(3 * self.c * self.cur ** 2)
        return np.zeros(self.neq)

    def residual(self, du):
        self.cur = self.u + du
        return self._R(self.cur)

    def solve(self, b):
        return np.linalg.solve(self.Kf, b)

    def solve_transpose(self, b):
        return np.linalg.solve(self.Kf.T, b)

    def set_base(self, du):
        self.cur = self.u + du

    def augment(self, stats):
        return False

    def accept(self, du):
        self.u = self.u + du


def _cubic(seed=3, n=6):
    rng = np.random.default_rng(seed)
    A = np.eye(n) * 3 + 0.5 * rng.standard_normal((n, n))
    return CubicSystem(A, 0.5, rng.uniform(1.0, 2.0, n))


def test_broyden_solve_step_converges_with_one_update_per_iteration():
    system = _cubic()
    settings = SolverSettings(qn_method="Broyden", symmetric=False, lstol=0.0, dtol=1e-8,
                              etol=1e-12, max_ups=30)
    stats = solve_step(system, settings)
    assert np.linalg.norm(system._R(system.u)) < 1e-6
    assert stats.reformations == 1
    ups = [r.stiffness_updates for r in stats.records]
    assert ups == list(range(len(ups)))                      # no reformation: +1 per iteration
    # the secant updates pay off: fewer iterations than modified Newton (frozen initial
    # tangent) to the same displacement test
    frozen = _cubic()
    frozen.reform()
    U = np.zeros(frozen.neq)
    for n_frozen in range(1, 500):
        du = frozen.solve(frozen.residual(U))
        U = U + du
        if du @ du <= 1e-16 * (U @ U):
            break
    assert stats.iterations < n_frozen


def test_broyden_max_ups_reforms():
    system = _cubic(seed=4)
    settings = SolverSettings(qn_method="Broyden", symmetric=False, lstol=0.0, dtol=1e-10,
                              etol=1e-14, max_ups=3, max_refs=50)
    stats = solve_step(system, settings)
    assert np.linalg.norm(system._R(system.u)) < 1e-6
    # two updates, the third is refused: reform, and the updates start again from none
    assert [r.stiffness_updates for r in stats.records][:4] == [0, 1, 2, 0]
    assert stats.reformations == 2


@pytest.mark.parametrize("seed", [5, 6])
def test_broyden_and_bfgs_reach_the_same_solution(seed):
    a, b = _cubic(seed), _cubic(seed)
    kw = dict(symmetric=False, lstol=0.0, dtol=1e-10, etol=1e-14, max_refs=50)
    solve_step(a, SolverSettings(qn_method="Broyden", **kw))
    solve_step(b, SolverSettings(qn_method="BFGS", **kw))
    np.testing.assert_allclose(a.u, b.u, rtol=1e-6, atol=1e-9)
