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

__all__ = ["bilinear_pair", "sample_mapped"]

_jit = nb.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)


@_jit
def _corner(h: int, w: int, r: float, c: float) -> tuple[bool, int, int, int, int, float, float]:
    """The bilinear cell of (row, col) in an (h, w) grid: (inside, r0, c0, r1, c1, fr, fc).
    Outside means a NaN position or one beyond the outer cell centres (1e-9 px of slack)."""
    if (
        not (math.isfinite(r) and math.isfinite(c))
        or r < -1e-9
        or c < -1e-9
        or r > h - 1 + 1e-9
        or c > w - 1 + 1e-9
    ):
        return False, 0, 0, 0, 0, 0.0, 0.0
    r0 = min(max(int(math.floor(r)), 0), max(h - 2, 0))
    c0 = min(max(int(math.floor(c)), 0), max(w - 2, 0))
    r1 = r0 + 1 if h > 1 else r0
    c1 = c0 + 1 if w > 1 else c0
    return True, r0, c0, r1, c1, r - r0, c - c0


@_jit
def _cell(
    z: NDArray[np.float32], r0: int, c0: int, r1: int, c1: int, fr: float, fc: float
) -> float:
    z00 = float(z[r0, c0])
    z01 = float(z[r0, c1])
    z10 = float(z[r1, c0])
    z11 = float(z[r1, c1])
    top = z00 + (z01 - z00) * fc
    bot = z10 + (z11 - z10) * fc
    return top + (bot - top) * fr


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
        ok, r0, c0, r1, c1, fr, fc = _corner(h, w, row, col)
        out[n] = _cell(z, r0, c0, r1, c1, fr, fc) if ok else np.nan


@_jit
def _bilinear_pair(
    a: NDArray[np.float32],
    b: NDArray[np.float32],
    row: NDArray[np.float64],
    col: NDArray[np.float64],
    out_a: NDArray[np.float64],
    out_b: NDArray[np.float64],
) -> None:
    h, w = a.shape
    for n in range(row.size):
        ok, r0, c0, r1, c1, fr, fc = _corner(h, w, row[n], col[n])
        if ok:
            out_a[n] = _cell(a, r0, c0, r1, c1, fr, fc)
            out_b[n] = _cell(b, r0, c0, r1, c1, fr, fc)
        else:
            out_a[n] = np.nan
            out_b[n] = np.nan


def bilinear_pair(
    a: NDArray[np.float32],
    b: NDArray[np.float32],
    row: NDArray[np.float64],
    col: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bilinear values of two same-shaped grids at the same (row, col) pixel positions, with
    :func:`georeg.geo.raster._bilinear_exact`'s rules (NaN outside the cell centres or at a
    NaN position); the positions are looked up once for both. Shape of ``row``."""
    ra = np.ascontiguousarray(row, dtype=np.float64)
    ca = np.ascontiguousarray(np.broadcast_to(col, ra.shape), dtype=np.float64)
    out_a = np.empty(ra.shape, dtype=np.float64)
    out_b = np.empty(ra.shape, dtype=np.float64)
    _bilinear_pair(
        np.ascontiguousarray(a, dtype=np.float32),
        np.ascontiguousarray(b, dtype=np.float32),
        ra.reshape(-1),
        ca.reshape(-1),
        out_a.reshape(-1),
        out_b.reshape(-1),
    )
    return out_a, out_b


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
