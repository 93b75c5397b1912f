"""``georeg solve`` (photo -> pose) and ``georeg demo`` (the whole pipeline on the sample scene)."""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import click
from click.core import ParameterSource

from .. import _jit
from .._checks import MIN_CONSENSUS, TEMPLATE_PX_RANGE
from .._timing import collect, process_seconds, stage
from ..errors import InputError
from . import (
    OutFile,
    camera_option,
    crs_option,
    dem_nodata_option,
    dem_option,
    handle_errors,
    ortho_option,
    writable_dir,
    writable_file,
)

# Only click and the standard library at import time: the commands check their inputs and
# print the compile notice of a cold kernel cache before importing numpy, rasterio, numba and
# the pipeline (seconds of CPU on a first run).
if TYPE_CHECKING:
    from pyproj import CRS

    from ..approx import ApproxPose
    from ..camera import Camera
    from ..exif_camera import TagCamera
    from ..pipeline import GeoregResult
    from ..scan import InteriorOrientation, RectifiedScan


class _Progress:
    """One status line on stderr that updates in place while landmarks are matched.

    On a terminal the line is rewritten (carriage return, then clear to the end of the line)
    at most every ~0.1 s and finished with a newline when a stage completes; elsewhere (a log
    file, a pipe) only the completed stage is written, so logs get one clean line per stage.
    """

    def __init__(self, stream: TextIO | None = None, min_interval_s: float = 0.1) -> None:
        self.stream: TextIO = stream if stream is not None else sys.stderr
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):  # closed or file-like without isatty
            self.tty = False
        self.min_interval_s = min_interval_s
        self._last = -math.inf
        self._open = False

    def __call__(self, stage: str, i: int, n: int) -> None:
        done = i >= n
        now = time.monotonic()
        if not done and (not self.tty or now - self._last < self.min_interval_s):
            return
        self._last = now
        text = f"{stage}: {i}/{n} landmarks"
        if self.tty:
            self.stream.write("\r\x1b[K" + text + ("\n" if done else ""))
            self._open = not done
        elif done:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End an unfinished line (e.g. when a stage failed halfway)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False


def _progress(quiet: bool) -> _Progress | None:
    return None if quiet else _Progress()


def _verbose_timings(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Take the command's ``verbose`` flag; when set, time the stages of the call
    (:mod:`georeg._timing`) and print them on stderr afterwards, failed or not, after the
    process's start-up: the interpreter and click, then the import of this command's module
    (click and the standard library; numpy, OpenCV, rasterio and pyproj count in the inputs
    stage, numba, scipy and the pipeline in their own). Kernels loaded from numba's cache
    count in the stage that first calls them."""

    @functools.wraps(fn)
    def wrapper(*args: Any, verbose: bool = False, **kwargs: Any) -> Any:
        if not verbose:
            return fn(*args, **kwargs)
        from . import cli

        started = process_seconds()  # at the call: start-up and imports
        # The process's start-up only before its first solve (not a later in-process call).
        imports = getattr(cli, "load_seconds", {}).pop("solve", None)
        before: dict[str, float] = {}
        if imports is not None:
            if started is not None:
                before["start-up (python, click)"] = max(started - imports, 0.0)
            before["imports (solve's modules)"] = imports
        try:
            with collect() as t:
                return fn(*args, **kwargs)
        finally:
            click.echo(t.after(before).table("time per stage (wall)"), err=True)

    return wrapper


def _centre_lines(r: GeoregResult) -> list[str]:
    """x, y in the result CRS's axis unit (degrees with enough digits for a centimetre, feet),
    z in metres; the standard deviations are metres of the working frame."""
    from ..geo.crs import vertical_unit
    from ..geo.units import axis_symbol, unit_symbol

    c, s = r.center, r.std
    unit = axis_symbol(r.crs)
    zunit = unit_symbol(vertical_unit(r.crs)[0])
    if unit == " m":
        xy = [f"{c[0]:.2f} m (sd {s['x']:.2f})", f"{c[1]:.2f} m (sd {s['y']:.2f})"]
    else:
        digits = 8 if unit == "°" else 2
        xy = [f"{v:.{digits}f}{unit} (sd {s[k]:.2f} m)" for v, k in zip(c[:2], "xy", strict=True)]
    return [
        f"camera centre     x = {xy[0]}",
        f"                  y = {xy[1]}",
        f"                  z = {c[2]:.2f} m (sd {s['z']:.2f})"
        if zunit == " m"
        else f"                  z = {c[2]:.2f}{zunit} (sd {s['z']:.2f} m)",
    ]


def _given_on_command_line(param: str) -> bool:
    """Whether the current command's option ``param`` was typed (not its default)."""
    ctx = click.get_current_context(silent=True)
    return ctx is not None and ctx.get_parameter_source(param) is ParameterSource.COMMANDLINE


def format_result(r: GeoregResult) -> str:
    res = r.resection
    s = r.std
    lines = [
        f"crs               = {r.crs.name}",
        *_centre_lines(r),
        f"heading           = {r.heading_deg:.4f} deg grid, {r.true_heading_deg:.4f} true "
        f"(sd {s['heading']:.4f})",
        f"pitch, roll       = {r.pitch_deg:.4f}, {r.roll_deg:.4f} deg "
        f"(sd {s['pitch']:.4f}, {s['roll']:.4f})",
        f"landmarks         = {len(r.landmarks)} selected, "
        f"{sum(m.ok for m in r.matches)} matched, {res.n_inliers} in the consensus",
        f"rmse              = {res.rmse_px:.3f} px, sigma0 {res.sigma0:.2f}, "
        f"{r.iterations} rounds, {res.trials} triples",
    ]
    for a in res.alternatives:
        lines.append(
            f"AMBIGUITY: another pose explains {a.n_inliers} landmarks (fit cost "
            f"x{a.cost_ratio:.2f})"
        )
    lines.extend(f"WARNING: {w}" for w in r.warnings)
    return "\n".join(lines)


@click.command("solve")
# A folder is named by the photo reader, with the command that takes one.
@click.argument("photo", type=click.Path(dir_okay=True, path_type=Path))
@ortho_option()
@dem_option()
@camera_option(
    help="Camera file, format detected by content: georeg camera JSON, Orthority interior "
    "parameters (YAML/JSON), OpenSfM/ODM cameras.json or reconstruction.json, COLMAP "
    "cameras.txt, an OpenCV calibration (FileStorage YAML/XML/JSON) or a Metashape "
    "calibration XML (docs/formats.md). Without it, the camera is taken from PHOTO's own "
    "tags (DJI's calibration, else the EXIF focal length), with their uncertainty in the std.",
    required=False,
)
@click.option(
    "--approx",
    "approx_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Approximate pose: APPROX.json, or a table with a row per photo (georeg's flight CSV, "
    "Orthority's exterior CSV or GeoJSON, Pix4D's calibrated external parameters, "
    "Metashape's camera reference export, a drone geotag CSV, OpenSfM's "
    "reconstruction.json) whose photo name is PHOTO's name or stem.",
)
@click.option(
    "--approx-xyzhpr",
    default=None,
    help="Approximate pose as x,y,z,heading,pitch,roll in --approx-crs.",
)
@click.option(
    "--approx-opk",
    default=None,
    help="Approximate pose as x,y,z,omega,phi,kappa (degrees, about the grid axes of the "
    "projected --approx-crs).",
)
@click.option(
    "--search-area",
    default=None,
    help="Without an approximate pose: where the camera may be, MINX,MINY,MAXX,MAXY in "
    "--approx-crs (default the ortho's CRS); runs the global search (near-vertical photos).",
)
@click.option(
    "--height-range",
    default=None,
    help="Without an approximate pose: camera height above the ground, MIN,MAX metres "
    "(default 300,6000); runs the global search.",
)
@click.option(
    "--approx-crs",
    default=None,
    help="CRS of --approx-xyzhpr and --approx-opk, and of an --approx CSV that names none "
    "(default: the ortho's CRS).",
)
@click.option(
    "--landmarks",
    "landmarks_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help=(
        "Landmark list: CSV id,x,y[,z] in the ortho's CRS, or GeoJSON points (in its crs "
        "member's CRS, else longitude/latitude when the coordinates are degrees, else the "
        "ortho's CRS)."
    ),
)
@click.option("--crs", default=None, help="CRS of the result (default: ortho's or its UTM zone).")
@dem_nodata_option()
@click.option(
    "--landmark-count",
    type=click.IntRange(MIN_CONSENSUS),
    default=150,
    show_default=True,
    help="Landmarks to select automatically from the ortho (not with --landmarks).",
)
@click.option(
    "--template-px",
    type=click.IntRange(*TEMPLATE_PX_RANGE),
    default=None,
    help="Correlation template side in pixels of the pyramid level matched (default: from "
    "that level's size, 24-48).",
)
@click.option(
    "--refine-template-scale",
    type=click.FloatRange(1.0),
    default=2.0,
    show_default=True,
    help="After the rounds converge, match once more with templates this many times larger "
    "and keep them unless the pose they give is less certain (1: skip; faster).",
)
@click.option(
    "--local-contrast/--no-local-contrast",
    default=False,
    show_default=True,
    help="Fit the final matches on both images' local contrast: for a reference in another "
    "band, season or sensor (not for a mosaic of other views of the same scene).",
)
@click.option(
    "--photo-level",
    type=str,
    default="auto",
    show_default=True,
    help="Pyramid level to match the photo at (decimated by 2**LEVEL), or 'auto': the "
    "coarsest level still as fine as the reference ortho.",
)
@click.option(
    "--ortho-sigma",
    type=click.FloatRange(0.0),
    default=None,
    help="Horizontal accuracy of the ortho, metres, one sigma per axis (default: the file's "
    "metadata, else one ortho pixel).",
)
@click.option(
    "--dem-sigma",
    type=click.FloatRange(0.0),
    default=None,
    help="Vertical accuracy of the DEM, metres, one sigma (default: the file's metadata, else "
    "a tenth of a DEM cell, or the relief its cells cannot hold where that is more).",
)
@click.option(
    "--interior-sigma",
    default=None,
    metavar="FOCAL_PCT,PP_PX[,ASPECT_PCT]",
    help="Accuracy of the camera's interior orientation, one sigma: focal length in percent, "
    "principal point in pixels and optionally the aspect fx/fy in percent, included in the "
    "std (default: 0,0 with --camera; the tags' own without it, docs/conventions.md).",
)
@click.option(
    "--prediction",
    type=click.Choice(["render", "plane"]),
    default="render",
    show_default=True,
    help="Predict the photo by rendering the reference through the DEM, or by warping chips "
    "through local planes (the earlier matcher).",
)
@click.option(
    "--out",
    "out_path",
    type=OutFile(json="RESULT.json"),
    default=None,
    callback=writable_file,
    help="Write RESULT.json here.",
)
@click.option(
    "--frame-image",
    "frame_image",
    type=OutFile(),
    default=None,
    callback=writable_file,
    help="With a film camera: write the scan resampled into its frame image (the image the "
    "pose and RESULT.json's image coordinates refer to) here, .tif or .png.",
)
@click.option(
    "--report",
    "report_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    callback=writable_dir,
    help="Write the photo's report here (index.html and PNG figures: landmarks, residuals, "
    "correlation surfaces, footprint; needs matplotlib).",
)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--quiet", is_flag=True, help="No progress output.")
@click.option(
    "--verbose",
    "-v",
    is_flag=True,
    help="Print the wall time of each stage on stderr (start-up, photo, scene, landmarks, "
    "matching, resection, refinement, writing).",
)
@handle_errors
@_verbose_timings
def solve_command(
    photo: Path,
    ortho: Path,
    dem: Path,
    camera_path: Path | None,
    approx_path: Path | None,
    approx_xyzhpr: str | None,
    approx_opk: str | None,
    search_area: str | None,
    height_range: str | None,
    approx_crs: str | None,
    landmarks_path: Path | None,
    crs: str | None,
    dem_nodata: float | None,
    landmark_count: int,
    template_px: int | None,
    refine_template_scale: float,
    local_contrast: bool,
    photo_level: str,
    ortho_sigma: float | None,
    dem_sigma: float | None,
    interior_sigma: str | None,
    prediction: str,
    out_path: Path | None,
    frame_image: Path | None,
    report_dir: Path | None,
    seed: int,
    quiet: bool,
) -> None:
    """Find where PHOTO was taken from, using ORTHO and DEM."""
    from ..formats import (
        NOT_RESULT_OPTIONS,
        command_inputs,
        created_utc,
        georeg_result_to_dict,
        write_json,
    )

    if report_dir is not None:
        from ..photo_report import _pyplot

        if not report_dir.parent.is_dir():
            raise InputError(f"{report_dir}: directory {report_dir.parent} does not exist")
        _pyplot()  # matplotlib missing: said before the solve
    created_utc()  # likewise a malformed SOURCE_DATE_EPOCH (the result's time stamp)
    given = [
        o
        for o, v in (
            ("--approx", approx_path),
            ("--approx-xyzhpr", approx_xyzhpr),
            ("--approx-opk", approx_opk),
        )
        if v is not None
    ]
    if len(given) > 1:
        raise InputError(
            "give one of --approx, --approx-xyzhpr, --approx-opk, "
            f"not both {given[0]} and {given[1]}"
        )
    searched = [
        n for n, v in (("--search-area", search_area), ("--height-range", height_range)) if v
    ]
    if given and searched:
        raise InputError(
            f"{searched[0]} runs the global search, for a photo without an approximate pose: "
            f"give it or {given[0]}, not both"
        )
    if landmarks_path is not None and _given_on_command_line("landmark_count"):
        raise InputError(
            "--landmark-count chooses how many landmarks to take from the ortho; with "
            "--landmarks every listed landmark is matched: give one of them"
        )
    level = _level(photo_level)
    area = _numbers(search_area, 4, "--search-area")
    heights = _numbers(height_range, 2, "--height-range")
    interior = _interior_sigma(interior_sigma)
    with stage("inputs (camera, approx)"):
        from ..geo.raster import check_raster

        out_crs = crs_option(crs, "--crs")
        a_crs = crs_option(approx_crs, "--approx-crs")
        for path in (ortho, dem):
            # The headers only (the pipeline reads them again): a bad raster is then said
            # before the compile notice.
            check_raster(path)
        scan, camera, tagged = _camera(photo, camera_path, frame_image, approx_path)
        if tagged is not None and interior is None:
            interior = tagged.interior_sigma
        from_tags = None
        altitudes = None
        search_crs = a_crs
        position = _position_only(approx_path, a_crs, photo, ortho) if not searched else None
        if position is not None:  # a position without an attitude: searched for around it
            approx = None
            area, search_crs = position["search_area"], position["search_crs"]
            altitudes = position.get("altitude_range")
            from_tags = _position_note(approx_path, position)
        else:
            approx = _approx(photo, ortho, a_crs, approx_path, approx_xyzhpr, approx_opk)
        if approx is None and position is None and not searched and scan is None:
            approx, search, from_tags = _prior_from_tags(photo)
            if search is not None:
                area, search_crs = search["search_area"], search["search_crs"]
                altitudes = search["altitude_range"]
    with stage("imports (pipeline, numba, scipy)"):
        # Every input the command reads itself is good: a cold cache is announced now, before
        # numba's import (the pipeline's own findings in the rasters may still follow it).
        _jit.announce_cold_cache(quiet=quiet)
        from ..pipeline import georegister
    progress = _progress(quiet)
    try:
        result = georegister(
            photo if scan is None else scan.image,
            ortho,
            dem,
            camera,
            approx,
            landmarks=landmarks_path,
            crs=out_crs,
            n_landmarks=landmark_count,
            template_px=template_px,
            photo_level=level,
            refine_template_scale=refine_template_scale,
            local_contrast=local_contrast,
            dem_nodata=dem_nodata,
            seed=seed,
            prediction=prediction,
            ortho_sigma_m=ortho_sigma,
            dem_sigma_m=dem_sigma,
            interior_sigma=interior,
            progress=progress,
            search_area=area,
            search_crs=search_crs,
            height_range=heights,
            altitude_range=altitudes,
        )
    finally:
        if progress is not None:
            progress.close()
    if from_tags is not None:
        result.warnings.insert(0, from_tags)  # RESULT.json says where the prior came from
    if tagged is not None:
        assert interior is not None
        result.warnings.insert(0, _tag_camera_warning(photo, tagged, interior))
    with stage("writing"):
        if scan is not None:
            click.echo(format_interior(scan.interior))
        click.echo(format_result(result))
        if out_path is not None:
            # --verbose (the stage times) does not change the result: not recorded.
            exclude = NOT_RESULT_OPTIONS | {"verbose", "frame_image", "report_dir"}
            inputs = command_inputs(click.get_current_context(), exclude=exclude)
            d = georeg_result_to_dict(result, camera=camera, command="solve", inputs=inputs)
            if scan is not None:
                d["interior_orientation"] = scan.to_dict()
            if tagged is not None:
                d["camera"] = camera.to_dict()  # to reuse as --camera (ortho, a rerun)
            write_json(out_path, d)
            click.echo(f"wrote {out_path}")
        if scan is not None and frame_image is not None:
            click.echo(f"wrote {scan.write(frame_image)}")
    if report_dir is not None:
        from ..photo_report import write_photo_report
        from ..pipeline import photo_camera

        with stage("report"):
            image = photo if scan is None else scan.image
            page = write_photo_report(
                report_dir, image, result, photo_camera(image, camera), ortho, dem,
                title=photo.name,
            )  # fmt: skip
        click.echo(f"wrote {page}")


def _interior_sigma(text: str | None) -> tuple[float, ...] | None:
    """--interior-sigma FOCAL_PCT,PP_PX[,ASPECT_PCT] as (relative focal sigma, principal
    point px[, relative aspect sigma])."""
    if text is None:
        return None
    if text.count(",") not in (1, 2):
        raise InputError(
            f"--interior-sigma: needs FOCAL_PCT,PP_PX or FOCAL_PCT,PP_PX,ASPECT_PCT, got {text!r}"
        )
    vals = _numbers(text, text.count(",") + 1, "--interior-sigma")
    pct, pp, asp = (*vals, 0.0)[:3]
    if not (0.0 <= pct < 100.0 and pp >= 0.0 and 0.0 <= asp < 100.0):
        raise InputError(
            f"--interior-sigma: needs FOCAL_PCT,PP_PX[,ASPECT_PCT] with 0 <= FOCAL_PCT, "
            f"ASPECT_PCT < 100 (percent) and PP_PX >= 0 (pixels), got {text!r}"
        )
    return pct / 100.0, pp, asp / 100.0


def _camera(
    photo: Path,
    camera_path: Path | None,
    frame_image: Path | None,
    approx_path: Path | None = None,
) -> tuple[RectifiedScan | None, Camera, TagCamera | None]:
    """(scan, camera, tagged): a film camera's scan resampled into its frame image, or the
    camera file's camera (of several, the photo's size's, else the one ``approx_path``'s
    row names), checked against the photo's header; without a camera file, the photo's
    tags' camera (``tagged``, with its source and uncertainty)."""
    from ..camera_formats import is_film_camera, read_camera
    from ..photo import check_photo_size

    if camera_path is None:
        from ..exif_camera import camera_from_tags

        if frame_image is not None:
            raise InputError("--frame-image needs a film camera (fiducials_mm): give --camera")
        tc = camera_from_tags(photo)
        return None, tc.camera, tc
    if is_film_camera(camera_path):
        scan = _rectified_scan(photo, camera_path)
        return scan, scan.camera, None
    if frame_image is not None:
        raise InputError(
            f"--frame-image needs a film camera (fiducials_mm); {camera_path} is not one"
        )
    from ..camera_formats import _SeveralCameras
    from ..photo import photo_size

    # A file of several cameras gives the one of the photo's size, else the one the --approx
    # table's row names (Orthority's exterior files name each photo's camera).
    try:
        camera = read_camera(camera_path, size=lambda: photo_size(photo))
    except _SeveralCameras:
        from ..approx import camera_of_photo

        named = camera_of_photo(approx_path, photo) if approx_path is not None else None
        if named is None:
            raise
        camera = read_camera(camera_path, name=named)
    check_photo_size(photo, camera)  # as the pipeline does first, before the compile notice
    return None, camera, None


def _tag_camera_warning(photo: Path, tc: TagCamera, sigma: tuple[float, ...]) -> str:
    """The camera-from-tags note, also warned now (as the prior-from-tags one is)."""
    import warnings

    from ..exif_camera import tag_camera_note

    note = tag_camera_note(photo, tc, sigma)
    warnings.warn(note, UserWarning, stacklevel=2)
    return note


def _approx(
    photo: Path,
    ortho: Path,
    a_crs: CRS | None,
    approx_path: Path | None,
    approx_xyzhpr: str | None,
    approx_opk: str | None,
) -> ApproxPose | None:
    """The approximate pose given by one of --approx, --approx-xyzhpr, --approx-opk (in
    --approx-crs, else the ortho's CRS), or None."""
    from ..approx import ApproxPose, read_approx
    from ..geo.raster import raster_crs

    if approx_path is not None:
        return read_approx(approx_path, photo, crs=a_crs, default_crs=lambda: raster_crs(ortho))
    if approx_xyzhpr is not None:
        return ApproxPose.from_string(approx_xyzhpr, a_crs or raster_crs(ortho))
    if approx_opk is not None:
        return ApproxPose.from_string(approx_opk, a_crs or raster_crs(ortho), angles="opk")
    return None


def _position_only(
    approx_path: Path | None, a_crs: CRS | None, photo: Path, ortho: Path
) -> dict[str, Any] | None:
    """The global search's bounds for an --approx APPROX.json, or PHOTO's row of a table,
    that gives a position and no attitude (:func:`georeg.approx.position_search`), else
    None."""
    if approx_path is None:
        return None
    from ..approx import position_search
    from ..geo.raster import raster_crs

    return position_search(
        approx_path, crs=a_crs, photo=photo, default_crs=lambda: raster_crs(ortho)
    )


def _position_note(approx_path: Path | None, position: dict[str, Any]) -> str:
    """The warning (now and in RESULT.json) of a solve searched for around --approx's
    position."""
    import warnings

    from ..approx import position_search_note

    note = position_search_note(str(approx_path), position)
    warnings.warn(note, UserWarning, stacklevel=2)
    return note


def _prior_from_tags(photo: Path) -> tuple[ApproxPose | None, dict[str, Any] | None, str | None]:
    """Without an approximate pose given: what the photo's own tags give instead, as
    ``georeg flight`` reads them (:func:`georeg.exif_pose.prior_from_tags`): (the prior of
    its GPS and gimbal tags, or the global search's bounds around its GPS position alone, and
    the note that says so, a warning now and in RESULT.json); (None, None, None) without."""
    import warnings

    from ..approx import ApproxPose
    from ..exif_pose import prior_from_tags, search_note

    d = prior_from_tags(photo)
    if d is None:
        return None, None, None
    if "search" in d:
        note = search_note(photo)
        warnings.warn(note, UserWarning, stacklevel=2)
        return None, d["search"], note
    note = (
        f"{photo}: no approximate pose given: taken from the photo's GPS and gimbal tags "
        f"(sigma {d['sigma_xy_m']:g} m horizontal, {d['sigma_z_m']:g} m vertical, "
        f"{d['sigma_angle_deg']:g} deg); give --approx to override"
    )
    warnings.warn(note, UserWarning, stacklevel=2)
    return ApproxPose.from_dict(d, source=f"{photo} (GPS and gimbal tags)"), None, note


def _rectified_scan(photo: Path, camera_path: Path) -> RectifiedScan:
    """The scan measured by its fiducials and resampled into its frame image."""
    from ..camera_formats import read_film_camera
    from ..photo import read_photo
    from ..scan import rectify_scan

    film = read_film_camera(camera_path)
    with stage("interior orientation"):
        scan = read_photo(photo)  # its errors name the file already
        try:
            return rectify_scan(scan, film)
        except InputError as e:
            raise InputError(f"{photo}: {e}") from None


def format_interior(io: InteriorOrientation) -> str:
    """One line on the interior orientation of a scan."""
    n, m = len(io.names), len(io.names) + len(io.missing)
    rms = "exact (3 marks)" if math.isnan(io.rms_um) else f"rms {io.rms_um:.1f} um"
    px, py = io.pixel_um
    missing = f"; not found: {', '.join(io.missing)}" if io.missing else ""
    return (
        f"interior orientation: {n} of {m} fiducials, {rms}, scan pixel {px:.3f} x {py:.3f} "
        f"um, rotation {io.rotation_deg:+.3f} deg{missing}"
    )


def _numbers(text: str | None, n: int, option: str) -> Any:
    """``n`` comma-separated finite numbers (None passes through)."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{option}: needs {n} comma-separated numbers, got {text!r}")
    return vals


def _find_sample_imagery(data: Path | None) -> Path:
    """The bundled scene: --data, else :func:`georeg.data.find_sample_scene`; else Path()."""
    from ..data import SCENE_FILES, find_sample_scene

    if data is None:
        return find_sample_scene() or Path()
    if not all((data / f).is_file() for f in SCENE_FILES):
        raise InputError(f"{data}: not a sample scene folder (needs {', '.join(SCENE_FILES)})")
    return data


@click.command("demo")
@click.option(
    "--data",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Sample scene folder (default: ./sample_imagery, else regenerated).",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("georeg-demo-out"),
    callback=writable_dir,
    show_default=True,
    help="Output folder.",
)
@click.option("--quiet", is_flag=True)
@handle_errors
def demo_command(data: Path | None, out_dir: Path, quiet: bool) -> None:
    """Run the whole pipeline on the bundled sample scene and compare with the truth."""
    from ..approx import ApproxPose
    from ..camera_formats import read_camera
    from ..synth import load_truth_pose

    scene_dir = _find_sample_imagery(data)
    out_dir.mkdir(parents=True, exist_ok=True)
    if scene_dir == Path():
        from ..data import sample_scene

        scene_dir = out_dir / "scene"
        click.echo(f"no sample_imagery/ found: synthesizing the sample scene into {scene_dir}")
        sample_scene(scene_dir)
    camera = read_camera(scene_dir / "camera.json")
    cases = []
    for approx_path in sorted(scene_dir.glob("*.approx.json")):
        name = approx_path.name.removesuffix(".approx.json")
        photo = next(iter(sorted(scene_dir.glob(f"{name}.*[gf]"))), None)  # .jpg/.png/.tif
        if photo is not None:
            # Read before any solve: a broken file must not cost a run.
            approx = ApproxPose.from_json(approx_path)
            truth = load_truth_pose(scene_dir / f"{name}.truth.json")
            cases.append((name, photo, approx_path, approx, truth))
    _jit.announce_cold_cache(quiet=quiet)
    import numpy as np

    from ..formats import georeg_result_to_dict, result_inputs, write_json
    from ..pipeline import georegister
    from ..rotation import rotation_angle_deg

    rows = []
    for name, photo, approx_path, approx, truth in cases:
        click.echo(f"\n== {name}: {photo.name}")
        t0 = time.perf_counter()
        progress = _progress(quiet)
        try:
            result = georegister(
                photo,
                scene_dir / "ortho.tif",
                scene_dir / "dem.tif",
                camera,
                approx,
                seed=0,
                # The sample photos were synthesized from this very ortho and DEM: the
                # reference is exact, so the std shows the matching alone.
                ortho_sigma_m=0.0,
                dem_sigma_m=0.0,
                progress=progress,
            )
        finally:
            if progress is not None:
                progress.close()
        dt = time.perf_counter() - t0
        click.echo(format_result(result))
        err_c = result.pose.center - truth.center
        err_r = rotation_angle_deg(result.pose.R, truth.R)
        th, tp, tr = truth.heading_pitch_roll()
        click.echo(
            f"truth             = ({truth.center[0]:.2f}, {truth.center[1]:.2f}, "
            f"{truth.center[2]:.2f}) m, hpr ({th:.4f}, {tp:.4f}, {tr:.4f}) deg"
        )
        click.echo(
            f"error             = {np.linalg.norm(err_c[:2]):.3f} m horizontal, "
            f"{abs(err_c[2]):.3f} m vertical, {err_r:.4f} deg attitude ({dt:.1f} s)"
        )
        out = out_dir / f"{name}.result.json"
        inputs = result_inputs(
            {
                "photo": photo,
                "ortho": scene_dir / "ortho.tif",
                "dem": scene_dir / "dem.tif",
                "camera": scene_dir / "camera.json",
                "approx": approx_path,
            },
            {"seed": 0, "ortho_sigma": 0.0, "dem_sigma": 0.0},
        )
        d = georeg_result_to_dict(result, camera=camera, command="demo", inputs=inputs)
        d["truth_error"] = {
            "horizontal_m": float(np.linalg.norm(err_c[:2])),
            "vertical_m": float(abs(err_c[2])),
            "attitude_deg": float(err_r),
        }
        write_json(out, d)
        rows.append((name, float(np.linalg.norm(err_c[:2])), float(err_r)))
    click.echo(f"\nresults written to {out_dir.resolve()}/")
    for name, eh, er in rows:
        click.echo(f"  {name:<14s} horizontal error {eh:7.3f} m   attitude error {er:.4f} deg")
    sys.stdout.flush()


def _level(text: str) -> int | str:
    if text.strip().lower() == "auto":
        return "auto"
    try:
        level = int(text)
    except ValueError:
        level = -1
    if level < 0:
        raise InputError(f"--photo-level must be 'auto' or a whole number >= 0, got {text!r}")
    return level
