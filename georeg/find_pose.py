"""Approximate poses for a photo that has none: the coarse global search on the reference files.

The I/O edge of :mod:`georeg.search`: reads the ortho (grey) and the DEM decimated to the
search's resolution over the search area, in the working frame, and turns the search's
candidates into :class:`~georeg.approx.ApproxPose` priors for the guided solve.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS

from .approx import ApproxPose
from .camera import Camera, Pose
from .errors import InputError
from .features.matching import anchored_pose_cov
from .geo.crs import parse_crs, working_crs
from .search import SearchCandidate, SearchOptions, SearchResult, global_search

__all__ = [
    "DEFAULT_HEIGHT_RANGE_M",
    "SEARCH_TILT_SIGMA_DEG",
    "anchored_prior",
    "search_frame",
    "search_approx",
]

#: Camera heights above the ground searched when none are given (metres): from low drone or
#: helicopter surveys to high-altitude mapping flights.
DEFAULT_HEIGHT_RANGE_M = (300.0, 6000.0)


def search_frame(ortho: str | Path) -> tuple[CRS, tuple[float, float, float, float]]:
    """The working frame of a search (:func:`~georeg.geo.crs.working_crs` at the ortho's
    centre: its CRS when metric projected and true to scale there, else the UTM zone) and the
    ortho's bounds in it."""
    import rasterio
    import rasterio.coords
    from rasterio.warp import transform_bounds

    from .geo.raster import dataset_bounds, gdal_name

    with rasterio.open(gdal_name(ortho)) as src:
        if src.crs is None:
            raise InputError(f"{ortho}: no CRS; the search needs a georeferenced ortho")
        ocrs = parse_crs(src.crs.to_wkt())
        b = rasterio.coords.BoundingBox(*dataset_bounds(src))
    wcrs = working_crs(ocrs, 0.5 * (b.left + b.right), 0.5 * (b.bottom + b.top))
    if wcrs.equals(ocrs):
        return ocrs, (b.left, b.bottom, b.right, b.top)
    x0, y0, x1, y1 = transform_bounds(ocrs, wcrs, *b)
    return wcrs, (x0, y0, x1, y1)


def _read_warped(
    path: str | Path, wcrs: CRS, box: tuple[float, float, float, float], res: float, bands: int
) -> NDArray[np.float32]:
    """``path`` resampled (area average) to a north-up grid of cell ``res`` over ``box`` in
    ``wcrs``: (bands, h, w) float32, NaN where it has no data."""
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.errors import RasterioIOError
    from rasterio.transform import from_origin
    from rasterio.vrt import WarpedVRT

    from .geo.raster import apply_scaling, gdal_name, palette_rgb

    width = max(int(math.ceil((box[2] - box[0]) / res)), 1)
    height = max(int(math.ceil((box[3] - box[1]) / res)), 1)
    if width * height > 16_000_000:
        raise InputError(
            f"{path}: the search grid would be {width}x{height} cells; give a smaller "
            "--search-area or a higher --height-range minimum"
        )
    source = gdal_name(path)
    with rasterio.open(source) as first:
        if bands > 1 and palette_rgb(first, [1]) is not None and first.count == 1:
            # A palette ortho through GDAL's expansion, so that the colours are averaged; a
            # GDAL before 3.7 (no expand option) averages the indexes.
            expand = f"{source}&expand=rgb" if "?" in source else f"vrt://{source}?expand=rgb"
            try:
                with rasterio.open(expand):
                    source = expand
            except RasterioIOError:
                pass
    with rasterio.open(source) as src:
        idx = list(range(1, min(bands, src.count) + 1))
        with WarpedVRT(
            src,
            crs=wcrs.to_wkt(),
            transform=from_origin(box[0], box[3], res, res),
            width=width,
            height=height,
            resampling=Resampling.average,
        ) as vrt:
            data = np.ma.filled(vrt.read(idx, masked=True).astype(np.float32), np.nan)
        apply_scaling(src, idx, data)
    return data


def _area_off_the_ortho(
    area: Any, src: CRS, wcrs: CRS, obox: tuple[float, float, float, float], ortho: Any
) -> str:
    """The error of a search area that misses the ortho: the ortho's extent in the area's
    CRS and the likely mix-up (degrees in a projected CRS, x and y swapped), as the
    approximate pose's (:func:`georeg.diagnose.position_mix_up`)."""
    from rasterio.warp import transform_bounds

    from . import diagnose

    x0, y0, x1, y1 = (float(v) for v in area)
    try:
        e0, e1, e2, e3 = (float(v) for v in transform_bounds(wcrs, src, *obox))
    except Exception:  # noqa: BLE001 - only for the message
        return f"--search-area {area} does not overlap the ortho {ortho}"
    ext = (e0, e1, e2, e3)
    mid = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
    hint = diagnose.position_mix_up(*mid, src.is_projected, ext, "--search-area").replace(
        "give the CRS as EPSG:4326, or the fields longitude and latitude",
        "give --approx-crs EPSG:4326",
    )
    d = 1 if src.is_projected else 6
    return (
        f"--search-area {x0:.10g},{y0:.10g},{x1:.10g},{y1:.10g} does not overlap the ortho {ortho} "
        f"(extent x {ext[0]:.{d}f}..{ext[2]:.{d}f}, y {ext[1]:.{d}f}..{ext[3]:.{d}f} in "
        f"{src.name})" + (f"; {hint}" if hint else "; check the area and --approx-crs")
    )


def search_approx(
    photo: NDArray[np.floating],
    ortho: str | Path,
    dem: str | Path,
    camera: Camera,
    search_area: tuple[float, float, float, float] | None = None,
    area_crs: Any = None,
    height_range: tuple[float, float] | None = None,
    options: SearchOptions | None = None,
    altitude_range: tuple[float, float] | None = None,
) -> tuple[list[ApproxPose], SearchResult, CRS]:
    """Candidate approximate poses of a near-vertical photo from the reference alone.

    Parameters
    ----------
    photo : (h, w) array
        Grey photo.
    ortho, dem : path
        Reference rasters (any CRS).
    camera : Camera
    search_area : (minx, miny, maxx, maxy), optional
        Where the camera may be, in ``area_crs`` (default: the whole ortho).
    area_crs : CRS-like, optional
        CRS of ``search_area`` (default the ortho's).
    height_range : (min, max), optional
        Camera height above the ground, metres (default :data:`DEFAULT_HEIGHT_RANGE_M`).
    options : SearchOptions, optional
    altitude_range : (min, max), optional
        Instead of ``height_range``: the camera's height in the DEM's datum, metres (a GNSS
        altitude), made heights above the ground with the median terrain height under the
        search area.

    Returns
    -------
    (priors, result, working_crs)
        Priors for the candidates worth a guided solve (the best peak and those scoring at
        least 0.8 of it), best first, whether the best peak is significant or not
        (``result.significant``; the caller decides); the search's result; the frame it ran
        in.
    """
    from rasterio.warp import transform_bounds

    wcrs, obox = search_frame(ortho)
    if search_area is None:
        box = obox
    else:
        src = parse_crs(area_crs) if area_crs is not None else None
        if src is None:
            import rasterio

            from .geo.raster import gdal_name

            with rasterio.open(gdal_name(ortho)) as ds:
                src = parse_crs(ds.crs.to_wkt())
        x0, y0, x1, y1 = (float(v) for v in search_area)
        if not (x1 > x0 and y1 > y0):
            raise InputError(f"--search-area: needs minx < maxx and miny < maxy, got {search_area}")
        bx0, by0, bx1, by1 = transform_bounds(src, wcrs, x0, y0, x1, y1)
        box = (bx0, by0, bx1, by1)
        box = (
            max(box[0], obox[0]),
            max(box[1], obox[1]),
            min(box[2], obox[2]),
            min(box[3], obox[3]),
        )
        if not (box[2] > box[0] and box[3] > box[1]):
            raise InputError(_area_off_the_ortho(search_area, src, wcrs, obox, ortho))
    # The terrain under the area, on a grid of at most 256 cells a side.
    heights = _read_warped(dem, wcrs, box, max(box[2] - box[0], box[3] - box[1]) / 256, 1)[0]
    if not np.isfinite(heights).any():
        raise InputError(f"{dem}: no heights under the search area")
    ground = float(np.nanmedian(heights))
    hr = height_range or DEFAULT_HEIGHT_RANGE_M
    if altitude_range is not None and height_range is None:
        a0, a1 = (float(v) for v in altitude_range)
        if a1 - ground <= 1.0:
            raise InputError(
                f"the camera's altitude {a0:g}..{a1:g} m is below the terrain under the "
                f"search area ({ground:.0f} m, {dem}): is it in another vertical datum or unit?"
            )
        hr = (max(a0 - ground, 1.0), a1 - ground)
    opt = options or SearchOptions()
    h, w = photo.shape
    short_min = min(w, h) * hr[0] / camera.f
    pad = 0.5 * max(w, h) * hr[1] / camera.f
    # An area smaller than the footprint (a GNSS position's few tens of metres) is searched
    # on the footprint's scale: the grid spans the area and a footprint around it.
    res = min(
        max(box[2] - box[0], box[3] - box[1], 2.0 * pad) / opt.max_search_px,
        short_min / (math.sqrt(2.0) * opt.min_template_px),
    )
    big = (box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad)
    grey = _read_warped(ortho, wcrs, big, res, 3)
    # The bands' mean where any is valid (NaN elsewhere), without nanmean's warning on the
    # cells off the ortho.
    ok = np.isfinite(grey)
    n = ok.sum(axis=0)
    mean = np.where(ok, grey, 0.0).sum(axis=0) / np.maximum(n, 1)
    grey2 = np.where(n > 0, mean, np.nan).astype(grey.dtype)
    result = global_search(
        np.asarray(photo, dtype=np.float32),
        camera,
        grey2,
        (res, 0.0, big[0], 0.0, -res, big[3]),
        box,
        hr,
        opt,
    )
    priors = []
    top = result.candidates[0]
    for c in result.candidates:
        # Only peaks close to the best one in score are worth a guided solve.
        if c is not top and c.score < 0.8 * top.score:
            continue
        gz = _height_at(heights, box, c.x, c.y, ground)
        priors.append(anchored_prior(c, result, wcrs, gz))
    return priors, result, wcrs


#: Tilt from nadir (degrees, one sigma, about each image axis) the global search's prior
#: admits: the search assumes a vertical view, and its 3-sigma windows then cover photos up
#: to about 9 degrees off nadir (the correlation finds those within ~5-10, ``georeg.search``).
SEARCH_TILT_SIGMA_DEG = 3.0


def anchored_prior(
    c: SearchCandidate, result: SearchResult, crs: CRS, ground_z: float
) -> ApproxPose:
    """The approximate pose of a search candidate, anchored on the ground point it pins.

    The candidate says where the photo's centre sees the ground (G, at ``ground_z``), the
    range to it and the heading; it says nothing of the tilt, which moves the camera by
    about ``-range tilt`` without moving G in the image. The prior is the vertical camera
    above G with :func:`~georeg.features.matching.anchored_pose_cov` as its window
    covariance: G within 2 search cells (the peak's grid; each coordinate one sigma), the
    range within one relative height step, the tilt within :data:`SEARCH_TILT_SIGMA_DEG`,
    the heading within half a heading step (the refined sweep's step). The scalar sigmas are
    the marginal ones of that covariance (the reference window and the retries use them).

    Parameters
    ----------
    c : SearchCandidate
    result : SearchResult
        Its search (steps and resolution).
    crs : CRS
        The search's working frame (that of ``c``).
    ground_z : float
        Terrain height at (c.x, c.y) (metres).

    Returns
    -------
    ApproxPose
    """
    H = c.height_m
    s_g = 2.0 * result.resolution_m
    s_r = result.height_step * H
    s_t = SEARCH_TILT_SIGMA_DEG
    s_h = 0.5 * result.heading_step_deg
    pose = Pose.from_heading_pitch_roll([c.x, c.y, ground_z + H], c.heading_deg, 0.0, 0.0)
    cov = anchored_pose_cov(
        pose, H, sigma_ground_m=s_g, sigma_range_m=s_r, sigma_tilt_deg=s_t, sigma_roll_deg=s_h
    )
    return ApproxPose(
        crs=crs,
        x=c.x,
        y=c.y,
        z=ground_z + H,
        heading=c.heading_deg,
        pitch=0.0,
        roll=0.0,
        sigma_xy_m=float(math.sqrt(0.5 * (cov[0, 0] + cov[1, 1]))),
        sigma_z_m=float(max(math.sqrt(cov[2, 2]), 10.0)),
        sigma_angle_deg=max(s_t, s_h),
        pose_cov=cov,
    )


def _height_at(
    heights: NDArray[np.float32],
    box: tuple[float, float, float, float],
    x: float,
    y: float,
    default: float,
) -> float:
    """The DEM grid ``heights`` (north-up over ``box``) at (x, y), nearest cell; ``default``
    where it has none."""
    h, w = heights.shape
    col = int(min(max((x - box[0]) / (box[2] - box[0]) * w, 0), w - 1))
    row = int(min(max((box[3] - y) / (box[3] - box[1]) * h, 0), h - 1))
    v = float(heights[row, col])
    return v if math.isfinite(v) else default
