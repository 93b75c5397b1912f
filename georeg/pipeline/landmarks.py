"""The landmark stage: landmarks chosen on the ortho (:func:`choose_landmarks`) or read from a
user's list (:func:`user_landmarks`), in the working frame with DEM heights."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS

from .._timing import stage
from ..camera import Camera, Pose
from ..errors import InputError
from ..features.landmarks import Landmark, landmarks_crs, read_landmarks, select_landmarks
from ..geo.crs import horizontal_crs, lon_near, transform_points
from ..geo.scene import Scene, lon_centre
from ..pnp.resect import MIN_CONSENSUS
from .reference import _photo_gsd


@stage("landmarks")
def choose_landmarks(
    scene: Scene,
    pose: Pose,
    camera: Camera,
    region: NDArray[np.float64],
    n: int,
    template_px: int,
    seed: int | None,
) -> list[Landmark]:
    """Automatic landmarks inside ``region`` (working-frame polygon), selected on the ortho's
    own grid, their chip as large on the ground as the template; working-frame x, y with
    the DEM's height."""
    ortho = scene.ortho
    gsd = _photo_gsd(pose, camera, scene.dem)
    if not math.isfinite(gsd):
        gsd = ortho.resolution_m
    chip_px = max(int(round(template_px * gsd / ortho.resolution_m)), 16)
    ocrs = ortho.raster.crs
    if horizontal_crs(ocrs).equals(horizontal_crs(scene.crs)):
        reg = region
    else:
        rx, ry = transform_points(scene.crs, ocrs, region[:, 0], region[:, 1])
        h, w = ortho.raster.shape
        ref = lon_centre(ortho.raster.transform, w, h, ocrs)
        rx = np.asarray(rx, float) if ref is None else lon_near(rx, ref)  # the antimeridian
        reg = np.stack([rx, np.asarray(ry, float)], axis=1)
    found = select_landmarks(
        ortho.raster, scene.dem_in(ocrs), n, region=reg, chip_px=chip_px, seed=seed
    )
    return _to_working(found, ocrs, scene)


@stage("landmarks")
def user_landmarks(
    scene: Scene, landmarks: str | Path | list[Landmark]
) -> tuple[list[Landmark], list[tuple[str, str]]]:
    """A user's landmark list (coordinates in the ortho's CRS) in the working frame; heights
    from the DEM where not given. Returns the usable ones and (id, reason) for the rest."""
    file_crs = scene.ortho.raster.crs
    if isinstance(landmarks, list):
        given = landmarks
    else:
        given = read_landmarks(landmarks)
        file_crs = landmarks_crs(landmarks, given, file_crs)  # a GeoJSON's, or RFC 7946's
    lms = _landmarks_to(given, file_crs, scene.crs)
    out: list[Landmark] = []
    dropped: list[tuple[str, str]] = []
    on_dem = 0  # landmarks on the DEM, their z given or not
    if lms:
        z, ok = _landmark_heights(scene, lms)
        on_dem = int(np.count_nonzero(ok))
        for lm, zi, oki in zip(lms, z, ok, strict=True):
            if math.isfinite(lm.z):
                out.append(lm)
            elif oki:
                out.append(replace(lm, z=float(zi)))
            else:
                dropped.append((lm.id, "no DEM height at the landmark (outside the DEM or nodata)"))
    if lms:
        _check_landmark_heights(landmarks, lms, z, ok)
    # Landmarks with their own z but off the DEM were usable here: a list in another CRS (or
    # x and y swapped) then failed as 0 matches blamed on the approximate height.
    usable = min(len(out), on_dem)
    if usable < MIN_CONSENSUS:
        src = landmarks if not isinstance(landmarks, list) else "the landmark list"
        raise InputError(
            f"{src}: only {usable} of {len(given)} landmarks "
            f"{'is' if usable == 1 else 'are'} usable (with a height, in the DEM); at least "
            f"{MIN_CONSENSUS} are needed (the six-member rule)"
            # Only when some were lost is their CRS a likely cause; too few given is just that.
            + (
                "; check that the coordinates are in the orthophoto's CRS"
                if usable < len(given)
                else f": give {MIN_CONSENSUS - usable} more"
            )
            + _landmark_mix_up(scene, given, file_crs)
            + (f" (e.g. {dropped[0][0]}: {dropped[0][1]})" if dropped else "")
        )
    return out, dropped


def _check_landmark_heights(
    src: Any, lms: list[Landmark], dem_z: NDArray[np.float64], ok: NDArray[np.bool_]
) -> None:
    """Refuse landmark heights in feet (or the DEM's in feet): the given z are 3.28 times the
    DEM's under them, and matching then failed, blamed on the approximate height."""
    given = np.array([lm.z for lm in lms], dtype=float)
    both = ok & np.isfinite(given) & (np.abs(dem_z) > 1.0)
    if np.count_nonzero(both) < MIN_CONSENSUS:
        return
    ratio = float(np.median(given[both] / dem_z[both]))
    off = float(np.median(np.abs(given[both] - dem_z[both])))
    feet = 1.0 / 0.3048
    for r, what in ((feet, "feet"), (1.0 / feet, "metres where the DEM is in feet")):
        if abs(ratio / r - 1.0) < 0.02 and off > 10.0:
            name = src if not isinstance(src, list) else "the landmark list"
            raise InputError(
                f"{name}: the landmarks' z look like {what}: they are {ratio:.3f} times the "
                f"DEM's heights under them (median difference {off:.0f} m); give z in the "
                "DEM's unit and datum (metres), or leave z empty to take the DEM's"
            )


def _landmark_heights(
    scene: Scene, lms: list[Landmark]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """DEM heights at working-frame landmarks, and where the DEM has one."""
    xs = np.array([lm.x for lm in lms], dtype=float)
    ys = np.array([lm.y for lm in lms], dtype=float)
    ok_xy = np.isfinite(xs) & np.isfinite(ys)
    z = np.full(len(lms), np.nan)
    ok = np.zeros(len(lms), dtype=bool)
    if ok_xy.any():
        z[ok_xy], ok[ok_xy] = scene.heights(xs[ok_xy], ys[ok_xy])
    return z, ok


def _landmark_mix_up(scene: Scene, given: list[Landmark], file_crs: CRS) -> str:
    """The likely mistake of a landmark list off the DEM, or "": degrees in a projected CRS
    (a CSV's x, y are in the ortho's CRS), or x and y swapped (the swapped list is on it)."""
    name = file_crs.name
    xs = [lm.x for lm in given]
    ys = [lm.y for lm in given]
    if horizontal_crs(file_crs).is_projected and all(
        abs(x) <= 180.0 and abs(y) <= 90.0 for x, y in zip(xs, ys, strict=True)
    ):
        return (
            f"; x, y look like degrees (longitude, latitude or latitude, longitude), but "
            f"they are read in {name} (metres): convert them, or give a GeoJSON in "
            "longitude, latitude"
        )
    try:
        swapped = _landmarks_to([replace(lm, x=lm.y, y=lm.x) for lm in given], file_crs, scene.crs)
        _, ok = _landmark_heights(scene, swapped)
    except Exception:  # noqa: BLE001 - only a hint for the message
        return ""
    if np.count_nonzero(ok) >= MIN_CONSENSUS:
        return (
            "; x and y look swapped (northing first?): x is the easting, y the northing, and "
            f"swapped {np.count_nonzero(ok)} of them are on the DEM"
        )
    return ""


def _to_working(found: list[Landmark], ocrs: CRS, scene: Scene) -> list[Landmark]:
    if not found:
        return []
    lms = _landmarks_to(found, ocrs, scene.crs)
    z, ok = scene.heights(np.array([lm.x for lm in lms]), np.array([lm.y for lm in lms]))
    return [replace(lm, z=float(zi)) for lm, zi, oki in zip(lms, z, ok, strict=True) if oki]


def _landmarks_to(lms: list[Landmark], src: CRS, dst: CRS) -> list[Landmark]:
    if src.equals(dst) or not lms:
        return list(lms)
    x, y = transform_points(src, dst, [lm.x for lm in lms], [lm.y for lm in lms])
    return [replace(lm, x=float(a), y=float(b)) for lm, a, b in zip(lms, x, y, strict=True)]
