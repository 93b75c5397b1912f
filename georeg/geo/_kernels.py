"""Compiled (numba) kernel of the hottest lookup of rendering: a working-frame point mapped
into a raster's own grid (:class:`~georeg.geo.gridmap.GridMap`) and sampled bilinearly there.

It is a scalar transcription of ``GridMap.__call__`` followed by
:func:`georeg.geo.raster._bilinear_exact` (same Horner order, same clipping and NaN rules), so
results agree with that numpy path to rounding (``tests/geo/test_gridmap.py``). It exists
because the reference spends its time allocating a dozen temporaries per call, not in
arithmetic. Compiled on first use and cached on disk; IEEE semantics (no fastmath).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

__all__ = ["sample_mapped"]

_jit = nb.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)


@_jit
def _sample(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    h, w = z.shape
    for n in range(x.size):
        u = (x[n] - x0) / scale
        v = (y[n] - y0) / scale
        col = 0.0
        row = 0.0
        for i in range(degree, -1, -1):
            base = i * (degree + 1) - (i * (i - 1)) // 2
            pc = 0.0
            pr = 0.0
            for j in range(degree - i, -1, -1):
                pc = pc * v + coef[base + j, 0]
                pr = pr * v + coef[base + j, 1]
            col = col * u + pc
            row = row * u + pr
        if (
            not (math.isfinite(row) and math.isfinite(col))
            or row < -1e-9
            or col < -1e-9
            or row > h - 1 + 1e-9
            or col > w - 1 + 1e-9
        ):
            out[n] = np.nan
            continue
        r0 = min(max(int(math.floor(row)), 0), max(h - 2, 0))
        c0 = min(max(int(math.floor(col)), 0), max(w - 2, 0))
        fr = row - r0
        fc = col - c0
        r1 = r0 + 1 if h > 1 else r0
        c1 = c0 + 1 if w > 1 else c0
        z00 = float(z[r0, c0])
        z01 = float(z[r0, c1])
        z10 = float(z[r1, c0])
        z11 = float(z[r1, c1])
        top = z00 + (z01 - z00) * fc
        bot = z10 + (z11 - z10) * fc
        out[n] = top + (bot - top) * fr


def sample_mapped(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Bilinear values of ``z`` at working-frame (x, y) through the polynomial map; NaN
    outside the grid's cell centres or next to a NaN cell. Shape of ``x``."""
    xa = np.ascontiguousarray(x, dtype=np.float64)
    ya = np.ascontiguousarray(np.broadcast_to(y, xa.shape), dtype=np.float64)
    out = np.empty(xa.shape, dtype=np.float64)
    _sample(
        np.ascontiguousarray(z, dtype=np.float32),
        np.ascontiguousarray(coef, dtype=np.float64),
        float(x0),
        float(y0),
        float(scale),
        int(degree),
        xa.reshape(-1),
        ya.reshape(-1),
        out.reshape(-1),
    )
    return out
