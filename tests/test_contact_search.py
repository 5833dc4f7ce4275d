"""Contact geometry and search: projections against closed forms and brute force."""
import numpy as np
import pytest

from febkit.mechanics.contact import geometry as G
from febkit.mechanics.contact.search import (FacetCloud, closest_point_search, nearest_on_surface,
                                             ray_search)


def wavy_surface(n=6, tri=False, seed=0, amp=0.15):
    """A perturbed n×n grid on [0, 1]² with a wavy height, as quads or split triangles."""
    rng = np.random.default_rng(seed)
    xs = np.linspace(0, 1, n + 1)
    P = np.array([[x, y, 0.0] for y in xs for x in xs])
    h = 1.0 / n
    P[:, :2] += rng.uniform(-0.2 * h, 0.2 * h, (len(P), 2))
    P[:, 2] = amp * np.sin(3 * P[:, 0]) * np.cos(2 * P[:, 1])
    idx = np.arange(len(P)).reshape(n + 1, n + 1)
    quads = np.array([[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]]
                      for j in range(n) for i in range(n)])
    if not tri:
        return P, quads, np.zeros(len(quads), bool)
    t = np.array([f for a, b, c, d in quads for f in ([a, b, c, c], [a, c, d, d])])
    return P, t, np.ones(len(t), bool)


def random_points(m, seed=1, zr=0.3):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.1, 1.1, m), rng.uniform(-0.1, 1.1, m),
                            rng.uniform(-zr, zr, m)])


def test_shape_partition_of_unity_and_derivatives():
    rng = np.random.default_rng(0)
    rs = rng.uniform(-1, 1, (50, 2))
    for tri in (False, True):
        t = np.full(50, tri)
        N, dN, d2N = G.shape(rs, t)
        assert np.allclose(N.sum(1), 1)
        assert np.allclose(dN.sum(1), 0)
        h = 1e-6
        for a in range(2):
            e = np.zeros(2)
            e[a] = h
            Np, _, _ = G.shape(rs + e, t)
            Nm, _, _ = G.shape(rs - e, t)
            assert np.allclose((Np - Nm) / (2 * h), dN[:, :, a], atol=1e-8)
        if tri:
            assert np.all(N[:, 3] == 0) and np.all(d2N == 0)


def test_closest_point_on_flat_facets_is_exact():
    rng = np.random.default_rng(3)
    m = 40
    xf = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float)[None].repeat(m, 0)
    x = np.column_stack([rng.uniform(0, 2, m), rng.uniform(0, 1, m), rng.uniform(-1, 1, m)])
    rs, conv = G.closest_point(x, xf, np.zeros(m, bool))
    assert conv.all()
    assert np.allclose(rs[:, 0], x[:, 0] - 1) and np.allclose(rs[:, 1], 2 * x[:, 1] - 1)
    nu = np.array([0.0, 0.0, 1.0])[None].repeat(m, 0)
    rs2, g, ok = G.ray_intersect(x, nu, xf, np.zeros(m, bool))
    assert ok.all() and np.allclose(g, x[:, 2]) and np.allclose(rs2, rs)


@pytest.mark.parametrize("tri", [False, True])
def test_closest_point_search_matches_brute_force(tri):
    P, conn, is_tri = wavy_surface(tri=tri)
    xf = P[conn]
    cloud = FacetCloud(xf, is_tri, P)
    pts = random_points(300)
    facet, rs, dist = closest_point_search(pts, cloud, tol=0.01)
    # brute force over all facets
    m, nf = len(pts), len(conn)
    pi = np.repeat(np.arange(m), nf)
    fi = np.tile(np.arange(nf), m)
    brs, conv = G.closest_point(pts[pi], xf[fi], is_tri[fi])
    N, _, _ = G.shape(brs, is_tri[fi])
    d = np.linalg.norm(pts[pi] - G.surface_point(xf[fi], N), axis=1)
    d = np.where(conv & G.inside(brs, is_tri[fi], 0.01), d, np.inf).reshape(m, nf)
    best = d.min(1)
    found = np.isfinite(best)
    assert np.array_equal(found, facet >= 0)
    assert np.allclose(dist[found], best[found], atol=1e-12)


@pytest.mark.parametrize("tri", [False, True])
def test_nearest_on_surface_matches_brute_force(tri):
    P, conn, is_tri = wavy_surface(tri=tri, seed=4)
    xf = P[conn]
    cloud = FacetCloud(xf, is_tri, P)
    pts = random_points(200, seed=5, zr=0.5)
    f, rs, q, d = nearest_on_surface(pts, cloud)
    m, nf = len(pts), len(conn)
    pi = np.repeat(np.arange(m), nf)
    fi = np.tile(np.arange(nf), m)
    _, _, bd = G.closest_point_on_facet(pts[pi], xf[fi], is_tri[fi])
    assert np.allclose(d, bd.reshape(m, nf).min(1), atol=1e-10)
    # the returned point is on the returned facet
    N, _, _ = G.shape(rs, is_tri[f])
    assert np.allclose(G.surface_point(xf[f], N), q)
    assert np.all(G.inside(rs, is_tri[f], 1e-9))


def _brute_force_rays(tri, seed, m, spread, strict, largest, R=0.4, tol=0.01):
    """ray_search on a wavy surface next to the best of all (point, facet) pairs. Returns
    (surface, points, normals, search result, best score per point)."""
    P, conn, is_tri = wavy_surface(tri=tri, seed=6)
    xf = P[conn]
    cloud = FacetCloud(xf, is_tri, P)
    rng = np.random.default_rng(seed)
    pts = random_points(m, seed=seed + 1, zr=0.2 if m < 300 else 0.3)
    nu = np.column_stack([rng.uniform(-spread, spread, (m, 2)), -np.ones(m)])
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    res = ray_search(pts, nu, cloud, tol=tol, radius=R, strict=strict,
                     pick="largest_gap" if largest else "nearest")
    nf = len(conn)
    pi = np.repeat(np.arange(m), nf)
    fi = np.tile(np.arange(nf), m)
    intersect = G.ray_intersect_strict if strict else G.ray_intersect
    args = (tol,) if strict else ()
    brs, bg, ok = intersect(pts[pi], nu[pi], xf[fi], is_tri[fi], *args)
    _, dN, _ = G.shape(brs, is_tri[fi])
    ns, _ = G.normal(G.tangents(xf[fi], dN))
    ok &= (G.inside(brs, is_tri[fi], tol) & (np.abs(bg) <= R)
           & (np.einsum("ni,ni->n", ns, nu[pi]) < 0))
    best = np.where(ok, -bg if largest else np.abs(bg), np.inf).reshape(m, nf).min(1)
    return (xf, is_tri), pts, nu, res, best


@pytest.mark.parametrize("tri", [False, True])
def test_ray_search_matches_brute_force(tri):
    (xf, is_tri), pts, nu, (facet, rs, g), best = _brute_force_rays(tri, 7, 200, 0.3,
                                                                     False, False)
    found = np.isfinite(best)
    assert np.array_equal(found, facet >= 0)
    assert np.allclose(np.abs(g[found]), best[found], atol=1e-12)
    # the intersection lies on the ray
    N, _, _ = G.shape(rs[found], is_tri[facet[found]])
    q = G.surface_point(xf[facet[found]], N)
    assert np.allclose(pts[found] - g[found, None] * nu[found], q, atol=1e-10)


@pytest.mark.parametrize("tri", [False, True])
def test_ray_search_largest_gap_strict_matches_brute_force(tri):
    """sliding-elastic's FEBio search (strict intersection, largest gap) against all pairs."""
    _, _, _, (facet, rs, g), best = _brute_force_rays(tri, 9, 300, 0.5, True, True)
    found = np.isfinite(best)
    assert found.sum() > 100 and (~found).sum() > 10
    assert np.array_equal(found, facet >= 0)
    assert np.allclose(g[found], -best[found], rtol=0, atol=1e-12)


def _stacked_planes():
    """Two unit squares facing +z, at z = 0 (facet 0) and z = −0.3 (facet 1)."""
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    return FacetCloud(np.stack([sq, sq - [0, 0, 0.3]]), np.zeros(2, bool))


@pytest.mark.parametrize("kernels", ["numpy", "default"])
def test_ray_search_pick_nearest_or_largest_gap(kernels, monkeypatch):
    """A ray down through both planes from z = −0.2: g = 0.2 on the upper one (penetrated),
    −0.1 on the lower one. The nearest |g| is the lower one, the largest gap the upper one;
    from z = 0.1 (g = −0.1, −0.4) both rules take the upper one."""
    if kernels == "numpy":
        monkeypatch.setattr("febkit.mechanics.contact.search.compiled_available", lambda: False)
    cloud = _stacked_planes()
    x = np.array([[0.5, 0.5, -0.2], [0.3, 0.6, 0.1]])
    nu = np.tile([0.0, 0.0, -1.0], (2, 1))
    f, _, g = ray_search(x, nu, cloud, 0.01, 1.0)
    assert f.tolist() == [1, 0] and np.allclose(g, [-0.1, -0.1])
    for strict in (False, True):
        f, rs, g = ray_search(x, nu, cloud, 0.01, 1.0, pick="largest_gap", strict=strict)
        assert f.tolist() == [0, 0] and np.allclose(g, [0.2, -0.1], rtol=0, atol=1e-15)
        assert np.allclose(rs, [[0.0, 0.0], [-0.4, 0.2]], rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="pick must be one of nearest, largest_gap"):
        ray_search(x, nu, cloud, 0.01, 1.0, pick="deepest")


def test_strict_intersection_rejects_slow_newton_on_a_warped_quad():
    """A quad with one corner lifted by 4 (strongly warped): rays that meet it where the
    bilinear intersection needs more than 4 Newton corrections from the triangle start are
    rejected by the strict test although the plain Newton finds an inside intersection; the
    accepted ones agree with the plain Newton's."""
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 4.0], [0, 1, 0]])
    rng = np.random.default_rng(0)
    m = 4000
    x = np.column_stack([rng.uniform(0, 1, (m, 2)), np.full(m, 3.0)])
    nu = np.column_stack([rng.uniform(-0.5, 0.5, (m, 2)), np.ones(m)])
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    xf = np.repeat(X[None], m, 0)
    tri = np.zeros(m, bool)
    rs4, g4, ok4 = G.ray_intersect_strict(x, nu, xf, tri, 0.01, facing=False)
    rs50, g50, ok50 = G.ray_intersect_strict(x, nu, xf, tri, 0.01, facing=False,
                                             max_corrections=50)
    assert not np.any(ok4 & ~ok50)
    slow = np.nonzero(ok50 & ~ok4 & G.inside(rs50, tri, 0.01))[0]
    assert 20 < len(slow) < 0.1 * m
    rs, g, conv = G.ray_intersect(x, nu, xf, tri)
    # (a line can meet a warped bilinear patch twice: the plain Newton from the centre may
    # find the other intersection)
    plain = conv[slow] & G.inside(rs[slow], tri[slow], 0.01)
    assert plain.mean() > 0.5
    assert np.mean(np.abs(g[slow] - g50[slow]) < 1e-10) > 0.5
    slow = slow[plain]
    same = ok4 & conv & (np.abs(g - g4) < 1e-6)
    assert same.sum() > 0.9 * ok4.sum() > 300
    np.testing.assert_allclose(rs4[same], rs[same], rtol=0, atol=1e-11)
    # through the search: the slow points find no facet in strict mode only
    cloud = FacetCloud(X[None], np.zeros(1, bool))
    pairs = (np.arange(len(slow)), np.zeros(len(slow), np.int64))
    f_plain, _, _ = ray_search(x[slow], nu[slow], cloud, 0.01, 10.0, facing=False, pairs=pairs)
    f_strict, _, _ = ray_search(x[slow], nu[slow], cloud, 0.01, 10.0, facing=False,
                                pairs=pairs, strict=True)
    assert np.all(f_plain == 0) and np.all(f_strict == -1)


@pytest.mark.parametrize("tri", [False, True])
def test_strict_intersection_equals_plain_on_flat_facets(tri):
    """On planar facets the triangle start is the intersection: strict and plain searches agree
    (facets and gaps), edge neighbourhoods within the tolerance included."""
    P, conn, is_tri = wavy_surface(tri=tri, seed=3)
    P[:, 2] = 0.0
    cloud = FacetCloud(P[conn], is_tri, P)
    rng = np.random.default_rng(4)
    pts = random_points(500, seed=5, zr=0.2)
    nu = np.column_stack([rng.uniform(-0.3, 0.3, (500, 2)), -np.ones(500)])
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    a = ray_search(pts, nu, cloud, 0.01, 1.0)
    b = ray_search(pts, nu, cloud, 0.01, 1.0, strict=True)
    assert (a[0] >= 0).sum() > 200
    np.testing.assert_array_equal(b[0] >= 0, a[0] >= 0)
    np.testing.assert_allclose(b[2], a[2], rtol=0, atol=1e-13)


@pytest.mark.parametrize("kernels", ["numpy", "default"])
def test_ray_search_finds_intersections_at_the_tolerance_corner_of_a_triangle(kernels,
                                                                              monkeypatch):
    """Beyond a vertex a triangle's tolerance region reaches (1 + 3 tol) times the vertex's
    distance from the centroid (ρ = (−tol, −tol)); the pre-filter must keep such candidates
    (the bound 1 + 2 tol did not)."""
    if kernels == "numpy":
        monkeypatch.setattr("febkit.mechanics.contact.search.compiled_available", lambda: False)
    tol = 0.2
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]])
    c = v.mean(axis=0)
    cloud = FacetCloud(np.concatenate([v, v[2:]])[None], np.ones(1, bool))
    y = c + (1 + 3 * tol - 1e-6) * (v[0] - c)          # just inside the tolerance region
    x = (y + [0.0, 0.0, 0.1])[None]
    nu = np.array([[0.0, 0.0, -1.0]])
    for strict in (False, True):
        f, rs, g = ray_search(x, nu, cloud, tol, 1.0, strict=strict)
        assert f[0] == 0 and np.isclose(g[0], -0.1)
        np.testing.assert_allclose(rs[0], [-tol, -tol], atol=1e-5)
    out = (c + (1 + 3 * tol + 1e-3) * (v[0] - c) + [0.0, 0.0, 0.1])[None]
    assert ray_search(out, nu, cloud, tol, 1.0)[0][0] == -1
