"""Orthorectification: a photo with a known pose, draped on the DEM, resampled to a map grid.

For every output cell centre ``(x, y)``: the height ``z`` is the DEM's bilinear interpolant,
``(x, y, z)`` is projected through the pose and the (distorting) camera into the photo, and the
photo is sampled there bilinearly (``cv2.remap``). This is the inverse of
:func:`georeg.synth.render_photo`, which casts photo rays into the DEM.

A cell is nodata when its DEM height is missing, when it lies behind the camera, when it
projects outside the photo, when its ideal (undistorted) ray lies outside the lens's valid field
(far outside the image a Brown polynomial folds back and would put far-away ground *inside* the
photo), or -- with ``occlusion=True`` -- when the terrain hides it from the camera. Occlusion is
tested by casting the ray from the camera centre toward the cell's ground point into the DEM
(:func:`georeg.geo.viewing.ray_dem_distance`): the cell is hidden when the ray meets the terrain
clearly before reaching it. It is off by default: near-nadir frames over terrain that is low
relative to the flying height are hardly ever self-occluded, and the test costs one ray march
per cell. Without it, hidden ground receives the colour of whatever the camera saw in front of
it ("double mapping"), as in a classic orthorectification without a true-ortho step.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from affine import Affine
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS
from rasterio.windows import Window

from . import diagnose
from ._options import merge_options
from .camera import Camera, Pose
from .errors import InputError
from .geo.crs import (
    horizontal_crs,
    parse_crs,
    require_earth_crs,
    transfer_pose,
    transform_points,
    vertical_unit,
    working_crs,
)
from .geo.raster import Raster, geotiff_profile, geotiff_writer, remap_bilinear
from .geo.viewing import ground_points, ray_dem_distance

__all__ = [
    "OrthoImage",
    "OrthoGrid",
    "OrthoOptions",
    "OrthoFileOptions",
    "ortho_grid",
    "gsd_resolution",
    "dem_decimation",
    "pose_in_frame",
    "read_photo_dem",
    "orthorectify",
    "orthorectify_to_file",
    "write_orthophoto",
    "photo_gsd",
    "photo_footprint",
]

Bounds = tuple[float, float, float, float]

#: Output cells per processing chunk (bounds the temporaries to a few tens of MB).
_CHUNK_CELLS = 1 << 18


@dataclass
class OrthoImage:
    """An orthorectified photo on a north-up map grid.

    Attributes
    ----------
    data : (bands, h, w) float32 array
        Photo values (the photo's digital numbers, bands in the photo's channel order); 0 where
        not valid.
    valid : (h, w) bool array
        True where the cell was seen by the photo (see :func:`orthorectify`).
    transform : affine.Affine
        rasterio's corner-based pixel -> map transform (north-up).
    crs : pyproj.CRS
        CRS of the grid.
    dtype : numpy dtype
        The photo's dtype; :func:`write_orthophoto` writes in it.
    """

    data: NDArray[np.float32]
    valid: NDArray[np.bool_]
    transform: Affine
    crs: CRS
    dtype: np.dtype[Any]

    @property
    def shape(self) -> tuple[int, int]:
        """(h, w) of the grid."""
        return (int(self.valid.shape[0]), int(self.valid.shape[1]))

    @property
    def resolution(self) -> tuple[float, float]:
        """(x, y) cell size in map units (positive)."""
        return (abs(self.transform.a), abs(self.transform.e))

    @property
    def bounds(self) -> Bounds:
        """(left, bottom, right, top) of the grid's outer edges."""
        h, w = self.shape
        t = self.transform
        return (t.c, t.f + t.e * h, t.c + t.a * w, t.f)

    def to_raster(self) -> Raster:
        """The same grid as a :class:`georeg.geo.raster.Raster` (grey = band mean, RGB in
        ``bands`` when there are three bands), e.g. as a reference orthophoto in memory."""
        grey = self.data.mean(axis=0, dtype=np.float32) if self.data.shape[0] > 1 else self.data[0]
        bands = self.data.copy() if self.data.shape[0] == 3 else None
        return Raster(
            grey.astype(np.float32), self.valid.copy(), self.transform, self.crs, None, bands
        )


# -- geometry helpers ----------------------------------------------------------------------------


def _image_grid(camera: Camera, n: int) -> NDArray[np.float64]:
    """(n*n, 2) pixels on a regular grid spanning the whole image, border included."""
    assert camera.size is not None
    w, h = camera.size
    u, v = np.meshgrid(np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def photo_gsd(pose: Pose, camera: Camera, dem: Raster) -> float:
    """Ground sample distance (metres per pixel) at the image centre: the distance from the
    camera to the ground seen there, divided by the focal length in pixels.

    Raises
    ------
    InputError
        When the central ray misses the DEM.
    """
    if camera.size is None:
        raise InputError("camera.size is required")
    w, h = camera.size
    P, ok = ground_points(pose, camera, dem, np.array([[(w - 1) / 2.0, (h - 1) / 2.0]]))
    if not ok[0]:
        raise InputError(
            "the ray through the image centre misses the DEM (it passes above the horizon "
            "or beyond the DEM's edge): check the pose (its z in metres in the DEM's datum, "
            "its pitch) and that the DEM covers the view, or give the output resolution"
        )
    return float(np.linalg.norm(P[0] - pose.center)) / camera.f


def photo_footprint(pose: Pose, camera: Camera, dem: Raster, n: int = 21) -> NDArray[np.float64]:
    """Ground points (k, 2) seen at an ``n x n`` grid of photo pixels spanning the image
    (border included) whose rays meet the DEM; map x, y in the DEM's CRS.

    A grid rather than the border alone so that obliques whose upper rays pass above the
    horizon or leave the DEM still give the extent of the ground they see.
    """
    if camera.size is None:
        raise InputError("camera.size is required")
    P, ok = ground_points(pose, camera, dem, _image_grid(camera, n))
    return P[ok, :2]


def _field_limit(camera: Camera) -> float:
    """Largest ideal normalized radius the photo can record, with a margin: where the
    distortion polynomial is trusted (beyond it, it may fold back into the image)."""
    assert camera.size is not None
    w, h = camera.size
    t = np.linspace(0.0, 1.0, 33)
    u = np.concatenate([t * w - 0.5, np.full_like(t, w - 0.5), t * w - 0.5, np.full_like(t, -0.5)])
    v = np.concatenate([np.full_like(t, -0.5), t * h - 0.5, np.full_like(t, h - 0.5), t * h - 0.5])
    xy = camera.normalized(np.stack([u, v], axis=1))
    return float(np.sqrt((xy**2).sum(axis=1)).max()) * 1.05 + 1e-9


def _grid(bounds: Bounds, res: tuple[float, float], snap: bool) -> tuple[Affine, int, int]:
    left, bottom, right, top = bounds
    rx, ry = res
    if snap:
        # Default grids align to multiples of the cell size, so neighbouring orthos line up.
        left = math.floor(left / rx) * rx
        right = math.ceil(right / rx) * rx
        bottom = math.floor(bottom / ry) * ry
        top = math.ceil(top / ry) * ry
    w = max(1, math.ceil((right - left) / rx - 1e-9))
    h = max(1, math.ceil((top - bottom) / ry - 1e-9))
    return Affine(rx, 0.0, left, 0.0, -ry, top), w, h


def _parse_resolution(resolution: float | tuple[float, float]) -> tuple[float, float]:
    r = np.atleast_1d(np.asarray(resolution, dtype=float)).ravel()
    if r.size == 1:
        r = np.repeat(r, 2)
    if r.size != 2 or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise InputError(f"resolution must be one or two positive numbers, got {resolution!r}")
    return float(r[0]), float(r[1])


# -- the orthorectifier --------------------------------------------------------------------------


@dataclass(frozen=True)
class OrthoGrid:
    """The output grid of an orthorectification, known before anything is allocated.

    Attributes
    ----------
    transform : affine.Affine
        rasterio's corner-based pixel -> map transform (north-up).
    width, height : int
        Cells.
    crs : pyproj.CRS
        CRS of the grid.
    """

    transform: Affine
    width: int
    height: int
    crs: CRS

    @property
    def shape(self) -> tuple[int, int]:
        """(h, w) of the grid."""
        return (self.height, self.width)

    @property
    def resolution(self) -> tuple[float, float]:
        """(x, y) cell size in map units (positive)."""
        return (abs(self.transform.a), abs(self.transform.e))

    def nbytes(self, bands: int, dtype: Any) -> int:
        """Bytes of the grid as ``bands`` bands of ``dtype`` (uncompressed file content)."""
        return self.width * self.height * int(bands) * np.dtype(dtype).itemsize


def _check_arguments(camera: Any, pose: Any, dem: Any) -> None:
    """The objects :func:`orthorectify` takes, each named when it is something else (a
    file's path was an AttributeError deep inside)."""
    for name, value, kind, hint in (
        ("camera", camera, Camera, "read a camera file with georeg.read_camera"),
        ("pose", pose, Pose, "a GeoregResult's is result.pose"),
        ("dem", dem, Raster, "read it with georeg.ortho.read_photo_dem(path, camera, pose, crs)"),
    ):
        if not isinstance(value, kind):
            raise InputError(
                f"{name} must be a georeg.{kind.__name__}, got a {type(value).__name__} ({hint})"
            )


def _check_photo(photo: ArrayLike, camera: Camera) -> tuple[NDArray[Any], Camera]:
    if isinstance(photo, str | os.PathLike):
        raise InputError(
            f"photo must be an image array, got the path {str(photo)!r} (read it with "
            "georeg.photo.read_colour_photo)"
        )
    img = np.asarray(photo)
    if img.ndim not in (2, 3) or img.shape[0] < 1 or img.shape[1] < 1:
        raise InputError(f"photo must be (h, w) or (h, w, c), got shape {img.shape}")
    if not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise InputError(f"photo must be numeric, got dtype {img.dtype}")
    h_img, w_img = img.shape[:2]
    if camera.size is None:
        camera = Camera(camera.focal_px, camera.principal_point, (w_img, h_img), camera.dist)
    elif tuple(camera.size) != (w_img, h_img):
        cw, ch = camera.size
        if img.ndim == 3 and img.shape[0] <= 4 and tuple(img.shape[1:]) == (ch, cw):
            raise InputError(
                f"photo shape {img.shape} is channels-first (bands, h, w); orthorectify "
                f"takes (h, w) or (h, w, c) photos: give ({ch}, {cw}, {img.shape[0]}), e.g. "
                "np.moveaxis(photo, 0, -1)"
            )
        raise InputError(
            f"photo size {w_img}x{h_img} does not match the camera size "
            f"{camera.size[0]}x{camera.size[1]}"
        )
    if img.ndim == 3 and img.shape[2] > 4:
        raise InputError(f"photo has {img.shape[2]} channels; at most 4 are supported")
    return img, camera


def _no_footprint(pose: Pose) -> str:
    """The error of a pose whose footprint does not meet the DEM, with the cause when the
    attitude looks at the horizon (a drone gimbal's pitch -90 given as georeg's pitch)."""
    _, pitch, roll = pose.heading_pitch_roll()
    why = diagnose.attitude_near_horizon(
        float(pose.optical_axis[2]), pitch, roll, "the pose's attitude"
    )
    return "the photo's footprint (from the pose) does not meet the DEM" + (
        f": {why}" if why else ""
    )


def gsd_resolution(pose: Pose, camera: Camera, dem: Raster, crs: Any = None) -> tuple[float, float]:
    """The default output cell size: the photo's GSD at the image centre (:func:`photo_gsd`),
    in ``crs`` units (default the DEM's) at the footprint's centre, rounded to 3 significant
    digits.

    Raises
    ------
    InputError
        When the central ray misses the DEM or the footprint does not meet it.
    """
    h_dem = horizontal_crs(dem.crs)
    h_out = h_dem if crs is None else horizontal_crs(parse_crs(crs))
    gsd = photo_gsd(pose, camera, dem)
    if h_out.equals(h_dem):
        res = (gsd, gsd)
    else:
        # One GSD east and north at the footprint's centre, measured in the output CRS.
        fp = photo_footprint(pose, camera, dem)
        if fp.shape[0] < 3:
            raise InputError(_no_footprint(pose))
        cx, cy = fp.mean(axis=0)
        xs, ys = transform_points(h_dem, h_out, [cx, cx + gsd, cx], [cy, cy, cy + gsd])
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        res = (math.hypot(xs[1] - xs[0], ys[1] - ys[0]), math.hypot(xs[2] - xs[0], ys[2] - ys[0]))
    # Rounded to 3 significant digits: a readable cell size, within 0.5 % of the GSD.
    return (float(f"{res[0]:.3g}"), float(f"{res[1]:.3g}"))


def ortho_grid(
    camera: Camera,
    pose: Pose,
    dem: Raster,
    *,
    resolution: float | tuple[float, float] | None = None,
    bounds: Bounds | None = None,
    crs: Any = None,
) -> OrthoGrid:
    """The grid :func:`orthorectify` would fill, computed from the footprint and the
    resolution alone (a few hundred rays), so that its size can be checked first.

    Parameters are those of :func:`orthorectify` (``camera`` with its size).

    Returns
    -------
    OrthoGrid

    Raises
    ------
    InputError
        Bad resolution or bounds, or a footprint off the DEM.
    """
    if camera.size is None:
        raise InputError("camera.size is required")
    dem_crs = dem.crs
    # A compound DEM CRS (projected + vertical) and its horizontal part share the grid; an
    # orthophoto has no heights, so its CRS is the horizontal part.
    out_crs = horizontal_crs(dem_crs) if crs is None else parse_crs(crs)
    h_dem, h_out = horizontal_crs(dem_crs), horizontal_crs(out_crs)
    same = h_out.equals(h_dem)
    if bounds is None or resolution is None:
        fp = photo_footprint(pose, camera, dem)
        if fp.shape[0] < 3:
            raise InputError(_no_footprint(pose))
    if resolution is None:
        res = gsd_resolution(pose, camera, dem, out_crs)
    else:
        res = _parse_resolution(resolution)
    if bounds is None:
        if same:
            fx, fy = fp[:, 0], fp[:, 1]
            dl, db, dr, dt = dem.bounds
        else:
            fx, fy = (
                np.asarray(a, float) for a in transform_points(h_dem, h_out, fp[:, 0], fp[:, 1])
            )
            dl, db, dr, dt = _transformed_bounds(dem.bounds, h_dem, h_out)
        box = (
            max(float(fx.min()), dl),
            max(float(fy.min()), db),
            min(float(fx.max()), dr),
            min(float(fy.max()), dt),
        )
        if not (box[2] > box[0] and box[3] > box[1]):
            raise InputError(_no_footprint(pose))
        transform, w, h = _grid(box, res, snap=True)
    else:
        bl = [float(v) for v in bounds]
        ordered = len(bl) == 4 and bl[2] > bl[0] and bl[3] > bl[1]
        if not (ordered and all(map(math.isfinite, bl))):
            raise InputError(f"bounds must be finite (left, bottom, right, top), got {bounds!r}")
        transform, w, h = _grid((bl[0], bl[1], bl[2], bl[3]), res, snap=False)
    return OrthoGrid(transform, w, h, out_crs)


class _Rectifier:
    """Photo values at output cells: the per-cell work of :func:`orthorectify`, for any
    block of cells (each cell is independent, so blocks give the same values as a whole
    grid)."""

    def __init__(
        self,
        img: NDArray[Any],
        camera: Camera,
        pose: Pose,
        dem: Raster,
        grid: OrthoGrid,
        occlusion: bool,
        occlusion_tol_m: float | None,
    ) -> None:
        h_img, w_img = img.shape[:2]
        src = np.ascontiguousarray(img.reshape(h_img, w_img, -1), dtype=np.float32)
        self.nb = int(src.shape[2])
        self.src: NDArray[np.float32] = src[..., 0] if self.nb == 1 else src
        self.camera, self.pose, self.dem, self.grid = camera, pose, dem, grid
        self.occlusion = occlusion
        self.r_max = _field_limit(camera)
        self.tol = occlusion_tol_m if occlusion_tol_m is not None else max(dem.resolution)
        h_dem, h_out = horizontal_crs(dem.crs), horizontal_crs(grid.crs)
        self.same = h_out.equals(h_dem)
        self.h_dem, self.h_out = h_dem, h_out

    def cells(
        self, r0: int, r1: int, c0: int, c1: int
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """(values (bands, r1 - r0, c1 - c0) float32, 0 where not seen; seen (r1 - r0,
        c1 - c0)) of the grid's cells in rows r0..r1, columns c0..c1, in chunks of
        :data:`_CHUNK_CELLS`."""
        nr, nc = r1 - r0, c1 - c0
        out = np.zeros((self.nb, nr, nc), dtype=np.float32)
        valid = np.zeros((nr, nc), dtype=bool)
        rows_per = max(1, _CHUNK_CELLS // nc)
        for a in range(r0, r1, rows_per):
            b = min(r1, a + rows_per)
            vals, ok = self._chunk(a, b, c0, c1)
            out[:, a - r0 : b - r0] = vals
            valid[a - r0 : b - r0] = ok
        return out, valid

    def _chunk(
        self, r0: int, r1: int, c0: int, c1: int
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        transform, camera, pose, dem, nb = (
            self.grid.transform,
            self.camera,
            self.pose,
            self.dem,
            self.nb,
        )
        rr = np.arange(r0, r1, dtype=float)
        cc, rg = np.meshgrid(np.arange(c0, c1, dtype=float), rr)
        x = transform.a * (cc + 0.5) + transform.c
        y = transform.e * (rg + 0.5) + transform.f
        if self.same:
            xd, yd = x, y
        else:
            tx, ty = transform_points(self.h_out, self.h_dem, x.ravel(), y.ravel())
            xd = np.asarray(tx, float).reshape(x.shape)
            yd = np.asarray(ty, float).reshape(y.shape)
        z, ok = dem.sample(xd, yd)
        ok = ok.ravel()
        # Relative to the camera, component by component: (n, 3) @ (3, 3) matmuls are slow.
        d = (
            xd.ravel() - pose.center[0],
            yd.ravel() - pose.center[1],
            np.where(ok, z.ravel(), 0.0) - pose.center[2],
        )
        R = pose.R
        xc, yc, zc = (R[i, 0] * d[0] + R[i, 1] * d[1] + R[i, 2] * d[2] for i in range(3))
        ok &= zc > 0
        zs = np.where(ok, zc, 1.0)
        xn, yn = np.where(ok, xc / zs, 0.0), np.where(ok, yc / zs, 0.0)
        ok &= xn * xn + yn * yn <= self.r_max * self.r_max
        # Rays near the horizon give huge xn, yn: the distortion polynomial (r^6) would overflow
        # the float32 sample positions. Such cells are nodata anyway; sample them at the centre.
        xn, yn = np.where(ok, xn, 0.0), np.where(ok, yn, 0.0)
        uv = camera.pixels(np.stack([xn, yn], axis=-1))
        ok &= camera.contains(uv)
        if self.occlusion and ok.any():
            idx = np.nonzero(ok)[0]
            rays = np.stack([d[0][idx], d[1][idx], d[2][idx]], axis=1)
            dist = np.linalg.norm(rays, axis=1)
            t, hit = ray_dem_distance(dem, np.broadcast_to(pose.center, rays.shape), rays)
            hidden = hit & (t < dist - self.tol)
            ok[idx[hidden]] = False
        vals = remap_bilinear(self.src, uv[:, 1], uv[:, 0], border=0.0, replicate=True)
        vals = np.where(ok[:, None], vals.reshape(-1, nb), np.float32(0.0))
        n_r, n_c = r1 - r0, c1 - c0
        return np.moveaxis(vals.reshape(n_r, n_c, nb), -1, 0), ok.reshape(n_r, n_c)


@dataclass(frozen=True)
class OrthoOptions:
    """Settings of :func:`orthorectify`: the output grid and the occlusion test.

    Attributes
    ----------
    resolution : float or (float, float), optional
        Output cell size in ``crs`` units. Default: the photo's GSD at the image centre
        (:func:`photo_gsd`), converted to ``crs`` units at the footprint's centre.
    bounds : (left, bottom, right, top), optional
        Output extent in ``crs`` units. Default: the box around the photo's footprint on the
        DEM (:func:`photo_footprint`), clipped to the DEM and snapped outward to whole cells.
    crs : CRS-like, optional
        CRS of the output grid. Default: the DEM's (= the pose's) CRS. Cell centres are
        transformed into the DEM's CRS horizontally; heights are the DEM's.
    occlusion : bool
        Mark cells hidden from the camera by the terrain as nodata (one ray march per cell).
    occlusion_tol_m : float, optional
        A cell is hidden when the ray from the camera meets the DEM more than this (metres)
        short of the cell's ground point. Default: the DEM's cell size.
    """

    resolution: float | tuple[float, float] | None = None
    bounds: Bounds | None = None
    crs: Any = None
    occlusion: bool = False
    occlusion_tol_m: float | None = None


@dataclass(frozen=True)
class OrthoFileOptions(OrthoOptions):
    """Settings of :func:`orthorectify_to_file`: those of :class:`OrthoOptions` and the
    file's (as in :func:`write_orthophoto`).

    Attributes
    ----------
    nodata : float, optional
        Value written in nodata cells and tagged as the file's nodata (photo units; default
        0). Ignored with ``alpha``.
    alpha : bool
        Write an alpha band instead of a nodata value.
    compress : str
        GeoTIFF compression: "deflate" (default), "lzw", "none", ...
    """

    nodata: float | None = 0
    alpha: bool = False
    compress: str = "deflate"


def orthorectify(
    photo: ArrayLike,
    camera: Camera,
    pose: Pose,
    dem: Raster,
    options: OrthoOptions | None = None,
    **shortcuts: Any,
) -> OrthoImage:
    """Orthorectify a photo with a known pose onto a north-up map grid.

    The whole output is held in memory (float32 per band); :func:`orthorectify_to_file`
    writes the same values block by block, holding one block.

    Parameters
    ----------
    photo : (h, w) or (h, w, c) array
        The photo (any numeric dtype), pixel (0, 0) = centre of the top-left pixel; its size
        must match ``camera.size`` when that is set.
    camera : Camera
        Interior orientation (distortion honoured).
    pose : Pose
        Exterior orientation in the DEM's CRS (metres; ``x_cam = R @ (X - center)``).
    dem : Raster
        Heights in metres, in the pose's frame; bilinear between cell centres. For a
        :class:`georeg.GeoregResult` ``r``: ``read_photo_dem(path, camera, r.pose,
        r.working_crs)`` (:func:`read_photo_dem`, heights converted from the file's unit).
    options : OrthoOptions, optional
        The output grid (``resolution``, ``bounds``, ``crs``) and the occlusion test
        (``occlusion``, ``occlusion_tol_m``); default ``OrthoOptions()``.
    **shortcuts
        Fields of :class:`OrthoOptions` by keyword, applied over ``options``.

    Returns
    -------
    OrthoImage
        ``data`` (bands, h, w) float32 in the photo's units, ``valid`` (h, w).

    Raises
    ------
    InputError
        Photo/camera size mismatch, bad resolution or bounds, or a footprint off the DEM.
    """
    opt = merge_options(OrthoOptions, options, shortcuts, "orthorectify")
    _check_arguments(camera, pose, dem)
    img, camera = _check_photo(photo, camera)
    grid = _options_grid(camera, pose, dem, opt)
    rect = _Rectifier(img, camera, pose, dem, grid, opt.occlusion, opt.occlusion_tol_m)
    out, valid = rect.cells(0, grid.height, 0, grid.width)
    return OrthoImage(out, valid, grid.transform, grid.crs, img.dtype)


def _options_grid(camera: Camera, pose: Pose, dem: Raster, opt: OrthoOptions) -> OrthoGrid:
    """:func:`ortho_grid` for the grid settings of ``opt``."""
    return ortho_grid(camera, pose, dem, resolution=opt.resolution, bounds=opt.bounds, crs=opt.crs)


def _transformed_bounds(b: Bounds, src: CRS, dst: CRS) -> Bounds:
    t = np.linspace(0.0, 1.0, 21)
    xs = np.concatenate(
        [
            b[0] + t * (b[2] - b[0]),
            np.full_like(t, b[2]),
            b[0] + t * (b[2] - b[0]),
            np.full_like(t, b[0]),
        ]
    )
    ys = np.concatenate(
        [
            np.full_like(t, b[1]),
            b[1] + t * (b[3] - b[1]),
            np.full_like(t, b[3]),
            b[1] + t * (b[3] - b[1]),
        ]
    )
    x, y = transform_points(src, dst, xs, ys)
    x, y = np.asarray(x, float), np.asarray(y, float)
    return (float(x.min()), float(y.min()), float(x.max()), float(y.max()))


# -- writing -----------------------------------------------------------------------------------


#: Rows x columns of output cells computed and written at a time (whole 256 x 256 tiles):
#: memory is one such block, not the output.
_BLOCK_ROWS = 256
_BLOCK_COLS = 4096


def _file_layout(
    nb: int, dtype: Any, *, alpha: bool, nodata: float | None
) -> tuple[np.dtype[Any], int, float | None, list[str] | None]:
    """(file dtype, file band count, file nodata, colour interpretation) of an orthophoto
    of ``nb`` photo bands in ``dtype``."""
    dt = np.dtype(dtype)
    if dt.kind == "b":
        dt = np.dtype(np.uint8)
    if alpha:
        ci = ["red", "green", "blue", "alpha"] if nb == 3 else ["gray", "alpha"]
        return dt, nb + 1, None, ci if nb in (1, 3) else None
    return dt, nb, nodata, ["red", "green", "blue"] if nb == 3 else None


def _file_block(
    data: NDArray[np.float32],
    valid: NDArray[np.bool_],
    dt: np.dtype[Any],
    *,
    alpha: bool,
    nodata: float | None,
) -> NDArray[Any]:
    """A block of photo values (bands, h, w) and its validity as the file stores them:
    rounded and clipped to ``dt``, nodata (nudging seen cells off it) or an alpha band."""
    if dt.kind in "iu":
        info = np.iinfo(dt)
        arr = np.clip(np.rint(data), info.min, info.max).astype(dt)
    else:
        arr = data.astype(dt)
    if alpha:
        top = np.iinfo(dt).max if dt.kind in "iu" else 1.0
        a = np.where(valid, top, 0).astype(dt)[None]
        arr = np.where(valid[None], arr, 0).astype(dt)
        return np.concatenate([arr, a], axis=0)
    if nodata is not None:
        fill = np.asarray(nodata).astype(dt)
        if dt.kind in "iu":
            info = np.iinfo(dt)
            nudge = fill + 1 if int(fill) < info.max else fill - 1
            hit = valid[None] & (arr == fill)
            arr = np.where(hit, nudge.astype(dt), arr)
        arr = np.where(valid[None], arr, fill).astype(dt)
    return arr


def _blocks(h: int, w: int) -> Iterator[tuple[int, int, int, int]]:
    """(r0, r1, c0, c1) of the blocks of an h x w grid, row by row (whole tiles)."""
    for r0 in range(0, h, _BLOCK_ROWS):
        for c0 in range(0, w, _BLOCK_COLS):
            yield r0, min(h, r0 + _BLOCK_ROWS), c0, min(w, c0 + _BLOCK_COLS)


def write_orthophoto(
    path: str | Path,
    ortho: OrthoImage,
    *,
    nodata: float | None = 0,
    alpha: bool = False,
    compress: str = "deflate",
) -> Path:
    """Write an :class:`OrthoImage` as a GeoTIFF (atomically; tiled 256 x 256 when both sides
    are at least 256), block by block: beyond ``ortho`` itself, memory is one block.

    Parameters
    ----------
    path : output file
    ortho : OrthoImage
    nodata : float, optional
        Value written in nodata cells and tagged as the file's nodata (default 0). Seen cells
        whose value equals it are nudged by one unit (integer photos) so that they do not read
        back as nodata. Ignored with ``alpha``.
    alpha : bool
        Write an alpha band (255 / 65535 seen, 0 nodata) instead of a nodata value; for 3-band
        photos the file is tagged RGBA.
    compress : "deflate" (default), "lzw", "none", ...

    Returns
    -------
    Path
    """
    if not isinstance(ortho, OrthoImage):  # an array: "'ndarray' has no attribute 'transform'"
        raise InputError(
            f"write_orthophoto: ortho must be a georeg.OrthoImage (what georeg.orthorectify "
            f"returns, with its grid and CRS), got a {type(ortho).__name__}"
        )
    nb = int(ortho.data.shape[0])
    dt, count, nd, ci = _file_layout(nb, ortho.dtype, alpha=alpha, nodata=nodata)
    h, w = ortho.shape
    if h < 1 or w < 1:
        raise InputError(f"write_orthophoto: the grid is empty ({w} x {h} cells)")
    profile = geotiff_profile(
        w, h, count, dt, ortho.transform, ortho.crs, nodata=nd, compress=compress
    )
    with geotiff_writer(path, profile, colorinterp=ci) as dst:
        for r0, r1, c0, c1 in _blocks(h, w):
            block = _file_block(
                ortho.data[:, r0:r1, c0:c1], ortho.valid[r0:r1, c0:c1], dt, alpha=alpha, nodata=nd
            )
            dst.write(block, window=Window(c0, r0, c1 - c0, r1 - r0))
    return Path(path)


def orthorectify_to_file(
    path: str | Path,
    photo: ArrayLike,
    camera: Camera,
    pose: Pose,
    dem: Raster,
    options: OrthoFileOptions | None = None,
    *,
    grid: OrthoGrid | None = None,
    **shortcuts: Any,
) -> tuple[OrthoGrid, float]:
    """Orthorectify a photo straight into a GeoTIFF, one block of cells at a time.

    The file holds what ``write_orthophoto(path, orthorectify(...))`` writes, but no
    output-sized array is ever allocated: memory is the photo, the DEM and one block of
    256 x 4096 cells, whatever the output's size. Check :meth:`OrthoGrid.nbytes` of
    :func:`ortho_grid` first to refuse an output too large for the disk.

    Parameters
    ----------
    path : output file
    photo, camera, pose, dem
        As in :func:`orthorectify`.
    options : OrthoFileOptions, optional
        The settings of :func:`orthorectify` (``resolution``, ``bounds``, ``crs``,
        ``occlusion``, ``occlusion_tol_m``) and of :func:`write_orthophoto` (``nodata``,
        ``alpha``, ``compress``); default ``OrthoFileOptions()``.
    grid : OrthoGrid, optional
        The output grid, when already computed by :func:`ortho_grid` (then ``resolution``,
        ``bounds`` and ``crs`` are not used).
    **shortcuts
        Fields of :class:`OrthoFileOptions` by keyword, applied over ``options``.

    Returns
    -------
    (OrthoGrid, float)
        The grid written and the fraction of its cells the photo sees.
    """
    opt = merge_options(OrthoFileOptions, options, shortcuts, "orthorectify_to_file")
    alpha = opt.alpha
    _check_arguments(camera, pose, dem)
    img, camera = _check_photo(photo, camera)
    if grid is None:
        grid = _options_grid(camera, pose, dem, opt)
    rect = _Rectifier(img, camera, pose, dem, grid, opt.occlusion, opt.occlusion_tol_m)
    dt, count, nd, ci = _file_layout(rect.nb, img.dtype, alpha=alpha, nodata=opt.nodata)
    h, w = grid.shape
    profile = geotiff_profile(
        w, h, count, dt, grid.transform, grid.crs, nodata=nd, compress=opt.compress
    )
    seen = 0
    with geotiff_writer(path, profile, colorinterp=ci) as dst:
        for r0, r1, c0, c1 in _blocks(h, w):
            data, valid = rect.cells(r0, r1, c0, c1)
            seen += int(valid.sum())
            block = _file_block(data, valid, dt, alpha=alpha, nodata=nd)
            dst.write(block, window=Window(c0, r0, c1 - c0, r1 - r0))
    return grid, seen / float(w * h)


def dem_decimation(
    dem: Path,
    frame: CRS,
    bounds: tuple[float, float, float, float],
    pose: Pose,
    camera: Camera,
    resolution_m: float | None,
    dem_nodata: float | None,
    z_scale: float = 1.0,
) -> int:
    """Whole factor by which to decimate a DEM much finer than the orthophoto needs: its
    cells may grow up to the finer of the photo's finest GSD (the camera over the highest
    ground of ``bounds``, from a coarse read) and the output cell ``resolution_m`` (as in
    the solve's scene, :func:`georeg.geo.scene.open_scene`), so that a 10 cm DSM under a
    metre of GSD is not read whole at 10 cm. 1 when the DEM is not that fine. ``z_scale``:
    metres per DEM height unit."""
    from .geo.crs import parse_crs
    from .geo.raster import _open, read_dem
    from .geo.scene import _pixel_metres, _window

    span = max(bounds[2] - bounds[0], bounds[3] - bounds[1])
    res = max(span / 400.0, 1e-6)  # about 400 cells a side, as the solve's lowest ground
    coarse = read_dem(dem, dst_crs=frame, bounds=bounds, nodata=dem_nodata, resolution=res)
    if not coarse.valid.any():
        return 1
    top = float(np.max(coarse.data[coarse.valid])) * z_scale
    nearest = max(float(pose.center[2]) - top, 0.1 * abs(float(pose.center[2])), 1.0)
    need = nearest / camera.f
    if resolution_m is not None:
        need = min(need, resolution_m)
    with _open(dem) as ds:
        win = _window(ds, bounds, frame, pad_px=0)
        col, row = win.col_off + 0.5 * win.width, win.row_off + 0.5 * win.height
        cell = _pixel_metres(ds.transform, parse_crs(ds.crs.to_wkt()), frame, col, row)
    return max(1, int(math.floor(need / cell + 1e-9)))


# -- a photo's pose and DEM from files (georeg ortho, georeg flight --ortho-dir) ---------------


def pose_in_frame(pose: Pose, crs: Any, frame: Any = None) -> tuple[Pose, CRS]:
    """The pose in the frame to orthorectify in, and that frame.

    Orthorectification projects map coordinates and heights through the camera as one
    Cartesian frame, so it runs in a frame that is metric, conformal and true to scale at
    the photo (``docs/conventions.md``, frames): ``frame`` when given (a RESULT.json's
    ``working_crs``), else :func:`georeg.geo.crs.working_crs` at the camera (``crs`` itself
    when it is such a frame, else the UTM zone: a Web Mercator pose would be 1/cos(latitude)
    too large, a geographic one is not metric at all). The centre is transformed by pyproj,
    the attitude turned by the meridian convergences (:func:`georeg.geo.crs.transfer_pose`);
    a height in the unit of a compound CRS's vertical axis (feet) is converted to metres.

    Parameters
    ----------
    pose : Pose
        In ``crs`` (heading relative to its grid north).
    crs : CRS-like
        The pose's CRS (projected or geographic).
    frame : CRS-like, optional
        The frame to work in.

    Returns
    -------
    (Pose, pyproj.CRS)
        The pose in the frame and the frame (horizontal).

    Raises
    ------
    InputError
        A CRS that cannot be placed on the Earth.
    """
    given = require_earth_crs(crs, "the pose's CRS")
    src = horizontal_crs(given)
    c = np.asarray(pose.center, dtype=float)
    z_m = vertical_unit(given)[1]  # a compound CRS's heights in feet: metres here
    if z_m != 1.0:
        c = np.array([c[0], c[1], c[2] * z_m])
        pose = Pose(pose.R, c)
    if frame is None:
        dst = horizontal_crs(working_crs(src, float(c[0]), float(c[1])))
    else:
        dst = horizontal_crs(require_earth_crs(frame, "the pose's working CRS"))
    if dst.equals(src):
        return pose, src
    center, hpr = transfer_pose(c, pose.heading_pitch_roll(), src, dst)
    return Pose.from_heading_pitch_roll(center, *hpr), dst


def read_photo_dem(
    dem: str | Path,
    camera: Camera,
    pose: Pose,
    frame: Any,
    *,
    resolution_m: float | None = None,
    dem_nodata: float | None = None,
) -> Raster:
    """The DEM under a photo, as :func:`orthorectify` takes it: heights in metres, in
    ``frame`` (on the file's own grid when its horizontal CRS is the frame's), checked.

    Reads the window that a pose known to about a metre and 0.5 degrees sees (the solve's
    :func:`georeg.geo.cover.footprint_bounds`), decimated when the DEM is much finer than
    the output needs (:func:`dem_decimation`). Heights are converted from the unit the file
    states (band unit tag or compound CRS, :func:`georeg.geo.scene.dem_height_unit`, as
    ``georeg solve`` reads them).

    Parameters
    ----------
    dem : path of the DEM
    camera : Camera
        With its size.
    pose : Pose
        In ``frame`` (:func:`pose_in_frame`).
    frame : CRS-like
        Metric, conformal and true to scale at the photo.
    resolution_m : float, optional
        The output cell (metres), when given.
    dem_nodata : float, optional
        Extra DEM nodata value.

    Returns
    -------
    Raster

    Raises
    ------
    InputError
        A DEM that holds an image (``--ortho`` and ``--dem`` swapped?), a camera at or below
        the terrain, or unreadable, conflicting or missing heights.
    """
    from .approx import ApproxPose
    from .geo.cover import footprint_bounds
    from .geo.raster import raster_crs, read_dem
    from .geo.scene import (
        check_camera_height,
        check_dem_raster,
        dem_height_unit,
        dem_in_metres,
        warn_unknown_dem_unit,
    )

    wcrs = parse_crs(frame)
    unit = dem_height_unit(dem)
    warn_unknown_dem_unit(dem, unit)
    h, p, r = pose.heading_pitch_roll()
    x, y, z = (float(v) for v in pose.center)
    near = ApproxPose(wcrs, x, y, z, h, p, r, 1.0, 1.0, 0.5)
    bounds = footprint_bounds(pose, camera, near, dem, wcrs, dem_nodata, unit.metres, "the pose")
    # No resampling when the frame is the DEM's CRS (or its horizontal part).
    same = horizontal_crs(wcrs).equals(horizontal_crs(raster_crs(dem)))
    k = dem_decimation(Path(dem), wcrs, bounds, pose, camera, resolution_m, dem_nodata,
                       unit.metres)  # fmt: skip
    raw = read_dem(
        dem, dst_crs=None if same else wcrs, bounds=bounds, nodata=dem_nodata, decimate=k
    )
    check_dem_raster(dem, raw)
    out = dem_in_metres(raw, unit)
    check_camera_height(pose.center, out, str(dem), "the pose's z")
    return out
