"""``georeg flight`` on real ``dask.distributed`` clusters: a local cluster of processes
started by the command, and an existing scheduler (threads, for speed) given by address; the
rerun, the summary, the exit status and the COLMAP / ODM exports of a real solve."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from georeg import Camera, flight
from georeg._atomic import is_temporary
from georeg.flight import collect
from georeg.rotation import rotation_from_hpr

pytest.importorskip("dask.distributed", reason="georeg[dask] is not installed")

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
GEOREG = Path(sys.executable).with_name("georeg")
REF = ["--ortho", str(SAMPLE / "ortho.tif"), "--dem", str(SAMPLE / "dem.tif")]


def _photos(folder: Path, solve: bool = True) -> Path:
    """A flight folder: (nadir.jpg with its APPROX.json), broken.jpg (not an image) with an
    APPROX.json, and oblique30.jpg without one."""
    folder.mkdir()
    if solve:
        shutil.copy(SAMPLE / "nadir.jpg", folder / "nadir.jpg")
        shutil.copy(SAMPLE / "nadir.approx.json", folder / "nadir.approx.json")
    (folder / "broken.jpg").write_bytes(b"this is not a JPEG\n")
    shutil.copy(SAMPLE / "nadir.approx.json", folder / "broken.approx.json")
    shutil.copy(SAMPLE / "oblique30.jpg", folder / "oblique30.jpg")
    return folder


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The command line, run once on a local cluster of 2 worker processes."""
    base = tmp_path_factory.mktemp("flight")
    photos = _photos(base / "photos")
    out = base / "out"
    cmd = [str(GEOREG), "flight", str(photos), *REF, "--camera", str(SAMPLE / "camera.json")]
    proc = subprocess.run(
        [*cmd, "--out", str(out), "--workers", "2"], capture_output=True, text=True, timeout=600
    )
    return photos, out, proc


def test_cli_on_local_cluster_reports_every_photo_and_exits_3(flown):
    photos, out, proc = flown
    assert proc.returncode == 3, proc.stderr
    lines = proc.stdout.splitlines()
    assert "nadir.jpg: done" in lines
    assert "oblique30.jpg: no approximate pose" in lines
    broken = [s for s in lines if s.startswith("broken.jpg: failed: ")]
    assert len(broken) == 1 and len(broken[0]) > len("broken.jpg: failed: ")
    assert lines[-1].startswith("1 of 3 photos georegistered")
    # Progress is a count line, not a line per photo.
    assert "1 done, 1 failed, 1 without an approximate pose, 0 skipped, 0 remaining" in proc.stderr
    assert "nadir.jpg" not in proc.stderr
    summary = json.loads((out / "flight_summary.json").read_text())
    st = {p["photo"]: p for p in summary["photos"]}
    assert {k: v["status"] for k, v in st.items()} == {
        "broken.jpg": "failed",
        "nadir.jpg": "done",
        "oblique30.jpg": "no_approx",
    }
    assert st["nadir.jpg"]["n_inliers"] >= 10
    # Times are in flight_timings.json (the summary holds none: it is the same every run).
    timings = json.loads((out / "flight_timings.json").read_text())
    assert {p["photo"]: p["run_status"] for p in timings["photos"]} == {
        "broken.jpg": "failed",
        "nadir.jpg": "done",
        "oblique30.jpg": "no_approx",
    }
    assert next(p for p in timings["photos"] if p["photo"] == "nadir.jpg")["seconds"] > 0
    # One result file per photo (an error record for the failures), no temporary file.
    for stem in ("nadir", "broken", "oblique30"):
        d = json.loads((out / f"{stem}.result.json").read_text())
        assert d["status"] == ("ok" if stem == "nadir" else "failed")
        if stem != "nadir":
            assert d["error"]
    assert not [f for f in out.rglob("*") if is_temporary(f)]
    with open(out / "exterior_orientations.csv") as fh:
        eo = {r["photo"]: r for r in csv.DictReader(fh)}
    assert set(eo) == {"nadir.jpg", "broken.jpg", "oblique30.jpg"}
    assert eo["oblique30.jpg"]["reason"] == "no approximate pose"
    assert (out / "exterior_orientations.prj").is_file()
    gj = json.loads((out / "footprints.geojson").read_text())
    assert {f["properties"]["photo"] for f in gj["features"]} == {"nadir.jpg"}


def test_rerun_in_process_skips_done_and_retries_failed(flown, tmp_path):
    photos, out0, _ = flown
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    (out / "exterior_orientations.csv").unlink()  # rebuilt from the result files
    before = (out / "nadir.result.json").read_bytes()
    s = flight(
        photos,
        SAMPLE / "ortho.tif",
        SAMPLE / "dem.tif",
        SAMPLE / "camera.json",
        out,
        workers=1,
    )
    st = {p["photo"]: p["status"] for p in s.photos}
    assert st == {"broken.jpg": "failed", "nadir.jpg": "skipped", "oblique30.jpg": "no_approx"}
    assert s.exit_status == 3
    assert (out / "nadir.result.json").read_bytes() == before  # not solved again
    with open(out / "exterior_orientations.csv") as fh:
        eo = {r["photo"]: r for r in csv.DictReader(fh)}
    assert eo["nadir.jpg"]["status"] == "ok" and float(eo["nadir.jpg"]["n_inliers"]) >= 10
    # --collect rebuilds the flight files from the result files alone.
    for f in ("exterior_orientations.csv", "footprints.geojson", "colmap/images.txt"):
        (out / f).unlink()
    rows = collect(out, SAMPLE / "camera.json")
    assert {r["photo"]: r["status"] for r in rows} == {
        "broken.jpg": "failed",
        "nadir.jpg": "done",
        "oblique30.jpg": "failed",
    }
    with open(out / "exterior_orientations.csv") as fh:
        assert {r["photo"] for r in csv.DictReader(fh)} == {
            "broken.jpg",
            "nadir.jpg",
            "oblique30.jpg",
        }
    assert (out / "colmap" / "images.txt").is_file()
    assert json.loads((out / "footprints.geojson").read_text())["features"]


def test_existing_scheduler_by_address(tmp_path):
    from dask.distributed import LocalCluster

    photos = _photos(tmp_path / "photos", solve=False)
    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        s = flight(
            photos,
            SAMPLE / "ortho.tif",
            SAMPLE / "dem.tif",
            Camera.from_json(SAMPLE / "camera.json"),
            tmp_path / "out",
            scheduler=cluster.scheduler_address,
        )
    st = {p["photo"]: p for p in s.photos}
    assert st["broken.jpg"]["status"] == "failed" and st["broken.jpg"]["reason"]
    assert st["oblique30.jpg"]["status"] == "no_approx"
    assert s.exit_status == 3
    d = json.loads((tmp_path / "out" / "broken.result.json").read_text())
    assert d["status"] == "failed" and d["error"] == st["broken.jpg"]["reason"]


def test_bad_input_exits_2(tmp_path, capsys):
    from georeg.cli import main

    (tmp_path / "empty").mkdir()
    rc = main(
        [
            "flight",
            str(tmp_path / "empty"),
            *REF,
            "--camera",
            str(SAMPLE / "camera.json"),
            "--out",
            str(tmp_path / "out"),
        ]  # fmt: skip
    )
    assert rc == 2
    assert "no photo found" in capsys.readouterr().err
    # python -m pipelines.flight is the same command.
    from pipelines.flight import main as pipeline_main

    assert (
        pipeline_main([str(tmp_path / "empty"), *REF, "--camera", "nope.json", "--out", "o"]) == 2
    )
    assert "nope.json" in capsys.readouterr().err


def test_flight_colmap_and_gcp_list_of_a_real_solve(flown):
    import pycolmap
    from test_exports import parse_odm_gcp_list

    _, out, _ = flown
    d = json.loads((out / "nadir.result.json").read_text())
    camera = Camera.from_json(SAMPLE / "camera.json")
    rec = pycolmap.Reconstruction(str(out / "colmap"))
    (im,) = rec.images.values()
    assert im.name == "nadir.jpg"
    cam = rec.cameras[im.camera_id]
    inl = [m for m in d["landmarks"] if m.get("inlier")]
    X = np.array([[m["x"], m["y"], m["z"]] for m in inl])
    uv = np.array([[m["u_px"], m["v_px"]] for m in inl])
    from georeg import Pose

    c = d["center"]
    pose = Pose(
        rotation_from_hpr(d["heading_deg"], d["pitch_deg"], d["roll_deg"]),
        [c["x"], c["y"], c["z"]],
    )
    uv_colmap = cam.img_from_cam(np.array([im.cam_from_world() * x for x in X])) - 0.5
    assert np.abs(uv_colmap - pose.project(X, camera)).max() < 1e-3
    # The solved pose reprojects its own inliers to within a few pixels.
    assert np.median(np.linalg.norm(uv_colmap - uv, axis=1)) < 2.0
    header, rows = parse_odm_gcp_list(out / "gcp_list.txt")
    from pyproj import CRS

    assert CRS.from_user_input(header).equals(CRS.from_user_input(d["crs"]["wkt"]))
    assert len(rows) == len(inl) and {r["image"] for r in rows} == {"nadir.jpg"}


def test_sigkill_mid_flight_then_rerun_completes(tmp_path):
    """kill -9 while a photo is being solved, then rerun: every photo ends with exactly one
    complete result file and no temporary file is left."""
    import os
    import signal
    import time

    photos = _photos(tmp_path / "photos")
    out = tmp_path / "out"
    cmd = [str(GEOREG), "flight", str(photos), *REF, "--camera", str(SAMPLE / "camera.json"),
           "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # broken.jpg comes first (file-name order) and fails at once; nadir.jpg then takes seconds.
    deadline = time.monotonic() + 300
    while not (out / "broken.result.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(float(np.random.default_rng(0).uniform(0.0, 2.0)))
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert json.loads((out / "broken.result.json").read_text())["status"] == "failed"
    rerun = subprocess.run([*cmd], capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 3, rerun.stderr
    assert "nadir.jpg: done" in rerun.stdout.splitlines()
    assert not [f for f in out.rglob("*") if is_temporary(f)]
    results = sorted(f.name for f in out.glob("*.result.json"))
    assert results == ["broken.result.json", "nadir.result.json", "oblique30.result.json"]
    for f in results:
        json.loads((out / f).read_text())  # complete JSON


def test_a_worker_killed_mid_photo_is_an_error_record_and_the_batch_goes_on(tmp_path):
    """A worker process SIGKILLed while it solves a photo (a real LocalCluster of 2 worker
    processes; the scheduler told to give up on a task at its first lost worker): that photo
    gets a failure record 'worker lost: KilledWorker ...', the flight runs to its end and
    writes every photo's record and the flight files."""
    import os
    import signal
    import threading
    import time

    import dask
    from dask.distributed import Client, LocalCluster

    from georeg.sample_flight import make_sample_flight

    f = make_sample_flight(tmp_path / "photos", 3, scale=0.5, seed=17, sample_dir=SAMPLE)
    out = tmp_path / "out"
    got: dict = {}
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                     dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):  # fmt: skip

        def run() -> None:
            try:
                got["summary"] = flight(tmp_path / "photos", f["ortho"], f["dem"], f["camera"],
                                        out, scheduler=cluster.scheduler_address)  # fmt: skip
            except BaseException as e:  # seen by the assertions below
                got["error"] = e

        t = threading.Thread(target=run)
        t.start()
        victim = None
        deadline = time.monotonic() + 600
        while victim is None and time.monotonic() < deadline and t.is_alive():
            for addr, keys in client.processing().items():
                if any("photo_000" in str(k) for k in keys):
                    victim = addr
            time.sleep(0.05)
        assert victim is not None, "photo_000 never started"
        time.sleep(1.0)  # inside the solve
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        t.join(timeout=900)
        assert not t.is_alive()
    assert "error" not in got, got.get("error")
    s = got["summary"]
    st = {p["photo"]: p for p in s.photos}
    assert set(st) == {"photo_000.jpg", "photo_001.jpg", "photo_002.jpg"}
    assert st["photo_000.jpg"]["status"] == "failed"
    assert st["photo_000.jpg"]["reason"].startswith("worker lost: KilledWorker")
    assert s.exit_status == 3
    rec = json.loads((out / "photo_000.result.json").read_text())
    assert rec["status"] == "failed" and rec["error"] == st["photo_000.jpg"]["reason"]
    # The photos not on the killed worker were solved; every photo has its record.
    assert any(p["status"] == "done" for p in s.photos)
    for p in s.photos:
        d = json.loads((out / f"{Path(p['photo']).stem}.result.json").read_text())
        assert d["status"] == ("ok" if p["status"] == "done" else "failed")
    with open(out / "exterior_orientations.csv") as fh:
        assert {r["photo"] for r in csv.DictReader(fh)} == set(st)
    assert not [x for x in out.rglob("*") if is_temporary(x)]
