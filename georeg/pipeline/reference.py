"""The scene stage: the ortho and DEM opened around the photo's footprint (:func:`open_reference`),
and the approximate pose in the working frame (:func:`start_pose`)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS

from .._options import merge_options
from .._timing import stage
from ..approx import ApproxPose
from ..camera import Camera, Pose
from ..diagnose import HeightUnit
from ..errors import InputError
from ..geo.cover import (
    check_overlap,
    check_rasters_overlap,
    footprint_bounds,
    intersect_bounds,
    lowest_ground,
    raster_extent,
)
from ..geo.crs import transfer_pose, transform_points, working_crs
from ..geo.raster import Raster, raster_crs, read_dem, read_ortho
from ..geo.scene import Scene, dem_height_unit, dem_in_metres, open_scene
from ..geo.viewing import HeightGrid, photo_gsd


def _reference(value: Any, role: str) -> str | Path:
    """:func:`georegister`'s ``ortho`` or ``dem`` as a path: an open rasterio dataset (what a
    pipeline that already opened the file has) by its name; anything else is an InputError
    naming the argument (a dataset was 'file not found' under its repr)."""
    if isinstance(value, str | os.PathLike):
        return value if isinstance(value, str) else Path(os.fspath(value))
    name = getattr(value, "name", None)
    if isinstance(name, str) and hasattr(value, "crs") and hasattr(value, "transform"):
        return name
    # A raster read into memory (an array, georeg's Raster) may have been changed there;
    # reading its file again would ignore that, so it is refused, not taken by its path.
    in_memory = hasattr(value, "shape") or hasattr(value, "data")
    hint = " (the solve reads windows of the file: give the file's path)" if in_memory else ""
    raise InputError(
        f"{role} must be the path of a raster file or an open rasterio dataset, got a "
        f"{type(value).__name__}{hint}"
    )


@stage("scene/rasters")
def start_pose(ortho: str | Path, approx: ApproxPose) -> tuple[CRS, Pose]:
    """The working frame (:func:`~georeg.geo.crs.working_crs` at the approximate position:
    the ortho's CRS when metric projected and true to scale there, else the UTM zone) and the
    approximate pose in it."""
    ortho_crs = raster_crs(ortho)
    ox, oy = transform_points(approx.crs, ortho_crs, [approx.x], [approx.y])
    wcrs = working_crs(ortho_crs, float(ox[0]), float(oy[0]))
    c0, hpr0 = transfer_pose(
        np.array([approx.x, approx.y, approx.z]),
        (approx.heading, approx.pitch, approx.roll),
        approx.crs,
        wcrs,
    )
    return wcrs, Pose.from_heading_pitch_roll(c0, *hpr0)


@dataclass(frozen=True)
class ReferenceOptions:
    """Options of :func:`open_reference`; every field is also accepted by it as a keyword
    shortcut (``open_reference(..., dem_nodata=0)``). :func:`open_reference` sets the ortho's
    resolution itself (half the photo's finest expected GSD).

    Attributes
    ----------
    dem_nodata : float, optional
        Extra DEM nodata value (e.g. 0 for SRTM tiles with an untagged 0 fill).
    ortho_sigma_m, dem_sigma_m : float, optional
        One-sigma accuracy of the reference: ortho horizontal (per axis) and DEM vertical,
        metres. Default: the file's metadata when it states one, else one ortho pixel and a
        tenth of a DEM cell, or the relief its cells cannot hold where that is more
        (``docs/conventions.md``).
    frame_correlation : float
        Share of the reference variance common to the whole footprint (0..1).
    dem_unit : HeightUnit, optional
        Unit of the DEM's heights; default what the file states, else metres.
    """

    dem_nodata: float | None = None
    ortho_sigma_m: float | None = None
    dem_sigma_m: float | None = None
    frame_correlation: float = 0.5
    dem_unit: HeightUnit | None = None


@stage("scene/rasters")
def open_reference(
    ortho: str | Path,
    dem: str | Path,
    camera: Camera,
    approx: ApproxPose,
    wcrs: CRS,
    pose0: Pose,
    *,
    options: ReferenceOptions | None = None,
    **shortcuts: Any,
) -> Scene:
    """The scene: the windows of the ortho and DEM that any pose within the approximate
    pose's uncertainty can see, on their own grids; the ortho decimated to about half the
    photo's finest expected GSD. The DEM's heights are in ``dem_unit`` (default: what the
    file states, else metres) and converted to metres. ``options``
    (:class:`ReferenceOptions`) or its fields as keywords set the DEM's nodata and unit and
    the reference's accuracy."""
    opt = merge_options(ReferenceOptions, options, shortcuts, "open_reference")
    dem_nodata = opt.dem_nodata
    check_rasters_overlap(ortho, dem, wcrs)
    for path in (dem, ortho):
        check_overlap(path, pose0, wcrs, approx=approx)
    unit = opt.dem_unit if opt.dem_unit is not None else dem_height_unit(dem)
    bounds = footprint_bounds(pose0, camera, approx, dem, wcrs, dem_nodata, unit.metres)
    for path in (dem, ortho):
        check_overlap(path, pose0, wcrs, bounds, approx=approx)
    # Only where the DEM is can rays land: a wide prior (large sigma_xy_m) must not make the
    # windows larger than the DEM itself.
    bounds = intersect_bounds(bounds, raster_extent(dem, wcrs, pad=0.01))
    # The nearest ground any admissible pose sees sets the finest useful ortho pixel.
    z_ground = lowest_ground(dem, wcrs, bounds, dem_nodata) * unit.metres
    nearest = max(pose0.center[2] - z_ground - 3.0 * approx.sigma_z_m, 0.1 * pose0.center[2])
    finest_gsd = max(nearest, 1.0) / camera.f
    return open_scene(
        ortho,
        dem,
        wcrs,
        bounds,
        dem_nodata=dem_nodata,
        ortho_resolution_m=0.5 * finest_gsd,
        ortho_sigma_m=opt.ortho_sigma_m,
        dem_sigma_m=opt.dem_sigma_m,
        frame_correlation=opt.frame_correlation,
        dem_unit=unit,
    )


def _terrain_under(scene: Scene, pose0: Pose) -> tuple[float, bool]:
    """DEM height under the camera (the lowest of the window when it is off the DEM), and
    whether it is the height under it."""
    c = pose0.center
    z_here, ok = scene.heights([c[0]], [c[1]])
    return (float(z_here[0]) if ok[0] else float(np.nanmin(scene.dem.z))), bool(ok[0])


@stage("scene/rasters")
def _legacy_rasters(
    ortho: str | Path, dem: str | Path, scene: Scene, dem_nodata: float | None
) -> tuple[Raster, Raster]:
    """Ortho and DEM reprojected onto working-frame grids (the local-plane matcher's input);
    the ortho at the scene's pixel when the scene decimated it (a fine ortho is not read
    again at full resolution)."""
    b = scene.bounds
    d = read_dem(dem, dst_crs=scene.crs, bounds=b, nodata=dem_nodata)
    d = dem_in_metres(d, scene.dem_unit)
    res = scene.ortho.resolution_m if scene.ortho.decimation > 1 else None
    return read_ortho(ortho, dst_crs=scene.crs, bounds=b, resolution=res), d


def _photo_gsd(pose: Pose, camera: Camera, dem: HeightGrid) -> float:
    """Ground sample distance (m/px) at the image centre (from the height above the
    median terrain when the central ray misses)."""
    g = photo_gsd(pose, camera, dem)
    if math.isfinite(g):
        return g
    return float(max(pose.center[2] - float(np.nanmedian(dem.z)), 1.0) / camera.f)
