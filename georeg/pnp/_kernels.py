"""Compiled (numba) kernels of the RANSAC/LD inner loop: Lambda Twist P3P, the first-order
covariance of a P3P pose, Mahalanobis gating, single-pose Gauss-Newton and the attitude
Jacobian.

Each kernel is a scalar transcription of a numpy reference elsewhere in :mod:`georeg.pnp`
(named in its docstring), with the same formulas, guards and branch rules, so results agree
with the reference to rounding (tests in ``tests/pnp/test_kernels.py``). They exist because the
references spend their time in numpy's per-call overhead on tiny arrays (3x3, 6x6, a few
hypotheses), not in arithmetic. Kernels are compiled on first use and cached on disk
(``cache=True``); ``error_model="numpy"`` makes divisions by zero give inf/NaN as numpy does,
and ``fastmath=False`` keeps IEEE semantics (NaN comparisons are False, as the references rely
on).

Only the typed wrappers at the bottom of the module are meant to be called from Python.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._numba import kernel as _jit

__all__ = [
    "lambda_twist",
    "p3p_covariances",
    "mahalanobis",
    "deleted_mahalanobis",
    "gauss_newton_shared",
    "hpr_jacobian_analytic",
    "duplicate_rows",
]

F64 = NDArray[np.float64]


#: Relative residual of the leg equations above which a P3P candidate is rejected
#: (``georeg.pnp.p3p._LEG_TOL``).
_LEG_TOL = 1e-6


# ---------------------------------------------------------------------------------------------
# small scalar helpers
# ---------------------------------------------------------------------------------------------
@_jit
def _real_cubic_root(c3: float, c2: float, c1: float, c0: float) -> float:
    """Scalar ``georeg.pnp.p3p._real_cubic_root``."""
    c3s = c3 if c3 != 0 else 1.0
    a = c2 / c3s
    b = c1 / c3s
    c = c0 / c3s
    p = b - a * a / 3.0
    q = 2.0 * a**3 / 27.0 - a * b / 3.0 + c
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    sd = np.sqrt(max(disc, 0.0)) if disc == disc else np.nan
    one = np.cbrt(-q / 2.0 + sd) + np.cbrt(-q / 2.0 - sd)
    mp = -p / 3.0
    m = 2.0 * np.sqrt(mp if mp > 0.0 else 0.0) if mp == mp else np.nan
    arg = 3.0 * q / (p * (m if m > 0 else 1.0))
    if arg < -1.0:
        arg = -1.0
    elif arg > 1.0:
        arg = 1.0
    phi = np.arccos(arg) / 3.0
    pick = m * np.cos(phi)
    best = abs(pick)
    for i in range(1, 3):
        t = m * np.cos(phi - 2.0 * np.pi * i / 3.0)
        if abs(t) > best:  # argmax: first of equal maxima; NaN never wins (as np.argmax)
            best = abs(t)
            pick = t
    x = (one if disc > 0 else pick) - a / 3.0
    for _ in range(2):  # Newton polish, kept only where it helps
        f = ((c3 * x + c2) * x + c1) * x + c0
        df = (3 * c3 * x + 2 * c2) * x + c1
        xn = x - f / (df if df != 0 else 1.0)
        fn = ((c3 * xn + c2) * xn + c1) * xn + c0
        if df != 0 and abs(fn) < abs(f):
            x = xn
    return x


@_jit
def _eigh3(A: F64, w: F64, V: F64, a: F64) -> None:
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    Writes eigenvalues ``w`` (3,) and eigenvectors as the columns of ``V`` (3, 3), in no
    particular order; accurate to rounding relative to the matrix norm (as LAPACK's). ``a``
    (3, 3) is scratch.
    """
    a[:, :] = A
    for i in range(3):
        for j in range(3):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(32):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2] + 2.0 * off
        if off <= 1e-32 * scale or off == 0.0 or not off == off:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):  # a <- a G  (columns p, q)
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(3):  # a <- G^T a  (rows p, q)
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                a[p, q] = 0.0
                a[q, p] = 0.0
                for k in range(3):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(3):
        w[i] = a[i, i]


@_jit
def _lu_inverse6(A: F64, out: F64) -> float:
    """Inverse of a 6x6 matrix by Gauss-Jordan with partial pivoting; returns the determinant
    (0 when a pivot vanishes, ``out`` is then undefined)."""
    n = 6
    a = A.copy()
    for i in range(n):
        for j in range(n):
            out[i, j] = 1.0 if i == j else 0.0
    det = 1.0
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > big:
                big = abs(a[r, col])
                piv = r
        if a[piv, col] == 0.0:
            return 0.0
        if piv != col:
            det = -det
            for j in range(n):
                t = a[col, j]
                a[col, j] = a[piv, j]
                a[piv, j] = t
                t = out[col, j]
                out[col, j] = out[piv, j]
                out[piv, j] = t
        d = a[col, col]
        det *= d
        inv_d = 1.0 / d
        for j in range(n):
            a[col, j] *= inv_d
            out[col, j] *= inv_d
        for r in range(n):
            if r != col:
                fct = a[r, col]
                if fct != 0.0:
                    for j in range(n):
                        a[r, j] -= fct * a[col, j]
                        out[r, j] -= fct * out[col, j]
    return det


@_jit
def _solve6(A: F64, b: F64, x: F64) -> None:
    """``x = A^-1 b`` for a 6x6 system by Gaussian elimination with partial pivoting."""
    n = 6
    a = A.copy()
    y = b.copy()
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > big:
                big = abs(a[r, col])
                piv = r
        if piv != col:
            for j in range(n):
                t = a[col, j]
                a[col, j] = a[piv, j]
                a[piv, j] = t
            t = y[col]
            y[col] = y[piv]
            y[piv] = t
        d = a[col, col]
        for r in range(col + 1, n):
            fct = a[r, col] / d
            if fct != 0.0:
                for j in range(col, n):
                    a[r, j] -= fct * a[col, j]
                y[r] -= fct * y[col]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, n):
            s -= a[i, j] * x[j]
        x[i] = s / a[i, i]


# ---------------------------------------------------------------------------------------------
# Lambda Twist P3P  (reference: georeg.pnp.p3p._lambda_twist_soa + p3p_batch)
# ---------------------------------------------------------------------------------------------
@_jit
def _leg_resid(
    l1: float, l2: float, l3: float, f: F64, a12: float, a13: float, a23: float, r: F64, jac: F64
) -> None:
    """Leg residuals ``|l_i f_i - l_j f_j|^2 - a_ij`` and their 6 nonzero derivatives."""
    u12x = l1 * f[0, 0] - l2 * f[1, 0]
    u12y = l1 * f[0, 1] - l2 * f[1, 1]
    u12z = l1 * f[0, 2] - l2 * f[1, 2]
    u13x = l1 * f[0, 0] - l3 * f[2, 0]
    u13y = l1 * f[0, 1] - l3 * f[2, 1]
    u13z = l1 * f[0, 2] - l3 * f[2, 2]
    u23x = l2 * f[1, 0] - l3 * f[2, 0]
    u23y = l2 * f[1, 1] - l3 * f[2, 1]
    u23z = l2 * f[1, 2] - l3 * f[2, 2]
    r[0] = (u12x * u12x + u12y * u12y + u12z * u12z) - a12
    r[1] = (u13x * u13x + u13y * u13y + u13z * u13z) - a13
    r[2] = (u23x * u23x + u23y * u23y + u23z * u23z) - a23
    jac[0] = 2 * (f[0, 0] * u12x + f[0, 1] * u12y + f[0, 2] * u12z)
    jac[1] = -2 * (f[1, 0] * u12x + f[1, 1] * u12y + f[1, 2] * u12z)
    jac[2] = 2 * (f[0, 0] * u13x + f[0, 1] * u13y + f[0, 2] * u13z)
    jac[3] = -2 * (f[2, 0] * u13x + f[2, 1] * u13y + f[2, 2] * u13z)
    jac[4] = 2 * (f[1, 0] * u23x + f[1, 1] * u23y + f[1, 2] * u23z)
    jac[5] = -2 * (f[2, 0] * u23x + f[2, 1] * u23y + f[2, 2] * u23z)


@_jit
def _dot3(a: F64, b: F64) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _cross3(a: F64, b: F64, out: F64) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@_jit
def _matvec3(A: F64, v: F64, out: F64) -> None:
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]


@_jit
def _matmul3(A: F64, B: F64) -> F64:
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


@_jit
def _unit3(v: F64) -> None:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if not n > 0:
        n = 1.0
    v[0] /= n
    v[1] /= n
    v[2] /= n


@_jit
def _det_cols(c0: F64, c1: F64, c2: F64) -> float:
    return (
        c0[0] * (c1[1] * c2[2] - c1[2] * c2[1])
        + c0[1] * (c1[2] * c2[0] - c1[0] * c2[2])
        + (c0[2] * (c1[0] * c2[1] - c1[1] * c2[0]))
    )


@_jit
def _lambda_twist_one(
    x: F64,
    f: F64,
    Rout: F64,
    Cout: F64,
    ok: NDArray[np.bool_],
    refine: int,
    W: F64,
    J6: F64,
) -> None:
    """Lambda Twist on one recentred triple ``x`` (3, 3) with unit bearings ``f`` (3, 3).

    Writes the four candidate slots ``Rout`` (4, 3, 3), ``Cout`` (4, 3) (recentred frame) and
    ``ok`` (4,), in the reference's slot order. ``W`` (>= 43, 3) and ``J6`` (12,) are scratch:
    views into them replace temporaries, whose heap allocations would dominate the kernel.
    """
    D1 = W[0:3]
    D2 = W[3:6]
    D0 = W[6:9]
    E = W[9:12]
    Ea = W[12:15]
    L = W[15:19]
    Y = W[19:22]
    sig = W[22]
    e1 = W[23]
    e2 = W[24]
    e3 = W[25]
    Dv = W[26]
    vv = W[27]
    r = W[28]
    rn = W[29]
    gx1 = W[30]
    gx2 = W[31]
    gx3 = W[32]
    gy1 = W[33]
    gy2 = W[34]
    gy3 = W[35]
    d2 = W[36]
    ym = W[37]
    xm = W[38]
    jac = J6[0:6]
    jn = J6[6:12]
    a12 = 0.0
    a13 = 0.0
    a23 = 0.0
    for c in range(3):
        t12 = x[0, c] - x[1, c]
        t13 = x[0, c] - x[2, c]
        t23 = x[1, c] - x[2, c]
        a12 += t12 * t12
        a13 += t13 * t13
        a23 += t23 * t23
    b12 = -2 * _dot3(f[0], f[1])
    b13 = -2 * _dot3(f[0], f[2])
    b23 = -2 * _dot3(f[1], f[2])
    # Side lengths relative to the triangle, so that thresholds are scale-free.
    s2 = (a12 + a13 + a23) / 3.0
    if not s2 > 0:
        s2 = 1.0
    a12 /= s2
    a13 /= s2
    a23 /= s2
    D1[0, 0] = a23
    D1[0, 1] = a23 * b12 / 2
    D1[0, 2] = 0.0
    D1[1, 0] = a23 * b12 / 2
    D1[1, 1] = a23 - a12
    D1[1, 2] = -a12 * b23 / 2
    D1[2, 0] = 0.0
    D1[2, 1] = -a12 * b23 / 2
    D1[2, 2] = -a12
    D2[0, 0] = a23
    D2[0, 1] = 0.0
    D2[0, 2] = a23 * b13 / 2
    D2[1, 0] = 0.0
    D2[1, 1] = -a13
    D2[1, 2] = -a13 * b23 / 2
    D2[2, 0] = a23 * b13 / 2
    D2[2, 1] = -a13 * b23 / 2
    D2[2, 2] = a23 - a13
    u0, u1, u2 = D1[0], D1[1], D1[2]  # columns = rows (symmetric)
    v0, v1, v2 = D2[0], D2[1], D2[2]
    c3 = _det_cols(v0, v1, v2)
    c2 = _det_cols(u0, v1, v2) + _det_cols(v0, u1, v2) + _det_cols(v0, v1, u2)
    c1 = _det_cols(v0, u1, u2) + _det_cols(u0, v1, u2) + _det_cols(u0, u1, v2)
    c0 = _det_cols(u0, u1, u2)
    # If det(D2) is the smaller end, solve the reversed pencil D2 + mu D1 instead.
    if abs(c3) < abs(c0):
        wa = _real_cubic_root(c0, c1, c2, c3)
        wb = 1.0
    else:
        wa = 1.0
        wb = _real_cubic_root(c3, c2, c1, c0)
    good = True
    for i in range(3):
        for j in range(3):
            D0[i, j] = wa * D1[i, j] + wb * D2[i, j]
            if not np.isfinite(D0[i, j]):
                good = False
    if not good:
        D0[:, :] = 0.0
    _eigh3(D0, sig, E, Ea)
    o0, o1, o2 = 0, 1, 2  # insertion sort by decreasing |sigma| (stable)
    if abs(sig[o1]) > abs(sig[o0]):
        o0, o1 = o1, o0
    if abs(sig[o2]) > abs(sig[o1]):
        o1, o2 = o2, o1
        if abs(sig[o1]) > abs(sig[o0]):
            o0, o1 = o1, o0
    for c in range(3):
        e1[c] = E[c, o0]
        e2[c] = E[c, o1]
        e3[c] = E[c, o2]
    s1 = sig[o0]
    s2_ = sig[o1]
    good = good and s1 * s2_ < 0
    ratio = -s2_ / (s1 if s1 != 0 else 1.0)
    s = math.sqrt(ratio if ratio > 0.0 else 0.0) if ratio == ratio else math.nan
    # On a line of the degenerate conic D1 and D2 are proportional; use the one not obtained
    # by cancellation.
    Dq = D2 if abs(wb) < abs(wa) else D1
    _matvec3(Dq, e3, Dv)
    A3 = _dot3(e3, Dv)
    asum = a12 + a13 + a23
    slot = 0
    for sgn in (1.0, -1.0):
        for i in range(3):
            vv[i] = s * e1[i] + sgn * e2[i]
        _unit3(vv)
        _matvec3(Dq, vv, Dv)
        B = _dot3(e3, Dv)
        Cq = _dot3(vv, Dv)
        disc = B * B - A3 * Cq
        sq = math.sqrt(disc if disc > 0.0 else 0.0) if disc == disc else math.nan
        q = -(B + (1.0 if B >= 0 else -1.0) * sq)
        for branch in range(2):
            if branch == 0:
                al = q
                be = A3
            else:
                al = Cq
                be = q
            l1 = al * e3[0] + be * vv[0]
            l2 = al * e3[1] + be * vv[1]
            l3 = al * e3[2] + be * vv[2]
            S = 2 * (l1 * l1 + l2 * l2 + l3 * l3) + b12 * l1 * l2 + b13 * l1 * l3 + b23 * l2 * l3
            m = math.sqrt(asum / (S if S > 0 else 1.0)) if S == S else math.nan
            if l1 + l2 + l3 < 0:
                m = -m
            L[slot, 0] = m * l1
            L[slot, 1] = m * l2
            L[slot, 2] = m * l3
            ok[slot] = (
                good
                and disc >= 0
                and S > 0
                and L[slot, 0] > 0
                and L[slot, 1] > 0
                and L[slot, 2] > 0
            )
            slot += 1
    amax = max(max(a12, a13), a23)
    for k in range(4):
        if not ok[k]:
            # The reference refines rejected slots too; their legs only enter the duplicate
            # tolerance below (1e-6 of the largest leg), where refinement changes nothing.
            continue
        L1 = L[k, 0]
        L2 = L[k, 1]
        L3 = L[k, 2]
        _leg_resid(L1, L2, L3, f, a12, a13, a23, r, jac)
        # Step length halved after a rejected step (two close solutions make the Jacobian
        # nearly singular).
        alpha = 1.0
        for _ in range(refine):  # Gauss-Newton on the three leg equations, Cramer's rule
            j11, j12, j21, j23, j32, j33 = jac[0], jac[1], jac[2], jac[3], jac[4], jac[5]
            dt = -j11 * j23 * j32 - j12 * j21 * j33
            dts = dt if dt != 0 else 1.0
            x1 = (r[0] * (-j23 * j32) - j12 * (r[1] * j33 - j23 * r[2])) / dts
            x2 = (j11 * (r[1] * j33 - j23 * r[2]) - r[0] * (j21 * j33)) / dts
            x3 = (j11 * (-j32 * r[1]) - j12 * (j21 * r[2]) + r[0] * (j21 * j32)) / dts
            n1 = L1 - alpha * x1
            n2 = L2 - alpha * x2
            n3 = L3 - alpha * x3
            _leg_resid(n1, n2, n3, f, a12, a13, a23, rn, jn)
            if (
                dt != 0
                and abs(rn[0]) + abs(rn[1]) + abs(rn[2]) < abs(r[0]) + abs(r[1]) + abs(r[2])
                and n1 > 0
                and n2 > 0
                and n3 > 0
            ):
                L1 = n1
                L2 = n2
                L3 = n3
                for i in range(3):
                    r[i] = rn[i]
                for i in range(6):
                    jac[i] = jn[i]
                alpha = 1.0
            else:
                alpha = 0.5 * alpha
        res = max(max(abs(r[0]), abs(r[1])), abs(r[2])) / amax
        ok[k] = ok[k] and res < _LEG_TOL
        L[k, 0] = L1
        L[k, 1] = L2
        L[k, 2] = L3
    sc = math.sqrt(s2)
    top = -np.inf
    nan_top = False
    for k in range(4):
        for c in range(3):
            L[k, c] *= sc
            if L[k, c] != L[k, c]:
                nan_top = True
            elif L[k, c] > top:
                top = L[k, c]
    if nan_top:
        top = math.nan
    # Duplicates (double roots) -> keep the first copy.
    for i in range(1, 4):
        for j in range(i):
            if ok[j]:
                dmax = max(
                    max(abs(L[i, 0] - L[j, 0]), abs(L[i, 1] - L[j, 1])), abs(L[i, 2] - L[j, 2])
                )
                if dmax <= 1e-6 * top:
                    ok[i] = False
    # Pose: rotate the world triangle's frame onto the camera triangle's.
    for c in range(3):
        gx1[c] = x[1, c] - x[0, c]
        d2[c] = x[2, c] - x[0, c]
        xm[c] = (x[0, c] + x[1, c] + x[2, c]) / 3.0
    _cross3(gx1, d2, gx3)
    _unit3(gx1)
    _unit3(gx3)
    _cross3(gx3, gx1, gx2)
    for k in range(4):
        if not ok[k]:
            continue  # discarded by the caller
        for i in range(3):
            for c in range(3):
                Y[i, c] = L[k, i] * f[i, c]
        for c in range(3):
            gy1[c] = Y[1, c] - Y[0, c]
            d2[c] = Y[2, c] - Y[0, c]
        _cross3(gy1, d2, gy3)
        _unit3(gy1)
        _unit3(gy3)
        _cross3(gy3, gy1, gy2)
        for i in range(3):
            for j in range(3):
                Rout[k, i, j] = gy1[i] * gx1[j] + gy2[i] * gx2[j] + gy3[i] * gx3[j]
        for c in range(3):
            ym[c] = (Y[0, c] + Y[1, c] + Y[2, c]) / 3.0
        for j in range(3):
            Cout[k, j] = xm[j] - (
                Rout[k, 0, j] * ym[0] + Rout[k, 1, j] * ym[1] + Rout[k, 2, j] * ym[2]
            )


@_jit
def _lambda_twist_batch(
    world: F64, bearings: F64, refine: int
) -> tuple[F64, F64, NDArray[np.bool_]]:
    k = world.shape[0]
    R = np.full((k, 4, 3, 3), np.nan)
    C = np.full((k, 4, 3), np.nan)
    valid = np.zeros((k, 4), dtype=np.bool_)
    x = np.empty((3, 3))
    f = np.empty((3, 3))
    off = np.empty(3)
    Rs = np.empty((4, 3, 3))
    Cs = np.empty((4, 3))
    vs = np.zeros(4, dtype=np.bool_)
    W = np.empty((40, 3))
    J6 = np.empty(12)
    for t in range(k):
        finite = True
        forward = True
        for c in range(3):
            off[c] = (world[t, 0, c] + world[t, 1, c] + world[t, 2, c]) / 3.0
        for i in range(3):
            n = math.sqrt(
                bearings[t, i, 0] * bearings[t, i, 0]
                + bearings[t, i, 1] * bearings[t, i, 1]
                + bearings[t, i, 2] * bearings[t, i, 2]
            )
            if not n > 0:
                n = 1.0
            for c in range(3):
                x[i, c] = world[t, i, c] - off[c]
                f[i, c] = bearings[t, i, c] / n
                if not (np.isfinite(x[i, c]) and np.isfinite(f[i, c])):
                    finite = False
            if not f[i, 2] > 0:
                forward = False
        if not (finite and forward):
            continue  # no valid slot (the reference computes them and then discards them)
        _lambda_twist_one(x, f, Rs, Cs, vs, refine, W, J6)
        out = 0
        for s in range(4):
            if not vs[s]:
                continue
            if not (np.isfinite(Cs[s, 0]) and np.isfinite(Cs[s, 1]) and np.isfinite(Cs[s, 2])):
                continue
            for i in range(3):
                for j in range(3):
                    R[t, out, i, j] = Rs[s, i, j]
                C[t, out, i] = Cs[s, i] + off[i]
            valid[t, out] = True
            out += 1
    return R, C, valid


# ---------------------------------------------------------------------------------------------
# P3P pose covariance  (reference: georeg.pnp.resect.LocationModel.fit_minimal)
# ---------------------------------------------------------------------------------------------
@_jit
def _projection_jacobian_rows(R: F64, C: F64, X: F64, J: F64, row: int) -> float:
    """Write d(x, y)/d(dC, dtheta) of point X into rows ``row, row + 1`` of J; return depth.

    Same formula and clamping as ``georeg.pnp._geometry.projection_jacobian``.
    """
    d0 = X[0] - C[0]
    d1 = X[1] - C[1]
    d2 = X[2] - C[2]
    xc = R[0, 0] * d0 + R[0, 1] * d1 + R[0, 2] * d2
    yc = R[1, 0] * d0 + R[1, 1] * d1 + R[1, 2] * d2
    zc = R[2, 0] * d0 + R[2, 1] * d1 + R[2, 2] * d2
    zs = 1e-12 if abs(zc) < 1e-12 else zc
    iz = 1.0 / zs
    p02 = -xc * iz * iz
    p12 = -yc * iz * iz
    for k in range(3):
        J[row, k] = -(iz * R[0, k] + p02 * R[2, k])
        J[row + 1, k] = -(iz * R[1, k] + p12 * R[2, k])
    # P @ (-[Xc]x), -[Xc]x = [[0, z, -y], [-z, 0, x], [y, -x, 0]]
    J[row, 3] = p02 * yc
    J[row, 4] = iz * zc + p02 * (-xc)
    J[row, 5] = iz * (-yc)
    J[row + 1, 3] = iz * (-zc) + p12 * yc
    J[row + 1, 4] = p12 * (-xc)
    J[row + 1, 5] = iz * xc
    return zc


@_jit
def _p3p_covariances(R: F64, C: F64, X: F64, var: F64) -> tuple[F64, NDArray[np.bool_]]:
    h = R.shape[0]
    cov = np.zeros((h, 6, 6))
    ok = np.zeros(h, dtype=np.bool_)
    J = np.empty((6, 6))
    Ji = np.empty((6, 6))
    for t in range(h):
        front = True
        for p in range(3):
            z = _projection_jacobian_rows(R[t], C[t], X[t, p], J, 2 * p)
            if not z > 0:
                front = False
        det = _lu_inverse6(J, Ji)
        if not abs(det) > 1e-300:
            continue
        finite = True
        for i in range(6):
            for k in range(i, 6):
                s = 0.0
                for j in range(6):
                    s += Ji[i, j] * var[t, j // 2] * Ji[k, j]
                cov[t, i, k] = s
                cov[t, k, i] = s
                if not np.isfinite(s):
                    finite = False
        ok[t] = finite and front
    return cov, ok


# ---------------------------------------------------------------------------------------------
# Mahalanobis gating  (reference: georeg.pnp.resect._mahalanobis)
# ---------------------------------------------------------------------------------------------
@_jit
def _pose_image_cov(
    P: F64, u: float, v: float, iz: float, J0: F64, J1: F64
) -> tuple[float, float, float]:
    """(s00, s01, s11) of ``J C J^T``: the image covariance (ideal units) that the pose
    covariance ``C`` (``P[12:48]``, row-major 6x6) gives the projection (u, v) of a point at
    inverse depth ``iz``; ``J0``, ``J1`` (6,) are scratch rows of its Jacobian."""
    for k in range(3):
        J0[k] = -(P[k] - u * P[6 + k]) * iz
        J1[k] = -(P[3 + k] - v * P[6 + k]) * iz
    J0[3] = -u * v
    J0[4] = 1.0 + u * u
    J0[5] = -v
    J1[3] = -(1.0 + v * v)
    J1[4] = u * v
    J1[5] = u
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    for a in range(6):
        c0 = 0.0
        c1 = 0.0
        for b in range(6):
            cab = P[12 + 6 * a + b]
            c0 += cab * J0[b]
            c1 += cab * J1[b]
        s00 += J0[a] * c0
        s01 += J0[a] * c1
        s11 += J1[a] * c1
    return s00, s01, s11


@_jit
def _mahalanobis(
    params: F64,
    X: F64,
    xy: F64,
    var: F64,
    cap: F64,
    index: NDArray[np.intp],
    use_index: bool,
    gate: float,
) -> F64:
    h = params.shape[0]
    m = index.shape[0] if use_index else X.shape[0]
    d = np.empty((h, m))
    g2 = gate * gate
    J0 = np.empty(6)
    J1 = np.empty(6)
    for t in range(h):
        P = params[t]
        # P[0:9] = R row-major, P[9:12] = C, P[12:48] = cov row-major
        rc0 = P[0] * P[9] + P[1] * P[10] + P[2] * P[11]
        rc1 = P[3] * P[9] + P[4] * P[10] + P[5] * P[11]
        rc2 = P[6] * P[9] + P[7] * P[10] + P[8] * P[11]
        for ii in range(m):
            i = index[ii] if use_index else ii
            X0, X1, X2 = X[i, 0], X[i, 1], X[i, 2]
            xc = (X0 * P[0] + X1 * P[1] + X2 * P[2]) - rc0
            yc = (X0 * P[3] + X1 * P[4] + X2 * P[5]) - rc1
            z = (X0 * P[6] + X1 * P[7] + X2 * P[8]) - rc2
            zs = z if z > 1e-12 else 1e-12
            u = xc / zs
            v = yc / zs
            e0 = xy[i, 0] - u
            e1 = xy[i, 1] - v
            e2 = e0 * e0 + e1 * e1
            wide = var[i] + cap[i]
            if not z > 1e-12:
                d[t, ii] = np.inf
                continue
            if not e2 <= g2 * wide:
                d[t, ii] = np.sqrt(e2 / wide)
                continue
            s00, s01, s11 = _pose_image_cov(P, u, v, 1.0 / zs, J0, J1)
            tr = s00 + s11
            ck = cap[i]
            scale = ck / (tr if tr > 0 else 1.0) if tr > ck else 1.0
            vk = var[i]
            s00 = s00 * scale + vk
            s11 = s11 * scale + vk
            s01 = s01 * scale
            det = s00 * s11 - s01 * s01
            qf = (s11 * e0 * e0 - 2 * s01 * e0 * e1 + s00 * e1 * e1) / det
            d[t, ii] = np.sqrt(qf if qf > 0.0 else 0.0) if qf == qf else np.nan
    return d


# ---------------------------------------------------------------------------------------------
# Leave-one-out gating  (reference: georeg.pnp.resect._deleted_mahalanobis)
# ---------------------------------------------------------------------------------------------
@_jit
def _deleted_mahalanobis(P: F64, X: F64, xy: F64, var: F64, index: NDArray[np.intp]) -> F64:
    k = index.shape[0]
    d = np.empty(k)
    J0 = np.empty(6)
    J1 = np.empty(6)
    rc0 = P[0] * P[9] + P[1] * P[10] + P[2] * P[11]
    rc1 = P[3] * P[9] + P[4] * P[10] + P[5] * P[11]
    rc2 = P[6] * P[9] + P[7] * P[10] + P[8] * P[11]
    for ii in range(k):
        i = index[ii]
        X0, X1, X2 = X[i, 0], X[i, 1], X[i, 2]
        xc = (X0 * P[0] + X1 * P[1] + X2 * P[2]) - rc0
        yc = (X0 * P[3] + X1 * P[4] + X2 * P[5]) - rc1
        z = (X0 * P[6] + X1 * P[7] + X2 * P[8]) - rc2
        zs = 1e-12 if abs(z) < 1e-12 else z
        u = xc / zs
        v = yc / zs
        e0 = xy[i, 0] - u
        e1 = xy[i, 1] - v
        s00, s01, s11 = _pose_image_cov(P, u, v, 1.0 / zs, J0, J1)
        s00 = var[i] - s00
        s11 = var[i] - s11
        s01 = -s01
        det = s00 * s11 - s01 * s01
        if not (det > 0.0 and s00 > 0.0):
            d[ii] = 0.0
            continue
        qf = (s11 * e0 * e0 - 2 * s01 * e0 * e1 + s00 * e1 * e1) / det
        d[ii] = np.sqrt(qf if qf > 0.0 else 0.0) if qf == qf else np.nan
    return d


# ---------------------------------------------------------------------------------------------
# Gauss-Newton on one shared point set  (reference: georeg.pnp.refine.gauss_newton)
# ---------------------------------------------------------------------------------------------
@_jit
def _normal_eq(R: F64, C: F64, X: F64, obs: F64, w: F64, N: F64, g: F64) -> float:
    """``J^T W J``, ``J^T W r`` and ``r^T W r`` of one pose (``_residual_jacobian`` formulas)."""
    N[:, :] = 0.0
    g[:] = 0.0
    cost = 0.0
    J = np.empty((2, 6))
    for i in range(X.shape[0]):
        d0 = X[i, 0] - C[0]
        d1 = X[i, 1] - C[1]
        d2 = X[i, 2] - C[2]
        xc = d0 * R[0, 0] + d1 * R[0, 1] + d2 * R[0, 2]
        yc = d0 * R[1, 0] + d1 * R[1, 1] + d2 * R[1, 2]
        zc = d0 * R[2, 0] + d1 * R[2, 1] + d2 * R[2, 2]
        iz = 1.0 / (1e-12 if abs(zc) < 1e-12 else zc)
        x = xc * iz
        y = yc * iz
        for k in range(3):
            J[0, k] = -iz * (R[0, k] - x * R[2, k])
            J[1, k] = -iz * (R[1, k] - y * R[2, k])
        J[0, 3] = -(x * y)
        J[0, 4] = 1.0 + x * x
        J[0, 5] = -y
        J[1, 3] = -(1.0 + y * y)
        J[1, 4] = x * y
        J[1, 5] = x
        wi = w[i]
        r0 = x - obs[i, 0]
        r1 = y - obs[i, 1]
        cost += wi * r0 * r0 + wi * r1 * r1
        for a in range(6):
            wa0 = wi * J[0, a]
            wa1 = wi * J[1, a]
            g[a] += wa0 * r0 + wa1 * r1
            for b in range(a, 6):
                N[a, b] += wa0 * J[0, b] + wa1 * J[1, b]
    for a in range(6):
        for b in range(a):
            N[a, b] = N[b, a]
    return cost


@_jit
def _cost(R: F64, C: F64, X: F64, obs: F64, w: F64) -> float:
    cost = 0.0
    for i in range(X.shape[0]):
        d0 = X[i, 0] - C[0]
        d1 = X[i, 1] - C[1]
        d2 = X[i, 2] - C[2]
        xc = d0 * R[0, 0] + d1 * R[0, 1] + d2 * R[0, 2]
        yc = d0 * R[1, 0] + d1 * R[1, 1] + d2 * R[1, 2]
        zc = d0 * R[2, 0] + d1 * R[2, 1] + d2 * R[2, 2]
        z = 1e-12 if abs(zc) < 1e-12 else zc
        r0 = xc / z - obs[i, 0]
        r1 = yc / z - obs[i, 1]
        cost += w[i] * (r0 * r0 + r1 * r1)
    return cost


@_jit
def _expm_left(wv: F64, R: F64, out: F64) -> None:
    """``out = expm(skew(wv)) @ R`` (``georeg.rotation.rotvec_to_matrix`` formula)."""
    t2 = wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]
    if t2 < 1e-16:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / (t * t)
    K = np.zeros((3, 3))
    K[0, 1] = -wv[2]
    K[0, 2] = wv[1]
    K[1, 0] = wv[2]
    K[1, 2] = -wv[0]
    K[2, 0] = -wv[1]
    K[2, 1] = wv[0]
    E = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            kk = K[i, 0] * K[0, j] + K[i, 1] * K[1, j] + K[i, 2] * K[2, j]
            E[i, j] = a * K[i, j] + b * kk + (1.0 if i == j else 0.0)
    for i in range(3):
        for j in range(3):
            out[i, j] = E[i, 0] * R[0, j] + E[i, 1] * R[1, j] + E[i, 2] * R[2, j]


@_jit
def _gauss_newton(
    R0: F64, C0: F64, X: F64, obs: F64, w: F64, iterations: int, tol: float, independent: bool
) -> tuple[F64, F64, F64]:
    """All poses of the batch iterate in lock-step and stop together, as in the reference, or
    (``independent``) each stops on its own step."""
    b = R0.shape[0]
    m = X.shape[0]
    R = R0.copy()
    C = C0.copy()
    lam = np.full(b, 1e-6)
    N = np.empty((6, 6))
    g = np.empty(6)
    A = np.empty((6, 6))
    delta = np.empty(6)
    Rn = np.empty((3, 3))
    Cn = np.empty(3)
    use_tol = tol == tol
    done = np.zeros(b, dtype=np.bool_)
    for _ in range(iterations):
        all_small = True
        for p in range(b):
            if done[p]:
                continue
            cost = _normal_eq(R[p], C[p], X, obs, w, N, g)
            tr = 0.0
            for i in range(6):
                tr += N[i, i]
            for i in range(6):
                for j in range(6):
                    A[i, j] = N[i, j]
                A[i, i] = N[i, i] + (lam[p] * N[i, i] + 1e-15 * tr + 1e-300)
            _solve6(A, g, delta)
            for i in range(6):
                delta[i] = -delta[i]
            for i in range(3):
                Cn[i] = C[p, i] + delta[i]
            _expm_left(delta[3:], R[p], Rn)
            if _cost(Rn, Cn, X, obs, w) <= cost:
                R[p] = Rn
                C[p] = Cn
                lam[p] = max(lam[p] * 0.1, 1e-12)
            else:
                lam[p] = lam[p] * 10.0
            if use_tol:
                acc = 0.0
                for i in range(m):
                    e0 = X[i, 0] - C[p, 0]
                    e1 = X[i, 1] - C[p, 1]
                    e2 = X[i, 2] - C[p, 2]
                    acc += e0 * e0 + e1 * e1 + e2 * e2
                depth = math.sqrt(acc / m)
                step = max(max(abs(delta[0]), abs(delta[1])), abs(delta[2])) / depth
                step = max(step, max(max(abs(delta[3]), abs(delta[4])), abs(delta[5])))
                if not step < tol:
                    all_small = False
                elif independent:
                    done[p] = True
        if use_tol and all_small:
            break
    Nout = np.empty((b, 6, 6))
    for p in range(b):
        _normal_eq(R[p], C[p], X, obs, w, N, g)
        Nout[p] = N
    return R, C, Nout


# ---------------------------------------------------------------------------------------------
# attitude Jacobian (reference: georeg.pnp.refine.hpr_jacobian by central differences)
# ---------------------------------------------------------------------------------------------
@_jit
def _hpr_jacobian(R: F64, B: F64, Nm: F64) -> F64:
    """d(heading, pitch, roll) [deg] / d dtheta [rad] at ``M = B R Nm`` (``hpr_from_rotation``
    with ``B = _BODY_TO_CAM.T``, ``Nm = _MAP_TO_NED.T``), for ``R' = expm([dtheta]x) R``."""
    RN = _matmul3(R, Nm)
    M = _matmul3(B, RN)
    G = np.zeros((3, 3))
    H = np.zeros((3, 3))
    rad = 180.0 / math.pi
    for k in range(3):
        # dM = B [e_k]x R Nm
        H[:, :] = 0.0
        i1 = (k + 1) % 3
        i2 = (k + 2) % 3
        H[i2, i1] = 1.0
        H[i1, i2] = -1.0
        dM = _matmul3(_matmul3(B, H), RN)
        hn = M[0, 0] * M[0, 0] + M[0, 1] * M[0, 1]
        rn = M[1, 2] * M[1, 2] + M[2, 2] * M[2, 2]
        G[0, k] = rad * (M[0, 0] * dM[0, 1] - M[0, 1] * dM[0, 0]) / hn
        G[1, k] = rad * (-dM[0, 2]) / math.sqrt(max(1.0 - M[0, 2] * M[0, 2], 0.0))
        G[2, k] = rad * (M[2, 2] * dM[1, 2] - M[1, 2] * dM[2, 2]) / rn
    return G


# ---------------------------------------------------------------------------------------------
# duplicate rows (reference: numpy.unique(axis=0, return_index, return_counts))
# ---------------------------------------------------------------------------------------------
def duplicate_rows(X: F64) -> NDArray[np.intp]:
    """Sorted first-occurrence rows of the first (up to 5, in lexicographic order) groups of
    identical rows of ``X`` (n, d); empty when all rows are distinct.

    Same answer as ``numpy.unique(X, axis=0, return_index=True, return_counts=True)`` in
    :func:`georeg.pnp.resect._check_inputs`, for a fraction of its cost (no structured views).
    """
    n = X.shape[0]
    if n < 2:
        return np.zeros(0, dtype=np.intp)
    order = np.lexsort(X.T[::-1])  # stable: equal rows keep their original order
    S = X[order]
    same = np.all(S[1:] == S[:-1], axis=1)
    if not same.any():
        return np.zeros(0, dtype=np.intp)
    # group starts: rows not equal to their predecessor; duplicated groups continue into same.
    starts = np.flatnonzero(np.r_[True, ~same])
    dup_start = starts[np.r_[same, False][starts]]
    return np.sort(order[dup_start[:5]])


# ---------------------------------------------------------------------------------------------
# typed wrappers
# ---------------------------------------------------------------------------------------------
def lambda_twist(world: F64, bearings: F64, refine: int = 5) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Compiled ``georeg.pnp.p3p.p3p_batch`` (Lambda Twist).

    Parameters
    ----------
    world : (k, 3, 3) float array
        Map points of each triple, metres (any offset).
    bearings : (k, 3, 3) float array
        Camera-frame rays (any length).
    refine : int
        Gauss-Newton iterations on the legs.

    Returns
    -------
    R : (k, 4, 3, 3), C : (k, 4, 3), valid : (k, 4)
        As :func:`georeg.pnp.p3p.p3p_batch` (valid slots first, NaN elsewhere).
    """
    return _lambda_twist_batch(
        np.ascontiguousarray(world, dtype=np.float64),
        np.ascontiguousarray(bearings, dtype=np.float64),
        int(refine),
    )


def p3p_covariances(R: F64, C: F64, X: F64, var: F64) -> tuple[F64, NDArray[np.bool_]]:
    """First-order covariance ``J^-1 diag(var) J^-T`` of P3P poses from their three points.

    Parameters
    ----------
    R : (h, 3, 3), C : (h, 3)
        Poses (world->camera rotation, centre, metres).
    X : (h, 3, 3)
        The three map points of each pose.
    var : (h, 3)
        Image variance of each point (normalized units squared, both axes).

    Returns
    -------
    cov : (h, 6, 6)
        Over (dC [m], dtheta [rad]); zeros where not ``ok``.
    ok : (h,) bool
        Nonsingular Jacobian, finite covariance and all three points in front.
    """
    return _p3p_covariances(
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(C, dtype=np.float64),
        np.ascontiguousarray(X, dtype=np.float64),
        np.ascontiguousarray(var, dtype=np.float64),
    )


_NO_INDEX = np.zeros(0, dtype=np.intp)


def mahalanobis(
    params: F64,
    X: F64,
    xy: F64,
    var: F64,
    cap: F64,
    gate: float,
    index: NDArray[np.intp] | None = None,
) -> F64:
    """Compiled ``georeg.pnp.resect._mahalanobis`` on packed hypotheses.

    Parameters
    ----------
    params : (h, 48) float array
        Rows ``(R row-major (9), C (3), covariance row-major (36))``.
    X : (m, 3), xy : (m, 2), var : (m,), cap : (m,)
        Data (see ``georeg.pnp.resect._LDData``).
    gate : float
        Gate radius (only used to skip data that cannot pass).
    index : (m',) int array, optional
        Score only these data.

    Returns
    -------
    (h, m') float array
    """
    use = index is not None
    idx = np.ascontiguousarray(index, dtype=np.intp) if index is not None else _NO_INDEX
    return _mahalanobis(
        np.ascontiguousarray(params, dtype=np.float64), X, xy, var, cap, idx, use, float(gate)
    )


def deleted_mahalanobis(params: F64, X: F64, xy: F64, var: F64, index: NDArray[np.intp]) -> F64:
    """Compiled ``georeg.pnp.resect._deleted_mahalanobis`` for one packed least-squares pose
    ``params`` (48,) and the data ``index`` it was fitted to -> (len(index),) distances."""
    return _deleted_mahalanobis(
        np.ascontiguousarray(params, dtype=np.float64).reshape(-1),
        X,
        xy,
        var,
        np.ascontiguousarray(index, dtype=np.intp),
    )


def gauss_newton_shared(
    R: F64,
    C: F64,
    X: F64,
    obs: F64,
    w: F64,
    iterations: int,
    tol: float | None,
    independent: bool = False,
) -> tuple[F64, F64, F64]:
    """Compiled ``georeg.pnp.refine.gauss_newton`` for poses (b, 3, 3)/(b, 3) sharing one point
    set X (m, 3), observations (m, 2) and weights (m,). Returns R (b, 3, 3), C (b, 3) and the
    normal matrices (b, 6, 6)."""
    return _gauss_newton(
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(C, dtype=np.float64),
        np.ascontiguousarray(X, dtype=np.float64),
        np.ascontiguousarray(obs, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64),
        int(iterations),
        math.nan if tol is None else float(tol),
        bool(independent),
    )


def hpr_jacobian_analytic(R: F64, B: F64, Nm: F64) -> F64:
    """Analytic d(heading, pitch, roll)/d dtheta (3, 3) at R, with ``M = B R Nm`` the
    body-from-NED matrix of :func:`georeg.rotation.hpr_from_rotation`."""
    return _hpr_jacobian(
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(B, dtype=np.float64),
        np.ascontiguousarray(Nm, dtype=np.float64),
    )
