"""Viewing geometry: rays from photo pixels, their first hit on the DEM, footprints and GSD.

One module for everything that casts a ray (the pipeline, rendering, orthorectification,
synthesis). The DEM is a :class:`HeightGrid`: heights on the DEM's *own* grid with a
:class:`~georeg.geo.gridmap.GridMap` from the working frame into it, so a DEM in another CRS
(geographic SRTM under a UTM pose, say) is intersected where it is, bilinear in its own cells,
never reprojected onto an intermediate grid. A :class:`~georeg.geo.raster.Raster` already in
the working frame is the special case of an affine map.

Frames (``docs/conventions.md``): map points and ray directions are working-frame metres
(x east, y north, z up); ``x_cam = R (X - C)``, so a camera bearing ``b`` points along
``R^T b`` in the map.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose
from .gridmap import GridMap
from .raster import Raster, _bilinear_exact, remap_bilinear

__all__ = [
    "HeightGrid",
    "pixel_rays",
    "ray_dem_distance",
    "ray_dem_intersection",
    "ground_points",
    "image_border",
    "footprint",
    "photo_gsd",
]


@dataclass(frozen=True)
class HeightGrid:
    """A DEM on its own grid, addressed from the working frame.

    Attributes
    ----------
    z : (h, w) float32 array
        Cell-centre heights (metres), NaN where there is no height.
    gridmap : GridMap
        Working-frame (x, y) -> fractional (row, col) of ``z``.
    path : str, optional
        Source file, for messages.
    """

    z: NDArray[np.float32]
    gridmap: GridMap
    path: str | None = None

    @classmethod
    def from_raster(cls, dem: Raster) -> HeightGrid:
        """A DEM raster whose CRS is the working frame."""
        z = np.where(dem.valid, dem.data, np.nan).astype(np.float32)
        return cls(z, GridMap.affine(dem.transform), dem.path)

    def sample(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Bilinear heights at working-frame (x, y): (values, ok); NaN where not ok."""
        v = self.gridmap.sample(self.z, x, y)
        ok = np.isfinite(v)
        return np.where(ok, v, np.nan), ok


def _as_grid(dem: Raster | HeightGrid) -> HeightGrid:
    return dem if isinstance(dem, HeightGrid) else HeightGrid.from_raster(dem)


def pixel_rays(pose: Pose, camera: Camera, uv: ArrayLike) -> NDArray[np.float64]:
    """Map-frame directions (n, 3) of the rays through photo pixels ``uv`` (n, 2), distorted
    pixel coordinates as recorded; unit length."""
    return camera.bearings(np.asarray(uv, dtype=float).reshape(-1, 2)) @ pose.R


def ground_points(
    pose: Pose, camera: Camera, dem: Raster | HeightGrid, uv: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where the rays through photo pixels ``uv`` (n, 2) first meet the DEM: (n, 3), ok."""
    d = pixel_rays(pose, camera, uv)
    return ray_dem_intersection(dem, np.broadcast_to(pose.center, d.shape), d)


def image_border(camera: Camera, n: int = 5, inset_px: float = 0.0) -> NDArray[np.float64]:
    """Points (4n, 2) around the image border, ``inset_px`` inside it, clockwise."""
    assert camera.size is not None
    w, h = camera.size
    a = min(inset_px, 0.25 * (w - 1), 0.25 * (h - 1))
    t = np.linspace(0.0, 1.0, n)
    u0, u1, v0, v1 = a, w - 1.0 - a, a, h - 1.0 - a
    u = np.concatenate([u0 + t * (u1 - u0), np.full(n, u1), u1 - t * (u1 - u0), np.full(n, u0)])
    v = np.concatenate([np.full(n, v0), v0 + t * (v1 - v0), np.full(n, v1), v1 - t * (v1 - v0)])
    return np.stack([u, v], axis=1)


def footprint(
    pose: Pose, camera: Camera, dem: Raster | HeightGrid, inset_px: float = 0.0, n: int = 9
) -> NDArray[np.float64] | None:
    """Polygon (k, 2) where the photo's border rays (``inset_px`` inside the edge) meet the
    DEM, working frame; None when fewer than three do."""
    P, ok = ground_points(pose, camera, dem, image_border(camera, n=n, inset_px=inset_px))
    if ok.sum() < 3:
        return None
    return P[ok, :2]


def photo_gsd(pose: Pose, camera: Camera, dem: Raster | HeightGrid) -> float:
    """Ground sample distance (m/px) at the image centre: range to the ground seen there over
    the focal length in pixels; NaN when the central ray misses the DEM."""
    assert camera.size is not None
    uv = np.array([[(camera.size[0] - 1) / 2.0, (camera.size[1] - 1) / 2.0]])
    P, ok = ground_points(pose, camera, dem, uv)
    if not ok[0]:
        return math.nan
    return float(np.linalg.norm(P[0] - pose.center) / camera.f)


def ray_dem_distance(
    dem: Raster | HeightGrid,
    origins: ArrayLike,
    directions: ArrayLike,
    *,
    max_iter: int = 100000,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Distance along each ray to its first intersection with the DEM surface.

    The DEM surface is the bilinear interpolant of the cell-centre heights. Rays are marched by
    conservative sphere tracing (the step is the height above the surface divided by a
    Lipschitz bound of ray-height-minus-terrain, but at least half a DEM cell horizontally), from
    the ray's entry into the DEM's height range, to the first sign change; the bracket is then
    refined by the Illinois (false-position) method on the exact bilinear surface.

    Parameters
    ----------
    dem : Raster or HeightGrid
        Heights in metres (a Raster in the rays' CRS, or a DEM on its own grid).
    origins : (n, 3) array
        Ray origins (map x, y, z), metres.
    directions : (n, 3) array
        Ray directions (need not be unit length).

    Returns
    -------
    t : (n,) array
        Distance in metres along the *unit* direction; NaN where not ok.
    ok : (n,) bool array
        False for rays that miss the DEM, leave it, start under the surface, or hit nodata.
    """
    O = np.asarray(origins, dtype=float).reshape(-1, 3)
    D = np.asarray(directions, dtype=float).reshape(-1, 3)
    if O.shape != D.shape:
        O, D = np.broadcast_arrays(O, D)
        O = O.reshape(-1, 3)
        D = D.reshape(-1, 3)
    n = D.shape[0]
    grid = _as_grid(dem)
    zgrid = grid.z
    valid = np.isfinite(zgrid)
    h, w = zgrid.shape
    t_all = np.full(n, np.nan)
    ok_all = np.zeros(n, dtype=bool)
    if h < 2 or w < 2 or not valid.any() or n == 0:
        return t_all, ok_all
    zmin = float(np.nanmin(zgrid))
    zmax = float(np.nanmax(zgrid))
    # Lipschitz bound of f(t) = z(t) - dem(t): per-pixel height differences of the bilinear
    # surface bound its gradient componentwise.
    gx = float(np.nan_to_num(np.nanmax(np.abs(np.diff(zgrid, axis=1))), nan=0.0))
    gy = float(np.nan_to_num(np.nanmax(np.abs(np.diff(zgrid, axis=0))), nan=0.0))
    stats = (zmin, zmax, gx, gy)

    def run(k: int) -> None:
        sl = slice(k, min(k + _RAY_CHUNK, n))
        t_all[sl], ok_all[sl] = _ray_chunk(zgrid, grid.gridmap, stats, O[sl], D[sl], max_iter)

    # Chunks keep temporaries cache-sized (several times faster than whole-array passes) and
    # run on threads: numpy and cv2 release the GIL. Chunks are independent: deterministic.
    starts = range(0, n, _RAY_CHUNK)
    workers = min(os.cpu_count() or 1, 8, len(starts))
    if workers > 1:
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(run, starts))
    else:
        for k in starts:
            run(k)
    return t_all, ok_all


_RAY_CHUNK = 1 << 17


@dataclass(frozen=True)
class _ChunkRays:
    """One chunk's unit rays in the DEM's pixel space, and each ray's height over the terrain.

    (row, col) are affine in t for an affine grid map; otherwise they are linearised at the
    origin for the box and the step bounds, and the heights are always taken at the exactly
    mapped position.
    """

    zgrid: NDArray[np.float32]
    gmap: GridMap
    affine: bool
    r0: NDArray[np.float64]
    c0: NDArray[np.float64]
    dr: NDArray[np.float64]
    dc: NDArray[np.float64]
    z0: NDArray[np.float64]
    dz: NDArray[np.float64]
    O: NDArray[np.float64]
    D: NDArray[np.float64]

    @classmethod
    def make(
        cls,
        zgrid: NDArray[np.float32],
        gmap: GridMap,
        O: NDArray[np.float64],
        D: NDArray[np.float64],
    ) -> _ChunkRays:
        """Rays from origins ``O`` along unit directions ``D`` (n, 3)."""
        r0, c0 = gmap(O[:, 0], O[:, 1])
        J = gmap.jacobian(O[:, 0], O[:, 1]) if gmap.degree > 1 else gmap.jacobian(0.0, 0.0)
        dc = J[..., 0, 0] * D[:, 0] + J[..., 0, 1] * D[:, 1]
        dr = J[..., 1, 0] * D[:, 0] + J[..., 1, 1] * D[:, 1]
        return cls(zgrid, gmap, gmap.degree == 1, r0, c0, dr, dc, O[:, 2], D[:, 2], O, D)

    def pix(
        self, ii: NDArray[np.int64], tt: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fractional (row, col) of rays ``ii`` at distances ``tt``."""
        if self.affine:
            return self.r0[ii] + tt * self.dr[ii], self.c0[ii] + tt * self.dc[ii]
        O, D = self.O, self.D
        return self.gmap(O[ii, 0] + tt * D[ii, 0], O[ii, 1] + tt * D[ii, 1])

    def f_exact(self, ii: NDArray[np.int64], tt: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ray height minus the exact bilinear terrain (NaN on nodata)."""
        if self.affine:
            rr, cc = self.pix(ii, tt)
            zz = _bilinear_exact(self.zgrid, rr, cc)
        else:
            O, D = self.O, self.D
            zz = self.gmap.sample(self.zgrid, O[ii, 0] + tt * D[ii, 0], O[ii, 1] + tt * D[ii, 1])
        return self.z0[ii] + tt * self.dz[ii] - zz

    def f_fast(self, ii: NDArray[np.int64], tt: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`f_exact` by cv2's quantised lookup (to within ``eps``) for an affine map."""
        if not self.affine:
            # The compiled exact lookup is as cheap as cv2's quantised one here.
            return self.f_exact(ii, tt)
        rr, cc = self.pix(ii, tt)
        zz = remap_bilinear(self.zgrid, rr, cc, replicate=True)
        return self.z0[ii] + tt * self.dz[ii] - zz.astype(np.float64)


class _Front(NamedTuple):
    """The rays still marching: index, distance, end of the box, Lipschitz bound, least step
    and ray-height-over-terrain at ``t``."""

    idx: NDArray[np.int64]
    t: NDArray[np.float64]
    tend: NDArray[np.float64]
    lip: NDArray[np.float64]
    min_step: NDArray[np.float64]
    f: NDArray[np.float64]


class _Brackets(NamedTuple):
    """Rays whose march crossed the surface: index and the bracket, f(a) > 0 >= f(b)."""

    i: NDArray[np.int64]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    fa: NDArray[np.float64]
    fb: NDArray[np.float64]


def _entry_interval(
    rays: _ChunkRays, h: int, w: int, zmin: float, zmax: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Parametric interval of each ray inside the pixel-centre box and the height slab."""
    n = rays.z0.shape[0]
    zpad = 1e-3 * max(1.0, abs(zmin), abs(zmax))
    t_lo = np.zeros(n)
    t_hi = np.full(n, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p0, dp, lim in (
            (rays.c0, rays.dc, w - 1.0),
            (rays.r0, rays.dr, h - 1.0),
            (rays.z0, rays.dz, None),
        ):
            # The height slab is padded so rays start strictly above the highest cell.
            lo, hi = (0.0, lim) if lim is not None else (zmin - zpad, zmax + zpad)
            ta = (lo - p0) / dp
            tb = (hi - p0) / dp
            par = np.abs(dp) < 1e-15
            inside = (p0 >= lo) & (p0 <= hi)
            t1 = np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
            t2 = np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
            t_lo = np.maximum(t_lo, t1)
            t_hi = np.minimum(t_hi, t2)
    return t_lo, t_hi


def _start_front(
    rays: _ChunkRays,
    idx: NDArray[np.int64],
    t_lo: NDArray[np.float64],
    t_hi: NDArray[np.float64],
    gx: float,
    gy: float,
    eps: float,
) -> _Front:
    """The candidate rays ``idx`` at their entry, with their step bounds; those that start
    under the surface or on nodata dropped."""
    dz, dc, dr = rays.dz, rays.dc, rays.dr
    t = t_lo[idx]
    tend = t_hi[idx]
    # A curved map changes its Jacobian by ~1e-3 over a photo's reach: 5 % is ample.
    slack = 1.0 if rays.affine else 1.05
    lip = np.abs(dz[idx]) + slack * (gx * np.abs(dc[idx]) + gy * np.abs(dr[idx])) + 1e-12
    hspeed = np.maximum(np.abs(dc[idx]), np.abs(dr[idx]))
    min_step = 0.5 / np.maximum(hspeed, 1e-12)

    f = rays.f_fast(idx, t)
    near = ~(f > eps)  # NaN or close to / under the surface: decide on the exact value
    if near.any():
        f[near] = rays.f_exact(idx[near], t[near])
    # Starting under the surface (entering the DEM box through its side below ground, or an
    # origin below the terrain) is not a surface hit; nor is a nodata start.
    start_ok = np.isfinite(f) & (f > 0)
    return _Front(
        idx[start_ok],
        t[start_ok],
        tend[start_ok],
        lip[start_ok],
        min_step[start_ok],
        f[start_ok],
    )


def _march(rays: _ChunkRays, front: _Front, eps: float, max_iter: int) -> _Brackets | None:
    """Sphere-trace the front to the first sign change of each ray (None: no ray crossed)."""
    idx, t, tend, lip, min_step, f = front
    br_i: list[NDArray[np.int64]] = []
    br_a: list[NDArray[np.float64]] = []
    br_b: list[NDArray[np.float64]] = []
    br_fa: list[NDArray[np.float64]] = []
    br_fb: list[NDArray[np.float64]] = []
    it = 0
    while idx.size and it < max_iter:
        it += 1
        step = np.maximum(f / lip, min_step)
        tn = np.minimum(t + step, tend)
        fn = rays.f_fast(idx, tn)
        nodata = ~np.isfinite(fn)
        crossing = ~nodata & (fn <= eps)
        if crossing.any():
            ci = np.nonzero(crossing)[0]
            fe = rays.f_exact(idx[ci], tn[ci])
            hit = np.isfinite(fe) & (fe <= 0)
            hi_ = ci[hit]
            br_i.append(idx[hi_])
            br_a.append(t[hi_])
            br_b.append(tn[hi_])
            br_fa.append(f[hi_])
            br_fb.append(fe[hit])
            # Near misses keep marching with the exact value.
            fn = fn.copy()
            fn[ci[~hit]] = np.where(np.isfinite(fe[~hit]), fe[~hit], np.nan)
            crossing[ci[~hit]] = False
            nodata[ci[~hit]] = ~np.isfinite(fe[~hit])
        done = crossing | nodata | (tn >= tend)
        keep = ~done
        idx, t, tend, lip, min_step = idx[keep], tn[keep], tend[keep], lip[keep], min_step[keep]
        f = fn[keep]
    if not br_i:
        return None
    return _Brackets(
        np.concatenate(br_i),
        np.concatenate(br_a),
        np.concatenate(br_b),
        np.concatenate(br_fa),
        np.concatenate(br_fb),
    )


def _illinois(rays: _ChunkRays, br: _Brackets) -> NDArray[np.float64]:
    """Illinois false position on the exact surface, f(a) > 0 >= f(b): each bracket's root
    (NaN where nodata lies inside it); converged rays drop out."""
    bi, a, b, fa, fb = br
    t_fin = np.full(bi.size, np.nan)
    act = np.arange(bi.size)
    side = np.zeros(bi.size, dtype=np.int8)
    for _ in range(60):
        denom = fa - fb
        tm = np.where(
            denom > 0, (a * (-fb) + b * fa) / np.where(denom > 0, denom, 1.0), 0.5 * (a + b)
        )
        fm = rays.f_exact(bi[act], tm)
        lost = ~np.isfinite(fm)  # nodata inside the bracket (only for long vertical steps)
        conv = lost | (np.abs(fm) < 1e-6) | ((b - a) < 1e-6)
        t_fin[act[conv & ~lost]] = tm[conv & ~lost]
        keep = ~conv
        if not keep.any():
            break
        pos = fm > 0
        # Replace the endpoint with the same sign; halve the other's f when a side repeats.
        a_n = np.where(pos, tm, a)
        fa_n = np.where(pos, fm, np.where(side == -1, fa * 0.5, fa))
        b_n = np.where(pos, b, tm)
        fb_n = np.where(pos, np.where(side == 1, fb * 0.5, fb), fm)
        side_n = np.where(pos, 1, -1).astype(np.int8)
        act, a, fa, b, fb, side = (
            act[keep],
            a_n[keep],
            fa_n[keep],
            b_n[keep],
            fb_n[keep],
            side_n[keep],
        )
    else:
        t_fin[act] = 0.5 * (a + b)
    return t_fin


def _ray_chunk(
    zgrid: NDArray[np.float32],
    gmap: GridMap,
    stats: tuple[float, float, float, float],
    O: NDArray[np.float64],
    D: NDArray[np.float64],
    max_iter: int,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`ray_dem_distance` for one chunk of rays."""
    h, w = zgrid.shape
    zmin, zmax, gx, gy = stats
    n = D.shape[0]
    norm = np.linalg.norm(D, axis=1)
    bad = ~(np.isfinite(norm) & (norm > 0) & np.isfinite(O).all(axis=1))
    D = D / np.where(bad, 1.0, norm)[:, None]
    t_out_all = np.full(n, np.nan)
    ok_all = np.zeros(n, dtype=bool)
    rays = _ChunkRays.make(zgrid, gmap, O, D)
    t_lo, t_hi = _entry_interval(rays, h, w, zmin, zmax)
    cand = ~bad & (t_lo <= t_hi) & np.isfinite(t_lo) & np.isfinite(t_hi)
    # cv2.remap quantizes positions to 1/32 px; allow for that (plus float32 rounding).
    eps = (gx + gy) / 32.0 + 1e-6 * max(abs(zmin), abs(zmax), 1.0)
    front = _start_front(rays, np.nonzero(cand)[0], t_lo, t_hi, gx, gy, eps)
    br = _march(rays, front, eps, max_iter)
    if br is None:
        return t_out_all, ok_all
    t_fin = _illinois(rays, br)
    good = np.isfinite(t_fin)
    t_out_all[br.i[good]] = t_fin[good]
    ok_all[br.i[good]] = True
    return t_out_all, ok_all


def ray_dem_intersection(
    dem: Raster | HeightGrid, origins: ArrayLike, directions: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """First intersection of rays with the DEM surface (see :func:`ray_dem_distance`).

    Parameters
    ----------
    dem : Raster or HeightGrid
        Heights (metres): a Raster in the rays' CRS, or a DEM on its own grid.
    origins, directions : (n, 3) arrays
        Map coordinates (metres); directions need not be normalized.

    Returns
    -------
    points : (n, 3) array
        Intersection points (x, y, z); NaN where not ok.
    ok : (n,) bool array
    """
    O = np.asarray(origins, dtype=float).reshape(-1, 3)
    D = np.asarray(directions, dtype=float).reshape(-1, 3)
    O, D = np.broadcast_arrays(O, D)
    t, ok = ray_dem_distance(dem, O, D)
    norm = np.linalg.norm(D, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        P = O + D / norm[:, None] * t[:, None]
    P[~ok] = np.nan
    return P, ok
