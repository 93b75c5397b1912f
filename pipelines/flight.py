"""Georegister every photo of a survey flight, on local processes or on a Dask cluster.

Usage::

    python -m pipelines.flight PHOTO_DIR --ortho O.tif --dem D.tif --camera CAMERA.json \
        --out OUT_DIR [--approx-csv FLIGHT.csv --approx-crs EPSG:32734] [--workers N] \
        [--dask local | --dask tcp://scheduler:8786] [--seed S]

Approximate poses come from ``<photo stem>.approx.json`` beside each photo (the APPROX.json of
``docs/formats.md``) or from a flight CSV with columns ``photo,x,y,z,heading,pitch,roll`` and
optional ``sigma_xy_m,sigma_z_m,sigma_angle_deg``. Writes ``<photo stem>.result.json`` per
photo, ``exterior_orientations.csv`` (one row per photo, failures included with their reason)
and ``footprints.geojson`` (camera positions and footprints, WGS 84). Each photo gets the seed
``seed + its index`` so that a run is reproducible whatever the scheduling.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from georeg.camera import Camera
from georeg.errors import GeoregError, InputError
from georeg.formats import (
    eo_record,
    footprints_geojson,
    georeg_result_to_dict,
    write_eo_csv,
    write_json,
)
from georeg.pipeline import ApproxPose, georegister

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


@dataclass(frozen=True)
class Job:
    """One photo to georegister (plain data, so it travels to worker processes)."""

    photo: str
    approx: dict[str, Any]
    seed: int


def find_jobs(
    photo_dir: Path, approx_csv: Path | None, approx_crs: str | None, seed: int
) -> list[Job]:
    """The photos of the flight with their approximate poses, in file-name order."""
    if approx_csv is not None:
        if approx_crs is None:
            raise InputError("--approx-csv needs --approx-crs (the CRS of its x, y, z)")
        rows = _read_flight_csv(approx_csv)
        jobs = []
        for i, row in enumerate(rows):
            photo = photo_dir / row.pop("photo")
            if not photo.is_file():
                raise InputError(f"{approx_csv}: photo {photo.name!r} not found in {photo_dir}")
            jobs.append(Job(str(photo), {"crs": approx_crs, **row}, seed + i))
        return jobs
    photos = sorted(p for p in photo_dir.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)
    jobs = []
    for i, photo in enumerate(photos):
        ap = photo.with_name(photo.stem + ".approx.json")
        if ap.is_file():
            jobs.append(Job(str(photo), {"file": str(ap)}, seed + i))
    if not jobs:
        raise InputError(f"{photo_dir}: no photo with a <name>.approx.json beside it")
    return jobs


def _read_flight_csv(path: Path) -> list[dict[str, Any]]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            need = {"photo", "x", "y", "z", "heading", "pitch", "roll"}
            missing = need - set(reader.fieldnames or [])
            if missing:
                raise InputError(f"{path}, line 1: missing column(s) {sorted(missing)}")
            return [dict(r) for r in reader]
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


def run_job(job: Job, ortho: str, dem: str, camera: dict[str, Any], out_dir: str) -> dict:
    """Georegister one photo; never raises for a photo's own problems (they become rows)."""
    name = Path(job.photo).name
    try:
        cam = Camera.from_dict(camera)
        if "file" in job.approx:
            approx = ApproxPose.from_json(job.approx["file"])
        else:
            approx = ApproxPose.from_dict(job.approx, source=name)
        result = georegister(job.photo, ortho, dem, cam, approx, seed=job.seed)
    except GeoregError as e:
        return {"eo": eo_record(name, None, str(e)), "result": None}
    write_json(
        Path(out_dir) / (Path(job.photo).stem + ".result.json"), georeg_result_to_dict(result)
    )
    return {"eo": eo_record(name, result), "result": result}


def run_flight(
    jobs: list[Job],
    ortho: Path,
    dem: Path,
    camera: Camera,
    out_dir: Path,
    *,
    workers: int = 1,
    dask: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every job, then write the flight's EO CSV and footprints; returns the EO rows."""
    out_dir.mkdir(parents=True, exist_ok=True)
    args = (str(ortho), str(dem), camera.to_dict(), str(out_dir))
    outcomes = list(_execute(jobs, args, workers, dask, progress))
    outcomes.sort(key=lambda o: o["eo"]["photo"])
    rows = [o["eo"] for o in outcomes]
    write_eo_csv(out_dir / "exterior_orientations.csv", rows)
    solved = [(o["eo"]["photo"], o["result"]) for o in outcomes if o["result"] is not None]
    write_json(out_dir / "footprints.geojson", footprints_geojson(solved))
    return rows


def _execute(
    jobs: list[Job],
    args: tuple[Any, ...],
    workers: int,
    dask: str | None,
    progress: Callable[[str], None] | None,
) -> Iterable[dict[str, Any]]:
    def report(o: dict[str, Any]) -> dict[str, Any]:
        if progress is not None:
            eo = o["eo"]
            progress(f"{eo['photo']}: {eo['status']} {eo.get('reason', '')}".rstrip())
        return o

    if dask is not None:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = LocalCluster(n_workers=workers, threads_per_worker=1) if dask == "local" else None
        with Client(cluster if cluster is not None else dask) as client:
            futures = [client.submit(run_job, j, *args, pure=False) for j in jobs]
            for fut in as_completed(futures):
                yield report(fut.result())
        if cluster is not None:
            cluster.close()
        return
    if workers <= 1:
        for j in jobs:
            yield report(run_job(j, *args))
        return
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import as_completed as done

    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = [pool.submit(run_job, j, *args) for j in jobs]
        for fut in done(futs):
            yield report(fut.result())


@click.command()
@click.argument("photo_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--ortho", required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--dem", required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--camera", "camera_path", required=True, type=click.Path(dir_okay=False, path_type=Path)
)
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--approx-csv", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--approx-crs", default=None)
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True)
@click.option("--dask", default=None, help="'local' for a local Dask cluster, or an address.")
@click.option("--seed", type=int, default=0, show_default=True)
def main(
    photo_dir: Path,
    ortho: Path,
    dem: Path,
    camera_path: Path,
    out_dir: Path,
    approx_csv: Path | None,
    approx_crs: str | None,
    workers: int,
    dask: str | None,
    seed: int,
) -> None:
    """Georegister every photo in PHOTO_DIR."""
    try:
        camera = Camera.from_json(camera_path)
        jobs = find_jobs(photo_dir, approx_csv, approx_crs, seed)
        rows = run_flight(
            jobs,
            ortho,
            dem,
            camera,
            out_dir,
            workers=workers,
            dask=dask,
            progress=lambda s: click.echo(s, err=True),
        )
    except GeoregError as e:
        click.echo(f"flight: error: {e}", err=True)
        sys.exit(2)
    ok = sum(r["status"] == "ok" for r in rows)
    click.echo(f"{ok} of {len(rows)} photos georegistered; results in {out_dir}/")


if __name__ == "__main__":
    main()
