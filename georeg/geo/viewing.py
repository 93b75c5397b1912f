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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose
from .gridmap import GridMap
from .raster import Raster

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


#: From this many pixels on, :func:`pixel_rays` runs compiled (rendering's chips); fewer go
#: through :meth:`Camera.bearings` (no numba for a few rays, e.g. before a command's imports).
_COMPILED_RAYS = 4096


def pixel_rays(pose: Pose, camera: Camera, uv: ArrayLike) -> NDArray[np.float64]:
    """Map-frame directions (n, 3) of the rays through photo pixels ``uv`` (n, 2), distorted
    pixel coordinates as recorded; unit length."""
    pts = np.asarray(uv, dtype=float).reshape(-1, 2)
    if len(pts) < _COMPILED_RAYS:
        return camera.bearings(pts) @ pose.R
    from ._kernels import pixel_directions

    d = camera.dist
    return pixel_directions(
        (camera.fx, camera.fy), camera.pp, (d.k1, d.k2, d.k3, d.p1, d.p2), pose.R, pts
    )


def ground_points(
    pose: Pose, camera: Camera, dem: Raster | HeightGrid, uv: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where the rays through photo pixels ``uv`` (n, 2) first meet the DEM: (n, 3), ok."""
    d = pixel_rays(pose, camera, uv)
    return ray_dem_intersection(dem, np.broadcast_to(pose.center, d.shape), d)


def image_border(camera: Camera, n: int = 5, inset_px: float = 0.0) -> NDArray[np.float64]:
    """Points (4n, 2) around the image border, ``inset_px`` inside it, clockwise from the
    top-left corner: ``n`` per side, each side from its first corner up to (not including)
    the next, so no point repeats (a polygon's ring without duplicate vertices)."""
    assert camera.size is not None
    w, h = camera.size
    a = min(inset_px, 0.25 * (w - 1), 0.25 * (h - 1))
    t = np.linspace(0.0, 1.0, n, endpoint=False)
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
    """One chunk's unit rays in the DEM's pixel space: (row, col) at the origin and their
    rates per metre along the ray, exact for an affine grid map and linearised at the origin
    otherwise (they bound the box and the steps; heights are always taken at the exactly
    mapped position)."""

    r0: NDArray[np.float64]
    c0: NDArray[np.float64]
    dr: NDArray[np.float64]
    dc: NDArray[np.float64]
    z0: NDArray[np.float64]
    dz: NDArray[np.float64]
    affine: bool

    @classmethod
    def make(cls, gmap: GridMap, O: NDArray[np.float64], D: NDArray[np.float64]) -> _ChunkRays:
        """Rays from origins ``O`` along unit directions ``D`` (n, 3)."""
        r0, c0 = gmap(O[:, 0], O[:, 1])
        J = gmap.jacobian(O[:, 0], O[:, 1]) if gmap.degree > 1 else gmap.jacobian(0.0, 0.0)
        dc = J[..., 0, 0] * D[:, 0] + J[..., 0, 1] * D[:, 1]
        dr = J[..., 1, 0] * D[:, 0] + J[..., 1, 1] * D[:, 1]
        return cls(r0, c0, dr, dc, O[:, 2], D[:, 2], gmap.degree == 1)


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


def _ray_chunk(
    zgrid: NDArray[np.float32],
    gmap: GridMap,
    stats: tuple[float, float, float, float],
    O: NDArray[np.float64],
    D: NDArray[np.float64],
    max_iter: int,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`ray_dem_distance` for one chunk of rays: the box, the step bounds, then the
    compiled march (:func:`georeg.geo._kernels.march_rays`)."""
    from ._kernels import march_rays

    h, w = zgrid.shape
    zmin, zmax, gx, gy = stats
    n = D.shape[0]
    norm = np.linalg.norm(D, axis=1)
    bad = ~(np.isfinite(norm) & (norm > 0) & np.isfinite(O).all(axis=1))
    D = D / np.where(bad, 1.0, norm)[:, None]
    t_out = np.full(n, np.nan)
    rays = _ChunkRays.make(gmap, O, D)
    t_lo, t_hi = _entry_interval(rays, h, w, zmin, zmax)
    idx = np.nonzero(~bad & (t_lo <= t_hi) & np.isfinite(t_lo) & np.isfinite(t_hi))[0]
    if idx.size:
        dc, dr = np.abs(rays.dc[idx]), np.abs(rays.dr[idx])
        # A curved map changes its Jacobian by ~1e-3 over a photo's reach: 5 % is ample.
        slack = 1.0 if rays.affine else 1.05
        lip = np.abs(rays.dz[idx]) + slack * (gx * dc + gy * dr) + 1e-12
        min_step = 0.5 / np.maximum(np.maximum(dc, dr), 1e-12)
        g = gmap
        t_out[idx] = march_rays(
            zgrid, g.coef, g.x0, g.y0, g.scale, g.degree, O[idx], D[idx],
            t_lo[idx], t_hi[idx], lip, min_step, max_iter,
        )  # fmt: skip
    return t_out, np.isfinite(t_out)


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
