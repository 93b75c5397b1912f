"""Read camera (interior orientation) files in the formats users already have.

:func:`read_camera` detects the format by the file's *content* (never its extension) and
converts it to a :class:`georeg.Camera`: focal length in pixels, principal point in georeg's
pixel convention (``(0, 0)`` is the **centre** of the top-left pixel, ``docs/conventions.md``)
and Brown-Conrady distortion in OpenCV's form on normalized coordinates
(:class:`georeg.Distortion`: ``k1, k2, k3`` radial, ``p1, p2`` tangential).

Accepted formats
----------------
1. **georeg camera JSON** (``docs/formats.md``): ``focal_px``, or ``focal_mm`` with
   ``pixel_size_mm`` (alias ``pixel_mm``) or ``sensor_size_mm`` (``[w, h]`` mm, pixel pitch =
   sensor / ``size``).
2. **Orthority interior parameters**, YAML or JSON: a mapping camera id -> ``{type, im_size,
   focal_len, sensor_size, cx, cy, k1, ...}`` (also Orthority's legacy single-camera layout).
3. **OpenSfM / OpenDroneMap** ``cameras.json`` (id -> ``{projection_type, width, height,
   focal | focal_x, focal_y, c_x, c_y, k1, ...}``) and OpenSfM ``reconstruction.json`` (a list
   of reconstructions, each with a ``cameras`` block).
4. **COLMAP** ``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]`` per line.
5. **OpenCV calibration files** (``cv::FileStorage`` YAML, XML or JSON, as written by OpenCV's
   calibration samples and most calibration scripts; also ROS ``camera_info`` YAML): the camera
   matrix ``camera_matrix`` (``cameraMatrix``, ``K``, ``camera_intrinsics``), the distortion
   ``distortion_coefficients`` (``dist_coeffs``, ``distCoeffs``, ``D``) and ``image_width``,
   ``image_height`` (or ``image_size``).
6. **Agisoft Metashape / PhotoScan** camera calibration XML (Tools > Camera Calibration >
   Export: ``<calibration>`` with ``f, cx, cy, b1, b2, k1..k4, p1, p2``), and the sensors of a
   Metashape cameras export or project ``doc.xml`` (``<document>``).

The conversions follow each format's documented definitions; the formulas are in the
docstrings of the private converters below and in ``docs/formats.md``.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ._jsonfile import json_error, json_kind, parse_json
from ._textfile import read_text
from .camera import Camera, Distortion, _check_json_types, _is_number, _shown
from .errors import InputError

if TYPE_CHECKING:
    from .scan import FilmCamera

__all__ = [
    "read_camera",
    "read_film_camera",
    "is_film_camera",
    "camera_from_dict",
    "ACCEPTED_FORMATS",
]

ACCEPTED_FORMATS = (
    "georeg camera JSON",
    "Orthority interior parameters (YAML or JSON)",
    "OpenSfM/OpenDroneMap cameras.json or reconstruction.json",
    "COLMAP cameras.txt",
    "OpenCV calibration YAML/XML/JSON (cv::FileStorage)",
    "Agisoft Metashape calibration XML",
)
_T = TypeVar("_T")
_ACCEPTED = "accepted: " + ", ".join(ACCEPTED_FORMATS) + " (docs/formats.md)"

# Orthority's normalised focal length (focal / max sensor dimension) above which it is more
# likely a focal length in mm given without sensor_size (5 is an 11 deg field of view).
_ORTHORITY_NORMALISED_FOCAL_WARN = 5.0

# Relative disagreement tolerated between two fields that state the same quantity.
_CONSISTENCY_RTOL = 5e-3


def read_camera(
    path: str | Path,
    name: str | int | None = None,
    *,
    size: tuple[int, int] | Callable[[], tuple[int, int] | None] | None = None,
) -> Camera:
    """Read a camera file in any accepted format, detected by content.

    Parameters
    ----------
    path : str or Path
        The camera file: georeg camera JSON, Orthority interior parameters (YAML or JSON),
        OpenSfM / OpenDroneMap ``cameras.json`` or ``reconstruction.json``, COLMAP
        ``cameras.txt``, an OpenCV calibration file (``cv::FileStorage`` YAML, XML or JSON;
        ROS ``camera_info`` YAML) or an Agisoft Metashape calibration XML (or the sensors of
        a Metashape cameras export / ``doc.xml``) (see ``docs/formats.md``).
    name : str or int, optional
        Which camera of a file holding several (the Orthority / OpenSfM camera id, the COLMAP
        ``CAMERA_ID``, the Metashape sensor label or id); OpenSfM ids match with or without
        their ``"v2 "`` prefix. Not needed when the file holds one camera; ignored for
        georeg camera JSON, OpenCV and Metashape calibration files (one unnamed camera).
    size : (int, int), or a callable returning it, optional
        The photo's (width, height): without ``name``, a file of several cameras gives the
        one camera of that image size (a rig's or a project's cameras differ in size); an
        OpenCV or Metashape calibration without its image size takes this one. A callable
        (reading the photo's header) is called only for such files, so that the camera's
        own errors come first.

    Returns
    -------
    Camera
        Focal length in pixels, principal point in pixels with ``(0, 0)`` at the centre of the
        top-left pixel, ``size`` (width, height) in pixels and Brown-Conrady distortion
        (dimensionless, on normalized coordinates).

    Raises
    ------
    InputError
        A one-line message naming the file, the camera and the field: unreadable or unknown
        content (the message lists the accepted formats), a missing or invalid field, a model
        georeg cannot represent (fisheye, rational or thin-prism terms, skew, Metashape's
        ``k4``, ``p3``, ``p4``), several cameras and no ``name`` (the message lists the
        names), an OpenCV or Metashape calibration without image size and no ``size``, or a
        focal length giving a field of view no frame camera has (more than
        :data:`georeg.camera.FOV_ERROR_DEG`, usually a focal length in mm given in pixels).

    Warns
    -----
    FieldOfViewWarning
        Field of view wider than :data:`georeg.camera.FOV_WARN_DEG` (possible but unusual).
    UserWarning
        Ambiguities of the source format (e.g. an Orthority focal length without
        ``sensor_size`` that looks like millimetres, an OpenCV distortion of 4 coefficients,
        which ``cv::fisheye`` writes too).
    """
    if not isinstance(path, str | os.PathLike):  # Path(d): "expected str, bytes or os.PathLike"
        how = (
            " (a camera JSON mapping: georeg.Camera.from_dict(d))"
            if isinstance(path, Mapping)
            else ""
        )
        raise InputError(
            f"read_camera: path must be a camera file's path, got a {type(path).__name__}{how}"
        )
    p = Path(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            camera = _read(p, None if name is None else str(name), size)
        except _SeveralCameras as e:
            wh = size() if callable(size) else size
            if wh is None:
                raise
            camera = _of_size(p, e.ids, (int(wh[0]), int(wh[1])), str(e))
    for w in caught:
        warnings.warn(w.message, w.category, stacklevel=2)
    return camera


#: ``read_camera``'s ``size``: the photo's (width, height), or a callable reading it.
_Size = tuple[int, int] | Callable[[], tuple[int, int] | None] | None


class _SeveralCameras(InputError):
    """A multi-camera file read without a name (``ids``: its cameras)."""

    def __init__(self, message: str, ids: list[str]) -> None:
        super().__init__(message)
        self.ids = ids


def _of_size(p: Path, ids: list[str], size: tuple[int, int], several: str) -> Camera:
    """The one camera of ``ids`` whose image is ``size`` (the photo's), else the error of
    ``several`` saying how many have that size."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the camera taken warns again below, alone
        fits = [i for i in ids if _read(p, i).size == size]
    if len(fits) == 1:
        return _read(p, fits[0])
    how = "none" if not fits else f"{len(fits)} ({', '.join(map(repr, fits))})"
    msg = f"{several}; {how} of them has the photo's size {size[0]} x {size[1]}"
    # Still several: a caller that knows the photo's camera by name (an exterior file's
    # camera column) can pick it.
    raise _SeveralCameras(msg, fits) if fits else InputError(msg)


# -- reading and detection ----------------------------------------------------------------


def _read(p: Path, name: str | None, size: _Size = None) -> Camera:
    try:
        text = read_text(p, "camera file")
    except InputError as e:
        if "binary" not in str(e):
            raise
        raise InputError(
            f"{e} (COLMAP's binary cameras.bin is not read: convert it with 'colmap "
            f"model_converter --output_type TXT'); {_ACCEPTED}"
        ) from None
    body = text.strip()
    if not body:
        raise InputError(
            f"{p}: empty camera file: not valid JSON, YAML or COLMAP text; {_ACCEPTED}"
        )
    from ._filekind import what_bytes_are

    what = what_bytes_are(body[:512].encode("utf-8", "replace"))
    if what is not None:  # a Git LFS pointer, an HTML page
        raise InputError(f"{p}: not a camera file but {what}")
    if body[0] == "<":
        return _xml_camera(body, p, name, size)
    if body.startswith("%YAML") and (body.startswith("%YAML:") or "!!opencv-" in body):
        # OpenCV's FileStorage YAML: '%YAML:1.0' (OpenCV 4) is no YAML directive PyYAML
        # reads, nor is the '!!opencv-matrix' tag; OpenCV's own reader reads both.
        return _opencv_camera(_filestorage(body, p), p, size)
    if body[0] in "{[":
        try:
            data = json.loads(body)
        except json.JSONDecodeError as e:
            data = _yaml_or_none(body)  # YAML flow style, e.g. {a: 1}, is not JSON
            if data is None:
                raise InputError(f"{p}: {json_error(e, body)}") from None
        except (RecursionError, ValueError):  # nested too deeply, a number of 4300+ digits
            parse_json(body, p)  # raises the InputError that says which
            raise
        return _from_data(data, p, name, size)
    colmap = _colmap_lines(text, p)
    if colmap is not None:
        return _colmap_camera(colmap, p, name)
    import yaml  # here: most camera files are JSON, and PyYAML's import is ~50 ms

    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise InputError(f"{p}: not usable YAML (nested too deeply)") from None
    except ValueError as e:  # a number of 4300+ digits
        raise InputError(f"{p}: not usable YAML ({str(e).split(';')[0]})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(e, "problem", None) or "syntax error"
        raise InputError(
            f"{p}: not valid JSON, YAML ({where}{problem}) or COLMAP cameras.txt; {_ACCEPTED}"
        ) from None
    return _from_data(data, p, name, size)


def _yaml_or_none(text: str) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError, ValueError):
        return None


_GEOREG_KEYS = frozenset(
    {
        "focal_px",
        "focal_mm",
        "pixel_mm",
        "pixel_size_mm",
        "sensor_size_mm",
        "principal_point",
        "size",
        "distortion",
    }
)
_ORTHORITY_MARKERS = frozenset({"type", "im_size", "focal_len"})


def _from_data(data: Any, p: Path, name: str | None, size: _Size = None) -> Camera:
    """Dispatch parsed JSON / YAML on its structure."""
    if isinstance(data, list):
        if data and all(isinstance(r, Mapping) and "cameras" in r for r in data):
            return _opensfm_camera(_reconstruction_cameras(data, p), p, name)
        raise InputError(
            f"{p}: expected a JSON object (a camera, or a mapping of camera ids) or an OpenSfM "
            f"reconstruction list, got a list; {_ACCEPTED}"
        )
    if not isinstance(data, Mapping):
        if isinstance(data, str) and _is_pose_table(p):
            raise InputError(f"{p}: {_POSES}")
        raise InputError(
            f"{p}: not a camera file (the content is a {type(data).__name__}, not a mapping); "
            f"{_ACCEPTED}"
        )
    from .approx_geojson import is_orthority_geojson

    if is_orthority_geojson(data):  # its "type" key made it an Orthority camera missing im_size
        raise InputError(f"{p}: Orthority exterior parameters (GeoJSON), {_POSES}")
    if not data:
        raise InputError(f"{p}: empty object: no camera fields; {_ACCEPTED}")
    keys = set(data)
    if not keys & {"focal_px", "focal_mm"} and (
        keys & {"camera_matrix", "cameraMatrix", "camera_intrinsics"} or _matrix_like(data.get("K"))
    ):  # OpenCV FileStorage JSON, ROS camera_info YAML, a script's {"K": [[...]], ...}
        return _opencv_camera(data, p, size)
    if keys & _ORTHORITY_MARKERS and not keys & {"focal_px", "focal_mm"}:
        # Orthority's legacy single-camera layout: the parameters at the top level.
        cam_id = str(data.get("name", "unknown"))
        return _orthority_camera({cam_id: data}, p, name)
    if "fiducials_mm" in keys or keys & _GEOREG_KEYS:
        return camera_from_dict(data, str(p))
    cams = data.get("cameras")
    if isinstance(cams, Mapping) and all(
        isinstance(v, Mapping) and "projection_type" in v for v in cams.values()
    ):  # one OpenSfM reconstruction object rather than the list of them
        return _opensfm_camera(_reconstruction_cameras([data], p), p, name)
    inner = data.get("camera")
    if set(data) == {"camera"} and isinstance(inner, Mapping) and set(inner) & _ORTHORITY_MARKERS:
        # Orthority's legacy config.yaml: {camera: {name, type, im_size, focal_len, ...}}
        return _orthority_camera({str(inner.get("name", "camera")): inner}, p, name)
    if all(isinstance(v, Mapping) for v in data.values()):
        values = list(data.values())
        if all("projection_type" in v for v in values):
            return _opensfm_camera(data, p, name)
        if all(set(v) & _ORTHORITY_MARKERS for v in values):
            return _orthority_camera(data, p, name)
        if any("projection_type" in v for v in values):
            bad = [str(k) for k, v in data.items() if "projection_type" not in v]
            raise InputError(f"{p}: camera(s) {bad} have no 'projection_type' (OpenSfM)")
        if any(set(v) & _ORTHORITY_MARKERS for v in values):
            bad = [str(k) for k, v in data.items() if not set(v) & _ORTHORITY_MARKERS]
            raise InputError(f"{p}: camera(s) {bad} have no 'type' or 'im_size' (Orthority)")
    shown = ", ".join(repr(str(k)) for k in list(data)[:8])
    other = {
        "result": "a RESULT.json",
        "approx": "an APPROX.json (the approximate pose: --approx)",
        "truth": "a truth file of georeg synth (its 'camera' is the camera JSON)",
    }.get(json_kind(data) or "")
    if other:
        raise InputError(f"{p}: this is {other}, not a camera file; {_ACCEPTED}")
    raise InputError(f"{p}: not a recognised camera file (top-level keys {shown}); {_ACCEPTED}")


# A file of poses given as the camera: said, rather than "not a mapping" or a missing field.
_POSES = "a table of camera poses (exterior orientation), not a camera file: give it as --approx"


def _is_pose_table(p: Path) -> bool:
    """Whether ``p`` reads as a table of approximate poses (for the message only)."""
    from .approx import _probing, read_approx_csv

    if _probing[0]:
        return False
    _probing[0] = True
    try:
        return bool(read_approx_csv(p, default_crs="EPSG:4326"))
    except Exception:  # noqa: BLE001 - only a hint for a message
        return False
    finally:
        _probing[0] = False


def _build(where: str, make: Callable[[], _T]) -> _T:
    """Run a converter; its errors and the Camera's warnings are prefixed with ``where``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cam = make()
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
        except (TypeError, ValueError, OverflowError) as e:
            raise InputError(f"{where}: invalid camera field ({e})") from None
    for w in caught:
        warnings.warn(f"{where}: {w.message}", w.category, stacklevel=2)
    return cam


def _select(
    entries: Mapping[str, Any], name: str | None, p: Path, aliases: Mapping[str, str]
) -> str:
    """The id of the camera to read from a multi-camera file."""
    ids = list(entries)
    shown = ", ".join(repr(k) for k in ids[:12]) + (", ..." if len(ids) > 12 else "")
    if name is not None:
        if name in entries:
            return name
        if name in aliases:
            return aliases[name]
        raise InputError(f"{p}: no camera named {name!r}; the file has {shown}")
    if not ids:
        raise InputError(f"{p}: the file holds no camera")
    if len(ids) > 1:
        raise _SeveralCameras(
            f"{p}: {len(ids)} cameras ({shown}): keep only the photo's camera in the file "
            "(from Python: read_camera(path, name=...))",
            [str(i) for i in ids],
        )
    return ids[0]


# -- field helpers --------------------------------------------------------------------------


def _finite_number(v: Any) -> bool:
    """A JSON/YAML number that is a finite float (an int beyond float range is not)."""
    if not _is_number(v):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _number(v: Any, field: str) -> float:
    if not _finite_number(v):
        raise InputError(f"field '{field}' must be a finite number, got {_shown(v)}")
    return float(v)


def _positive(v: Any, field: str) -> float:
    x = _number(v, field)
    if x <= 0:
        raise InputError(f"field '{field}' must be positive, got {v!r}")
    return x


def _pair(v: Any, field: str, single: bool) -> tuple[float, float]:
    """A positive number or ``[x, y]`` pair (``single``: one number stands for both)."""
    if single and _is_number(v):
        x = _positive(v, field)
        return x, x
    if isinstance(v, Sequence) and not isinstance(v, str) and len(v) == 2:
        return _positive(v[0], field), _positive(v[1], field)
    want = "a positive number or [x, y]" if single else "[width, height]"
    raise InputError(f"field '{field}' must be {want}, got {v!r}")


def _image_size(v: Any, field: str) -> tuple[int, int]:
    if (
        isinstance(v, Sequence)
        and not isinstance(v, str)
        and len(v) == 2
        and all(_finite_number(x) and x > 0 and x == int(x) for x in v)
    ):
        return int(v[0]), int(v[1])
    raise InputError(
        f"field '{field}' must be [width, height] in whole pixels > 0, got {_shown(v)}"
    )


def _agree(a: float, b: float) -> bool:
    return abs(a - b) <= _CONSISTENCY_RTOL * max(abs(a), abs(b))


def _snap(xy: tuple[float, float]) -> tuple[float, float]:
    """``(x, x)`` when x and y differ by rounding only (e.g. 120 * 640 / 92.16 and
    120 * 1152 / 165.888), so that square pixels stay one focal length."""
    x, y = xy
    return (x, x) if abs(x - y) <= 1e-12 * max(abs(x), abs(y)) else (x, y)


# -- 1. georeg camera JSON --------------------------------------------------------------------


def camera_from_dict(d: Mapping[str, Any], source: str = "camera") -> Camera:
    """A camera from georeg's camera JSON object (``docs/formats.md``): the one reading of
    that schema, behind :func:`read_camera` and :meth:`georeg.Camera.from_dict`.

    Parameters
    ----------
    d : mapping
        The object: ``focal_px``, or ``focal_mm`` with ``pixel_size_mm`` (alias ``pixel_mm``)
        or ``sensor_size_mm``; ``principal_point``, ``size``, ``distortion``. Numbers must be
        numbers (a string ``"1000"`` is refused); lists may be tuples from Python.
    source : str
        Names the object (a file) at the start of every error.

    Raises
    ------
    InputError
        ``"<source>: ..."`` naming the field: a missing, invalid or inconsistent field, or a
        film camera (``fiducials_mm``: :func:`read_film_camera`).
    """
    if not isinstance(d, Mapping):
        raise InputError(f"{source}: expected a JSON object")
    if "fiducials_mm" in d:
        raise InputError(
            f"{source}: a film camera (it has fiducials_mm): its photo is a scan, whose "
            "interior orientation 'georeg solve' measures first (from Python: read_film_camera "
            "and georeg.scan.rectify_scan)"
        )
    _check_unknown_fields(d, source)
    _check_json_types(d, source)
    return _build(source, lambda: _georeg_camera(d))


#: Fields of other schemas that people put in a georeg camera JSON, and georeg's for them.
_GEOREG_FOR = {
    "focal": "focal_px",
    "focal_length": "focal_px (pixels) or focal_mm",
    "focal_len": "focal_px (pixels) or focal_mm",
    "f": "focal_px",
    "fx": "focal_px",
    "fy": "focal_px",
    "cx": "principal_point",
    "cy": "principal_point",
    "pp": "principal_point",
    "width": "size",
    "height": "size",
    "im_size": "size",
    "image_size": "size",
    "sensor_size": "sensor_size_mm",
    "pixel_size": "pixel_size_mm",
    "k1": "distortion",
    "k2": "distortion",
    "k3": "distortion",
    "p1": "distortion",
    "p2": "distortion",
}


def _check_unknown_fields(d: Mapping[str, Any], source: str) -> None:
    """A field georeg's camera JSON does not have: an error when it is a misspelling of one
    (``principle_point``) or another schema's name for one (``focal_length``, ``cx``), since
    the field it stands for would otherwise be left at its default; else a warning that it is
    not read (a ``name`` or ``notes`` of the user's own)."""
    import difflib

    known = sorted(_GEOREG_KEYS)
    for key in sorted(map(str, set(d) - _GEOREG_KEYS)):
        close = difflib.get_close_matches(key.lower(), known, n=1, cutoff=0.8)
        instead = _GEOREG_FOR.get(key.lower()) or (close[0] if close else None)
        if instead is not None:
            raise InputError(
                f"{source}: unknown field '{key}' (did you mean {instead}? a georeg camera "
                f"JSON has {', '.join(known)}; docs/formats.md)"
            )
        warnings.warn(
            f"{source}: field '{key}' is not a georeg camera field and is not read "
            f"(fields: {', '.join(known)})",
            UserWarning,
            stacklevel=3,
        )


def _named_distortion(v: Any) -> Any:
    """A camera JSON's ``distortion``: an object of named coefficients. A list is taken only
    when it reads the same in georeg's order (k1, k2, k3, p1, p2) and in OpenCV's (k1, k2,
    p1, p2, k3), e.g. ``[k1, k2, 0, 0, 0]``: OpenCV's ``dist`` array copied into the file
    would otherwise have its p1 read as k3 silently."""
    if not isinstance(v, list) or len(v) != 5 or not all(_is_number(x) for x in v):
        return v  # Camera names whatever else is wrong
    if v[2] == v[3] == v[4]:
        return v
    raise InputError(
        f"field 'distortion' is a list {v}: in OpenCV's order (k1, k2, p1, p2, k3) and in "
        "georeg's (k1, k2, k3, p1, p2) it means two different lenses; give the coefficients "
        'by name: {"k1": ..., "k2": ..., "k3": ..., "p1": ..., "p2": ...}'
    )


def _georeg_camera(d: Mapping[str, Any]) -> Camera:
    """georeg's camera JSON (``docs/formats.md``, "CAMERA.json").

    ``focal_px`` (pixels) is used as given; otherwise ``focal_px = focal_mm / pitch`` per axis
    with the pixel pitch (mm) from ``pixel_size_mm`` (alias ``pixel_mm``; a number or
    ``[px, py]``) or ``sensor_size_mm / size`` (``[w, h]`` mm over ``[w, h]`` pixels). Fields
    that state the same quantity twice must agree to 0.5 %. ``principal_point`` is in georeg's
    pixel-centre convention (default: the image centre ``((w - 1) / 2, (h - 1) / 2)``).
    """
    for key, n in (("pixel_size_mm", (0, 2)), ("sensor_size_mm", (2,))):
        v = d.get(key)
        ok = v is None or (_is_number(v) and 0 in n)
        ok = ok or (isinstance(v, list | tuple) and len(v) in n and all(_is_number(x) for x in v))
        if not ok:
            want = "a number or a list of 2 numbers" if 0 in n else "a list of 2 numbers [w, h]"
            raise InputError(f"field '{key}' must be {want}, got {v!r}")
    size = d.get("size")
    pp = d.get("principal_point")
    dist = _named_distortion(d.get("distortion"))
    focal_px = d.get("focal_px")
    has_pitch = any(d.get(k) is not None for k in ("pixel_size_mm", "pixel_mm", "sensor_size_mm"))
    if "focal_mm" not in d or (focal_px is not None and not has_pitch):
        # (a focal_mm next to focal_px but without a pixel pitch is information only)
        if focal_px is None:
            # A misspelt focal field (focal_lenght_px) is too far from any name to be caught
            # as one; it is the likely cause, so it is named.
            unknown = sorted(map(str, set(d) - _GEOREG_KEYS))
            them = ", ".join(f"'{k}'" for k in unknown)
            raise InputError(
                "needs 'focal_px' (pixels), or 'focal_mm' with 'pixel_size_mm' or 'sensor_size_mm'"
                + (f"; it has {them}, not a georeg camera field (misspelt?)" if unknown else "")
            )
        return Camera(focal_px, principal_point=pp, size=size, distortion=dist)

    focal_mm = _positive(d["focal_mm"], "focal_mm")
    pitches: list[tuple[str, tuple[float, float]]] = []
    for key in ("pixel_size_mm", "pixel_mm"):
        if d.get(key) is not None:
            pitches.append((key, _pair(d[key], key, single=True)))
    if d.get("sensor_size_mm") is not None:
        sensor = _pair(d["sensor_size_mm"], "sensor_size_mm", single=False)
        if size is None:
            raise InputError("size is required with sensor_size_mm ([width, height] pixels)")
        w, h = _image_size(size, "size")
        pitches.append(("sensor_size_mm / size", _snap((sensor[0] / w, sensor[1] / h))))
    if not pitches:
        raise InputError(
            "focal_mm needs 'pixel_size_mm' (mm per pixel) or 'sensor_size_mm' "
            "([width, height] mm, with size)"
        )
    if size is None:
        raise InputError("size is required with focal_mm ([width, height] pixels)")
    key0, pitch = pitches[0]
    for key, other in pitches[1:]:
        if not (_agree(pitch[0], other[0]) and _agree(pitch[1], other[1])):
            raise InputError(
                f"{key0} {list(pitch)} and {key} {[round(x, 9) for x in other]} disagree "
                "(mm per pixel); give one"
            )
    try:
        metric = Camera.from_metric(focal_mm, pitch, size, principal_point=pp, distortion=dist)
    except InputError as e:
        if "field of view" not in str(e):
            raise
        # The focal length in pixels came from these fields: "give focal_mm" is no advice.
        narrow = ", narrower than" in str(e)
        fov = re.split(", more than|, narrower than", str(e))[0].removeprefix("focal_px ")
        by_sensor = key0.startswith("sensor")
        if narrow:  # a thousand times too long: metres where mm were meant
            unit = (
                "sensor_size_mm in metres (a sensor is about 5-100 mm wide)"
                if by_sensor
                else f"{key0} in metres (a pixel is about 0.002-0.02 mm)"
            )
            beyond = "narrower than any aerial camera"
        else:
            unit = (
                "sensor_size_mm in pixels or another unit (a sensor is about 5-100 mm wide)"
                if by_sensor
                else f"{key0} in micrometres (a pixel is about 0.002-0.02 mm)"
            )
            beyond = "more than any frame camera"
        raise InputError(
            f"focal_mm {focal_mm:g} / {key0} {[round(x, 9) for x in pitch]} mm = focal_px "
            f"{fov}, {beyond}: is {unit}, or focal_mm in another unit?"
        ) from None
    if focal_px is not None:
        fpx = Camera(focal_px, principal_point=metric.pp)
        if not (_agree(fpx.fx, metric.fx) and _agree(fpx.fy, metric.fy)):
            raise InputError(
                f"focal_px {focal_px} and focal_mm / {key0} = {metric.fx:.6g} px disagree; "
                "give one (is focal_px in mm?)"
            )
    return metric


# -- 2. Orthority interior parameters -----------------------------------------------------

# Orthority frame camera types -> their distortion coefficients (orthority param_io schema).
_ORTHORITY_COEFFS: dict[str, tuple[str, ...]] = {
    "pinhole": (),
    "brown": ("k1", "k2", "p1", "p2", "k3"),
    "opencv": (
        "k1",
        "k2",
        "p1",
        "p2",
        "k3",
        "k4",
        "k5",
        "k6",
        "s1",
        "s2",
        "s3",
        "s4",
        "tx",
        "ty",
        "t1",
        "t2",
    ),  # fmt: skip
    "fisheye": ("k1", "k2", "k3", "k4"),
}
_ORTHORITY_COMMON = frozenset({"type", "im_size", "focal_len", "sensor_size", "cx", "cy", "name"})


def _orthority_camera(entries: Mapping[Any, Any], p: Path, name: str | None) -> Camera:
    """One camera of an Orthority interior parameter file.

    Definitions (Orthority docs, "Orthority interior parameters",
    https://orthority.readthedocs.io/en/latest/file_formats/oty_int.html, and
    ``orthority.camera.FrameCamera._get_intrinsic``):

    - ``im_size`` = ``[w, h]`` pixels.
    - ``focal_len`` (one value or ``[fx, fy]``) has the units of ``sensor_size``
      (``[w, h]``): ``f_px = focal_len * im_size / sensor_size`` per axis. Without
      ``sensor_size`` pixels are square and ``focal_len`` is normalised by the sensor's
      largest dimension, ``f_px = focal_len * max(w, h)`` (the documented definition, which
      OpenSfM's focal also follows; Orthority's code multiplies by ``w`` instead, which differs
      only for portrait images: a warning says so).
    - ``cx, cy``: principal point offset from the image centre in OpenSfM normalised image
      coordinates (divided by ``max(w, h)``), so ``pp = ((w - 1) / 2 + cx max(w, h),
      (h - 1) / 2 + cy max(w, h))``. Orthority's pixel origin is the centre of the top-left
      pixel ("Coordinate systems" page), as georeg's: no half-pixel shift.
    - ``pinhole``: no distortion; ``brown`` (``k1, k2, p1, p2, k3``) is OpenCV's
      Brown-Conrady on normalised camera coordinates, exactly :class:`Distortion`;
      ``opencv`` is OpenCV's general model, accepted when its rational (``k4..k6``),
      thin-prism (``s1..s4``) and tilt (``tx, ty``) terms are zero; ``fisheye`` is refused.
    """
    entries = {str(k): v for k, v in entries.items()}
    cam_id = _select(entries, name, p, {})
    where = f"{p}: camera {cam_id!r}"
    d = entries[cam_id]
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: expected a mapping of parameters, got {d!r}")
    return _build(where, lambda: _orthority_params(d))


def _orthority_params(d: Mapping[str, Any]) -> Camera:
    if "rpc" in d or str(d.get("type", "")).lower() == "rpc":
        # Orthority's RPC camera (a satellite image's rational polynomial model) has no focal
        # length nor pose: "field 'type' is missing" would send the user after the wrong fix.
        raise InputError(
            "Orthority RPC parameters (a satellite pushbroom image's rational polynomial "
            "model), not a frame camera: georeg solves frame-camera poses only; orthorectify "
            "the image with its RPCs (Orthority's oty rpc, gdalwarp -rpc)"
        )
    for key in ("type", "im_size", "focal_len"):
        if key not in d:
            raise InputError(f"Orthority field '{key}' is missing")
    typ = str(d["type"]).lower()
    if typ == "fisheye":
        raise InputError(
            "Orthority type 'fisheye' cannot be represented by georeg's pinhole + "
            "Brown-Conrady camera (it needs a fisheye projection); undistort the images "
            "(e.g. Orthority's --no-distort) and give a pinhole camera"
        )
    if typ not in _ORTHORITY_COEFFS:
        raise InputError(
            f"unknown Orthority type {d['type']!r} (frame types: pinhole, brown, opencv, fisheye)"
        )
    unknown = set(d) - _ORTHORITY_COMMON - set(_ORTHORITY_COEFFS[typ])
    if unknown:
        raise InputError(f"unsupported parameter(s) {sorted(unknown)} for type '{typ}'")
    w, h = _image_size(d["im_size"], "im_size")
    s = max(w, h)
    fx, fy = _pair(d["focal_len"], "focal_len", single=True)
    if d.get("sensor_size") is not None:
        sw, sh = _pair(d["sensor_size"], "sensor_size", single=False)
        focal = _snap((fx * w / sw, fy * h / sh))
    else:
        focal = (fx * s, fy * s)
        if max(fx, fy) > _ORTHORITY_NORMALISED_FOCAL_WARN:
            warnings.warn(
                f"focal_len {d['focal_len']} without sensor_size is read as normalised by the "
                f"largest image dimension (focal_px {focal[0]:g}); if it is in mm give "
                "sensor_size in mm",
                UserWarning,
                stacklevel=2,
            )
        elif h > w:
            warnings.warn(
                f"portrait image {w} x {h} without sensor_size: focal_len is read as normalised "
                f"by the largest dimension {h} (Orthority's documentation; Orthority's code uses "
                f"the width {w}); give sensor_size to remove the ambiguity",
                UserWarning,
                stacklevel=2,
            )
    cx = _number(d.get("cx", 0.0), "cx")
    cy = _number(d.get("cy", 0.0), "cy")
    pp = ((w - 1) / 2.0 + cx * s, (h - 1) / 2.0 + cy * s)
    coef = {k: _number(d[k], k) for k in _ORTHORITY_COEFFS[typ] if d.get(k) is not None}
    extra = {k: v for k, v in coef.items() if k not in ("k1", "k2", "k3", "p1", "p2") and v}
    if extra:
        raise InputError(
            f"OpenCV rational / thin-prism / tilt coefficient(s) {extra} cannot be represented "
            "by georeg's Brown-Conrady (k1, k2, k3, p1, p2); refit with those terms zero"
        )
    dist = Distortion(**{k: v for k, v in coef.items() if k in ("k1", "k2", "k3", "p1", "p2")})
    return Camera(focal, principal_point=pp, size=(w, h), distortion=dist)


# -- 3. OpenSfM / OpenDroneMap ------------------------------------------------------------

# OpenSfM projection types georeg represents -> their distortion coefficients (OpenSfM
# opensfm/io.py camera_from_json; "Geometric Models" page).
_OPENSFM_COEFFS: dict[str, tuple[str, ...]] = {
    "perspective": ("k1", "k2"),
    "simple_radial": ("k1",),
    "radial": ("k1", "k2"),
    "brown": ("k1", "k2", "k3", "p1", "p2"),
}
_OPENSFM_COMMON = frozenset(
    {"projection_type", "width", "height", "focal", "focal_x", "focal_y", "c_x", "c_y"}
)


def _reconstruction_cameras(recs: Sequence[Mapping[str, Any]], p: Path) -> dict[str, Any]:
    """The ``cameras`` of an OpenSfM reconstruction list (the first, largest, wins)."""
    out: dict[str, Any] = {}
    for i, rec in enumerate(recs):
        cams = rec["cameras"]
        if not isinstance(cams, Mapping):
            raise InputError(f"{p}: reconstruction {i}: 'cameras' must be a mapping of ids")
        for k, v in cams.items():
            if k not in out:
                out[k] = v
            elif out[k] != v:
                warnings.warn(
                    f"{p}: camera {k!r} differs between reconstructions; using the first",
                    UserWarning,
                    stacklevel=2,
                )
    return out


def _opensfm_camera(entries: Mapping[Any, Any], p: Path, name: str | None) -> Camera:
    """One camera of an OpenSfM / OpenDroneMap ``cameras.json`` or ``reconstruction.json``.

    Definitions (OpenSfM docs, "Geometric Models", https://opensfm.org/docs/geometry.html):

    - Normalised image coordinates have the origin at the image centre and are divided by
      the larger image dimension ``s = max(width, height)``; OpenSfM pixel coordinates have
      ``(0, 0)`` at the centre of the top-left pixel (as georeg) and are
      ``s * normalised + ((w - 1) / 2, (h - 1) / 2)``.
    - So ``fx_px = focal_x * s``, ``fy_px = focal_y * s`` (``focal`` for both when single),
      ``pp = ((w - 1) / 2 + c_x * s, (h - 1) / 2 + c_y * s)`` (``c_x, c_y`` default 0).
    - ``perspective``: ``1 + k1 r^2 + k2 r^4`` radial; ``simple_radial`` (``k1``) and
      ``radial`` (``k1, k2``) the same with ``focal_x, focal_y, c_x, c_y``; ``brown``:
      ``k1, k2, k3`` radial and ``p1, p2`` tangential in OpenCV's form (OpenSfM
      ``DistoBrown``). All are :class:`Distortion` with the missing terms zero. Fisheye,
      spherical and dual projections are refused. ``*_prior`` keys (priors, not estimates)
      are ignored.
    """
    entries = {str(k): v for k, v in entries.items()}
    aliases = {k.removeprefix("v2 "): k for k in entries if k.startswith("v2 ")}
    cam_id = _select(entries, name, p, aliases)
    where = f"{p}: camera {cam_id!r}"
    d = entries[cam_id]
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: expected a mapping of parameters, got {d!r}")
    return _build(where, lambda: _opensfm_params(d))


def _opensfm_params(d: Mapping[str, Any]) -> Camera:
    d = {k: v for k, v in d.items() if not str(k).endswith("_prior")}
    for key in ("projection_type", "width", "height"):
        if key not in d:
            raise InputError(f"OpenSfM field '{key}' is missing")
    typ = str(d["projection_type"]).lower()
    if typ not in _OPENSFM_COEFFS:
        kind = "fisheye" if "fisheye" in typ else typ
        raise InputError(
            f"OpenSfM projection_type {d['projection_type']!r} ({kind}) cannot be represented "
            "by georeg's pinhole + Brown-Conrady camera (accepted: perspective, simple_radial, "
            "radial, brown); undistort the images (opensfm undistort) and use the "
            "perspective camera it writes"
        )
    unknown = set(d) - _OPENSFM_COMMON - set(_OPENSFM_COEFFS[typ])
    if unknown:
        raise InputError(f"unsupported parameter(s) {sorted(unknown)} for '{typ}'")
    w, h = _image_size([d["width"], d["height"]], "width, height")
    s = max(w, h)
    if d.get("focal") is not None:
        fx = fy = _positive(d["focal"], "focal")
    elif d.get("focal_x") is not None and d.get("focal_y") is not None:
        fx, fy = _positive(d["focal_x"], "focal_x"), _positive(d["focal_y"], "focal_y")
    else:
        raise InputError("OpenSfM field 'focal' (or 'focal_x' and 'focal_y') is missing")
    cx = _number(d.get("c_x", 0.0), "c_x")
    cy = _number(d.get("c_y", 0.0), "c_y")
    coef = {k: _number(d[k], k) for k in _OPENSFM_COEFFS[typ] if d.get(k) is not None}
    return Camera(
        (fx * s, fy * s),
        principal_point=((w - 1) / 2.0 + cx * s, (h - 1) / 2.0 + cy * s),
        size=(w, h),
        distortion=Distortion(**coef),
    )


# -- 4. COLMAP cameras.txt ------------------------------------------------------------------

# COLMAP camera models georeg represents -> parameter names in file order (COLMAP
# src/colmap/sensor/models.h, "Camera Models" page).
_COLMAP_PARAMS: dict[str, tuple[str, ...]] = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "FULL_OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
}
_COLMAP_LINE = re.compile(r"\d+\s+[A-Z][A-Z0-9_]*\s+\d+\s+\d+(\s+\S+)*")
_COLMAP_OTHER_FILES = {
    "# Image list": "images.txt",
    "# 3D point list": "points3D.txt",
    "# Rig calib list": "rigs.txt",
    "# Frame list": "frames.txt",
}


def _colmap_lines(text: str, p: Path) -> list[tuple[int, list[str]]] | None:
    """The data lines ``(line number, tokens)`` of a COLMAP cameras.txt, or ``None`` when the
    text is not one (detected on the first data line, or the header comment)."""
    data: list[tuple[int, list[str]]] = []
    header = False
    for i, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            header = header or "CAMERA_ID" in line or line.startswith("# Camera list")
            for start, other in _COLMAP_OTHER_FILES.items():
                if not data and line.startswith(start):
                    raise InputError(
                        f"{p}: this is COLMAP's {other}; the camera intrinsics are in "
                        "cameras.txt next to it"
                    )
            continue
        if not data and not header and not _COLMAP_LINE.fullmatch(line):
            return None
        data.append((i, line.split()))
    return data if (data or header) else None


def _colmap_camera(lines: list[tuple[int, list[str]]], p: Path, name: str | None) -> Camera:
    """One camera of a COLMAP ``cameras.txt``.

    Definitions (COLMAP docs, "Output Format" / cameras.txt,
    https://colmap.github.io/format.html; parameters and distortion in
    ``src/colmap/sensor/models.h``):

    - One line per camera: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]``; focal lengths and the
      principal point in pixels.
    - **Pixel origin**: COLMAP puts ``(0, 0)`` at the top-left *corner* of the image, the
      centre of the top-left pixel being ``(0.5, 0.5)`` (COLMAP docs, "Database Format",
      keypoints). georeg's ``(0, 0)`` is that pixel's centre, so
      ``principal_point = (cx - 0.5, cy - 0.5)``.
    - ``SIMPLE_PINHOLE f cx cy``, ``PINHOLE fx fy cx cy``: no distortion;
      ``SIMPLE_RADIAL f cx cy k``: radial ``1 + k r^2``; ``RADIAL f cx cy k1 k2``:
      ``1 + k1 r^2 + k2 r^4``; ``OPENCV fx fy cx cy k1 k2 p1 p2`` and
      ``FULL_OPENCV ... k1 k2 p1 p2 k3 k4 k5 k6``: OpenCV's model on normalised coordinates,
      exactly :class:`Distortion` when FULL_OPENCV's rational denominator ``k4..k6`` is zero
      (refused otherwise). Fisheye, FOV, thin-prism, division and spherical models are
      refused.
    """
    entries: dict[str, tuple[int, list[str]]] = {}
    for lineno, tokens in lines:
        if len(tokens) < 4 or not tokens[0].isdigit():
            raise InputError(
                f"{p}: line {lineno}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]' "
                "(COLMAP cameras.txt)"
            )
        if tokens[0] in entries:
            raise InputError(f"{p}: line {lineno}: camera {tokens[0]} is defined twice")
        entries[tokens[0]] = (lineno, tokens)
    cam_id = _select(entries, name, p, {})
    lineno, tokens = entries[cam_id]
    where = f"{p}: line {lineno}: camera {cam_id}"
    return _build(where, lambda: _colmap_params(tokens))


def _colmap_params(tokens: list[str]) -> Camera:
    model = tokens[1]
    if model not in _COLMAP_PARAMS:
        raise InputError(
            f"COLMAP model {model} cannot be represented by georeg's pinhole + Brown-Conrady "
            f"camera (accepted: {', '.join(_COLMAP_PARAMS)}); undistort the images "
            "(colmap image_undistorter) and use the PINHOLE camera it writes"
        )
    try:
        w, h = int(tokens[2]), int(tokens[3])
    except ValueError:
        raise InputError(f"WIDTH HEIGHT must be whole pixels, got {tokens[2:4]}") from None
    w, h = _image_size([w, h], "WIDTH HEIGHT")
    names = _COLMAP_PARAMS[model]
    if len(tokens) - 4 != len(names):
        raise InputError(
            f"COLMAP {model} has {len(names)} parameters ({' '.join(names)}), got {len(tokens) - 4}"
        )
    try:
        v = dict(zip(names, (float(t) for t in tokens[4:]), strict=True))
    except ValueError:
        raise InputError(f"COLMAP {model} parameters must be numbers, got {tokens[4:]}") from None
    rational = {k: v[k] for k in ("k4", "k5", "k6") if v.get(k)}
    if rational:
        raise InputError(
            f"FULL_OPENCV rational coefficient(s) {rational} cannot be represented by georeg's "
            "Brown-Conrady (k1, k2, k3, p1, p2); refit with OPENCV or k4 = k5 = k6 = 0"
        )
    focal = (v["f"], v["f"]) if "f" in v else (v["fx"], v["fy"])
    coef = {k: v[k] for k in ("k1", "k2", "k3", "p1", "p2") if k in v}
    if "k" in v:
        coef["k1"] = v["k"]
    return Camera(
        focal,
        principal_point=(v["cx"] - 0.5, v["cy"] - 0.5),
        size=(w, h),
        distortion=Distortion(**coef),
    )


# -- 5. OpenCV calibration files (cv::FileStorage YAML / XML / JSON) -----------------------

# Where calibration scripts put each quantity (OpenCV's samples/cpp/calibration.cpp and the
# calib3d tutorial write camera_matrix, distortion_coefficients, image_width, image_height).
_CV_MATRIX_KEYS = ("camera_matrix", "cameraMatrix", "K", "camera_intrinsics")
_CV_DIST_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D")
_CV_SIZE_KEYS = ("image_size", "imageSize")
# OpenCV's distCoeffs order (calib3d "Camera Calibration and 3D Reconstruction").
_CV_DIST_NAMES = (
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tauX", "tauY",
)  # fmt: skip
_CV_DIST_LENGTHS = (0, 4, 5, 8, 12, 14)
# Keys whose text names the model (ROS camera_info's distortion_model, scripts' own).
_CV_MODEL_KEYS = ("distortion_model", "model", "camera_model", "camera_type", "projection")
_CV_FISHEYE_WORDS = ("fisheye", "equidistant", "kannala", "omnidir")
# Skew (K[0][1], Metashape's b2) moving no pixel by more than this is dropped: georeg's camera
# has none, and OpenCV's calibrateCamera never fits it.
_SKEW_TOL_PX = 0.01


def _filestorage(text: str, p: Path) -> dict[str, Any]:
    """The top-level nodes of an OpenCV FileStorage text that a camera is read from, read by
    OpenCV's own reader (``cv2.FileStorage`` from memory: the text is georeg's, decoded as
    every camera file is), as Python values; ``"__keys__"``: every top-level key."""
    import cv2

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as e:  # a parse error comes as SystemError from cv2.error
        msg = str(e.__cause__ or e)
        m = re.search(r"\((\d+)\): ([^'\n]*)'?\s*$", msg)
        why = f"line {m.group(1)}: {m.group(2)}" if m else msg.strip().splitlines()[-1]
        raise InputError(f"{p}: not a valid OpenCV FileStorage file ({why})") from None
    try:
        root = fs.root()
        if not fs.isOpened() or not root.isMap():
            raise InputError(f"{p}: an OpenCV FileStorage file holding no camera (it is empty)")
        keys = [str(k) for k in root.keys()]
        wanted = set(_CV_MATRIX_KEYS + _CV_DIST_KEYS + _CV_SIZE_KEYS + _CV_MODEL_KEYS)
        wanted |= {"image_width", "image_height"}
        # Only these nodes: a calibration file also holds every view's image points.
        out: dict[str, Any] = {
            k: _fs_value(root.getNode(k)) for k in keys if k in wanted or "fisheye" in k.lower()
        }
    finally:
        fs.release()
    out["__keys__"] = keys
    return out


def _fs_value(node: Any, depth: int = 0) -> Any:
    """A FileNode as a Python value: numbers, text, lists, dicts; a matrix (``rows``,
    ``cols``, ``dt``, ``data``) as OpenCV reads it, a float array, or as its fields when
    OpenCV cannot (its data not numbers, or not rows x cols of them: named later)."""
    import cv2

    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.isString():
        return str(node.string())
    if depth > 4:  # no camera field is nested deeper
        return None
    if node.isSeq():
        return [_fs_value(node.at(i), depth + 1) for i in range(node.size())]
    if node.isMap():
        keys = [str(k) for k in node.keys()]
        if {"rows", "cols", "data"} <= set(keys):
            try:
                return np.asarray(node.mat(), dtype=float)
            except (cv2.error, SystemError, TypeError):
                pass
        return {k: _fs_value(node.getNode(k), depth + 1) for k in keys}
    return None


def _matrix_like(v: Any) -> bool:
    """Whether ``v`` is a matrix as camera files hold one: an array, OpenCV's ``{rows, cols,
    data}`` mapping (FileStorage JSON, ROS), or a list of numbers or of rows of them."""
    if isinstance(v, np.ndarray):
        return True
    if isinstance(v, Mapping):
        return "data" in v and ("rows" in v or "cols" in v)
    if isinstance(v, list) and v:
        return all(_is_number(x) for x in v) or all(
            isinstance(r, list) and r and all(_is_number(x) for x in r) for r in v
        )
    return False


def _cv_matrix(v: Any, field: str) -> NDArray[np.float64]:
    """``v`` (see :func:`_matrix_like`) as a 2-D float array; a flat list is one row."""
    if isinstance(v, Mapping) and "data" in v:
        rows, cols, data = v.get("rows"), v.get("cols"), v["data"]
        if not (isinstance(rows, int) and isinstance(cols, int) and rows >= 0 and cols >= 0):
            raise InputError(f"field '{field}': rows and cols must be whole numbers")
        if not isinstance(data, list) or not all(_finite_number(x) for x in data):
            raise InputError(f"field '{field}': data must be finite numbers, got {_shown(data)}")
        if len(data) != rows * cols:
            raise InputError(
                f"field '{field}': data holds {len(data)} numbers, not rows x cols = "
                f"{rows} x {cols}"
            )
        return np.array(data, dtype=float).reshape(rows, cols)
    if isinstance(v, np.ndarray):
        a = v.astype(float)
    elif _matrix_like(v):
        if any(isinstance(r, list) for r in v) and len({len(r) for r in v}) != 1:
            raise InputError(f"field '{field}': rows of different lengths, got {_shown(v)}")
        a = np.array(v, dtype=float)
    else:
        raise InputError(
            f"field '{field}' must be a matrix (an !!opencv-matrix, {{rows, cols, data}} or a "
            f"list of rows of numbers), got {_shown(v)}"
        )
    a = np.atleast_2d(a)
    if a.ndim != 2 or not np.all(np.isfinite(a)):
        shown = _shown(a.tolist())  # an array's repr is several lines
        raise InputError(f"field '{field}' must be a matrix of finite numbers, got {shown}")
    return a


def _first_key(d: Mapping[str, Any], keys: Sequence[str]) -> str | None:
    return next((k for k in keys if k in d), None)


def _opencv_camera(d: Mapping[str, Any], p: Path, size: _Size) -> Camera:
    """The camera of an OpenCV calibration file: ``cv::FileStorage`` YAML (``%YAML:1.0``,
    ``!!opencv-matrix``), XML (``<opencv_storage>``) or JSON, ROS ``camera_info`` YAML, or
    a script's JSON / YAML with the same keys.

    Definitions (OpenCV docs, calib3d "Camera Calibration and 3D Reconstruction"):

    - ``camera_matrix`` (aliases ``cameraMatrix``, ``K``, ``camera_intrinsics``) is
      ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels: ``focal_px = (fx, fy)``,
      ``principal_point = (cx, cy)`` as they are. **Pixel origin**: OpenCV puts ``(0, 0)``
      at the *centre* of the top-left pixel, as georeg does, so there is no half-pixel
      shift. OpenCV's docs state no convention in one place (opencv/opencv issue #10130,
      still open), but its calibration code does: ``calibrateCamera`` starts from the
      principal point ``((w - 1) / 2, (h - 1) / 2)`` (``initIntrinsicParams2D``), and
      ``getDefaultNewCameraMatrix(..., centerPrincipalPoint=true)`` puts it there, the image
      centre when pixel centres are integers; ``remap`` and ``cornerSubPix`` (the corners a
      calibration is fitted to) address pixel centres by integer coordinates too.
    - Skew ``s`` is not in georeg's camera: refused when it moves a pixel at the image edge
      by more than :data:`_SKEW_TOL_PX` (``|s| (h / 2) / fy``), else dropped
      (``calibrateCamera`` never fits it).
    - ``distortion_coefficients`` (``dist_coeffs``, ``distCoeffs``, ``D``), a 1 x n or
      n x 1 vector in OpenCV's order ``(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3,
      s4[, tauX, tauY]]]])``: on normalised coordinates ``x = X / Z, y = Y / Z``,
      ``x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` and
      ``y' = y (...) + p1 (r^2 + 2 y^2) + 2 p2 x y`` when the rational (``k4..k6``),
      thin-prism (``s1..s4``) and tilt (``tauX, tauY``) terms are zero, which is
      :class:`Distortion` exactly; any of them nonzero is refused. No distortion key at
      all is no distortion.
    - ``image_width``, ``image_height`` (or ``image_size`` / ``imageSize`` ``[w, h]``);
      without them the size is the photo's (``read_camera``'s ``size``), else an error.
    - **Fisheye** (``cv::fisheye``: ``k1..k4`` on the angle ``theta``, a 4-vector) is refused
      when the file says so: ``fisheye_model: 1`` (OpenCV's calibration tutorial writes it)
      or a model name such as ROS's ``distortion_model: equidistant``. Otherwise 4
      coefficients cannot be told apart from the pinhole ``(k1, k2, p1, p2)``; they are read
      as the latter, which OpenCV's calib3d defines, with a warning.
    """
    where = str(p)
    fields = _build(where, lambda: _opencv_fields(d))
    how = "add 'image_width' and 'image_height' (or 'image_size': [w, h]) to the file"
    wh = _size_or_photo(fields["size"], size, where, how)
    return _build(where, lambda: _opencv_build(fields, wh))


def _size_or_photo(
    stated: tuple[int, int] | None,
    size: tuple[int, int] | Callable[[], tuple[int, int] | None] | None,
    where: str,
    how: str,
) -> tuple[int, int]:
    """The image size a calibration file states, else the photo's (``size``, as
    :func:`read_camera` takes it), else an error saying ``how`` to add it."""
    if stated is not None:
        return stated
    wh = size() if callable(size) else size
    if wh is None:
        raise InputError(
            f"{where}: the image size is missing: {how}; georeg solve takes it from the photo "
            "(from Python: read_camera(path, size=(w, h)))"
        )
    return (int(wh[0]), int(wh[1]))


def _opencv_fields(d: Mapping[str, Any]) -> dict[str, Any]:
    keys = [str(k) for k in d.get("__keys__", list(d))]
    _opencv_refuse_fisheye(d)
    kname = _first_key(d, _CV_MATRIX_KEYS)
    if kname is None:
        shown = ", ".join(repr(k) for k in keys[:8]) or "none"
        raise InputError(
            f"an OpenCV file without a camera matrix ({', '.join(_CV_MATRIX_KEYS)}; its "
            f"top-level keys: {shown})"
        )
    K = _cv_matrix(d[kname], kname)
    if K.shape != (3, 3):
        raise InputError(f"field '{kname}' must be a 3 x 3 camera matrix, got {K.shape[0]} x "
                         f"{K.shape[1]}")  # fmt: skip
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(
            f"field '{kname}' is not a camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
            f"got {K.tolist()}"
        )
    fx = _positive(float(K[0, 0]), f"{kname}[0][0] (fx)")
    fy = _positive(float(K[1, 1]), f"{kname}[1][1] (fy)")
    return {
        "K": kname,
        "focal": (fx, fy),
        "pp": (float(K[0, 2]), float(K[1, 2])),
        "skew": float(K[0, 1]),
        "distortion": _opencv_distortion(d, keys),
        "size": _opencv_size(d),
    }


def _opencv_refuse_fisheye(d: Mapping[str, Any]) -> None:
    for k, v in d.items():
        k = str(k)
        if "fisheye" in k.lower() and _is_number(v) and v:
            raise InputError(
                f"a fisheye calibration ('{k}': {v}): cv::fisheye's model cannot be "
                "represented by georeg's pinhole + Brown-Conrady camera; undistort the "
                "images (cv::fisheye::undistortImage) and give the pinhole camera"
            )
        if k in _CV_MODEL_KEYS and isinstance(v, str):
            if any(w in v.lower() for w in _CV_FISHEYE_WORDS):
                raise InputError(
                    f"a fisheye calibration ('{k}': {v!r}) cannot be represented by georeg's "
                    "pinhole + Brown-Conrady camera; undistort the images and give the "
                    "pinhole camera"
                )


def _opencv_distortion(d: Mapping[str, Any], keys: Sequence[str]) -> Distortion:
    dname = _first_key(d, _CV_DIST_KEYS)
    if dname is None:
        other = [k for k in keys if "dist" in k.lower() and k not in _CV_DIST_KEYS]
        if other:
            raise InputError(
                f"the distortion under '{other[0]}' is not read (georeg reads it under "
                f"{', '.join(_CV_DIST_KEYS)}): rename the key"
            )
        return Distortion()
    a = _cv_matrix(d[dname], dname)
    if a.size and 1 not in a.shape:
        raise InputError(
            f"field '{dname}' must be a 1 x n or n x 1 vector, got {a.shape[0]} x {a.shape[1]}"
        )
    n = a.size
    if n not in _CV_DIST_LENGTHS:
        raise InputError(
            f"field '{dname}' has {n} coefficients; OpenCV's distortion has 4, 5, 8, 12 or 14 "
            "(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tauX, tauY]]]])"
        )
    coef = dict(zip(_CV_DIST_NAMES, (float(x) for x in a.ravel()), strict=False))
    extra = {k: v for k, v in coef.items() if k not in _DISTORTION_NAMES and v}
    if extra:
        raise InputError(
            f"OpenCV rational / thin-prism / tilt coefficient(s) {extra} in '{dname}' cannot "
            "be represented by georeg's Brown-Conrady (k1, k2, k3, p1, p2); refit without "
            "CALIB_RATIONAL_MODEL, CALIB_THIN_PRISM_MODEL and CALIB_TILTED_MODEL"
        )
    if n == 4:
        warnings.warn(
            f"'{dname}' has 4 coefficients, read as OpenCV's pinhole (k1, k2, p1, p2); "
            "cv::fisheye also writes 4 (k1..k4 of another model): if this is a fisheye "
            "calibration the camera is wrong (undistort the images and give the pinhole "
            "camera)",
            UserWarning,
            stacklevel=2,
        )
    return Distortion(**{k: v for k, v in coef.items() if k in _DISTORTION_NAMES})


_DISTORTION_NAMES = ("k1", "k2", "k3", "p1", "p2")


def _opencv_size(d: Mapping[str, Any]) -> tuple[int, int] | None:
    out = None
    if "image_width" in d or "image_height" in d:
        for key in ("image_width", "image_height"):
            if key not in d:
                raise InputError(f"field '{key}' is missing (with the other of image_width, "
                                 "image_height)")  # fmt: skip
        out = _image_size([d["image_width"], d["image_height"]], "image_width, image_height")
    for key in _CV_SIZE_KEYS:
        if key not in d:
            continue
        v = d[key]
        if _matrix_like(v) and not (isinstance(v, list) and len(v) == 2):
            v = _cv_matrix(v, key).ravel().tolist()
        wh = _image_size(v, key)
        if out is not None and wh != out:
            raise InputError(f"image_width, image_height {list(out)} and {key} {list(wh)} "
                             "disagree; give one")  # fmt: skip
        out = wh
    return out


def _skew_shift(skew: float, fy: float, h: int) -> float:
    """The largest shift (px) skew ``s`` gives a pixel of the image: ``|s| y`` at the
    top or bottom edge, ``y = (h / 2) / fy`` (normalised)."""
    return abs(skew) * (h / 2.0) / fy


def _opencv_build(f: Mapping[str, Any], size: tuple[int, int]) -> Camera:
    shift = _skew_shift(f["skew"], f["focal"][1], size[1])
    if shift > _SKEW_TOL_PX:
        raise InputError(
            f"skew {f['K']}[0][1] = {f['skew']:g} px ({shift:.3g} px at the image edge) cannot "
            "be represented: georeg's camera has no skew; refit with zero skew (OpenCV's "
            "calibrateCamera fits none)"
        )
    return Camera(f["focal"], principal_point=f["pp"], size=size, distortion=f["distortion"])


# -- 6. Agisoft Metashape / PhotoScan calibration XML ---------------------------------------

# Metashape calibration elements: the numbers (pixels: f, cx, cy, b1, b2; the rest
# dimensionless); absent ones are zero, as in Metashape.
_METASHAPE_NUMBERS = ("f", "cx", "cy", "b1", "b2", "k1", "k2", "k3", "k4", "p1", "p2", "p3", "p4")
# Metashape elements georeg has no use for (the export's date, the adjustment's covariance).
_METASHAPE_IGNORED = frozenset({"projection", "width", "height", "resolution", "date",
                                "covariance", "description"})  # fmt: skip


def _xml_camera(text: str, p: Path, name: str | None, size: _Size) -> Camera:
    """An XML camera file: OpenCV's ``<opencv_storage>`` or a Metashape ``<calibration>`` or
    ``<document>``, by its root element."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise InputError(f"{p}: not valid XML ({e}); {_ACCEPTED}") from None
    if root.tag == "opencv_storage":
        if not text.startswith("<?xml"):  # OpenCV reads text as XML only after this header
            text = '<?xml version="1.0"?>\n' + text
        return _opencv_camera(_filestorage(text, p), p, size)
    if root.tag == "calibration":
        return _metashape_camera(root, None, p, size)
    if root.tag == "document":
        return _metashape_sensor(root, p, name, size)
    raise InputError(f"{p}: an XML file with root <{root.tag}> is not a camera file; {_ACCEPTED}")


def _metashape_sensor(root: Any, p: Path, name: str | None, size: _Size) -> Camera:
    """One sensor of a Metashape ``<document>`` (File > Export > Export Cameras, or a
    project's ``doc.xml``): ``<sensor id label type>`` with ``<calibration>`` elements, the
    ``class="adjusted"`` one (the alignment's) before the ``initial`` one."""
    sensors = list(root.iter("sensor"))
    labels = [s.get("label") or s.get("id") or str(i) for i, s in enumerate(sensors)]
    if len(set(labels)) != len(labels):  # two sensors of the same camera model
        labels = [s.get("id") or str(i) for i, s in enumerate(sensors)]
    if len(set(labels)) != len(labels):  # several chunks, each numbering its sensors
        labels = [str(i) for i in range(len(sensors))]
    entries = dict(zip(labels, sensors, strict=True))
    aliases = {str(s.get("id")): k for k, s in entries.items() if s.get("id") is not None}
    if not entries:
        raise InputError(f"{p}: a Metashape document without <sensor>: it holds no camera")
    sid = _select(entries, name, p, aliases)
    sensor = entries[sid]
    calibs = sensor.findall("calibration")
    if not calibs:
        raise InputError(
            f"{p}: sensor {sid!r} has no <calibration> (not calibrated yet: align the photos "
            "in Metashape, or export the calibration from Tools > Camera Calibration)"
        )
    adjusted = [c for c in calibs if c.get("class") == "adjusted"]
    calib = adjusted[0] if adjusted else calibs[0]
    return _metashape_camera(calib, sensor, p, size, f"sensor {sid!r}")


def _metashape_camera(
    calib: Any, sensor: Any, p: Path, size: _Size, what: str | None = None
) -> Camera:
    """The camera of a Metashape calibration (``<calibration>``: the export of Tools >
    Camera Calibration, or a sensor's in a cameras export / ``doc.xml``).

    Definitions (Agisoft Metashape Professional Edition User Manual, Appendix C "Camera
    models", frame cameras; the same since PhotoScan 1.2):

    - ``x = X / Z, y = Y / Z`` (camera frame: x right, y down, z forward, as georeg's),
      ``r^2 = x^2 + y^2``,
      ``x' = x (1 + K1 r^2 + K2 r^4 + K3 r^6 + K4 r^8) + (P1 (r^2 + 2 x^2) + 2 P2 x y)
      (1 + P3 r^2 + P4 r^4)``,
      ``y' = y (1 + K1 r^2 + K2 r^4 + K3 r^6 + K4 r^8) + (P2 (r^2 + 2 y^2) + 2 P1 x y)
      (1 + P3 r^2 + P4 r^4)``,
      ``u = w / 2 + cx + x' (f + B1) + y' B2``, ``v = h / 2 + cy + y' f``, in pixels.
    - **Pixel origin**: ``cx, cy`` are the principal point's offset from the image centre
      (Agisoft's "What do camera calibration results mean" and the manual), which is
      ``(w / 2, h / 2)`` in ``u, v``: Metashape's origin is the top-left *corner* of the image
      (the centre of the top-left pixel is ``(0.5, 0.5)``); georeg's is that pixel's centre,
      so ``u_georeg = u - 0.5``: ``principal_point = (w / 2 - 0.5 + cx, h / 2 - 0.5 + cy)``.
    - ``focal_px = (f + B1, f)`` (B1 the affinity); B2 (skew) is not in georeg's camera:
      refused when it moves a pixel at the image edge by more than :data:`_SKEW_TOL_PX`
      (``|B2| (h / 2) / f``), else dropped.
    - **P1 and P2 are swapped** relative to OpenCV's: OpenCV's ``x'`` has
      ``2 p1 x y + p2 (r^2 + 2 x^2)``, so ``p1 = P2``, ``p2 = P1``; ``k1..k3 = K1..K3``.
      ``K4``, ``P3``, ``P4`` nonzero are refused (georeg's radial model stops at ``r^6``;
      Metashape fits none of them by default).
    - ``projection`` (or the ``type`` attribute) other than ``frame`` (fisheye, spherical,
      cylindrical, rpc) is refused. ``width``, ``height`` (or ``<resolution width height>``);
      without them the size is the photo's (``read_camera``'s ``size``), else an error.
    - The older Agisoft Lens / PhotoScan layout (``fx, fy, skew``, ``cx, cy`` from the image
      corner) is refused: its tangential terms were defined otherwise.
    """
    where = f"{p}: {what}" if what else str(p)
    fields = _build(where, lambda: _metashape_fields(calib, sensor))
    how = "add <width> and <height> to the calibration"
    wh = _size_or_photo(fields["size"], size, where, how)
    return _build(where, lambda: _metashape_build(fields, wh))


def _xml_number(el: Any, field: str) -> float:
    text = (el.text or "").strip()
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"field '{field}' must be a number, got {_shown(text)}") from None
    if not math.isfinite(x):
        raise InputError(f"field '{field}' must be a finite number, got {_shown(text)}")
    return x


def _metashape_fields(calib: Any, sensor: Any) -> dict[str, Any]:
    tags = [c.tag for c in calib]
    if "f" not in tags and {"fx", "fy"} & set(tags):
        raise InputError(
            "an Agisoft Lens / early PhotoScan calibration (fx, fy, skew) is not read: its "
            "principal point and tangential terms are defined otherwise than Metashape's; "
            "export the calibration from Metashape (Tools > Camera Calibration > Export)"
        )
    proj = calib.get("type") or (None if sensor is None else sensor.get("type"))
    el = calib.find("projection")
    if el is not None and (el.text or "").strip():
        proj = (el.text or "").strip()
    if (proj or "frame").lower() != "frame":
        raise InputError(
            f"Metashape projection {proj!r} cannot be represented by georeg's pinhole + "
            "Brown-Conrady camera (frame only); export undistorted photos from Metashape "
            "(File > Export > Convert Images, 'Remove distortions') and give a frame camera"
        )
    unknown = sorted(set(tags) - set(_METASHAPE_NUMBERS) - _METASHAPE_IGNORED)
    coeff_like = [t for t in unknown if re.fullmatch(r"[a-z]\d+", t)]
    if coeff_like:
        raise InputError(
            f"unknown calibration coefficient(s) {coeff_like} (a Metashape frame camera has "
            f"{', '.join(_METASHAPE_NUMBERS)})"
        )
    v = {t: 0.0 for t in _METASHAPE_NUMBERS}
    for t in _METASHAPE_NUMBERS:
        els = calib.findall(t)
        if len(els) > 1:
            raise InputError(f"field '{t}' is given {len(els)} times")
        if els:
            v[t] = _xml_number(els[0], t)
    if calib.find("f") is None:
        raise InputError("field 'f' (focal length, pixels) is missing")
    f = _positive(v["f"], "f")
    higher = {k: v[k] for k in ("k4", "p3", "p4") if v[k]}
    if higher:
        raise InputError(
            f"coefficient(s) {higher} cannot be represented by georeg's Brown-Conrady "
            "(k1, k2, k3, p1, p2); refit in Metashape with them fixed at zero"
        )
    return {
        "v": v,
        "focal": (_positive(f + v["b1"], "f + b1"), f),
        "distortion": Distortion(k1=v["k1"], k2=v["k2"], k3=v["k3"], p1=v["p2"], p2=v["p1"]),
        "size": _metashape_size(calib, sensor),
    }


def _metashape_size(calib: Any, sensor: Any) -> tuple[int, int] | None:
    w, h = calib.find("width"), calib.find("height")
    if w is not None or h is not None:
        if w is None or h is None:
            raise InputError(f"field '{'width' if w is None else 'height'}' is missing")
        wh: list[float] = [_xml_number(w, "width"), _xml_number(h, "height")]
        return _image_size(wh, "width, height")
    for el in (calib, sensor):
        res = None if el is None else el.find("resolution")
        if res is not None:
            try:
                wh = [float(res.get("width", "")), float(res.get("height", ""))]
            except ValueError:
                raise InputError(
                    f"<resolution> must have width and height in pixels, got {res.attrib}"
                ) from None
            return _image_size(wh, "resolution width, height")
    return None


def _metashape_build(f: Mapping[str, Any], size: tuple[int, int]) -> Camera:
    w, h = size
    v = f["v"]
    shift = _skew_shift(v["b2"], f["focal"][1], h)
    if shift > _SKEW_TOL_PX:
        raise InputError(
            f"skew b2 = {v['b2']:g} px ({shift:.3g} px at the image edge) cannot be "
            "represented: georeg's camera has no skew; refit in Metashape with b2 fixed at zero"
        )
    pp = (w / 2.0 - 0.5 + v["cx"], h / 2.0 - 0.5 + v["cy"])
    return Camera(f["focal"], principal_point=pp, size=size, distortion=f["distortion"])


# -- 7. Film cameras (scanned photos) ------------------------------------------------------

_FILM_KEYS = frozenset(
    {
        "focal_mm",
        "fiducials_mm",
        "principal_point_mm",
        "scan_pixel_mm",
        "scan_dpi",
        "fiducial_mark",
        "search_mm",
        "frame_pixel_mm",
        "name",
        "description",
    }
)
_MARK_KEYS = frozenset({"shape", "size_mm", "line_mm", "polarity", "template", "template_pixel_mm"})


def is_film_camera(path: str | Path) -> bool:
    """Whether ``path`` is a film camera JSON (it has ``fiducials_mm``); False for anything
    else, unreadable files included (:func:`read_camera` then says what is wrong)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8").removeprefix("\ufeff"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(data, Mapping) and "fiducials_mm" in data


def read_film_camera(path: str | Path) -> FilmCamera:
    """Read a film camera JSON (``docs/formats.md``, "Film cameras"): the calibration report's
    focal length, principal point and fiducial coordinates (mm), the scan's pixel size, and
    the look of the marks.

    Raises
    ------
    InputError
        Naming the file and the field: unreadable, not a film camera, a missing or invalid
        field, an unknown field (a misspelling would otherwise be ignored).
    """
    from .scan import FiducialMark, FilmCamera

    p = Path(path)
    try:
        data = parse_json(p.read_text(encoding="utf-8").removeprefix("\ufeff"), p)
    except OSError as e:
        raise InputError(f"{p}: cannot read camera file ({e.strerror or e})") from None
    if not isinstance(data, Mapping) or "fiducials_mm" not in data:
        raise InputError(f"{p}: not a film camera (a JSON object with fiducials_mm)")
    unknown = sorted(set(data) - _FILM_KEYS)
    if unknown:
        raise InputError(
            f"{p}: unknown field '{unknown[0]}' (a film camera has {sorted(_FILM_KEYS)})"
        )
    try:
        return FilmCamera(
            focal_mm=_positive(data.get("focal_mm"), "focal_mm"),
            fiducials_mm=_fiducials(data["fiducials_mm"]),
            scan_pixel_mm=_scan_pixel(data),
            principal_point_mm=_xy(
                data.get("principal_point_mm", [0.0, 0.0]), "principal_point_mm"
            ),
            mark=_mark(data.get("fiducial_mark", {}), p, FiducialMark),
            search_mm=_positive(data.get("search_mm", 10.0), "search_mm"),
            frame_pixel_mm=None
            if data.get("frame_pixel_mm") is None
            else _positive(data["frame_pixel_mm"], "frame_pixel_mm"),
        )
    except InputError as e:
        raise InputError(f"{p}: {e}") from None


def _fiducials(v: Any) -> dict[str, tuple[float, float]]:
    if not isinstance(v, Mapping) or not v:
        raise InputError("fiducials_mm must be an object of name: [x, y] (mm)")
    return {str(k): _xy(xy, f"fiducials_mm.{k}") for k, xy in v.items()}


def _xy(v: Any, field: str) -> tuple[float, float]:
    """Film coordinates ``[x, y]`` (mm, any sign)."""
    if isinstance(v, Sequence) and not isinstance(v, str) and len(v) == 2:
        return _number(v[0], field), _number(v[1], field)
    raise InputError(f"field '{field}' must be [x, y] in mm, got {v!r}")


def _scan_pixel(d: Mapping[str, Any]) -> float:
    if d.get("scan_pixel_mm") is not None:
        return _positive(d["scan_pixel_mm"], "scan_pixel_mm")
    if d.get("scan_dpi") is not None:
        return 25.4 / _positive(d["scan_dpi"], "scan_dpi")
    raise InputError("needs 'scan_pixel_mm' (mm per scan pixel) or 'scan_dpi'")


def _mark(v: Any, p: Path, cls: Any) -> Any:
    if not isinstance(v, Mapping):
        raise InputError("fiducial_mark must be an object (shape, size_mm, polarity, ...)")
    unknown = sorted(set(v) - _MARK_KEYS)
    if unknown:
        raise InputError(f"unknown field 'fiducial_mark.{unknown[0]}'")
    kw: dict[str, Any] = {k: v[k] for k in ("shape", "polarity") if k in v}
    for k in ("size_mm", "line_mm", "template_pixel_mm"):
        if k in v:
            kw[k] = _positive(v[k], f"fiducial_mark.{k}")
    if "template" in v:
        from .photo import read_photo

        kw["template"] = read_photo(p.parent / str(v["template"]))
    return cls(**kw)
