"""``georeg flight``: georegister every photo of a survey flight (:func:`georeg.flight.flight`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from . import (
    EXIT_INTERNAL,
    EXIT_USAGE,
    _crs_file_text,
    camera_option,
    dask_options,
    dem_option,
    handle_errors,
    ortho_option,
    writable_dir,
)

# georeg.flight (numpy, pyproj, the photo readers) is imported when the command runs.
#: Some photo failed or had no approximate pose (``georeg.flight.EXIT_SOME_FAILED``).
EXIT_SOME_FAILED = 3

_EPILOG = f"""\b
Exit status:
  0  every photo georegistered (now or by an earlier run)
  {EXIT_SOME_FAILED}  some photo failed or had no approximate pose (the summary says why)
  {EXIT_USAGE}  bad input or usage (nothing run)
  {EXIT_INTERNAL}  internal error
"""


@click.command("flight", epilog=_EPILOG)
@click.argument("photos", required=False)
@ortho_option()
@dem_option()
@camera_option(
    help="Camera file, format detected by content (as for solve, docs/formats.md). Without "
    "it, the camera is taken from the photos' own tags (DJI's calibration, else the EXIF "
    "focal length; the same for every photo), with their uncertainty in the std.",
    required=False,
)
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    callback=writable_dir,
    help="Output folder: one <stem>.result.json per photo and the flight files.",
)
@click.option(
    "--approx",
    "approx_csv",
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    default=None,
    help="Approximate-pose table (georeg flight CSV, Orthority exterior CSV or GeoJSON, "
    "OpenSfM reconstruction.json, ...), a row per photo. Default: <stem>.approx.json beside "
    "each photo (or PHOTOS is a manifest CSV).",
)
@click.option("--approx-crs", default=None, help="CRS of the --approx table if it names none.")
@dask_options
@click.option("--redo", is_flag=True, help="Solve again the photos an earlier run finished.")
@click.option(
    "--collect",
    "collect_only",
    is_flag=True,
    help="Only rebuild the flight files of --out from its result files.",
)
@click.option(
    "--ortho-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    callback=writable_dir,
    help="Also write each solved photo's orthophoto here as a Cloud Optimized GeoTIFF "
    "(<stem>.ortho.tif: tiled, DEFLATE, overviews, nodata 0; georeg ortho's grid) and "
    "mosaic.vrt of them all.",
)
@click.option(
    "--ortho-resolution",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="Cell size of the --ortho-dir orthophotos (default: each photo's GSD).",
)
@click.option(
    "--photo-reports",
    is_flag=True,
    help="Also write each solved photo's report (<stem>.report/index.html: landmarks, "
    "residuals, correlation surfaces, footprint), linked from flight_report.html "
    "(needs matplotlib).",
)
@click.option(
    "--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of the first photo."
)
@click.option("-v", "--verbose", is_flag=True, help="One line per finished photo.")
@handle_errors
def flight_command(
    photos: str | None,
    ortho: Path,
    dem: Path,
    camera_path: Path | None,
    out_dir: Path,
    approx_csv: Path | None,
    approx_crs: str | None,
    workers: int,
    scheduler: str | None,
    redo: bool,
    collect_only: bool,
    ortho_dir: Path | None,
    ortho_resolution: float | None,
    photo_reports: bool,
    seed: int,
    verbose: bool,
) -> None:
    """Georegister every photo of a flight.

    PHOTOS is a folder, a glob pattern (quoted), one photo, or a manifest CSV with each photo's
    approximate pose (else <stem>.approx.json beside each photo, else its GPS EXIF and DJI
    gimbal XMP tags). Resumable, and safe to kill: a rerun skips the photos already done and
    retries the failed ones; the flight files (EO CSV, Orthority CSV and camera YAML, GeoJSON
    footprints, results.jsonl, COLMAP model, ODM gcp_list.txt, flight_summary.json,
    flight_report.html) are rewritten as results arrive; run times go to
    flight_timings.json.
    """
    from .. import _jit
    from ..flight import EXIT_OK, collect, flight, print_summary

    if collect_only:
        rows = collect(out_dir, camera_path)
        click.echo(f"{len(rows)} results collected into the flight files of {out_dir}/")
        return
    if photos is None:
        raise click.UsageError("missing argument 'PHOTOS'")
    summary = flight(
        photos,
        ortho,
        dem,
        camera_path,
        out_dir,
        approx=approx_csv,
        # a .prj file named as the CRS is read here, as for solve's --approx-crs
        approx_crs=None
        if approx_crs is None
        else _crs_file_text(approx_crs, "--approx-crs") or approx_crs,
        workers=workers,
        scheduler=scheduler,
        redo=redo,
        ortho_dir=ortho_dir,
        ortho_resolution=ortho_resolution,
        photo_reports=photo_reports,
        seed=seed,
        progress=sys.stderr,
        verbose=verbose,
        # The inputs are checked then: the workers compile in their own processes, silently.
        on_start=_jit.announce_cold_cache,
    )
    print_summary(summary)
    if summary.exit_status != EXIT_OK:
        sys.exit(summary.exit_status)
