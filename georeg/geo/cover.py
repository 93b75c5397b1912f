"""Whether the reference rasters can hold a photo's footprint: the region a pose within its
uncertainty can see (:func:`footprint_bounds`), and the early refusals of a pose off the
rasters or of an ortho and a DEM that share no ground, naming the likely mix-up."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from affine import Affine
from numpy.typing import NDArray
from pyproj import CRS

from .. import diagnose
from ..camera import Camera, Pose
from ..errors import InputError
from .crs import parse_crs
from .raster import read_dem
from .scene import check_dem_nodata
from .viewing import image_border, pixel_rays

if TYPE_CHECKING:
    from ..approx import ApproxPose


def lowest_ground(
    dem: str | Path, wcrs: CRS, bounds: tuple[float, float, float, float], nodata: float | None
) -> float:
    """Lowest DEM height in ``bounds``, from a coarse read (about 400 cells a side)."""
    coarse = read_dem(
        dem,
        dst_crs=wcrs,
        bounds=bounds,
        nodata=nodata,
        resolution=max(10.0, max(bounds[2] - bounds[0], bounds[3] - bounds[1]) / 400.0),
    )
    return float(np.min(coarse.data[coarse.valid]))


def check_overlap(
    path: str | Path,
    pose: Pose,
    wcrs: CRS,
    bounds: tuple[float, float, float, float] | None = None,
    approx: ApproxPose | None = None,
    what: str = "the approximate pose",
) -> None:
    """Fail early, naming the file, when the photo's region cannot be on the raster: the
    search ``bounds`` (or, before they are known, a disc of ten flying heights around the
    approximate centre) must overlap the raster's extent. With ``approx``, the message gives
    its position and the extent in its own CRS, and names the likely mix-up (degrees in a
    projected CRS, x and y swapped: :func:`georeg.diagnose.position_mix_up`); ``what`` names
    the pose (``georeg ortho``'s is not approximate)."""
    from rasterio.warp import transform_bounds

    from .raster import _open, dataset_bounds

    with _open(path) as ds:
        fb = transform_bounds(ds.crs, wcrs, *dataset_bounds(ds), densify_pts=21)
        given = fb
        own, own_crs = dataset_bounds(ds), parse_crs(ds.crs.to_wkt())
        if approx is not None and not approx.crs.equals(wcrs):
            try:
                given = transform_bounds(ds.crs, approx.crs, *dataset_bounds(ds), densify_pts=21)
            except Exception:  # an extent the approx's CRS cannot hold: say it in wcrs
                approx = None
    if bounds is None:
        bounds = square_bounds(pose.center, 10.0 * max(abs(pose.center[2]), 100.0))
    if bounds[0] > fb[2] or bounds[2] < fb[0] or bounds[1] > fb[3] or bounds[3] < fb[1]:
        x, y, where, hint = float(pose.center[0]), float(pose.center[1]), wcrs, ""
        if approx is not None:
            x, y, where = approx.x, approx.y, approx.crs
            hint = diagnose.position_mix_up(x, y, where.is_projected, given, what)
            if not hint and not where.equals(own_crs) and own[0] <= x <= own[2]:
                if own[1] <= y <= own[3]:
                    # The raster's own numbers under another CRS: another UTM zone or
                    # hemisphere (32634 for 32734), or a national grid's twin.
                    hint = (
                        f"x={x:.10g}, y={y:.10g} is on the raster in its own CRS "
                        f"({own_crs.name}): is the CRS of {what} ({where.name}) wrong? "
                        "give the CRS its numbers are in"
                    )
        d = 1 if where.is_projected else 6  # decimals: 0.1 m, or about 0.1 m in degrees
        raise InputError(
            f"{path}: the photo's footprint (from {what} at x={x:.{d}f}, "
            f"y={y:.{d}f} in {where.name}) lies outside the raster (extent x "
            f"{given[0]:.{d}f}..{given[2]:.{d}f}, y {given[1]:.{d}f}..{given[3]:.{d}f}"
            f"{' in that CRS' if approx is not None else ''}); "
            f"{hint or f'check {what} and its CRS'}"
        )


def footprint_bounds(
    pose: Pose,
    camera: Camera,
    approx: ApproxPose,
    dem: str | Path,
    wcrs: CRS,
    dem_nodata: float | None,
    z_scale: float = 1.0,
    what: str = "the approximate pose",
) -> tuple[float, float, float, float]:
    """Map bounds that cover the photo's footprint for any pose within the approximate pose's
    uncertainty: the border rays, widened by 3 sigma of angle, cut a horizontal plane at the
    lowest terrain height near the nadir point, plus 3 sigma of position. ``z_scale``:
    metres per DEM height unit. A DEM out of the rays' reach is an error naming ``what``."""
    # Rays are traced no flatter than 10 degrees below the horizon: about 6 flying heights.
    reach_max = 6.0 * max(abs(pose.center[2]), 100.0) + 3.0 * approx.sigma_xy_m
    check_overlap(dem, pose, wcrs, square_bounds(pose.center, reach_max), what=what)
    region = intersect_bounds(
        square_bounds(pose.center, reach_max), raster_extent(dem, wcrs, pad=0.01)
    )
    # An undeclared nodata value there (-32768) is named, not taken as ground kilometres down
    # (solve, ortho and synth all come here).
    check_dem_nodata(dem, wcrs, region, dem_nodata)
    z_ground = lowest_ground(dem, wcrs, region, dem_nodata) * z_scale
    dirs = pixel_rays(pose, camera, image_border(camera))
    # Widen: tilt every ray outward by 3 sigma of angle (about the pose's own axes).
    spread = math.radians(3.0 * approx.sigma_angle_deg)
    down = np.array([0.0, 0.0, -1.0])
    pts = []
    height = max(pose.center[2] - z_ground, 1.0)
    for d in dirs:
        horiz = d - down * (d @ down)
        hn = np.linalg.norm(horiz)
        elev0 = math.atan2(-d[2], hn)  # angle below the horizon
        elev = max(elev0 - spread, math.radians(10.0))  # never trace near-horizontal rays
        reach = height / math.tan(elev)
        az = horiz / hn if hn > 1e-9 else np.array([1.0, 0.0, 0.0])
        pts.append(pose.center[:2] + az[:2] * reach)
        # Tilted the other way the ray lands nearer the nadir, or (large angle sigmas) swings
        # past it: the box must reach back to the camera and beyond.
        near = elev0 + spread
        if near < math.pi / 2:
            pts.append(pose.center[:2] + az[:2] * (height / math.tan(near)))
        else:
            back = height / math.tan(max(math.pi - near, math.radians(10.0)))
            pts.append(pose.center[:2] - az[:2] * back)
    pts_a = np.array(pts)
    margin = 3.0 * approx.sigma_xy_m + 0.1 * height
    left, bottom = pts_a.min(axis=0) - margin
    right, top = pts_a.max(axis=0) + margin
    return (float(left), float(bottom), float(right), float(top))


def check_rasters_overlap(ortho: str | Path, dem: str | Path, wcrs: CRS) -> None:
    """Refuse an ortho and a DEM that share no ground: they were blamed on the approximate
    pose ("the photo's footprint ... lies outside the raster"), whichever the pose."""
    try:
        a, b = raster_extent(ortho, wcrs), raster_extent(dem, wcrs)
    except Exception:  # noqa: BLE001 - an extent wcrs cannot hold: the readers name it
        return
    if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
        return

    def box(e: tuple[float, float, float, float]) -> str:
        return f"x {e[0]:.1f}..{e[2]:.1f}, y {e[1]:.1f}..{e[3]:.1f}"

    hint = overlap_mix_up(ortho, dem)
    raise InputError(
        f"{ortho} and {dem} do not overlap (the ortho covers {box(a)}, the DEM {box(b)} in "
        f"{wcrs.name}): they are of two places, or one's georeferencing (CRS, geotransform) "
        f"is wrong{hint}; give an ortho and a DEM of the photo's area"
    )


def _pixel_grid(t: Affine, width: int, height: int) -> bool:
    """Whether a geotransform is a raster's own pixel grid (unit pixels from 0, north-up or
    down): what some image editors and exports keep of a GeoTIFF's georeferencing, under a
    CRS tag that survived. (The identity itself is refused on reading.)"""
    return (
        abs(t.a) == 1.0
        and abs(t.e) == 1.0
        and t.b == 0.0
        and t.d == 0.0
        and t.c in (0.0, -t.a * width)
        and t.f in (0.0, -t.e * height)
    )


def overlap_mix_up(ortho: str | Path, dem: str | Path) -> str:
    """The likely mistake behind an ortho and a DEM that do not overlap, as "; ..." or "":
    one's geotransform is its pixel grid (an extent of 0..width x 0..height), or both hold
    the same numbers under two CRSs (one CRS tag wrong: another UTM zone or hemisphere)."""
    from .raster import _open, dataset_bounds

    info = []
    for what, path in (("ortho", ortho), ("DEM", dem)):
        try:
            with _open(path) as ds:
                crs = parse_crs(ds.crs.to_wkt())
                info.append(
                    (what, path, ds.transform, ds.width, ds.height, crs, dataset_bounds(ds))
                )
        except InputError:
            return ""  # the readers name it
    for what, path, t, w, h, _, _ in info:
        if _pixel_grid(t, w, h):
            return (
                f"; the {what}'s extent is its pixel grid ({w} x {h} pixels of 1 from 0): "
                f"{path} has pixel coordinates, not map coordinates, as its geotransform (its "
                "georeferencing was lost on export?)"
            )
    (_, _, _, _, _, ca, ea), (_, _, _, _, _, cb, eb) = info
    if not ca.equals(cb) and ea[0] < eb[2] and eb[0] < ea[2] and ea[1] < eb[3] and eb[1] < ea[3]:
        return (
            f"; their numbers overlap in their own CRSs (the ortho's {ca.name}, "
            f"the DEM's {cb.name}): one of the two CRS tags is likely wrong "
            "(another UTM zone or hemisphere?)"
        )
    return ""


def raster_extent(
    path: str | Path, wcrs: CRS, pad: float = 0.0
) -> tuple[float, float, float, float]:
    """A raster's extent in ``wcrs``, widened by ``pad`` times its size on each side."""
    from rasterio.warp import transform_bounds

    from .raster import _open, dataset_bounds

    with _open(path) as ds:
        left, bottom, right, top = transform_bounds(
            ds.crs, wcrs, *dataset_bounds(ds), densify_pts=21
        )
    dx, dy = pad * (right - left), pad * (top - bottom)
    return (left - dx, bottom - dy, right + dx, top + dy)


def intersect_bounds(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Intersection of two (left, bottom, right, top) boxes (``a`` when they do not overlap:
    the readers then report the miss, naming the file)."""
    out = (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
    return out if out[2] > out[0] and out[3] > out[1] else a


def square_bounds(c: NDArray[np.float64], half: float) -> tuple[float, float, float, float]:
    return (c[0] - half, c[1] - half, c[0] + half, c[1] + half)
