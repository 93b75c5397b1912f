"""Synthetic aerial photos from an orthophoto and a DEM, with known truth.

Each photo pixel's ray (through :meth:`Camera.normalized`, so the photo is what a *distorting*
lens records) is cast into the DEM (:func:`georeg.geo.viewing.ray_dem_intersection`) and the
orthophoto is resampled at the hit. Antialiasing: a Gaussian pyramid of the ortho is sampled at
the level matching each pixel's ground footprint (trilinear "mipmapping"), so oblique far-field
pixels average the ground they cover instead of aliasing.

Radiometry, in order: blur (Gaussian, photo pixels), gain and gamma
(``out = 255 * clip(gain * v / 255, 0, 1) ** gamma``), vignetting
(``v * (1 - vignetting * (1 - cos^4 theta))``, theta off the optical axis), additive Gaussian
noise (``noise_std`` DN, seeded), rounding to uint8.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._atomic import atomic_path
from ._jsonfile import read_json
from ._options import merge_options
from .camera import Camera, Pose
from .errors import InputError
from .formats import write_json
from .geo.crs import crs_to_dict, is_metric_projected, parse_crs, working_crs
from .geo.raster import (
    Raster,
    read_dem,
    read_ortho,
    remap_bilinear,
)
from .geo.scene import (
    check_camera_height,
    check_dem_nodata,
    check_dem_raster,
    check_ortho_raster,
    dem_height_unit,
    dem_in_metres,
    open_heights,
    warn_unknown_dem_unit,
)
from .geo.viewing import HeightGrid, ray_dem_distance, ray_dem_intersection

__all__ = [
    "RenderOptions",
    "SynthOptions",
    "render_photo",
    "project_landmarks",
    "photo_ground_points",
    "synthesize",
    "write_image",
    "pose_to_dict",
]

_MAX_LEVEL = 8

#: Working memory of :func:`render_photo` per photo pixel (bytes; measured with noise, blur
#: and vignetting on, 126 grey and 198 in colour, rounded up): rays, ground points, footprint
#: levels, samples and the radiometry's float images.
RENDER_BYTES_PER_PX = {False: 140, True: 210}
#: Default largest render (bytes of working memory) :func:`synthesize` starts.
MAX_RENDER_BYTES = 8e9
#: DEMs of more cells than this are read over the photo's region only, not whole.
_WHOLE_DEM_CELLS = 1 << 26
#: Largest ortho window (pixels) read at the file's resolution; a larger one is read coarser
#: (the pyramid sampling averages the ortho down to the photo's footprints anyway).
_MAX_ORTHO_PX = 1 << 24


def render_bytes(camera: Camera, colour: bool = False) -> int:
    """Working memory (bytes, an estimate) :func:`render_photo` needs for ``camera``'s size,
    known before anything is allocated (:data:`RENDER_BYTES_PER_PX`)."""
    if camera.size is None:
        raise InputError("camera.size is required to render a photo")
    w, h = camera.size
    return int(w) * int(h) * RENDER_BYTES_PER_PX[bool(colour)]


def check_render_size(
    camera: Camera, colour: bool, max_bytes: float, where: str = "camera", option: str = ""
) -> None:
    """Refuse, on one line naming ``where`` (and the limit's ``option``), a photo whose
    render would need more than ``max_bytes`` of working memory.

    Raises
    ------
    InputError
        ``"<where>: a W x H photo (N Mpx) needs about X GB to render, above ..."``.
    """
    need = render_bytes(camera, colour)
    if need <= max_bytes:
        return
    assert camera.size is not None
    w, h = camera.size
    fit = math.sqrt(max_bytes / need)
    limit = f"{option} {max_bytes / 1e9:g} GB" if option else f"the {max_bytes / 1e9:g} GB limit"
    raise InputError(
        f"{where}: a {w} x {h} photo ({w * h / 1e6:.0f} Mpx) needs about {_gb(need)} GB to "
        f"render, above {limit}; use a camera of at most about {int(w * fit)} x {int(h * fit)} "
        f"pixels (size and focal length scaled together)"
        + (f", or raise {option}" if option else "")
    )


def _pixel_grid(camera: Camera) -> tuple[int, int, NDArray[np.float64]]:
    if camera.size is None:
        raise InputError("camera.size is required to render a photo")
    w, h = camera.size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return w, h, np.stack([u.ravel(), v.ravel()], axis=-1)


def photo_ground_points(
    dem: Raster, camera: Camera, pose: Pose, uv: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Ground points (n, 3) seen at photo pixels ``uv`` (n, 2) and whether the ray hit."""
    xy = camera.normalized(np.asarray(uv, dtype=float).reshape(-1, 2))
    rays_cam = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
    rays = rays_cam @ pose.R  # R.T @ b for each row
    return ray_dem_intersection(dem, np.broadcast_to(pose.center, rays.shape), rays)


def _value_range(ortho: Raster) -> tuple[float, float]:
    vals = ortho.data[ortho.valid]
    if vals.size == 0:
        raise InputError("the orthophoto has no valid pixel under the photo")
    hi = float(vals.max())
    if hi <= 255.0 and float(vals.min()) >= 0.0:
        return 0.0, 255.0
    # 16-bit / float orthos: stretch the 0.5..99.5 percentiles to 0..255.
    lo, hi = np.percentile(vals, [0.5, 99.5])
    return float(lo), float(max(hi, lo + 1e-6))


@dataclass(frozen=True)
class RenderOptions:
    """Settings of :func:`render_photo`: radiometry, noise and sampling.

    Attributes
    ----------
    noise_std : float
        Gaussian noise standard deviation in DN (0..255 scale).
    blur_sigma : float
        Gaussian blur sigma in photo pixels.
    gain, gamma : float
        Radiometric response (see module docstring); dimensionless.
    vignetting : float in [0, 1]
        Strength of the cos^4 falloff (1 = full cos^4).
    seed : int, optional
        Noise seed.
    colour : bool
        Render the RGB ``bands`` (output (h, w, 3), R, G, B order).
    value_range : (lo, hi), optional
        Ortho values (the ortho's units) mapped to 0..255 (default 0..255 for 8-bit data,
        else the 0.5/99.5 percentiles).
    antialias : bool
        Footprint-matched Gaussian-pyramid sampling (default on).
    """

    noise_std: float = 0.0
    blur_sigma: float = 0.0
    gain: float = 1.0
    gamma: float = 1.0
    vignetting: float = 0.0
    seed: int | None = None
    colour: bool = False
    value_range: tuple[float, float] | None = None
    antialias: bool = True


def render_photo(
    ortho: Raster,
    dem: Raster | HeightGrid,
    camera: Camera,
    pose: Pose,
    options: RenderOptions | None = None,
    **shortcuts: Any,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Render the photo a camera at ``pose`` would take of the ortho draped on the DEM.

    Parameters
    ----------
    ortho : Raster
        Orthophoto (grey ``data``; ``bands`` (3, h, w) for ``colour=True``), same CRS as ``dem``.
    dem : Raster or HeightGrid
        Heights in metres: a raster in the pose's CRS, or a DEM on its own grid
        (:func:`georeg.geo.scene.open_heights`).
    camera : Camera
        With ``size``; distortion is honoured.
    pose : Pose
        Exterior orientation in the rasters' CRS.
    options : RenderOptions, optional
        Radiometry, noise and sampling (default ``RenderOptions()``).
    **shortcuts
        Fields of :class:`RenderOptions` by keyword (``noise_std``, ``blur_sigma``, ``gain``,
        ``gamma``, ``vignetting``, ``seed``, ``colour``, ``value_range``, ``antialias``),
        applied over ``options``.

    Returns
    -------
    image : (h, w) or (h, w, 3) uint8
    valid : (h, w) bool
        Pixels whose ray hit the DEM and landed on valid ortho data (others are 0).
    """
    opt = merge_options(RenderOptions, options, shortcuts, "render_photo")
    if not (0.0 <= opt.vignetting <= 1.0):
        raise InputError(f"vignetting must be in [0, 1], got {opt.vignetting!r}")
    if opt.gain <= 0 or opt.gamma <= 0 or opt.noise_std < 0 or opt.blur_sigma < 0:
        raise InputError("gain and gamma must be > 0, noise_std and blur_sigma >= 0")
    if opt.colour and ortho.bands is None:
        raise InputError("colour=True needs an orthophoto with RGB bands")
    if camera.size is None:
        raise InputError("camera.size is required to render a photo")
    w, h = camera.size
    P, ok, cos2 = _cast_rays(dem, camera, pose)
    level = np.zeros((h, w), np.float32)
    if opt.antialias:
        level = _footprint_levels(P, pose, ortho, (h, w))
    values = _sample_ortho(ortho, P, ok, level.ravel(), opt.colour)
    valid = ok & np.isfinite(values).all(axis=1)

    lo, hi = opt.value_range if opt.value_range is not None else _value_range(ortho)
    img: Any = (values - lo) * (255.0 / (hi - lo))
    fill = float(np.nanmean(img[valid])) if valid.any() else 0.0
    img = np.where(valid[:, None], img, fill).reshape(h, w, -1).astype(np.float32)
    img = _radiometry(img, cos2, opt)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    vmask = valid.reshape(h, w)
    out[~vmask] = 0
    return (out if opt.colour else out[..., 0]), vmask


def _cast_rays(
    dem: Raster | HeightGrid, camera: Camera, pose: Pose
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float32]]:
    """Each photo pixel's ray cast into the DEM, row-major: ground points (n, 3), hit (n,),
    and cos^2 of the ideal ray's angle off the optical axis (n,), for the vignetting."""
    assert camera.size is not None
    w, h = camera.size
    n = w * h
    rays = np.empty((n, 3))
    cos2 = np.empty(n, np.float32)

    def stage_rays(sl: slice) -> None:
        k = np.arange(sl.start, sl.stop)
        uv = np.stack([(k % w).astype(float), (k // w).astype(float)], axis=-1)
        xy = _normalized(camera, uv)
        r2 = (xy**2).sum(axis=1)
        cos2[sl] = 1.0 / (1.0 + r2)
        rays[sl] = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1) @ pose.R

    _in_chunks(n, stage_rays)
    P, ok = ray_dem_intersection(dem, np.broadcast_to(pose.center, rays.shape), rays)
    return P, ok, cos2


def _footprint_levels(
    P: NDArray[np.float64], pose: Pose, ortho: Raster, shape: tuple[int, int]
) -> NDArray[np.float32]:
    """Pyramid level (h, w) matching each photo pixel's ground footprint: log2 of its size
    in ortho pixels (0 below one pixel, at most :data:`_MAX_LEVEL`)."""
    h, w = shape
    # Ground footprint of a photo pixel, in ortho pixels: sqrt |det d(X, Y)/d(u, v)|.
    # Relative to the camera: float32 of raw UTM coordinates would have 3 cm steps.
    Xg = (P[:, 0] - pose.center[0]).reshape(h, w).astype(np.float32)
    Yg = (P[:, 1] - pose.center[1]).reshape(h, w).astype(np.float32)
    with np.errstate(invalid="ignore"):
        dXu, dXv = _diff(Xg)
        dYu, dYv = _diff(Yg)
        area = np.abs(dXu * dYv - dXv * dYu)
        ores = math.sqrt(ortho.resolution[0] * ortho.resolution[1])
        fp = np.sqrt(area) / np.float32(ores)
        level = np.where(np.isfinite(fp) & (fp > 1.0), np.log2(np.maximum(fp, 1.0)), 0.0)
    return np.minimum(level, _MAX_LEVEL).astype(np.float32)


def _sample_ortho(
    ortho: Raster,
    P: NDArray[np.float64],
    ok: NDArray[np.bool_],
    level_flat: NDArray[np.float32],
    colour: bool,
) -> NDArray[np.float64]:
    """Ortho values (n, bands) at the ground points, from the pyramid at each pixel's level;
    NaN where the ray missed or the ortho has no data."""
    n = P.shape[0]
    src = ortho.bands.transpose(1, 2, 0) if colour and ortho.bands is not None else ortho.data
    nmax = int(np.ceil(level_flat[ok].max())) if ok.any() else 0
    pyramid = _build_pyramid(src, ortho.valid, nmax)
    nch = 3 if colour else 1
    values = np.full((n, nch), np.nan)

    def stage_sample(sl: slice) -> None:
        okc = ok[sl]
        orow, ocol = ortho.map_to_pixel(P[sl, 0], P[sl, 1])
        orow = np.where(okc, orow, -1e6)
        ocol = np.where(okc, ocol, -1e6)
        values[sl] = _sample_pyramid(pyramid, orow, ocol, level_flat[sl])

    _in_chunks(n, stage_sample)
    return values


def _radiometry(img: Any, cos2: NDArray[np.float32], opt: RenderOptions) -> Any:
    """Blur, gain and gamma, vignetting and noise on the (h, w, c) image, in that order."""
    h, w = img.shape[:2]
    if opt.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), opt.blur_sigma, borderType=cv2.BORDER_REFLECT)
        img = img.reshape(h, w, -1)
    if opt.gain != 1.0 or opt.gamma != 1.0:
        img = 255.0 * np.clip(opt.gain * img / 255.0, 0.0, 1.0) ** opt.gamma
    if opt.vignetting > 0:
        # Vignetting follows the ideal ray angle off the optical axis.
        fall = 1.0 - opt.vignetting * (1.0 - cos2.astype(float) ** 2)
        img = img * fall.reshape(h, w, 1)
    if opt.noise_std > 0:
        rng = np.random.default_rng(opt.seed)
        img = img + rng.normal(0.0, opt.noise_std, size=img.shape)
    return img


_CHUNK = 1 << 17


def _normalized(camera: Camera, uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """:meth:`Camera.normalized` by fixed-point iteration ``x <- x - (D(x) - x_d)``.

    For mapping-camera distortion (|dD/dx - I| << 1) this converges in a handful of cheap
    steps, ~3x faster than batched Newton; points not converged to 1e-13 fall back to
    :meth:`Camera.normalized`, so the result is the same to rounding.
    """
    if camera.dist.is_zero:
        return camera.normalized(uv)
    cx, cy = camera.pp
    xd = np.stack([(uv[:, 0] - cx) / camera.fx, (uv[:, 1] - cy) / camera.fy], axis=-1)
    x = xd.copy()
    r = np.full_like(x, np.inf)
    for _ in range(30):
        r = camera.dist.apply(x) - xd
        x -= r
        if np.abs(r).max() < 1e-13:
            break
    bad = ~(np.abs(r).max(axis=1) < 1e-13)
    if bad.any():
        x[bad] = camera.normalized(uv[bad])
    return x


def _in_chunks(n: int, fn: Callable[[slice], None]) -> None:
    """Run ``fn`` over slices of ``range(n)`` on a thread pool (numpy/cv2 release the GIL).

    Cache-sized chunks are several times faster than whole-array numpy passes; each chunk
    writes a disjoint slice, so the result does not depend on scheduling.
    """
    starts = range(0, n, _CHUNK)
    workers = min(os.cpu_count() or 1, 8, len(starts))
    slices = [slice(k, min(k + _CHUNK, n)) for k in starts]
    if workers > 1:
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(fn, slices))
    else:
        for sl in slices:
            fn(sl)


def _diff(a: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Central differences along columns and rows (one-sided at the edges)."""
    du = np.empty_like(a)
    dv = np.empty_like(a)
    if a.shape[1] > 1:
        du[:, 1:-1] = 0.5 * (a[:, 2:] - a[:, :-2])
        du[:, 0] = a[:, 1] - a[:, 0]
        du[:, -1] = a[:, -1] - a[:, -2]
    else:
        du[:] = np.nan
    if a.shape[0] > 1:
        dv[1:-1] = 0.5 * (a[2:] - a[:-2])
        dv[0] = a[1] - a[0]
        dv[-1] = a[-1] - a[-2]
    else:
        dv[:] = np.nan
    return du, dv


def _build_pyramid(
    src: NDArray[np.float32], valid: NDArray[np.bool_], nmax: int
) -> list[tuple[NDArray[np.float32], NDArray[np.float32]]]:
    """Gaussian pyramid (``cv2.pyrDown``) of an image (h, w) or (h, w, c) and of its validity.

    Invalid cells are filled with the mean before filtering so they do not smear NaN across
    whole blocks; the filtered validity masks them again when sampling.
    """
    fillv = float(src[valid].mean()) if valid.any() else 0.0
    vm = valid if src.ndim == 2 else valid[..., None]
    cur: Any = np.ascontiguousarray(np.where(vm, src, fillv), dtype=np.float32)
    mask: Any = valid.astype(np.float32)
    levels = [(cur, mask)]
    for _ in range(nmax):
        if min(cur.shape[:2]) < 2:
            break
        cur = cv2.pyrDown(cur)
        mask = cv2.pyrDown(mask)
        levels.append((cur, mask))
    return levels


def _sample_pyramid(
    pyramid: list[tuple[NDArray[np.float32], NDArray[np.float32]]],
    row: NDArray[np.float64],
    col: NDArray[np.float64],
    level: NDArray[np.float32],
) -> NDArray[np.float64]:
    """Trilinear sampling of a pyramid at level-0 pixel-centre positions (n,) -> (n, c).

    ``cv2.pyrDown`` keeps even samples, so pyramid level k sees position ``p / 2**k``.
    NaN where the (filtered) validity is below 0.999.
    """
    nch = 1 if pyramid[0][0].ndim == 2 else pyramid[0][0].shape[2]
    out = np.zeros((row.size, nch))
    lev = np.minimum(level.astype(np.float64), len(pyramid) - 1)
    lo = np.floor(lev).astype(int)
    frac = lev - lo
    for k, (cur, mask) in enumerate(pyramid):
        sel_lo = lo == k
        sel_hi = (lo == k - 1) & (frac > 0)
        sel = sel_lo | sel_hi
        if not sel.any():
            continue
        s = 0.5**k
        rr, cc = row[sel] * s, col[sel] * s
        vals = remap_bilinear(cur, rr, cc).reshape(-1, nch).astype(np.float64)
        m = remap_bilinear(mask, rr, cc)
        vals[~(m > 0.999)] = np.nan
        wgt = np.where(sel_lo[sel], 1.0 - frac[sel], frac[sel])
        out[sel] += vals * wgt[:, None]
    return out


def project_landmarks(
    points: ArrayLike,
    camera: Camera,
    pose: Pose,
    dem: Raster | None = None,
    *,
    tol: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where 3-D map points appear in the photo (truth) and whether they are visible.

    Parameters
    ----------
    points : (n, 3) array
        Map coordinates, metres.
    camera, pose : the photo's camera and pose
    dem : Raster, optional
        When given, points hidden behind terrain are not visible (ray/DEM occlusion test).
    tol : float, optional
        Metres a point may lie beyond the first terrain hit and still count as visible
        (default: the DEM's coarser resolution).

    Returns
    -------
    uv : (n, 2) pixels (NaN behind the camera)
    visible : (n,) bool: in front, inside the image, not occluded.
    """
    X = np.asarray(points, dtype=float).reshape(-1, 3)
    uv = pose.project(X, camera)
    vis: NDArray[np.bool_] = np.asarray(np.isfinite(uv).all(axis=1), dtype=bool)
    if camera.size is not None:
        vis &= camera.contains(np.where(np.isfinite(uv), uv, -1e9))
    if dem is not None and vis.any():
        d = X - pose.center
        dist = np.linalg.norm(d, axis=1)
        t, ok = ray_dem_distance(dem, np.broadcast_to(pose.center, d.shape), d)
        tol_m = max(dem.resolution) if tol is None else float(tol)
        occluded = ok & (t < dist - tol_m)
        vis &= ~occluded
    return uv, vis


# ---------------------------------------------------------------------------------------------
# File edge
# ---------------------------------------------------------------------------------------------
_PHOTO_EXTS = (".png", ".tif", ".tiff", ".jpg", ".jpeg")


def write_image(path: str | Path, image: NDArray[np.uint8], *, jpeg_quality: int = 95) -> Path:
    """Write a uint8 (h, w) grey or (h, w, 3) RGB photo atomically; format by extension
    (.png, .tif/.tiff, .jpg/.jpeg), no georeferencing."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in _PHOTO_EXTS:
        raise InputError(f"{p}: photo extension must be {', '.join(_PHOTO_EXTS)}")
    img = image[..., ::-1] if image.ndim == 3 else image  # cv2 writes BGR
    params: list[int] = []
    if ext in (".jpg", ".jpeg"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    elif ext == ".png":
        params = [cv2.IMWRITE_PNG_COMPRESSION, 9]
    with atomic_path(p) as tmp:
        if not cv2.imwrite(tmp, np.ascontiguousarray(img), params):
            raise InputError(f"{p}: could not write the image")
    return p


def pose_to_dict(pose: Pose) -> dict[str, Any]:
    """JSON-ready pose: centre, R (world->camera), heading/pitch/roll and omega/phi/kappa."""
    h, p, r = pose.heading_pitch_roll()
    o, ph, k = pose.omega_phi_kappa()
    return {
        "center": [float(v) for v in pose.center],
        "R": [[float(v) for v in row] for row in pose.R],
        "heading": h,
        "pitch": p,
        "roll": r,
        "omega": o,
        "phi": ph,
        "kappa": k,
    }


def _footprint_bounds(
    dem: Raster, camera: Camera, pose: Pose, n: int = 33
) -> tuple[float, float, float, float] | None:
    """Ground bounding box of the photo, from a coarse grid of rays (None if nothing hit)."""
    assert camera.size is not None
    w, h = camera.size
    us = np.linspace(-0.5, w - 0.5, n)
    vs = np.linspace(-0.5, h - 0.5, n)
    uu, vv = np.meshgrid(us, vs)
    P, ok = photo_ground_points(dem, camera, pose, np.stack([uu.ravel(), vv.ravel()], -1))
    if not ok.any():
        return None
    x, y = P[ok, 0], P[ok, 1]
    # Coarse sampling can miss the extremes between grid rays; pad generously.
    pad = 0.05 * max(np.ptp(x), np.ptp(y)) + 4 * max(dem.resolution)
    return (x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad)


@dataclass(frozen=True)
class SynthOptions:
    """Settings of :func:`synthesize` for reading the rasters and writing the photo.

    Attributes
    ----------
    crs : CRS-like, optional
        CRS of ``pose``, projected in metres (default: the ortho's CRS if metric and true to
        scale, else its UTM zone). Where it is not a true-to-scale conformal frame at the
        camera (Web Mercator), the pose is transferred to the UTM zone, the working CRS of
        the render and of the truth (with a warning).
    dem_nodata : float, optional
        Extra DEM nodata value (metres; e.g. 0 for SRTM fill).
    ortho_resolution : float, optional
        Resample the ortho to this pixel size (metres) in the working CRS. Default the file's
        own, unless the window under the photo would pass 2^24 pixels: then the pixel that
        brings it to that size.
    jpeg_quality : int
        JPEG quality (0..100) of a .jpg photo.
    max_bytes : float
        Largest working memory of the render (bytes, :func:`render_bytes`); a larger photo is
        refused before anything is read or allocated.
    """

    crs: Any = None
    dem_nodata: float | None = None
    ortho_resolution: float | None = None
    jpeg_quality: int = 95
    max_bytes: float = MAX_RENDER_BYTES


_SYNTH_FIELDS = frozenset(f.name for f in fields(SynthOptions))


def synthesize(
    ortho_path: str | Path,
    dem_path: str | Path,
    camera: Camera,
    pose: Pose,
    out_photo: str | Path,
    out_truth: str | Path | None = None,
    options: SynthOptions | None = None,
    **shortcuts: Any,
) -> dict[str, Any]:
    """Render a photo from files and write it (and a truth JSON).

    Parameters
    ----------
    ortho_path, dem_path : rasters in any CRS (the ortho reprojected to the working CRS; the
        DEM sampled on its own grid, as georeg solve does, heights in the unit it states)
    camera, pose : the photo's camera and its pose in the working CRS
    out_photo : .png / .tif / .jpg output
    out_truth : JSON output, optional: camera, pose, crs, options, seed
    options : SynthOptions, optional
        Reading and writing settings (default ``SynthOptions()``).
    **shortcuts
        Fields of :class:`SynthOptions` by keyword (``crs``, ``dem_nodata``,
        ``ortho_resolution``, ``jpeg_quality``, ``max_bytes``), applied over ``options``;
        every other keyword is passed to :func:`render_photo` (noise_std, blur_sigma, gain,
        gamma, vignetting, seed, colour, ...) and recorded in the truth's ``options``.

    Returns
    -------
    dict
        The truth record (also written to ``out_truth``).
    """
    own = {k: v for k, v in shortcuts.items() if k in _SYNTH_FIELDS}
    opt = merge_options(SynthOptions, options, own, "synthesize")
    render = {k: v for k, v in shortcuts.items() if k not in _SYNTH_FIELDS}
    # Outputs are checked before the work, so that the photo is never written without its
    # truth file (or rendered for nothing).
    _check_output_dir(out_photo)
    if Path(out_photo).suffix.lower() not in _PHOTO_EXTS:
        raise InputError(f"{out_photo}: photo extension must be {', '.join(_PHOTO_EXTS)}")
    if out_truth is not None:
        _check_output_dir(out_truth)
    if opt.crs is not None:
        wcrs = parse_crs(opt.crs)
        if not is_metric_projected(wcrs):
            raise InputError(
                f"crs: the working CRS must be projected in metres (the pose is in metres), "
                f"got {wcrs.name!r}"
            )
        wcrs, pose = _pose_in_working_frame(wcrs, pose)
    else:
        from .geo.raster import _open

        with _open(ortho_path) as ds:
            ocrs = parse_crs(ds.crs.to_wkt())
            b = ds.bounds
        # As georeg solve (docs/conventions.md, frames): the ortho's CRS only where it is
        # true to scale, so that a photo rendered here solves to the pose it was rendered at.
        wcrs = working_crs(ocrs, 0.5 * (b.left + b.right), 0.5 * (b.bottom + b.top))
    check_render_size(camera, bool(render.get("colour", False)), opt.max_bytes)
    # Reprojected, for the checks and the footprint only; heights in metres, as solve reads them.
    dem = read_dem(
        dem_path,
        dst_crs=wcrs,
        nodata=opt.dem_nodata,
        bounds=_dem_region(dem_path, camera, pose, wcrs, opt.dem_nodata),
    )
    unit = dem_height_unit(dem_path)
    warn_unknown_dem_unit(dem_path, unit)  # read as metres, as solve reads it (and says)
    dem = dem_in_metres(dem, unit)
    # As georeg solve: swapped rasters and a camera under the ground are named, not rendered
    # into junk or "sees none of the DEM".
    check_dem_raster(dem_path, dem)
    check_camera_height(pose.center, dem, str(dem_path), "--pose's z")
    bounds = _footprint_bounds(dem, camera, pose)
    if bounds is None:
        why = _pose_mix_up(dem_path, pose, wcrs) or _horizon(pose) or "check the pose and its CRS"
        raise InputError(
            f"the photo at {[round(float(v), 3) for v in pose.center]} sees none of the DEM "
            f"{dem_path} ({why})"
        )
    check_dem_nodata(dem_path, wcrs, bounds, opt.dem_nodata)  # -32768 would render as pits
    ortho_resolution = opt.ortho_resolution
    if ortho_resolution is None:
        ortho_resolution = _ortho_read_resolution(ortho_path, wcrs, bounds)
    ortho = read_ortho(ortho_path, dst_crs=wcrs, bounds=bounds, resolution=ortho_resolution)
    check_ortho_raster(ortho_path, ortho)
    # The rays meet the DEM as georeg solve samples it (on its own grid, bilinear in its own
    # cells), so that the photo solves to the pose it was rendered at: a DEM reprojected into
    # the working frame is another surface (metres apart on SRTM relief).
    heights = open_heights(dem_path, wcrs, bounds, nodata=opt.dem_nodata, unit=unit)
    image, valid = render_photo(ortho, heights, camera, pose, **render)
    truth: dict[str, Any] = {
        "photo": Path(out_photo).name,
        "camera": camera.to_dict(),
        "pose": pose_to_dict(pose),
        "crs": crs_to_dict(wcrs),
        "ortho": str(ortho_path),
        "dem": str(dem_path),
        "options": {k: v for k, v in render.items() if _jsonable(v)},
        "seed": render.get("seed"),
        "valid_fraction": float(valid.mean()),
    }
    # The photo is renamed into place only after the truth file is written: a failed run
    # leaves neither (and both earlier files intact).
    with atomic_path(out_photo) as tmp_photo:
        write_image(tmp_photo, image, jpeg_quality=opt.jpeg_quality)
        if out_truth is not None:
            write_json(out_truth, truth)
    return truth


def _pose_in_working_frame(crs: Any, pose: Pose) -> tuple[Any, Pose]:
    """The working frame of a pose given in the metric ``crs`` and the pose in it: ``crs``
    itself where it is conformal and true to scale at the camera, else (Web Mercator, an
    equal-area grid, a zone far from the camera) the UTM zone, the pose transferred into it,
    as ``georeg solve`` does with an approximate pose (docs/conventions.md, frames). Rendered
    in ``crs`` as a Cartesian frame, the photo would be that of a camera k times nearer the
    ground (k = 1.21 in Web Mercator at 34 degrees), and would not solve to its pose."""
    import warnings

    from .geo.crs import frame_distortion, horizontal_crs, transfer_pose, transform_points

    c = pose.center
    wcrs = working_crs(crs, float(c[0]), float(c[1]))
    if wcrs.equals(crs):
        return crs, pose
    center, hpr = transfer_pose(c, pose.heading_pitch_roll(), crs, wcrs)
    if wcrs.equals(horizontal_crs(crs)):  # heights in feet: only z changes, to metres
        return wcrs, Pose.from_heading_pitch_roll(center, *hpr)
    lon, lat = transform_points(crs, "EPSG:4326", [c[0]], [c[1]])
    scale, skew = frame_distortion(crs, float(lon[0]), float(lat[0]))
    warnings.warn(
        f"--crs {crs.name!r} is not a true-to-scale frame at the pose (scale error "
        f"{100 * scale:.3g} %, angles {skew:.2g} deg): the pose is transferred to "
        f"{wcrs.name!r}, where the photo is rendered and the truth written",
        stacklevel=3,
    )
    return wcrs, Pose.from_heading_pitch_roll(center, *hpr)


def _horizon(pose: Pose) -> str:
    """A pose looking at the horizon (a drone gimbal's pitch -90 as georeg's), or ""."""
    from .diagnose import attitude_near_horizon

    _, pitch, roll = pose.heading_pitch_roll()
    return attitude_near_horizon(float(pose.optical_axis[2]), pitch, roll, "--pose's attitude")


def _pose_mix_up(dem_path: str | Path, pose: Pose, wcrs: Any) -> str:
    """The likely mix-up of a pose that sees none of the DEM (degrees in a projected CRS, x
    and y swapped: :func:`georeg.diagnose.position_mix_up`, as solve's), or ""."""
    from rasterio.warp import transform_bounds

    from . import diagnose
    from .geo.raster import _open, dataset_bounds

    try:
        with _open(dem_path) as ds:
            e = transform_bounds(ds.crs, wcrs, *dataset_bounds(ds), densify_pts=21)
        ext = (float(e[0]), float(e[1]), float(e[2]), float(e[3]))
        x, y = float(pose.center[0]), float(pose.center[1])
        hint = diagnose.position_mix_up(x, y, wcrs.is_projected, ext, "--pose")
        return hint.replace(
            "give the CRS as EPSG:4326, or the fields longitude and latitude",
            "give --crs EPSG:4326",
        )
    except Exception:  # noqa: BLE001 - only a hint for a message
        return ""


def _gb(n: float) -> str:
    """Bytes as GB, 3 significant digits below 1000 GB, whole GB above."""
    return f"{n / 1e9:.3g}" if n < 1e12 else f"{n / 1e9:,.0f}"


def _dem_region(
    dem_path: str | Path, camera: Camera, pose: Pose, wcrs: Any, nodata: float | None
) -> tuple[float, float, float, float] | None:
    """None (the whole DEM) for a DEM of up to :data:`_WHOLE_DEM_CELLS` cells; for a larger
    one, the working-frame region the photo can see (as ``georeg ortho`` reads it)."""
    from .geo.raster import _open

    with _open(dem_path) as ds:
        if int(ds.width) * int(ds.height) <= _WHOLE_DEM_CELLS:
            return None
    from .approx import ApproxPose
    from .geo.cover import footprint_bounds

    h, p, r = pose.heading_pitch_roll()
    x, y, z = (float(v) for v in pose.center)
    near = ApproxPose(parse_crs(wcrs), x, y, z, h, p, r, 1.0, 1.0, 0.5)
    return footprint_bounds(pose, camera, near, dem_path, parse_crs(wcrs), nodata, what="the pose")


def _ortho_read_resolution(
    ortho_path: str | Path, wcrs: Any, bounds: tuple[float, float, float, float]
) -> float | None:
    """None (the file's pixel) when the ortho's window over ``bounds`` has at most
    :data:`_MAX_ORTHO_PX` pixels, else the working-frame pixel that brings it to that."""
    import rasterio.warp

    from .geo.raster import _open

    with _open(ortho_path) as ds:
        left, bottom, right, top = rasterio.warp.transform_bounds(
            rasterio.crs.CRS.from_wkt(parse_crs(wcrs).to_wkt()), ds.crs, *bounds, densify_pts=21
        )
        rx, ry = (float(v) for v in ds.res)
        px = max(right - left, 0.0) / rx * max(top - bottom, 0.0) / ry
    if px <= _MAX_ORTHO_PX:
        return None
    w_left, w_bottom, w_right, w_top = bounds
    area = (w_right - w_left) * (w_top - w_bottom)
    return float(math.sqrt(area / _MAX_ORTHO_PX))


def _check_output_dir(path: str | Path) -> None:
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise InputError(f"{p}: is a directory, not a file name")
    if not parent.is_dir():
        raise InputError(f"{p}: directory {parent} does not exist")


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True


def load_truth_pose(truth: Mapping[str, Any] | str | Path) -> Pose:
    """The :class:`Pose` stored in a truth JSON (path or parsed dict)."""
    d: Any = truth
    src = "truth"
    if not isinstance(truth, Mapping):
        src = str(truth)
        d = read_json(truth, "truth file")
    try:
        return Pose(np.asarray(d["pose"]["R"], float), np.asarray(d["pose"]["center"], float))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{src}: missing or invalid pose field ({e})") from None
