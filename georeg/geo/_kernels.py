"""Compiled (numba) kernels of the hottest lookups of rendering: a working-frame point mapped
into a raster's own grid (:class:`~georeg.geo.gridmap.GridMap`) and sampled bilinearly there
(alone, or with the raster's validity mask as 0/1), two grids sampled at the same pixel
positions, and the two ray casts made of such lookups: the
chord-Newton iteration of a ray onto the DEM surface from a nearby start, and the first-hit
march (sphere tracing, then Illinois false position) from the camera; and the rays of photo
pixels themselves (lens distortion removed by Newton, as :meth:`georeg.camera.Distortion.remove`).

The lookup is a scalar transcription of ``GridMap.__call__`` followed by
:func:`georeg.geo.raster._bilinear_exact` (same Horner order, same clipping and NaN rules), so
results agree with that numpy path to rounding (``tests/geo/test_gridmap.py``). They exist
because the numpy formulations spend their time allocating temporaries per call (a dozen per
lookup, several per Newton step of 10^5 rays), not in arithmetic. Compiled on first use and
cached on disk; IEEE semantics (no fastmath).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._numba import kernel as _jit

__all__ = [
    "bilinear_pair",
    "march_rays",
    "newton_along_rays",
    "pixel_directions",
    "sample_mapped",
    "sample_mapped_masked",
]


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
def _cell_mask(
    m: NDArray[np.bool_], r0: int, c0: int, r1: int, c1: int, fr: float, fc: float
) -> float:
    """:func:`_cell` of a boolean grid read as 0/1."""
    z00 = 1.0 if m[r0, c0] else 0.0
    z01 = 1.0 if m[r0, c1] else 0.0
    z10 = 1.0 if m[r1, c0] else 0.0
    z11 = 1.0 if m[r1, c1] else 0.0
    top = z00 + (z01 - z00) * fc
    bot = z10 + (z11 - z10) * fc
    return top + (bot - top) * fr


@_jit
def _map_point(
    coef: NDArray[np.float64], x0: float, y0: float, scale: float, degree: int, x: float, y: float
) -> tuple[float, float]:
    """(row, col) of working-frame (x, y): ``GridMap.__call__``'s Horner in v inside Horner
    in u, term for term."""
    u = (x - x0) / scale
    v = (y - y0) / scale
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
    return row, col


@_jit
def _mapped_value(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    x: float,
    y: float,
) -> float:
    h, w = z.shape
    row, col = _map_point(coef, x0, y0, scale, degree, x, y)
    ok, r0, c0, r1, c1, fr, fc = _corner(h, w, row, col)
    return _cell(z, r0, c0, r1, c1, fr, fc) if ok else np.nan


@_jit
def _mapped_pair(
    z: NDArray[np.float32],
    m: NDArray[np.bool_],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    out_z: NDArray[np.float64],
    out_m: NDArray[np.float64],
) -> None:
    h, w = z.shape
    for n in range(x.size):
        row, col = _map_point(coef, x0, y0, scale, degree, x[n], y[n])
        ok, r0, c0, r1, c1, fr, fc = _corner(h, w, row, col)
        if ok:
            out_z[n] = _cell(z, r0, c0, r1, c1, fr, fc)
            out_m[n] = _cell_mask(m, r0, c0, r1, c1, fr, fc)
        else:
            out_z[n] = np.nan
            out_m[n] = np.nan


def sample_mapped_masked(
    z: NDArray[np.float32],
    m: NDArray[np.bool_],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bilinear values of ``z`` and of the mask ``m`` (as 0/1) at working-frame (x, y) through
    the polynomial map, the position mapped once for both (:func:`sample_mapped`'s rules).
    Shape of ``x``."""
    xa = np.ascontiguousarray(x, dtype=np.float64)
    ya = np.ascontiguousarray(np.broadcast_to(y, xa.shape), dtype=np.float64)
    out_z = np.empty(xa.shape, dtype=np.float64)
    out_m = np.empty(xa.shape, dtype=np.float64)
    _mapped_pair(
        np.ascontiguousarray(z, dtype=np.float32),
        np.ascontiguousarray(m, dtype=np.bool_),
        np.ascontiguousarray(coef, dtype=np.float64),
        float(x0),
        float(y0),
        float(scale),
        int(degree),
        xa.reshape(-1),
        ya.reshape(-1),
        out_z.reshape(-1),
        out_m.reshape(-1),
    )
    return out_z, out_m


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
    for n in range(x.size):
        out[n] = _mapped_value(z, coef, x0, y0, scale, degree, x[n], y[n])


@_jit
def _newton(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    t: NDArray[np.float64],
    ok: NDArray[np.bool_],
    iterations: int,
    tol: float,
) -> None:
    for n in range(t.size):
        tn = t[n]
        if not math.isfinite(tn):
            ok[n] = False
            continue
        dx, dy, dz = d[n, 0], d[n, 1], d[n, 2]
        fp = np.nan
        good = True
        settled = False
        for it in range(iterations):
            x = o[0] + tn * dx
            y = o[1] + tn * dy
            hh = _mapped_value(z, coef, x0, y0, scale, degree, x, y)
            f = o[2] + tn * dz - hh
            if it == 0:
                # The slope along the ray, taken once (a chord method): it hardly changes
                # over the fraction of a cell the iteration moves.
                h2 = _mapped_value(z, coef, x0, y0, scale, degree, x + 0.5 * dx, y + 0.5 * dy)
                fp = dz - (h2 - hh) / 0.5
            step = f / fp if fp < -1e-9 else np.nan
            tn = tn - step
            if not math.isfinite(tn):
                good = False
                break
            if abs(step) < tol:
                # The residual before this last step was already under a millimetre, and
                # the step only shrinks it: no lookup to confirm (a fifth of the lookups).
                settled = abs(f) < 1e-3 and tn > 0
                break
        if good and not settled:
            hh = _mapped_value(z, coef, x0, y0, scale, degree, o[0] + tn * dx, o[1] + tn * dy)
            f = o[2] + tn * dz - hh
            good = math.isfinite(f) and abs(f) < 1e-3 and tn > 0
        t[n] = tn
        ok[n] = good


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


def newton_along_rays(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    origin: NDArray[np.float64],
    directions: NDArray[np.float64],
    t0: NDArray[np.float64],
    iterations: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Ranges ``t`` where rays ``origin + t d`` (unit ``directions``, (n, 3)) meet the
    bilinear surface of ``z`` through the polynomial map, by a chord-Newton iteration from
    ``t0`` (n,), each ray until its step is below ``tol`` (m) or ``iterations`` steps; ``ok``
    where it converged in front of the origin (|residual| < 1 mm). One ray at a time, no
    temporaries; the same steps as ``georeg.features.prediction``'s numpy formulation kept
    in ``tests/features/test_prediction.py``."""
    t = np.array(t0, dtype=np.float64, copy=True).reshape(-1)
    ok = np.empty(t.shape, dtype=np.bool_)
    _newton(
        np.ascontiguousarray(z, dtype=np.float32),
        np.ascontiguousarray(coef, dtype=np.float64),
        float(x0),
        float(y0),
        float(scale),
        int(degree),
        np.ascontiguousarray(origin, dtype=np.float64).reshape(3),
        np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3),
        t,
        ok,
        int(iterations),
        float(tol),
    )
    return t, ok


@_jit
def _height_over(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    n: int,
    t: float,
) -> float:
    """Height of ray ``n`` at distance ``t`` over the bilinear terrain (NaN on nodata)."""
    hh = _mapped_value(z, coef, x0, y0, scale, degree, o[n, 0] + t * d[n, 0], o[n, 1] + t * d[n, 1])
    return o[n, 2] + t * d[n, 2] - hh


@_jit
def _march(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    t_lo: NDArray[np.float64],
    t_hi: NDArray[np.float64],
    lip: NDArray[np.float64],
    min_step: NDArray[np.float64],
    max_iter: int,
    t_out: NDArray[np.float64],
) -> None:
    for n in range(t_lo.size):
        t_out[n] = np.nan
        t = t_lo[n]
        f = _height_over(z, coef, x0, y0, scale, degree, o, d, n, t)
        # Starting under the surface (entering the DEM box through its side below ground,
        # or an origin below the terrain) is not a surface hit; nor is a nodata start.
        if not (math.isfinite(f) and f > 0.0):
            continue
        a = b = fa = fb = np.nan
        found = False
        for _ in range(max_iter):
            tn = min(t + max(f / lip[n], min_step[n]), t_hi[n])
            fn = _height_over(z, coef, x0, y0, scale, degree, o, d, n, tn)
            if not math.isfinite(fn):
                break
            if fn <= 0.0:
                a, b, fa, fb = t, tn, f, fn
                found = True
                break
            if tn >= t_hi[n]:
                break
            t, f = tn, fn
        if not found:
            continue
        # Illinois false position on f(a) > 0 >= f(b); NaN where nodata lies inside.
        side = 0
        res = 0.5 * (a + b)
        for _ in range(60):
            denom = fa - fb
            tm = (a * (-fb) + b * fa) / denom if denom > 0 else 0.5 * (a + b)
            fm = _height_over(z, coef, x0, y0, scale, degree, o, d, n, tm)
            if not math.isfinite(fm):
                res = np.nan
                break
            if abs(fm) < 1e-6 or (b - a) < 1e-6:
                res = tm
                break
            if fm > 0:
                if side == 1:
                    fb *= 0.5
                a, fa, side = tm, fm, 1
            else:
                if side == -1:
                    fa *= 0.5
                b, fb, side = tm, fm, -1
            res = 0.5 * (a + b)
        t_out[n] = res


def march_rays(
    z: NDArray[np.float32],
    coef: NDArray[np.float64],
    x0: float,
    y0: float,
    scale: float,
    degree: int,
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    t_lo: NDArray[np.float64],
    t_hi: NDArray[np.float64],
    lip: NDArray[np.float64],
    min_step: NDArray[np.float64],
    max_iter: int,
) -> NDArray[np.float64]:
    """First hit of rays ``origins + t directions`` (unit, (n, 3)) on the bilinear surface of
    ``z`` through the polynomial map: from ``t_lo``, conservative steps of ``f / lip`` (``f``
    the ray's height over the terrain, ``lip`` a Lipschitz bound of it), at least
    ``min_step``, up to ``t_hi``, to the first ``f <= 0``; then Illinois false position on
    that bracket to ``|f| < 1e-6`` m or a bracket under 1e-6 m. Ranges (n,), NaN where the
    ray starts under the surface or on nodata, leaves at ``t_hi``, or meets nodata first.
    Every height is the exact bilinear value; one ray at a time, no temporaries."""
    t = np.empty(np.shape(t_lo), dtype=np.float64)
    _march(
        np.ascontiguousarray(z, dtype=np.float32),
        np.ascontiguousarray(coef, dtype=np.float64),
        float(x0),
        float(y0),
        float(scale),
        int(degree),
        np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(t_lo, dtype=np.float64).reshape(-1),
        np.ascontiguousarray(t_hi, dtype=np.float64).reshape(-1),
        np.ascontiguousarray(lip, dtype=np.float64).reshape(-1),
        np.ascontiguousarray(min_step, dtype=np.float64).reshape(-1),
        int(max_iter),
        t.reshape(-1),
    )
    return t


@_jit
def _pixel_directions(
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    k: NDArray[np.float64],
    R: NDArray[np.float64],
    uv: NDArray[np.float64],
    iterations: int,
    out: NDArray[np.float64],
) -> None:
    k1, k2, k3, p1, p2 = k[0], k[1], k[2], k[3], k[4]
    distorted = k1 != 0.0 or k2 != 0.0 or k3 != 0.0 or p1 != 0.0 or p2 != 0.0
    for n in range(uv.shape[0]):
        xd = (uv[n, 0] - cx) / fx
        yd = (uv[n, 1] - cy) / fy
        x, y = xd, yd
        if distorted:
            for _ in range(iterations):
                xx, yy, xy = x * x, y * y, x * y
                r2 = xx + yy
                radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
                rx = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx) - xd
                ry = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy - yd
                a = radial + 2.0 * xx * dradial + 2.0 * p1 * y + 6.0 * p2 * x
                b = 2.0 * xy * dradial + 2.0 * p1 * x + 2.0 * p2 * y
                d = radial + 2.0 * yy * dradial + 6.0 * p1 * y + 2.0 * p2 * x
                det = a * d - b * b
                sx = (d * rx - b * ry) / det
                sy = (a * ry - b * rx) / det
                x -= sx
                y -= sy
                if not (abs(sx) > 1e-14 or abs(sy) > 1e-14):
                    break
        norm = math.sqrt(x * x + y * y + 1.0)
        bx, by, bz = x / norm, y / norm, 1.0 / norm
        for j in range(3):
            out[n, j] = bx * R[0, j] + by * R[1, j] + bz * R[2, j]


def pixel_directions(
    focal: tuple[float, float],
    principal_point: tuple[float, float],
    distortion: tuple[float, float, float, float, float],
    R: NDArray[np.float64],
    uv: NDArray[np.float64],
    iterations: int = 20,
) -> NDArray[np.float64]:
    """Unit map-frame directions ``b R`` (n, 3) of the rays through pixels ``uv`` (n, 2):
    ``b`` the camera-frame bearing of the undistorted normalised point, the Brown-Conrady
    ``distortion`` (k1, k2, k3, p1, p2) removed per point by the Newton iteration of
    :meth:`georeg.camera.Distortion.remove` (same steps, same stopping rule), one point at a
    time without temporaries."""
    pts = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    out = np.empty((len(pts), 3), dtype=np.float64)
    _pixel_directions(
        float(focal[0]),
        float(focal[1]),
        float(principal_point[0]),
        float(principal_point[1]),
        np.asarray(distortion, dtype=np.float64),
        np.ascontiguousarray(R, dtype=np.float64),
        pts,
        int(iterations),
        out,
    )
    return out
