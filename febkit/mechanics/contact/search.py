"""Contact search: broad phase with ``scipy.spatial.cKDTree``, narrow phase vectorised.

Broad phase: a k-d tree over the secondary facets' centroids. Every facet lies inside the ball
of radius ``R_f`` (largest centroid–vertex distance over the facets) about its centroid, so a
facet within distance d of a point has its centroid within d + R_f; querying that radius is
exact (no facet that could be the answer is missed).

* Closest point: d is bounded by the distance to the nearest secondary *node* (k-d tree over
  nodes), so the candidates are the facets whose centroids lie within d_node + R_f. Points
  farther than ``max_dist`` (if given) from every node are not searched.
* Ray projection: candidates within ``radius`` + R_f.

Narrow phase: all point–candidate pairs are projected at once (:mod:`.geometry`) and the best
pair per point is picked with one lexicographic sort.

:func:`ray_search` (sliding-elastic, tied-elastic) has a compiled path
(:mod:`._search_numba`: a uniform grid instead of the k-d tree, then pre-filter, Newton and the
choice per point in one loop, in parallel over the points) used when numba is importable and
``FEBKIT_KERNELS`` does not say ``numpy``; it finds the same facets as the numpy path with ρ
and g equal to round-off (tests/test_contact_search_compiled.py) — except where the choice
itself is decided by round-off: two facets with the same |g| to the last bits (coplanar
neighbours, a point within the inside tolerance of their shared edge, where either is right),
or an intersection exactly on the inside-tolerance boundary.
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from . import geometry as G

__all__ = ["FacetCloud", "closest_point_search", "ray_search", "nearest_on_surface",
           "compiled_available", "compiled_module"]

_STATE = {"tried": False, "mod": None}


def compiled_available() -> bool:
    """True if the compiled ray search (numba) is used: numba importable and the kernels not
    disabled with ``FEBKIT_KERNELS=numpy`` (as :func:`febkit.mechanics.kernels.available`)."""
    from .. import kernels

    if not kernels._wanted():
        return False
    if not _STATE["tried"]:
        _STATE["tried"] = True
        _STATE["mod"] = kernels.load_compiled(_build, "compiled contact search")
    return _STATE["mod"] is not None


def compiled_module():
    """The compiled search module (:mod:`._search_numba`) when :func:`compiled_available`,
    else None."""
    return _STATE["mod"] if compiled_available() else None


def _build():
    from .. import kernels
    from . import _search_numba as nb

    kernels.set_threads()
    _smoke(nb)
    return nb


def _smoke(nb):
    xf = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]])
    cloud = FacetCloud(xf, np.zeros(1, dtype=bool))
    p = np.array([[0.5, 0.5, 0.1]])
    n = np.array([[0.0, 0.0, -1.0]])
    for pairs in (None, (np.zeros(1, np.int64), np.zeros(1, np.int64))):
        f, rs, g = _ray_search_compiled(nb, p, n, cloud, 0.01, 1.0, False, pairs)
        if f[0] != 0 or abs(g[0] + 0.1) > 1e-12:
            raise RuntimeError("compiled ray search gives a wrong answer")
    rs, conv = np.zeros((1, 2)), np.zeros(1, dtype=bool)
    nb.closest_point_pairs(np.array([[0.25, 0.75, 0.3]]), xf, np.zeros(1, dtype=bool), rs,
                           1e-12, 30, conv)
    if not conv[0] or abs(rs[0, 0] + 0.5) > 1e-12 or abs(rs[0, 1] - 0.5) > 1e-12:
        raise RuntimeError("compiled closest-point projection gives a wrong answer")


class FacetCloud:
    """Current geometry of a facet set for searching: xf (nf, 4, 3), is_tri (nf,)."""

    def __init__(self, xf: np.ndarray, is_tri: np.ndarray, nodes_x: np.ndarray | None = None):
        self.xf = np.asarray(xf, dtype=float)
        self.is_tri = np.asarray(is_tri, dtype=bool)
        nv = np.where(self.is_tri, 3, 4)
        # centroid of the vertices (tri slot 3 repeats node 2 → exclude it)
        w = np.ones(self.xf.shape[:2])
        w[self.is_tri, 3] = 0.0
        self.centroids = np.einsum("fb,fbi->fi", w, self.xf) / nv[:, None]
        d = np.linalg.norm(self.xf - self.centroids[:, None, :], axis=-1)
        self.radii = d.max(axis=1) if len(d) else np.zeros(0)     # per-facet bounding radius
        self.Rf = float(d.max()) if len(d) else 0.0
        self._nodes_x = nodes_x
        self._trees = {}

    @property
    def tree(self):
        """k-d tree of the facet centroids (None without facets), built on first use."""
        if "c" not in self._trees:
            self._trees["c"] = cKDTree(self.centroids) if len(self.centroids) else None
        return self._trees["c"]

    @property
    def node_tree(self):
        """k-d tree of the nodes (``nodes_x``, else the facet vertices), built on first use."""
        if "n" not in self._trees:
            nx = self.xf.reshape(-1, 3) if self._nodes_x is None else self._nodes_x
            self._trees["n"] = cKDTree(nx) if len(nx) else None
        return self._trees["n"]

    def __len__(self):
        return len(self.xf)

    def ball(self, points: np.ndarray, radius) -> tuple[np.ndarray, np.ndarray]:
        """All (point, facet) pairs with the facet centroid within ``radius`` (scalar or (m,))."""
        points = np.asarray(points, dtype=float)
        if self.tree is None or len(points) == 0:
            z = np.zeros(0, dtype=np.int64)
            return z, z
        r = np.broadcast_to(np.asarray(radius, dtype=float), (len(points),))
        ok = np.isfinite(r) & (r >= 0)
        idx = np.nonzero(ok)[0]
        if len(idx) == 0:
            z = np.zeros(0, dtype=np.int64)
            return z, z
        lists = self.tree.query_ball_point(points[idx], r[idx])
        lens = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
        pi = np.repeat(idx, lens)
        fi = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64,
                         count=int(lens.sum()))
        return pi, fi


def _pick(pi: np.ndarray, score: np.ndarray, m: int) -> np.ndarray:
    """Index into the pair arrays of the lowest finite score per point (−1 if none)."""
    best = np.full(m, -1, dtype=np.int64)
    ok = np.isfinite(score)
    if not np.any(ok):
        return best
    k = np.nonzero(ok)[0]
    order = k[np.lexsort((score[k], pi[k]))]
    first = np.ones(len(order), dtype=bool)
    first[1:] = pi[order][1:] != pi[order][:-1]
    best[pi[order[first]]] = order[first]
    return best


def closest_point_search(points: np.ndarray, cloud: FacetCloud, tol: float = 0.01,
                         max_dist: float | None = None, pairs=None):
    """Closest-point projection of points onto a facet set, FEBio style.

    Every candidate facet is projected on (Newton on its extended bilinear patch); a projection
    counts if it lies inside the facet within ``tol`` in natural coordinates
    (:func:`geometry.inside`). Among those the facet with the smallest distance |x − y(ρ)|
    wins. ``pairs`` = (point idx, facet idx) restricts the candidates (used when segments are
    not updated). Returns facet (m,) (−1: not projected), ρ (m, 2), distance (m,).
    """
    points = np.asarray(points, dtype=float)
    m = len(points)
    facet = np.full(m, -1, dtype=np.int64)
    rs = np.zeros((m, 2))
    dist = np.full(m, np.inf)
    if m == 0 or len(cloud) == 0:
        return facet, rs, dist
    if pairs is None:
        dn, _ = cloud.node_tree.query(points)
        r = dn + cloud.Rf * (1 + 1e-9) + 1e-12
        if max_dist is not None and max_dist > 0:
            r = np.where(dn <= max_dist, r, -1.0)
        pi, fi = cloud.ball(points, r)
    else:
        pi, fi = pairs
    if len(pi) == 0:
        return facet, rs, dist
    xp = points[pi]
    xf = cloud.xf[fi]
    tri = cloud.is_tri[fi]
    prs, conv = G.closest_point(xp, xf, tri)
    N, _, _ = G.shape(prs, tri)
    y = G.surface_point(xf, N)
    d = np.linalg.norm(xp - y, axis=-1)
    score = np.where(conv & G.inside(prs, tri, tol), d, np.inf)
    best = _pick(pi, score, m)
    hit = best >= 0
    facet[hit] = fi[best[hit]]
    rs[hit] = prs[best[hit]]
    dist[hit] = d[best[hit]]
    return facet, rs, dist


def nearest_on_surface(points: np.ndarray, cloud: FacetCloud):
    """The true closest point of the facet set to each point (restricted to the facets, edge and
    vertex fall-backs). Returns facet (m,), ρ (m, 2), point (m, 3), distance (m,)."""
    points = np.asarray(points, dtype=float)
    m = len(points)
    dn, _ = cloud.node_tree.query(points)
    pi, fi = cloud.ball(points, dn + cloud.Rf * (1 + 1e-9) + 1e-12)
    prs, q, d = G.closest_point_on_facet(points[pi], cloud.xf[fi], cloud.is_tri[fi])
    best = _pick(pi, d, m)
    return fi[best], prs[best], q[best], d[best]


def ray_search(points: np.ndarray, normals: np.ndarray, cloud: FacetCloud, tol: float = 0.01,
               radius: float = 1.0, facing: bool = True, pairs=None, pick: str = "nearest",
               strict: bool = False):
    """Projection of points along their normals onto a facet set (sliding-elastic's normal
    projection). The line x − g ν is intersected with every candidate facet; an intersection
    counts if it is inside the facet within ``tol``, |g| ≤ ``radius`` (when radius > 0) and —
    with ``facing`` — the facet faces the point (ν·ν_facet < 0). With ``pick="nearest"`` the
    one with the smallest |g| wins, with ``pick="largest_gap"`` the one with the largest g
    (the deepest penetration; ties: the lowest facet index; with ``pairs``, the first pair).
    ``strict`` uses :func:`.geometry.ray_intersect_strict` (a facet is met only if the line
    meets one of its planar triangles and Newton settles within 4 corrections) instead of
    :func:`.geometry.ray_intersect`. Returns facet (m,) (−1: none), ρ (m, 2), g (m,).

    Candidates: the facets whose centroid lies within ``radius`` + R_f of the point (radius
    ≤ 0: within the nearest node's distance + R_f), or the given ``pairs`` = (point idx, facet
    idx). Compiled (:mod:`._search_numba`) when :func:`compiled_available`, else numpy.
    """
    points = np.asarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if pick not in _PICKS:
        raise ValueError(f"ray_search: pick must be one of {', '.join(_PICKS)}, not {pick!r}")
    largest = pick == "largest_gap"
    if len(points) and len(cloud) and compiled_available():
        return _ray_search_compiled(_STATE["mod"], points, normals, cloud, tol, radius, facing,
                                    pairs, bool(strict), largest)
    return _ray_search_numpy(points, normals, cloud, tol, radius, facing, pairs, bool(strict),
                             largest)


_PICKS = ("nearest", "largest_gap")


def _prefilter_factor(tol):
    """A point y(ρ) of a facet with ρ inside within ``tol`` lies within this factor times the
    facet's bounding radius of its centroid: y − c = Σ N_a (y_a − c) and Σ |N_a| ≤ 1 + 4 tol
    (triangles: two coordinates down to −tol; quads: (1 + tol)²)."""
    return 1.0 + 4.0 * max(tol, 0.0)


def _ray_radius(points, cloud, radius):
    """The broad phase's ball radius about each point (scalar or (m,))."""
    if radius and radius > 0:
        return radius + cloud.Rf * (1 + 1e-9) + 1e-12
    dn, _ = cloud.node_tree.query(points)
    return dn + cloud.Rf * (1 + 1e-9) + 1e-12


#: grid cells per facet at most (coarser cells when the ball radius is small)
_GRID_CELLS_PER_FACET = 4


def _grid(cloud, rad):
    """Cell size and cells per axis of the broad-phase grid for ball radii ``rad`` (m,): cells
    as wide as the median radius, coarsened until there are at most
    ``_GRID_CELLS_PER_FACET`` cells per facet (+ 64)."""
    c = cloud.centroids
    ext = c.max(axis=0) - c.min(axis=0)
    ok = rad[np.isfinite(rad) & (rad >= 0)]
    h = float(np.median(ok)) if len(ok) else 1.0
    big = float(ext.max())
    if not np.isfinite(h) or h <= 0:
        h = big if big > 0 else 1.0
    h = max(h, big * 1e-6, 1e-300)
    cap = _GRID_CELLS_PER_FACET * len(c) + 64
    while True:
        dims = (np.floor(ext / h) + 1).astype(np.int64)
        if int(np.prod(dims)) <= cap:
            return h, dims
        h *= 1.5


def _ray_search_compiled(nb, points, normals, cloud, tol, radius, facing, pairs, strict=False,
                         largest=False):
    """:func:`ray_search` with the compiled module ``nb`` (:mod:`._search_numba`)."""
    m = len(points)
    facet = np.empty(m, dtype=np.int64)
    rs = np.empty((m, 2))
    gap = np.empty(m)
    c = np.ascontiguousarray
    xf = c(cloud.xf, dtype=np.float64)
    tri = c(cloud.is_tri, dtype=np.bool_)
    cen = c(cloud.centroids, dtype=np.float64)
    radii = c(cloud.radii, dtype=np.float64)
    pts = c(points, dtype=np.float64)
    nrm = c(normals, dtype=np.float64)
    use_radius = bool(radius and radius > 0)
    rad_g = float(radius) if use_radius else 0.0
    thr_a = _prefilter_factor(tol)
    thr_b = 1 + 1e-9
    if pairs is None:
        if not np.isfinite(pts).all():         # as the k-d tree of the numpy path
            raise ValueError("ray_search: points must be finite, check for nan or inf values")
        rad = np.ascontiguousarray(np.broadcast_to(
            np.asarray(_ray_radius(points, cloud, radius), dtype=float), (m,)))
        h, dims = _grid(cloud, rad)
        lo, start, order = nb.build_grid(cen, h, dims)
        nb.ray_search_grid(pts, nrm, xf, tri, cen, radii, rad, float(tol), thr_a, thr_b,
                           use_radius, rad_g, bool(facing), strict, largest, lo, h, dims,
                           start, order, facet, rs, gap)
    else:
        pi = c(pairs[0], dtype=np.int64)
        fi = c(pairs[1], dtype=np.int64)
        if pi.shape != fi.shape or pi.ndim != 1:
            raise ValueError("ray_search: pairs must be two index arrays of one length")
        if len(pi) and (pi.min() < -m or pi.max() >= m or fi.min() < -len(cloud)
                        or fi.max() >= len(cloud)):
            raise IndexError("ray_search: pair index out of range")
        pi = np.where(pi < 0, pi + m, pi)
        fi = np.where(fi < 0, fi + len(cloud), fi)
        nb.ray_search_pairs(pts, nrm, xf, tri, cen, radii, pi, fi, float(tol), thr_a, thr_b,
                            use_radius, rad_g, bool(facing), strict, largest, facet, rs, gap)
    return facet, rs, gap


def _ray_search_numpy(points, normals, cloud, tol=0.01, radius=1.0, facing=True, pairs=None,
                      strict=False, largest=False):
    """The numpy reference of :func:`ray_search` (k-d tree ball, vectorised narrow phase)."""
    points = np.asarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    m = len(points)
    facet = np.full(m, -1, dtype=np.int64)
    rs = np.zeros((m, 2))
    gap = np.zeros(m)
    if m == 0 or len(cloud) == 0:
        return facet, rs, gap
    if pairs is None:
        pi, fi = cloud.ball(points, _ray_radius(points, cloud, radius))
    else:
        pi, fi = pairs
    if len(pi) == 0:
        return facet, rs, gap
    # exact pre-filter: the line x + s ν can only meet a facet if it passes within the facet's
    # bounding radius (widened by the inside tolerance) of its centroid
    nun = normals[pi] / np.linalg.norm(normals[pi], axis=1, keepdims=True)
    dline = np.linalg.norm(np.cross(cloud.centroids[fi] - points[pi], nun), axis=1)
    near = dline <= cloud.radii[fi] * _prefilter_factor(tol) * (1 + 1e-9) + 1e-12
    pi, fi = pi[near], fi[near]
    if len(pi) == 0:
        return facet, rs, gap
    xp = points[pi]
    nu = normals[pi]
    xf = cloud.xf[fi]
    tri = cloud.is_tri[fi]
    if strict:
        prs, g, conv = G.ray_intersect_strict(xp, nu, xf, tri, tol, facing)
    else:
        prs, g, conv = G.ray_intersect(xp, nu, xf, tri)
    ok = conv & G.inside(prs, tri, tol)
    if radius and radius > 0:
        ok &= np.abs(g) <= radius
    if facing:
        _, dN, _ = G.shape(prs, tri)
        ns, _ = G.normal(G.tangents(xf, dN))
        ok &= np.einsum("ni,ni->n", ns, nu) < 0
    score = np.where(ok, -g if largest else np.abs(g), np.inf)
    best = _pick(pi, score, m)
    hit = best >= 0
    facet[hit] = fi[best[hit]]
    rs[hit] = prs[best[hit]]
    gap[hit] = g[best[hit]]
    return facet, rs, gap
