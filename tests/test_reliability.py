"""Reliability under hostile inputs and signals: every expected failure is one line on stderr
with exit status 2 naming the cause; readers stay linear in their input; an interrupted write
leaves the previous result as it was and no temporary file.

The cases are the ones found by trying hostile inputs on every command:

1. a raster (ortho or DEM) whose CRS is an engineering ``LOCAL_CS``, which no transformation
   can place on the Earth (``solve``, ``synth``, ``ortho``);
2. a 100,000-row correspondence CSV (the duplicate-id check was quadratic);
3. SIGINT, SIGTERM and SIGHUP while a result is being written (real subprocesses: a minimal
   writer, and ``georeg ortho`` writing an orthophoto block by block);
4. a camera with its principal point outside the image, or k1 = 10 (``resect``, ``solve``);
5. a 12000 x 9000 photo that does not fit the camera, found from the header before decoding
   (``solve``, ``ortho``);
6. a flight folder as a user's disk holds it: macOS ``._*.jpg`` files, other hidden files,
   non-photo files, the reference rasters among the photos, a photo that is not an image.

Memory on large references (ortho, DEM, output) is ``tests/test_memory.py``.

The fuzz suite of the readers is ``tests/test_fuzz.py``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS as RioCRS

from georeg._atomic import TEMP_MARK, is_temporary
from georeg.camera import (
    Camera,
    DistortionWarning,
    FieldOfViewWarning,
    PrincipalPointWarning,
)
from georeg.camera_formats import read_camera
from georeg.cli import main
from georeg.errors import InputError
from georeg.formats import read_correspondences
from georeg.geo.crs import require_earth_crs
from georeg.photo import check_photo_size, photo_size, read_colour_photo
from georeg.problems import aerial_problem

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
PHOTO = "oblique45"
LOCAL_CS = 'LOCAL_CS["arbitrary",UNIT["metre",1],AXIS["X",EAST],AXIS["Y",NORTH]]'
ODM_RECONSTRUCTION = (
    ROOT.parent / "shared" / "data" / "orthority_aerial_frames_eo" / "odm" / "opensfm"
) / "reconstruction.json"


def _run(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _one_line_error(code: int, err: str, *words: str) -> str:
    """Exit 2 and a single ``georeg: error:`` line containing every word."""
    assert code == 2, (code, err)
    lines = [x for x in err.strip().splitlines() if x.startswith("georeg: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# ---------------------------------------------------------------------------------------------
# 1. LOCAL_CS rasters


@pytest.fixture(scope="module")
def local_rasters(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The sample ortho and DEM, pixel for pixel, tagged with an engineering LOCAL_CS."""
    d = tmp_path_factory.mktemp("local_cs")
    out = {}
    for name in ("ortho", "dem"):
        with rasterio.open(SAMPLE / f"{name}.tif") as ds:
            prof = dict(ds.profile)
            data = ds.read()
        prof["crs"] = RioCRS.from_wkt(LOCAL_CS)
        p = d / f"{name}_local.tif"
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(data)
        out[name] = p
    return out


def _solve(ortho: Path, dem: Path, camera: Path = SAMPLE / "camera.json") -> list[Any]:
    return [
        "solve",
        SAMPLE / f"{PHOTO}.jpg",
        "--ortho",
        ortho,
        "--dem",
        dem,
        "--camera",
        camera,
        "--approx",
        SAMPLE / f"{PHOTO}.approx.json",
        "--landmark-count",
        "40",
        "--quiet",
    ]


@pytest.mark.parametrize(
    ("command", "which"),
    [("solve", "ortho"), ("solve", "dem"), ("synth", "ortho"), ("synth", "dem"), ("ortho", "dem")],
    ids=["solve-ortho", "solve-dem", "synth-ortho", "synth-dem", "ortho-dem"],  # ortho: no ortho
)
def test_local_cs_raster_is_named_exit_2(
    command: str,
    which: str,
    local_rasters: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    ortho = local_rasters["ortho"] if which == "ortho" else SAMPLE / "ortho.tif"
    dem = local_rasters["dem"] if which == "dem" else SAMPLE / "dem.tif"
    out = tmp_path / {"solve": "R.json", "synth": "p.png", "ortho": "o.tif"}[command]
    out.write_text("earlier result")
    if command == "solve":
        args = [*_solve(ortho, dem), "--out", out]
    elif command == "synth":
        args = ["synth", "--ortho", ortho, "--dem", dem, "--camera", SAMPLE / "camera.json"]
        args += ["--pose", "331600,6229000,2000,0,0,0", "--out", out]
    else:
        args = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", dem]
        args += ["--camera", SAMPLE / "camera.json", "--pose-json", SAMPLE / f"{PHOTO}.truth.json"]
        args += ["--out", out]
    code, _, err = _run(args, capsys)
    bad = (ortho if which == "ortho" else dem).name
    _one_line_error(code, err, bad, "'arbitrary'", "engineering", "cannot be placed on the Earth")
    assert out.read_text() == "earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


@pytest.mark.parametrize("which", ["ortho", "dem"])
def test_local_cs_reference_stops_a_flight_before_any_photo(
    which: str,
    local_rasters: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``georeg flight``: a reference no photo can use is exit 2 naming it, before any photo
    is tried and before the output folder is made (it was every photo failed, exit 3)."""
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in (f"{PHOTO}.jpg", f"{PHOTO}.approx.json"):
        (photos / name).write_bytes((SAMPLE / name).read_bytes())
    ortho = local_rasters["ortho"] if which == "ortho" else SAMPLE / "ortho.tif"
    dem = local_rasters["dem"] if which == "dem" else SAMPLE / "dem.tif"
    out = tmp_path / "out"
    args = ["flight", photos, "--ortho", ortho, "--dem", dem, "--camera", SAMPLE / "camera.json"]
    code, _, err = _run([*args, "--out", out, "--workers", "1"], capsys)
    bad = (ortho if which == "ortho" else dem).name
    _one_line_error(code, err, bad, "'arbitrary'", "cannot be placed on the Earth")
    assert not out.exists()


def test_require_earth_crs_kinds() -> None:
    for ok in (
        "EPSG:32734",
        "EPSG:4326",
        "EPSG:32734+5773",
        "+proj=utm +zone=34 +south +towgs84=0,0,0",
    ):
        assert require_earth_crs(ok, "x.tif").to_wkt()
    for bad, words in (
        (LOCAL_CS, ["x.tif", "engineering", "cannot be placed on the Earth"]),
        ("EPSG:5773", ["x.tif", "Vertical CRS", "no projected or geographic"]),
        ("EPSG:4978", ["x.tif", "Geocentric CRS"]),
        ("EPSG:999999", ["x.tif", "EPSG:999999"]),
    ):
        with pytest.raises(InputError) as e:
            require_earth_crs(bad, "x.tif")
        for w in words:
            assert w in str(e.value), (w, str(e.value))


# ---------------------------------------------------------------------------------------------
# 2. linear-time readers


def _write_correspondences(path: Path, n: int, seed: int = 0) -> Path:
    prob = aerial_problem(n, 0.7, seed=seed)
    rows = ["id,X,Y,Z,x,y,sigma_px"] + [
        f"L{i},{X[0]:.4f},{X[1]:.4f},{X[2]:.4f},{uv[0]:.4f},{uv[1]:.4f},1.0"
        for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True))
    ]
    path.write_text("\n".join(rows) + "\n")
    (path.parent / "camera.json").write_text(json.dumps(prob.camera.to_dict()))
    return path


def test_100k_correspondences_are_read_whole_and_in_order(tmp_path: Path) -> None:
    """100,000 rows (the quadratic duplicate check took ~70 s on them): the rows come back in
    order, with their values and sigma. The read time (target under 2 s, linear in the rows)
    is measured by ``bench/bench_readers.py``, not here."""
    prob = aerial_problem(100_000, 0.7, seed=0)
    p = _write_correspondences(tmp_path / "big.csv", 100_000)
    c = read_correspondences(p)
    assert len(c.ids) == 100_000 and c.ids[0] == "L0" and c.ids[-1] == "L99999"
    assert c.world.shape == (100_000, 3) and c.image.shape == (100_000, 2)
    assert c.sigma_px is not None and np.all(c.sigma_px == 1.0)
    np.testing.assert_allclose(c.world, prob.world, atol=5e-5)  # written with 4 decimals
    np.testing.assert_allclose(c.image, prob.image, atol=5e-5)


def test_duplicate_id_late_in_a_big_file_names_both_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = _write_correspondences(tmp_path / "dup.csv", 20_000)
    lines = p.read_text().splitlines()
    lines.append("L17," + lines[-1].split(",", 1)[1])  # L17 is on line 19
    p.write_text("\n".join(lines) + "\n")
    code, _, err = _run(["resect", p, "--camera", tmp_path / "camera.json"], capsys)
    _one_line_error(code, err, "dup.csv", "line 20002", "duplicate id 'L17'", "also line 19")


def test_line_numbers_count_blank_lines_and_quoted_newlines(tmp_path: Path) -> None:
    p = tmp_path / "c.csv"
    p.write_text('id,X,Y,Z,x,y\n\nA,1,2,3,4,5\n"B\nC",1,2,3,4,5\n\nD,1,2,x,4,5\n')
    with pytest.raises(InputError, match=r"c\.csv, line 7, field 'Z': not a number: 'x'"):
        read_correspondences(p)
    p.write_text('id,X,Y,Z,x,y\n\nA,1,2,3,4,5\n"B\nC",1,2,3,4,5\n')
    assert read_correspondences(p).ids == ["A", "B\nC"]


def test_a_field_beyond_the_csv_limit_is_an_input_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = _write_correspondences(tmp_path / "wide.csv", 10)
    p.write_text(p.read_text() + "L99," + "1" * 200_000 + ",2,3,4,5,1\n")
    code, _, err = _run(["resect", p, "--camera", tmp_path / "camera.json"], capsys)
    _one_line_error(code, err, "wide.csv", "line 12", "not readable as CSV", "field limit")


def test_large_landmark_and_approx_files_are_read_whole(tmp_path: Path) -> None:
    """The other tabular readers on large files: 50,000 landmarks, 20,000 photos' approximate
    poses, every row back in order. Their time per row (flat across sizes) is measured by
    ``bench/bench_readers.py``, not here."""
    from georeg.approx import read_approx_csv
    from georeg.features.landmarks import read_landmarks

    n = 50_000
    lm = tmp_path / "lm.csv"
    lm.write_text(
        "id,x,y,z\n" + "".join(f"L{i},{331600 + i},{6229000 + i},{i % 50}\n" for i in range(n))
    )
    ap = tmp_path / "ap.csv"
    m = 20_000
    ap.write_text(
        "filename,x,y,z,heading,pitch,roll\n"
        + "".join(f"p{i}.jpg,{331600 + i},{6229000 + i},1000,0,0,0\n" for i in range(m))
    )
    lms = read_landmarks(lm)
    assert [x.id for x in lms] == [f"L{i}" for i in range(n)]
    assert [(x.x, x.y, x.z) for x in lms[-2:]] == [
        (331600 + i, 6229000 + i, i % 50) for i in (n - 2, n - 1)
    ]
    rows = read_approx_csv(ap, crs="EPSG:32734")
    assert [r.name for r in rows] == [f"p{i}.jpg" for i in range(m)]
    last = rows[-1].pose
    assert (last.x, last.y, last.z) == (331600 + m - 1, 6229000 + m - 1, 1000)


# ---------------------------------------------------------------------------------------------
# Errors of the atomic writer name the target, never its temporary file


def test_atomic_errors_name_the_target_not_the_temporary_file(tmp_path: Path) -> None:
    from georeg._atomic import atomic_path, check_creatable
    from georeg.errors import InputError

    if Path("/proc").is_dir():  # a folder where nothing can be created, even by root
        with pytest.raises(InputError) as e:
            with atomic_path("/proc/x.json"):
                pass
        assert str(e.value).startswith("/proc/x.json: cannot create the file in /proc (")
        assert TEMP_MARK not in str(e.value)
        with pytest.raises(InputError, match=r"^/proc/x.json: cannot create the file in /proc"):
            check_creatable("/proc/x.json")
        with pytest.raises(InputError, match=r"^/proc/a/b: cannot create the folder in /proc"):
            check_creatable("/proc/a/b", directory=True)
    with pytest.raises(InputError, match=r"no/x.json: directory .*no does not exist"):
        check_creatable(tmp_path / "no" / "x.json")
    check_creatable(tmp_path / "x.json")
    check_creatable(tmp_path / "new" / "deeper", directory=True)
    (tmp_path / "f").write_text("a file")
    with pytest.raises(InputError, match=r"f: exists and is not a folder"):
        check_creatable(tmp_path / "f", directory=True)
    with pytest.raises(InputError, match=r"is not a folder"):
        check_creatable(tmp_path / "f" / "sub", directory=True)
    # A writer's OSError about the temporary file is raised again naming the target.
    out = tmp_path / "r.json"
    with pytest.raises(OSError) as err:
        with atomic_path(out) as tmp:
            raise OSError(28, "No space left on device", tmp)
    assert err.value.filename == str(out) and err.value.strerror == "No space left on device"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f"]  # no probe or temporary left


# ---------------------------------------------------------------------------------------------
# 3. signals while a result is being written

_CHILD = textwrap.dedent(
    """
    import signal, sys, time
    from georeg._atomic import atomic_path
    from georeg.formats import atomic_write

    mode, out, sigint = sys.argv[1:4]
    # The dispositions of a process started from a terminal, whatever the test runner's are.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.signal(
        signal.SIGINT, signal.SIG_DFL if sigint == "default" else signal.default_int_handler
    )
    def wait():
        print("ready", flush=True)
        while True:
            time.sleep(0.01)
    if mode == "text":
        with atomic_write(out) as fh:
            fh.write('{"partial": ')
            fh.flush()
            wait()
    elif mode == "two":  # a CSV and its .prj, both open at once (write_orthority_csv)
        with atomic_write(out + ".prj") as fp, atomic_write(out) as fc:
            fp.write("PROJCS[")
            fc.write("filename,x")
            wait()
    else:  # a writer that needs the extension (cv2.imwrite, GDAL)
        with atomic_path(out) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(b"\\x89PNG partial")
            wait()
    """
)


def _start_child(tmp: Path, mode: str, out: Path, sigint: str = "python") -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", _CHILD, mode, str(out), sigint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp,
    )
    assert p.stdout is not None
    line = p.stdout.readline()
    if line.strip() != "ready":
        p.kill()
        raise AssertionError(f"child did not start: {line!r} {p.communicate()[1]}")
    return p


def _temporaries(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if TEMP_MARK in p.name)


SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]


@pytest.mark.parametrize(
    "mode, target", [("text", "R.json"), ("two", "EO.csv"), ("image", "p.png")]
)
@pytest.mark.parametrize("sig", SIGNALS, ids=[s.name for s in SIGNALS])
def test_signal_while_writing_removes_the_temporary_and_keeps_the_old_file(
    tmp_path: Path, sig: signal.Signals, mode: str, target: str
) -> None:
    out = tmp_path / target
    out.write_text("old result\n")
    if mode == "two":
        (tmp_path / f"{target}.prj").write_text("old prj\n")
    child = _start_child(tmp_path, mode, out)
    try:
        live = _temporaries(tmp_path)
        assert len(live) == (2 if mode == "two" else 1), live  # the write is under way
        assert all(n.startswith(".") and is_temporary(n) for n in live)
        child.send_signal(sig)
        code = child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    # The process ends as the signal ends it: killed by it (-signum; 128 + signum in a shell).
    assert code == -sig, (code, child.stderr.read() if child.stderr else "")
    assert _temporaries(tmp_path) == []
    assert out.read_text() == "old result\n"
    if mode == "two":
        assert (tmp_path / f"{target}.prj").read_text() == "old prj\n"


def test_sigint_at_its_bare_default_is_cleaned_up_too(tmp_path: Path) -> None:
    """A process where SIGINT kills outright (no KeyboardInterrupt) still removes the file."""
    out = tmp_path / "R.json"
    out.write_text("old\n")
    child = _start_child(tmp_path, "text", out, sigint="default")
    child.send_signal(signal.SIGINT)
    assert child.wait(timeout=60) == -signal.SIGINT
    assert _temporaries(tmp_path) == [] and out.read_text() == "old\n"


def test_sigkill_leaves_only_a_hidden_recognisable_temporary(tmp_path: Path) -> None:
    """No handler sees SIGKILL: what it leaves is hidden, marked, and matches no result
    pattern, so a later run neither mistakes it for a result nor is stopped by it."""
    out = tmp_path / "R.json"
    out.write_text("old\n")
    child = _start_child(tmp_path, "text", out)
    child.kill()
    assert child.wait(timeout=60) == -signal.SIGKILL
    (left,) = _temporaries(tmp_path)
    assert left.startswith(".R.json" + TEMP_MARK) and left.endswith(".tmp") and is_temporary(left)
    assert sorted(p.name for p in tmp_path.glob("*.json")) == ["R.json"]
    assert out.read_text() == "old\n"
    from georeg.formats import write_json

    write_json(out, {"new": 1})
    assert json.loads(out.read_text()) == {"new": 1}


def test_signal_handlers_are_restored_after_writing(tmp_path: Path) -> None:
    from georeg.formats import write_json

    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    write_json(tmp_path / "a.json", {"a": 1})
    assert {s: signal.getsignal(s) for s in before} == before


def _default_signals() -> None:
    """In the child before exec: the dispositions of a process started from a terminal."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


@pytest.mark.parametrize("sig", SIGNALS, ids=[s.name for s in SIGNALS])
def test_signal_while_georeg_ortho_writes_keeps_the_old_output(
    tmp_path: Path, sig: signal.Signals
) -> None:
    """The real command: ``georeg ortho`` writing a 53 M-cell orthophoto block by block is
    signalled once its temporary file exists. The temporary is removed, the earlier
    ``--out`` is as it was, and (SIGTERM, SIGHUP) the process ends as the signal ends it.
    The exit status after SIGINT is the CLI's to define, not checked here."""
    out = tmp_path / "o.tif"
    out.write_text("earlier result")
    args = ["ortho", SAMPLE / "nadir.jpg", "--dem", SAMPLE / "dem.tif"]
    args += ["--camera", SAMPLE / "camera.json", "--pose-json", SAMPLE / "nadir.truth.json"]
    args += ["--resolution", "0.25", "--max-size", "1", "--out", out]
    child = subprocess.Popen(
        [sys.executable, "-m", "georeg.cli", *map(str, args)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        preexec_fn=_default_signals,
    )
    try:
        deadline = time.monotonic() + 120.0
        while not _temporaries(tmp_path) and child.poll() is None:
            assert time.monotonic() < deadline, "no temporary file appeared"
            time.sleep(0.02)
        assert child.poll() is None, child.communicate()[1]  # still writing
        child.send_signal(sig)
        code = child.wait(timeout=60)
        err = child.stderr.read() if child.stderr else ""
    finally:
        if child.poll() is None:
            child.kill()
    if sig != signal.SIGINT:
        assert code == -sig, (code, err)
    assert code != 0 and "Traceback" not in err, (code, err)
    assert _temporaries(tmp_path) == []
    assert out.read_text() == "earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.tif"]


# ---------------------------------------------------------------------------------------------
# 4. implausible cameras


def _camera_file(tmp: Path, **changes: Any) -> Path:
    d = json.loads((SAMPLE / "camera.json").read_text())
    for k, v in changes.items():
        if k in ("k1", "k2", "k3", "p1", "p2"):
            d["distortion"][k] = v
        else:
            d[k] = v
    p = tmp / "camera.json"
    p.write_text(json.dumps(d))
    return p


BAD_CAMERAS = {
    "pp-left-of-image": (
        {"principal_point": [-300.0, 499.5]},
        ["principal_point (-300, 499.5)", "outside the 1500 x 1000 image"],
    ),
    "pp-below-image": (
        {"principal_point": [749.5, 1000.5]},
        ["principal_point", "outside the 1500 x 1000 image"],
    ),
    "k1=10": ({"k1": 10.0}, ["distortion k1=10", "% of its radius", "frame lens"]),
    "k1=-10-folds": ({"k1": -10.0}, ["distortion k1=-10", "folds back", "inside the 1500 x 1000"]),
    "k1=-0.5-folds": ({"k1": -0.5}, ["k1=-0.5", "folds back"]),
    "p1=0.15": ({"p1": 0.15}, ["tangential distortion p1=0.15", "28 % of its radius"]),
    "p1=0.3-folds": ({"p1": 0.3}, ["p1=0.3", "folds inside the 1500 x 1000 image"]),
}


@pytest.mark.parametrize("case", list(BAD_CAMERAS), ids=list(BAD_CAMERAS))
def test_implausible_camera_resect_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    changes, words = BAD_CAMERAS[case]
    cam = _camera_file(tmp_path, **changes)
    corr = tmp_path / "corr.csv"
    prob = aerial_problem(30, 1.0, seed=1, size=(1500, 1000), focal_px=1451.0)
    corr.write_text(
        "id,X,Y,Z,x,y\n"
        + "".join(
            f"L{i},{X[0]},{X[1]},{X[2]},{uv[0]},{uv[1]}\n"
            for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True))
        )
    )
    out = tmp_path / "R.json"
    code, _, err = _run(["resect", corr, "--camera", cam, "--out", out], capsys)
    _one_line_error(code, err, "camera.json", *words)
    assert not out.exists()


def _correspondence_file(path: Path, world: Any, image: Any) -> Path:
    rows = [
        ",".join([f"L{i}", *(repr(float(v)) for v in (*X, *uv))])
        for i, (X, uv) in enumerate(zip(world, image, strict=True))
    ]
    path.write_text("id,X,Y,Z,x,y\n" + "\n".join(rows) + "\n")
    return path


#: Cameras without ``size`` (the paper's problem needs none): checked over the image the
#: correspondences imply.
BAD_SIZELESS_CAMERAS = {
    "pp-left-of-image": (
        {"principal_point": [-300.0, 499.5]},
        ["principal_point (-300, 499.5)", "outside any image"],
    ),
    "k1=10": ({"k1": 10.0}, ["distortion k1=10", "% of its radius", "gives no size"]),
    "k1=-10-folds": ({"k1": -10.0}, ["distortion k1=-10", "folds back", "gives no size"]),
}


@pytest.mark.parametrize("case", list(BAD_SIZELESS_CAMERAS), ids=list(BAD_SIZELESS_CAMERAS))
def test_implausible_camera_without_size_resect_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without ``size`` the camera is checked over the pixels that hold its principal point
    and the image points: the same mistakes are refused (they were exit 0, with poses 110 m
    (k1 = 10) and 2 km (principal point at u = -3000) off on a 300-point problem)."""
    changes, words = BAD_SIZELESS_CAMERAS[case]
    cam = _camera_file(tmp_path, **changes)
    d = json.loads(cam.read_text())
    del d["size"]
    cam.write_text(json.dumps(d))
    prob = aerial_problem(30, 0.7, seed=1, size=(1500, 1000), focal_px=1451.0)
    corr = _correspondence_file(tmp_path / "corr.csv", prob.world, prob.image)
    out = tmp_path / "R.json"
    code, _, err = _run(["resect", corr, "--camera", cam, "--out", out], capsys)
    _one_line_error(code, err, "camera.json", *words)
    assert not out.exists()


def test_strong_real_distortion_without_size_resects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A wide drone lens (-25 % at the corner, as the ODM camera of ../shared/data) without
    ``size``, on exact projections through it and one gross error typed far off the image
    (the box the camera is checked over leaves it out): accepted, and the pose is the true
    one."""
    dist = {"k1": -0.25, "k2": 0.1, "k3": -0.025, "p1": 7e-4, "p2": 2.6e-4}
    camera = Camera(1451.0, principal_point=(749.5, 499.5), distortion=dist)
    prob = aerial_problem(40, 1.0, seed=2, size=(1500, 1000), focal_px=1451.0)
    image = prob.pose.project(prob.world, camera)
    assert Camera(1451.0, size=(1500, 1000), distortion=dist).contains(image).all()
    image[7] = (1.5e6, 1.0e6)  # over which this lens would fold
    corr = _correspondence_file(tmp_path / "corr.csv", prob.world, image)
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps(camera.to_dict()))
    out = tmp_path / "R.json"
    code, _, err = _run(["resect", corr, "--camera", cam, "--out", out], capsys)
    assert code == 0, err
    c = json.loads(out.read_text())["center"]
    err_m = np.linalg.norm(np.array([c["x"], c["y"], c["z"]]) - prob.pose.center)
    assert err_m < 1e-3, err_m  # exact projections: the pose to numerical precision


@pytest.mark.parametrize("case", ["pp-left-of-image", "k1=10"])
def test_implausible_camera_solve_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    changes, words = BAD_CAMERAS[case]
    cam = _camera_file(tmp_path, **changes)
    code, _, err = _run(_solve(SAMPLE / "ortho.tif", SAMPLE / "dem.tif", cam), capsys)
    _one_line_error(code, err, "camera.json", *words)


def test_plausible_but_unusual_cameras_warn() -> None:
    with pytest.warns(PrincipalPointWarning, match=r"43 % of the width"):
        Camera(1451.0, principal_point=(1400.0, 499.5), size=(1500, 1000))
    with pytest.warns(PrincipalPointWarning, match=r"50 % of the width and 0 % of the height"):
        Camera(1451.0, principal_point=(-0.5, 499.5), size=(1500, 1000))  # the edge: inside
    # The top-left corner itself is an offset from the centre given as pixels (35fdd49).
    with pytest.raises(InputError, match="in the top-left corner of the 1500 x 1000 image"):
        Camera(1451.0, principal_point=(-0.5, -0.5), size=(1500, 1000))
    with pytest.warns(DistortionWarning, match=r"-35 % \(radial\)"):
        Camera(1451.0, size=(1500, 1000), distortion={"k1": -0.7, "k2": 0.35})
    with pytest.warns(DistortionWarning, match=r"\d+ % \(tangential\)"):
        Camera(1451.0, size=(1500, 1000), distortion={"p1": 0.05})


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"distortion": {"k1": -0.005, "k2": 0.001}},  # the sample camera
        {"distortion": {"k1": -0.25, "k2": 0.1, "k3": -0.025, "p1": 7e-4, "p2": 2.6e-4}},
        {"principal_point": (900.0, 430.0)},  # 10 % off centre
    ],
)
def test_ordinary_cameras_pass_silently(kw: dict[str, Any]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cam = Camera(1451.0, size=(1500, 1000), **kw)
    assert cam.size == (1500, 1000)


def test_camera_without_size_is_not_checked() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cam = Camera(1451.0, principal_point=(-5000.0, 9000.0), distortion={"k1": 10.0})
    assert cam.pp == (-5000.0, 9000.0)


@pytest.mark.skipif(not ODM_RECONSTRUCTION.is_file(), reason=f"{ODM_RECONSTRUCTION} absent")
def test_the_real_drone_camera_passes_silently() -> None:
    """The widest real lens at hand (DJI FC6310R, ODM's fit: -25 % at the corner)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", PrincipalPointWarning)
        warnings.simplefilter("error", DistortionWarning)
        warnings.simplefilter("ignore", FieldOfViewWarning)
        cam = read_camera(ODM_RECONSTRUCTION)
    assert cam.size == (1368, 912)


# ---------------------------------------------------------------------------------------------
# 5. photo size from the header


def _jpeg_with_header_size(path: Path, width: int, height: int) -> Path:
    """A small real JPEG whose frame header (SOF0) claims ``width x height``: its header is
    what a 12000 x 9000 photo's is; decoding it would allocate the full image."""
    img = np.full((16, 16), 128, np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    data = bytearray(buf.tobytes())
    i = data.index(b"\xff\xc0")  # SOF0: length (2), precision (1), height (2), width (2)
    data[i + 5 : i + 9] = height.to_bytes(2, "big") + width.to_bytes(2, "big")
    path.write_bytes(bytes(data))
    return path


def test_12000x9000_photo_with_the_wrong_camera_fails_before_decoding(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    photo = _jpeg_with_header_size(tmp_path / "big.jpg", 12000, 9000)
    args = _solve(SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    args[1] = photo
    tracemalloc.start()
    try:
        code, _, err = _run(args, capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    _one_line_error(
        code, err, "big.jpg", "size 12000x9000 does not match the camera size 1500x1000", "header"
    )
    # Decoding would have allocated 108 MB (uint8) and 432 MB (float32 grey).
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated"


def test_ortho_with_the_wrong_photo_fails_before_decoding(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``georeg ortho`` checks the photo's header against the camera before the decode (and
    before the DEM is read): exit 2 naming the photo, both sizes and the likely cause; the
    earlier output untouched."""
    photo = _jpeg_with_header_size(tmp_path / "big.jpg", 12000, 9000)
    out = tmp_path / "o.tif"
    out.write_text("earlier result")
    args = ["ortho", photo, "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json"]
    args += ["--pose-json", SAMPLE / f"{PHOTO}.truth.json", "--out", out]
    tracemalloc.start()
    try:
        code, _, err = _run(args, capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    _one_line_error(
        code,
        err,
        "big.jpg",
        "size 12000x9000 does not match the camera size 1500x1000",
        "before decoding",
        "another camera's",
    )
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated"  # a decode: 324 MB of RGB
    assert out.read_text() == "earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.jpg", "o.tif"]


def test_ortho_with_a_rotated_photo_names_the_rotation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A real (decodable) photo turned to portrait: the header check names the rotation."""
    img = cv2.imread(str(SAMPLE / f"{PHOTO}.jpg"))
    photo = tmp_path / "portrait.jpg"
    cv2.imwrite(str(photo), np.ascontiguousarray(np.rot90(img)))
    args = ["ortho", photo, "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json"]
    args += ["--pose-json", SAMPLE / f"{PHOTO}.truth.json", "--out", tmp_path / "o.tif"]
    code, _, err = _run(args, capsys)
    _one_line_error(code, err, "portrait.jpg", "size 1000x1500", "rotated (portrait vs landscape)")
    assert not (tmp_path / "o.tif").exists()


def test_photo_size_reads_only_the_header(tmp_path: Path) -> None:
    photo = _jpeg_with_header_size(tmp_path / "big.jpg", 12000, 9000)
    tracemalloc.start()
    try:
        assert photo_size(photo) == (12000, 9000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5e6
    cam = Camera(12000.0, size=(9000, 12000))
    with pytest.raises(InputError, match="rotated"):
        check_photo_size(photo, cam)
    with pytest.raises(InputError, match="scaled by 0.5 "):
        check_photo_size(photo, Camera(24000.0, size=(24000, 18000)))
    with pytest.raises(InputError, match="another camera's"):
        check_photo_size(photo, Camera(12000.0, size=(12000, 8000)))
    assert check_photo_size(photo, Camera(1451.0, principal_point=(1, 1))) == (12000, 9000)


def _exif_rotated_jpeg(path: Path) -> Path:
    from PIL import Image

    img = Image.fromarray(np.zeros((40, 60, 3), np.uint8))
    exif = Image.Exif()
    exif[0x0112] = 6  # orientation: rotate 90 degrees to display
    img.save(path, exif=exif)
    return path


@pytest.mark.parametrize(
    "kind", ["jpeg", "jpeg-exif-rotated", "png-grey", "png-16bit-rgba", "tiff", "tiff-16bit"]
)
def test_photo_size_is_the_size_read_colour_photo_returns(tmp_path: Path, kind: str) -> None:
    if kind == "jpeg":
        p = tmp_path / "a.jpg"
        cv2.imwrite(str(p), np.zeros((30, 50, 3), np.uint8))
    elif kind == "jpeg-exif-rotated":
        p = _exif_rotated_jpeg(tmp_path / "r.jpg")
    elif kind == "png-grey":
        p = tmp_path / "g.png"
        cv2.imwrite(str(p), np.zeros((31, 17), np.uint8))
    elif kind == "png-16bit-rgba":
        p = tmp_path / "a.png"
        cv2.imwrite(str(p), np.zeros((21, 13, 4), np.uint16))
    else:
        p = tmp_path / "a.tif"
        dt = "uint16" if kind == "tiff-16bit" else "uint8"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            with rasterio.open(
                p, "w", driver="GTiff", width=23, height=19, count=3, dtype=dt
            ) as ds:
                ds.write(np.zeros((3, 19, 23), dt))
    img = read_colour_photo(p)
    assert photo_size(p) == (img.shape[1], img.shape[0])


def test_photo_size_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nope.jpg: photo not found"):
        photo_size(tmp_path / "nope.jpg")
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0garbage")
    with pytest.raises(InputError, match="bad.jpg: not a readable image"):
        photo_size(bad)
    text = tmp_path / "text.jpg"
    text.write_text("not an image\n")
    assert photo_size(text) is None  # unknown to Pillow: the decoder will say what it is
    with pytest.raises(InputError, match="text.jpg: not a readable image"):
        read_colour_photo(text, Camera(1451.0, size=(1500, 1000)))


def test_real_process_exit_status_for_a_hostile_case(tmp_path: Path) -> None:
    """The installed command, as a user runs it: exit status 2 and the one line."""
    corr = _write_correspondences(tmp_path / "c.csv", 20)
    cam = _camera_file(tmp_path, principal_point=[-300.0, 499.5])
    script = Path(sys.executable).with_name("georeg")
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "georeg.cli"]
    p = subprocess.run(
        [*cmd, "resect", str(corr), "--camera", str(cam)],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "GEOREG_DEBUG": ""},
    )
    assert p.returncode == 2, p.stderr
    _one_line_error(p.returncode, p.stderr, "camera.json", "principal_point", "outside")


# ---------------------------------------------------------------------------------------------
# 6. a flight folder as a user's disk holds it

#: AppleDouble header (macOS writes ``._NAME`` beside every file copied to a FAT/exFAT/network
#: disk): a resource fork, not a JPEG.
_APPLEDOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + bytes(4000)


def _flight_folder(d: Path, photo: bool = True) -> Path:
    """The sample flight's folder as copied from a Mac, with the reference rasters in it."""
    d.mkdir()
    if photo:
        for suffix in (".jpg", ".approx.json"):
            (d / f"{PHOTO}{suffix}").write_bytes((SAMPLE / f"{PHOTO}{suffix}").read_bytes())
    for name in ("ortho.tif", "dem.tif", "camera.json"):
        (d / name).write_bytes((SAMPLE / name).read_bytes())
    for junk in (f"._{PHOTO}.jpg", "._ortho.tif", ".hidden.png", ".IMG_0001.JPG.swp"):
        (d / junk).write_bytes(_APPLEDOUBLE)
    (d / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1" + bytes(100))
    (d / "Thumbs.db").write_bytes(bytes(512))
    (d / "notes.txt").write_text("flown 2026-12-01\n")
    (d / "raw.jpg").mkdir()  # a folder with a photo's name
    (d / "raw.jpg" / "x.jpg").write_bytes(_APPLEDOUBLE)
    return d


def test_flight_discovery_skips_hidden_non_photo_and_reference_files(tmp_path: Path) -> None:
    """Only the photo is a job: not the AppleDouble ``._*.jpg`` / ``._ortho.tif``, other
    hidden files, files without a photo suffix, a folder named like a photo, nor the ortho
    and DEM when they sit among the photos (``georeg flight sample_imagery --ortho
    sample_imagery/ortho.tif ...``); the same through a glob pattern and a hidden-file glob."""
    from georeg.flight import find_jobs

    d = _flight_folder(tmp_path / "flight")
    refs = (d / "ortho.tif", d / "dem.tif")
    for photos in (d, str(d / "*"), str(d / "*.[jJtT]*")):
        jobs = find_jobs(photos, exclude=refs)
        assert [j.name for j in jobs] == [f"{PHOTO}.jpg"], (photos, jobs)
        assert jobs[0].approx == {"file": str(d / f"{PHOTO}.approx.json")}
    # The same file under another name (a relative path, a symlink) is still the reference.
    (tmp_path / "dem_link.tif").symlink_to(d / "dem.tif")
    jobs = find_jobs(d, exclude=(tmp_path / "dem_link.tif", Path(os.path.relpath(refs[0]))))
    assert [j.name for j in jobs] == [f"{PHOTO}.jpg"]
    # Without exclusions (the Python API without references) the rasters are .tif files.
    assert [j.name for j in find_jobs(d)] == ["dem.tif", f"{PHOTO}.jpg", "ortho.tif"]
    with pytest.raises(InputError, match=r"\.\*\.jpg: no photo found"):
        find_jobs(str(d / ".*.jpg"))


def test_flight_of_raw_and_heif_files_names_them(tmp_path: Path) -> None:
    """A folder of camera raw (.NEF, .DNG) and HEIF files has no photo georeg reads; the
    error says what it holds and what to do (it said only 'no photo found (.jpg, ...)')."""
    from georeg.flight import find_jobs

    d = tmp_path / "raw"
    d.mkdir()
    for name in ("DSC_0001.NEF", "DSC_0002.dng", "IMG_0003.HEIC", "._DSC_0004.NEF", "notes.txt"):
        (d / name).write_bytes(b"\0" * 16)
    with pytest.raises(InputError) as e:
        find_jobs(d)
    msg = str(e.value)
    assert msg.startswith(f"{d}: no photo found (.jpg")
    assert "it holds 2 camera raw files and 1 HEIF file, which georeg does not decode" in msg


def test_flight_of_a_folder_with_only_hidden_and_reference_files_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _flight_folder(tmp_path / "flight", photo=False)
    args = ["flight", d, "--ortho", d / "ortho.tif", "--dem", d / "dem.tif"]
    args += ["--camera", d / "camera.json", "--out", tmp_path / "out"]
    code, _, err = _run(args, capsys)
    _one_line_error(code, err, str(d), "no photo found", ".jpg")
    assert not (tmp_path / "out").exists()


def test_flight_records_a_photo_that_is_not_an_image_and_solves_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file with a photo's name but not an image (an interrupted copy): its job fails with
    the reader's one-line reason in the EO CSV, the real photo solves, exit status 3, no
    traceback; the hidden and reference files of the folder are not in the CSV."""
    d = _flight_folder(tmp_path / "flight")
    (d / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0" + bytes(64))  # a JPEG cut short
    (d / "broken.approx.json").write_bytes((d / f"{PHOTO}.approx.json").read_bytes())
    out = tmp_path / "out"
    args = ["flight", d, "--ortho", d / "ortho.tif", "--dem", d / "dem.tif"]
    args += ["--camera", d / "camera.json", "--out", out]
    code, stdout, err = _run(args, capsys)
    assert code == 3, (code, stdout, err)
    assert "Traceback" not in stdout + err
    import csv

    with open(out / "exterior_orientations.csv", newline="") as fh:
        rows = {r["photo"]: r for r in csv.DictReader(fh)}
    assert sorted(rows) == ["broken.jpg", f"{PHOTO}.jpg"], sorted(rows)
    assert rows["broken.jpg"]["status"] == "failed"
    assert "broken.jpg: not a readable image" in rows["broken.jpg"]["reason"], rows
    assert rows[f"{PHOTO}.jpg"]["status"] == "ok", rows
