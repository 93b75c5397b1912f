"""OpenSfM / OpenDroneMap ``reconstruction.json`` shots as a table of approximate poses.

``reconstruction.json`` is a list of reconstructions, each ``{"cameras": ..., "shots": ...,
"reference_lla": {"latitude", "longitude", "altitude"}}``; a shot is ``{"rotation": [rx, ry,
rz], "translation": [tx, ty, tz], "camera": id, ...}`` keyed by the image's file name
(OpenSfM docs, "Reconstruction file format"; ``geometry.rst``):

* ``rotation`` is an axis-angle vector (Rodrigues) of the world-to-camera rotation ``R``, and
  ``x_cam = R X + t`` with OpenCV's camera axes (x right, y down, z forward), georeg's; the
  camera centre is ``-Rᵀ t``.
* World coordinates are metres east, north and up from ``reference_lla``. They are read as
  Orthority reads them (its ``odm_xyz_opk.csv`` test file is this conversion of the ODM
  reconstruction, checked to the millimetre): offsets along the grid axes of the UTM zone of
  ``reference_lla``, ``x = E0 + X, y = N0 + Y, z = altitude + Z``, with ``R`` about those
  axes. That is OpenDroneMap's frame (its DSM agrees with it: orthos of overlapping frames
  line up, and do not when the offsets are taken as a true east-north-up frame, which the
  meridian convergence rotates by 0.86 deg there). For a plain OpenSfM reconstruction in a
  true topocentric frame this is off by that rotation (about distance x convergence, a few
  metres within a few hundred metres), far inside a prior's sigmas.

:func:`read_opensfm_shots` turns them into the rows :func:`georeg.approx.read_approx_csv`
returns, so ``solve --approx`` and ``flight --approx`` pick a photo's shot by its name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

if TYPE_CHECKING:
    from .approx import ApproxRow

__all__ = ["is_opensfm_reconstruction", "read_opensfm_shots"]


def is_opensfm_reconstruction(d: Any) -> bool:
    """Whether a parsed JSON value is OpenSfM's ``reconstruction.json`` (a list of objects
    each with ``shots``), or one of its reconstruction objects."""
    if isinstance(d, Mapping):
        return isinstance(d.get("shots"), Mapping) and "cameras" in d
    return (
        bool(d) and isinstance(d, list) and all(isinstance(r, Mapping) and "shots" in r for r in d)
    )


def _triple(shot: Any, key: str, src: str) -> list[float]:
    """``shot[key]`` as three finite JSON numbers."""
    from .approx_geojson import triple

    if not isinstance(shot, Mapping):
        raise InputError(f"{src}: expected an object with 'rotation' and 'translation'")
    return triple(shot.get(key), f"{src}: '{key}'")


def _rodrigues(v: list[float]) -> NDArray[np.float64]:
    """The rotation matrix of an axis-angle vector (radians)."""
    r = np.asarray(v, dtype=float)
    theta = float(np.linalg.norm(r))
    if theta < 1e-15:
        return np.eye(3)
    k = r / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


def read_opensfm_shots(p: Path, d: Any) -> list[ApproxRow]:
    """The shots of OpenSfM's reconstruction(s) ``d`` (read from ``p``), one row each.

    Raises
    ------
    InputError
        One line naming the file, the reconstruction and the shot: no ``reference_lla``
        (a reconstruction never georeferenced has no place on Earth), a shot without
        ``rotation`` or ``translation`` of three numbers, an image in two reconstructions.
    """
    from .approx import ApproxPose, ApproxRow
    from .geo.crs import utm_crs
    from .rotation import hpr_from_rotation

    recs = [d] if isinstance(d, Mapping) else list(d)
    rows: list[ApproxRow] = []
    seen: dict[str, int] = {}
    for n, rec in enumerate(recs, start=1):
        where = f"{p}, reconstruction {n}"
        if not isinstance(rec.get("shots"), Mapping):
            raise InputError(f"{where}: 'shots' must be an object (image name -> shot)")
        ref: Any = rec.get("reference_lla")
        try:
            lat, lon, alt = (float(ref[k]) for k in ("latitude", "longitude", "altitude"))
        except (TypeError, KeyError, ValueError):
            raise InputError(
                f"{where}: no 'reference_lla' (latitude, longitude, altitude): the shots are in "
                "an arbitrary frame, not on Earth (run OpenSfM with GPS, or ODM)"
            ) from None
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)):
            raise InputError(f"{where}: 'reference_lla' {ref!r} is not a place on Earth")
        utm = utm_crs(lon, lat)
        from pyproj import Transformer

        e0, n0 = Transformer.from_crs("EPSG:4326", utm, always_xy=True).transform(lon, lat)
        for i, (name, shot) in enumerate(rec["shots"].items(), start=1):
            src = f"{where}, shot {name!r}"
            rv, tv = (_triple(shot, k, src) for k in ("rotation", "translation"))
            if name in seen:
                raise InputError(f"{src}: also in reconstruction {seen[name]}")
            seen[name] = n
            R = _rodrigues(rv)
            c = -R.T @ np.asarray(tv)
            h, pitch, roll = hpr_from_rotation(R)
            fields = {"x": e0 + c[0], "y": n0 + c[1], "z": alt + c[2],
                      "heading": h, "pitch": pitch, "roll": roll}  # fmt: skip
            pose = ApproxPose.from_dict(fields, src, crs=utm)
            cam = shot.get("camera")
            cam = cam if isinstance(cam, str) and cam else None
            rows.append(ApproxRow(str(name), i, pose, unit="shot", camera=cam))
    if not rows:
        raise InputError(f"{p}: an OpenSfM reconstruction without shots")
    return rows
