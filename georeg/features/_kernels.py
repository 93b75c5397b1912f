"""Compiled (numba) kernels of the sub-pixel fit: the Gauss-Newton step of
:func:`georeg.features.locate._gn_step` and the residual-autocovariance-weighted gradient
products of :func:`georeg.features.locate.shift_covariance`.

The step is a transcription of the numpy formulation it replaced (same masks, centring and
normal equations; sums run in order rather than pairwise, so results agree to rounding:
``tests/features/test_locate.py``).

Lags are not tapered: a Bartlett taper keeps the estimate positive definite but shrinks the
correlated part, and on blurred noise the bound came out 1.5-3x optimistic (measured in
``tests/features/test_locate.py``); a non-definite estimate falls back to the white bound.
Checked against a numpy transcription in the same test (same lags, pair and skip rules) to
rounding. It exists because numpy needs a few dozen small calls per landmark and round.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._numba import kernel as _jit

__all__ = ["coloured_products", "gn_step"]


@_jit
def _products(
    J: NDArray[np.float64], e: NDArray[np.float64], m: NDArray[np.bool_], max_lag: int
) -> NDArray[np.float64]:
    th, tw = e.shape
    # Masked copies make the pair sums branch-free (a masked pixel contributes zeros), so the
    # inner loops vectorise; the pair count is the same sum over the mask.
    w = np.zeros((th, tw))
    em = np.zeros((th, tw))
    J0 = np.zeros((th, tw))
    J1 = np.zeros((th, tw))
    for r in range(th):
        for c in range(tw):
            if m[r, c]:
                w[r, c] = 1.0
                em[r, c] = e[r, c]
                J0[r, c] = J[r, c, 0]
                J1[r, c] = J[r, c, 1]
    M = np.zeros((2, 2))
    for dy in range(0, max_lag + 1):
        for dx in range(-max_lag, max_lag + 1):
            if dy == 0 and dx < 0:
                continue
            ee = 0.0
            npairs = 0.0
            j00 = j01 = j10 = j11 = 0.0
            c0, c1 = max(0, -dx), tw - max(0, dx)
            for r in range(max(0, -dy), th - max(0, dy)):
                for c in range(c0, c1):
                    r2, cc2 = r + dy, c + dx
                    npairs += w[r, c] * w[r2, cc2]
                    ee += em[r, c] * em[r2, cc2]
                    j00 += J0[r, c] * J0[r2, cc2]
                    j01 += J0[r, c] * J1[r2, cc2]
                    j10 += J1[r, c] * J0[r2, cc2]
                    j11 += J1[r, c] * J1[r2, cc2]
            if npairs < 7.5:
                continue
            cf = ee / npairs
            if dy == 0 and dx == 0:
                M[0, 0] += cf * j00
                M[0, 1] += cf * j01
                M[1, 0] += cf * j10
                M[1, 1] += cf * j11
            else:
                M[0, 0] += cf * 2.0 * j00
                M[0, 1] += cf * (j01 + j10)
                M[1, 0] += cf * (j10 + j01)
                M[1, 1] += cf * 2.0 * j11
    return M


def coloured_products(
    J: NDArray[np.float64], e: NDArray[np.float64], m: NDArray[np.bool_], max_lag: int
) -> NDArray[np.float64]:
    """``J^T C J`` (2, 2) with ``C`` the residual autocovariance up to ``max_lag`` px."""
    return _products(
        np.ascontiguousarray(J, dtype=np.float64),
        np.ascontiguousarray(e, dtype=np.float64),
        np.ascontiguousarray(m, dtype=np.bool_),
        int(max_lag),
    )


@_jit
def _gn(
    P: NDArray[np.float64],
    T: NDArray[np.float64],
    m: NDArray[np.bool_],
    J: NDArray[np.float64],
    e: NDArray[np.float64],
    out: NDArray[np.float64],
) -> bool:
    th, tw = T.shape
    # Pixels whose central differences have both neighbours inside the mask.
    mi = np.zeros((th, tw), dtype=np.bool_)
    n = 0
    st = 0.0
    sp = 0.0
    for r in range(1, th - 1):
        for c in range(1, tw - 1):
            if m[r, c] and m[r, c - 1] and m[r, c + 1] and m[r - 1, c] and m[r + 1, c]:
                mi[r, c] = True
                n += 1
                st += T[r, c]
                sp += P[r, c]
    if n < 16:
        return False
    tm = st / n
    pm = sp / n
    tv = 0.0
    pv = 0.0
    tp = 0.0
    for r in range(th):
        for c in range(tw):
            if mi[r, c]:
                tc = T[r, c] - tm
                pc = P[r, c] - pm
                tv += tc * tc
                pv += pc * pc
                tp += tc * pc
    if not (tv > 0 and pv > 0):
        return False
    b = tp / tv
    rho = tp / np.sqrt(tv * pv)
    if not b > 0:
        return False
    # d/dd of b T(q - d) = -b grad T; the offset is projected out by centring.
    jxm = 0.0
    jym = 0.0
    for r in range(th):
        for c in range(tw):
            if mi[r, c]:
                e[r, c] = (P[r, c] - pm) - b * (T[r, c] - tm)
                J[r, c, 0] = -b * 0.5 * (T[r, c + 1] - T[r, c - 1])
                J[r, c, 1] = -b * 0.5 * (T[r + 1, c] - T[r - 1, c])
                jxm += J[r, c, 0]
                jym += J[r, c, 1]
    jxm /= n
    jym /= n
    n00 = 0.0
    n01 = 0.0
    n11 = 0.0
    g0 = 0.0
    g1 = 0.0
    for r in range(th):
        for c in range(tw):
            if mi[r, c]:
                J[r, c, 0] -= jxm
                J[r, c, 1] -= jym
                a0 = J[r, c, 0]
                a1 = J[r, c, 1]
                n00 += a0 * a0
                n01 += a0 * a1
                n11 += a1 * a1
                g0 += a0 * e[r, c]
                g1 += a1 * e[r, c]
    det = n00 * n11 - n01 * n01
    if det == 0.0 or not np.isfinite(det):
        return False
    out[0] = (n11 * g0 - n01 * g1) / det
    out[1] = (n00 * g1 - n01 * g0) / det
    out[2] = rho
    return True


def gn_step(
    P: NDArray[np.float64], T: NDArray[np.float64], m: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float] | None:
    """One Gauss-Newton step of ``P = a + b T(q - d)`` over the mask: (delta d, J, e, rho),
    with ``J`` (th, tw, 2) and ``e`` (th, tw) zero off the pixels used, or None when the
    patch cannot give a step (too few pixels, no contrast, negative gain, singular)."""
    Pa = np.ascontiguousarray(P, dtype=np.float64)
    Ta = np.ascontiguousarray(T, dtype=np.float64)
    J = np.zeros(Ta.shape + (2,))
    e = np.zeros(Ta.shape)
    out = np.empty(3)
    if not _gn(Pa, Ta, np.ascontiguousarray(m, dtype=np.bool_), J, e, out):
        return None
    return out[:2].copy(), J, e, float(out[2])
