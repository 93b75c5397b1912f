"""The photo stage: the photo and its camera as the solve takes them (grey, at a pyramid level,
checked against the camera), and the level to match at (:func:`pyramid_level`)."""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import diagnose
from .._timing import stage
from ..camera import Camera, Distortion
from ..errors import InputError
from ..features.matching import Match
from ..photo import blur_sigma_px, check_photo_size, decimate, read_photo, read_photo_level
from ..pnp.resect import Resection
from .options import SolveOptions


def _camera_from_tags(photo: Any, opt: SolveOptions) -> tuple[Camera, SolveOptions, str]:
    """No camera given: the photo file's tags' camera, the options with their uncertainty
    (unless ``interior_sigma`` was given) and the warning that says so."""
    from ..exif_camera import camera_from_tags, tag_camera_note

    if not isinstance(photo, str | os.PathLike):
        raise InputError(
            "camera is None, which takes the camera from the photo file's tags, but the photo "
            "is an array: give a camera"
        )
    tc = camera_from_tags(Path(os.fspath(photo)), _photo_size(photo))
    if opt.interior_sigma is None:
        opt = replace(opt, interior_sigma=tc.interior_sigma)
    assert opt.interior_sigma is not None
    return tc.camera, opt, tag_camera_note(Path(os.fspath(photo)), tc, opt.interior_sigma)


def _interior_at(
    sigma: tuple[float, ...] | None, camera: Camera, full: Camera
) -> tuple[float, ...] | None:
    """``interior_sigma`` (principal point in full-size pixels) in ``camera``'s pixels."""
    if sigma is None:
        return None
    return float(sigma[0]), float(sigma[1]) * camera.fx / full.fx, *map(float, sigma[2:])


def _photo_size(photo: Any) -> tuple[int, int] | None:
    """The (width, height) of a photo path (its header) or array, else None."""
    if isinstance(photo, str | os.PathLike):
        from ..photo import photo_size

        return photo_size(Path(os.fspath(photo)))
    if isinstance(photo, np.ndarray) and photo.ndim >= 2:
        h, w = _array_size(photo)
        return (w, h)
    return None


def photo_camera(photo: str | Path | NDArray[Any], camera: Camera) -> Camera:
    """The camera with the photo's size, read from the file's header (nothing decoded) or
    the array's shape; checks that the two agree."""
    if isinstance(photo, np.ndarray):
        if photo.dtype.kind not in "biuf":
            raise InputError(
                f"photo: a {photo.dtype} array is not an image (give real grey values, integer "
                "or float)"
            )
        h, w = _array_size(photo)
        if camera.size is not None and tuple(camera.size) != (w, h):
            cw, ch = camera.size
            why = diagnose.photo_size_mismatch((w, h), (cw, ch))
            if (w, h) == (ch, cw):  # an array's own mix-up: rows and columns
                why += "; or the array is transposed (numpy's shape is (height, width))"
            raise InputError(
                f"photo: size {w}x{h} (array shape {photo.shape}) does not match the camera "
                f"size {cw}x{ch}: {why}"
            )
        size: tuple[int, int] | None = (int(w), int(h))
    elif isinstance(photo, str | os.PathLike):
        size = check_photo_size(photo, camera)
    else:
        raise InputError(
            "photo must be a path (str or Path) to an image file or an image numpy array, "
            f"got a {type(photo).__name__}"
        )
    if camera.size is None and size is not None:
        implied = diagnose.size_of_centre(camera.pp, size)
        if implied is not None:  # the camera of the photo turned, or at another scale
            cx, cy = camera.pp
            why = (
                "the photo is rotated (portrait vs landscape)"
                if implied == (size[1], size[0])
                else diagnose.photo_size_mismatch(size, implied)
            )
            raise InputError(
                f"{'photo' if isinstance(photo, np.ndarray) else photo}: size "
                f"{size[0]}x{size[1]} does not fit the camera, which gives no size but whose "
                f"principal point ({cx:g}, {cy:g}) is the centre of a {implied[0]}x"
                f"{implied[1]} image: {why}; give "
                "the camera's size, or the camera of this photo"
            )
        camera = replace(camera, size=size)  # checks the principal point inside it
        _check_centre_without_size(photo, camera, size)
    return camera


#: Farthest a principal point of a camera without ``size`` may be from the photo's centre,
#: as a fraction of its width (height). A calibrated principal point is within a few per cent
#: of its image's centre; farther, the camera is likely another image's (the full sensor's
#: for a crop, another resolution's) or its point an offset or in mm. The camera's ``size``
#: says the photo is its image, and then only the usual warning (25 %) applies.
PP_OFF_CENTRE_NO_SIZE_FRACTION = 0.10


def _check_centre_without_size(
    photo: str | Path | NDArray[Any], camera: Camera, size: tuple[int, int]
) -> None:
    """Refuse a camera without ``size`` whose principal point is more than
    :data:`PP_OFF_CENTRE_NO_SIZE_FRACTION` from the centre of the photo it is given for:
    the solve then failed as "the approximate height may be too far off" or "nothing
    matched", never naming the camera."""
    w, h = size
    cx, cy = camera.pp
    dx, dy = abs(cx - (w - 1) / 2) / w, abs(cy - (h - 1) / 2) / h
    if max(dx, dy) <= PP_OFF_CENTRE_NO_SIZE_FRACTION:
        return
    name = "photo" if isinstance(photo, np.ndarray) else str(photo)
    raise InputError(
        f"{name}: the camera gives no size, and its principal point ({cx:g}, {cy:g}) is "
        f"{100 * dx:.0f} % of the width and {100 * dy:.0f} % of the height from the centre "
        f"({(w - 1) / 2:g}, {(h - 1) / 2:g}) of this {w}x{h} photo: the camera of another "
        "image size (the full sensor's, another resolution's) or a principal point given "
        "as an offset from the centre or in mm? Give the camera of this photo, or its "
        f"'size' [{w}, {h}] if the principal point is right for it"
    )


#: The global search (no approximate pose) runs on a level at most this large (short side).
SEARCH_SIDE_PX = 1024


#: A pyramid level keeps at least this many pixels on the photo's short side.
MIN_LEVEL_SIDE_PX = 96


#: Smallest default template (pixels) at a pyramid level above 0: at most 1/8 of the level's
#: short side, but no smaller than this.
MIN_LEVEL_TEMPLATE_PX = 16


#: Fewer reference pixels than this across the footprint's short side cannot be correlated.
MIN_REFERENCE_SIDE_PX = 48


#: Blur (Gaussian sigma, pixels, as :func:`georeg.photo.blur_sigma_px` reads it) of a photo
#: whose pixel is its resolution: a level is worth matching at while the photo's blur is at
#: least this in its pixels. A sharp camera reads 0.3-1.0 px (the bench's renders 0.55-1.0,
#: the sample's and the real NGI and drone frames below 1 at the level they match at), so it
#: keeps the level its GSD gives until its edges are twice as wide. The Swellendam render
#: blurred by 2-8 px matched within 2 sigma at the level of this rule (and 4.5 px at level 0
#: gave a z error of 6 sigma, 6 px nothing).
SHARP_PSF_PX = 1.0


def level_blur_px(img: NDArray[Any], level: int) -> float:
    """The blur of a photo (Gaussian sigma, full-resolution pixels) measured on its pyramid
    level ``level`` (:func:`georeg.photo.blur_sigma_px`), the level's block means taken out
    (a block of ``n = 2**level`` pixels adds ``(n^2 - 1) / 12`` px^2); NaN when unmeasured."""
    sigma = blur_sigma_px(img)
    n2 = float(4**level)
    return math.sqrt(max(n2 * sigma * sigma - (n2 - 1.0) / 12.0, 0.0)) if sigma == sigma else sigma


def pyramid_level(
    photo_gsd_m: float,
    reference_gsd_m: float,
    size: tuple[int, int] | None,
    photo: Any = "photo",
    blur_px: float = float("nan"),
) -> int:
    """The pyramid level to match at: the coarsest whose GSD is no coarser than the reference
    nor than the photo's effective resolution.

    A photo's effective GSD is its pixel GSD times ``blur_px / SHARP_PSF_PX`` when that is
    above 1 (defocus, motion blur, haze, heavy JPEG, an upsampled image): its pixels are
    finer than what it resolves, and matching it at full resolution compares wide edges with
    a sharp prediction (biased, with a sigma that does not cover it). The level is chosen on
    the coarser of the reference's GSD and this one.

    Parameters
    ----------
    photo_gsd_m : float
        Ground sample distance of the full-resolution photo at its centre (m/px).
    reference_gsd_m : float
        Pixel size of the reference ortho (m).
    size : (width, height) or None
        Full-resolution photo size; None (a format whose size is known only after decoding)
        gives level 0.
    photo : str, optional
        Named in the error.
    blur_px : float, optional
        The photo's blur, Gaussian sigma in full-resolution pixels (:func:`level_blur_px`);
        NaN (the default: not measured) or at most ``2 SHARP_PSF_PX`` leaves the GSD rule's
        level.

    Returns
    -------
    int
        ``floor(log2(max(reference_gsd_m / photo_gsd_m, blur_px / SHARP_PSF_PX)))``, at least
        0, at most the level that keeps :data:`MIN_LEVEL_SIDE_PX` on the short side.

    Raises
    ------
    InputError
        The photo covers fewer than :data:`MIN_REFERENCE_SIDE_PX` reference pixels across:
        the reference is too coarse for it.
    """
    if size is None or not (photo_gsd_m > 0 and reference_gsd_m > 0):
        return 0
    ratio = reference_gsd_m / photo_gsd_m
    short = min(size)
    across = short / ratio
    if across < MIN_REFERENCE_SIDE_PX:
        name = photo if isinstance(photo, str | Path) else "photo"
        raise InputError(
            f"{name}: its {size[0]}x{size[1]} pixels cover only about "
            f"{size[0] / ratio:.0f}x{size[1] / ratio:.0f} pixels of the reference ortho (photo "
            f"GSD {photo_gsd_m:.3g} m, reference {reference_gsd_m:.3g} m, {ratio:.0f}x coarser): "
            f"too few to correlate; give a reference of at most "
            f"{short * photo_gsd_m / (2 * MIN_REFERENCE_SIDE_PX):.2g} m pixels, or a photo that "
            "covers more ground"
        )
    coarser = max(ratio, blur_px / SHARP_PSF_PX) if blur_px == blur_px else ratio
    level = max(0, math.floor(math.log2(coarser) + 1e-9))
    while level > 0 and short >> level < MIN_LEVEL_SIDE_PX:
        level -= 1
    return level


def to_full_resolution(m: Match, level: int) -> Match:
    """A match found at pyramid level ``level``, in full-resolution pixels (positions through
    the pixel centres, sigma and covariance scaled by ``2**level``)."""
    s = float(1 << level)
    return replace(
        m,
        uv=s * (np.asarray(m.uv, dtype=float) + 0.5) - 0.5,
        uv_pred=s * (np.asarray(m.uv_pred, dtype=float) + 0.5) - 0.5,
        sigma_px=s * m.sigma_px,
        cov=s * s * np.asarray(m.cov, dtype=float),
    )


def _resection_to_full(res: Resection, level: int) -> Resection:
    s = float(1 << level)
    return replace(res, residuals_px=s * np.asarray(res.residuals_px), rmse_px=s * res.rmse_px)


#: A camera whose lens distortion moves the image's corners or edge midpoints by less than
#: this (full-resolution pixels) is not checked for an already undistorted photo: matching
#: would hardly tell the two models apart.
UNDISTORTED_MIN_PX = 3.0


#: ... and the photo is taken for undistorted when the camera without distortion holds this
#: many times the consensus the camera with it does (and six more).
UNDISTORTED_RATIO = 1.5


def distortion_reach_px(camera: Camera) -> float:
    """How far (pixels) the camera's lens distortion moves the points of the image's border
    (corners and edge midpoints) at most; 0 without distortion or size."""
    d = camera.distortion
    if camera.size is None or not isinstance(d, Distortion) or d.is_zero:
        return 0.0
    w, h = camera.size
    u = np.array([0.0, w / 2, w - 1.0, 0.0, w - 1.0, 0.0, w / 2, w - 1.0])
    v = np.array([0.0, 0.0, 0.0, h / 2, h / 2, h - 1.0, h - 1.0, h - 1.0])
    cx, cy = camera.pp
    ideal = np.stack([(u - cx) / camera.fx, (v - cy) / camera.fy], axis=1)
    moved = (d.apply(ideal) - ideal) * np.array([camera.fx, camera.fy])
    return float(np.max(np.hypot(moved[:, 0], moved[:, 1])))


@stage("photo")
def load_photo(
    photo: str | Path | NDArray[Any], camera: Camera, template_px: int | None, level: int = 0
) -> tuple[NDArray[np.float32], Camera, int]:
    """Read and check the photo at pyramid level ``level``: (grey image, the level's camera
    with its size, template size in the level's pixels)."""
    if isinstance(photo, np.ndarray):
        grey = _grey_array(photo)
        img = decimate(grey, level) if level else grey
    else:
        img = read_photo_level(photo, level, camera) if level else read_photo(photo, camera)
    name = photo if not isinstance(photo, np.ndarray) else "photo"
    if img.ndim != 2:
        raise InputError(f"photo must be a grey (h, w) image, got shape {img.shape}")
    camera = camera.at_level(level) if level else camera
    h_img, w_img = img.shape
    if template_px is None:
        template_px = default_template_px(w_img, h_img)
        if level:
            # A level exists because the reference is coarse: the footprint then holds few
            # reference pixels, and a smaller template fits more landmarks into it (a
            # 1500x1000 photo at GSD ratio 10 covers 150x100 reference pixels).
            template_px = min(template_px, max(MIN_LEVEL_TEMPLATE_PX, min(w_img, h_img) // 8))
    if min(h_img, w_img) < 2 * template_px:
        raise InputError(
            f"{name}: {w_img}x{h_img} pixels is too small (the {template_px}-pixel correlation "
            f"templates need at least {2 * template_px}x{2 * template_px})"
        )
    if camera.size is not None and tuple(camera.size) != (w_img, h_img):
        raise InputError(
            f"{name}: size {w_img}x{h_img} does not match the camera size "
            f"{camera.size[0]}x{camera.size[1]}"
        )
    if camera.size is None:
        camera = replace(camera, size=(w_img, h_img))
    _check_texture(img, name)
    return img, camera, int(template_px)


def _band_axis(photo: NDArray[Any]) -> int | None:
    """The axis of a photo array's colour bands: None for a grey (h, w) image, 2 for
    (h, w, c) (OpenCV, Pillow, imageio), 0 for rasterio's (c, h, w), c 1, 3 or 4."""
    if photo.ndim == 2:
        return None
    if photo.ndim == 3 and photo.shape[2] in (1, 3, 4):
        return 2
    if photo.ndim == 3 and photo.shape[0] in (1, 3, 4):
        return 0
    raise InputError(
        "photo must be a grey (h, w) image or colour (h, w, 3 or 4) or (3 or 4, h, w), got "
        f"shape {photo.shape}"
    )


def _array_size(photo: NDArray[Any]) -> tuple[int, int]:
    """(h, w) of a photo array (:func:`_band_axis`)."""
    axis = _band_axis(photo)
    shape = photo.shape if axis is None else np.delete(np.array(photo.shape), axis)
    return int(shape[0]), int(shape[1])


def _grey_array(photo: NDArray[Any]) -> NDArray[np.float32]:
    """A photo given as an array, as grey float32 (h, w): a grey image as it is; colour
    (:func:`_band_axis`), the mean of its colour bands with a fourth (alpha) dropped, as a
    photo file is read (:func:`georeg.photo.read_photo`)."""
    axis = _band_axis(photo)
    if axis is None:
        return np.ascontiguousarray(photo, dtype=np.float32)
    bands = np.moveaxis(photo, axis, 0)[:3].astype(np.float32)
    return np.ascontiguousarray(bands.mean(axis=0))


#: A photo of at most this many grey levels (on a sample of its pixels) is a dithered or
#: halftone scan (a bilevel TIFF, a print's screen), whose dots correlate with nothing.
FEW_GREY_LEVELS = 5


#: Gaussian low-pass (sigma, full-resolution photo pixels) that turns such dots back into
#: grey: the sample photo made bilevel by Floyd-Steinberg dithering matched 0 of 150
#: landmarks as it is, 143-150 after a sigma of 1-2 px, within 0.2 m of the truth.
DITHER_BLUR_PX = 1.5


def smooth_dither(
    img: NDArray[np.float32], level: int = 0
) -> tuple[NDArray[np.float32], str | None]:
    """A dithered or halftone photo (at most :data:`FEW_GREY_LEVELS` grey levels) low-passed
    by :data:`DITHER_BLUR_PX` (scaled to pyramid level ``level``) so that it can be matched,
    with a note for the result's warnings; any other photo as it is, and None."""
    sub = img[::7, ::7]
    sub = sub[np.isfinite(sub)]
    levels = np.unique(sub).size
    if sub.size == 0 or levels > FEW_GREY_LEVELS or not np.isfinite(img).all():
        return img, None
    import cv2

    sigma = max(DITHER_BLUR_PX / (1 << int(level)), 0.5)
    out = cv2.GaussianBlur(img, (0, 0), sigma)
    return np.ascontiguousarray(out, dtype=np.float32), (
        f"the photo has {levels} grey levels only (a dithered or halftone scan?): "
        f"matched after a Gaussian low-pass of {sigma:g} px; a continuous-tone scan would "
        "match better"
    )


def _check_texture(img: NDArray[np.float32], name: Any) -> None:
    """Refuse a photo with nothing to correlate: no finite pixel, or one value throughout
    (the solve would end in "no part of the photo matched", blaming the approximate pose)."""
    finite = np.isfinite(img)
    if not finite.any():
        raise InputError(f"{name}: no valid pixels (every value is NaN or inf)")
    lo = float(np.min(img, where=finite, initial=np.inf))
    hi = float(np.max(img, where=finite, initial=-np.inf))
    if lo == hi:
        raise InputError(
            f"{name}: no texture, every valid pixel is {lo:g} (a blank, lens-capped or "
            "saturated photo?)"
        )


def default_template_px(width: int, height: int) -> int:
    """Correlation template side (px) for a photo: about 1/28 of its short side, 24 to 48 px.

    Large templates are more distinctive but suffer more from what a local plane cannot warp
    (relief, trees, buildings) and leave fewer landmarks in a small photo or a narrow overlap;
    measured on the sample scene (1500x1000: 36 px), real NGI frames (640x1152 at 5.8 m GSD:
    24 px) and oblique drone frames (1368x912: 32 px).
    """
    return int(np.clip(4 * round(min(width, height) / 28.0 / 4.0), 24, 48))
