"""Orthority's exterior-parameter GeoJSON as a table of approximate poses.

Orthority (``oty``) writes and reads frame exterior parameters as a GeoJSON
``FeatureCollection`` of ``Point`` features, one per photo, with the world CRS in a
``world_crs`` member (WKT, PROJ or an EPSG string) (Orthority docs, "Orthority exterior
parameters", https://orthority.readthedocs.io/en/latest/file_formats/oty_ext.html)::

    {"type": "FeatureCollection", "world_crs": "EPSG:32651",
     "features": [{"type": "Feature",
                   "properties": {"filename": "IMG_0001", "camera": "cam",
                                  "xyz": [x, y, z], "opk": [omega, phi, kappa]},
                   "geometry": {"type": "Point", "coordinates": [lon, lat, z]}}, ...]}

* ``xyz`` is the camera centre in ``world_crs``; the geometry repeats it as WGS 84 longitude
  and latitude (for a GIS) and is not read.
* ``opk`` is in **radians** (the CSV's omega, phi, kappa are degrees): Orthority's PATB
  angles about the grid axes of ``world_crs``, georeg's omega/phi/kappa once in degrees.
* ``camera`` names the interior parameters; georeg takes the camera of the photo's size
  from ``--camera``, so it is not read.

:func:`read_orthority_geojson` turns it into the rows
:func:`georeg.approx.read_approx_csv` returns, so ``solve --approx`` and ``flight --approx``
pick a photo's row by name as for the CSV.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError

if TYPE_CHECKING:
    from .approx import ApproxRow

__all__ = ["is_orthority_geojson", "read_orthority_geojson"]

_XYZ_OPK = ("xyz", "opk")


def is_orthority_geojson(d: Any) -> bool:
    """Whether a parsed JSON value is Orthority's exterior-parameter FeatureCollection (a
    ``world_crs`` member, or features whose properties carry ``xyz`` and ``opk``)."""
    if not isinstance(d, Mapping) or d.get("type") != "FeatureCollection":
        return False
    if "world_crs" in d:
        return True
    feats = d.get("features")
    if not isinstance(feats, list) or not feats or not isinstance(feats[0], Mapping):
        return False
    props = feats[0].get("properties")
    return isinstance(props, Mapping) and "xyz" in props and "opk" in props


def read_orthority_geojson(
    p: Path, d: Mapping[str, Any], crs: Any = None, default_crs: Any = None
) -> list[ApproxRow]:
    """The rows of Orthority's exterior-parameter GeoJSON ``d`` (read from ``p``).

    The CRS of ``xyz`` and of the angles is ``world_crs``, else ``crs`` (``--approx-crs``),
    else ``default_crs``; ``world_crs`` and ``crs`` putting a camera more than 1 m apart is
    an error, as for a CSV's ``.prj``.

    Raises
    ------
    InputError
        One line naming the file, the feature and the property: no ``features`` list, a
        feature without ``filename``, ``xyz`` or ``opk``, a value that is not three numbers,
        a photo listed twice, no CRS, a geographic ``world_crs``.
    """
    from .approx import ApproxPose, ApproxRow, _check_same_place, _position_crs, _resolve

    feats = d.get("features")
    if not isinstance(feats, list) or not feats:
        raise InputError(f"{p}: Orthority exterior parameters without features (a list)")
    file_crs = None
    if d.get("world_crs") is not None:
        try:
            file_crs = _position_crs(d["world_crs"])
        except InputError as e:
            raise InputError(f"{p}: member 'world_crs': {str(e).removeprefix('crs: ')}") from None
    user_crs = _position_crs(crs) if crs is not None else None
    world = file_crs or user_crs or _resolve(default_crs)
    if world is None:
        raise InputError(f"{p}: no CRS for 'xyz': add a 'world_crs' member or pass --approx-crs")
    rows: list[ApproxRow] = []
    seen: dict[str, int] = {}
    for i, f in enumerate(feats, start=1):
        src = f"{p}, feature {i}"
        props = f.get("properties") if isinstance(f, Mapping) else None
        if not isinstance(props, Mapping):
            raise InputError(f"{src}: expected a Feature with 'properties'")
        name = props.get("filename")
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{src}: property 'filename' is missing or not a string")
        xyz, opk = (triple(props.get(k), f"{src} ({name}): property '{k}'") for k in _XYZ_OPK)
        if name in seen:
            raise InputError(f"{src}: photo '{name}' is listed twice (also feature {seen[name]})")
        seen[name] = i
        # opk is radians in this format (degrees in Orthority's CSV).
        fields = dict(zip(("x", "y", "z"), xyz, strict=True))
        fields.update(zip(("omega", "phi", "kappa"), (math.degrees(a) for a in opk), strict=True))
        pose = ApproxPose.from_dict(fields, source=f"{src} ({name})", crs=world)
        if user_crs is not None and file_crs is not None:
            _check_same_place(pose, user_crs, src, "its 'world_crs' member")
        cam = props.get("camera")
        cam = cam if isinstance(cam, str) and cam.strip() else None
        rows.append(ApproxRow(name, i, pose, unit="feature", camera=cam))
    return rows


def triple(v: Any, what: str) -> list[float]:
    """Three finite JSON numbers (not numeric strings: no writer of these files quotes them)."""
    ok = (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    )
    if not ok or not all(math.isfinite(x) for x in v):
        raise InputError(f"{what} must be three numbers, got {v!r}")
    return [float(x) for x in v]
