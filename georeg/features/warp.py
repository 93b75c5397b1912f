"""Render an orthophoto chip as the photo would see it (local projective warping).

For a landmark the terrain around it is approximated by a plane fitted to the DEM; through an
(approximate) pose the plane maps to the image by a homography, so every template pixel can be
back-projected onto the terrain and the ortho sampled there. The template then has the photo's
scale, rotation and perspective foreshortening, which makes plain normalized cross-correlation
work for oblique photos, any heading and ortho/photo resolution differences.

Pixel conventions: photo pixels and ortho (col, row) pixels both have (0, 0) at the centre of
the top-left pixel, which is also OpenCV's convention for ``warpPerspective`` / ``remap``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._options import merge_options
from ..camera import Camera, Pose
from ..errors import InputError
from ..geo.raster import Raster

__all__ = [
    "LocalPlane",
    "WarpOptions",
    "WarpedTemplate",
    "fit_local_plane",
    "fit_local_planes",
    "plane_homography",
    "warp_template",
]


@dataclass(frozen=True)
class LocalPlane:
    """Terrain plane ``z = z0 + gx (x - x0) + gy (y - y0)`` around a landmark (map metres).

    ``rms`` is the RMS residual (metres) of the DEM samples about the plane: a measure of the
    relief the plane ignores; ``ok`` is False when the DEM had too few valid samples.
    """

    x0: float
    y0: float
    z0: float
    gx: float
    gy: float
    rms: float
    ok: bool


@dataclass(frozen=True)
class WarpedTemplate:
    """A template rendered for one landmark.

    Attributes
    ----------
    template : (th, tw) float32
        Ortho grey levels as seen by the photo; 0 where ``mask`` is False.
    mask : (th, tw) bool
        True where the template pixel maps onto valid ortho and in front of the camera.
    origin : (2,) float
        Photo pixel (u, v) of template pixel (0, 0); template pixel (r, c) is photo pixel
        ``origin + (c, r)``.
    H : (3, 3) float
        Homography from *ideal* (undistorted) photo pixels to ortho (col, row) pixels through
        the local plane; exact for distortion-free cameras.
    scale : float
        Ortho pixels per photo pixel at the template centre (geometric mean of the two
        singular values of the local Jacobian); > 1 means the ortho is finer than the photo.
    plane : LocalPlane
    """

    template: NDArray[np.float32]
    mask: NDArray[np.bool_]
    origin: NDArray[np.float64]
    H: NDArray[np.float64]
    scale: float
    plane: LocalPlane


def fit_local_plane(
    dem: Raster, x: float, y: float, radius_m: float, *, n: int = 3, z: float | None = None
) -> LocalPlane:
    """Least-squares plane through an ``n`` x ``n`` grid of DEM samples around (x, y).

    Parameters
    ----------
    dem : Raster
        Heights in metres.
    x, y : float
        Centre (map metres).
    radius_m : float
        Half-size of the sampled square (metres); at least one DEM cell is used.
    n : int
        Samples per side.
    z : float, optional
        Height the plane is forced through at (x, y) (the landmark's own height); by default
        the fitted intercept.
    """
    r = max(float(radius_m), max(dem.resolution))
    g = np.linspace(-r, r, n)
    dx, dy = np.meshgrid(g, g)
    vals, ok = dem.sample(x + dx, y + dy)
    if ok.all():
        # Full symmetric grid: the least-squares plane separates (cheap closed form).
        sxx = float((dx * dx).sum())
        gxv = float((dx * vals).sum()) / sxx
        gyv = float((dy * vals).sum()) / sxx
        zm = float(vals.mean())
        res = vals - (zm + gxv * dx + gyv * dy)
        z0 = zm if z is None else float(z)
        return LocalPlane(x, y, z0, gxv, gyv, float(np.sqrt(np.mean(res**2))), True)
    if ok.sum() < 3 or not np.ptp(dx[ok]) > 0 or not np.ptp(dy[ok]) > 0:
        zz = float(z) if z is not None else float(np.nanmean(vals)) if ok.any() else np.nan
        return LocalPlane(x, y, zz, 0.0, 0.0, 0.0, bool(ok.any() or z is not None))
    A = np.column_stack([np.ones(ok.sum()), dx[ok], dy[ok]])
    coef, *_ = np.linalg.lstsq(A, vals[ok], rcond=None)
    res = vals[ok] - A @ coef
    z0 = float(coef[0]) if z is None else float(z)
    return LocalPlane(
        x, y, z0, float(coef[1]), float(coef[2]), float(np.sqrt(np.mean(res**2))), True
    )


def fit_local_planes(
    dem: Raster,
    xyz: NDArray[np.float64],
    radius_m: NDArray[np.float64] | float,
) -> list[LocalPlane]:
    """:func:`fit_local_plane` (3 x 3 samples) for many points at once (one DEM lookup).

    Parameters
    ----------
    dem : Raster
    xyz : (n, 3) array
        Centres (map metres); a finite z is the height the plane is forced through.
    radius_m : float or (n,) array
        Half-size of each sampled square (metres).

    Returns
    -------
    list of LocalPlane, one per point.
    """
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    n = len(xyz)
    r = np.maximum(np.broadcast_to(np.asarray(radius_m, float), (n,)), max(dem.resolution))
    g = np.array([-1.0, 0.0, 1.0])
    dx1, dy1 = (a.ravel() for a in np.meshgrid(g, g))
    dx = r[:, None] * dx1
    dy = r[:, None] * dy1
    vals, ok = dem.sample(xyz[:, :1] + dx, xyz[:, 1:2] + dy)
    full = np.asarray(ok.all(axis=1), dtype=bool)
    v = np.where(ok, vals, 0.0)
    sxx = (dx * dx).sum(axis=1)
    gx = (dx * v).sum(axis=1) / sxx
    gy = (dy * v).sum(axis=1) / sxx
    zm = v.mean(axis=1)
    rms = np.sqrt(np.mean((v - (zm[:, None] + gx[:, None] * dx + gy[:, None] * dy)) ** 2, axis=1))
    out = []
    for i in range(n):
        zi = float(xyz[i, 2]) if np.isfinite(xyz[i, 2]) else None
        if full[i]:
            z0 = float(zm[i]) if zi is None else zi
            out.append(LocalPlane(xyz[i, 0], xyz[i, 1], z0, gx[i], gy[i], rms[i], True))
        else:  # partial DEM coverage: the general fit copes with the missing samples
            out.append(fit_local_plane(dem, xyz[i, 0], xyz[i, 1], float(r[i]), z=zi))
    return out


def _ortho_from_local(ortho: Raster, x0: float, y0: float) -> NDArray[np.float64]:
    """(3, 3) map: local map coords (x - x0, y - y0, 1) -> ortho (col, row, 1), pixel centres."""
    inv = ~ortho.transform
    return np.array(
        [
            [inv.a, inv.b, inv.a * x0 + inv.b * y0 + inv.c - 0.5],
            [inv.d, inv.e, inv.d * x0 + inv.e * y0 + inv.f - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


def _ground_to_photo(pose: Pose, camera: Camera, plane: LocalPlane) -> NDArray[np.float64]:
    """(3, 3) homography: local plane coords (x - x0, y - y0, 1) -> ideal photo pixels."""
    # Work relative to the landmark so the matrices stay well conditioned with UTM-sized numbers.
    c_local = pose.center - np.array([plane.x0, plane.y0, 0.0])
    # X = (xl, yl, z0 + gx xl + gy yl) in the shifted frame.
    N = np.array(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [plane.gx, plane.gy, plane.z0], [0.0, 0.0, 1.0]]
    )
    P = camera.K @ np.hstack([pose.R, (-pose.R @ c_local)[:, None]])
    return P @ N


def plane_homography(
    pose: Pose, camera: Camera, ortho: Raster, plane: LocalPlane
) -> NDArray[np.float64]:
    """Homography (3, 3) from ideal photo pixels (u, v, 1) to ortho (col, row, 1) via ``plane``."""
    G = _ground_to_photo(pose, camera, plane)
    H = _ortho_from_local(ortho, plane.x0, plane.y0) @ np.linalg.inv(G)
    return H / H[2, 2] if abs(H[2, 2]) > 1e-300 else H


def _apply_h(H: NDArray[np.float64], uv: NDArray[np.float64]) -> NDArray[np.float64]:
    p = uv @ H[:, :2].T + H[:, 2]
    return p[:, :2] / p[:, 2:3]


def _in_front(
    pose: Pose, camera: Camera, plane: LocalPlane, uv_ideal: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """True where the ray through ideal pixels (n, 2) meets the plane in front of the camera."""
    xy = (uv_ideal - np.asarray(camera.pp)) / np.array([camera.fx, camera.fy])
    d = np.column_stack([xy, np.ones(len(xy))]) @ pose.R  # map-frame ray directions
    cx, cy, cz = pose.center
    # Plane height under the camera minus camera height; ray param lam with lam > 0 in front.
    h = plane.z0 + plane.gx * (cx - plane.x0) + plane.gy * (cy - plane.y0) - cz
    denom = d[:, 2] - plane.gx * d[:, 0] - plane.gy * d[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = h / denom
    return np.isfinite(lam) & (lam > 0)


@dataclass(frozen=True)
class WarpOptions:
    """Settings of :func:`warp_template`.

    Attributes
    ----------
    size : int or (th, tw)
        Template size in photo pixels.
    center_uv : (2,) array, optional
        Photo pixel (u, v) the template is centred on; default the landmark's projection. The
        template centre ``((tw - 1) / 2, (th - 1) / 2)`` lands exactly on this pixel.
    plane : LocalPlane, optional
        A fitted terrain plane to reuse; default fitted to the DEM over the template footprint.
    antialias : bool
        Gaussian prefilter of the ortho when it is finer than the photo (avoids aliasing).
    """

    size: int | tuple[int, int] = 64
    center_uv: ArrayLike | None = None
    plane: LocalPlane | None = None
    antialias: bool = True


@dataclass(frozen=True)
class _Footprint:
    """Where the template's pixels fall on the ortho, (col, row) pixel centres."""

    corners_cr: NDArray[np.float64]  # points spanning the footprint (the 4 corners or all)
    colrow: NDArray[np.float64] | None  # every template pixel's position (remap), else None
    # (the projective path: the 4 corners map the whole template)


@dataclass(frozen=True)
class _Crop:
    """The ortho cropped to a footprint, with its validity."""

    data: NDArray[np.float32]  # grey, nodata filled, blurred when antialiased
    valid: NDArray[np.float32]  # 1 where valid, else 0
    c0: int  # ortho (col, row) of crop pixel (0, 0)
    r0: int
    all_valid: bool  # the footprint lies wholly on valid ortho


def _blank(
    shape: tuple[int, int],
    origin: NDArray[np.float64],
    H: NDArray[np.float64],
    scale: float,
    plane: LocalPlane,
) -> WarpedTemplate:
    """A template with no valid pixel (nothing of the ortho seen there)."""
    return WarpedTemplate(
        np.zeros(shape, np.float32), np.zeros(shape, bool), origin, H, scale, plane
    )


def _template_shape(size: int | tuple[int, int]) -> tuple[int, int]:
    """(th, tw) of a template size, checked."""
    th, tw = (size, size) if isinstance(size, int | np.integer) else (int(size[0]), int(size[1]))
    if th < 3 or tw < 3:
        raise InputError(f"template size must be >= 3 pixels, got {size!r}")
    return int(th), int(tw)


def _centre_pixel(
    X: NDArray[np.float64], pose: Pose, camera: Camera, dem: Raster, center_uv: ArrayLike | None
) -> NDArray[np.float64]:
    """The photo pixel of the template centre: given, else the landmark's projection (its
    height from the DEM when unknown)."""
    if center_uv is not None:
        return np.asarray(center_uv, dtype=float).reshape(2)
    Xp = X.copy()
    if not np.isfinite(Xp[2]):
        zz, ok = dem.sample(Xp[0], Xp[1])
        Xp[2] = float(zz) if bool(ok) else 0.0
    return pose.project(Xp[None], camera)[0]


def _footprint_plane(
    X: NDArray[np.float64], pose: Pose, camera: Camera, dem: Raster, side: int
) -> LocalPlane:
    """The terrain plane fitted over a template of ``side`` photo pixels around ``X``."""
    depth = float(pose.to_camera(np.where(np.isfinite(X), X, 0.0)[None])[0, 2])
    gsd = abs(depth) / camera.f if depth > 0 else max(dem.resolution)
    z_fix = float(X[2]) if np.isfinite(X[2]) else None
    return fit_local_plane(dem, X[0], X[1], 0.5 * side * gsd, z=z_fix)


def _per_pixel_footprint(
    pose: Pose,
    camera: Camera,
    plane: LocalPlane,
    H: NDArray[np.float64],
    uv_ideal: NDArray[np.float64],
) -> _Footprint | None:
    """The footprint of every template pixel (ideal pixels ``uv_ideal``); pixels whose ray
    misses the plane are sent far off the ortho. None when no pixel sees the plane."""
    front = _in_front(pose, camera, plane, uv_ideal)
    if not front.any():
        return None
    colrow = _apply_h(H, uv_ideal)
    colrow[~front] = -1e6
    return _Footprint(colrow[front], colrow)


def _template_footprint(
    pose: Pose,
    camera: Camera,
    plane: LocalPlane,
    H: NDArray[np.float64],
    origin: NDArray[np.float64],
    shape: tuple[int, int],
) -> _Footprint | None:
    """The template's footprint on the ortho: its 4 corners through ``H`` when the template is
    projective (no distortion, all in front of the camera), else per pixel."""
    th, tw = shape
    if camera.dist.is_zero:
        corners = origin + np.array([[0, 0], [tw - 1, 0], [0, th - 1], [tw - 1, th - 1]], float)
        if _in_front(pose, camera, plane, corners).all():
            return _Footprint(_apply_h(H, corners), None)
    # Distortion is not projective, and part of a template above the plane's horizon has no
    # footprint: per-pixel ideal coordinates of the template grid.
    cc, rr = np.meshgrid(np.arange(tw, dtype=float), np.arange(th, dtype=float))
    uv = np.column_stack([cc.ravel() + origin[0], rr.ravel() + origin[1]])
    uv_ideal = camera.undistort_points(uv) if not camera.dist.is_zero else uv
    return _per_pixel_footprint(pose, camera, plane, H, uv_ideal)


def _local_scale(
    H: NDArray[np.float64], camera: Camera, c_uv: NDArray[np.float64], per_pixel: bool
) -> float:
    """Ortho pixels per photo pixel at the template centre: sqrt |det J| of photo -> ortho,
    the geometric mean of the Jacobian's singular values."""
    c_ideal = camera.undistort_points(c_uv[None])[0] if per_pixel else c_uv
    cen = _apply_h(H, c_ideal[None])[0]
    eps = 0.5
    du = _apply_h(H, (c_ideal + [eps, 0.0])[None])[0] - cen
    dv = _apply_h(H, (c_ideal + [0.0, eps])[None])[0] - cen
    return float(np.sqrt(abs(du[0] * dv[1] - du[1] * dv[0]))) / eps


def _ortho_crop(ortho: Raster, corners_cr: NDArray[np.float64], sigma: float) -> _Crop | None:
    """The ortho over the footprint plus the filter margin (so the blur and warp stay cheap),
    blurred by ``sigma``; None when the footprint is (nearly) off the ortho."""
    oh, ow = ortho.shape
    pad = int(np.ceil(3 * sigma)) + 2
    c0 = int(np.floor(corners_cr[:, 0].min())) - pad
    c1 = int(np.ceil(corners_cr[:, 0].max())) + pad + 1
    r0 = int(np.floor(corners_cr[:, 1].min())) - pad
    r1 = int(np.ceil(corners_cr[:, 1].max())) + pad + 1
    c0c, c1c, r0c, r1c = max(c0, 0), min(c1, ow), max(r0, 0), min(r1, oh)
    if c1c - c0c < 2 or r1c - r0c < 2:
        return None
    crop = np.ascontiguousarray(ortho.data[r0c:r1c, c0c:c1c], dtype=np.float32)
    vcrop = ortho.valid[r0c:r1c, c0c:c1c]
    if not vcrop.all():
        crop = np.where(vcrop, crop, np.float32(crop[vcrop].mean() if vcrop.any() else 0.0))
    if sigma > 0.3:
        crop = np.asarray(
            cv2.GaussianBlur(crop, (0, 0), sigma, borderType=cv2.BORDER_REFLECT), np.float32
        )
    # Validity needs its own warp only when nodata or the ortho edge is near the footprint.
    inside = bool(
        corners_cr[:, 0].min() >= 0
        and corners_cr[:, 1].min() >= 0
        and corners_cr[:, 0].max() <= ow - 1
        and corners_cr[:, 1].max() <= oh - 1
    )
    return _Crop(crop, vcrop.astype(np.float32), c0c, r0c, inside and bool(vcrop.all()))


def _resample(
    crop: _Crop,
    fp: _Footprint,
    H: NDArray[np.float64],
    origin: NDArray[np.float64],
    shape: tuple[int, int],
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The template and its mask, sampled bilinearly from the crop."""
    th, tw = shape
    if fp.colrow is not None:
        mx = (fp.colrow[:, 0] - crop.c0).reshape(th, tw).astype(np.float32)
        my = (fp.colrow[:, 1] - crop.r0).reshape(th, tw).astype(np.float32)
        tpl = cv2.remap(crop.data, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        val = cv2.remap(crop.valid, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    else:
        # Template pixel (c, r) -> photo (origin + (c, r)) -> ortho crop.
        shift = np.array([[1.0, 0.0, -crop.c0], [0.0, 1.0, -crop.r0], [0.0, 0.0, 1.0]])
        T = np.array([[1.0, 0.0, origin[0]], [0.0, 1.0, origin[1]], [0.0, 0.0, 1.0]])
        M = shift @ H @ T
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        tpl = cv2.warpPerspective(
            crop.data, M, (tw, th), flags=flags, borderMode=cv2.BORDER_CONSTANT
        )
        if crop.all_valid:
            return np.asarray(tpl, np.float32), np.ones((th, tw), bool)
        val = cv2.warpPerspective(
            crop.valid, M, (tw, th), flags=flags, borderMode=cv2.BORDER_CONSTANT
        )
    mask = val > 0.999
    return np.where(mask, tpl, np.float32(0.0)).astype(np.float32, copy=False), mask


def warp_template(
    xyz: ArrayLike,
    pose: Pose,
    camera: Camera,
    ortho: Raster,
    dem: Raster,
    *,
    options: WarpOptions | None = None,
    **shortcuts: Any,
) -> WarpedTemplate:
    """Render the ortho around a landmark as the photo sees it through ``pose``.

    Parameters
    ----------
    xyz : (3,) array
        Landmark map coordinates (metres); z may be NaN (then the DEM plane's height is used).
    pose : Pose
        (Approximate) exterior orientation.
    camera : Camera
    ortho, dem : Raster
        Reference orthophoto (grey) and DEM (metres), same CRS as the landmark and pose.
    options : WarpOptions, optional
        Template size, centre pixel, plane and antialiasing (defaults: ``WarpOptions()``).
    **shortcuts
        Fields of :class:`WarpOptions` as keywords (``size``, ``center_uv``, ``plane``,
        ``antialias``), applied over ``options``.

    Returns
    -------
    WarpedTemplate
    """
    opt = merge_options(WarpOptions, options, shortcuts, "warp_template")
    th, tw = _template_shape(opt.size)
    X = np.asarray(xyz, dtype=float).reshape(3)
    c_uv = _centre_pixel(X, pose, camera, dem, opt.center_uv)
    origin = c_uv - np.array([(tw - 1) / 2.0, (th - 1) / 2.0])
    plane = opt.plane

    nan_h = np.full((3, 3), np.nan)
    if not np.all(np.isfinite(c_uv)):
        return _blank(
            (th, tw),
            origin,
            nan_h,
            np.nan,
            plane if plane is not None else LocalPlane(X[0], X[1], X[2], 0, 0, 0, False),
        )
    if plane is None:
        plane = _footprint_plane(X, pose, camera, dem, max(th, tw))
    if not plane.ok or not np.isfinite(plane.z0):
        return _blank((th, tw), origin, nan_h, np.nan, plane)

    H = plane_homography(pose, camera, ortho, plane)
    fp = _template_footprint(pose, camera, plane, H, origin, (th, tw))
    if fp is None:
        return _blank((th, tw), origin, H, np.nan, plane)
    scale = _local_scale(H, camera, c_uv, fp.colrow is not None)
    sigma = 0.5 * np.sqrt(max(scale**2 - 1.0, 0.0)) if opt.antialias else 0.0
    crop = _ortho_crop(ortho, fp.corners_cr, sigma)
    if crop is None:
        return _blank((th, tw), origin, H, scale, plane)
    tpl, mask = _resample(crop, fp, H, origin, (th, tw))
    return WarpedTemplate(tpl, mask, origin, H, scale, plane)
