"""numba implementation of :func:`febkit.mechanics.contact.search.ray_search` (imported only
when numba is installed; the numpy code in :mod:`.search` / :mod:`.geometry` is the reference
and the fallback, see :func:`.search.compiled_available`).

One pass per contact point, in parallel over the points: broad phase, exact pre-filter,
ray–facet Newton and the choice of the best facet, with no (points × candidates) temporaries.

* Broad phase: a uniform grid of cubic cells over the facet centroids (Ericson 2005,
  *Real-Time Collision Detection*, §7.1), built per call by a counting sort. A point visits
  the cells that overlap the bounding box of its ball and keeps the facets whose centroid lies
  within the ball — the same candidate set as ``FacetCloud.ball`` (|c − x|² ≤ r²).
* Pre-filter: the line x + sν passes within the facet's bounding radius (widened by the
  inside tolerance) of its centroid, as in the numpy code.
* Narrow phase: Newton's method on x − gν − y(ρ) = 0 for (ρ, g) with the Jacobian
  −[y,r  y,s  ν] (the normal projection of sliding-elastic / tied-elastic; Laursen 2002,
  *Computational Contact and Impact Mechanics*, §5.2 for the projection, Wriggers 2006,
  *Computational Contact Mechanics*, §4.1 for Newton on the bilinear patch) — the same start
  (facet centre), step limit (|Δρ| ≤ 2), clipping (|r|, |s| ≤ 10), singularity test
  (|det| ≤ 1e-10 |y,r × y,s|), convergence test (|Δρ| ≤ 1e-12 (1 + |ρ|)) and 30 iterations as
  :func:`.geometry.ray_intersect`. The 3×3 systems are solved by LU with partial pivoting
  (as LAPACK's ``getrf``/``getrs`` behind ``numpy.linalg.solve``).
* Strict mode (``strict``, :func:`.geometry.ray_intersect_strict`): the start is where the line
  meets a planar triangle of the facet within ``tol`` (none: no intersection), Newton without
  step limit must settle (|Δ(ρ, g)| ≤ 1e-7) within 4 corrections, then the result is refined
  by the Newton above.
* Selection: an intersection counts if Newton converged, ρ is inside the facet within
  ``tol``, |g| ≤ ``radius`` (radius > 0) and — with ``facing`` — ν·ν_facet < 0; the smallest
  |g| wins (``largest``: the largest g), ties going to the lowest facet index (the numpy
  code's stable sort over the k-d tree's sorted candidate lists) or, for given pairs, to the
  first pair.
"""
import numpy as np
from numba import njit, prange

opts = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
small = dict(inline="always", **opts)

MAXITER = 30
NEWTON_TOL = 1e-12
STRICT_NEWTON_TOL = 1e-7        # geometry.STRICT_NEWTON_TOL
STRICT_MAX_CORRECTIONS = 4      # geometry.STRICT_MAX_CORRECTIONS


@njit(**small)
def _geom(xf, f, tri, r, s):
    """y(ρ), y,r, y,s of facet f (9 scalars), with geometry.shape's operation order."""
    if tri:
        n0 = (1.0 - r) - s
        n1 = r
        n2 = s
        n3 = 0.0
        a0, a1, a2, a3 = -1.0, 1.0, 0.0, 0.0
        b0, b1, b2, b3 = -1.0, 0.0, 1.0, 0.0
    else:
        fr0 = 1.0 - r
        fr1 = 1.0 + r
        fs0 = 1.0 - s
        fs1 = 1.0 + s
        n0 = 0.25 * fr0 * fs0
        n1 = 0.25 * fr1 * fs0
        n2 = 0.25 * fr1 * fs1
        n3 = 0.25 * fr0 * fs1
        a0 = 0.25 * (-fs0)
        a1 = 0.25 * fs0
        a2 = 0.25 * fs1
        a3 = 0.25 * (-fs1)
        b0 = 0.25 * (-fr0)
        b1 = 0.25 * (-fr1)
        b2 = 0.25 * fr1
        b3 = 0.25 * fr0
    X = xf[f]
    y0 = n0 * X[0, 0] + n1 * X[1, 0] + n2 * X[2, 0] + n3 * X[3, 0]
    y1 = n0 * X[0, 1] + n1 * X[1, 1] + n2 * X[2, 1] + n3 * X[3, 1]
    y2 = n0 * X[0, 2] + n1 * X[1, 2] + n2 * X[2, 2] + n3 * X[3, 2]
    t00 = a0 * X[0, 0] + a1 * X[1, 0] + a2 * X[2, 0] + a3 * X[3, 0]
    t01 = a0 * X[0, 1] + a1 * X[1, 1] + a2 * X[2, 1] + a3 * X[3, 1]
    t02 = a0 * X[0, 2] + a1 * X[1, 2] + a2 * X[2, 2] + a3 * X[3, 2]
    t10 = b0 * X[0, 0] + b1 * X[1, 0] + b2 * X[2, 0] + b3 * X[3, 0]
    t11 = b0 * X[0, 1] + b1 * X[1, 1] + b2 * X[2, 1] + b3 * X[3, 1]
    t12 = b0 * X[0, 2] + b1 * X[1, 2] + b2 * X[2, 2] + b3 * X[3, 2]
    return y0, y1, y2, t00, t01, t02, t10, t11, t12


@njit(**small)
def _clip10(v):
    if v < -10.0:
        return -10.0
    if v > 10.0:
        return 10.0
    return v


@njit(**small)
def _lu_solve3(A, b):
    """LU with partial pivoting of A (3×3, overwritten); returns det(A). When det != 0 the
    solution of A z = b is left in b."""
    sign = 1.0
    for k in range(3):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, 3):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        if p != k:
            for j in range(3):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
            sign = -sign
        piv = A[k, k]
        if piv != 0.0:
            for i in range(k + 1, 3):
                li = A[i, k] / piv
                A[i, k] = li
                for j in range(k + 1, 3):
                    A[i, j] -= li * A[k, j]
                b[i] -= li * b[k]
    det = sign * A[0, 0] * A[1, 1] * A[2, 2]
    if det != 0.0:
        b[2] = b[2] / A[2, 2]
        b[1] -= b[2] * A[1, 2]
        b[0] -= b[2] * A[0, 2]
        b[1] = b[1] / A[1, 1]
        b[0] -= b[1] * A[0, 1]
        b[0] = b[0] / A[0, 0]
    return det


@njit(**small)
def _ray_pair(x0, x1, x2, v0, v1, v2, xf, f, tri, A, b):
    """Newton for the intersection of x − gν with facet f from its centre
    (geometry.ray_intersect for one pair). Returns (r, s, g, converged)."""
    if tri:
        return _ray_newton(x0, x1, x2, v0, v1, v2, xf, f, tri, 1.0 / 3.0, 1.0 / 3.0, 0.0, A, b)
    return _ray_newton(x0, x1, x2, v0, v1, v2, xf, f, tri, 0.0, 0.0, 0.0, A, b)


@njit(**opts)
def _newton_correction(x0, x1, x2, v0, v1, v2, xf, f, tri, r, s, g, A, b):
    """Newton's correction (Δr, Δs, Δg) for x − gν − y(ρ) = 0 at (r, s, g), left in b.
    Returns True when the system is singular (|det| ≤ 1e-10 |y,r × y,s|)."""
    y0, y1, y2, t00, t01, t02, t10, t11, t12 = _geom(xf, f, tri, r, s)
    b[0] = x0 - g * v0 - y0
    b[1] = x1 - g * v1 - y1
    b[2] = x2 - g * v2 - y2
    A[0, 0] = t00
    A[1, 0] = t01
    A[2, 0] = t02
    A[0, 1] = t10
    A[1, 1] = t11
    A[2, 1] = t12
    A[0, 2] = v0
    A[1, 2] = v1
    A[2, 2] = v2
    c0 = t01 * t12 - t02 * t11
    c1 = t02 * t10 - t00 * t12
    c2 = t00 * t11 - t01 * t10
    nn = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    det = _lu_solve3(A, b)
    return abs(det) <= 1e-10 * nn


@njit(**small)
def _ray_newton(x0, x1, x2, v0, v1, v2, xf, f, tri, r, s, g, A, b):
    """geometry.ray_intersect's Newton for one pair from (r, s, g)."""
    for _ in range(MAXITER):
        if _newton_correction(x0, x1, x2, v0, v1, v2, xf, f, tri, r, s, g, A, b):
            return r, s, g, False
        step = np.sqrt(b[0] * b[0] + b[1] * b[1])
        lim = 1.0
        if step > 2.0:
            lim = 2.0 / step
        nra = np.sqrt(r * r + s * s)
        r = _clip10(r + lim * b[0])
        s = _clip10(s + lim * b[1])
        g = g + lim * b[2]
        if step <= NEWTON_TOL * (1.0 + nra):
            return r, s, g, True
    return r, s, g, False


@njit(**opts)
def _line_triangle(x0, x1, x2, v0, v1, v2, X, i, j, k, tol, facing):
    """geometry._line_triangle for the triangle of vertices X[i], X[j], X[k]: returns
    (hit, a, b, g)."""
    e00 = X[j, 0] - X[i, 0]
    e01 = X[j, 1] - X[i, 1]
    e02 = X[j, 2] - X[i, 2]
    e10 = X[k, 0] - X[i, 0]
    e11 = X[k, 1] - X[i, 1]
    e12 = X[k, 2] - X[i, 2]
    n0 = e01 * e12 - e02 * e11
    n1 = e02 * e10 - e00 * e12
    n2 = e00 * e11 - e01 * e10
    dn = v0 * n0 + v1 * n1 + v2 * n2
    if facing:
        if not (dn < 0):
            return False, 0.0, 0.0, 0.0
    elif dn == 0:
        return False, 0.0, 0.0, 0.0
    g = ((x0 - X[i, 0]) * n0 + (x1 - X[i, 1]) * n1 + (x2 - X[i, 2]) * n2) / dn
    q0 = x0 - g * v0 - X[i, 0]
    q1 = x1 - g * v1 - X[i, 1]
    q2 = x2 - g * v2 - X[i, 2]
    g00 = e00 * e00 + e01 * e01 + e02 * e02
    g01 = e00 * e10 + e01 * e11 + e02 * e12
    g11 = e10 * e10 + e11 * e11 + e12 * e12
    det = g00 * g11 - g01 * g01
    if not (det > 0):
        return False, 0.0, 0.0, 0.0
    p0 = e00 * q0 + e01 * q1 + e02 * q2
    p1 = e10 * q0 + e11 * q1 + e12 * q2
    a = (g11 * p0 - g01 * p1) / det
    bb = (g00 * p1 - g01 * p0) / det
    ok = a >= -tol and bb >= -tol and a + bb <= 1 + tol
    return ok, a, bb, g


@njit(**opts)
def _ray_strict(x0, x1, x2, v0, v1, v2, xf, f, tri, tol, facing, A, b):
    """geometry.ray_intersect_strict for one pair. Returns (r, s, g, ok)."""
    X = xf[f]
    if tri:
        hit, a, bb, g = _line_triangle(x0, x1, x2, v0, v1, v2, X, 0, 1, 2, tol, facing)
        r = a
        s = bb
    else:
        hit, a, bb, g = _line_triangle(x0, x1, x2, v0, v1, v2, X, 0, 1, 3, tol, facing)
        r = -1.0 + 2.0 * a
        s = -1.0 + 2.0 * bb
        if not hit:
            hit, a, bb, g = _line_triangle(x0, x1, x2, v0, v1, v2, X, 2, 3, 1, tol, facing)
            r = 1.0 - 2.0 * a
            s = 1.0 - 2.0 * bb
    if not hit:
        return r, s, g, False
    settled = False
    for _ in range(STRICT_MAX_CORRECTIONS):
        if _newton_correction(x0, x1, x2, v0, v1, v2, xf, f, tri, r, s, g, A, b):
            return r, s, g, False
        r += b[0]
        s += b[1]
        g += b[2]
        if np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) <= STRICT_NEWTON_TOL:
            settled = True
            break
    if not settled:
        return r, s, g, False
    return _ray_newton(x0, x1, x2, v0, v1, v2, xf, f, tri, r, s, g, A, b)


@njit(**small)
def _inside(r, s, tri, tol):
    if tri:
        return r >= -tol and s >= -tol and r + s <= 1 + tol
    return r >= -1 - tol and r <= 1 + tol and s >= -1 - tol and s <= 1 + tol


@njit(**small)
def _evaluate(x0, x1, x2, v0, v1, v2, u0, u1, u2, xf, is_tri, centroids, radii, f, tol,
              thr_a, thr_b, use_radius, radius, facing, strict, largest, A, b):
    """Pre-filter, Newton and acceptance for point x (normal ν, unit normal u) and facet f.
    Returns (accepted, score, r, s, g); the score is |g| (−g with ``largest``)."""
    d0 = centroids[f, 0] - x0
    d1 = centroids[f, 1] - x1
    d2 = centroids[f, 2] - x2
    e0 = d1 * u2 - d2 * u1
    e1 = d2 * u0 - d0 * u2
    e2 = d0 * u1 - d1 * u0
    dline = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if not (dline <= radii[f] * thr_a * thr_b + 1e-12):
        return False, 0.0, 0.0, 0.0, 0.0
    tri = is_tri[f]
    if strict:
        r, s, g, conv = _ray_strict(x0, x1, x2, v0, v1, v2, xf, f, tri, tol, facing, A, b)
    else:
        r, s, g, conv = _ray_pair(x0, x1, x2, v0, v1, v2, xf, f, tri, A, b)
    if not conv or not _inside(r, s, tri, tol):
        return False, 0.0, r, s, g
    ag = abs(g)
    if use_radius and not (ag <= radius):
        return False, 0.0, r, s, g
    if facing:
        _, _, _, t00, t01, t02, t10, t11, t12 = _geom(xf, f, tri, r, s)
        c0 = t01 * t12 - t02 * t11
        c1 = t02 * t10 - t00 * t12
        c2 = t00 * t11 - t01 * t10
        j = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not (j > 0):
            j = 1.0
        if not ((c0 / j) * v0 + (c1 / j) * v1 + (c2 / j) * v2 < 0):
            return False, 0.0, r, s, g
    if largest:
        return True, -g, r, s, g
    return True, ag, r, s, g


@njit(**small)
def _unit(v0, v1, v2):
    n = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return v0 / n, v1 / n, v2 / n


@njit(cache=True, nogil=True)
def build_grid(centroids, h, dims):
    """Counting sort of the facets into the cells of a uniform grid (cell size h, ``dims``
    cells per axis, origin at the centroids' minimum). Returns (lo (3,), start (ncell + 1,),
    order (nf,)): the facets of cell c are order[start[c]:start[c + 1]], in index order."""
    nf = centroids.shape[0]
    lo = np.empty(3)
    for d in range(3):
        m = np.inf
        for f in range(nf):
            if centroids[f, d] < m:
                m = centroids[f, d]
        lo[d] = m
    ncell = dims[0] * dims[1] * dims[2]
    cell = np.empty(nf, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for f in range(nf):
        c = 0
        for d in range(2, -1, -1):
            i = np.int64(0)
            q = np.floor((centroids[f, d] - lo[d]) / h)
            if q > 0:
                i = np.int64(min(q, dims[d] - 1))
            c = c * dims[d] + i
        cell[f] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    fill = count[:ncell].copy()
    order = np.empty(nf, dtype=np.int64)
    for f in range(nf):
        order[fill[cell[f]]] = f
        fill[cell[f]] += 1
    return lo, count, order


@njit(**small)
def _cell_range(x, rad, lo, h, n):
    """Cells [i0, i1] of one axis overlapping [x − rad, x + rad] (widened by round-off);
    i0 > i1 when none."""
    w = rad + 1e-10 * (rad + abs(x) + abs(lo))
    a = np.floor((x - w - lo) / h)
    bb = np.floor((x + w - lo) / h)
    if bb < 0 or a > n - 1:
        return 1, 0
    i0 = 0 if a < 0 else np.int64(a)
    i1 = n - 1 if bb > n - 1 else np.int64(bb)
    return i0, i1


@njit(parallel=True, **opts)
def ray_search_grid(points, normals, xf, is_tri, centroids, radii, rad, tol, thr_a, thr_b,
                    use_radius, radius, facing, strict, largest, lo, h, dims, start, order,
                    facet_out, rs_out, g_out):
    """ray_search over the grid's candidates: point i considers the facets whose centroid
    lies within rad[i] (skipped if rad[i] is not finite or negative). Writes facet (−1: none),
    ρ and g of the best intersection per point."""
    m = points.shape[0]
    for i in prange(m):
        facet_out[i] = -1
        rs_out[i, 0] = 0.0
        rs_out[i, 1] = 0.0
        g_out[i] = 0.0
        ri = rad[i]
        if not (np.isfinite(ri) and ri >= 0):
            continue
        x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
        if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2)):
            continue
        v0, v1, v2 = normals[i, 0], normals[i, 1], normals[i, 2]
        u0, u1, u2 = _unit(v0, v1, v2)
        r2 = ri * ri
        ix0, ix1 = _cell_range(x0, ri, lo[0], h, dims[0])
        iy0, iy1 = _cell_range(x1, ri, lo[1], h, dims[1])
        iz0, iz1 = _cell_range(x2, ri, lo[2], h, dims[2])
        A = np.empty((3, 3))
        b = np.empty(3)
        best = -1
        bscore = np.inf
        br = 0.0
        bs = 0.0
        bg = 0.0
        for iz in range(iz0, iz1 + 1):
            for iy in range(iy0, iy1 + 1):
                base = (iz * dims[1] + iy) * dims[0]
                for ix in range(ix0, ix1 + 1):
                    c = base + ix
                    for k in range(start[c], start[c + 1]):
                        f = order[k]
                        d0 = x0 - centroids[f, 0]
                        d1 = x1 - centroids[f, 1]
                        d2 = x2 - centroids[f, 2]
                        if not (d0 * d0 + d1 * d1 + d2 * d2 <= r2):
                            continue
                        ok, sc, r, s, g = _evaluate(x0, x1, x2, v0, v1, v2, u0, u1, u2, xf,
                                                    is_tri, centroids, radii, f, tol, thr_a,
                                                    thr_b, use_radius, radius, facing,
                                                    strict, largest, A, b)
                        if ok and (sc < bscore or (sc == bscore and f < best)):
                            best = f
                            bscore = sc
                            br = r
                            bs = s
                            bg = g
        if best >= 0:
            facet_out[i] = best
            rs_out[i, 0] = br
            rs_out[i, 1] = bs
            g_out[i] = bg


@njit(**opts)
def ray_search_pairs(points, normals, xf, is_tri, centroids, radii, pi, fi, tol, thr_a, thr_b,
                     use_radius, radius, facing, strict, largest, facet_out, rs_out, g_out):
    """ray_search over given (point, facet) pairs, in their order (ties: the first pair)."""
    m = points.shape[0]
    score = np.full(m, np.inf)
    for i in range(m):
        facet_out[i] = -1
        rs_out[i, 0] = 0.0
        rs_out[i, 1] = 0.0
        g_out[i] = 0.0
    A = np.empty((3, 3))
    b = np.empty(3)
    for k in range(pi.shape[0]):
        i = pi[k]
        f = fi[k]
        x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
        v0, v1, v2 = normals[i, 0], normals[i, 1], normals[i, 2]
        u0, u1, u2 = _unit(v0, v1, v2)
        ok, sc, r, s, g = _evaluate(x0, x1, x2, v0, v1, v2, u0, u1, u2, xf, is_tri, centroids,
                                    radii, f, tol, thr_a, thr_b, use_radius, radius, facing,
                                    strict, largest, A, b)
        if ok and sc < score[i]:
            score[i] = sc
            facet_out[i] = f
            rs_out[i, 0] = r
            rs_out[i, 1] = s
            g_out[i] = g


@njit(**opts)
def ray_intersect(x, nu, xf, is_tri, strict=False, tol=0.0, facing=True):
    """Pairwise ray–facet intersection, for tests: the compiled :func:`.geometry.ray_intersect`
    (``strict`` False) or :func:`.geometry.ray_intersect_strict` (``tol``, ``facing``).
    x, nu (m, 3), xf (m, 4, 3), is_tri (m,) → ρ (m, 2), g (m,), converged / ok (m,)."""
    m = x.shape[0]
    rs = np.empty((m, 2))
    g = np.empty(m)
    conv = np.empty(m, dtype=np.bool_)
    A = np.empty((3, 3))
    b = np.empty(3)
    for k in range(m):
        x0, x1, x2 = x[k, 0], x[k, 1], x[k, 2]
        v0, v1, v2 = nu[k, 0], nu[k, 1], nu[k, 2]
        if strict:
            r, s, gk, ok = _ray_strict(x0, x1, x2, v0, v1, v2, xf, k, is_tri[k], tol, facing,
                                       A, b)
        else:
            r, s, gk, ok = _ray_pair(x0, x1, x2, v0, v1, v2, xf, k, is_tri[k], A, b)
        rs[k, 0] = r
        rs[k, 1] = s
        g[k] = gk
        conv[k] = ok
    return rs, g, conv


@njit(parallel=True, **opts)
def closest_point_pairs(x, xf, is_tri, rs, tol, maxiter, conv):
    """:func:`.geometry.closest_point` point by point, in parallel: Newton on
    F_α(ρ) = (x − y)·y,α = 0 with A_αβ = y,α·y,β − (x − y)·y,αβ (Wriggers 2006, eq. 4.9),
    the same step limit (|Δρ| ≤ 2), clipping (|r|, |s| ≤ 10) and convergence tests, in the
    numpy code's operation order. ``rs`` (m, 2) holds the start and receives ρ; ``conv``
    (m,) the converged flags."""
    m = x.shape[0]
    for p in prange(m):
        X = xf[p]
        tri = is_tri[p]
        # facet size: |max − min| of the vertex coordinates
        e0 = max(X[0, 0], X[1, 0], X[2, 0], X[3, 0]) - min(X[0, 0], X[1, 0], X[2, 0], X[3, 0])
        e1 = max(X[0, 1], X[1, 1], X[2, 1], X[3, 1]) - min(X[0, 1], X[1, 1], X[2, 1], X[3, 1])
        e2 = max(X[0, 2], X[1, 2], X[2, 2], X[3, 2]) - min(X[0, 2], X[1, 2], X[2, 2], X[3, 2])
        scale = max(np.sqrt(e0 * e0 + e1 * e1 + e2 * e2), 1e-300)
        # y,rs = Σ ∂²N_b/∂r∂s y_b of the bilinear quad (∂²N/∂r∂s = ±¼), constant on the facet
        z0 = 0.25 * X[0, 0] + -0.25 * X[1, 0] + 0.25 * X[2, 0] + -0.25 * X[3, 0]
        z1 = 0.25 * X[0, 1] + -0.25 * X[1, 1] + 0.25 * X[2, 1] + -0.25 * X[3, 1]
        z2 = 0.25 * X[0, 2] + -0.25 * X[1, 2] + 0.25 * X[2, 2] + -0.25 * X[3, 2]
        r, s = rs[p, 0], rs[p, 1]
        conv[p] = False
        for _ in range(maxiter):
            y0, y1, y2, t00, t01, t02, t10, t11, t12 = _geom(xf, p, tri, r, s)
            d0, d1, d2 = x[p, 0] - y0, x[p, 1] - y1, x[p, 2] - y2
            # numpy's einsum adds a length-3 contraction as (p0 + p2) + p1: so here
            F0 = (t00 * d0 + t02 * d2) + t01 * d1
            F1 = (t10 * d0 + t12 * d2) + t11 * d1
            # flat triangles: y,rs = 0 (numpy's ±0 there changes no A entry)
            c = 0.0 if tri else (d0 * z0 + d2 * z2) + d1 * z1
            A00 = (t00 * t00 + t02 * t02) + t01 * t01
            A01 = ((t00 * t10 + t02 * t12) + t01 * t11) - c
            A10 = ((t10 * t00 + t12 * t02) + t11 * t01) - c
            A11 = (t10 * t10 + t12 * t12) + t11 * t11
            det = A00 * A11 - A01 * A10
            if abs(det) > 1e-300:
                q0 = (A11 * F0 - A01 * F1) / det
                q1 = (A00 * F1 - A10 * F0) / det
            else:
                q0 = 0.0
                q1 = 0.0
            step = np.sqrt(q0 * q0 + q1 * q1)
            lim = min(1.0, 2.0 / max(step, 1e-300))
            q0 = q0 * lim
            q1 = q1 * lim
            done = step <= tol * (1.0 + np.sqrt(r * r + s * s))
            done = done or np.sqrt(F0 * F0 + F1 * F1) <= 1e-14 * scale ** 2
            r = min(max(r + q0, -10.0), 10.0)
            s = min(max(s + q1, -10.0), 10.0)
            if done:
                conv[p] = True
                break
        rs[p, 0] = r
        rs[p, 1] = s


#: quad4 / tri3 vertex coordinates in (r, s) (geometry.QUAD_NODES_RS, TRI_NODES_RS)
_QR = (-1.0, 1.0, 1.0, -1.0)
_QS = (-1.0, -1.0, 1.0, 1.0)
_TR = (0.0, 1.0, 0.0)
_TS = (0.0, 0.0, 1.0)


@njit(parallel=True, **opts)
def restrict_to_facet(x, xf, is_tri, rs, conv, best_rs, q, dist):
    """The facet-restricted closest point of :func:`.geometry.closest_point_on_facet`, point
    by point in parallel, from the converged projections ``rs``/``conv``: the interior
    solution if it lies on the facet, else the nearest point of the straight edges (vertices
    included), in the numpy code's operation order. Writes ρ ``best_rs`` (m, 2), the point
    ``q`` (m, 3) and the distance ``dist`` (m,)."""
    m = x.shape[0]
    for p in prange(m):
        tri = is_tri[p]
        r, s = rs[p, 0], rs[p, 1]
        if tri:
            on = r >= -0.0 and s >= -0.0 and r + s <= 1.0
        else:
            on = r >= -1.0 and r <= 1.0 and s >= -1.0 and s <= 1.0
        ok = conv[p] and on
        x0, x1, x2 = x[p, 0], x[p, 1], x[p, 2]
        if ok:
            y0, y1, y2, _, _, _, _, _, _ = _geom(xf, p, tri, r, s)
            d0, d1, d2 = x0 - y0, x1 - y1, x2 - y2
            bd2 = (d0 * d0 + d2 * d2) + d1 * d1
        else:
            bd2 = np.inf
        br, bs = r, s
        for ea in range(4):
            eb = (ea + 1) % 4
            if tri:
                ia = 2 if ea == 3 else ea
                ib = 0 if (ea == 2 or ea == 3) else eb
            else:
                ia, ib = ea, eb
            a0, a1, a2 = xf[p, ia, 0], xf[p, ia, 1], xf[p, ia, 2]
            e0, e1, e2 = xf[p, ib, 0] - a0, xf[p, ib, 1] - a1, xf[p, ib, 2] - a2
            L2 = (e0 * e0 + e2 * e2) + e1 * e1
            h0, h1, h2 = x0 - a0, x1 - a1, x2 - a2
            t = ((h0 * e0 + h2 * e2) + h1 * e1) / (L2 if L2 > 0 else 1.0)
            t = min(max(t, 0.0), 1.0)
            c0, c1, c2 = x0 - (a0 + t * e0), x1 - (a1 + t * e1), x2 - (a2 + t * e2)
            d2e = (c0 * c0 + c2 * c2) + c1 * c1
            if (not ok) and d2e < bd2:
                bd2 = d2e
                if tri:
                    ra, sa = _TR[min(ia, 2)], _TS[min(ia, 2)]
                    rb, sb = _TR[min(ib, 2)], _TS[min(ib, 2)]
                else:
                    ra, sa, rb, sb = _QR[ia], _QS[ia], _QR[ib], _QS[ib]
                br = ra + t * (rb - ra)
                bs = sa + t * (sb - sa)
        y0, y1, y2, _, _, _, _, _, _ = _geom(xf, p, tri, br, bs)
        best_rs[p, 0] = br
        best_rs[p, 1] = bs
        q[p, 0], q[p, 1], q[p, 2] = y0, y1, y2
        dist[p] = np.sqrt(bd2)
