"""``georeg ortho``: orthorectify a photo with a known pose (e.g. the RESULT.json of ``solve``)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
import numpy as np
from pyproj import CRS

from .._jsonfile import read_json
from ..camera import Camera, Pose
from ..camera_formats import read_camera
from ..errors import InputError
from ..geo.crs import horizontal_crs, is_metric_projected, parse_crs
from ..geo.raster import Raster
from ..geo.units import format_cell_size
from ..photo import read_colour_photo
from . import (
    camera_option,
    crs_option,
    dem_nodata_option,
    dem_option,
    handle_errors,
    max_size_option,
    out_file_option,
    parse_pose,
)

if TYPE_CHECKING:
    from ..ortho import OrthoGrid

#: Default of ``--max-size``: the largest orthophoto written, GB uncompressed.
DEFAULT_MAX_SIZE_GB = 2.0

#: RESULT.json schema versions this reader understands (``None``: files written before the
#: ``schema`` field, georeg 0.1).
_READABLE_SCHEMAS = (None, "georeg-result/2")


def pose_from_result_json(path: Path) -> tuple[Pose, CRS]:
    """Pose and its CRS from a RESULT.json of ``georeg solve`` or ``resect``
    (:func:`pose_frames_from_result_json` without the working CRS)."""
    pose, crs, _ = pose_frames_from_result_json(path)
    return pose, crs


def _not_a_result(d: dict[str, Any]) -> str:
    """What a JSON without a RESULT.json's fields looks like instead, for the error: an
    APPROX.json (its prior, not a solved pose) or a camera file; else ""."""
    if {"x", "y", "z"} <= set(d) or {"latitude", "longitude"} <= set(d):
        return (
            " (this looks like an APPROX.json, the approximate pose: solve the photo first, "
            "georeg solve ... --out RESULT.json, or give a known pose with --pose)"
        )
    if {"focal_px", "focal_mm", "focal_len", "im_size"} & set(d):
        return " (this looks like a camera file: give it as --camera)"
    return ""


def pose_frames_from_result_json(path: Path) -> tuple[Pose, CRS, CRS | None]:
    """Pose, its CRS and the CRS it was solved in from a RESULT.json of ``georeg solve`` or
    ``resect``.

    Reads ``crs``, ``center`` and ``heading_deg``, ``pitch_deg``, ``roll_deg`` (heading
    relative to the CRS's grid north) of the schema ``georeg-result/2``
    (``docs/result.schema.json``) and of the earlier files without a ``schema`` field (``crs``
    a string or an object). Also accepts a truth JSON of ``georeg synth`` (``crs`` and
    ``pose`` with ``center``, ``R``).

    Parameters
    ----------
    path : Path

    Returns
    -------
    (Pose, pyproj.CRS, pyproj.CRS or None)
        The pose in ``crs``, ``crs``, and ``working_crs`` (None when the file has none).

    Raises
    ------
    InputError
        Unreadable, an unknown schema version, a failed result, no CRS, or a missing or
        invalid pose field; the message names the file.
    """
    d = read_json(path, "pose file")
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a JSON object")
    schema = d.get("schema")
    if schema not in _READABLE_SCHEMAS:
        known = ", ".join(s for s in _READABLE_SCHEMAS if s is not None)
        raise InputError(
            f"{path}: RESULT.json schema {schema!r} is not one this georeg reads ({known}); "
            "use the georeg version that wrote it, or give the pose with --pose"
        )
    if d.get("status", "ok") != "ok":
        raise InputError(
            f"{path}: a failed result (status {d.get('status')!r}) has no pose: "
            f"{d.get('error', 'no reason given')}"
        )
    if "crs" not in d:
        raise InputError(f"{path}: field 'crs' is required{_not_a_result(d)}")
    c = d["crs"]
    if c is None:
        raise InputError(
            f"{path}: field 'crs' is null (the result was written without a CRS, e.g. "
            "`georeg resect` without --crs); give the pose with --pose and --pose-crs"
        )
    try:
        crs = parse_crs(c.get("wkt") or c.get("epsg") if isinstance(c, dict) else c)
    except InputError as e:
        raise InputError(f"{path}: {e}") from None
    wc = d.get("working_crs")
    working = None
    if wc is not None:
        try:
            working = parse_crs(wc.get("wkt") or wc.get("epsg") if isinstance(wc, dict) else wc)
        except InputError as e:
            raise InputError(f"{path}: working_crs: {e}") from None
    try:
        if "pose" in d and isinstance(d["pose"], dict) and "R" in d["pose"]:
            pose = Pose(np.asarray(d["pose"]["R"], float), np.asarray(d["pose"]["center"], float))
        else:
            cen = d["center"]
            center = np.array([float(cen["x"]), float(cen["y"]), float(cen["z"])])
            hpr = (float(d["heading_deg"]), float(d["pitch_deg"]), float(d["roll_deg"]))
            pose = Pose.from_heading_pitch_roll(center, *hpr)
    except KeyError as e:
        raise InputError(f"{path}: field {e} is required{_not_a_result(d)}") from None
    except (TypeError, ValueError, OverflowError) as e:
        raise InputError(f"{path}: invalid pose field ({e})") from None
    return pose, crs, working


@click.command("ortho")
@click.argument("photo", type=click.Path(dir_okay=False, path_type=Path))
@dem_option(
    "DEM (GeoTIFF/COG, VRT, .asc, ...), in the camera height's vertical datum. Heights in "
    "metres, or in the unit the file states (band unit tag: ft, US survey ft, cm, ...; or the "
    "vertical CRS of a compound CRS such as EPSG:6360)."
)
@camera_option(
    help="Camera file (as for solve, docs/formats.md). Without it: the camera that "
    "--pose-json's RESULT.json records (a solve without a camera file), else PHOTO's own "
    "tags (DJI's calibration, else the EXIF focal length).",
    required=False,
)
@click.option(
    "--pose-json",
    "pose_json",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="RESULT.json of `georeg solve` (or a synth truth JSON), or an exterior-orientation "
    "file with the photo's row, taken as exact: Orthority's exterior CSV or GeoJSON, OpenSfM's "
    "reconstruction.json, a flight's exterior_orientations.csv (in --pose-crs, else the "
    "DEM's CRS, if it names none).",
)
@click.option("--pose", "pose_text", default=None, help="Pose as x,y,z,heading,pitch,roll.")
@click.option(
    "--pose-crs",
    "pose_crs_text",
    default=None,
    help="CRS of --pose (default: the DEM's CRS; projected or geographic).",
)
@click.option(
    "--crs",
    default=None,
    help=(
        "CRS of the orthophoto (default: the pose's CRS, its horizontal part). The photo is "
        "rectified in a metric frame true to scale at the photo (the result's working_crs, "
        "else the UTM zone when the pose's CRS is not one, e.g. Web Mercator or degrees)."
    ),
)
@click.option(
    "--resolution",
    type=float,
    default=None,
    help="Cell size in the units of --crs (degrees for EPSG:4326; default: the photo's GSD).",
)
@dem_nodata_option()
@click.option("--occlusion", is_flag=True, help="Mark ground hidden by the terrain as nodata.")
@click.option("--alpha", is_flag=True, help="Write an alpha band instead of nodata = 0.")
@max_size_option(
    DEFAULT_MAX_SIZE_GB,
    "Largest orthophoto to write, GB uncompressed; a larger grid is refused before "
    "anything is allocated.",
)
@out_file_option("out_path", "Output orthophoto GeoTIFF.")
@handle_errors
def ortho_command(
    photo: Path,
    dem: Path,
    camera_path: Path | None,
    pose_json: Path | None,
    pose_text: str | None,
    pose_crs_text: str | None,
    crs: str | None,
    resolution: float | None,
    dem_nodata: float | None,
    occlusion: bool,
    alpha: bool,
    max_size_gb: float,
    out_path: Path,
) -> None:
    """Orthorectify PHOTO onto the DEM with a known pose, write a GeoTIFF.

    The output grid is computed from the footprint and the resolution first and refused when
    larger than --max-size; the file is then written block by block (tiled GeoTIFF), so
    memory is bounded by a block, not by the output.
    """
    from ..geo.raster import raster_crs
    from ..ortho import ortho_grid, orthorectify_to_file, pose_in_frame, read_photo_dem
    from ..pipeline.photo_input import _check_centre_without_size

    if not out_path.parent.is_dir():
        raise InputError(f"{out_path}: directory {out_path.parent} does not exist")
    if out_path.suffix.lower() not in (".tif", ".tiff"):
        # It was written as a GeoTIFF whatever the name (o.png, o.jpg: a TIFF that viewers,
        # and GDAL's PNG and JPEG drivers, refuse or misread).
        raise InputError(
            f"--out {out_path}: the orthophoto is written as a GeoTIFF: give a .tif name "
            "(gdal_translate converts it to another format afterwards)"
        )
    if (pose_json is None) == (pose_text is None):
        raise InputError("give exactly one of --pose-json RESULT.json or --pose x,y,z,h,p,r")
    if resolution is not None and not (math.isfinite(resolution) and resolution > 0):
        raise InputError(f"--resolution must be > 0, got {resolution}")
    from ..photo import photo_size

    if camera_path is not None:
        camera = read_camera(camera_path, size=lambda: photo_size(photo))  # of several, the photo's
    else:
        camera = _camera_without_file(photo, pose_json)
    # The photo's size is checked against the camera from its header, before the decode (a
    # 12000 x 9000 photo takes seconds and gigabytes to decode).
    img = read_colour_photo(photo, camera)
    working = None
    if pose_json is not None and _is_pose_table(pose_json):
        pose_in, pose_crs = _pose_from_table(pose_json, photo, pose_crs_text, dem)
    elif pose_json is not None:
        pose_in, pose_crs, working = pose_frames_from_result_json(pose_json)
        _check_result_of_photo(pose_json, photo)
    else:
        assert pose_text is not None
        pose_crs = crs_option(pose_crs_text, "--pose-crs") or raster_crs(dem)
        pose_in = parse_pose(pose_text)
    # Rectified in a metric, conformal frame true to scale at the photo (the solve's working
    # frame); written in --crs, else the pose's CRS (its horizontal part).
    pose, frame = pose_in_frame(pose_in, pose_crs, working)
    _check_pose_on_dem(dem, pose_in, pose_crs, pose, frame)
    out_crs = crs_option(crs, "--crs") or horizontal_crs(pose_crs)
    out_res_m = resolution if is_metric_projected(out_crs) else None
    if camera.size is None:
        size = (int(img.shape[1]), int(img.shape[0]))
        camera = replace(camera, size=size)
        _check_centre_without_size(photo, camera, size)  # as solve: another image's camera?
    dem_r = read_photo_dem(dem, camera, pose, frame, resolution_m=out_res_m, dem_nodata=dem_nodata)
    grid = ortho_grid(camera, pose, dem_r, resolution=resolution, crs=out_crs)
    bands = (img.shape[2] if img.ndim == 3 else 1) + (1 if alpha else 0)
    _check_size(grid, bands, img.dtype, max_size_gb, resolution, pose, camera, dem_r)
    _check_not_coarser_than_the_photo(grid, resolution, pose, camera, dem_r)
    grid, seen = orthorectify_to_file(
        out_path, img, camera, pose, dem_r, grid=grid, occlusion=occlusion, alpha=alpha
    )
    h_o, w_o = grid.shape
    left, top = grid.transform.c, grid.transform.f
    centre = (left + grid.transform.a * w_o / 2, top + grid.transform.e * h_o / 2)
    cell = format_cell_size(grid.resolution, grid.crs, at=centre)  # degrees for EPSG:4326
    click.echo(f"wrote {out_path}: {w_o} x {h_o} cells of {cell}, {100.0 * seen:.1f} % seen")


def _camera_without_file(photo: Path, pose_json: Path | None) -> Camera:
    """No --camera: the camera RESULT.json records (a solve that took it from the photo's
    tags), else the photo's tags' own."""
    import json

    from ..exif_camera import camera_from_tags

    if pose_json is not None:
        try:
            recorded = json.loads(pose_json.read_text()).get("camera")
        except (OSError, ValueError, AttributeError):
            recorded = None  # read again, and its errors said, with the pose
        if isinstance(recorded, dict):
            return Camera.from_dict(recorded, source=f"{pose_json}: camera")
    return camera_from_tags(photo).camera


def _is_pose_table(path: Path) -> bool:
    """Whether ``--pose-json`` is a table of poses (a CSV, Orthority's GeoJSON, OpenSfM's
    reconstruction) rather than one RESULT.json: users orthorectify with the exterior
    orientation their aerotriangulation or SfM wrote, which said "not valid JSON"."""
    from ..approx import _starts_with_brace
    from ..approx_geojson import is_orthority_geojson
    from ..approx_opensfm import is_opensfm_reconstruction

    if path.suffix.lower() != ".json" and not _starts_with_brace(path):
        return path.is_file()  # a CSV table (a missing file is reported as a RESULT.json)
    try:
        d = read_json(path, "pose file")
    except InputError:
        return False  # reported by the RESULT.json reader
    return is_orthority_geojson(d) or is_opensfm_reconstruction(d)


def _pose_from_table(path: Path, photo: Path, crs_text: str | None, dem: Path) -> tuple[Pose, CRS]:
    """The photo's row of an exterior-orientation table as an exact pose in the table's CRS,
    else --pose-crs, else the DEM's (as for --pose); the prior's sigmas it carries mean
    nothing here."""
    from ..approx import read_approx
    from ..geo.raster import raster_crs

    user = crs_option(crs_text, "--pose-crs")
    a = read_approx(path, photo, crs=user, default_crs=lambda: raster_crs(dem))
    return Pose.from_heading_pitch_roll((a.x, a.y, a.z), a.heading, a.pitch, a.roll), a.crs


def _check_result_of_photo(pose_json: Path, photo: Path) -> None:
    """Refuse a RESULT.json solved from another photo (by name and content, as its inputs
    record them): another photo's pose rectifies PHOTO to a plausible, wrong orthophoto
    (a shifted list of results in a script), silently. The same name with other content
    (the photo re-saved since) is a warning. Nothing is checked for a result that records
    no photo, or a film scan's (whose frame image is rectified, not the scan)."""
    import warnings

    from ..formats import file_record

    d = read_json(pose_json, "pose file")
    rec = ((d.get("inputs") or {}).get("files") or {}).get("photo") if isinstance(d, dict) else None
    if not isinstance(rec, dict) or "interior_orientation" in d or not rec.get("sha256"):
        return
    solved = str(rec.get("path", ""))
    same_name = Path(solved).name == photo.name
    if file_record(photo)["sha256"] == rec["sha256"]:
        return
    if same_name:
        warnings.warn(
            f"--pose-json {pose_json}: its photo {solved} had other content when it was solved "
            f"(sha256 {str(rec['sha256'])[:12]}...): {photo} changed since (re-exported, "
            "edited?); the pose may not fit it",
            UserWarning,
            stacklevel=2,
        )
        return
    raise InputError(
        f"--pose-json {pose_json}: the result of another photo ({solved}), not of {photo} "
        "(neither its name nor its content match): give the RESULT.json of this photo, or "
        "the pose with --pose"
    )


def _check_pose_on_dem(dem: Path, pose_in: Pose, pose_crs: CRS, pose: Pose, frame: CRS) -> None:
    """Refuse a pose whose view (ten heights around it) misses the DEM, naming the pose as
    given, the DEM's extent in its CRS and the likely mix-up (x and y swapped, degrees in a
    projected CRS), as the solve does; the DEM read said only 'the requested bounds do not
    overlap the raster'."""
    from ..approx import ApproxPose
    from ..geo.cover import check_overlap

    x, y, z = (float(v) for v in pose_in.center)
    given = ApproxPose(pose_crs, x, y, z, *pose_in.heading_pitch_roll())
    check_overlap(dem, pose, frame, approx=given, what="the pose")


def _check_size(
    grid: OrthoGrid,
    bands: int,
    dtype: Any,
    max_size_gb: float,
    resolution: float | None,
    pose: Pose,
    camera: Camera,
    dem: Raster,
) -> None:
    """Refuse, on one line, an output grid above ``max_size_gb``: its size in cells and GB,
    and a resolution that fits (at least the photo's GSD)."""
    from ..ortho import gsd_resolution

    size = grid.nbytes(bands, dtype)
    limit = max_size_gb * 1e9
    if size <= limit:
        return
    rx, ry = grid.resolution
    # Cells scale with 1 / resolution^2; 1 % over the square root leaves room for rounding.
    fit = max(rx, ry) * math.sqrt(size / limit) * 1.01
    try:
        gsd = max(gsd_resolution(pose, camera, dem, grid.crs))
    except InputError:
        gsd = fit
    if gsd >= fit:
        hint = f"e.g. {gsd:g} (the photo's GSD; {_round_up(fit):g} is the finest that fits)"
    else:
        hint = f"e.g. {_round_up(fit):g} (the finest that fits; the photo's GSD is {gsd:g})"
    given = f"--resolution {resolution:g}" if resolution is not None else "--resolution (default)"
    raise InputError(
        f"{given}: the orthophoto would be {grid.width} x {grid.height} cells x {bands} "
        f"bands = {size / 1e9:.3g} GB, above --max-size {max_size_gb:g} GB; use a coarser "
        f"--resolution, {hint}, or raise --max-size"
    )


def _check_not_coarser_than_the_photo(
    grid: OrthoGrid, resolution: float | None, pose: Pose, camera: Camera, dem: Raster
) -> None:
    """Refuse a --resolution that leaves the orthophoto under two cells a side: metres given
    for a CRS in degrees (--crs EPSG:4326 --resolution 0.5 wrote one cell of 0.5 degrees,
    46 km, "0.0 % seen", exit 0), or a cell far coarser than the footprint."""
    from ..ortho import gsd_resolution

    if resolution is None or min(grid.width, grid.height) >= 2:
        return
    try:
        gsd = f"; the photo's GSD is {max(gsd_resolution(pose, camera, dem, grid.crs)):.3g}"
    except InputError:
        gsd = ""
    unit = str(grid.crs.axis_info[0].unit_name) if grid.crs.axis_info else "the CRS's unit"
    raise InputError(
        f"--resolution {resolution:g}: the orthophoto would be {grid.width} x {grid.height} "
        f"cells, coarser than the photo's footprint: the resolution is in the units of "
        f"{grid.crs.name} ({unit}){gsd}"
    )


def _round_up(v: float) -> float:
    """``v`` rounded up to two significant digits."""
    step = 10.0 ** (math.floor(math.log10(v)) - 1)
    return float(f"{math.ceil(v / step - 1e-9) * step:.2g}")
