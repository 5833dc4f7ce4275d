"""Facet geometry for contact: shape functions, tangents and normals of quad4 / tri3 facets,
closest-point projection and ray (normal) projection, vectorised over point–facet pairs.

Conventions
-----------
* Facets of mixed type are stored in one (nf, 4) connectivity array; a tri3 facet repeats its
  third node in slot 3 and carries ``is_tri = True``. Its fourth shape function is identically
  zero, so the padded slot never contributes.
* Natural coordinates ρ = (r, s): quad4 on [−1, 1]², nodes (−−), (+−), (++), (−+); tri3 on the
  unit triangle, N = (1 − r − s, r, s) (FEBio's node orders, :mod:`febkit.mechanics.elements`).
* The facet normal is ν = (y,r × y,s)/|y,r × y,s|: outward when the facet's nodes are ordered
  counter-clockwise seen from outside (FEBio's face orderings).

Closest-point projection (Laursen 2002, *Computational Contact and Impact Mechanics*, §5.2;
Wriggers 2006, *Computational Contact Mechanics*, §4.1): find ρ with (x − y(ρ))·y,α(ρ) = 0 by
Newton's method on the (possibly extended) bilinear patch, with the second-order term
(x − y)·y,αβ in the Jacobian. :func:`closest_point_on_facet` restricts the result to the facet
itself (edge and vertex fall-backs), which is what a search needs; contact interfaces use the
unrestricted solution together with an "inside within tolerance" test.

Ray projection (normal projection used by sliding-elastic and tied-elastic): solve
x − g ν − y(ρ) = 0 for (ρ, g) — the intersection of the line through x along ν with the
(extended) facet; g is the signed distance along −ν.

Strict ray projection (sliding-elastic as FEBio computes it, :func:`ray_intersect_strict`):
the line must first meet a planar triangle of the facet within the tolerance (a quad's
triangles (0, 1, 3), then (2, 3, 1)); that intersection starts Newton's method on the bilinear
facet, which must settle (|Δ(ρ, g)| ≤ 1e-7) within 4 corrections. A ray that needs more —
a strongly warped quad met far from its centre, where the bilinear intersection is poorly
determined — does not intersect that facet (the point goes to a neighbour or is released).
The rule was found from FEBio's results (co47, step 1, iterate 8: at the line-search trial
s = 13.3 two points per pass meet such a quad, Newton corrections 0.40, 0.077, 3.1e-3,
5.1e-6, 1.3e-11; FEBio releases those points, 80 → 78 in contact).
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "QUAD_NODES_RS", "TRI_NODES_RS", "shape", "facet_centre_rs", "surface_point",
    "tangents", "normal", "inside", "closest_point", "closest_point_reference",
    "closest_point_on_facet", "closest_point_on_facet_reference",
    "ray_intersect", "ray_triangle_start", "ray_intersect_strict", "cross_matrix",
]

QUAD_NODES_RS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
TRI_NODES_RS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
_R = QUAD_NODES_RS[:, 0]
_S = QUAD_NODES_RS[:, 1]
_TRI_DN = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])


def shape(rs: np.ndarray, is_tri: np.ndarray):
    """Shape functions of quad4/tri3 facets at natural coordinates.

    rs : (..., 2); is_tri : (...,) bool (broadcast against rs[..., 0]).
    Returns N (..., 4), dN (..., 4, 2) (dN/dr, dN/ds), and d2N (..., 4) = ∂²N/∂r∂s
    (the only non-zero second derivative of the bilinear quad; zero for triangles).
    """
    rs = np.asarray(rs, dtype=float)
    r = rs[..., 0:1]
    s = rs[..., 1:2]
    fr = 1.0 + _R * r
    fs = 1.0 + _S * s
    Nq = 0.25 * fr * fs
    dNq = 0.25 * np.stack([_R * fs, _S * fr], axis=-1)
    d2q = np.broadcast_to(0.25 * _R * _S, Nq.shape)
    tri = np.asarray(is_tri, dtype=bool)
    if not np.any(tri):
        return Nq, dNq, d2q.copy()
    r0, s0 = rs[..., 0], rs[..., 1]
    Nt = np.stack([1.0 - r0 - s0, r0, s0, np.zeros_like(r0)], axis=-1)
    dNt = np.broadcast_to(_TRI_DN, dNq.shape)
    t = np.broadcast_to(tri, r0.shape)
    N = np.where(t[..., None], Nt, Nq)
    dN = np.where(t[..., None, None], dNt, dNq)
    d2N = np.where(t[..., None], 0.0, d2q)
    return N, dN, d2N


def facet_centre_rs(is_tri: np.ndarray) -> np.ndarray:
    """Natural coordinates of the facet centre: (0, 0) for quads, (1/3, 1/3) for triangles."""
    is_tri = np.asarray(is_tri, dtype=bool)
    rs = np.zeros(is_tri.shape + (2,))
    rs[is_tri] = 1.0 / 3.0
    return rs


def surface_point(xf: np.ndarray, N: np.ndarray) -> np.ndarray:
    """y = Σ N_b y_b; xf (..., 4, 3), N (..., 4) → (..., 3)."""
    return np.einsum("...b,...bi->...i", N, xf)


def tangents(xf: np.ndarray, dN: np.ndarray) -> np.ndarray:
    """Covariant tangents y,α = Σ N_b,α y_b → (..., 2, 3)."""
    return np.einsum("...ba,...bi->...ai", dN, xf)


def normal(tau: np.ndarray):
    """Unit normal and area Jacobian from the tangents: ν (..., 3), j = |y,r × y,s| (...)."""
    n = np.cross(tau[..., 0, :], tau[..., 1, :])
    j = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        nu = n / np.where(j > 0, j, 1.0)[..., None]
    return nu, j


def inside(rs: np.ndarray, is_tri: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Whether natural coordinates lie on the facet within ``tol`` (FEBio's tolerance test):
    quads −1−tol ≤ r, s ≤ 1+tol; triangles r, s ≥ −tol and r + s ≤ 1 + tol."""
    r, s = rs[..., 0], rs[..., 1]
    q = (r >= -1 - tol) & (r <= 1 + tol) & (s >= -1 - tol) & (s <= 1 + tol)
    t = (r >= -tol) & (s >= -tol) & (r + s <= 1 + tol)
    return np.where(is_tri, t, q)


def cross_matrix(a: np.ndarray) -> np.ndarray:
    """[a]× with [a]× b = a × b; a (..., 3) → (..., 3, 3)."""
    z = np.zeros(a.shape[:-1])
    return np.stack([
        np.stack([z, -a[..., 2], a[..., 1]], -1),
        np.stack([a[..., 2], z, -a[..., 0]], -1),
        np.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def _solve2(A, b):
    """Solve batched 2×2 systems A x = b (A (..., 2, 2), b (..., 2)); singular → 0."""
    det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    ok = np.abs(det) > 1e-300
    d = np.where(ok, det, 1.0)
    x0 = (A[..., 1, 1] * b[..., 0] - A[..., 0, 1] * b[..., 1]) / d
    x1 = (A[..., 0, 0] * b[..., 1] - A[..., 1, 0] * b[..., 0]) / d
    x = np.stack([x0, x1], axis=-1)
    return np.where(ok[..., None], x, 0.0)


def closest_point(x: np.ndarray, xf: np.ndarray, is_tri: np.ndarray, rs0=None,
                  tol: float = 1e-12, maxiter: int = 30):
    """Closest-point projection of points onto the (extended) facet surfaces, pairwise.

    x (m, 3), xf (m, 4, 3), is_tri (m,). Newton on F_α(ρ) = (x − y)·y,α = 0 with the full
    Jacobian A_αβ = y,α·y,β − (x − y)·y,αβ (Wriggers 2006, eq. 4.9). Returns ρ (m, 2) and a
    converged flag (m,). Triangles converge in one step (flat facet).

    Compiled (``_search_numba.closest_point_pairs``, point by point in parallel) when the
    compiled contact search is available; :func:`closest_point_reference` otherwise — the same
    iterates, bit for bit where numpy's einsum adds three products as (p0 + p2) + p1 (as on
    x86-64 with AVX2), to round-off elsewhere.
    """
    from .search import compiled_module
    nb = compiled_module()
    if nb is None:
        return closest_point_reference(x, xf, is_tri, rs0, tol, maxiter)
    x = np.ascontiguousarray(x, dtype=float)
    m = len(x)
    is_tri = np.ascontiguousarray(np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,)))
    rs = facet_centre_rs(is_tri) if rs0 is None else np.array(rs0, dtype=float)
    rs = np.ascontiguousarray(rs.reshape(m, 2))
    conv = np.zeros(m, dtype=bool)
    nb.closest_point_pairs(x, np.ascontiguousarray(xf, dtype=float), is_tri, rs, float(tol),
                           int(maxiter), conv)
    return rs, conv


def closest_point_reference(x: np.ndarray, xf: np.ndarray, is_tri: np.ndarray, rs0=None,
                            tol: float = 1e-12, maxiter: int = 30):
    """:func:`closest_point` in numpy, vectorised over the points (the reference and the
    fallback of the compiled loop)."""
    x = np.asarray(x, dtype=float)
    m = len(x)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,))
    rs = facet_centre_rs(is_tri) if rs0 is None else np.array(rs0, dtype=float)
    conv = np.zeros(m, dtype=bool)
    act = np.arange(m)
    scale = np.maximum(np.linalg.norm(xf.max(axis=1) - xf.min(axis=1), axis=-1), 1e-300)
    for _ in range(maxiter):
        if len(act) == 0:
            break
        xa, fa, ta, ra = x[act], xf[act], is_tri[act], rs[act]
        N, dN, d2N = shape(ra, ta)
        y = surface_point(fa, N)
        tau = tangents(fa, dN)
        d = xa - y
        F = np.einsum("...ai,...i->...a", tau, d)
        y12 = np.einsum("...b,...bi->...i", d2N, fa)
        A = np.einsum("...ai,...bi->...ab", tau, tau)
        c = np.einsum("...i,...i->...", d, y12)
        A[:, 0, 1] -= c
        A[:, 1, 0] -= c
        drs = _solve2(A, F)
        # keep iterates bounded (far outside the facet the bilinear extension is meaningless)
        step = np.linalg.norm(drs, axis=-1)
        drs = drs * np.minimum(1.0, 2.0 / np.maximum(step, 1e-300))[:, None]
        rs[act] = np.clip(ra + drs, -10.0, 10.0)
        done = step <= tol * (1.0 + np.linalg.norm(ra, axis=-1))
        # also stop on a tiny residual relative to the facet size
        done |= np.linalg.norm(F, axis=-1) <= 1e-14 * scale[act] ** 2
        conv[act[done]] = True
        act = act[~done]
    return rs, conv


def _segment_closest(x, a, b):
    """Closest point on segments [a, b] → parameter t ∈ [0, 1] and squared distance."""
    ab = b - a
    L2 = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", x - a, ab) / np.where(L2 > 0, L2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    p = a + t[..., None] * ab
    return t, np.einsum("...i,...i->...", x - p, x - p)


def closest_point_on_facet(x: np.ndarray, xf: np.ndarray, is_tri: np.ndarray):
    """Closest point of each point on its paired facet (restricted to the facet).

    Interior Newton solution when it lies inside the facet; otherwise the closest point on the
    facet's (straight) edges, vertices included. Returns ρ (m, 2), the closest point (m, 3) and
    the distance (m,).

    Compiled (``_search_numba.restrict_to_facet``, point by point) when the compiled contact
    search is available, in :func:`closest_point_on_facet_reference`'s operation order;
    that function otherwise.
    """
    from .search import compiled_module
    nb = compiled_module()
    if nb is None:
        return closest_point_on_facet_reference(x, xf, is_tri)
    x = np.ascontiguousarray(x, dtype=float)
    m = len(x)
    is_tri = np.ascontiguousarray(np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,)))
    xf = np.ascontiguousarray(xf, dtype=float)
    rs, conv = closest_point(x, xf, is_tri)
    best_rs, q, dist = np.empty((m, 2)), np.empty((m, 3)), np.empty(m)
    nb.restrict_to_facet(x, xf, is_tri, rs, conv, best_rs, q, dist)
    return best_rs, q, dist


def closest_point_on_facet_reference(x: np.ndarray, xf: np.ndarray, is_tri: np.ndarray):
    """:func:`closest_point_on_facet` in numpy, vectorised over the points (the reference and
    the fallback of the compiled loop)."""
    x = np.asarray(x, dtype=float)
    m = len(x)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,))
    rs, conv = closest_point(x, xf, is_tri)
    ok = conv & inside(rs, is_tri, 0.0)
    N, _, _ = shape(rs, is_tri)
    y = surface_point(xf, N)
    dist2 = np.where(ok, np.einsum("...i,...i->...", x - y, x - y), np.inf)
    # edges: quads 0-1, 1-2, 2-3, 3-0; triangles 0-1, 1-2, 2-0 (slot 3 repeats node 2)
    best_rs = rs.copy()
    best_d2 = dist2
    for ea, eb in ((0, 1), (1, 2), (2, 3), (3, 0)):
        ta, tb = ea, eb
        tri_a = 2 if ea == 3 else ea
        tri_b = 0 if (ea == 2 or ea == 3) else eb
        ia = np.where(is_tri, tri_a, ta)
        ib = np.where(is_tri, tri_b, tb)
        A = xf[np.arange(m), ia]
        B = xf[np.arange(m), ib]
        t, d2 = _segment_closest(x, A, B)
        ra = np.where(is_tri[:, None], TRI_NODES_RS[np.minimum(ia, 2)], QUAD_NODES_RS[ia])
        rb = np.where(is_tri[:, None], TRI_NODES_RS[np.minimum(ib, 2)], QUAD_NODES_RS[ib])
        better = (~ok) & (d2 < best_d2)
        best_d2 = np.where(better, d2, best_d2)
        best_rs = np.where(better[:, None], ra + t[:, None] * (rb - ra), best_rs)
    N, _, _ = shape(best_rs, is_tri)
    q = surface_point(xf, N)
    return best_rs, q, np.sqrt(best_d2)


def _ray_correction(x, nu, xf, is_tri, rs, g):
    """Newton's correction Δ(ρ, g) (m, 3) for x − g ν − y(ρ) = 0 at (ρ, g), and whether the
    system is singular (|det| ≤ 1e-10 |y,r × y,s|; the correction is then meaningless)."""
    N, dN, _ = shape(rs, is_tri)
    tau = tangents(xf, dN)
    res = x - g[:, None] * nu - surface_point(xf, N)
    Q = np.stack([tau[:, 0], tau[:, 1], nu], axis=-1)  # columns y,r  y,s  ν
    det = np.linalg.det(Q)
    nn = np.linalg.norm(np.cross(tau[:, 0], tau[:, 1]), axis=-1)
    sing = np.abs(det) <= 1e-10 * nn
    Qs = np.where(sing[:, None, None], np.eye(3), Q)
    return np.linalg.solve(Qs, res[..., None])[..., 0], sing


def ray_intersect(x: np.ndarray, nu: np.ndarray, xf: np.ndarray, is_tri: np.ndarray,
                  rs0=None, tol: float = 1e-12, maxiter: int = 30, g0=None):
    """Intersection of the lines x − g ν with the (extended) facets, pairwise.

    Solves x − g ν − y(ρ) = 0 for (ρ, g) by Newton's method (Jacobian −[y,r, y,s, ν]).
    Returns ρ (m, 2), g (m,) and a converged flag (m,) (False when the line is parallel to the
    facet or Newton does not settle).

    This is the reference of the compiled ray search (``_search_numba._ray_pair``: same start,
    step limit, clipping, singularity and convergence tests); change both together.
    """
    x = np.asarray(x, dtype=float)
    m = len(x)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,))
    rs = facet_centre_rs(is_tri) if rs0 is None else np.array(rs0, dtype=float)
    g = np.zeros(m) if g0 is None else np.array(g0, dtype=float)
    conv = np.zeros(m, dtype=bool)
    bad = np.zeros(m, dtype=bool)
    act = np.arange(m)
    for _ in range(maxiter):
        if len(act) == 0:
            break
        ra, ga = rs[act], g[act]
        dz, sing = _ray_correction(x[act], nu[act], xf[act], is_tri[act], ra, ga)
        step = np.linalg.norm(dz[:, :2], axis=-1)
        lim = np.minimum(1.0, 2.0 / np.maximum(step, 1e-300))
        rs[act] = np.clip(ra + lim[:, None] * dz[:, :2], -10.0, 10.0)
        g[act] = ga + lim * dz[:, 2]
        done = (step <= tol * (1.0 + np.linalg.norm(ra, axis=-1))) | sing
        bad[act[sing]] = True
        conv[act[done & ~sing]] = True
        act = act[~done]
    return rs, g, conv & ~bad


#: strict ray projection: Newton's tolerance on |Δ(ρ, g)| and the corrections allowed
STRICT_NEWTON_TOL = 1e-7
STRICT_MAX_CORRECTIONS = 4


def _line_triangle(x, nu, p0, p1, p2, tol, facing):
    """The line x − g ν against the planar triangles (p0, p1, p2) (each (m, 3)): barycentric
    (a, b) of the intersection (y = p0 + a (p1 − p0) + b (p2 − p0)), g, and whether it lies in
    the triangle within ``tol`` (a, b ≥ −tol, a + b ≤ 1 + tol), the line is not parallel to it
    and — with ``facing`` — the triangle faces the point (ν·(e0 × e1) < 0)."""
    e0, e1 = p1 - p0, p2 - p0
    n = np.cross(e0, e1)
    dn = np.einsum("mi,mi->m", nu, n)
    ok = (dn < 0) if facing else (dn != 0)
    g = np.einsum("mi,mi->m", x - p0, n) / np.where(dn != 0, dn, 1.0)
    q = x - g[:, None] * nu - p0
    g00 = np.einsum("mi,mi->m", e0, e0)
    g01 = np.einsum("mi,mi->m", e0, e1)
    g11 = np.einsum("mi,mi->m", e1, e1)
    det = g00 * g11 - g01 * g01
    ok &= det > 0
    det = np.where(det > 0, det, 1.0)
    q0 = np.einsum("mi,mi->m", e0, q)
    q1 = np.einsum("mi,mi->m", e1, q)
    a = (g11 * q0 - g01 * q1) / det
    b = (g00 * q1 - g01 * q0) / det
    ok &= (a >= -tol) & (b >= -tol) & (a + b <= 1 + tol)
    return a, b, g, ok


def ray_triangle_start(x: np.ndarray, nu: np.ndarray, xf: np.ndarray, is_tri: np.ndarray,
                       tol: float, facing: bool = True):
    """Start of the strict ray projection: where the line x − g ν meets a planar triangle of
    each facet within ``tol`` — a tri3 facet itself, a quad's triangle (0, 1, 3), else its
    triangle (2, 3, 1). Returns ρ (m, 2) in the facet's natural coordinates, g (m,) and hit
    (m,) (False: neither triangle is met)."""
    x = np.asarray(x, dtype=float)
    nu = np.asarray(nu, dtype=float)
    xf = np.asarray(xf, dtype=float)
    m = len(x)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,))
    a1, b1, g1, h1 = _line_triangle(x, nu, xf[:, 0], xf[:, 1], np.where(
        is_tri[:, None], xf[:, 2], xf[:, 3]), tol, facing)
    a2, b2, g2, h2 = _line_triangle(x, nu, xf[:, 2], xf[:, 3], xf[:, 1], tol, facing)
    h2 &= ~is_tri & ~h1
    rs = np.where(is_tri[:, None], np.stack([a1, b1], -1),
                  np.where(h2[:, None], np.stack([1 - 2 * a2, 1 - 2 * b2], -1),
                           np.stack([-1 + 2 * a1, -1 + 2 * b1], -1)))
    return rs, np.where(h2, g2, g1), h1 | h2


def ray_intersect_strict(x: np.ndarray, nu: np.ndarray, xf: np.ndarray, is_tri: np.ndarray,
                         tol: float, facing: bool = True,
                         newton_tol: float = STRICT_NEWTON_TOL,
                         max_corrections: int = STRICT_MAX_CORRECTIONS):
    """The strict ray projection (module docstring), pairwise: the triangle start
    (:func:`ray_triangle_start`), then Newton's method on x − g ν − y(ρ) = 0 without step limit,
    accepted if |Δ(ρ, g)| ≤ ``newton_tol`` after at most ``max_corrections`` corrections; the
    accepted intersection is then refined to :func:`ray_intersect`'s tolerance. Returns ρ (m, 2),
    g (m,) and ok (m,) — the start hit and Newton settled in time; the caller applies the
    inside, radius and facing tests to the refined ρ.

    The reference of the compiled strict search (``_search_numba._ray_strict``); change both
    together."""
    x = np.asarray(x, dtype=float)
    nu = np.asarray(nu, dtype=float)
    xf = np.asarray(xf, dtype=float)
    m = len(x)
    is_tri = np.broadcast_to(np.asarray(is_tri, dtype=bool), (m,))
    rs, g, ok = ray_triangle_start(x, nu, xf, is_tri, tol, facing)
    settled = np.zeros(m, dtype=bool)
    act = np.nonzero(ok)[0]
    for _ in range(max_corrections):
        if len(act) == 0:
            break
        dz, sing = _ray_correction(x[act], nu[act], xf[act], is_tri[act], rs[act], g[act])
        rs[act] += dz[:, :2]
        g[act] += dz[:, 2]
        done = np.linalg.norm(dz, axis=-1) <= newton_tol
        ok[act[sing]] = False
        settled[act[done & ~sing]] = True
        act = act[~done & ~sing]
    ok &= settled
    idx = np.nonzero(ok)[0]
    if len(idx):
        rs2, g2, conv = ray_intersect(x[idx], nu[idx], xf[idx], is_tri[idx], rs0=rs[idx],
                                      g0=g[idx])
        rs[idx], g[idx] = rs2, g2
        ok[idx] = conv
    return rs, g, ok
