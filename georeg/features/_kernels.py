"""Compiled (numba) kernel of the match covariance: the residual-autocovariance-weighted
gradient products of :func:`georeg.features.locate.shift_covariance`.

Lags are not tapered: a Bartlett taper keeps the estimate positive definite but shrinks the
correlated part, and on blurred noise the bound came out 1.5-3x optimistic (measured in
``tests/features/test_locate.py``); a non-definite estimate falls back to the white bound.
Checked against a numpy transcription in the same test (same lags, pair and skip rules) to
rounding. It exists because numpy needs a few dozen small calls per landmark and round.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

__all__ = ["coloured_products"]

_jit = nb.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)


@_jit
def _products(
    J: NDArray[np.float64], e: NDArray[np.float64], m: NDArray[np.bool_], max_lag: int
) -> NDArray[np.float64]:
    th, tw = e.shape
    M = np.zeros((2, 2))
    for dy in range(0, max_lag + 1):
        for dx in range(-max_lag, max_lag + 1):
            if dy == 0 and dx < 0:
                continue
            ee = 0.0
            npairs = 0
            jj = np.zeros((2, 2))
            for r in range(max(0, -dy), th - max(0, dy)):
                for c in range(max(0, -dx), tw - max(0, dx)):
                    if not (m[r, c] and m[r + dy, c + dx]):
                        continue
                    npairs += 1
                    ee += e[r, c] * e[r + dy, c + dx]
                    for a in range(2):
                        for b in range(2):
                            jj[a, b] += J[r, c, a] * J[r + dy, c + dx, b]
            if npairs < 8:
                continue
            cf = ee / npairs
            for a in range(2):
                for b in range(2):
                    if dy == 0 and dx == 0:
                        M[a, b] += cf * jj[a, b]
                    else:
                        M[a, b] += cf * (jj[a, b] + jj[b, a])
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
