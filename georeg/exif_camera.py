"""A camera from a photo's own tags, for a photo that comes without a calibration file.

Drone and consumer cameras record their optics in the photo. In order of preference:

1. DJI's XMP ``drone-dji:DewarpData`` (``"date;fx,fy,cx,cy,k1,k2,p1,p2,k3"``): the unit's own
   factory calibration, in pixels of the full-size frame. ``cx, cy`` are the principal point's
   offset from the frame's centre, and the five coefficients are OpenCV's Brown model, on
   normalized coordinates (the order of :class:`georeg.camera.Distortion` by name).
   ``DewarpFlag`` 1 says the image was already undistorted: then the coefficients are not
   applied.
2. DJI's ``CalibratedFocalLength`` and ``CalibratedOpticalCenterX/Y`` (pixels), no distortion.
3. EXIF ``FocalLength`` (mm) with ``FocalPlaneXResolution/YResolution`` and
   ``FocalPlaneResolutionUnit`` (pixels per unit on the sensor), the principal point at the
   centre and no distortion.
4. EXIF ``FocalLengthIn35mmFilm``: the focal length giving the same diagonal angle of view on
   a 36 x 24 mm frame (CIPA DC-008), so ``f_px = f35 * diagonal_px / 43.27 mm``.

The tags describe the frame as the camera wrote it (EXIF ``PixelXDimension``,
``PixelYDimension``); a photo resized since is scaled to, when it was resized evenly. Tags are
read from the EXIF blocks (Pillow), GDAL's ``GDALMetadata`` TIFF tag (``EXIF_*`` items: a
GeoTIFF written by GDAL from a drone JPEG keeps them there) and the XMP packet.

Such a camera is less certain than a calibration made for the job, and the pose's standard
deviations say so: :class:`TagCamera` carries the 1-sigma of its focal length (relative),
principal point (pixels) and aspect fx / fy (relative), which
:func:`georeg.pnp.adjust.adjust` propagates into the pose (``std_terms["interior"]``). They
are assumptions, stated here and in ``docs/conventions.md``:

* a factory calibration (1.): fx and fy each 0.5 % (calibrated apart, so a common 0.35 % and
  an aspect 0.7 %), the principal point 0.2 % of the longer side (thermal and focus changes
  and the calibration's own error);
* a calibrated focal alone (2.): 1 % and 0.5 %;
* a marked focal length (3., 4.): 3 %: ISO 517 lets a lens's actual focal length differ from
  its marking by up to 5 %, a uniform 2.9 % sigma, and the 35 mm figure is also rounded to
  the millimetre; the principal point 1 % of the longer side.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .camera import Camera
from .errors import InputError
from .exif_pose import DJI, read_blocks

__all__ = [
    "TagCamera",
    "camera_from_tags",
    "has_camera_tags",
    "read_camera_tags",
    "tag_camera_note",
]

#: The 36 x 24 mm frame's diagonal (mm), by which the 35 mm equivalent focal length is defined.
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)

#: EXIF FocalPlaneResolutionUnit codes -> millimetres (2 inch, 3 cm; 4 mm and 5 um as DNG).
_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}

#: (relative focal sigma, principal-point sigma as a fraction of the longer side, relative
#: aspect sigma) by source. A factory calibration's fx and fy (0.5 % each, independent) are a
#: common error of 0.5 / sqrt(2) % and an aspect error of 0.5 sqrt(2) %.
SIGMA_FACTORY = (0.005 / math.sqrt(2.0), 0.002, 0.005 * math.sqrt(2.0))
SIGMA_CALIBRATED_FOCAL = (0.01, 0.005, 0.0)
SIGMA_MARKED = (0.03, 0.01, 0.0)

#: Largest relative difference between the focal lengths of the mm and focal-plane tags and
#: of the 35 mm equivalent: three times their combined sigma (3 % each, ISO 517), plus an
#: image cropped to 16:9 on a 3:2 or 4:3 sensor, whose 35 mm figure is the sensor's.
MARKED_DISAGREEMENT = 0.15

_EXIF_IFD = 0x8769
_GDAL_METADATA = 42112
# EXIF tag numbers (EXIF 2.3): IFD0 and the Exif IFD.
_TAG_NAMES = {
    0x010F: "Make",
    0x0110: "Model",
    0x920A: "FocalLength",
    0xA20E: "FocalPlaneXResolution",
    0xA20F: "FocalPlaneYResolution",
    0xA210: "FocalPlaneResolutionUnit",
    0xA405: "FocalLengthIn35mmFilm",
    0xA002: "PixelXDimension",
    0xA003: "PixelYDimension",
}
_DJI_KEYS = (
    "DewarpData",
    "DewarpFlag",
    "CalibratedFocalLength",
    "CalibratedOpticalCenterX",
    "CalibratedOpticalCenterY",
)


@dataclass(frozen=True)
class TagCamera:
    """A camera read from a photo's tags.

    Attributes
    ----------
    camera : Camera
        At the photo's size (pixels).
    source : str
        Which tags gave it (e.g. ``"DJI DewarpData calibration"``).
    focal_sigma : float
        1-sigma of the focal length, relative (0.01 = 1 %), fx and fy together.
    principal_point_sigma_px : float
        1-sigma of the principal point, per axis (pixels at the photo's size).
    aspect_sigma : float
        1-sigma of fx / fy beyond the common error, relative (0 for square pixels).
    """

    camera: Camera
    source: str
    focal_sigma: float
    principal_point_sigma_px: float
    aspect_sigma: float = 0.0

    @property
    def interior_sigma(self) -> tuple[float, float, float]:
        """(focal, principal point, aspect): :class:`georeg.SolveOptions`' ``interior_sigma``."""
        return self.focal_sigma, self.principal_point_sigma_px, self.aspect_sigma


def _number(v: Any) -> float | None:
    """A tag value as a number: EXIF rationals, GDAL's ``"(8.8)"``, plain strings."""
    if isinstance(v, tuple) and len(v) == 2 and all(isinstance(x, int) for x in v):
        return v[0] / v[1] if v[1] else None
    if isinstance(v, bytes):
        v = v.decode("ascii", "replace")
    if isinstance(v, str):
        v = v.strip().strip("()").strip()
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _gdal_items(text: Any) -> dict[str, str]:
    """The ``EXIF_*`` items of a GDALMetadata XML tag, by EXIF name."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if not isinstance(text, str):
        return {}
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return {}
    out = {}
    for item in root.iter("Item"):
        name = item.get("name", "")
        if name.startswith("EXIF_") and item.text is not None:
            out[name[5:]] = item.text
    return out


def read_camera_tags(photo: str | Path) -> dict[str, Any]:
    """The tags of ``photo`` that describe its camera, by EXIF or DJI XMP name.

    Parameters
    ----------
    photo : str or Path

    Returns
    -------
    dict
        Some of ``Make, Model, FocalLength, FocalPlaneXResolution, FocalPlaneYResolution,
        FocalPlaneResolutionUnit, FocalLengthIn35mmFilm, PixelXDimension, PixelYDimension``
        and DJI's ``DewarpData, DewarpFlag, CalibratedFocalLength, CalibratedOpticalCenterX,
        CalibratedOpticalCenterY``, as written (EXIF values as Pillow gives them). Empty when
        the file cannot be read.
    """
    read = read_blocks(photo, (_EXIF_IFD,))
    if read is None:
        return {}
    main, (sub,), xmp = read
    blocks = [main, sub]
    gdal = _gdal_items(main.get(_GDAL_METADATA))
    out: dict[str, Any] = {}
    # GDAL's copy first, so that a real EXIF block, where there is one, has the last word.
    out.update({k: v for k, v in gdal.items() if k in _TAG_NAMES.values()})
    for block in blocks:
        for tag, name in _TAG_NAMES.items():
            if tag in block:
                out[name] = block[tag]
    for k in _DJI_KEYS:
        if DJI + k in xmp:
            out[k] = xmp[DJI + k]
    return out


def has_camera_tags(tags: dict[str, Any]) -> bool:
    """Whether the tags of :func:`read_camera_tags` hold a focal length of any kind
    :func:`camera_from_tags` reads (DJI's calibration, EXIF FocalLength,
    FocalLengthIn35mmFilm)."""
    keys = ("DewarpData", "CalibratedFocalLength", "FocalLength", "FocalLengthIn35mmFilm")
    return any((_number(tags.get(k)) or 0) > 0 or (k == "DewarpData" and k in tags) for k in keys)


def _tagged_frame(tags: dict[str, Any], size: tuple[int, int], photo: Path) -> float:
    """The scale from the frame the tags describe to the photo (1 when not resized)."""
    w, h = size
    tw, th = _number(tags.get("PixelXDimension")), _number(tags.get("PixelYDimension"))
    if not tw or not th or (tw, th) == (w, h):
        return 1.0
    sx, sy = w / tw, h / th
    if abs(sx - sy) > 0.01 * max(sx, sy):
        turned = abs(w / th - h / tw) <= 0.01 * max(w / th, h / tw)
        why = "turned by 90 degrees" if turned else "cropped or resized unevenly"
        raise InputError(
            f"{photo}: its tags describe a {tw:.0f}x{th:.0f} frame and the photo is {w}x{h}: "
            f"it was {why} after it was taken, so the camera in its tags does not apply; "
            "give --camera"
        )
    return 0.5 * (sx + sy)


def _dewarp(text: str, photo: Path) -> list[float]:
    """DJI's DewarpData ``"date;fx,fy,cx,cy,k1,k2,p1,p2,k3"`` as its nine numbers."""
    body = text.split(";", 1)[-1]
    vals = [_number(v) for v in body.split(",")]
    if len(vals) < 9 or any(v is None for v in vals[:9]) or not (vals[0] or 0) > 0:
        raise InputError(
            f"{photo}: its DJI DewarpData tag {text!r} is not 'date;fx,fy,cx,cy,k1,k2,p1,p2,k3'"
            "; give --camera"
        )
    return [float(v) for v in vals[:9] if v is not None]


def _from_dji(
    tags: dict[str, Any], size: tuple[int, int], s: float, photo: Path
) -> TagCamera | None:
    w, h = size
    # Continuous coordinates with the origin at the frame's top-left corner scale by s;
    # georeg's pixel centres are half a pixel less.
    tw, th = w / s, h / s
    if "DewarpData" in tags:
        fx, fy, dx, dy, k1, k2, p1, p2, k3 = _dewarp(str(tags["DewarpData"]), photo)
        undistorted = _number(tags.get("DewarpFlag")) == 1
        dist = None if undistorted else {"k1": k1, "k2": k2, "k3": k3, "p1": p1, "p2": p2}
        pp = (s * (tw / 2 + dx) - 0.5, s * (th / 2 + dy) - 0.5)
        cam = _camera((s * fx, s * fy), pp, size, dist, photo)
        what = "DJI DewarpData calibration" + (" (image already undistorted)" * undistorted)
        return _tagged(cam, what, SIGMA_FACTORY, size)
    f = _number(tags.get("CalibratedFocalLength"))
    if f is None or f <= 0:
        return None
    cx, cy = (
        _number(tags.get("CalibratedOpticalCenterX")),
        _number(tags.get("CalibratedOpticalCenterY")),
    )
    opt_pp = (s * cx - 0.5, s * cy - 0.5) if cx is not None and cy is not None else None
    cam = _camera((s * f, s * f), opt_pp, size, None, photo)
    return _tagged(cam, "DJI calibrated focal length", SIGMA_CALIBRATED_FOCAL, size)


def _from_exif(
    tags: dict[str, Any], size: tuple[int, int], s: float, photo: Path
) -> TagCamera | None:
    w, h = size
    f_mm = _number(tags.get("FocalLength"))
    unit = _UNIT_MM.get(int(_number(tags.get("FocalPlaneResolutionUnit")) or 2))
    rx, ry = _number(tags.get("FocalPlaneXResolution")), _number(tags.get("FocalPlaneYResolution"))
    f35 = _number(tags.get("FocalLengthIn35mmFilm"))
    f_35 = f35 * math.hypot(w, h) / FULL_FRAME_DIAGONAL_MM if f35 and f35 > 0 else None
    if f_mm and f_mm > 0 and unit and rx and rx > 0:
        ry = ry if ry and ry > 0 else rx
        fx, fy = s * f_mm * rx / unit, s * f_mm * ry / unit
        if f_35 is not None and abs(f_35 / fx - 1.0) > MARKED_DISAGREEMENT:
            # A focal-plane resolution of the full sensor under a smaller image (some cameras
            # keep it when saving a reduced size), or a wrong sensor entry in the firmware.
            raise InputError(
                f"{photo}: its tags disagree on the focal length: {fx:.0f} px from FocalLength "
                f"{f_mm:g} mm and FocalPlaneXResolution, {f_35:.0f} px from "
                f"FocalLengthIn35mmFilm {f35:g} mm; give --camera"
            )
        cam = _camera((fx, fy), None, size, None, photo)
        return _tagged(cam, "EXIF focal length and focal-plane resolution", SIGMA_MARKED, size)
    if f35 and f_35 is not None:
        cam = _camera(f_35, None, size, None, photo)
        # The 35 mm figure is a whole number of millimetres: its rounding adds to the marking's.
        rel = math.hypot(SIGMA_MARKED[0], 0.5 / math.sqrt(3.0) / f35)
        sigma = (rel, *SIGMA_MARKED[1:])
        return _tagged(cam, "EXIF 35 mm equivalent focal length", sigma, size)
    return None


def _camera(
    f: float | tuple[float, float],
    pp: tuple[float, float] | None,
    size: tuple[int, int],
    dist: dict[str, float] | None,
    photo: Path,
) -> Camera:
    try:
        return Camera(focal_px=f, principal_point=pp, size=size, distortion=dist)
    except InputError as e:
        raise InputError(
            f"{photo}: the camera in its tags is not usable ({e}); give --camera"
        ) from None


def _tagged(
    cam: Camera, source: str, sigma: tuple[float, float, float], size: tuple[int, int]
) -> TagCamera:
    return TagCamera(cam, source, sigma[0], sigma[1] * max(size), sigma[2])


def camera_from_tags(
    photo: str | Path, size: tuple[int, int] | None = None, *, tags: dict[str, Any] | None = None
) -> TagCamera:
    """The camera a photo's own tags describe (see the module docstring for which tags).

    Parameters
    ----------
    photo : str or Path
    size : (int, int), optional
        The photo's (width, height) in pixels; default read from its header.
    tags : dict, optional
        Its tags as :func:`read_camera_tags` gives them, when already read.

    Returns
    -------
    TagCamera

    Raises
    ------
    InputError
        When the tags give no focal length, or describe a frame the photo is not an even
        resize of.
    """
    p = Path(photo)
    if size is None:
        from .photo import photo_size

        size = photo_size(p)
        if size is None:
            raise InputError(f"{p}: its size cannot be read from its header; give --camera")
    if tags is None:
        tags = read_camera_tags(p)
    s = _tagged_frame(tags, size, p)
    found = _from_dji(tags, size, s, p) or _from_exif(tags, size, s, p)
    if found is None:
        from .photo import _refuse_rpc_image

        _refuse_rpc_image(p)  # a satellite image has no focal length to find: say what it is
        f_mm = _number(tags.get("FocalLength"))
        held = (
            f"a focal length ({f_mm:g} mm) but not the sensor's size to turn it into pixels "
            "(EXIF FocalPlaneXResolution, or FocalLengthIn35mmFilm)"
            if f_mm is not None and f_mm > 0
            else "no focal length (EXIF FocalLength with FocalPlaneXResolution, "
            "FocalLengthIn35mmFilm, or DJI's calibration)"
        )
        raise InputError(
            f"{p}: no camera file given and the photo's tags hold {held}: give --camera "
            "CAMERA.json (focal_mm with sensor_size_mm, or focal_px)"
        )
    return found


def tag_camera_note(photo: str | Path, tc: TagCamera, sigma: tuple[float, ...]) -> str:
    """The warning of a solve whose camera came from the photo's tags: which tags, the
    camera, and the interior sigma (:attr:`TagCamera.interior_sigma`) its std includes."""
    c = tc.camera
    aspect = f", aspect {100 * sigma[2]:.2g} %" if len(sigma) > 2 and sigma[2] > 0 else ""
    return (
        f"{photo}: no camera file given: the camera is from the photo's {tc.source} "
        f"(focal {c.fx:.2f} x {c.fy:.2f} px, principal point {c.pp[0]:.1f}, {c.pp[1]:.1f} px); "
        f"the std includes its uncertainty, focal {100 * sigma[0]:.2g} %{aspect} and principal "
        f"point {sigma[1]:.2g} px; give --camera for a calibration of your own"
    )
