"""The flight batch (georeg.flight, run by pipelines/flight.py) on the bundled sample scene."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from georeg import Camera, InputError
from georeg.synth import load_truth_pose, write_image
from pipelines.flight import find_jobs, flight

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def _point_in_polygon(pt, ring):
    x, y = pt
    inside = False
    for (x1, y1), (x2, y2) in zip(ring, ring[1:], strict=False):
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            inside = not inside
    return inside


def test_flight_from_csv_writes_eo_csv_and_footprints(tmp_path):
    photos = tmp_path / "photos"
    photos.mkdir()
    rows = []
    for name in ("nadir", "oblique45"):
        shutil.copy(SAMPLE / f"{name}.jpg", photos / f"{name}.jpg")
        a = json.loads((SAMPLE / f"{name}.approx.json").read_text())
        rows.append(
            {
                "photo": f"{name}.jpg",
                **{k: a[k] for k in ("x", "y", "z", "heading", "pitch", "roll", "sigma_xy_m")},
            }
        )
    # A photo of nothing: it must fail with a reason without stopping the flight.
    write_image(
        photos / "noise.png",
        np.random.default_rng(0).integers(0, 255, (1000, 1500), dtype=np.uint8),
    )
    rows.append({**rows[0], "photo": "noise.png"})
    flight_csv = tmp_path / "flight.csv"
    with open(flight_csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    crs = json.loads((SAMPLE / "nadir.approx.json").read_text())["crs"]
    out = tmp_path / "out"
    summary = flight(
        photos,
        SAMPLE / "ortho.tif",
        SAMPLE / "dem.tif",
        Camera.from_json(SAMPLE / "camera.json"),
        out,
        approx=flight_csv,
        approx_crs=crs,
    )
    by = {r["photo"]: r for r in summary.photos}
    assert by["noise.png"]["status"] == "failed" and by["noise.png"]["reason"]
    assert summary.exit_status == 3
    with open(out / "exterior_orientations.csv") as fh:
        table = {r["photo"]: r for r in csv.DictReader(fh)}
    assert set(table) == {"nadir.jpg", "oblique45.jpg", "noise.png"}
    assert table["noise.png"]["status"] == "failed" and table["noise.png"]["reason"]
    for name in ("nadir", "oblique45"):
        truth = load_truth_pose(SAMPLE / f"{name}.truth.json")
        r = table[f"{name}.jpg"]
        xyz = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        assert r["status"] == "ok"
        assert np.linalg.norm(xyz[:2] - truth.center[:2]) < 1.0  # GSD is 0.8-1.2 m here
        o, p, k = truth.omega_phi_kappa()
        assert abs(float(r["omega"]) - o) < 0.05 and abs(float(r["kappa"]) - k) < 0.05
        assert (out / f"{name}.result.json").is_file()
    gj = json.loads((out / "footprints.geojson").read_text())
    feats = gj["features"]
    assert {f["properties"]["photo"] for f in feats} == {"nadir.jpg", "oblique45.jpg"}
    cams = {f["properties"]["photo"]: f for f in feats if f["properties"]["kind"] == "camera"}
    prints = {f["properties"]["photo"]: f for f in feats if f["properties"]["kind"] == "footprint"}
    ring = prints["nadir.jpg"]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1]
    lon, lat = cams["nadir.jpg"]["geometry"]["coordinates"]
    assert 18 < lon < 24 and -35 < lat < -33  # RFC 7946: longitude, latitude
    # A near-nadir camera stands above its own footprint.
    assert _point_in_polygon((lon, lat), ring)
    _check_json_lines(out, ["nadir.jpg", "oblique45.jpg", "noise.png"])


def _check_json_lines(out, names):
    """results.jsonl: one line per photo, each that photo's RESULT.json (read by jq, a JSON
    Lines consumer, when it is installed; line by line by Python's json in any case)."""
    lines = (out / "results.jsonl").read_text(encoding="utf-8").split("\n")
    assert lines[-1] == "" and all(lines[:-1])  # one object per line, newline-terminated
    recs = [json.loads(line) for line in lines[:-1]]
    assert [Path(r["inputs"]["files"]["photo"]["path"]).name for r in recs] == names
    for r, name in zip(recs, names, strict=True):
        assert r == json.loads((out / f"{Path(name).stem}.result.json").read_text())
    jq = shutil.which("jq")
    if jq is None:
        return
    import subprocess

    p = subprocess.run(
        [jq, "-r", "[(.inputs.files.photo.path | split(\"/\") | last), .status] | @tsv",
         str(out / "results.jsonl")],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert [tuple(t.split("\t")) for t in p.stdout.splitlines()] == [
        (name, r["status"]) for name, r in zip(names, recs, strict=True)
    ]


def test_flight_needs_approx_crs_with_a_csv(tmp_path):
    (tmp_path / "f.csv").write_text("photo,x,y,z,heading,pitch,roll\n")
    with pytest.raises(InputError, match="--approx-crs"):
        find_jobs(tmp_path, tmp_path / "f.csv", None, 0)


def test_one_photo_is_a_flight_of_one(tmp_path):
    """``georeg flight photo.jpg`` was read as a manifest CSV: 'not a UTF-8 text file'."""
    shutil.copy(SAMPLE / "nadir.jpg", tmp_path / "nadir.jpg")
    shutil.copy(SAMPLE / "nadir.approx.json", tmp_path / "nadir.approx.json")
    shutil.copy(SAMPLE / "oblique30.jpg", tmp_path / "oblique30.jpg")
    jobs = find_jobs(tmp_path / "nadir.jpg", None, None, 0)
    assert [(Path(j.photo).name, j.approx) for j in jobs] == [
        ("nadir.jpg", {"file": str(tmp_path / "nadir.approx.json")})
    ]


def test_a_list_of_photos_is_flown_in_its_order(tmp_path):
    """A pipeline's own selection of photos (a list) was a TypeError ('expected str, bytes
    or os.PathLike object, not list')."""
    for name in ("nadir", "oblique30", "oblique45"):
        shutil.copy(SAMPLE / f"{name}.jpg", tmp_path / f"{name}.jpg")
        shutil.copy(SAMPLE / f"{name}.approx.json", tmp_path / f"{name}.approx.json")
    jobs = find_jobs([tmp_path / "oblique45.jpg", str(tmp_path / "nadir.jpg")], None, None, 7)
    assert [(Path(j.photo).name, j.seed) for j in jobs] == [("oblique45.jpg", 7), ("nadir.jpg", 8)]
    assert jobs[1].approx == {"file": str(tmp_path / "nadir.approx.json")}
    for photos, message in [
        ([tmp_path / "none.jpg"], "none.jpg: no such photo"),
        ([tmp_path / "nadir.approx.json"], "nadir.approx.json: not a photo name"),
        ([], "the list is empty"),
        ([tmp_path / "nadir.jpg", 3], "photos: 3 is not a path"),
        ({"a": 1}, "photos must be a folder, .* got a dict"),
    ]:
        with pytest.raises(InputError, match=message):
            find_jobs(photos, None, None, 0)


def test_a_table_row_naming_a_photo_in_another_letter_case_says_so(tmp_path):
    """A table written where file names ignore case: the error named the row only."""
    for name in ("DJI_0001.JPG", "DJI_0002.JPG"):
        (tmp_path / name).write_bytes(b"")
    head, pose = "photo,x,y,z,heading,pitch,roll\n", ",331500,6228500,2000,0,0,0\n"
    (tmp_path / "f.csv").write_text(head + "DJI_0001.JPG" + pose + "dji_0002.jpg" + pose)
    with pytest.raises(InputError) as e:
        find_jobs(tmp_path, tmp_path / "f.csv", "EPSG:32734", 0)
    assert str(e.value) == (
        f"{tmp_path / 'f.csv'}, line 3: photo 'dji_0002.jpg' not found (photo 'DJI_0002.JPG' "
        "differs only in letter case; names are matched as they are written: correct the "
        "table or rename the photo)"
    )
    (tmp_path / "f.csv").write_text(head + "DJI_0001.jpg" + pose + "GONE.JPG" + pose)
    # No case hint for a photo that is not there; the count of the rows that are instead.
    gone = r", line 3: photo 'GONE.JPG' not found \(1 of the table's 2 photos are among the 2 "
    with pytest.raises(InputError, match=gone):
        find_jobs(tmp_path, tmp_path / "f.csv", "EPSG:32734", 0)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"workers": 0}, "workers must be an integer >= 1 (1 runs in this process), got 0"),
        ({"workers": -2}, "workers must be an integer >= 1 (1 runs in this process), got -2"),
        ({"workers": 2.0}, "workers must be an integer >= 1 (1 runs in this process), got 2.0"),
        ({"seed": "x"}, "seed must be an integer >= 0, got 'x' (a str)"),
        ({"seed": -1}, "seed must be an integer >= 0, got -1"),
        ({"rewrite_every_s": float("nan")}, "rewrite_every_s must be a finite number >= 0"),
        ({"ortho_resolution": 0}, "ortho_resolution must be a finite number > 0 or None, got 0"),
    ],
)
def test_flight_refuses_bad_options_before_any_photo(tmp_path, kw, message):
    import re

    from georeg.flight import FlightOptions

    out = tmp_path / "out"
    with pytest.raises(InputError, match=re.escape(message)):
        flight(SAMPLE, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json", out, **kw)
    assert not out.exists()
    with pytest.raises(InputError, match=re.escape(message)):
        FlightOptions(**kw)


def test_cli_workers_limit_is_the_options_limit():
    from georeg._checks import MIN_WORKERS
    from georeg.cli.flight import flight_command

    (opt,) = [p for p in flight_command.params if p.name == "workers"]
    assert opt.type.min == MIN_WORKERS


def test_progress_on_a_terminal_is_a_tqdm_bar_with_the_counts(tmp_path):
    """On a terminal (a pseudo-terminal here) stderr gets a tqdm bar of the photos to run with
    done / failed / skipped / remaining and photos per minute, then the count line."""
    import os
    import pty
    import re
    import subprocess
    import sys

    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "broken.jpg").write_bytes(b"not a JPEG\n")
    shutil.copy(SAMPLE / "nadir.approx.json", photos / "broken.approx.json")
    shutil.copy(SAMPLE / "nadir.jpg", photos / "no_pose.jpg")  # no APPROX.json, no GPS tags
    georeg = Path(sys.executable).with_name("georeg")
    master, slave = pty.openpty()
    import fcntl
    import struct
    import termios

    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 160, 0, 0))  # 160 columns
    proc = subprocess.Popen(
        [str(georeg), "flight", str(photos), "--ortho", str(SAMPLE / "ortho.tif"),
         "--dem", str(SAMPLE / "dem.tif"), "--camera", str(SAMPLE / "camera.json"),
         "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    stdout = proc.stdout.read().decode() if proc.stdout else ""
    assert proc.wait(timeout=300) == 3, stdout
    tty = b"".join(chunks).decode(errors="replace")
    # tqdm's bar: percentage, bar, n/total, and georeg's counts as its postfix.
    assert re.search(r"flight: +0%\|[^|]*\| 0/2 \[", tty), tty
    # The counts as stdout's summary gives them: no_pose.jpg is not a failure but a photo
    # without an approximate pose.
    counts = "0 done, 1 failed, 1 without an approximate pose, 0 skipped, 0 remaining"
    assert re.search(rf"flight: 100%\|[^|]*\| 2/2 \[.*{counts}", tty), tty
    assert f"flight: {counts}; 0.0 photos/min" not in tty
    assert re.search(rf"flight: {counts}; [0-9.]+ photos/min", tty), tty
    assert "broken.jpg: failed" in stdout and "no_pose.jpg: no approximate pose" in stdout
    assert "1 failed, 1 without an approximate pose;" in stdout


def test_progress_counts_photos_without_an_approximate_pose_as_the_summary_does():
    """The stderr count line and stdout's summary agree: a photo without an approximate pose
    is not a failure."""
    import io

    from georeg.flight import NO_APPROX, _Progress

    log = io.StringIO()
    p = _Progress(3, log, verbose=False, interval_s=0.0)
    p.update({"photo": "a.jpg", "status": "done"})
    p.update({"photo": "b.jpg", "status": "failed", "reason": NO_APPROX})
    p.update({"photo": "c.jpg", "status": "failed", "reason": "not a readable image"})
    p.update(final=True)
    last = log.getvalue().splitlines()[-1]
    assert last.startswith(
        "flight: 1 done, 1 failed, 1 without an approximate pose, 0 skipped, 0 remaining; "
    ), last


def test_photos_as_a_glob_pattern_and_as_a_manifest_csv(tmp_path):
    """PHOTOS as a quoted glob pattern (only the matching photos, each with its APPROX.json)
    and as a manifest CSV (only the photos it lists, in its row order, with its poses)."""
    for name in ("nadir", "oblique30", "oblique45"):
        shutil.copy(SAMPLE / f"{name}.jpg", tmp_path / f"{name}.jpg")
        shutil.copy(SAMPLE / f"{name}.approx.json", tmp_path / f"{name}.approx.json")
    jobs = find_jobs(str(tmp_path / "obl*.jpg"))
    assert [j.name for j in jobs] == ["oblique30.jpg", "oblique45.jpg"]
    assert [j.approx for j in jobs] == [
        {"file": str(tmp_path / f"{n}.approx.json")} for n in ("oblique30", "oblique45")
    ]
    a = {n: json.loads((SAMPLE / f"{n}.approx.json").read_text()) for n in ("nadir", "oblique45")}
    manifest = tmp_path / "manifest.csv"
    with open(manifest, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["photo", "x", "y", "z", "heading", "pitch", "roll", "crs"])
        for n in ("oblique45", "nadir"):
            w.writerow([f"{n}.jpg", *(a[n][k] for k in ("x", "y", "z", "heading", "pitch",
                                                          "roll")), a[n]["crs"]])  # fmt: skip
    jobs = find_jobs(manifest, seed=4)
    assert [(j.name, j.seed, j.approx_source) for j in jobs] == [
        ("oblique45.jpg", 4, str(manifest)),
        ("nadir.jpg", 5, str(manifest)),
    ]
    for j, n in zip(jobs, ("oblique45", "nadir"), strict=True):
        assert j.approx is not None
        assert [j.approx[k] for k in ("x", "y", "z", "heading", "pitch", "roll")] == [
            pytest.approx(float(a[n][k])) for k in ("x", "y", "z", "heading", "pitch", "roll")
        ]
    with pytest.raises(InputError, match="drop --approx"):
        find_jobs(manifest, approx_csv=manifest)


def test_an_exception_in_one_photo_is_its_record_and_the_batch_goes_on(tmp_path):
    """A photo whose solve raises (an approximate height of 1e308 m: today OpenCV's own
    assertion, not a georeg error) becomes a failure record with the exception's type and
    message on one line; the photo after it still runs."""
    photos = tmp_path / "photos"
    photos.mkdir()
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    shutil.copy(SAMPLE / "nadir.jpg", photos / "a_far.jpg")
    (photos / "a_far.approx.json").write_text(json.dumps({**a, "z": 1e308}))
    (photos / "b_broken.jpg").write_bytes(b"not a JPEG\n")
    shutil.copy(SAMPLE / "nadir.approx.json", photos / "b_broken.approx.json")
    out = tmp_path / "out"
    s = flight(photos, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json", out)
    assert [p["photo"] for p in s.photos] == ["a_far.jpg", "b_broken.jpg"]
    assert [p["status"] for p in s.photos] == ["failed", "failed"]
    assert s.exit_status == 3
    for p in s.photos:
        d = json.loads((out / f"{Path(p['photo']).stem}.result.json").read_text())
        assert d["status"] == "failed" and d["error"] == p["reason"]
        assert p["reason"] and "\n" not in p["reason"]
    with open(out / "exterior_orientations.csv") as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["failed", "failed"]


def test_eo_rows_copy_result_json_s_angles_to_the_last_digit():
    """The flight's EO and Orthority rows are built from RESULT.json records: their omega,
    phi, kappa are the file's (recomputed from its rounded heading, pitch and roll, one in
    about three differed in the last digit), and so are heading, pitch and roll."""
    from pyproj import CRS

    from georeg.flight import _result_view
    from georeg.formats import _digits, _pose_fields, eo_record
    from georeg.geo.crs import crs_to_dict

    crs = CRS.from_epsg(32734)
    cov = np.diag([0.25, 0.25, 0.09, 1e-8, 1e-8, 1e-8])  # 1e-4 deg: angles to 5 decimals
    std = dict(zip(("x", "y", "z", "heading", "pitch", "roll"), np.sqrt(np.diag(cov)), strict=True))
    rng = np.random.default_rng(0)
    for _ in range(60):
        hpr = (rng.uniform(0, 360), rng.uniform(-5, 5), rng.uniform(-5, 5))
        d = {
            "crs": crs_to_dict(crs),
            **_pose_fields([331500.0, 6228500.0, 2000.0], hpr, cov, std, _digits(cov, crs)),
            "true_heading_deg": hpr[0],
            "rmse_px": 0.1,
            "n_inliers": 50,
        }
        row = eo_record("p.jpg", _result_view(d), crs=crs)
        for col in ("omega", "phi", "kappa", "heading", "pitch", "roll"):
            assert row[col] == d[f"{col}_deg"], (col, row[col], d[f"{col}_deg"])


def test_a_photo_name_with_a_space_is_left_out_of_colmap_and_odm_only(tmp_path):
    """'my photo.jpg' ended the flight after solving it ("COLMAP image names cannot contain
    spaces"): no summary, report, results.jsonl nor gcp_list.txt for any photo."""
    photos = tmp_path / "photos"
    photos.mkdir()
    for src, dst in (("nadir", "my photo"), ("oblique30", "oblique30")):
        shutil.copy(SAMPLE / f"{src}.jpg", photos / f"{dst}.jpg")
        shutil.copy(SAMPLE / f"{src}.approx.json", photos / f"{dst}.approx.json")
    out = tmp_path / "out"
    with pytest.warns(UserWarning, match=r"^'my photo.jpg': left out of the COLMAP model and"):
        s = flight(photos, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json", out)
    assert [p["status"] for p in s.photos] == ["done", "done"]
    for name in ("flight_summary.json", "flight_report.html", "results.jsonl"):
        assert (out / name).is_file(), name
    rows = (out / "gcp_list.txt").read_text().splitlines()[1:]
    assert rows and {r.split("\t")[5] for r in rows} == {"oblique30.jpg"}
    assert "my photo" not in (out / "colmap" / "images.txt").read_text()
    with open(out / "exterior_orientations.csv", newline="") as f:
        assert [r["photo"] for r in csv.DictReader(f)] == ["my photo.jpg", "oblique30.jpg"]


def test_two_photos_of_one_name_in_two_folders_are_named_as_such(tmp_path):
    """A glob over folders: the error said 'same name ... but for the extension'."""
    for sub, name in (
        ("a", "IMG_1.JPG"),
        ("b", "IMG_1.JPG"),
        ("a", "IMG_2.jpg"),
        ("a", "IMG_2.JPG"),
    ):
        (tmp_path / sub).mkdir(exist_ok=True)
        (tmp_path / sub / name).write_bytes(b"")
    with pytest.raises(InputError) as e:
        find_jobs(str(tmp_path / "*" / "IMG_1.JPG"), None, None, 0)
    assert str(e.value) == (
        f"{tmp_path / 'b' / 'IMG_1.JPG'}: same name as {tmp_path / 'a' / 'IMG_1.JPG'}; their "
        "results would share one file: put them in separate flights"
    )
    with pytest.raises(InputError, match=r"IMG_2.JPG but for the extension; their results"):
        find_jobs(tmp_path / "a", None, None, 0)


def test_print_summary_writes_to_the_stdout_of_the_call(tmp_path):
    """Its default stream was the sys.stdout of the module's import: a later redirection
    (a test's capture since closed) was an internal error, 'I/O operation on closed file'."""
    import contextlib
    import io

    from georeg.flight import FlightSummary, print_summary

    s = FlightSummary(
        photos=[{"photo": "a.jpg", "status": "done", "reason": ""}], out_dir=tmp_path, seconds=1.0
    )
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        print_summary(s)
    assert buf.getvalue().startswith("a.jpg: done\n1 of 1 photos georegistered")


def test_a_rerun_with_another_camera_or_prior_solves_again(tmp_path):
    """A rerun after fixing the camera file skipped the photos done, keeping their poses
    from the wrong camera (and likewise for a changed APPROX.json)."""
    photos = tmp_path / "photos"
    photos.mkdir()
    shutil.copy(SAMPLE / "nadir.jpg", photos / "nadir.jpg")
    shutil.copy(SAMPLE / "nadir.approx.json", photos / "nadir.approx.json")
    cam = tmp_path / "camera.json"
    d = json.loads((SAMPLE / "camera.json").read_text())
    cam.write_text(json.dumps({**d, "focal_px": d["focal_px"] * 1.02}))
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    out = tmp_path / "out"
    first = flight(photos, *refs, cam, out)
    assert first.count("done") == 1
    assert flight(photos, *refs, cam, out).count("skipped") == 1  # nothing changed
    cam.write_text(json.dumps(d))  # the fix
    with pytest.warns(
        UserWarning,
        match="'nadir.jpg': solved by an earlier run with another camera file; solved again",
    ):
        again = flight(photos, *refs, cam, out)
    assert again.count("done") == 1 and again.count("skipped") == 0
    result = json.loads((out / "nadir.result.json").read_text())
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    assert abs(result["center"]["z"] - truth.center[2]) < 5.0
    a = json.loads((photos / "nadir.approx.json").read_text())
    (photos / "nadir.approx.json").write_text(json.dumps({**a, "sigma_xy_m": 50.0}))
    with pytest.warns(UserWarning, match="another approximate pose file; solved again"):
        assert flight(photos, *refs, cam, out).count("done") == 1


def test_a_solve_option_given_to_flight_is_named(tmp_path):
    """flight(..., n_landmarks=80) was Python's bare 'unexpected keyword argument'."""
    with pytest.raises(TypeError, match="'n_landmarks' \\(a georegister option: a flight"):
        flight(SAMPLE, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json",
               tmp_path, n_landmarks=80)  # fmt: skip
    with pytest.raises(TypeError, match="'worker' \\(did you mean 'workers'\\?\\)"):
        flight(SAMPLE, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json",
               tmp_path, worker=2)  # fmt: skip
