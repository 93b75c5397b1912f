"""``georeg flight`` killed with SIGKILL at five seeded random moments, then rerun to the end:
every photo ends with exactly one complete result, nothing finished is lost, and no partial or
temporary file is left (issue 8, "Done when"). In this process (``--workers 1``) and on a local
Dask cluster of 2 worker processes, whose workers die with the killed command."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from georeg._atomic import is_temporary
from georeg.sample_flight import make_sample_flight

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"

GEOREG = Path(sys.executable).with_name("georeg")
N_KILLS = 5
#: Enough photos that the flight is still at work at every kill, even on an idle machine
#: (10 were not once a photo of this flight took about a second: every run ended before
#: its kill).
N_PHOTOS = 24


def _check_consistent(out: Path, names: list[str], final: bool) -> None:
    """What must hold at any moment: every file that exists is complete (parses), every
    result is one of the flight's photos and says ok or failed, and a flight file names only
    photos of the flight."""
    stems = {Path(n).stem: n for n in names}
    for f in out.glob("*.result.json"):
        d = json.loads(f.read_text())  # complete JSON, never half a file
        assert f.name[: -len(".result.json")] in stems
        assert d["status"] in ("ok", "failed")
        if d["status"] == "ok":
            assert d["n_inliers"] >= 10
    for f in out.glob("*.footprint.geojson"):
        assert json.loads(f.read_text())["type"] == "FeatureCollection"
    for f in ("flight_summary.json", "footprints.geojson", "flight_timings.json"):
        if (out / f).exists():
            json.loads((out / f).read_text())
    if (out / "exterior_orientations.csv").exists():
        with open(out / "exterior_orientations.csv") as fh:
            assert {r["photo"] for r in csv.DictReader(fh)} <= set(names)
    if (out / "flight_report.html").exists():
        assert (out / "flight_report.html").read_text().rstrip().endswith("</html>")
    if final:
        assert not [f for f in out.rglob("*") if is_temporary(f)]


def _n_solved(out: Path) -> int:
    n = 0
    for f in out.glob("*.result.json"):
        try:
            n += json.loads(f.read_text())["status"] == "ok"
        except (OSError, ValueError, KeyError):
            pass
    return n


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_five_sigkills_then_rerun_every_photo_has_one_complete_result(tmp_path, workers):
    if workers > 1:
        pytest.importorskip("dask.distributed", reason="georeg[dask] is not installed")
    photos = tmp_path / "photos"
    flight = make_sample_flight(photos, N_PHOTOS, scale=0.5, seed=3, sample_dir=SAMPLE)
    # A photo that fails at once, and one without an approximate pose: they get records too.
    (photos / "broken.jpg").write_bytes(b"not a JPEG\n")
    shutil.copy(photos / "photo_000.approx.json", photos / "broken.approx.json")
    shutil.copy(photos / "photo_001.jpg", photos / "zz_no_approx.jpg")
    names = sorted(p.name for p in photos.glob("*.jpg"))
    out = tmp_path / "out"
    cmd = [
        str(GEOREG),
        "flight",
        str(photos),
        "--ortho",
        str(flight["ortho"]),
        "--dem",
        str(flight["dem"]),
        "--camera",
        str(flight["camera"]),
        "--out",
        str(out),
        "--workers",
        str(workers),
    ]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    rng = np.random.default_rng(8 + workers)
    # The moments are seeded but tied to the run's progress, not to the clock alone (a
    # photo takes 10 s on an idle machine, minutes on a loaded one): two kills come at a
    # random delay after a new photo is solved (while the flight files are rewritten, or in
    # the next solve), three at a random moment from start-up on.
    # A run that ends before its moment (every photo done) is not a kill: the moment is
    # drawn again, a bounded number of times.
    modes = list(rng.permutation(["after_result"] * 2 + ["blind"] * 3))
    killed = 0
    launches = 0
    while modes and launches < 3 * N_KILLS:
        launches += 1
        mode = modes[0]
        start = _n_solved(out)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        if mode == "after_result":
            deadline = time.monotonic() + 600
            while _n_solved(out) == start and proc.poll() is None:
                assert time.monotonic() < deadline, "no photo solved in 600 s"
                time.sleep(0.02)
            time.sleep(float(rng.uniform(0.0, 3.0)))
        else:
            time.sleep(float(rng.uniform(0.5, 12.0)))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed += 1
            modes.pop(0)
        proc.wait(timeout=60)
        _check_consistent(out, names, final=False)
    assert killed == N_KILLS, f"only {killed} of {launches} runs were still at work when killed"
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    assert rerun.returncode == 3, rerun.stderr  # broken.jpg failed, zz_no_approx.jpg has none
    _check_consistent(out, names, final=True)
    # Exactly one result per photo, complete; footprints only for the solved ones; no other
    # file in the folder (no orphan, no temporary).
    solved = [f"photo_{i:03d}" for i in range(N_PHOTOS)]
    results = {f.name for f in out.glob("*.result.json")}
    assert results == {Path(n).stem + ".result.json" for n in names}
    for stem in solved:
        d = json.loads((out / f"{stem}.result.json").read_text())
        assert d["status"] == "ok"
        truth = json.loads((photos / f"{stem}.truth.json").read_text())["pose"]["center"]
        c = d["center"]
        assert np.hypot(c["x"] - truth[0], c["y"] - truth[1]) < 3.0  # about a GSD
    assert json.loads((out / "broken.result.json").read_text())["status"] == "failed"
    assert {f.name for f in out.glob("*.footprint.geojson")} == {
        f"{s}.footprint.geojson" for s in solved
    }
    expected = {
        *(Path(n).stem + ".result.json" for n in names),
        *(f"{s}.footprint.geojson" for s in solved),
        "exterior_orientations.csv",
        "exterior_orientations.prj",
        "orthority_ext_param.csv",
        "orthority_ext_param.prj",
        "orthority_int_param.yaml",
        "footprints.geojson",
        "results.jsonl",
        "gcp_list.txt",
        "flight_summary.json",
        "flight_timings.json",
        "flight_report.html",
        "colmap",
    }
    assert {f.name for f in out.iterdir()} == expected
    assert {f.name for f in (out / "colmap").iterdir()} == {
        "cameras.txt",
        "images.txt",
        "points3D.txt",
    }
    summary = json.loads((out / "flight_summary.json").read_text())
    assert {p["photo"]: p["status"] for p in summary["photos"]} == {
        **{f"{s}.jpg": "done" for s in solved},
        "broken.jpg": "failed",
        "zz_no_approx.jpg": "no_approx",
    }
    with open(out / "exterior_orientations.csv") as fh:
        eo = {r["photo"]: r["status"] for r in csv.DictReader(fh)}
    assert eo == {
        **{f"{s}.jpg": "ok" for s in solved},
        "broken.jpg": "failed",
        "zz_no_approx.jpg": "failed",
    }
    gj = json.loads((out / "footprints.geojson").read_text())
    assert {f["properties"]["photo"] for f in gj["features"]} == {f"{s}.jpg" for s in solved}
    # What the killed runs finished was kept: the last run skipped it.
    runs = {
        p["photo"]: p["run_status"]
        for p in json.loads((out / "flight_timings.json").read_text())["photos"]
    }
    assert "skipped" in runs.values(), runs
