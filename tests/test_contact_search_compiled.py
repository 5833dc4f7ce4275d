"""The compiled ray search (febkit.mechanics.contact._search_numba) against the numpy reference
(search._ray_search_numpy / geometry.ray_intersect): the same facet per point, ρ and g to
round-off, on warped quad4 / tri3 / mixed surfaces, points aimed at edges and vertices, misses
(parallel rays, beyond the radius, facets facing away), given pairs and the radius ≤ 0 ball.
Skipped when numba is not installed.

Ties: where two facets give the same |g| to round-off (coplanar neighbours, a point within the
inside tolerance of their shared edge) the two implementations may pick either; there the pick
of the compiled code must be a valid intersection for the numpy code with the same g."""
import numpy as np
import pytest

from febkit.mechanics.contact import geometry as G
from febkit.mechanics.contact import search as S
from febkit.mechanics.contact.search import FacetCloud

pytestmark = pytest.mark.skipif(not S.compiled_available(), reason="numba unavailable")


def surface(n=6, kind="quad", seed=0, amp=0.15, jitter=0.2, fold=0.0):
    """A perturbed n×n grid on [0, 1]², wavy (amp) or folded along x = 0.5 (fold), as quads,
    split triangles or a mix. Returns xf (nf, 4, 3), is_tri (nf,)."""
    rng = np.random.default_rng(seed)
    xs = np.linspace(0, 1, n + 1)
    P = np.array([[x, y, 0.0] for y in xs for x in xs])
    h = 1.0 / n
    P[:, :2] += rng.uniform(-jitter * h, jitter * h, (len(P), 2))
    P[:, 2] = amp * np.sin(3 * P[:, 0]) * np.cos(2 * P[:, 1]) + fold * np.abs(P[:, 0] - 0.5)
    idx = np.arange(len(P)).reshape(n + 1, n + 1)
    quads = [[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]]
             for j in range(n) for i in range(n)]
    conn, tri = [], []
    for k, (a, b, c, d) in enumerate(quads):
        if kind == "tri" or (kind == "mixed" and k % 3 == 0):
            conn += [[a, b, c, c], [a, c, d, d]]
            tri += [True, True]
        else:
            conn.append([a, b, c, d])
            tri.append(False)
    return P[np.array(conn)], np.array(tri)


def rays(m, seed=1, zr=0.3, spread=0.3):
    """Points above/below the unit square with normals near ∓z (both orientations)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-0.1, 1.1, m), rng.uniform(-0.1, 1.1, m),
                         rng.uniform(-zr, zr, m)])
    nu = np.column_stack([rng.uniform(-spread, spread, (m, 2)), -np.ones(m)])
    nu[rng.uniform(size=m) < 0.3] *= -1.0
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    return x, nu


def both(x, nu, cloud_args, **kw):
    """(numpy result, compiled result) of one search."""
    ref = S._ray_search_numpy(x, nu, FacetCloud(*cloud_args), **kw)
    fast = S._ray_search_compiled(S._STATE["mod"], x, nu, FacetCloud(*cloud_args),
                                  kw.get("tol", 0.01), kw.get("radius", 1.0),
                                  kw.get("facing", True), kw.get("pairs"),
                                  kw.get("strict", False), kw.get("largest", False))
    return ref, fast


#: the search modes: sliding-elastic's (strict intersection, largest gap) and the plain one
MODES = [dict(), dict(strict=True, largest=True), dict(strict=True), dict(largest=True)]


def assert_same(ref, fast, x, nu, cloud_args, tol=0.01, radius=1.0, facing=True,
                max_ties=0.05, strict=False, largest=False):
    fr, rr, gr = ref
    fc, rc, gc = fast
    assert fc.dtype == np.int64 and rc.shape == rr.shape and gc.shape == gr.shape
    np.testing.assert_array_equal(fc >= 0, fr >= 0)
    same = fr == fc
    np.testing.assert_allclose(rc[same], rr[same], rtol=0, atol=1e-13)
    np.testing.assert_allclose(gc[same], gr[same], rtol=0, atol=1e-13)
    assert np.all(rc[fc < 0] == 0) and np.all(gc[fc < 0] == 0)
    tie = np.nonzero(~same)[0]
    assert len(tie) <= max_ties * max(1, (fr >= 0).sum()), f"{len(tie)} different facets"
    if len(tie):
        # a round-off tie: the compiled pick is a valid intersection with the same score
        score = (lambda g: g) if largest else np.abs
        np.testing.assert_allclose(score(gc[tie]), score(gr[tie]), rtol=1e-12, atol=1e-14)
        f2, r2, g2 = S._ray_search_numpy(x, nu, FacetCloud(*cloud_args), tol=tol,
                                         radius=radius, facing=facing,
                                         pairs=(tie, fc[tie]), strict=strict, largest=largest)
        np.testing.assert_array_equal(f2[tie], fc[tie])
        np.testing.assert_allclose(g2[tie], gc[tie], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r2[tie], rc[tie], rtol=0, atol=1e-11)


@pytest.mark.parametrize("mode", range(len(MODES)))
@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_rays_match_numpy(kind, seed, mode):
    cloud = surface(7, kind, seed=seed)
    x, nu = rays(600, seed=10 + seed)
    for kw in (dict(tol=0.01, radius=1.0), dict(tol=0.01, radius=0.1),
               dict(tol=0.2, radius=1.0, facing=False), dict(tol=0.0, radius=0.0)):
        kw.update(MODES[mode])
        ref, fast = both(x, nu, cloud, **kw)
        assert (ref[0] >= 0).sum() > 50            # the test sees hits and misses
        assert (ref[0] < 0).sum() > 20
        assert_same(ref, fast, x, nu, cloud, **{"facing": True, **kw})


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_newton_matches_geometry_ray_intersect(kind):
    """The per-pair Newton against geometry.ray_intersect, far outside facets included."""
    xf, tri = surface(5, kind, seed=3, amp=0.3)
    rng = np.random.default_rng(4)
    m = 3000
    f = rng.integers(0, len(xf), m)
    x = np.column_stack([rng.uniform(-0.5, 1.5, (m, 2)), rng.uniform(-1, 1, m)])
    nu = rng.standard_normal((m, 3))
    nu[::7, 2] = 0.0                                   # rays nearly parallel to the surface
    nu[::11] = [0.0, 0.0, 1.0]
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    rs, g, conv = G.ray_intersect(x, nu, xf[f], tri[f])
    rs2, g2, conv2 = S._STATE["mod"].ray_intersect(x, nu, np.ascontiguousarray(xf[f]), tri[f])
    np.testing.assert_array_equal(conv2, conv)
    assert 0.2 * m < conv.sum() < m                    # converged and failed pairs both occur
    np.testing.assert_allclose(rs2[conv], rs[conv], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g2[conv], g[conv], rtol=0, atol=1e-12)


@pytest.mark.parametrize("facing", [True, False])
@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_strict_newton_matches_geometry(kind, facing):
    """The compiled strict intersection against geometry.ray_intersect_strict on a strongly
    warped surface, where the triangle start misses, Newton is too slow, or both succeed."""
    xf, tri = surface(4, kind, seed=3, amp=1.5)
    rng = np.random.default_rng(5)
    m = 4000
    f = rng.integers(0, len(xf), m)
    x = xf[f].mean(axis=1) + np.column_stack([rng.uniform(-0.2, 0.2, (m, 2)),
                                              rng.uniform(-0.5, 0.5, m)])
    nu = np.column_stack([rng.uniform(-0.6, 0.6, (m, 2)), -np.sign(rng.uniform(-0.3, 1, m))])
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    rs, g, ok = G.ray_intersect_strict(x, nu, xf[f], tri[f], 0.01, facing)
    rs2, g2, ok2 = S._STATE["mod"].ray_intersect(
        x, nu, np.ascontiguousarray(xf[f]), tri[f], True, 0.01, facing)
    np.testing.assert_array_equal(ok2, ok)
    assert 0.05 * m < ok.sum() < 0.95 * m
    if kind == "quad":                         # too slow for the strict test: rejected
        assert (G.ray_intersect_strict(x, nu, xf[f], tri[f], 0.01, facing,
                                       max_corrections=50)[2] & ~ok).sum() > 10
    np.testing.assert_allclose(rs2[ok], rs[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g2[ok], g[ok], rtol=0, atol=1e-12)


def test_edges_and_vertices_of_a_flat_grid_pick_the_lowest_facet():
    """Axis-aligned flat grid, exact arithmetic: points exactly on vertices and edges hit 2–4
    facets with the same g; both implementations take the lowest facet index."""
    n = 4
    xs = np.arange(n + 1, dtype=float)
    P = np.array([[x, y, 0.0] for y in xs for x in xs])
    idx = np.arange(len(P)).reshape(n + 1, n + 1)
    conn = np.array([[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]]
                     for j in range(n) for i in range(n)])
    order = np.random.default_rng(0).permutation(len(conn))  # facet index ≠ position
    cloud = (P[conn[order]], np.zeros(len(conn), bool))
    g = np.array([[x, y] for x in np.arange(0, n + 0.25, 0.5) for y in np.arange(0, n + 0.25, 0.5)])
    x = np.column_stack([g, np.full(len(g), 0.25)])
    nu = np.tile([0.0, 0.0, -1.0], (len(x), 1))
    ref, fast = both(x, nu, cloud, tol=0.01, radius=1.0, facing=False)
    for k in range(3):
        np.testing.assert_array_equal(fast[k], ref[k])
    assert (fast[0] >= 0).all()
    # the lowest index among the facets containing the point
    lo = cloud[0].min(axis=1)[:, :2]
    hi = cloud[0].max(axis=1)[:, :2]
    contains = np.all((g[:, None] >= lo[None] - 1e-12) & (g[:, None] <= hi[None] + 1e-12), axis=2)
    expect = np.array([np.nonzero(c)[0].min() for c in contains])
    np.testing.assert_array_equal(fast[0], expect)
    np.testing.assert_allclose(fast[2], -0.25, rtol=0, atol=1e-15)


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_aimed_at_edges_and_vertices_of_warped_and_folded_surfaces(kind):
    for cloud in (surface(6, kind, seed=5, amp=0.2), surface(6, kind, seed=6, amp=0.0,
                                                              fold=0.6)):
        xf, tri = cloud
        nv = np.where(tri, 3, 4)
        rng = np.random.default_rng(7)
        pts, nus = [], []
        for f in range(len(xf)):
            for a in range(nv[f]):
                b = (a + 1) % nv[f]
                for t in (0.0, 0.5, 1e-9, 1 - 1e-9):       # vertices, mid-edges, next to them
                    y = (1 - t) * xf[f, a] + t * xf[f, b]
                    nu = np.array([*rng.uniform(-0.2, 0.2, 2), -1.0])
                    nu /= np.linalg.norm(nu)
                    pts.append(y + 0.1 * nu * (1 if rng.uniform() < 0.5 else -1))
                    nus.append(nu if rng.uniform() < 0.8 else -nu)
        x, nu = np.array(pts), np.array(nus)
        # (tol > 0: with tol = 0 a point exactly on a vertex is inside or not by round-off)
        for kw in (dict(tol=0.01, radius=1.0), dict(tol=0.05, radius=0.5, facing=False),
                   dict(tol=0.01, radius=1.0, strict=True, largest=True)):
            ref, fast = both(x, nu, cloud, **kw)
            assert (ref[0] >= 0).mean() > 0.3
            assert_same(ref, fast, x, nu, cloud, **{"facing": True, **kw}, max_ties=0.5)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_misses():
    xf, tri = surface(4, "mixed", seed=8, amp=0.0, jitter=0.0)     # the plane z = 0
    m = 40
    rng = np.random.default_rng(9)
    x = np.column_stack([rng.uniform(0.1, 0.9, (m, 2)), np.full(m, 0.5)])
    cases = {
        "parallel": np.tile([1.0, 0.0, 0.0], (m, 1)),
        "facing away": np.tile([0.0, 0.0, 1.0], (m, 1)),   # ν·ν_facet > 0 for x above
        "zero normal": np.zeros((m, 3)),
    }
    for name, nu in cases.items():
        ref, fast = both(x, nu, (xf, tri), tol=0.01, radius=1.0)
        assert (ref[0] < 0).all() and (fast[0] < 0).all(), name
        assert np.all(fast[1] == 0) and np.all(fast[2] == 0)
    down = np.tile([0.0, 0.0, -1.0], (m, 1))
    ref, fast = both(x, down, (xf, tri), tol=0.01, radius=0.4)     # beyond the radius
    assert (ref[0] < 0).all() and (fast[0] < 0).all()
    ref, fast = both(x, down, (xf, tri), tol=0.01, radius=0.6)
    assert (ref[0] >= 0).all() and (fast[0] >= 0).all()
    np.testing.assert_allclose(fast[2], -0.5, rtol=0, atol=1e-14)
    far = x + [5.0, 0.0, 0.0]                                    # outside the surface
    ref, fast = both(far, down, (xf, tri), tol=0.01, radius=0.0)
    assert (ref[0] < 0).all() and (fast[0] < 0).all()
    nan = x.copy()
    nan[::2] = np.nan                          # refused, as by the numpy path's k-d tree
    for search in (S._ray_search_numpy, S.ray_search):
        with pytest.raises(ValueError):
            search(nan, down, FacetCloud(xf, tri), 0.01, 1.0)
    idx = np.arange(m)                         # given pairs: NaN points are misses
    ref, fast = both(nan, down, (xf, tri), tol=0.01, radius=1.0, pairs=(idx, idx % len(xf)))
    assert (fast[0][::2] < 0).all()
    np.testing.assert_array_equal(fast[0], ref[0])


def test_given_pairs_match_numpy():
    """pairs: any order, repeated points, out-of-range pairs refused."""
    cloud = surface(6, "mixed", seed=11)
    x, nu = rays(300, seed=12)
    rng = np.random.default_rng(13)
    k = 3000
    pi = rng.integers(0, len(x), k)
    fi = rng.integers(0, len(cloud[0]), k)
    full_ref = S._ray_search_numpy(x, nu, FacetCloud(*cloud), tol=0.05, radius=1.0)
    hit = np.nonzero(full_ref[0] >= 0)[0]
    pi = np.concatenate([pi, hit, hit])                 # the right facet, twice
    fi = np.concatenate([fi, full_ref[0][hit], full_ref[0][hit]])
    perm = rng.permutation(len(pi))
    pairs = (pi[perm], fi[perm])
    for kw in (dict(tol=0.05, radius=1.0), dict(tol=0.0, radius=0.0, facing=False),
               dict(tol=0.05, radius=1.0, strict=True, largest=True)):
        ref, fast = both(x, nu, cloud, pairs=pairs, **kw)
        assert (ref[0] >= 0).sum() > 100
        assert_same(ref, fast, x, nu, cloud, **{"facing": True, **kw})
    ref, fast = both(x, nu, cloud, pairs=(np.zeros(0, np.int64), np.zeros(0, np.int64)))
    assert (fast[0] < 0).all()
    with pytest.raises(IndexError):
        both(x, nu, cloud, pairs=(np.array([len(x)]), np.array([0])))


@pytest.mark.parametrize("radius", [0.02, 0.3, 5.0, 0.0])
def test_grid_broad_phase_finds_every_candidate(radius, monkeypatch):
    """Small and large balls, fine and coarse grids (cell cap), a flat (one-cell-thick) and a
    curved surface: the same answers as the k-d tree."""
    for cloud in (surface(8, "quad", seed=14, amp=0.0), surface(8, "mixed", seed=15, amp=0.4)):
        x, nu = rays(500, seed=16, zr=0.05 if radius == 0.02 else 0.3)
        for cap in (4, 1, 1000):
            monkeypatch.setattr(S, "_GRID_CELLS_PER_FACET", cap)
            ref, fast = both(x, nu, cloud, tol=0.01, radius=radius)
            assert (ref[0] >= 0).sum() > 20
            assert_same(ref, fast, x, nu, cloud, tol=0.01, radius=radius)


def test_public_ray_search_uses_compiled_path_unless_disabled(monkeypatch):
    cloud = surface(5, "quad", seed=17)
    x, nu = rays(200, seed=18)
    calls = []
    real = S._ray_search_compiled
    monkeypatch.setattr(S, "_ray_search_compiled", lambda *a: calls.append(1) or real(*a))
    out = S.ray_search(x, nu, FacetCloud(*cloud))
    assert calls == [1]
    monkeypatch.setenv("FEBKIT_KERNELS", "numpy")
    out2 = S.ray_search(x, nu, FacetCloud(*cloud))
    assert calls == [1]
    assert_same(out2, out, x, nu, cloud)


def _einsum_adds_three_as_02_1():
    """Whether numpy's einsum sums a length-3 contraction as (p0 + p2) + p1 (x86-64 AVX2
    here), the order the compiled closest-point loop copies."""
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((4000, 3)), rng.standard_normal((4000, 3))
    p = a * b
    return np.array_equal(np.einsum("...i,...i->...", a, b), (p[:, 0] + p[:, 2]) + p[:, 1])


def random_pairs(rng, m, tri_frac, far):
    """m points about ``far`` from m randomly warped unit facets (a fraction ``tri_frac`` of
    them triangles): x (m, 3), xf (m, 4, 3), is_tri (m,)."""
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    xf = base[None] + 0.3 * rng.standard_normal((m, 4, 3))
    tri = rng.random(m) < tri_frac
    xf[tri, 3] = xf[tri, 2]
    return xf.mean(axis=1) + far * rng.standard_normal((m, 3)), xf, tri


@pytest.mark.parametrize("tri_frac,far", [(0.0, 0.3), (0.0, 3.0), (0.4, 0.3), (1.0, 1.0)])
@pytest.mark.parametrize("start", ["centre", "given"])
def test_closest_point_matches_the_numpy_reference(tri_frac, far, start):
    """geometry.closest_point (compiled, point by point) against closest_point_reference
    (numpy, vectorised): the same converged flags and the same ρ — bit for bit where numpy's
    einsum adds in the order the compiled loop copies, including points far off the facet
    whose Newton wanders for 30 iterations without converging."""
    rng = np.random.default_rng(int(10 * tri_frac + far))
    m = 3000
    x, xf, tri = random_pairs(rng, m, tri_frac, far)
    rs0 = None if start == "centre" else rng.uniform(-1, 1, (m, 2))
    rs, conv = G.closest_point(x, xf, tri, rs0)
    rr, cr = G.closest_point_reference(x, xf, tri, rs0)
    if far >= 1.0 and tri_frac < 1.0:
        assert 0.5 < cr.mean() < 1.0               # some Newton runs never settle
    if _einsum_adds_three_as_02_1():
        assert np.array_equal(conv, cr)
        assert np.array_equal(rs, rr)
    else:
        both = conv & cr
        assert both.mean() > 0.95 * cr.mean()
        np.testing.assert_allclose(rs[both], rr[both], atol=1e-10)


def test_closest_point_uses_compiled_path_unless_disabled(monkeypatch):
    calls = []
    real = G.closest_point_reference
    monkeypatch.setattr(G, "closest_point_reference", lambda *a: calls.append(1) or real(*a))
    xf = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.2]]])
    x = np.array([[0.3, 0.6, 0.5]])
    rs, conv = G.closest_point(x, xf, np.zeros(1, bool))
    assert calls == [] and conv[0]
    monkeypatch.setenv("FEBKIT_KERNELS", "numpy")
    rs2, conv2 = G.closest_point(x, xf, np.zeros(1, bool))
    assert calls == [1] and conv2[0]
    np.testing.assert_allclose(rs2, rs, atol=1e-14)


@pytest.mark.parametrize("tri_frac,far", [(0.0, 0.3), (0.0, 3.0), (0.4, 0.3), (1.0, 1.0),
                                          (0.5, 0.05)])
def test_closest_point_on_facet_matches_the_numpy_reference(tri_frac, far):
    """geometry.closest_point_on_facet (compiled edge and vertex fall-backs) against its numpy
    reference: the same ρ, point and distance — bit for bit where numpy's einsum adds in the
    order the compiled loop copies. Points near (far = 0.05) and far off the facets, quads
    and triangles, so that interior, edge and vertex answers all occur."""
    m = 3000
    x, xf, tri = random_pairs(np.random.default_rng(int(10 * tri_frac + 7 * far)), m,
                              tri_frac, far)
    rs, q, d = G.closest_point_on_facet(x, xf, tri)
    rr, qr, dr = G.closest_point_on_facet_reference(x, xf, tri)
    interior = G.inside(rr, tri, 1e-12) & (np.abs(rr).max(axis=1) < 0.999)
    assert 0 < interior.sum() < m                       # both kinds of answer occur
    if _einsum_adds_three_as_02_1():
        assert np.array_equal(rs, rr) and np.array_equal(q, qr) and np.array_equal(d, dr)
    else:
        np.testing.assert_allclose(d, dr, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(q, qr, atol=1e-12)


def test_closest_point_on_facet_uses_compiled_path_unless_disabled(monkeypatch):
    calls = []
    real = G.closest_point_on_facet_reference
    monkeypatch.setattr(G, "closest_point_on_facet_reference",
                        lambda *a: calls.append(1) or real(*a))
    xf = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.2]]] * 2)
    x = np.array([[0.3, 0.6, 0.5], [2.0, 0.5, 0.0]])          # inside; beyond edge 1-2
    rs, q, d = G.closest_point_on_facet(x, xf, np.zeros(2, bool))
    assert calls == []
    np.testing.assert_allclose(rs[1], [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(d[1], 1.0, atol=1e-15)
    monkeypatch.setenv("FEBKIT_KERNELS", "numpy")
    rs2, q2, d2 = G.closest_point_on_facet(x, xf, np.zeros(2, bool))
    assert calls == [1]
    np.testing.assert_allclose(rs2, rs, atol=1e-14)
    np.testing.assert_allclose(d2, d, atol=1e-14)
