"""``georeg synth``: render a synthetic aerial photo (with truth) from an ortho and a DEM."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..camera_formats import read_camera
from . import (
    OutFile,
    camera_option,
    dem_nodata_option,
    dem_option,
    fail,
    handle_errors,
    max_size_option,
    ortho_option,
    out_file_option,
    parse_pose,
    writable_file,
)

__all__ = ["synth_command"]


@click.command("synth")
@ortho_option("Orthophoto GeoTIFF (any CRS).")
@dem_option("DEM raster (any CRS; heights in the unit it states, as georeg solve reads them).")
@camera_option("Camera JSON (with size).")
@click.option(
    "--pose",
    "pose_text",
    required=True,
    help="x,y,z,heading,pitch,roll in the working CRS (metres, degrees).",
)
@click.option(
    "--crs",
    default=None,
    help=(
        "CRS of --pose, projected in metres (default: the ortho's when true to scale at its "
        "centre, else its UTM zone, e.g. for a geographic or Web Mercator ortho). A pose in "
        "a CRS not true to scale at the camera (Web Mercator) is transferred to the UTM "
        "zone, where the photo is rendered and the truth written (a warning says so)."
    ),
)
@dem_nodata_option()
@click.option(
    "--noise",
    "noise_std",
    type=click.FloatRange(0),
    default=0.0,
    show_default=True,
    help="Gaussian noise sigma in DN.",
)
@click.option(
    "--blur",
    "blur_sigma",
    type=click.FloatRange(0),
    default=0.0,
    show_default=True,
    help="Gaussian blur sigma in pixels.",
)
@click.option("--gain", type=click.FloatRange(0, min_open=True), default=1.0, show_default=True)
@click.option("--gamma", type=click.FloatRange(0, min_open=True), default=1.0, show_default=True)
@click.option(
    "--vignetting",
    type=click.FloatRange(0, 1),
    default=0.0,
    show_default=True,
    help="cos^4 falloff strength (0..1).",
)
@click.option(
    "--colour/--grey",
    "colour",
    default=False,
    show_default=True,
    help="Render RGB from a colour ortho.",
)
@click.option("--seed", type=click.IntRange(0), default=None, help="Noise seed.")
@max_size_option(
    8.0,
    "Largest render, GB of working memory (about 140 bytes a photo pixel, 210 in "
    "colour); a larger camera is refused before anything is read.",
)
@out_file_option("out_photo", "Output photo (.png, .tif, .jpg).")
@click.option(
    "--truth",
    "out_truth",
    default=None,
    type=OutFile(json="the truth"),
    callback=writable_file,
    help="Output truth JSON.",
)
@handle_errors
def synth_command(
    ortho: Path,
    dem: Path,
    camera_path: Path,
    pose_text: str,
    crs: str | None,
    dem_nodata: float | None,
    noise_std: float,
    blur_sigma: float,
    gain: float,
    gamma: float,
    vignetting: float,
    colour: bool,
    seed: int | None,
    max_size_gb: float,
    out_photo: Path,
    out_truth: Path | None,
) -> None:
    """Render the photo a camera at --pose would take of the ortho draped on the DEM.

    As ``georeg solve``, swapped --ortho and --dem and a camera at or below the terrain are
    refused with their cause (exit 2)."""
    from ..synth import check_render_size, synthesize

    camera = read_camera(camera_path)
    if camera.size is None:
        fail(f"{camera_path}: the camera needs 'size' to render a photo")
    # Checked before any raster is read: the render's arrays grow with the photo's pixels.
    check_render_size(camera, colour, max_size_gb * 1e9, str(camera_path), "--max-size")
    pose = parse_pose(pose_text)
    t0 = time.perf_counter()
    truth = synthesize(
        ortho,
        dem,
        camera,
        pose,
        out_photo,
        out_truth,
        crs=crs,
        dem_nodata=dem_nodata,
        noise_std=noise_std,
        blur_sigma=blur_sigma,
        gain=gain,
        gamma=gamma,
        vignetting=vignetting,
        colour=colour,
        seed=seed,
        max_bytes=max_size_gb * 1e9,
    )
    click.echo(
        f"wrote {out_photo} ({truth['valid_fraction'] * 100:.1f} % of pixels see the ortho, "
        f"{time.perf_counter() - t0:.1f} s)" + (f" and {out_truth}" if out_truth else "")
    )
