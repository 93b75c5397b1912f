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

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose
from ..errors import InputError
from ..geo.raster import Raster

__all__ = [
    "LocalPlane",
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


def warp_template(
    xyz: ArrayLike,
    pose: Pose,
    camera: Camera,
    ortho: Raster,
    dem: Raster,
    *,
    size: int | tuple[int, int] = 64,
    center_uv: ArrayLike | None = None,
    plane: LocalPlane | None = None,
    antialias: bool = True,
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
    size : int or (th, tw)
        Template size in photo pixels.
    center_uv : (2,) array, optional
        Photo pixel the template is centred on; default the landmark's projection. The
        template centre ``((tw - 1) / 2, (th - 1) / 2)`` lands exactly on this pixel.
    plane : LocalPlane, optional
        Reuse a fitted plane; by default fitted to the DEM over the template footprint.
    antialias : bool
        Gaussian prefilter of the ortho when it is finer than the photo (avoids aliasing).

    Returns
    -------
    WarpedTemplate
    """
    th, tw = (size, size) if isinstance(size, int | np.integer) else (int(size[0]), int(size[1]))
    if th < 3 or tw < 3:
        raise InputError(f"template size must be >= 3 pixels, got {size!r}")
    X = np.asarray(xyz, dtype=float).reshape(3)
    if center_uv is None:
        Xp = X.copy()
        if not np.isfinite(Xp[2]):
            zz, ok = dem.sample(Xp[0], Xp[1])
            Xp[2] = float(zz) if bool(ok) else 0.0
        c_uv = pose.project(Xp[None], camera)[0]
    else:
        c_uv = np.asarray(center_uv, dtype=float).reshape(2)
    origin = c_uv - np.array([(tw - 1) / 2.0, (th - 1) / 2.0])
    empty = WarpedTemplate(
        np.zeros((th, tw), np.float32),
        np.zeros((th, tw), bool),
        origin,
        np.full((3, 3), np.nan),
        np.nan,
        plane if plane is not None else LocalPlane(X[0], X[1], X[2], 0, 0, 0, False),
    )
    if not np.all(np.isfinite(c_uv)):
        return empty
    if plane is None:
        depth = float(pose.to_camera(np.where(np.isfinite(X), X, 0.0)[None])[0, 2])
        gsd = abs(depth) / camera.f if depth > 0 else max(dem.resolution)
        z_fix = float(X[2]) if np.isfinite(X[2]) else None
        plane = fit_local_plane(dem, X[0], X[1], 0.5 * max(th, tw) * gsd, z=z_fix)
    if not plane.ok or not np.isfinite(plane.z0):
        return WarpedTemplate(empty.template, empty.mask, origin, empty.H, np.nan, plane)

    H = plane_homography(pose, camera, ortho, plane)
    distorted = not camera.dist.is_zero
    if distorted:
        # Per-pixel ideal coordinates of the template grid (distortion is not projective).
        cc, rr = np.meshgrid(np.arange(tw, dtype=float), np.arange(th, dtype=float))
        uv = np.column_stack([cc.ravel() + origin[0], rr.ravel() + origin[1]])
        uv_ideal = camera.undistort_points(uv)
        front = _in_front(pose, camera, plane, uv_ideal)
        if not front.any():
            return WarpedTemplate(empty.template, empty.mask, origin, H, np.nan, plane)
        colrow = _apply_h(H, uv_ideal)
        colrow[~front] = -1e6
        corners_cr = colrow[front]
    else:
        corners = origin + np.array([[0, 0], [tw - 1, 0], [0, th - 1], [tw - 1, th - 1]], float)
        front4 = _in_front(pose, camera, plane, corners)
        if not front4.all():
            # Part of the template is above the plane's horizon: fall back to the per-pixel path.
            cc, rr = np.meshgrid(np.arange(tw, dtype=float), np.arange(th, dtype=float))
            uv_ideal = np.column_stack([cc.ravel() + origin[0], rr.ravel() + origin[1]])
            front = _in_front(pose, camera, plane, uv_ideal)
            if not front.any():
                return WarpedTemplate(empty.template, empty.mask, origin, H, np.nan, plane)
            colrow = _apply_h(H, uv_ideal)
            colrow[~front] = -1e6
            corners_cr = colrow[front]
            distorted = True  # use the remap path
        else:
            corners_cr = _apply_h(H, corners)

    # Local scale: Jacobian of photo -> ortho at the template centre.
    c_ideal = camera.undistort_points(c_uv[None])[0] if distorted else c_uv
    cen = _apply_h(H, c_ideal[None])[0]
    eps = 0.5
    du = _apply_h(H, (c_ideal + [eps, 0.0])[None])[0] - cen
    dv = _apply_h(H, (c_ideal + [0.0, eps])[None])[0] - cen
    # Geometric mean of the singular values = sqrt |det J|.
    scale = float(np.sqrt(abs(du[0] * dv[1] - du[1] * dv[0]))) / eps
    sigma = 0.5 * np.sqrt(max(scale**2 - 1.0, 0.0)) if antialias else 0.0

    # Crop the ortho to the footprint (+ filter margin) so the blur and warp stay cheap.
    oh, ow = ortho.shape
    pad = int(np.ceil(3 * sigma)) + 2
    c0 = int(np.floor(corners_cr[:, 0].min())) - pad
    c1 = int(np.ceil(corners_cr[:, 0].max())) + pad + 1
    r0 = int(np.floor(corners_cr[:, 1].min())) - pad
    r1 = int(np.ceil(corners_cr[:, 1].max())) + pad + 1
    c0c, c1c, r0c, r1c = max(c0, 0), min(c1, ow), max(r0, 0), min(r1, oh)
    if c1c - c0c < 2 or r1c - r0c < 2:
        return WarpedTemplate(empty.template, empty.mask, origin, H, scale, plane)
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
    all_valid = inside and bool(vcrop.all())
    vf = vcrop.astype(np.float32)

    shift = np.array([[1.0, 0.0, -c0c], [0.0, 1.0, -r0c], [0.0, 0.0, 1.0]])
    if distorted:
        mx = (colrow[:, 0] - c0c).reshape(th, tw).astype(np.float32)
        my = (colrow[:, 1] - r0c).reshape(th, tw).astype(np.float32)
        tpl = cv2.remap(crop, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        val = cv2.remap(vf, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    else:
        # Template pixel (c, r) -> photo (origin + (c, r)) -> ortho crop.
        T = np.array([[1.0, 0.0, origin[0]], [0.0, 1.0, origin[1]], [0.0, 0.0, 1.0]])
        M = shift @ H @ T
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        tpl = cv2.warpPerspective(crop, M, (tw, th), flags=flags, borderMode=cv2.BORDER_CONSTANT)
        if all_valid:
            return WarpedTemplate(
                np.asarray(tpl, np.float32), np.ones((th, tw), bool), origin, H, scale, plane
            )
        val = cv2.warpPerspective(vf, M, (tw, th), flags=flags, borderMode=cv2.BORDER_CONSTANT)
    mask = val > 0.999
    tpl32 = np.where(mask, tpl, np.float32(0.0)).astype(np.float32, copy=False)
    return WarpedTemplate(tpl32, mask, origin, H, scale, plane)
