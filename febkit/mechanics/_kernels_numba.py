"""numba implementation of :mod:`febkit.mechanics.kernels` (imported only when numba is
installed; see that module)."""
import numpy as np
from numba import njit, prange
from numba import uint64 as U

#: no fast-math: a NaN must come out as NaN (the solver retries the step on it), and even FMA
#: contraction alone (~8 % less CPU time on the hex8 benchmark) moves the round-off-sensitive
#: mi31 away from FEBio (du 8.6e-7 -> 6.7e-6 of max |u|, 62 -> 60 steps; FEBio 61) — FEBio's
#: generic x86-64 builds do not fuse either.
opts = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
helper = dict(**opts)
#: the small helpers are inlined into their callers (numba IR inlining): 20 % less CPU time
#: on the hex8 benchmark. Inlining material_point as a whole was no faster and made the first
#: compilation 6x longer (112 vs 19 s); the scalar Mooney-Rivlin point is inlined into the
#: element loop (its call with array arguments cost as much as the material itself).
small = dict(inline="always", **opts)
VI = np.array([0, 1, 2, 0, 1, 0])
VJ = np.array([0, 1, 2, 1, 2, 2])


@njit(**small)
def det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(**small)
def volumetric(model, k, J):
    """U'(J), U''(J)."""
    if model == 0:
        lnJ = np.log(J)
        return k * lnJ / J, k * (1.0 - lnJ) / (J * J)
    if model == 1 or model == 3:
        return 0.5 * k * (J - 1.0 / J), 0.5 * k * (1.0 + 1.0 / (J * J))
    return k * (J - 1.0), k


@njit(**small)
def lcg(F, b):
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += F[i, k] * F[j, k]
            b[i, j] = s


@njit(**small)
def mm(A, B, C):
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += A[i, k] * B[k, j]
            C[i, j] = s


@njit(**small)
def sym_odot(b0, b1, b2, b3, b4, b5, alpha, beta, D):
    """D = alpha b⊗b + beta b⊙b in Voigt components, for a symmetric b given by its Voigt
    components (00, 11, 22, 01, 12, 02); (b⊙b)_ijkl = ½(b_ik b_jl + b_il b_jk). Written out
    in scalars: 3x faster than index-table loops over a (3, 3) array."""
    bv = (b0, b1, b2, b3, b4, b5)
    for I in range(6):
        for K in range(6):
            D[I, K] = alpha * bv[I] * bv[K]
    h = 0.5 * beta
    D[0, 0] += beta * b0 * b0
    D[1, 1] += beta * b1 * b1
    D[2, 2] += beta * b2 * b2
    D[3, 3] += h * (b0 * b1 + b3 * b3)
    D[4, 4] += h * (b1 * b2 + b4 * b4)
    D[5, 5] += h * (b0 * b2 + b5 * b5)
    for I, K, v in ((0, 1, beta * b3 * b3), (1, 2, beta * b4 * b4), (0, 2, beta * b5 * b5),
                    (0, 3, beta * b0 * b3), (0, 4, beta * b3 * b5), (0, 5, beta * b0 * b5),
                    (1, 3, beta * b3 * b1), (1, 4, beta * b1 * b4), (1, 5, beta * b3 * b4),
                    (2, 3, beta * b5 * b4), (2, 4, beta * b4 * b2), (2, 5, beta * b5 * b2),
                    (3, 4, h * (b3 * b4 + b5 * b1)), (3, 5, h * (b0 * b4 + b5 * b3)),
                    (4, 5, h * (b3 * b2 + b4 * b5))):
        D[I, K] += v
        D[K, I] += v


@njit(**small)
def dev_project(D, t0, t1, t2, t3, t4, t5, iJ):
    """D ← (deviatoric projection of (c̄ = D, τ̄ = t)) / J, for a symmetric c̄ and τ̄ given
    by its Voigt components (tensors.deviatoric_tangent; Simo & Taylor 1991 /
    Holzapfel 2000 §6.6): c̃ = c̄ − ⅓(c̄:1 ⊗ 1 + 1 ⊗ 1:c̄) + ⅑(1:c̄:1) 1⊗1
    + ⅔ tr τ̄ (I − ⅓ 1⊗1) − ⅔ (dev τ̄ ⊗ 1 + 1 ⊗ dev τ̄); iJ = 1/J."""
    tr = t0 + t1 + t2
    s = (t0 - tr / 3.0, t1 - tr / 3.0, t2 - tr / 3.0, t3, t4, t5)
    cI = (D[0, 0] + D[0, 1] + D[0, 2], D[1, 0] + D[1, 1] + D[1, 2],
          D[2, 0] + D[2, 1] + D[2, 2], D[3, 0] + D[3, 1] + D[3, 2],
          D[4, 0] + D[4, 1] + D[4, 2], D[5, 0] + D[5, 1] + D[5, 2])
    c = (cI[0] + cI[1] + cI[2]) / 9.0 - (2.0 / 9.0) * tr
    for I in range(6):
        rI = cI[I] / 3.0 + (2.0 / 3.0) * s[I]
        for K in range(6):
            v = D[I, K]
            if K < 3:
                v -= rI
            if I < 3:
                v -= cI[K] / 3.0 + (2.0 / 3.0) * s[K]
                if K < 3:
                    v += c
            if I == K:
                v += (2.0 / 3.0) * tr * (1.0 if I < 3 else 0.5)
            D[I, K] = v * iJ


@njit(**small)
def mooney_rivlin_tau(F00, F01, F02, F10, F11, F12, F20, F21, F22, f, c1, c2):
    """b̃ = f F Fᵀ (f = J^-2/3) and τ̄ = 2(c1 + c2 Ĩ1) b̃ − 2 c2 b̃² of the uncoupled
    Mooney-Rivlin, in Voigt components (00, 11, 22, 01, 12, 02): 12 scalars."""
    b0 = (F00 * F00 + F01 * F01 + F02 * F02) * f
    b1 = (F10 * F10 + F11 * F11 + F12 * F12) * f
    b2 = (F20 * F20 + F21 * F21 + F22 * F22) * f
    b3 = (F00 * F10 + F01 * F11 + F02 * F12) * f
    b4 = (F10 * F20 + F11 * F21 + F12 * F22) * f
    b5 = (F00 * F20 + F01 * F21 + F02 * F22) * f
    I1 = b0 + b1 + b2
    a = 2.0 * (c1 + c2 * I1)
    g = -2.0 * c2
    t0 = a * b0 + g * (b0 * b0 + b3 * b3 + b5 * b5)
    t1 = a * b1 + g * (b3 * b3 + b1 * b1 + b4 * b4)
    t2 = a * b2 + g * (b5 * b5 + b4 * b4 + b2 * b2)
    t3 = a * b3 + g * (b0 * b3 + b3 * b1 + b5 * b4)
    t4 = a * b4 + g * (b3 * b5 + b1 * b4 + b4 * b2)
    t5 = a * b5 + g * (b0 * b5 + b3 * b4 + b5 * b2)
    return b0, b1, b2, b3, b4, b5, t0, t1, t2, t3, t4, t5


@njit(**small)
def mooney_rivlin_point(code, mp, F, a0, sig, D, stiff):
    """Deviatoric σ̃ and c̃ of the uncoupled Mooney-Rivlin (code 3) and trans iso
    Mooney-Rivlin (code 4: + the fibre term, Weiss et al. 1996) in scalars (b̃ = J^-2/3 F Fᵀ,
    τ̄ = 2(c1 + c2 Ĩ1) b̃ − 2 c2 b̃², c̄ = 4 c2 (b̃⊗b̃ − b̃⊙b̃)). Returns J."""
    F00, F01, F02 = F[0, 0], F[0, 1], F[0, 2]
    F10, F11, F12 = F[1, 0], F[1, 1], F[1, 2]
    F20, F21, F22 = F[2, 0], F[2, 1], F[2, 2]
    J = (F00 * (F11 * F22 - F12 * F21) - F01 * (F10 * F22 - F12 * F20)
         + F02 * (F10 * F21 - F11 * F20))
    c1, c2 = mp[0], mp[1]
    f = J ** (-2.0 / 3.0)
    b0, b1, b2, b3, b4, b5, t0, t1, t2, t3, t4, t5 = mooney_rivlin_tau(
        F00, F01, F02, F10, F11, F12, F20, F21, F22, f, c1, c2)
    if stiff:
        sym_odot(b0, b1, b2, b3, b4, b5, 4.0 * c2, -4.0 * c2, D)
    if code == 4:
        c3, c4, c5, lm, c6 = mp[2], mp[3], mp[4], mp[5], mp[6]
        n0 = np.sqrt(a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2])
        v0 = (F00 * a0[0] + F01 * a0[1] + F02 * a0[2]) / n0
        v1 = (F10 * a0[0] + F11 * a0[1] + F12 * a0[2]) / n0
        v2 = (F20 * a0[0] + F21 * a0[1] + F22 * a0[2]) / n0
        lf = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        v0, v1, v2 = v0 / lf, v1 / lf, v2 / lf
        lt = lf * J ** (-1.0 / 3.0)
        sn = 0.0
        dsn = 0.0
        if lt >= 1.0:
            e = np.exp(c4 * (min(lt, lm) - 1.0))
            if lt >= lm:
                sn = c5 * lt + c6
                dsn = c5
            else:
                sn = c3 * (e - 1.0)
                dsn = c3 * c4 * e
        av = (v0 * v0, v1 * v1, v2 * v2, v0 * v1, v1 * v2, v0 * v2)
        t0 += sn * av[0]
        t1 += sn * av[1]
        t2 += sn * av[2]
        t3 += sn * av[3]
        t4 += sn * av[4]
        t5 += sn * av[5]
        if stiff:
            cf = lt * dsn - 2.0 * sn
            for I in range(6):
                for K in range(6):
                    D[I, K] += cf * av[I] * av[K]
    tr3 = (t0 + t1 + t2) / 3.0
    sig[0, 0] = (t0 - tr3) / J
    sig[1, 1] = (t1 - tr3) / J
    sig[2, 2] = (t2 - tr3) / J
    sig[0, 1] = sig[1, 0] = t3 / J
    sig[1, 2] = sig[2, 1] = t4 / J
    sig[0, 2] = sig[2, 0] = t5 / J
    if stiff:
        dev_project(D, t0, t1, t2, t3, t4, t5, 1.0 / J)
    return J


@njit(**opts)
def mooney_rivlin_lanes(oF, L, mp, pointwise, pbar, stiff, Fb, sb, Db, bl, tl, cl, ql, Jl,
                        pl, kl):
    """:func:`mooney_rivlin_point` (code 3) plus the volumetric terms — the three-field
    pressure ``pbar``, or U'(J) at the point when ``pointwise`` (as
    :func:`add_pointwise_volumetric`) — for the ``L`` elements of a batch side by side, from
    F at ``Fb[oF + (3i + j)·NB + l]`` into ``sb`` (σ) and ``Db`` (c). Every element's
    operations are the scalar functions', in their order, so the result is the same bit for
    bit while the loops over the batch vectorise. Scratch: bl, tl, cl (6·NB) hold b̃, τ̄ and
    the row sums of c̄, ql (2·NB) tr τ̄ and a projection term; Jl, pl, kl (NB) hold J, the
    pressure and its tangent term."""
    B = U(_BATCH)
    c1, c2 = mp[0], mp[1]
    for l in range(L):
        F00, F01, F02 = Fb[oF + l], Fb[oF + B + l], Fb[oF + U(2) * B + l]
        F10, F11, F12 = Fb[oF + U(3) * B + l], Fb[oF + U(4) * B + l], Fb[oF + U(5) * B + l]
        F20, F21, F22 = Fb[oF + U(6) * B + l], Fb[oF + U(7) * B + l], Fb[oF + U(8) * B + l]
        Jl[l] = (F00 * (F11 * F22 - F12 * F21) - F01 * (F10 * F22 - F12 * F20)
                 + F02 * (F10 * F21 - F11 * F20))
    for l in range(L):
        cl[l] = Jl[l] ** (-2.0 / 3.0)         # (a libm call per element; cl reused below)
    if pointwise:
        model, k = int(mp[8]), mp[7]
        for l in range(L):
            pU, d2 = volumetric(model, k, Jl[l])
            pl[l] = pU
            kl[l] = pU + Jl[l] * d2
    else:
        for l in range(L):
            pl[l] = pbar[l]
            kl[l] = pbar[l]
    for l in range(L):
        F00, F01, F02 = Fb[oF + l], Fb[oF + B + l], Fb[oF + U(2) * B + l]
        F10, F11, F12 = Fb[oF + U(3) * B + l], Fb[oF + U(4) * B + l], Fb[oF + U(5) * B + l]
        F20, F21, F22 = Fb[oF + U(6) * B + l], Fb[oF + U(7) * B + l], Fb[oF + U(8) * B + l]
        f = cl[l]
        b0, b1, b2, b3, b4, b5, t0, t1, t2, t3, t4, t5 = mooney_rivlin_tau(
            F00, F01, F02, F10, F11, F12, F20, F21, F22, f, c1, c2)
        bl[l], bl[B + l], bl[U(2) * B + l] = b0, b1, b2
        bl[U(3) * B + l], bl[U(4) * B + l], bl[U(5) * B + l] = b3, b4, b5
        tl[l], tl[B + l], tl[U(2) * B + l] = t0, t1, t2
        tl[U(3) * B + l], tl[U(4) * B + l], tl[U(5) * B + l] = t3, t4, t5
        J = Jl[l]
        tr3 = (t0 + t1 + t2) / 3.0
        pb = pl[l]
        sb[l] = (t0 - tr3) / J + pb
        sb[U(4) * B + l] = (t1 - tr3) / J + pb
        sb[U(8) * B + l] = (t2 - tr3) / J + pb
        sb[B + l] = sb[U(3) * B + l] = t3 / J
        sb[U(5) * B + l] = sb[U(7) * B + l] = t4 / J
        sb[U(2) * B + l] = sb[U(6) * B + l] = t5 / J
    if not stiff:
        return
    # c̄ = 4 c2 (b̃⊗b̃ − b̃⊙b̃) as sym_odot builds it
    alpha, beta = 4.0 * c2, -4.0 * c2
    h = 0.5 * beta
    for I in range(6):
        oI = U(I) * B
        for K in range(6):
            oK = U(K) * B
            o = U(6 * I + K) * B
            for l in range(L):
                Db[o + l] = alpha * bl[oI + l] * bl[oK + l]
    for l in range(L):
        b0, b1, b2 = bl[l], bl[B + l], bl[U(2) * B + l]
        b3, b4, b5 = bl[U(3) * B + l], bl[U(4) * B + l], bl[U(5) * B + l]
        Db[l] += beta * b0 * b0
        Db[U(7) * B + l] += beta * b1 * b1
        Db[U(14) * B + l] += beta * b2 * b2
        Db[U(21) * B + l] += h * (b0 * b1 + b3 * b3)
        Db[U(28) * B + l] += h * (b1 * b2 + b4 * b4)
        Db[U(35) * B + l] += h * (b0 * b2 + b5 * b5)
        v = beta * b3 * b3
        Db[U(1) * B + l] += v
        Db[U(6) * B + l] += v
        v = beta * b4 * b4
        Db[U(8) * B + l] += v
        Db[U(13) * B + l] += v
        v = beta * b5 * b5
        Db[U(2) * B + l] += v
        Db[U(12) * B + l] += v
        v = beta * b0 * b3
        Db[U(3) * B + l] += v
        Db[U(18) * B + l] += v
        v = beta * b3 * b5
        Db[U(4) * B + l] += v
        Db[U(24) * B + l] += v
        v = beta * b0 * b5
        Db[U(5) * B + l] += v
        Db[U(30) * B + l] += v
        v = beta * b3 * b1
        Db[U(9) * B + l] += v
        Db[U(19) * B + l] += v
        v = beta * b1 * b4
        Db[U(10) * B + l] += v
        Db[U(25) * B + l] += v
        v = beta * b3 * b4
        Db[U(11) * B + l] += v
        Db[U(31) * B + l] += v
        v = beta * b5 * b4
        Db[U(15) * B + l] += v
        Db[U(20) * B + l] += v
        v = beta * b4 * b2
        Db[U(16) * B + l] += v
        Db[U(26) * B + l] += v
        v = beta * b5 * b2
        Db[U(17) * B + l] += v
        Db[U(32) * B + l] += v
        v = h * (b3 * b4 + b5 * b1)
        Db[U(22) * B + l] += v
        Db[U(27) * B + l] += v
        v = h * (b0 * b4 + b5 * b3)
        Db[U(23) * B + l] += v
        Db[U(33) * B + l] += v
        v = h * (b3 * b2 + b4 * b5)
        Db[U(29) * B + l] += v
        Db[U(34) * B + l] += v
    # the deviatoric projection (dev_project), then the volumetric terms. Per element: the
    # row sums of c̄ (cl), tr τ̄ and (1:c̄:1)/9 − (2/9) tr τ̄ (ql), and each row's term
    # ⅓ (c̄:1)_I + ⅔ (dev τ̄)_I (into bl: b̃ is no longer needed)
    for I in range(6):
        oI = U(I) * B
        o0 = U(6 * I) * B
        for l in range(L):
            cl[oI + l] = Db[o0 + l] + Db[o0 + B + l] + Db[o0 + U(2) * B + l]
    for l in range(L):
        ql[l] = tl[l] + tl[B + l] + tl[U(2) * B + l]
        ql[B + l] = (cl[l] + cl[B + l] + cl[U(2) * B + l]) / 9.0 - (2.0 / 9.0) * ql[l]
    for I in range(6):
        oI = U(I) * B
        for l in range(L):
            sI = (tl[oI + l] - ql[l] / 3.0) if I < 3 else tl[oI + l]
            bl[oI + l] = cl[oI + l] / 3.0 + (2.0 / 3.0) * sI
    for I in range(6):
        oI = U(I) * B
        for K in range(6):
            oK = U(K) * B
            o = U(6 * I + K) * B
            for l in range(L):
                v = Db[o + l]
                if K < 3:
                    v -= bl[oI + l]
                if I < 3:
                    v -= bl[oK + l]
                    if K < 3:
                        v += ql[B + l]
                if I == K:
                    v += (2.0 / 3.0) * ql[l] * (1.0 if I < 3 else 0.5)
                v = v * (1.0 / Jl[l])
                if I < 3 and K < 3:
                    v += kl[l]
                if I == K:
                    v -= 2.0 * pl[l] * (1.0 if I < 3 else 0.5)
                Db[o + l] = v


@njit(**helper)
def sym_eig3(b, A, w, V):
    """Eigen-decomposition of the symmetric 3x3 ``b`` by cyclic Jacobi rotations (Golub & Van
    Loan §8.5): eigenvalues into w (3,), eigenvectors into the columns of V; A (3, 3) is
    scratch. No allocation and no LAPACK call per point (numba's eigh measured ~30 µs per
    hex8 element); converges quadratically, to machine precision in 4-6 sweeps."""
    for i in range(3):
        for j in range(3):
            A[i, j] = b[i, j]
            V[i, j] = 1.0 if i == j else 0.0
    for sweep in range(30):
        off = A[0, 1] * A[0, 1] + A[0, 2] * A[0, 2] + A[1, 2] * A[1, 2]
        dia = A[0, 0] * A[0, 0] + A[1, 1] * A[1, 1] + A[2, 2] * A[2, 2]
        if off <= 1e-36 * dia or off == 0.0:
            break
        for pr in range(3):
            p = 0 if pr != 2 else 1
            q = 1 if pr == 0 else 2
            apq = A[p, q]
            if apq == 0.0:
                continue
            theta = (A[q, q] - A[p, p]) / (2.0 * apq)
            if abs(theta) > 1e150:
                t = 0.5 / theta
            else:
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):
                akp, akq = A[k, p], A[k, q]
                A[k, p] = c * akp - s * akq
                A[k, q] = s * akp + c * akq
            for k in range(3):
                apk, aqk = A[p, k], A[q, k]
                A[p, k] = c * apk - s * aqk
                A[q, k] = s * apk + c * aqk
            for k in range(3):
                vkp, vkq = V[k, p], V[k, q]
                V[k, p] = c * vkp - s * vkq
                V[k, q] = s * vkp + c * vkq
    for i in range(3):
        w[i] = A[i, i]


@njit(**helper)
def principal_tangent(lam2, n, beta, dbeta, D):
    """D = J·c (Voigt) of an isotropic principal-stretch model (materials/ogden.py,
    ``principal_tangent``; Bonet & Wood eq. 6.90-6.92): squared stretches lam2 (3,),
    eigenvectors n (columns), principal Kirchhoff stresses beta (3,), dbeta = ∂β_a/∂ln λ_b."""
    for I in range(6):
        i, j = VI[I], VJ[I]
        for K in range(6):
            k, l = VI[K], VJ[K]
            s = 0.0
            for a in range(3):
                na = n[i, a] * n[j, a]
                for b in range(3):
                    s += na * dbeta[a, b] * (n[k, b] * n[l, b])
                s -= 2.0 * na * beta[a] * (n[k, a] * n[l, a])
            D[I, K] = s
    for pr in range(3):
        a = 0 if pr != 1 else 1
        b = 1 if pr == 0 else 2
        la, lb = lam2[a], lam2[b]
        d = la - lb
        if abs(d) <= 1e-8 * max(abs(la), abs(lb)):            # ogden.EQUAL_TOL
            g = (0.25 * (dbeta[a, a] - dbeta[b, a] + dbeta[b, b] - dbeta[a, b])
                 - 0.5 * (beta[a] + beta[b]))
        else:
            g = (beta[a] * lb - beta[b] * la) / d
        for I in range(6):
            i, j = VI[I], VJ[I]
            MI = n[i, a] * n[j, b] + n[i, b] * n[j, a]
            for K in range(6):
                k, l = VI[K], VJ[K]
                D[I, K] += g * MI * (n[k, a] * n[l, b] + n[k, b] * n[l, a])


@njit(**helper)
def ogden_point(code, mp, J, b, sig, D, stiff, S3, v6):
    """Ogden (5, uncoupled: deviatoric σ̃, c̃) and Ogden unconstrained (6: totals), as
    materials/ogden.py: mp[9:15] = c1..c6, mp[15:21] = m1..m6, mp[0] = cp (code 6).
    Scratch: S3 (5, 3, 3) slots 1-3, v6 (4, 6)."""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(b[i, j]):       # NaN out (the solver retries the step)
                for k in range(3):
                    for l in range(3):
                        sig[k, l] = np.nan
                for I in range(6):
                    for K in range(6):
                        D[I, K] = np.nan
                return
    n = S3[1]
    dbeta = S3[2]
    lam2 = v6[0]
    beta = v6[1]
    diag = v6[2]
    bbar = v6[3]
    sym_eig3(b, S3[3], lam2, n)
    for a in range(3):
        lam2[a] = max(lam2[a], 0.0)
        beta[a] = 0.0
        diag[a] = 0.0
        bbar[a] = 0.0
        for c2 in range(3):
            dbeta[a, c2] = 0.0
    if code == 5:
        f = J ** (-2.0 / 3.0)
        for t in range(6):
            c, m = mp[9 + t], mp[15 + t]
            if c != 0.0:
                for a in range(3):
                    lm = (lam2[a] * f) ** (0.5 * m)
                    bbar[a] += c / m * (lm - 1.0)
                    diag[a] += c * lm
        mean = (bbar[0] + bbar[1] + bbar[2]) / 3.0
        for a in range(3):
            beta[a] = bbar[a] - mean
        # P diag P, P = I - 1/3
        for a in range(3):
            for c2 in range(3):
                s = 0.0
                for q in range(3):
                    s += ((1.0 if a == q else 0.0) - 1.0 / 3.0) * diag[q] * \
                        ((1.0 if q == c2 else 0.0) - 1.0 / 3.0)
                dbeta[a, c2] = s
    else:
        cp = mp[0]
        for a in range(3):
            beta[a] = cp * J * (J - 1.0)
            for c2 in range(3):
                dbeta[a, c2] = cp * J * (2.0 * J - 1.0)
        for t in range(6):
            c, m = mp[9 + t], mp[15 + t]
            if c != 0.0:
                for a in range(3):
                    lm = lam2[a] ** (0.5 * m)
                    beta[a] += c / m * (lm - 1.0)
                    diag[a] += c * lm
        for a in range(3):
            dbeta[a, a] += diag[a]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(3):
                s += n[i, a] * beta[a] * n[j, a]
            sig[i, j] = s / J
    if stiff:
        principal_tangent(lam2, n, beta, dbeta, D)
        for I in range(6):
            for K in range(6):
                D[I, K] /= J


@njit(**small)
def add_pressure_tangent(D, p, kv):
    """D += kv 1⊗1 − 2p I (Voigt, I the symmetric identity): the tangent of a pressure p
    whose derivative gives kv (kv = p + J U''(J) at a point, p̄ for the three-field
    pressure, k for the coupled Mooney-Rivlin)."""
    for I in range(3):
        for K in range(3):
            D[I, K] += kv
    for I in range(6):
        D[I, I] -= 2.0 * p * (1.0 if I < 3 else 0.5)


@njit(**small)
def add_pointwise_volumetric(mp, J, sig, D, stiff):
    """The volumetric part U'(J) I and its tangent of an uncoupled material evaluated at the
    point (standard domain): k = mp[7], pressure model mp[8]."""
    pU, d2 = volumetric(int(mp[8]), mp[7], J)
    for i in range(3):
        sig[i, i] += pU
    if stiff:
        add_pressure_tangent(D, pU, pU + J * d2)


@njit(**helper)
def material_point(code, mp, F, a0, sig, D, stiff, pointwise_p, S3, v6):
    """σ and c at one point. Coupled: totals. Uncoupled: the deviatoric σ̃, c̃, plus the
    pointwise volumetric terms when ``pointwise_p`` (standard domain). Scratch: S3 (5, 3, 3),
    cbar (6, 6), v6 (4, 6)."""
    J = det3(F)
    b = S3[0]
    lcg(F, b)
    if code == 0:                      # neo-Hookean
        lam, mu = mp[0], mp[1]
        lnJ = np.log(J)
        for i in range(3):
            for j in range(3):
                sig[i, j] = mu / J * (b[i, j] - (1.0 if i == j else 0.0))
            sig[i, i] += lam * lnJ / J
        if stiff:
            for I in range(6):
                for K in range(6):
                    D[I, K] = 0.0
            a = lam / J
            c = 2.0 * (mu - lam * lnJ) / J
            for I in range(3):
                for K in range(3):
                    D[I, K] = a
            for I in range(6):
                D[I, I] += c * (1.0 if I < 3 else 0.5)
        return
    if code == 1:                      # isotropic elastic (St Venant-Kirchhoff)
        lam, mu = mp[0], mp[1]
        trE = 0.5 * ((b[0, 0] + b[1, 1] + b[2, 2]) - 3.0)
        b2 = S3[1]
        mm(b, b, b2)
        for i in range(3):
            for j in range(3):
                sig[i, j] = ((lam * trE - mu) * b[i, j] + mu * b2[i, j]) / J
        if stiff:
            sym_odot(b[0, 0], b[1, 1], b[2, 2], b[0, 1], b[1, 2], b[0, 2], lam, 2.0 * mu, D)
            for I in range(6):
                for K in range(6):
                    D[I, K] /= J
        return
    if code == 2:                      # coupled Mooney-Rivlin
        c1, c2, k = mp[0], mp[1], mp[2]
        b2 = S3[1]
        mm(b, b, b2)
        I1 = b[0, 0] + b[1, 1] + b[2, 2]
        pJ = k * np.log(J) - 2.0 * (c1 + 2.0 * c2)
        for i in range(3):
            for j in range(3):
                sig[i, j] = (2.0 * (c1 + c2 * I1) * b[i, j] - 2.0 * c2 * b2[i, j]
                             + (pJ if i == j else 0.0)) / J
        if stiff:
            sym_odot(b[0, 0], b[1, 1], b[2, 2], b[0, 1], b[1, 2], b[0, 2], 4.0 * c2, -4.0 * c2,
                     D)
            add_pressure_tangent(D, pJ, k)
            for I in range(6):
                for K in range(6):
                    D[I, K] /= J
        return
    if code == 6:                      # Ogden unconstrained (coupled)
        ogden_point(code, mp, J, b, sig, D, stiff, S3, v6)
        return
    if code == 5:                      # Ogden (uncoupled): deviatoric part, then U(J) below
        ogden_point(code, mp, J, b, sig, D, stiff, S3, v6)
        if pointwise_p:
            add_pointwise_volumetric(mp, J, sig, D, stiff)
        return


#: elements per parallel work item of :func:`kernel`, evaluated side by side: every array
#: of the batch holds the element index innermost, so the loops over it vectorise (AVX2)
#: while each element's arithmetic stays the scalar sequence of before, bit for bit. 64: on
#: the node-block loop alone 8 and 16 elements were 3x and 2x slower (the vector loops'
#: set-up dominates), 128 and 256 10-20 % slower (the hex8 stiffness batch, 24·24·64
#: doubles, is 295 kB, about the L2 cache); in the whole kernel 32-128 measure the same.
_BATCH = 64
#: the Voigt indices of (i, 0), (i, 1), (i, 2) for i = 0, 1, 2: the rows of the Voigt B
#: holding ∇N (row i of a node's 3 × 6 Bᵀ)
_R0 = (0, 3, 5)
_R1 = (3, 1, 4)
_R2 = (5, 4, 2)


@njit(parallel=True, **opts)
def kernel(code, mp, dN, w, J0inv, detJ0, V, x, a0, lam, three_field, stiff,
           fe, Ke, sigma, Jout, Jbar, pout):
    """Internal force, stiffness (Bᵀ D B + geometric + three-field dilatational term),
    Cauchy stress and J of ``ne`` elements; the 3·nn × 3·nn stiffness is built in its node
    blocks a ≤ b and mirrored (Bonet & Wood, Nonlinear Continuum Mechanics for Finite
    Element Analysis: the constitutive and initial-stress tangent and the mean-dilatation
    method), in parallel over batches of ``_BATCH`` elements (:func:`_batch`)."""
    ne = x.shape[0]
    nbatch = (ne + _BATCH - 1) // _BATCH
    mu = np.zeros((0, 1), np.int32)
    none = np.zeros(0, np.int64)
    for ib in prange(nbatch):
        _batch(ib * _BATCH, min(ne, (ib + 1) * _BATCH), code, mp, dN, w, J0inv, detJ0, V, x,
               a0, lam, three_field, stiff, fe, Ke, sigma, Jout, Jbar, pout, mu, Jbar, none)


@njit(parallel=True, **opts)
def kernel_assemble(code, mp, dN, w, J0inv, detJ0, V, x, a0, lam, three_field, stiff,
                    fe, Ke, sigma, Jout, Jbar, pout, mu, out, keep, chunk, order, starts):
    """:func:`kernel` with the stiffness added straight into a symmetric matrix's
    upper-triangle storage ``out``: ``out[mu[e, t]] += Ke[e, r, c]`` for the t-th local pair
    r ≤ c in row order (positions ≥ len(out) dropped), so the element matrices are never
    written out — except those of the elements with ``keep[e] ≥ 0``, which go to
    ``Ke[keep[e]]`` (the solver needs them for prescribed displacements). The elements run
    in chunks of ``chunk`` (a multiple of the batch), one colour of chunks at a time
    (``order``/``starts`` as in :func:`scatter_add_colored`), so no two threads add into one
    position."""
    ne = x.shape[0]
    for c in range(starts.shape[0] - 1):
        for t in prange(starts[c], starts[c + 1]):
            k = order[t]
            lo, hi = k * chunk, min(ne, (k + 1) * chunk)
            for e0 in range(lo, hi, _BATCH):
                _batch(e0, min(hi, e0 + _BATCH), code, mp, dN, w, J0inv, detJ0, V, x, a0, lam,
                       three_field, stiff, fe, Ke, sigma, Jout, Jbar, pout, mu, out, keep)


@njit(**opts)
def _batch(e0, e1, code, mp, dN, w, J0inv, detJ0, V, x, a0, lam, three_field, stiff,
           fe, Ke, sigma, Jout, Jbar, pout, mu, out, keep):
    """Elements e0 … e1 − 1 (at most _BATCH) of :func:`kernel` or :func:`kernel_assemble`
    (``mu`` with rows: add the stiffness into ``out``). A function of its own: with the
    batch written out inside the parallel loop, numba's parfor analysis took the first
    compilation from 29 to 42 s (no difference in speed). Batch arrays are flat and indexed
    with unsigned offsets (``U``): numba's negative-index wraparound of a signed offset would
    keep LLVM from vectorising the loops over the batch."""
    ne, nn = x.shape[0], x.shape[1]
    nq = dN.shape[0]
    nd = 3 * nn
    pp = 1 if a0.shape[0] > 1 else 0          # per-point fibres, or one for all
    NB = _BATCH
    B = U(NB)
    nl = min(NB, e1 - e0)
    L = U(nl)
    xb = np.empty(nd * NB)                # [(3a + i)·NB + l]
    Jt = np.empty(9 * NB)                 # [(3i + k)·NB + l]
    Ji = np.empty(9 * NB)
    J0 = np.empty(9 * NB)
    det = np.empty(NB)
    Gb = np.empty(nq * nd * NB)           # ∂N_a/∂x_j at point q: [(q·nd + 3a + j)·NB + l]
    Fb = np.empty(nq * 9 * NB)            # [(9q + 3i + j)·NB + l]
    dvb = np.empty(nq * NB)
    sb = np.empty(9 * NB)                 # σ (with the three-field pressure)
    Db = np.empty(36 * NB)                # c in Voigt form
    Xb = np.empty(18 * NB)                # (D·B_b)[I, k]·dv: [(6k + I)·NB + l]
    Tb = np.empty(3 * NB)                 # σ·∇N_b dv
    geo = np.empty(NB)
    Tt = np.empty(8 * mu.shape[1])         # 8 elements' upper triangles (direct)
    dq = np.empty(NB)
    feb = np.empty(nd * NB)
    Kb = np.empty(nd * nd * NB)           # [(r·nd + c)·NB + l], node blocks a ≤ b
    gv = np.empty(nd * NB)
    pbar = np.zeros(NB)
    bl = np.empty(6 * NB)
    tl = np.empty(6 * NB)
    cl = np.empty(6 * NB)
    ql = np.empty(2 * NB)
    Jl = np.empty(NB)
    pl = np.empty(NB)
    kl = np.empty(NB)
    kdil = np.zeros(NB)
    Fq = np.empty((3, 3))
    sig = np.empty((3, 3))
    D = np.empty((6, 6))
    S3 = np.empty((5, 3, 3))
    v6 = np.empty((4, 6))
    for l in range(nl):
        for a in range(nn):
            for i in range(3):
                xb[(3 * a + i) * NB + l] = x[e0 + l, a, i]
    # kinematics at all points
    vsum = np.zeros(NB)
    for q in range(nq):
        for i in range(3):
            for k in range(3):
                o = U((3 * i + k) * NB)
                for l in range(L):
                    Jt[o + l] = 0.0
                for a in range(nn):
                    ox = U((3 * a + i) * NB)
                    dNk = dN[q, a, k]
                    for l in range(L):
                        Jt[o + l] += xb[ox + l] * dNk
        for l in range(nl):
            for t in range(9):
                J0[t * NB + l] = J0inv[e0 + l, q, t // 3, t % 3]
        # the inverse Jacobian by cofactors
        for l in range(L):
            A00, A01, A02 = Jt[l], Jt[B + l], Jt[U(2) * B + l]
            A10, A11, A12 = Jt[U(3) * B + l], Jt[U(4) * B + l], Jt[U(5) * B + l]
            A20, A21, A22 = Jt[U(6) * B + l], Jt[U(7) * B + l], Jt[U(8) * B + l]
            o00 = A11 * A22 - A12 * A21
            o01 = A02 * A21 - A01 * A22
            o02 = A01 * A12 - A02 * A11
            o10 = A12 * A20 - A10 * A22
            o11 = A00 * A22 - A02 * A20
            o12 = A02 * A10 - A00 * A12
            o20 = A10 * A21 - A11 * A20
            o21 = A01 * A20 - A00 * A21
            o22 = A00 * A11 - A01 * A10
            d = A00 * o00 + A01 * o10 + A02 * o20
            det[l] = d
            Ji[l], Ji[B + l], Ji[U(2) * B + l] = o00 / d, o01 / d, o02 / d
            Ji[U(3) * B + l], Ji[U(4) * B + l], Ji[U(5) * B + l] = o10 / d, o11 / d, o12 / d
            Ji[U(6) * B + l], Ji[U(7) * B + l], Ji[U(8) * B + l] = o20 / d, o21 / d, o22 / d
        for a in range(nn):
            d0, d1, d2 = dN[q, a, 0], dN[q, a, 1], dN[q, a, 2]
            for j in range(3):
                o = U((q * nd + 3 * a + j) * NB)
                j0, j1, j2 = U(j) * B, U(3 + j) * B, U(6 + j) * B
                for l in range(L):
                    Gb[o + l] = d0 * Ji[j0 + l] + d1 * Ji[j1 + l] + d2 * Ji[j2 + l]
        # F = Jt · J0inv
        for i in range(3):
            for j in range(3):
                o = U((9 * q + 3 * i + j) * NB)
                a0o, a1o, a2o = U(3 * i) * B, U(3 * i + 1) * B, U(3 * i + 2) * B
                b0o, b1o, b2o = U(j) * B, U(3 + j) * B, U(6 + j) * B
                for l in range(L):
                    Fb[o + l] = (Jt[a0o + l] * J0[b0o + l] + Jt[a1o + l] * J0[b1o + l]
                                 + Jt[a2o + l] * J0[b2o + l])
        wq = w[q]
        oq = U(q * NB)
        for l in range(L):
            dvb[oq + l] = det[l] * wq
            vsum[l] += dvb[oq + l]
        for l in range(nl):
            Jout[e0 + l, q] = det[l] / detJ0[e0 + l, q]
    if three_field:
        for l in range(nl):
            e = e0 + l
            Jb = vsum[l] / V[e]
            pU, d2U = volumetric(int(mp[8]), mp[7], Jb)
            pbar[l] = lam[e] / Jb + pU
            Jbar[e] = Jb
            pout[e] = pbar[l]
            # the mean-dilatation stiffness factor of the kdil term below
            kdil[l] = (d2U - lam[e] / (Jb * Jb)) / V[e]
    for t in range(nd * NB):
        feb[t] = 0.0
    if stiff:
        for t in range(nd * nd * NB):
            Kb[t] = 0.0
    for q in range(nq):
        oq = U(q * NB)
        if code == 3:
            # Mooney-Rivlin side by side (the benchmark's and the knee cartilage's material)
            mooney_rivlin_lanes(U(9 * q * NB), L, mp, not three_field, pbar, stiff, Fb, sb, Db,
                                bl, tl, cl, ql, Jl, pl, kl)
            for l in range(nl):
                for t in range(9):
                    sigma[e0 + l, q, t // 3, t % 3] = sb[t * NB + l]
        else:
            # the material at each element's point q (scalar), into the batch
            for l in range(nl):
                e = e0 + l
                for i in range(3):
                    for j in range(3):
                        Fq[i, j] = Fb[(9 * q + 3 * i + j) * NB + l]
                if code == 3 or code == 4:
                    Jq = mooney_rivlin_point(code, mp, Fq, a0[e * pp, q * pp], sig, D, stiff)
                    if not three_field:
                        add_pointwise_volumetric(mp, Jq, sig, D, stiff)
                else:
                    material_point(code, mp, Fq, a0[e * pp, q * pp], sig, D, stiff,
                                   not three_field, S3, v6)
                if three_field:
                    pb = pbar[l]
                    for i in range(3):
                        sig[i, i] += pb
                    if stiff:
                        add_pressure_tangent(D, pb, pb)
                for i in range(3):
                    for j in range(3):
                        sigma[e, q, i, j] = sig[i, j]
                        sb[(3 * i + j) * NB + l] = sig[i, j]
                if stiff:
                    for I in range(6):
                        for K in range(6):
                            Db[(6 * I + K) * NB + l] = D[I, K]
        for l in range(L):
            dq[l] = dvb[oq + l]
        for a in range(nn):
            for i in range(3):
                o = U((3 * a + i) * NB)
                g0o = U((q * nd + 3 * a) * NB)
                s0, s1, s2 = U(i) * B, U(3 + i) * B, U(6 + i) * B
                for l in range(L):
                    feb[o + l] += (Gb[g0o + l] * sb[s0 + l] + Gb[g0o + B + l] * sb[s1 + l]
                                   + Gb[g0o + U(2) * B + l] * sb[s2 + l]) * dq[l]
        if not stiff:
            continue
        for b in range(nn):
            ob = U((q * nd + 3 * b) * NB)
            ob1, ob2 = ob + B, ob + U(2) * B
            # D·B_b dv: column k of B_b has rows _Rk holding ∇N_b
            for I in range(6):
                oI = U(6 * I) * B
                o0, o1, o2 = U(I) * B, U(6 + I) * B, U(12 + I) * B
                for l in range(L):
                    h0, h1, h2 = Gb[ob + l], Gb[ob1 + l], Gb[ob2 + l]
                    dvq = dq[l]
                    Xb[o0 + l] = (Db[oI + l] * h0 + Db[oI + U(3) * B + l] * h1
                                  + Db[oI + U(5) * B + l] * h2) * dvq
                    Xb[o1 + l] = (Db[oI + U(3) * B + l] * h0 + Db[oI + B + l] * h1
                                  + Db[oI + U(4) * B + l] * h2) * dvq
                    Xb[o2 + l] = (Db[oI + U(5) * B + l] * h0 + Db[oI + U(4) * B + l] * h1
                                  + Db[oI + U(2) * B + l] * h2) * dvq
            for l in range(L):
                h0, h1, h2 = Gb[ob + l], Gb[ob1 + l], Gb[ob2 + l]
                dvq = dq[l]
                s00, s01, s02 = sb[l] * dvq, sb[B + l] * dvq, sb[U(2) * B + l] * dvq
                s11, s12 = sb[U(4) * B + l] * dvq, sb[U(5) * B + l] * dvq
                s22 = sb[U(8) * B + l] * dvq
                Tb[l] = s00 * h0 + s01 * h1 + s02 * h2
                Tb[B + l] = s01 * h0 + s11 * h1 + s12 * h2
                Tb[U(2) * B + l] = s02 * h0 + s12 * h1 + s22 * h2
            for a in range(b + 1):
                oa0 = U((q * nd + 3 * a) * NB)
                oa1, oa2 = oa0 + B, oa0 + U(2) * B
                for l in range(L):
                    geo[l] = (Gb[oa0 + l] * Tb[l] + Gb[oa1 + l] * Tb[B + l]
                              + Gb[oa2 + l] * Tb[U(2) * B + l])
                for i in range(3):
                    # one row (three entries) of the node block per pass over the batch,
                    # ∇N_a loaded once for the three: 12 % less single-threaded kernel
                    # time than an entry per pass, the same sums bit for bit (all nine
                    # entries per pass were 20 % slower: not vectorised)
                    R = _R0 if i == 0 else (_R1 if i == 1 else _R2)
                    po = U(((3 * a + i) * nd + 3 * b) * NB)
                    pa, pb2 = po + B, po + U(2) * B
                    y0, y1, y2 = U(R[0]) * B, U(R[1]) * B, U(R[2]) * B
                    z0, z1, z2 = U(6 + R[0]) * B, U(6 + R[1]) * B, U(6 + R[2]) * B
                    w0, w1, w2 = U(12 + R[0]) * B, U(12 + R[1]) * B, U(12 + R[2]) * B
                    if i == 0:
                        for l in range(L):
                            g0, g1, g2 = Gb[oa0 + l], Gb[oa1 + l], Gb[oa2 + l]
                            Kb[po + l] += (g0 * Xb[y0 + l] + g1 * Xb[y1 + l]
                                           + g2 * Xb[y2 + l] + geo[l])
                            Kb[pa + l] += g0 * Xb[z0 + l] + g1 * Xb[z1 + l] + g2 * Xb[z2 + l]
                            Kb[pb2 + l] += g0 * Xb[w0 + l] + g1 * Xb[w1 + l] + g2 * Xb[w2 + l]
                    elif i == 1:
                        for l in range(L):
                            g0, g1, g2 = Gb[oa0 + l], Gb[oa1 + l], Gb[oa2 + l]
                            Kb[po + l] += g0 * Xb[y0 + l] + g1 * Xb[y1 + l] + g2 * Xb[y2 + l]
                            Kb[pa + l] += (g0 * Xb[z0 + l] + g1 * Xb[z1 + l]
                                           + g2 * Xb[z2 + l] + geo[l])
                            Kb[pb2 + l] += g0 * Xb[w0 + l] + g1 * Xb[w1 + l] + g2 * Xb[w2 + l]
                    else:
                        for l in range(L):
                            g0, g1, g2 = Gb[oa0 + l], Gb[oa1 + l], Gb[oa2 + l]
                            Kb[po + l] += g0 * Xb[y0 + l] + g1 * Xb[y1 + l] + g2 * Xb[y2 + l]
                            Kb[pa + l] += g0 * Xb[z0 + l] + g1 * Xb[z1 + l] + g2 * Xb[z2 + l]
                            Kb[pb2 + l] += (g0 * Xb[w0 + l] + g1 * Xb[w1 + l]
                                            + g2 * Xb[w2 + l] + geo[l])
    if stiff and three_field:
        # mean-dilatation term kdil (∫∇·δu)(∫∇·Δu), ∫∇N dv per element
        for t in range(nd * NB):
            gv[t] = 0.0
        for q in range(nq):
            oq = U(q * NB)
            for r in range(nd):
                o = U(r * NB)
                og = U((q * nd + r) * NB)
                for l in range(L):
                    gv[o + l] += Gb[og + l] * dvb[oq + l]
        for r in range(nd):
            orr = U(r * NB)
            for c in range(r - r % 3, nd):
                oc = U(c * NB)
                po = U((r * nd + c) * NB)
                for l in range(L):
                    Kb[po + l] += kdil[l] * gv[orr + l] * gv[oc + l]
    for l in range(nl):
        e = e0 + l
        for r in range(nd):
            fe[e, r] = feb[r * NB + l]
    if stiff and mu.shape[0] > 0:
        # into the upper-triangle storage, element by element: in each position the elements
        # add up in element order, as a scatter of the written-out matrices would (kept
        # bit for bit; entry by entry across 8 elements measured slower). Each 8 elements'
        # upper triangles are first copied out of the batch (one cache line of each batch
        # row) into Tt, so the scatter reads them contiguously: 6 % less kernel time than
        # reading the batch rows 512 bytes apart
        n = out.shape[0]
        nt = mu.shape[1]
        for l0 in range(0, nl, 8):
            l1 = min(l0 + 8, nl)
            t = 0
            for r in range(nd):
                for c in range(r, nd):
                    ob = U((r * nd + c) * NB)
                    for l in range(l0, l1):
                        Tt[(l - l0) * nt + t] = Kb[ob + U(l)]
                    t += 1
            for l in range(l0, l1):
                e = e0 + l
                ot = (l - l0) * nt
                for t in range(nt):
                    p = mu[e, t]
                    if p < n:
                        out[p] += Tt[ot + t]
        for l in range(nl):
            e = e0 + l
            ek = keep[e]
            if ek >= 0:
                for r in range(nd):
                    c0 = r - r % 3
                    for c in range(c0):
                        Ke[ek, r, c] = Kb[(c * nd + r) * NB + l]
                    for c in range(c0, nd):
                        Ke[ek, r, c] = Kb[(r * nd + c) * NB + l]
    elif stiff:
        # the upper node blocks, mirrored into the lower ones, 8 elements at a time (a cache
        # line of each batch row): one element at a time, the hex8's 576 lines (36 kB) would
        # not stay in the L1 cache between elements
        for l0 in range(0, nl, 8):
            l1 = min(l0 + 8, nl)
            for r in range(nd):
                c0 = r - r % 3
                for c in range(c0):
                    o = (c * nd + r) * NB
                    for l in range(l0, l1):
                        Ke[e0 + l, r, c] = Kb[o + l]
                for c in range(c0, nd):
                    o = (r * nd + c) * NB
                    for l in range(l0, l1):
                        Ke[e0 + l, r, c] = Kb[o + l]


@njit(cache=True, nogil=True)
def chunk_colors(lm, chunk, ncolor_max):
    """Greedy colouring of consecutive element chunks (``chunk`` elements each, in element
    order) so that no two chunks of one colour share an equation (``lm`` (ne, nd), negative =
    not an equation). Whole chunks keep the scatter's memory locality (neighbouring elements
    share rows); colouring single elements measured 2x slower than the serial loop. Returns
    (color per chunk, ncolors); ncolors = -1 when more than ``ncolor_max`` (≤ 63) colours
    would be needed."""
    ne, nd = lm.shape
    nch = (ne + chunk - 1) // chunk
    neq = 0
    for e in range(ne):
        for i in range(nd):
            if lm[e, i] + 1 > neq:
                neq = lm[e, i] + 1
    used = np.zeros(max(neq, 1), dtype=np.int64)       # bit c: colour c already touches it
    color = np.empty(nch, dtype=np.int64)
    ncol = 0
    for k in range(nch):
        lo, hi = k * chunk, min(ne, (k + 1) * chunk)
        mask = 0
        for e in range(lo, hi):
            for i in range(nd):
                q = lm[e, i]
                if q >= 0:
                    mask |= used[q]
        c = 0
        while (mask >> c) & 1:
            c += 1
        if c >= ncolor_max:
            return color, -1
        color[k] = c
        if c + 1 > ncol:
            ncol = c + 1
        bit = np.int64(1) << c
        for e in range(lo, hi):
            for i in range(nd):
                q = lm[e, i]
                if q >= 0:
                    used[q] |= bit
    return color, ncol


@njit(parallel=True, cache=True, nogil=True)
def scatter_add_colored(m, Ke, rows, chunk, order, starts, via, out):
    """out[m[i, r, c]] += Ke[rows[i], r, c] (positions ≥ len(out) dropped), in parallel over
    the element chunks of one colour at a time (``order`` lists the chunks colour by colour,
    ``starts`` the colour boundaries; chunk k = elements k·chunk … (k+1)·chunk − 1), so no
    two threads add into one position. ``rows`` maps the map's element i to its row of Ke
    (an empty array = identity); ``via`` (non-empty) maps the positions first
    (out[via[m[i, r, c]]], positions ≥ len(via) dropped)."""
    n = out.shape[0]
    nv = via.shape[0]
    ne, nd1, nd2 = m.shape[0], m.shape[1], m.shape[2]
    ident = rows.shape[0] == 0
    for c in range(starts.shape[0] - 1):
        for t in prange(starts[c], starts[c + 1]):
            k = order[t]
            for i in range(k * chunk, min(ne, (k + 1) * chunk)):
                e = i if ident else rows[i]
                for r in range(nd1):
                    for j in range(nd2):
                        p = m[i, r, j]
                        if nv > 0:
                            p = via[p] if p < nv else n
                        if p < n:
                            out[p] += Ke[e, r, j]


@njit(cache=True, nogil=True)
def scatter_add(m, Ke, via, out):
    """out[m[e, i, j]] += Ke[e, i, j], skipping positions ≥ len(out) (the dump slot);
    ``via`` (non-empty) maps the positions first, as in :func:`scatter_add_colored`."""
    n = out.shape[0]
    nv = via.shape[0]
    mf = m.reshape(-1)
    kf = Ke.reshape(-1)
    for t in range(mf.shape[0]):
        p = mf[t]
        if nv > 0:
            p = via[p] if p < nv else n
        if p < n:
            out[p] += kf[t]


@njit(cache=True, nogil=True)
def block_positions(indptr, indices, lm, dump, out):
    """out[e, i, j] = position of the coupling (lm[e, i], lm[e, j]) in the CSR structure
    (``indptr``, sorted ``indices``), ``dump`` where either equation is negative, −1 where
    the coupling is missing; a binary search within the row (a row equal to the previous one
    — consecutive points of one facet pair — copies its positions). Returns the number of
    missing couplings."""
    ne, nd = lm.shape
    nmiss = 0
    for e in range(ne):
        if e > 0:
            # consecutive points of one facet usually share their block: copy its positions
            same = True
            for i in range(nd):
                if lm[e, i] != lm[e - 1, i]:
                    same = False
                    break
            if same:
                for i in range(nd):
                    for j in range(nd):
                        out[e, i, j] = out[e - 1, i, j]
                        if out[e, i, j] == -1:
                            nmiss += 1
                continue
        for i in range(nd):
            r = lm[e, i]
            if r < 0:
                for j in range(nd):
                    out[e, i, j] = dump
                continue
            lo0, hi0 = indptr[r], indptr[r + 1]
            for j in range(nd):
                c = lm[e, j]
                if c < 0:
                    out[e, i, j] = dump
                    continue
                lo, hi = lo0, hi0
                while lo < hi:
                    mid = (lo + hi) >> 1
                    if indices[mid] < c:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo >= hi0 or indices[lo] != c:
                    out[e, i, j] = -1
                    nmiss += 1
                else:
                    out[e, i, j] = lo
    return nmiss


@njit(parallel=True, cache=True, nogil=True)
def rigid_condense(Ke, rows, pos, coef, out):
    """out[e] = Tᵀ Ke[rows[e]] T for each element row e touching rigid nodes, where the (k, W)
    map T from generalised to node DOFs has at most 4 entries per node DOF i: coef[e, i, a] in
    column pos[e, i, a] (columns ≥ W: none). With T that sparse, K T costs k·k·4 and Tᵀ(K T)
    k·4·W multiply-adds instead of the dense products' k·k·W + k·W·W (hex8 against one body:
    2.3k instead of 19k)."""
    nr, k = pos.shape[0], pos.shape[1]
    W = out.shape[1]
    nchunk = (nr + 63) // 64
    for ch in prange(nchunk):
        M = np.empty((k, W))                   # K T, one buffer per 64 elements
        for e in range(64 * ch, min(nr, 64 * ch + 64)):
            Kr = Ke[rows[e]]
            for i in range(k):
                for v in range(W):
                    M[i, v] = 0.0
            for i in range(k):
                for j in range(k):
                    kij = Kr[i, j]
                    for b in range(4):
                        v = pos[e, j, b]
                        if v < W:
                            M[i, v] += kij * coef[e, j, b]
            for w in range(W):
                for v in range(W):
                    out[e, w, v] = 0.0
            for i in range(k):
                for a in range(4):
                    w = pos[e, i, a]
                    if w < W:
                        ca = coef[e, i, a]
                        for v in range(W):
                            out[e, w, v] += ca * M[i, v]
