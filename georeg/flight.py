"""Georegister every photo of a survey flight: resumable, crash-safe, on Dask or in-process.

:func:`flight` is ``georeg flight`` (and ``python -m pipelines.flight``). Per photo it writes
``<photo stem>.result.json`` (the RESULT.json schema of ``docs/result.schema.json``; a photo
that fails for any reason gets a record with ``status: "failed"`` and its ``error``) and,
before it, ``<photo stem>.footprint.geojson`` (its camera position and footprint, RFC 7946).
Both are written atomically (:mod:`georeg._atomic`), the result last: a photo is *done* when
its result file says ``"ok"``. A rerun skips the photos already done (``redo=True`` forces
them) and retries the others.

The flight files are rebuilt from the per-photo results as they arrive (at most every
``rewrite_every_s`` seconds) and at the end, atomically, so a kill loses nothing finished:
``exterior_orientations.csv`` (one row per photo found, failures with their reason),
``orthority_ext_param.csv`` (the solved photos as Orthority exterior parameters), both with a
``.prj``, and ``orthority_int_param.yaml`` (the camera as Orthority interior parameters: ``oty
frame --int-param orthority_int_param.yaml --ext-param orthority_ext_param.csv``);
``footprints.geojson``; ``results.jsonl`` (every photo's RESULT.json, one per line: JSON Lines);
``colmap/`` (``cameras.txt``, ``images.txt``, ``points3D.txt``) and
``gcp_list.txt`` (OpenDroneMap) (:mod:`georeg.exports`); and
``flight_summary.json`` (every photo with its status, reason, inliers and std: the state of
the flight, byte-identical for the same results whatever the run that made them) and
``flight_report.html`` (:mod:`georeg.flight_report`). The times of the runs go to
``flight_timings.json``, the one flight file that changes from run to run.

Workers are given paths, never arrays: each opens the reference rasters itself.
"""

from __future__ import annotations

import asyncio
import glob
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import SimpleNamespace
from typing import Any, TextIO

import numpy as np

from ._checks import MIN_WORKERS, check_int, check_real
from ._options import merge_options
from .approx import (
    ApproxRow,
    name_match,
    position_search_note,
    read_approx_csv,
    search_options,
)
from .camera import Camera
from .errors import GeoregError, InputError
from .exif_camera import TagCamera
from .exif_pose import prior_from_tags, search_note

__all__ = [
    "flight",
    "find_jobs",
    "run_flight",
    "FlightOptions",
    "RunOptions",
    "run_job",
    "collect",
    "Job",
    "FlightSummary",
    "EXIT_OK",
    "EXIT_BAD_INPUT",
    "EXIT_SOME_FAILED",
    "PHOTO_SUFFIXES",
]

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
EO_CSV = "exterior_orientations.csv"
ORTHORITY_CSV = "orthority_ext_param.csv"
ORTHORITY_INT = "orthority_int_param.yaml"
FOOTPRINTS = "footprints.geojson"
SUMMARY = "flight_summary.json"
TIMINGS = "flight_timings.json"
REPORT = "flight_report.html"
RESULTS_JSONL = "results.jsonl"
COLMAP_DIR = "colmap"
GCP_LIST = "gcp_list.txt"
RESULT_SUFFIX = ".result.json"
FOOTPRINT_SUFFIX = ".footprint.geojson"
REPORT_DIR_SUFFIX = ".report"

#: Exit statuses of ``georeg flight``: every photo done; bad input or usage; some photo failed
#: (or had no approximate pose).
EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SOME_FAILED = 3

NO_APPROX = "no approximate pose"


@dataclass(frozen=True)
class Job:
    """One photo to georegister (plain data, so it travels to worker processes).

    Attributes
    ----------
    photo : str
        Path of the photo.
    approx : dict or None
        Its approximate pose (:meth:`georeg.ApproxPose.to_dict`, or ``{"file": APPROX.json}``),
        or ``{"search": ...}``, the global search's bounds around its GPS position
        (:func:`georeg.exif_pose.prior_from_tags`); None when the flight has none for it.
    seed : int
        RANSAC seed of this photo.
    approx_source : str, optional
        The table the approximate pose came from (recorded, hashed, in RESULT.json).
    """

    photo: str
    approx: dict[str, Any] | None
    seed: int
    approx_source: str | None = None

    @property
    def name(self) -> str:
        return Path(self.photo).name

    @property
    def stem(self) -> str:
        return Path(self.photo).stem


def _is_photo(p: Path) -> bool:
    """A photo of the flight by its name: a file with a photo suffix, not hidden. Hidden
    files (``.name``) are skipped: macOS's AppleDouble ``._IMG_0001.JPG`` beside every photo
    copied from a Mac, editors' and sync tools' temporaries, georeg's own ``.R.json...tmp``.
    Other files (``Thumbs.db``, ``.approx.json``, notes) have no photo suffix."""
    return not p.name.startswith(".") and p.suffix.lower() in PHOTO_SUFFIXES and p.is_file()


def _undecodable_hint(listed: list[Path]) -> str:
    """For a flight of no photo: the camera raw and HEIF files among ``listed``, which are
    photos georeg does not decode (by name), with what to do; empty when there are none."""
    from collections import Counter

    from .photo import undecodable_kind

    kinds = Counter(k for f in listed if not f.name.startswith(".") and (k := undecodable_kind(f)))
    if not kinds:
        return ""
    held = " and ".join(f"{n} {kind} file{'s' if n > 1 else ''}" for kind, n in kinds.items())
    return (
        f"; it holds {held}, which georeg does not decode: develop or convert them to TIFF or "
        "JPEG at full size first"
    )


def _listed_photos(photos: list[Any] | tuple[Any, ...]) -> list[Path]:
    """The photos of a list (:func:`find_jobs`), each an existing photo file."""
    files = []
    for f in photos:
        if not isinstance(f, str | os.PathLike):
            raise InputError(f"photos: {f!r} is not a path (a {type(f).__name__})")
        path = Path(f)
        if not path.is_file():
            raise InputError(f"{path}: no such photo")
        if not _is_photo(path):
            raise InputError(f"{path}: not a photo name ({', '.join(PHOTO_SUFFIXES)})")
        files.append(path)
    if not files:
        raise InputError("photos: the list is empty")
    return files


def _not_excluded(files: list[Path], exclude: tuple[str | Path, ...]) -> list[Path]:
    """``files`` without the ``exclude`` files (the reference rasters when they sit among the
    photos), compared as the same file on disk."""
    skip = [Path(e) for e in exclude if Path(e).is_file()]
    if not skip:
        return files
    return [f for f in files if not any(_same_file(f, e) for e in skip)]


def _own_orthos_dropped(files: list[Path]) -> list[Path]:
    """``files`` without the orthophotos a flight wrote beside its photos (``--ortho-dir``
    the photos' folder): ``<stem>.ortho.tif`` next to photo ``<stem>.*`` is no photo."""
    from .flight_ortho import ORTHO_SUFFIX

    photos = {(f.parent, f.stem) for f in files if not f.name.endswith(ORTHO_SUFFIX)}
    return [
        f
        for f in files
        if not (
            f.name.endswith(ORTHO_SUFFIX) and (f.parent, f.name[: -len(ORTHO_SUFFIX)]) in photos
        )
    ]


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _rows_for(rows: list[ApproxRow], files: list[Path], where: str) -> dict[Path, ApproxRow]:
    """Match each table row to one photo by name (else stem); a row naming no photo found,
    or naming one twice, is bad input."""
    out: dict[Path, ApproxRow] = {}
    for row in rows:
        scored = [(name_match(row.name, f.name), f) for f in files]
        best = max((s for s, _ in scored), default=0)
        hits = [f for s, f in scored if s == best]
        at = f"{where}, {row.place}"
        if best == 0:
            hint = _case_hint(row.name, files)
            found = sum(any(name_match(r.name, f.name) for f in files) for r in rows)
            if not hint and found:  # the EO of a whole block over a folder of part of it
                hint = (
                    f" ({found} of the table's {len(rows)} photos are among the {len(files)} "
                    "found: every row of the table is flown, so give a table of the photos "
                    "present, or the folder of them all)"
                )
            raise InputError(f"{at}: photo {row.name!r} not found{hint}")
        if len(hits) > 1:
            raise InputError(
                f"{at}: photo {row.name!r} matches {hits[0].name!r} and {hits[1].name!r}; "
                "give the full file name"
            )
        if hits[0] in out:
            raise InputError(
                f"{at}: {row.name!r} is photo {hits[0].name!r} again ({out[hits[0]].place})"
            )
        out[hits[0]] = row
    return out


def _warn_unlisted(left: list[Path], table: str) -> None:
    """Warn of the photos found that a table of priors does not list: they are not flown
    (the table is the flight), which the summary, counting only the flight's photos, did not
    say: "1 of 1 photos georegistered" of a folder of 300."""
    if not left:
        return
    names = ", ".join(f.name for f in left[:3]) + (
        f" and {len(left) - 3} more" if len(left) > 3 else ""
    )
    warnings.warn(
        f"{table}: {len(left)} photo(s) found are not in the table and are left out of the "
        f"flight: {names}; add rows for them to solve them too",
        UserWarning,
        stacklevel=3,
    )


def _case_hint(listed: str, files: list[Path]) -> str:
    """For a table's photo name that matches no photo: the photo it names but for the letter
    case (a table written on Windows or macOS, whose file systems ignore it), or ""."""
    near = [f.name for f in files if name_match(listed.lower(), f.name.lower())]
    if not near:
        return ""
    return (
        f" (photo {near[0]!r} differs only in letter case; names are matched as they are "
        "written: correct the table or rename the photo)"
    )


def find_jobs(
    photos: str | Path | list[str | Path] | tuple[str | Path, ...],
    approx_csv: str | Path | None = None,
    approx_crs: str | None = None,
    seed: int = 0,
    exclude: tuple[str | Path, ...] = (),
) -> list[Job]:
    """Every photo of the flight, with its approximate pose when it has one.

    Parameters
    ----------
    photos : str or Path, or list of them
        A folder of photos, a glob pattern (``"flight/*.JPG"``) or one photo, or a manifest
        CSV with a row per photo and its approximate pose (read as ``approx_csv``; photo
        names relative to the CSV's folder); or a list of photo files, flown in its order.
    approx_csv : str or Path, optional
        A table with a row per photo, read by its header (:func:`georeg.approx.read_approx_csv`:
        georeg's flight CSV, Orthority's exterior CSV, Pix4D's or Metashape's exports). A row
        names its photo by file name, or by stem. Without it (and without a manifest),
        ``<photo stem>.approx.json`` beside each photo, else the photo's own GPS and DJI gimbal
        tags (:func:`georeg.exif_pose.prior_from_tags`).
    approx_crs : str, optional
        CRS of the table's x, y, z when it names none.
    seed : int
        Seed of the first photo (in file-name order); each next photo gets the next seed.
    exclude : tuple of paths
        Files that are not photos even with a photo suffix (:func:`flight` passes the ortho
        and the DEM, which may sit in the photos' folder).

    Returns
    -------
    list of Job
        In file-name order (with a table: the photos it lists, in its row order; with a list:
        its order); a photo
        without an approximate pose has ``approx=None``.

    Raises
    ------
    InputError
        No photo found, a table row naming no photo found (or one twice), two photos with the
        same stem (their result files would collide), or a malformed table.
    """
    files: list[Path]
    rows = None
    if approx_csv is not None:  # a malformed table is reported before any photo is looked at
        rows = read_approx_csv(approx_csv, crs=approx_crs)
    given = Path(photos) if isinstance(photos, str | os.PathLike) else None
    if isinstance(photos, list | tuple):  # a pipeline's own selection, in its order
        files = _listed_photos(photos)
        p = files[0].parent
    elif given is None:
        raise InputError(
            "photos must be a folder, a glob pattern, a photo, a manifest CSV or a list of "
            f"photos, got a {type(photos).__name__}"
        )
    elif (p := given).is_file() and _is_photo(p):  # one photo: a pattern that matches it alone
        files = [p]
    elif p.is_file():  # a manifest CSV
        if approx_csv is not None:
            raise InputError(f"{p}: a manifest CSV already gives the poses; drop --approx")
        approx_csv = p
        listed = list(p.parent.iterdir())
        files = sorted(f for f in listed if _is_photo(f))
        rows = read_approx_csv(p, crs=approx_crs)
    elif p.is_dir():
        listed = list(p.iterdir())
        files = sorted(f for f in listed if _is_photo(f))
    else:
        listed = [Path(f) for f in glob.glob(str(p))]
        files = sorted(f for f in listed if _is_photo(f))
        if not files and not any(c in str(p) for c in "*?["):
            raise InputError(f"{p}: no such folder, file or pattern")
    files = _own_orthos_dropped(_not_excluded(files, exclude))
    if not files:
        raise InputError(
            f"{p}: no photo found ({', '.join(PHOTO_SUFFIXES)})" + _undecodable_hint(listed)
        )
    table: dict[Path, ApproxRow] = {}
    source = None
    if approx_csv is not None:
        # With a table the flight is the photos it lists, in its row order (other files of
        # the folder, e.g. a DEM, are not photos of the flight).
        if rows is None:
            rows = read_approx_csv(approx_csv, crs=approx_crs)
        table = _rows_for(rows, files, str(approx_csv))
        _warn_unlisted([f for f in files if f not in table], str(approx_csv))
        files = sorted(table, key=lambda f: table[f].line)
        source = str(approx_csv)
    stems: dict[str, Path] = {}
    for f in files:
        if f.stem in stems:
            other = stems[f.stem]
            but = "" if f.name == other.name else " but for the extension"  # another folder
            raise InputError(
                f"{f}: same name as {other}{but}; their results would share one file: put "
                "them in separate flights"
            )
        stems[f.stem] = f
    jobs = []
    for i, f in enumerate(files):
        approx: dict[str, Any] | None = None
        if f in table and table[f].search is not None:  # a table of positions alone
            row = table[f]
            assert row.search is not None
            approx = {
                "search": search_options(row.search),
                "note": position_search_note(f"{source}, {row.place}", row.search),
            }
        elif f in table:
            approx = table[f].pose.to_dict()
        elif f.with_name(f.stem + ".approx.json").is_file():
            approx = {"file": str(f.with_name(f.stem + ".approx.json"))}
        else:  # a drone photo's own GPS and gimbal tags, else its GPS position alone
            approx = prior_from_tags(f)
        jobs.append(Job(str(f), approx, seed + i, source if f in table else None))
    return jobs


def job_inputs(job: Job, shared: dict[str, Any]) -> dict[str, Any]:
    """The ``inputs`` block of one photo's RESULT.json.

    Parameters
    ----------
    job : Job
    shared : dict
        ``{"files": {...}, "options": {...}}`` common to the flight (ortho, DEM, camera).

    Returns
    -------
    dict
    """
    from .formats import file_record, json_ready

    files = {"photo": file_record(job.photo), **shared.get("files", {})}
    options: dict[str, Any] = {**shared.get("options", {}), "seed": job.seed}
    if job.approx is not None and "file" in job.approx:
        files["approx"] = file_record(job.approx["file"])
    elif job.approx is not None:
        if job.approx_source is not None:
            files["approx"] = file_record(job.approx_source)
        options["approx"] = json_ready(job.approx)
    return {"files": files, "options": options}


def _changed_input(result: dict[str, Any] | None, job: Job, shared: dict[str, Any]) -> str | None:
    """Which input of a photo's earlier result differs from this run's (the ortho, the DEM
    or the camera by their SHA-256, the approximate pose), or None. A rerun after a fix of
    the camera file skipped the photos done, keeping their poses from the wrong camera."""
    inputs = (result or {}).get("inputs") or {}
    files, options = inputs.get("files") or {}, inputs.get("options") or {}
    now = shared.get("files", {})
    for role in ("camera", "ortho", "dem"):
        old, new = (files.get(role) or {}).get("sha256"), (now.get(role) or {}).get("sha256")
        if old and new and old != new:
            return role if role != "camera" else "camera file"
    cam = shared.get("options", {}).get("camera")
    if cam is not None and "camera" in options and options["camera"] != cam:
        return "camera"
    if job.approx is not None and "file" in job.approx:
        old = (files.get("approx") or {}).get("sha256")
        new = _sha256(Path(job.approx["file"]))
        return "approximate pose file" if old and new and old != new else None
    if job.approx is not None and "approx" in options:
        from .formats import json_ready

        if options["approx"] != json_ready(job.approx):
            return "approximate pose"
    return None


def _sha256(p: Path) -> str | None:
    """The SHA-256 of a small file (an APPROX.json), None when unreadable."""
    import hashlib

    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        return None


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or "(no message)"


def run_job(
    job: Job,
    ortho: str,
    dem: str,
    camera: dict[str, Any],
    out_dir: str,
    shared: dict[str, Any] | None = None,
    products: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Georegister one photo and write its files; never raises for the photo's problems.

    Parameters
    ----------
    job : Job
    ortho, dem : str
        Paths of the reference rasters (opened here, in the worker).
    camera : dict
        :meth:`georeg.Camera.to_dict`.
    out_dir : str
    shared : dict, optional
        As :func:`job_inputs`.
    products : dict, optional
        What else to write for a solved photo: ``ortho_dir`` (its orthophoto as a COG,
        :func:`georeg.flight_ortho.write_photo_cog`), ``ortho_resolution`` (its cell size,
        default the photo's GSD), ``photo_reports`` (its report,
        :func:`georeg.photo_report.write_photo_report`, in ``<stem>.report/``). Written before
        the result file; one that cannot be written is a warning in the result (the pose is
        kept) and the photo is solved again by the next run.

    Returns
    -------
    dict
        ``{"photo", "status" ("done" or "failed"), "reason", "seconds"}``.
    """
    from .formats import file_record, footprints_geojson, georeg_result_to_dict, write_json
    from .pipeline import ApproxPose, georegister

    t0 = time.perf_counter()
    out = Path(out_dir)
    if shared is None:
        shared = {
            "files": {"ortho": file_record(ortho), "dem": file_record(dem)},
            "options": {"camera": camera},
        }
    inputs = job_inputs(job, shared)
    try:
        if job.approx is None:
            from .photo import check_readable

            # A file that is no image has no tags either: that is its failure, not the prior.
            check_readable(job.photo)
            raise InputError(NO_APPROX)
        cam = Camera.from_dict(camera)
        search = job.approx.get("search")
        note = job.approx.get("note") or search_note(job.name) if search is not None else None
        if search is not None:
            approx = None
        elif "file" in job.approx:
            # georegister reads the APPROX.json; a position alone it searches for around.
            approx = job.approx["file"]
        else:
            approx = ApproxPose.from_dict(job.approx, source=job.name)
        interior = _interior_sigma(shared)
        result = georegister(
            job.photo, ortho, dem, cam, approx, seed=job.seed, interior_sigma=interior,
            **(search or {}),
        )  # fmt: skip
        if note is not None:
            result.warnings.insert(0, note)
        d = georeg_result_to_dict(result, camera=cam, command="flight", inputs=inputs)
        if interior is not None:
            from .exif_camera import TagCamera, tag_camera_note

            source = str(shared["options"].get("camera_source", "tags"))
            tc = TagCamera(cam, source.removeprefix("the photos' "), *interior)
            d["warnings"].insert(0, tag_camera_note(job.name, tc, interior))
            d["camera"] = camera
    except Exception as e:  # any failure of one photo is that photo's record
        reason = str(e) if isinstance(e, GeoregError) else f"{type(e).__name__}: {_one_line(e)}"
        write_failure(out, job, reason, inputs)
        return _outcome(job, "failed", reason, t0)
    d["warnings"] = [*d["warnings"], *_write_products(job, result, d, cam, ortho, dem, out,
                                                       products or {})]  # fmt: skip
    # The footprint first, the result last: the result file marks the photo done.
    write_json(out / (job.stem + FOOTPRINT_SUFFIX), footprints_geojson([(job.name, result)]))
    write_json(out / (job.stem + RESULT_SUFFIX), d)
    return _outcome(job, "done", "", t0)


def _interior_sigma(shared: dict[str, Any]) -> tuple[float, ...] | None:
    """The flight's interior sigma (a camera from the photos' tags), else None."""
    v = shared.get("options", {}).get("interior_sigma")
    return tuple(float(x) for x in v) if v is not None else None


def _write_products(
    job: Job,
    result: Any,
    d: dict[str, Any],
    cam: Camera,
    ortho: str,
    dem: str,
    out: Path,
    products: dict[str, Any],
) -> list[str]:
    """The orthophoto and report of a solved photo (:func:`run_job`'s ``products``); the
    warnings of those that could not be written."""
    from .pipeline import photo_camera

    notes = []
    if products.get("ortho_dir"):
        from .camera import Pose
        from .flight_ortho import write_photo_cog

        try:
            # The pose as RESULT.json gives it, so the orthophoto is `georeg ortho
            # --pose-json`'s.
            c = d["center"]
            pose = Pose.from_heading_pitch_roll(
                np.array([c["x"], c["y"], c["z"]], dtype=float),
                d["heading_deg"], d["pitch_deg"], d["roll_deg"],
            )  # fmt: skip
            write_photo_cog(
                _ortho_path(products, job), job.photo, photo_camera(job.photo, cam), pose,
                result.crs, dem, products.get("ortho_resolution"), result.working_crs,
            )  # fmt: skip
        except Exception as e:  # the pose stands; the next run tries again
            notes.append(f"orthophoto not written: {type(e).__name__}: {_one_line(e)}")
    if products.get("photo_reports"):
        from .photo_report import write_photo_report

        try:
            write_photo_report(
                out / (job.stem + REPORT_DIR_SUFFIX), job.photo, result,
                photo_camera(job.photo, cam), ortho, dem, back_link="../" + REPORT,
            )  # fmt: skip
        except Exception as e:
            notes.append(f"photo report not written: {type(e).__name__}: {_one_line(e)}")
    return notes


def _ortho_path(products: dict[str, Any], job: Job) -> Path:
    from .flight_ortho import ORTHO_SUFFIX

    return Path(products["ortho_dir"]) / (job.stem + ORTHO_SUFFIX)


def _products_present(out: Path, job: Job, products: dict[str, Any]) -> bool:
    """Whether the orthophoto and report asked for are there for a done photo."""
    from .photo_report import REPORT_PAGE

    if products.get("ortho_dir") and not _ortho_path(products, job).is_file():
        return False
    page = out / (job.stem + REPORT_DIR_SUFFIX) / REPORT_PAGE
    return not (products.get("photo_reports") and not page.is_file())


def write_failure(out: Path, job: Job, reason: str, inputs: dict[str, Any] | None = None) -> None:
    """Write the failure record of ``job`` (removing a stale footprint)."""
    from .formats import failure_to_dict, file_record, write_json

    if inputs is None:
        inputs = {"files": {"photo": file_record(job.photo)}, "options": {"seed": job.seed}}
    (out / (job.stem + FOOTPRINT_SUFFIX)).unlink(missing_ok=True)
    write_json(
        out / (job.stem + RESULT_SUFFIX), failure_to_dict(reason, command="flight", inputs=inputs)
    )


def _outcome(job: Job, status: str, reason: str, t0: float) -> dict[str, Any]:
    return {
        "photo": job.name,
        "status": status,
        "reason": reason,
        "seconds": round(time.perf_counter() - t0, 3),
    }


# -- the per-photo results, read back -------------------------------------------------------------


@dataclass
class _Record:
    """What the flight files need of one photo's RESULT.json."""

    photo: str
    status: str  # done / failed / pending
    reason: str = ""
    result: dict[str, Any] | None = None
    features: list[dict[str, Any]] = field(default_factory=list)
    record: dict[str, Any] | None = None  # the failure record, for its approximate pose


def _read_record(out: Path, job: Job) -> _Record:
    """The record of ``job`` from its files (``pending`` when there is no readable result)."""
    try:
        d = json.loads((out / (job.stem + RESULT_SUFFIX)).read_text())
    except (OSError, ValueError):
        return _Record(job.name, "pending")
    if d.get("status") == "ok":
        try:
            gj = json.loads((out / (job.stem + FOOTPRINT_SUFFIX)).read_text())
        except (OSError, ValueError):
            return _Record(job.name, "pending")  # done is result *and* footprint
        return _Record(job.name, "done", "", d, list(gj.get("features", [])))
    return _Record(job.name, "failed", str(d.get("error", "")), record=d)


def _products(opts: RunOptions) -> dict[str, Any]:
    """:func:`run_job`'s ``products`` of a run (its folders created, matplotlib checked)."""
    if opts.photo_reports:
        from .photo_report import _pyplot

        _pyplot()  # no matplotlib: bad input before any photo, not a warning per photo
    if opts.ortho_dir is not None:
        Path(opts.ortho_dir).mkdir(parents=True, exist_ok=True)
    return {
        "ortho_dir": None if opts.ortho_dir is None else str(opts.ortho_dir),
        "ortho_resolution": opts.ortho_resolution,
        "photo_reports": bool(opts.photo_reports),
    }


def _remove_stale_temporaries(out: Path, ortho_dir: str | Path | None = None) -> None:
    """Remove the temporary files a killed run (SIGKILL, power cut) may have left in ``out``,
    its photo reports and ``ortho_dir`` (one flight runs per output folder at a time)."""
    from ._atomic import is_temporary

    folders = [out, out / COLMAP_DIR, *out.glob("*" + REPORT_DIR_SUFFIX)]
    if ortho_dir is not None:
        folders.append(Path(ortho_dir))
    for folder in folders:
        if folder.is_dir():
            for f in folder.iterdir():
                if is_temporary(f):
                    f.unlink(missing_ok=True)


def _result_view(d: dict[str, Any]) -> Any:
    """Duck-typed :class:`georeg.GeoregResult` from a RESULT.json, as much as
    :func:`georeg.formats.eo_record` reads; with the file's omega, phi, kappa, which
    ``eo_record`` copies (recomputed from the rounded heading, pitch and roll they could
    differ in the last digit)."""
    from .exports import crs_from_wkt

    c = d["center"]
    opk = tuple(d.get(k) for k in ("omega_deg", "phi_deg", "kappa_deg"))
    return SimpleNamespace(
        crs=crs_from_wkt(d["crs"]["wkt"]),
        center=np.array([c["x"], c["y"], c["z"]], dtype=float),
        heading_deg=float(d["heading_deg"]),
        pitch_deg=float(d["pitch_deg"]),
        roll_deg=float(d["roll_deg"]),
        omega_phi_kappa_deg=None if None in opk else tuple(float(v) for v in opk if v is not None),
        true_heading_deg=float(d["true_heading_deg"]),
        adjustment=None,
        std=d["std"],
        resection=SimpleNamespace(
            covariance=np.asarray(d["covariance"], dtype=float),
            rmse_px=float(d["rmse_px"]) if d.get("rmse_px") is not None else math.nan,
            n_inliers=int(d["n_inliers"]),
        ),
    )


def write_flight_files(
    out: Path, records: list[_Record], camera: Camera, ortho_dir: str | Path | None = None
) -> list[dict[str, Any]]:
    """(Re)write the flight's files from the per-photo records, each atomically.

    Parameters
    ----------
    out : Path
    records : list of _Record
        In photo order; ``pending`` ones are left out.
    camera : Camera
    ortho_dir : str or Path, optional
        The flight's orthophotos: ``mosaic.vrt`` there is rebuilt from the solved photos'.

    Returns
    -------
    list of dict
        The rows of the EO CSV.
    """
    from .exports import cartesian_frame, crs_from_wkt, write_colmap, write_odm_gcp_list
    from .formats import (
        eo_record,
        write_eo_csv,
        write_json,
        write_orthority_csv,
        write_orthority_int_param,
    )

    done = [r for r in records if r.status == "done" and r.result is not None]
    crs = crs_from_wkt(done[0].result["crs"]["wkt"]) if done and done[0].result else None
    rows = []
    for r in records:
        if r.status == "done" and r.result is not None:
            rows.append(eo_record(r.photo, _result_view(r.result), crs=crs))
        elif r.status == "failed":
            rows.append(eo_record(r.photo, None, r.reason))
    write_eo_csv(out / EO_CSV, rows, crs)
    # Orthority projects its world coordinates as a Cartesian frame: its exterior parameters
    # are in the photos' working frame when the flight's CRS is not one (Web Mercator, ...).
    solved = [(r.photo, r.result) for r in done if r.result is not None]
    frame = cartesian_frame(solved) if solved else crs
    oty_rows = rows
    if frame is not None and crs is not None and not frame.equals(crs):
        oty_rows = [eo_record(p, _result_view(d), crs=frame) for p, d in solved]
    write_orthority_csv(out / ORTHORITY_CSV, oty_rows, frame)
    if camera.size is not None:
        write_orthority_int_param(out / ORTHORITY_INT, camera)
    write_json(
        out / FOOTPRINTS,
        {"type": "FeatureCollection", "features": [f for r in done for f in r.features]},
    )
    named = [(p, d) for p, d in solved if _exportable(p)]  # the flight warned of the others
    if named and camera.size is not None:
        (out / COLMAP_DIR).mkdir(exist_ok=True)
        write_colmap(out / COLMAP_DIR, named, camera)
        write_odm_gcp_list(out / GCP_LIST, named)
    write_json_lines(out / RESULTS_JSONL, [r.result if r.status == "done" else r.record
                                           for r in records if r.status != "pending"])  # fmt: skip
    write_json(out / SUMMARY, flight_state(records))
    _write_report(out, records)
    if ortho_dir is not None:
        from .flight_ortho import MOSAIC, ORTHO_SUFFIX, write_mosaic_vrt

        tifs = [Path(ortho_dir) / (Path(r.photo).stem + ORTHO_SUFFIX) for r in done]
        write_mosaic_vrt(Path(ortho_dir) / MOSAIC, [t for t in tifs if t.is_file()])
    return rows


def _exportable(photo: str) -> bool:
    """Whether a photo's name fits the COLMAP model and ODM's gcp_list.txt (no white space:
    their fields are separated by it); the flight's other files hold any name."""
    return not any(ch.isspace() for ch in photo)


def write_json_lines(path: Path, objects: list[dict[str, Any] | None]) -> None:
    """``results.jsonl``: one photo's RESULT.json per line (compact, UTF-8, in flight order),
    written atomically; the JSON Lines format (``jq``, ``pandas.read_json(lines=True)``,
    DuckDB's ``read_json``)."""
    from .formats import atomic_write, json_ready

    with atomic_write(path, "wb") as fh:
        for d in objects:
            if d is not None:
                line = json.dumps(
                    json_ready(d), ensure_ascii=False, allow_nan=False, separators=(",", ":")
                )
                fh.write(line.encode("utf-8") + b"\n")


def _status(r: _Record) -> str:
    return "no_approx" if r.status == "failed" and r.reason == NO_APPROX else r.status


def flight_state(records: list[_Record]) -> dict[str, Any]:
    """The content of ``flight_summary.json``: every photo with its status (``done``,
    ``failed``, ``no_approx``, or ``pending`` while a run goes on), reason and, when solved,
    ``n_inliers``, ``rmse_px`` and ``std``. It holds nothing of the run (no time), so it is
    byte-identical for the same results."""
    photos = []
    for r in records:
        e: dict[str, Any] = {"photo": r.photo, "status": _status(r), "reason": r.reason}
        if r.status == "done" and r.result is not None:
            e["n_inliers"] = r.result.get("n_inliers")
            e["rmse_px"] = r.result.get("rmse_px")
            e["std"] = r.result.get("std")
        photos.append(e)
    counts = {s: sum(p["status"] == s for p in photos) for s in ("done", "failed", "no_approx")}
    pending = sum(p["status"] == "pending" for p in photos)
    return {"n_photos": len(photos), **counts, **({"pending": pending} if pending else {}),
            "photos": photos}  # fmt: skip


def _approx_lonlat(d: dict[str, Any] | None) -> tuple[float, float] | None:
    """WGS 84 longitude, latitude of the approximate pose a failure record names, if any."""
    if not d:
        return None
    try:
        from pyproj import CRS

        from .approx import ApproxPose
        from .geo.crs import transform_points

        inputs = d.get("inputs") or {}
        opt = (inputs.get("options") or {}).get("approx")
        f = (inputs.get("files") or {}).get("approx") or {}
        if isinstance(opt, dict):
            a = ApproxPose.from_dict(opt)
        elif str(f.get("path", "")).endswith(".json"):
            a = ApproxPose.from_json(f["path"])
        else:
            return None
        lon, lat = transform_points(a.crs, CRS.from_epsg(4326), [a.x], [a.y])
        return float(lon[0]), float(lat[0])
    except Exception:  # the report shows what it can; the failure itself is in the table
        return None


def _link(out: Path, stem: str) -> str | None:
    """The page a photo's row links to: its report when written, else its RESULT.json."""
    from .photo_report import REPORT_PAGE

    page = f"{stem}{REPORT_DIR_SUFFIX}/{REPORT_PAGE}"
    if (out / page).is_file():
        return page
    return (stem + RESULT_SUFFIX) if (out / (stem + RESULT_SUFFIX)).is_file() else None


def _write_report(out: Path, records: list[_Record]) -> None:
    from .flight_report import ReportPhoto, write_flight_report

    photos = []
    for r in records:
        stem = Path(r.photo).stem
        photos.append(
            ReportPhoto(
                r.photo,
                _status(r),
                r.reason,
                r.result if r.status == "done" else None,
                r.features if r.status == "done" else [],
                _approx_lonlat(r.record) if r.status == "failed" else None,
                _link(out, stem),
            )
        )
    write_flight_report(out / REPORT, photos)


# -- the batch -------------------------------------------------------------------------------------


@dataclass
class FlightSummary:
    """What a flight did, photo by photo.

    Attributes
    ----------
    photos : list of dict
        One per photo found, in file-name order: ``photo``, ``status`` (``"done"``,
        ``"skipped"`` (done by an earlier run), ``"failed"`` or ``"no_approx"``), ``reason``,
        ``seconds`` (None when skipped), ``n_inliers`` and ``std`` (solved photos).
    out_dir : Path
    seconds : float
        Wall time of the run.
    """

    photos: list[dict[str, Any]]
    out_dir: Path
    seconds: float = 0.0

    def count(self, status: str) -> int:
        return sum(p["status"] == status for p in self.photos)

    @property
    def ok(self) -> bool:
        """Every photo is done (now or before)."""
        return all(p["status"] in ("done", "skipped") for p in self.photos)

    @property
    def exit_status(self) -> int:
        """:data:`EXIT_OK` or :data:`EXIT_SOME_FAILED`."""
        return EXIT_OK if self.ok else EXIT_SOME_FAILED

    def to_dict(self) -> dict[str, Any]:
        counts = {s: self.count(s) for s in ("done", "skipped", "failed", "no_approx")}
        return {"n_photos": len(self.photos), **counts, "seconds": self.seconds,
                "photos": self.photos}  # fmt: skip


class _Progress:
    """Progress on stderr: on a terminal a tqdm bar (photos finished of those to run, with
    done / failed / without an approximate pose / skipped / remaining and photos per minute,
    counted as the summary on stdout counts them), elsewhere (a log file) the same counts as a
    line at most every ``interval_s``; per-photo lines when verbose. The count line is printed
    once more at the end in both cases."""

    def __init__(self, total: int, stream: TextIO | None, verbose: bool, interval_s: float = 10.0):
        self.total, self.verbose, self.interval_s = total, verbose, interval_s
        self.stream = stream
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.done = self.failed = self.no_approx = self.skipped = 0
        self.t0 = time.monotonic()
        self._last = -math.inf
        self._bar: Any = None

    def _left(self) -> int:
        return self.total - self.done - self.failed - self.no_approx - self.skipped

    def _rate(self) -> float:
        finished = self.done + self.failed + self.no_approx
        dt = time.monotonic() - self.t0
        return finished / dt * 60.0 if dt > 0 and finished else 0.0

    def counts(self) -> str:
        return (
            f"{self.done} done, {self.failed} failed, {self.no_approx} without an approximate "
            f"pose, {self.skipped} skipped, {self._left()} remaining; "
            f"{self._rate():.1f} photos/min"
        )

    def line(self) -> str:
        left = self._left()
        rate = self._rate()
        eta = f"{left / rate:.1f} min" if rate > 0 else "?"
        return f"flight: {self.counts()}, ETA {eta}"

    def start(self) -> None:
        """Show the bar now (on a terminal), before the first photo finishes."""
        if self.tty and self.stream is not None and self._bar is None:
            self._start_bar()

    def _start_bar(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(
            total=self.total - self.skipped,
            unit="photo",
            desc="flight",
            file=self.stream,
            dynamic_ncols=True,
            leave=False,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} [{elapsed}<{remaining}] "
            "{postfix}",
        )
        self._bar.set_postfix_str(self.counts(), refresh=True)

    def update(self, outcome: dict[str, Any] | None = None, final: bool = False) -> None:
        if outcome is not None:
            if outcome["status"] == "done":
                self.done += 1
            elif outcome.get("reason") == NO_APPROX:  # as print_summary counts it
                self.no_approx += 1
            else:
                self.failed += 1
        if self.stream is None:
            return
        if self.tty:
            self._update_bar(outcome, final)
            return
        if self.verbose and outcome is not None:
            msg = f"{outcome['photo']}: {outcome['status']} {outcome.get('reason', '')}".rstrip()
            print(msg, file=self.stream)
        now = time.monotonic()
        if not final and now - self._last < self.interval_s:
            return
        self._last = now
        print(self.line(), file=self.stream)
        self.stream.flush()

    def _update_bar(self, outcome: dict[str, Any] | None, final: bool) -> None:
        if self._bar is None:
            self._start_bar()
        if outcome is not None:
            if self.verbose:
                msg = f"{outcome['photo']}: {outcome['status']} {outcome.get('reason', '')}"
                self._bar.write(msg.rstrip(), file=self.stream)
            self._bar.set_postfix_str(self.counts(), refresh=False)
            self._bar.update(1)
        if final and self.stream is not None:
            # tqdm draws at most every mininterval: the last photos can finish inside it, and
            # the bar would be cleared without ever showing its final count.
            self._bar.refresh()
            self._bar.close()
            print(self.line(), file=self.stream)
            self.stream.flush()


def _executor(
    jobs: list[Job],
    args: tuple[Any, ...],
    workers: int,
    scheduler: str | None,
    processes: bool,
) -> Iterable[tuple[Job, dict[str, Any] | BaseException]]:
    """Run the jobs; yield (job, outcome or the exception that lost it) as they finish."""
    if scheduler is None and workers <= 1:
        for j in jobs:
            try:
                yield j, run_job(j, *args)
            except Exception as e:  # e.g. the output folder went away
                yield j, e
        return
    from ._dask import dask_client

    with dask_client(workers, scheduler, processes) as client:
        from dask.distributed import as_completed

        futures = {
            client.submit(run_job, j, *args, key=f"georeg-flight-{i}-{j.stem}", pure=False): j
            for i, j in enumerate(jobs)
        }
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                yield job, fut.result()
            except (Exception, asyncio.CancelledError) as e:  # KilledWorker, lost, ...
                yield job, e
            fut.release()


@dataclass(frozen=True)
class RunOptions:
    """How :func:`flight` and :func:`run_flight` run the photos.

    Attributes
    ----------
    workers : int
        Worker processes of the local Dask cluster; 1 runs in this process (no Dask needed).
    scheduler : str, optional
        Address of an existing ``dask.distributed`` scheduler (then ``workers`` is ignored).
    processes : bool
        Local cluster workers as processes (default) or threads.
    redo : bool
        Solve again the photos an earlier run finished.
    progress : text stream, optional
        Where the live count line goes (e.g. ``sys.stderr``); None for silence.
    verbose : bool
        Also one line per finished photo.
    rewrite_every_s : float
        Rewrite the flight files at most this often while results arrive (and at the end).
    ortho_dir : str or Path, optional
        Write each solved photo's orthophoto here as a COG (``<stem>.ortho.tif``, the grid of
        ``georeg ortho``) and ``mosaic.vrt`` of them all (:mod:`georeg.flight_ortho`).
    ortho_resolution : float, optional
        Cell size of those orthophotos (default: each photo's GSD).
    photo_reports : bool
        Write each solved photo's report (:mod:`georeg.photo_report`) in
        ``<stem>.report/``, linked from ``flight_report.html`` (needs matplotlib).
    on_start : callable, optional
        Called once the inputs are checked, before the first photo is solved (not when
        every photo is done already); ``georeg flight`` announces a cold kernel cache there.
    """

    workers: int = 1
    scheduler: str | None = None
    processes: bool = True
    redo: bool = False
    progress: TextIO | None = None
    verbose: bool = False
    rewrite_every_s: float = 5.0
    ortho_dir: str | Path | None = None
    ortho_resolution: float | None = None
    photo_reports: bool = False
    on_start: Callable[[], None] | None = None

    def __post_init__(self) -> None:
        check_int("workers", self.workers, MIN_WORKERS, why="1 runs in this process")
        check_real("rewrite_every_s", self.rewrite_every_s, minimum=0.0)
        check_real(
            "ortho_resolution", self.ortho_resolution, minimum=0.0, min_open=True, optional=True
        )


@dataclass(frozen=True)
class FlightOptions(RunOptions):
    """How :func:`flight` finds and runs the photos: :class:`RunOptions` and the two settings
    of finding the jobs (:func:`find_jobs`).

    Attributes
    ----------
    approx_crs : str, optional
        CRS of the approximate-pose table when it names none.
    seed : int
        Seed of the first photo (each next one gets the next seed): reproducible whatever
        the scheduling.
    """

    approx_crs: str | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("seed", self.seed, 0)


def flight(
    photos: str | Path | list[str | Path] | tuple[str | Path, ...],
    ortho: str | Path,
    dem: str | Path,
    camera: Camera | str | Path | Mapping[str, Any] | None,
    out_dir: str | Path,
    *,
    approx: str | Path | None = None,
    options: RunOptions | None = None,
    **shortcuts: Any,
) -> FlightSummary:
    """Georegister every photo of a flight (see the module docstring for the files).

    Parameters
    ----------
    photos : str or Path, or list of them
        Folder, glob pattern, one photo or manifest CSV, or a list of photo files
        (:func:`find_jobs`).
    ortho, dem : str or Path
        Reference orthophoto and DEM (paths: every worker opens them itself).
    camera : Camera, path, mapping or None
        Interior orientation (or a camera JSON's mapping), or a camera file
        (:func:`georeg.read_camera`; then hashed into every RESULT.json). None takes it from
        the photos' own tags (:func:`georeg.exif_camera.camera_from_tags`; every photo's must
        agree), with their uncertainty in the std.
    out_dir : str or Path
        Where the results go (created; shared by the workers on a cluster).
    approx : str or Path, optional
        Approximate-pose table (:func:`find_jobs`).
    options : FlightOptions or RunOptions, optional
        How to find and run the photos (a plain :class:`RunOptions` takes ``approx_crs=None``
        and ``seed=0``).
    **shortcuts
        Fields of :class:`FlightOptions` as keywords, applied over ``options``:
        ``approx_crs`` (CRS of the table when it names none), ``seed`` (of the first photo;
        each next one gets the next seed, reproducible whatever the scheduling), and those of
        :class:`RunOptions` (``workers``, ``scheduler``, ``processes``, ``redo``,
        ``progress``, ``verbose``, ``rewrite_every_s``).

    Returns
    -------
    FlightSummary

    Raises
    ------
    InputError
        Bad input (no photo, malformed table, camera file), or Dask missing for
        ``workers > 1``.
    """
    from .camera_formats import read_camera
    from .formats import created_utc
    from .geo.mosaic import is_tile_set
    from .geo.raster import check_raster

    created_utc()  # a malformed SOURCE_DATE_EPOCH fails before the flight, not after
    _no_solve_options(shortcuts)
    opts = merge_options(FlightOptions, _flight_options(options), shortcuts, "flight")
    if isinstance(camera, Mapping):  # a camera JSON's object, as georegister takes it
        camera = Camera.from_dict(camera)
    if camera is not None and not isinstance(camera, Camera | str | os.PathLike):  # Path(5)
        raise InputError(
            f"camera must be a georeg.Camera, the path of a camera file, a camera JSON "
            f"mapping or None (the photos' tags), got a {type(camera).__name__}"
        )
    camera_path = None if camera is None or isinstance(camera, Camera) else Path(camera)
    given = {"photos": photos, "approx": approx, "camera": camera_path, "ortho": ortho, "dem": dem}
    _check_inputs_not_written(given, Path(out_dir), opts.ortho_dir)
    cam = read_camera(camera_path) if camera_path is not None else camera
    assert cam is None or isinstance(cam, Camera)
    for what, path in (("ortho", ortho), ("dem", dem)):
        # A folder or pattern of tiles, or a GDAL name, is for check_raster to judge.
        if not (Path(path).exists() or is_tile_set(path) or str(path).startswith("/vsi")):
            raise InputError(f"{path}: no such {what} file")
        check_raster(path)  # a reference every photo would fail on stops the flight here
    # The flight's own orthophotos are no photos of it (--ortho-dir PHOTOS: a rerun took
    # <stem>.ortho.tif for a photo "without an approximate pose").
    own: tuple[Path, ...] = ()
    if opts.ortho_dir is not None and Path(opts.ortho_dir).is_dir():
        from .flight_ortho import ORTHO_SUFFIX

        own = tuple(Path(opts.ortho_dir).glob("*" + ORTHO_SUFFIX))
    jobs = find_jobs(photos, approx, opts.approx_crs, opts.seed, exclude=(ortho, dem, *own))
    tagged = None
    if cam is None:
        cam, tagged = _camera_from_tags(jobs)
    _check_camera_fits_some_photo(cam, camera_path, jobs)
    spaced = [j.name for j in jobs if not _exportable(j.name)]
    if spaced:
        more = f" and {len(spaced) - 1} more" if len(spaced) > 1 else ""
        warnings.warn(
            f"{spaced[0]!r}{more}: left out of the COLMAP model and gcp_list.txt, whose "
            "formats cannot hold a name with spaces (rename the photos to have them there)",
            UserWarning,
            stacklevel=2,
        )
    return _run(jobs, Path(ortho), Path(dem), cam, Path(out_dir), opts, camera_path, tagged)[0]


def _camera_from_tags(jobs: list[Job]) -> tuple[Camera, TagCamera]:
    """The camera of the flight's photos' own tags (headers only), the same for every photo
    that has some: a flight is one camera's (its COLMAP and Orthority files hold one)."""
    from .exif_camera import camera_from_tags, has_camera_tags, read_camera_tags

    first: TagCamera | None = None
    read = [(j, read_camera_tags(j.photo)) for j in jobs]
    tagged = [(j, t) for j, t in read if has_camera_tags(t)]
    if not tagged:
        camera_from_tags(jobs[0].photo, tags=read[0][1])  # raises: no focal length in its tags
    # A photo with no such tags at all (stripped by an editor) is solved with the flight's
    # camera; one whose tags do not fit it (cropped, turned, disagreeing) is refused.
    for j, t in tagged:
        tc = camera_from_tags(j.photo, tags=t)
        if first is None:
            first, name = tc, j.name
        elif tc.camera != first.camera:
            a, b = tc.camera, first.camera
            raise InputError(
                f"{j.name}: its tags describe another camera than {name}'s (focal "
                f"{a.fx:.1f} px at {a.size} against {b.fx:.1f} px at {b.size}): a flight is "
                "solved with one camera; give --camera, or run each camera's photos as a "
                "flight of its own"
            )
    assert first is not None
    return first.camera, first


#: The files a flight writes in its output folder (besides each photo's ``RESULT_SUFFIX``
#: and ``FOOTPRINT_SUFFIX`` files, and the ``.prj`` beside each CSV).
FLIGHT_FILES = (
    EO_CSV, ORTHORITY_CSV, ORTHORITY_INT, FOOTPRINTS, SUMMARY, TIMINGS, REPORT, RESULTS_JSONL,
    GCP_LIST,
)  # fmt: skip


def _written_by_flight(path: Path, out: Path, ortho_dir: Path | None) -> str | None:
    """Which folder of the flight's outputs ``path`` (a file) would be written over in, or None."""
    from .flight_ortho import MOSAIC, ORTHO_SUFFIX

    real = Path(os.path.realpath(path))
    names = {*FLIGHT_FILES, *(Path(n).with_suffix(".prj").name for n in (EO_CSV, ORTHORITY_CSV))}
    if real.parent == Path(os.path.realpath(out)):
        if real.name in names or real.name.endswith((RESULT_SUFFIX, FOOTPRINT_SUFFIX)):
            return f"the output folder {out}"
    if Path(os.path.realpath(out / COLMAP_DIR)) == real.parent:
        return f"the output folder {out}"
    if ortho_dir is not None and real.parent == Path(os.path.realpath(ortho_dir)):
        if real.name == MOSAIC or real.name.endswith(ORTHO_SUFFIX):
            return f"the --ortho-dir folder {ortho_dir}"
    return None


def _check_inputs_not_written(
    given: dict[str, Any], out: Path, ortho_dir: str | Path | None
) -> None:
    """Refuse an input that the flight would write over: an earlier run's Orthority files or
    EO CSV given as the camera or the priors of a rerun into the same folder, its mosaic.vrt
    as the ortho. It was replaced by the new results (the prior lost).

    Raises
    ------
    InputError
        Naming the input, the file and the folder.
    """
    for what, path in given.items():
        if not isinstance(path, str | os.PathLike) or not os.path.isfile(path):
            continue
        where = _written_by_flight(Path(path), out, None if ortho_dir is None else Path(ortho_dir))
        if where is not None:
            raise InputError(
                f"{path}: the {what} file is one the flight writes in {where}: it would be "
                f"overwritten; copy it elsewhere first, or give another output folder"
            )


def _check_camera_fits_some_photo(cam: Camera, path: Path | None, jobs: list[Job]) -> None:
    """Refuse a camera whose size is that of none of the photos (their headers only): every
    photo would fail on it one by one (exit 3) where the flight's input is the mistake.
    Photos of several sizes, some of the camera's, still fail alone.

    Raises
    ------
    InputError
        Naming the camera file, its size, the photos' sizes and the likely cause.
    """
    if cam.size is None or not jobs:
        return
    from collections import Counter

    from .diagnose import photo_size_mismatch
    from .photo import photo_size

    sizes: Counter[tuple[int, int]] = Counter()
    for job in jobs:
        try:
            size = photo_size(job.photo)
        except InputError:
            continue  # an unreadable photo is its own failure
        if size is None:
            return  # a format whose size is known only once decoded
        if size == tuple(cam.size):
            return
        sizes[size] += 1
    if not sizes:
        return
    (w, h), n = sizes.most_common(1)[0]
    cw, ch = cam.size
    others = len(sizes) - 1
    shown = f"{w}x{h}" + (f" for {n}, {others} other size{'s' * (others > 1)}" if others else "")
    raise InputError(
        f"{path if path is not None else 'the camera'}: its size {cw}x{ch} is that of none of "
        f"the {sum(sizes.values())} photos ({shown}): "
        f"{photo_size_mismatch((w, h), (cw, ch))}"
    )


def _no_solve_options(shortcuts: dict[str, Any]) -> None:
    """A georegister option given to :func:`flight` (``n_landmarks=80``) is named as such:
    Python's 'unexpected keyword argument' did not say that the flight has no solve options.

    Raises
    ------
    TypeError
        As for any unknown keyword, with the reason.
    """
    from .pipeline import SolveOptions

    solve = {f.name for f in fields(SolveOptions)} - {f.name for f in fields(FlightOptions)}
    given = sorted(set(shortcuts) & solve)
    if given:
        raise TypeError(
            f"flight() got an unexpected keyword argument {given[0]!r} (a georegister "
            "option: a flight solves every photo with georegister's defaults)"
        )


def _flight_options(options: RunOptions | None) -> FlightOptions | None:
    """A caller's :class:`RunOptions` as :class:`FlightOptions` (job-finding defaults)."""
    if options is None or isinstance(options, FlightOptions):
        return options
    if not isinstance(options, RunOptions):  # a dict: an AttributeError below
        from ._options import _wrong_options

        raise TypeError(_wrong_options(RunOptions, options, "flight"))
    # Field by field: dataclasses.asdict would deep-copy the progress stream.
    return FlightOptions(**{f.name: getattr(options, f.name) for f in fields(RunOptions)})


def run_flight(
    jobs: list[Job],
    ortho: Path,
    dem: Path,
    camera: Camera,
    out_dir: Path,
    *,
    camera_path: Path | None = None,
    options: RunOptions | None = None,
    **shortcuts: Any,
) -> list[dict[str, Any]]:
    """Run a list of jobs (:func:`find_jobs`) as :func:`flight` does; the EO rows.

    Parameters
    ----------
    jobs : list of Job
    ortho, dem : Path
    camera : Camera
    out_dir : Path
    camera_path : Path, optional
        The camera file, recorded (hashed) in every RESULT.json; without it the camera's
        parameters are recorded as an option.
    options : RunOptions, optional
        How to run the jobs (default ``RunOptions()``).
    **shortcuts
        Fields of :class:`RunOptions` as keywords, applied over ``options``.

    Returns
    -------
    list of dict
        One row of ``exterior_orientations.csv`` per job (:func:`georeg.formats.eo_record`),
        in photo order.
    """
    opts = merge_options(RunOptions, options, shortcuts, "run_flight")
    return _run(jobs, Path(ortho), Path(dem), camera, Path(out_dir), opts, camera_path)[1]


def _run(
    jobs: list[Job],
    ortho: Path,
    dem: Path,
    cam: Camera,
    out: Path,
    opts: RunOptions,
    camera_path: Path | None = None,
    tagged: TagCamera | None = None,
) -> tuple[FlightSummary, list[dict[str, Any]]]:
    from .formats import file_record

    t_start = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    shared: dict[str, Any] = {"files": {"ortho": file_record(ortho), "dem": file_record(dem)}}
    if camera_path is not None:
        shared["files"]["camera"] = file_record(camera_path)
    else:
        shared["options"] = {"camera": cam.to_dict()}
    if tagged is not None:
        # Recorded with the camera, so that a rerun sees the same inputs, and read by every
        # worker (run_job).
        shared["options"]["camera_source"] = f"the photos' {tagged.source}"
        shared["options"]["interior_sigma"] = list(tagged.interior_sigma)
    products = _products(opts)
    args = (str(ortho), str(dem), cam.to_dict(), str(out), shared, products)

    _remove_stale_temporaries(out, opts.ortho_dir)
    records = {j.name: _read_record(out, j) for j in jobs}
    entries: dict[str, dict[str, Any]] = {}
    todo = []
    changed: dict[str, list[str]] = {}
    for j in jobs:
        done = records[j.name].status == "done" and _products_present(out, j, products)
        what = _changed_input(records[j.name].result, j, shared) if done else None
        if what is not None:  # solved from other inputs: its result is not this run's
            changed.setdefault(what, []).append(j.name)
            done = False
        if done and not opts.redo:
            entries[j.name] = {"photo": j.name, "status": "skipped", "reason": "",
                               "seconds": None}  # fmt: skip
        else:
            todo.append(j)
    for what, names in changed.items():
        if opts.redo:
            break
        more = f" and {len(names) - 1} more" if len(names) > 1 else ""
        warnings.warn(
            f"{names[0]!r}{more}: solved by an earlier run with another {what}; solved again",
            UserWarning,
            stacklevel=3,
        )
    if todo and opts.on_start is not None:
        opts.on_start()
    bar = _Progress(len(jobs), opts.progress, opts.verbose)
    bar.skipped = len(jobs) - len(todo)
    bar.start()
    by_name = {j.name: j for j in jobs}
    last_write, write_cost = time.monotonic(), 0.0
    for job, got in _executor(todo, args, opts.workers, opts.scheduler, opts.processes):
        if isinstance(got, BaseException):
            reason = f"worker lost: {type(got).__name__}: {_one_line(got)}"
            try:
                write_failure(out, job, reason, job_inputs(job, shared))
            except OSError:
                pass
            got = {"photo": job.name, "status": "failed", "reason": reason, "seconds": None}
        entries[job.name] = got
        records[job.name] = _read_record(out, by_name[job.name])
        if records[job.name].status == "pending":  # the files vanished: say so
            records[job.name] = _Record(job.name, "failed", got["reason"] or "no result file")
        bar.update(got)
        # Rewriting never takes more than a sixth of the time: at least 5x its own cost apart.
        if time.monotonic() - last_write >= max(opts.rewrite_every_s, 5.0 * write_cost):
            t_write = time.monotonic()
            write_flight_files(out, [records[j.name] for j in jobs], cam, opts.ortho_dir)
            last_write = time.monotonic()
            write_cost = last_write - t_write
    rows = write_flight_files(out, [records[j.name] for j in jobs], cam, opts.ortho_dir)
    # Every writer of this run is done: what a process killed mid-write left (e.g. a worker of
    # a killed earlier run that outlived it by a moment) goes now.
    _remove_stale_temporaries(out, opts.ortho_dir)
    bar.update(final=True)

    photos_out = []
    for j in jobs:
        e = dict(entries[j.name])
        if e["status"] == "failed" and e["reason"] == NO_APPROX:
            e["status"] = "no_approx"
        d = records[j.name].result
        if d is not None and records[j.name].status == "done":
            e["n_inliers"] = d.get("n_inliers")
            e["rmse_px"] = d.get("rmse_px")
            e["std"] = d.get("std")
        photos_out.append(e)
    summary = FlightSummary(photos_out, out, round(time.monotonic() - t_start, 3))
    _write_timings(out, summary)
    return summary, rows


def _write_timings(out: Path, summary: FlightSummary) -> None:
    """``flight_timings.json``: this run's wall time and, per photo, its status in this run and
    its solve time (kept from the earlier run's file for a photo skipped as done)."""
    from .formats import write_json

    before: dict[str, Any] = {}
    try:
        old = json.loads((out / TIMINGS).read_text())
        before = {p["photo"]: p.get("seconds") for p in old.get("photos", [])}
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        pass
    photos = []
    for p in summary.photos:
        seconds = p.get("seconds")
        if p["status"] == "skipped":
            seconds = before.get(p["photo"])
        photos.append({"photo": p["photo"], "run_status": p["status"], "seconds": seconds})
    write_json(out / TIMINGS, {"seconds": summary.seconds, "photos": photos})


def collect(out_dir: str | Path, camera: Camera | str | Path | None) -> list[dict[str, Any]]:
    """Rebuild the flight files of ``out_dir`` from its per-photo results alone.

    Parameters
    ----------
    out_dir : str or Path
    camera : Camera, path or None
        The flight's camera (for the COLMAP model); None: the one its results record (a
        flight whose camera came from the photos' tags).

    Returns
    -------
    list of dict
        ``{"photo", "status", "reason"}`` per result file, in name order.
    """
    from .camera_formats import read_camera

    out = Path(out_dir)
    if camera is None:
        cam = _recorded_camera(out)
    elif not isinstance(camera, Camera):  # its orthority_int_param.yaml is rewritten
        _check_inputs_not_written({"camera": camera}, out, None)
        cam = read_camera(camera)
    else:
        cam = camera
    records = []
    for f in sorted(out.glob("*" + RESULT_SUFFIX)):
        try:
            d = json.loads(f.read_text())
            name = Path(d["inputs"]["files"]["photo"]["path"]).name
        except (OSError, ValueError, KeyError, TypeError):
            continue
        stem = f.name[: -len(RESULT_SUFFIX)]
        records.append(_read_record(out, Job(str(out / (stem + Path(name).suffix)), None, 0)))
        records[-1].photo = name
    write_flight_files(out, records, cam)
    return [{"photo": r.photo, "status": r.status, "reason": r.reason} for r in records]


def _recorded_camera(out: Path) -> Camera:
    """The camera recorded in the first of ``out``'s results that holds one (a flight run
    without a camera file records its parameters)."""
    for f in sorted(out.glob("*" + RESULT_SUFFIX)):
        try:
            d = json.loads(f.read_text())["inputs"]["options"]["camera"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        return Camera.from_dict(d)
    raise InputError(
        f"{out}: no result there records its camera (a flight run with --camera records "
        "only the file): give --camera"
    )


def print_summary(summary: FlightSummary, stream: TextIO | None = None) -> None:
    """Every photo with its status, then the counts, on ``stream`` (default: the current
    ``sys.stdout``; a default bound when the module was imported printed to whatever
    stdout was then, closed since under a redirection or a test's capture)."""
    stream = sys.stdout if stream is None else stream
    for p in summary.photos:
        status = {
            "done": "done",
            "skipped": "skipped (already done)",
            "failed": f"failed: {p['reason']}",
            "no_approx": "no approximate pose",
        }[p["status"]]
        print(f"{p['photo']}: {status}", file=stream)
    n = len(summary.photos)
    ok = summary.count("done") + summary.count("skipped")
    print(
        f"{ok} of {n} photos georegistered ({summary.count('done')} now, "
        f"{summary.count('skipped')} before), {summary.count('failed')} failed, "
        f"{summary.count('no_approx')} without an approximate pose; results in "
        f"{summary.out_dir}/",
        file=stream,
    )
