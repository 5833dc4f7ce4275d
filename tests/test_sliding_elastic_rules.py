"""sliding-elastic rules read off FEBio's reference results (see the module docstring of
febkit.mechanics.contact.sliding_elastic): the auto-penalty's directional modulus and the
reduced tangent for knmult = 0."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contact_helpers import make_setup, two_blocks
from febkit.mechanics.contact import make_contact
from febkit.mechanics.contact import geometry as G
from febkit.mechanics.contact.kernels import primary_point, ray_geometry, ray_kernel
from febkit.mechanics.contact.penalty import auto_penalty_facets, modulus_along, modulus_voigt
from febkit.mechanics.materials import create_material

SHARED = Path(__file__).resolve().parents[2] / "shared"
needs_shared = pytest.mark.skipif(not (SHARED / "febio-reference" / "inputs").is_dir(),
                                  reason="../shared/febio-reference is not present")

# Voigt index of the symmetric pair (i, j): xx yy zz xy yz xz
_V = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2]])


def _modulus_voigt_tensor(c, n):
    """Independent form of FEBio's rule: S_ijkl := (C_voigt⁻¹)[V(ij), V(kl)] contracted with
    n_i n_j n_k n_l over all 81 index combinations."""
    Sv = np.linalg.inv(c)
    S = Sv[_V[:, :, None, None], _V[None, None, :, :]]
    return 1.0 / np.einsum("ijkl,i,j,k,l->", S, n, n, n, n)


def test_modulus_voigt_is_the_voigt_inverse_contracted_as_a_tensor():
    rng = np.random.default_rng(1)
    for mat in (create_material("neo-Hookean", {"E": 3.0, "v": 0.3}),
                create_material("neo-Hookean", {"E": 1e4, "v": 0.0}),
                create_material("Mooney-Rivlin", {"c1": 1.0, "c2": 0.2, "k": 50.0})):
        c = np.asarray(mat.tangent(np.eye(3)[None]))[0]
        for _ in range(5):
            n = rng.standard_normal(3)
            n /= np.linalg.norm(n)
            assert np.isclose(modulus_voigt(c, n), _modulus_voigt_tensor(c, n), rtol=1e-12)
        # along the coordinate axes it is the true uniaxial modulus
        for n in np.eye(3):
            assert np.isclose(modulus_voigt(c, n), modulus_along(c[None], n[None])[0],
                              rtol=1e-12)


def test_modulus_voigt_isotropic_nu0_closed_form():
    """E = 1e4, ν = 0 (co07's cylinder): E_n = E / (1 + 6 Σ_{i<j} n_i² n_j²) — 0.742 E at the
    14° facets of co07 (FEBio's contact forces at its converged state fitted 0.742 per facet
    against the true modulus)."""
    c = np.asarray(create_material("neo-Hookean", {"E": 1e4, "v": 0.0}).tangent(np.eye(3)[None]))[0]
    for th in np.radians([0.0, 7.0, 14.05, 21.1, 35.5, 45.0]):
        n = np.array([np.sin(th), 0.0, -np.cos(th)])
        s2c2 = (np.sin(th) * np.cos(th)) ** 2
        assert np.isclose(modulus_voigt(c, n), 1e4 / (1.0 + 6.0 * s2c2), rtol=1e-12)
    n = np.array([np.sin(np.radians(14.05)), 0.0, -np.cos(np.radians(14.05))])
    assert abs(modulus_voigt(c, n) / 1e4 - 0.750) < 1e-3


def _rotated_se(angle_deg, two_pass=1):
    X, blocks, prim, sec = two_blocks(pen=0.0, shift=(0, 0))
    a = np.radians(angle_deg)
    Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Xr = X @ Ry.T
    comp, model, prob = make_setup(Xr, blocks, prim, sec, "sliding-elastic",
                                   {"penalty": 1.0, "auto_penalty": 1, "two_pass": two_pass})
    return make_contact(comp, model, prob), prob


def test_se_auto_penalty_depends_on_the_facet_orientation():
    """ε = E_n A / V with FEBio's E_n: unchanged for axis-aligned facets (co40, co46 keep
    matching), E_n < E for tilted ones."""
    ci, prob = _rotated_se(0.0)
    # upper block E = 2 on A/V = 4, lower E = 1 on A/V = 4 (test_contact_interfaces)
    assert np.allclose(ci.passes[0].eps, 8.0) and np.allclose(ci.passes[1].eps, 4.0)
    for ang in (20.0, 45.0):
        ci, prob = _rotated_se(ang)
        for p, E_, S in ((ci.passes[0], 2.0, ci.primary), (ci.passes[1], 1.0, ci.secondary)):
            c = np.asarray(create_material("neo-Hookean", {"E": E_, "v": 0.3})
                           .tangent(np.eye(3)[None]))[0]
            n = S.normal0[0]
            expect = _modulus_voigt_tensor(c, n) * 4.0
            assert np.allclose(p.eps, expect, rtol=1e-10)
            assert expect < E_ * 4.0 * (1 - 1e-3)
        assert np.allclose(auto_penalty_facets(ci.primary, prob)[ci.primary.ip_facet],
                           ci.passes[0].eps)


def _kernel_case(seed=3):
    rng = np.random.default_rng(seed)
    m = 3
    # a tilted primary quad above a bumpy secondary quad, points at the Gauss points
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    xpn = np.broadcast_to(base + [0, 0, -0.02], (m, 4, 3)).copy()
    xpn[..., 2] += 0.1 * xpn[..., 0] + 0.02 * rng.standard_normal((m, 4))
    xs = np.broadcast_to(base, (m, 4, 3)).copy()
    xs[..., 2] += 0.03 * rng.standard_normal((m, 4))
    xs = xs[:, ::-1]                                    # secondary faces the primary
    gp = np.array([[-1, -1], [1, -1], [1, 1]]) / np.sqrt(3.0)
    Np, dNp, _ = G.shape(gp, np.zeros(m, bool))
    xp, _, n = primary_point(xpn, Np, dNp)
    nu = n / np.linalg.norm(n, axis=1)[:, None]
    tri = np.zeros(m, bool)
    rs, g = np.zeros((m, 2)), np.zeros(m)
    for i in range(m):
        rs[i], g[i] = _ray(xp[i], nu[i], xs[i])
    eps = np.full(m, 7.0)
    tn = eps * np.maximum(g, 0) + 0.1
    w = np.ones(m)
    return Np, dNp, xpn, xs, rs, tri, g, tn, eps, w


def _ray(x, nu, xf):
    """Newton solve of x − g ν − y(ρ) = 0."""
    rs, g = np.zeros(2), 0.0
    for _ in range(30):
        M, dM, _ = G.shape(rs[None], np.zeros(1, bool))
        y = G.surface_point(xf[None], M)[0]
        t = G.tangents(xf[None], dM)[0]
        r = x - g * nu - y
        J = np.column_stack([-nu, -t[0], -t[1]])
        d = np.linalg.solve(J, -r)
        g += d[0]
        rs += d[1:]
    return rs, g


def test_ray_kernel_knmult_zero_is_the_reduced_tangent():
    """knmult = 0: K₀ = ε j w 𝐍⊗𝐍 + t_n w [N_a ; −M_b] ∂n − t_n w [0 ; n ⊗ ∂M_b] with
    ∂ρ^α = τ^α·(∂x_p − Σ M_b ∂y_b) (FEBio's, co07's second iterate to 7 digits); knmult = 1
    the exact derivative; in between a linear blend."""
    args = _kernel_case()
    Np, dNp, xpn, xs, rs, tri, g, tn, eps, w = args
    m, kp = Np.shape
    k = kp + 4
    fe1, K1 = ray_kernel(*args, stiffness=True, knmult=1.0)
    fe0, K0 = ray_kernel(*args, stiffness=True, knmult=0.0)
    _, Kh = ray_kernel(*args, stiffness=True, knmult=0.5)
    assert np.array_equal(fe0, fe1)
    assert np.allclose(Kh, 0.5 * (K0 + K1))
    geo = ray_geometry(Np, dNp, xpn, xs, rs, tri, g)
    M = geo["M"]
    S = np.concatenate([Np, -M], axis=1)
    # ∂n by finite differences of the primary normal (independent of the kernel's algebra)
    h = 1e-7
    dn = np.zeros((m, 3, k, 3))
    for a in range(kp):
        for c in range(3):
            xq = xpn.copy()
            xq[:, a, c] += h
            n_p = primary_point(xq, Np, dNp)[2]
            xq[:, a, c] -= 2 * h
            n_m = primary_point(xq, Np, dNp)[2]
            dn[:, :, a, c] = (n_p - n_m) / (2 * h)
    dn = dn.reshape(m, 3, 3 * k)
    j, nu = geo["j"], geo["nu"]
    Nv = (S[:, :, None] * nu[:, None, :]).reshape(m, 3 * k)
    expect = ((w * j * eps)[:, None, None] * Nv[:, :, None] * Nv[:, None, :]
              + ((w * tn)[:, None, None, None] * S[:, :, None, None]
                 * dn[:, None]).reshape(m, 3 * k, 3 * k))
    # shape-function term: ∂M_b by finite differences of M_b(ρ) along ∂ρ^α = τ^α·(…)
    for i in range(m):
        tau = G.tangents(xs[i:i + 1], geo["dM"][i:i + 1])[0]
        dual = np.linalg.solve(tau @ tau.T, tau)                     # rows τ^α
        blk = np.zeros((k, 3, 3 * k))
        for col in range(3 * k):
            a, c = divmod(col, 3)
            e = np.zeros(3)
            e[c] = S[i, a]                                           # ∂x_p − Σ M_b ∂y_b
            dr = dual @ e
            Mp = G.shape((rs[i] + h * dr)[None], tri[i:i + 1])[0][0]
            Mm = G.shape((rs[i] - h * dr)[None], tri[i:i + 1])[0][0]
            dMb = (Mp - Mm) / (2 * h)
            blk[kp:, :, col] = -(w[i] * tn[i]) * dMb[:, None] * geo["n"][i][None, :]
        expect[i] += blk.reshape(3 * k, 3 * k)
    assert np.allclose(K0, expect, atol=1e-6 * np.abs(expect).max())
    assert not np.allclose(K0, K1, atol=1e-3 * np.abs(K1).max())


# --------------------------------------------------------------------------- FEBio's numbers
def _first_iterates(name, monkeypatch):
    """febkit's first two iterates of ``name`` (full Newton, line search 1 in both in FEBio's
    log): (R·R, |Δu·R|, Δu·Δu) after the first solve and after the second."""
    import febkit
    from febkit.solver import system as S

    class Stop(BaseException):
        pass

    cap = {}
    orig = S.MechanicsSystem.residual

    def res(self, du):
        R = orig(self, du)
        if not cap:
            cap.update(R=R.copy(), du=du.copy(), sys=self)
            raise Stop
        return R

    monkeypatch.setattr(S.MechanicsSystem, "residual", res)
    model = febkit.read(SHARED / "febio-reference" / "inputs" / f"{name}.feb").to_model()
    model.output.logfile = []
    with pytest.raises(Stop):
        febkit.solve(model)
    sy, R1, du1 = cap["sys"], cap["R"], cap["du"]
    sy.set_base(du1)
    Fd = sy.reform()
    du2 = sy.solve(R1 + Fd)
    R2 = orig(sy, du1 + du2)
    return ((R1 @ R1, abs(du1 @ R1), du1 @ du1), (R2 @ R2, abs(du2 @ R2), du2 @ du2))


def _febio_iterates(name):
    it = pd.read_csv(SHARED / "febio-reference" / "results" / name / "iterations.csv.gz")
    it = it[(it.step == 1)].iloc[:2]
    return [(r.residual_current, r.energy_current, r.disp_current) for r in it.itertuples()]


@needs_shared
@pytest.mark.parametrize("name, rtol2", [("co34", 1e-6), ("co07", 1e-6)])
def test_first_iterates_match_febio(name, rtol2, monkeypatch):
    """co34 (knmult = 1, rigid interface) and co07 (knmult = 0, symmetric storage): both
    two-pass with cylinders, so the auto-penalty of tilted facets decides the first iterate
    (before: co07 35.17 vs FEBio's 30.85) and the tangent the second (co07 with the exact
    tangent: 6.56e-2 vs 3.587463e-2; without the shape-function term 3.587441e-2)."""
    mine = _first_iterates(name, monkeypatch)
    ref = _febio_iterates(name)
    assert np.allclose(mine[0], ref[0], rtol=1e-6, atol=0)
    assert np.allclose(mine[1], ref[1], rtol=rtol2, atol=0)


@needs_shared
def test_residual_vanishes_at_febio_converged_state_co34(monkeypatch):
    """At FEBio's converged final state the contact force balances the internal force:
    R·R 1.3e-6 (5.1e-3 with the true uniaxial modulus in the auto-penalty)."""
    import febkit
    from febkit.solver import system as S

    class Stop(BaseException):
        pass

    cap = {}

    def res(self, du):
        cap["sys"] = self
        raise Stop

    monkeypatch.setattr(S.MechanicsSystem, "residual", res)
    model = febkit.read(SHARED / "febio-reference" / "inputs" / "co34.feb").to_model()
    model.output.logfile = []
    with pytest.raises(Stop):
        febkit.solve(model)
    sy = cap["sys"]
    nd = pd.read_csv(SHARED / "febio-reference" / "results" / "co34" / "nodes.csv.gz")
    last = nd[nd.step == nd.step.max()].sort_values("node")
    u = last[["ux", "uy", "uz"]].to_numpy().ravel()
    R = sy._residual_at(u)[sy.dm.free_index]
    assert R @ R < 1e-5


def test_projection_keeps_a_facet_its_ray_still_meets(monkeypatch):
    """FEBio's kept facet: a point keeps its facet while its ray meets it within search_tol
    (here on a flat plane, where a neighbour gives the same g, the fresh search's tie rule
    would take the lowest facet index); a point whose facet it no longer meets is searched
    for again; without keep_facet every point is searched afresh."""
    from febkit.mechanics.contact.sliding_elastic import SlidingElastic

    X, blocks, prim, sec = two_blocks(pen=0.01, shift=(-0.0613, 0.0))
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-elastic",
                                   {"penalty": 1.0, "search_tol": 0.05})
    ci = make_contact(comp, model, prob)
    p = ci.passes[0]
    ci.update(X, 0)
    fresh = p.facet.copy()
    assert np.all(fresh >= 0)
    xp, nu = ci._normals(p, X)
    # the points within the tolerance of a shared edge: their ray meets two facets
    from febkit.mechanics.contact.search import FacetCloud, ray_search
    cloud = FacetCloud(X[p.M.conn4], p.M.is_tri, X[p.M.nodes])
    alt = fresh.copy()
    for i in range(p.m):
        for f in range(len(p.M.conn4)):
            if f != fresh[i]:
                ff, _, g = ray_search(xp[i:i + 1], nu[i:i + 1], cloud, 0.05, 1.0,
                                      pairs=(np.zeros(1, np.int64), np.array([f])))
                if ff[0] == f:
                    alt[i] = f
    edge = np.nonzero(alt != fresh)[0]
    assert len(edge) >= 2
    far = np.setdiff1d(np.arange(p.m), edge)[:3]
    start = fresh.copy()
    start[edge] = alt[edge]                       # a neighbour the ray also meets
    start[far] = (fresh[far] + 4) % len(p.M.conn4)  # a facet the ray does not meet
    assert np.all(start[far] != fresh[far])
    p.facet = start.copy()
    ci.update(X, 1)
    np.testing.assert_array_equal(p.facet[edge], alt[edge])
    np.testing.assert_array_equal(p.facet[far], fresh[far])
    monkeypatch.setattr(SlidingElastic, "keep_facet", False)
    p.facet = start.copy()
    ci.update(X, 2)
    np.testing.assert_array_equal(p.facet, fresh)


def test_a_retried_increment_starts_from_the_converged_facets():
    """The kept facets are part of the converged state: begin_increment (a retry) restores
    the facets of the last accepted increment, not those of the failed attempt."""
    X, blocks, prim, sec = two_blocks(pen=0.01)
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-elastic", {"penalty": 1.0})
    ci = make_contact(comp, model, prob)
    p = ci.passes[0]
    ci.begin_increment(X, 0.5)
    ci.update(X, 0)
    ci.accept(X)
    converged = p.facet.copy()
    assert np.all(converged >= 0)
    p.facet = np.where(converged > 0, converged - 1, -1)     # the failed attempt's facets
    ci.begin_increment(X, 0.5)
    np.testing.assert_array_equal(p.facet, converged)
