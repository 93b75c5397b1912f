"""User mistakes of a second audit, beside ``test_user_mistakes.py``.

A real user's slips: a pose's or a prior's angles in radians, a DEM band unit that names no
length (in ortho and synth), a CSV cut off in its last row, an off-centre principal point in a
camera without a size, a photo only OpenCV reads of another size than the camera's, bad
options of ``regress``, ``flight``, ``demo`` and ``selftest``, wrong types given to the Python
API. Each bad input is one ``georeg: error:`` line (or a clear exception from the API) naming
the file, option or parameter and the likely cause, exit status 2, no traceback; each check
that could over-fire is also run on valid input.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from solve_cli import one_line_error, run_main

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
PHOTO = "oblique45"  # the quickest of the sample photos to solve


_run = run_main


def _one_line_error(code: int, out: str, err: str, *words: str) -> str:
    return one_line_error(code, out, err, *words, allow_warnings=True)


def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("WARNING: ")]


def _truth_pose(photo: str = PHOTO) -> str:
    """The sample photo's true pose as ``--pose`` text (x,y,z,heading,pitch,roll, degrees)."""
    import numpy as np

    from georeg.camera import Pose

    t = json.loads((SAMPLE / f"{photo}.truth.json").read_text())
    p = Pose(np.asarray(t["pose"]["R"], float), np.asarray(t["pose"]["center"], float))
    return ",".join(f"{v:.4f}" for v in (*p.center, *p.heading_pitch_roll()))


# -- a DEM band unit that names no length, in ortho and synth ---------------------------------


def _dem_with_unit(tmp_path: Path, unit: str) -> Path:
    import rasterio

    dem = tmp_path / "dem.tif"
    shutil.copyfile(SAMPLE / "dem.tif", dem)
    with rasterio.open(dem, "r+") as ds:
        ds.set_band_unit(1, unit)
    return dem


@pytest.mark.parametrize("unit, warned", [("elevation", True), ("metre", False)])
def test_ortho_and_synth_warn_of_a_band_unit_that_names_no_length(
    unit: str, warned: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Solve warned that the heights were read as metres; ortho and synth said nothing."""
    dem = _dem_with_unit(tmp_path, unit)
    pose = _truth_pose()
    cam = SAMPLE / "camera.json"
    runs = [
        ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", dem, "--camera", cam, "--pose", pose,
         "--resolution", "4", "--out", tmp_path / "o.tif"],
        ["synth", "--ortho", SAMPLE / "ortho.tif", "--dem", dem, "--camera", cam,
         "--pose", pose, "--out", tmp_path / "p.png"],
    ]  # fmt: skip
    for args in runs:
        code, _, err = _run(args, capsys)
        assert code == 0, err
        w = [ln for ln in _warnings(err) if "band unit" in ln]
        if warned:
            assert len(w) == 1 and f"{dem}: band unit 'elevation' names no length" in w[0], err
            assert "heights read as metres" in w[0]
        else:
            assert w == [], err


# -- angles in radians ---------------------------------------------------------------------------


def _radians(pose: str) -> str:
    import math

    v = [float(t) for t in pose.split(",")]
    return ",".join(f"{t:.4f}" for t in (*v[:3], *(math.radians(a) for a in v[3:])))


def test_ortho_pose_in_radians_is_warned_of(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--pose x,y,z,h,p,r`` with the angles in radians rectified a nadir view of the wrong
    ground without a word. Nothing tells the readings apart without a reference (a nadir photo
    flown near grid north has angles that small in degrees too): a warning that names both."""
    true = _truth_pose()
    base = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--resolution", "4"]  # fmt: skip
    code, _, err = _run([*base, "--pose", _radians(true), "--out", tmp_path / "r.tif"], capsys)
    assert code == 0, err
    h, p, r = (float(v) for v in true.split(",")[3:])
    w = _warnings(err)
    assert len(w) == 1 and "--pose: heading, pitch, roll" in w[0], err
    assert f"if they are radians, give them in degrees ({h:.1f}, {p:.1f}, {r:.1f})" in w[0]
    # Degrees as given (an oblique), a level pose, and angles whose radians reading would
    # look at the horizon: no warning.
    x, y, z = true.split(",")[:3]
    for k, pose in enumerate([true, f"{x},{y},{z},0,0,0", f"{x},{y},{z},3,1.5,0"]):
        code, _, err = _run([*base, "--pose", pose, "--out", tmp_path / f"d{k}.tif"], capsys)
        assert code == 0 and _warnings(err) == [], (pose, err)


def test_approx_angles_in_radians_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A nadir prior's heading in radians (0.1841 for 10.5 deg), pitch and roll 0: "the
    approximate position may be off ...", with "if they are radians" last, as a maybe. One
    round with the angles read as radians now decides and names them."""
    import math

    from solve_cli import run_solve, solve_error

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    a.update(heading=round(math.radians(a["heading"]), 4), pitch=0, roll=0)
    p = tmp_path / "approx.json"
    p.write_text(json.dumps(a))
    code, _, err = run_solve(capsys, SAMPLE / "nadir.jpg", p, extra=("--quiet",))
    line = solve_error(code, err)
    assert f"{a['heading']:g}, 0, 0 look like radians" in line, line
    assert "read as radians (10.5, 0.0, 0.0 degrees)" in line and "give them in degrees" in line


def test_approx_small_angles_in_degrees_still_solve(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Degrees all within +-2 pi (a nadir photo flown near grid north) solve as before: the
    radians round runs only when nothing matched."""
    from solve_cli import run_solve

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    a.update(heading=6.0)  # 4.5 deg off the sample's prior, pitch -4.2, roll -3.1
    p = tmp_path / "approx.json"
    p.write_text(json.dumps(a))
    code, out, err = run_solve(capsys, SAMPLE / "nadir.jpg", p, extra=("--quiet",))
    assert code == 0, err
    assert "radians" not in out + err


# -- a camera without a size whose principal point is off the photo's centre --------------------


def _camera_without_size(tmp_path: Path, pp: list[float]) -> Path:
    cam = json.loads((SAMPLE / "camera.json").read_text())
    del cam["size"]
    cam["principal_point"] = pp
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(cam))
    return p


@pytest.mark.parametrize("pp", [[1000.0, 499.5], [999.5, 699.5]], ids=["right", "2000x1400"])
def test_an_off_centre_principal_point_without_size_is_named(
    pp: list[float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A camera of another image (principal point 17 % off the 1500x1000 photo's centre, not
    that of a turned or proportionally scaled image): solve failed as "the approximate height
    may be too far off to match", ortho rectified it silently."""
    cam = _camera_without_size(tmp_path, pp)
    photo = SAMPLE / f"{PHOTO}.jpg"
    args = ["solve", photo, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", cam, "--approx", SAMPLE / f"{PHOTO}.approx.json", "--quiet"]  # fmt: skip
    words = [f"{photo}: the camera gives no size", f"principal point ({pp[0]:g}, {pp[1]:g})",
             "from the centre (749.5, 499.5)", "'size' [1500, 1000]"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, *words)
    args = ["ortho", photo, "--dem", SAMPLE / "dem.tif", "--camera", cam,
            "--pose", _truth_pose(), "--out", tmp_path / "o.tif"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, *words)
    assert not (tmp_path / "o.tif").exists()


def test_a_principal_point_near_the_centre_or_with_size_is_accepted(tmp_path: Path) -> None:
    """A calibrated principal point a few per cent off the centre, without a size, and one
    far off with the camera's size (which says the photo is its image) are not refused."""
    from georeg.camera import Camera
    from georeg.pipeline import photo_camera

    photo = SAMPLE / f"{PHOTO}.jpg"
    cam = Camera.from_dict(json.loads(_camera_without_size(tmp_path, [790.0, 470.0]).read_text()))
    assert photo_camera(photo, cam).size == (1500, 1000)
    d = json.loads((SAMPLE / "camera.json").read_text())
    d["principal_point"] = [1000.0, 499.5]
    assert photo_camera(photo, Camera.from_dict(d)).pp == (1000.0, 499.5)


# -- the photo-size check for a format only OpenCV reads -----------------------------------------


@pytest.mark.parametrize("change, why", [
    ("rotated", "the photo is rotated (portrait vs landscape)"),
    ("half", "the camera's image scaled by 0.5"),
])  # fmt: skip
def test_photo_size_of_a_format_only_opencv_reads_names_the_cause(
    change: str, why: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A PFM photo (no size before decoding) of another size than the camera's: "photo size
    1000x1500 does not match the camera size 1500x1000" (ortho: without the file), no cause."""
    import cv2
    import numpy as np

    img = cv2.imread(str(SAMPLE / f"{PHOTO}.jpg"))
    turned = np.ascontiguousarray(np.rot90(img))
    img = turned if change == "rotated" else cv2.resize(img, (750, 500))
    photo = tmp_path / "photo.pfm"
    assert cv2.imwrite(str(photo), img.astype(np.float32) / 255)
    w, h = img.shape[1], img.shape[0]
    words = [f"{photo}: size {w}x{h} does not match the camera size 1500x1000", why]
    cam = SAMPLE / "camera.json"
    args = ["solve", photo, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", cam, "--approx", SAMPLE / f"{PHOTO}.approx.json", "--quiet"]  # fmt: skip
    _one_line_error(*_run(args, capsys), *words)
    args = ["ortho", photo, "--dem", SAMPLE / "dem.tif", "--camera", cam,
            "--pose", _truth_pose(), "--out", tmp_path / "o.tif"]  # fmt: skip
    _one_line_error(*_run(args, capsys), *words)


def test_a_format_only_opencv_reads_of_the_cameras_size_is_read(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    from georeg.camera import Camera
    from georeg.photo import read_photo

    img = cv2.imread(str(SAMPLE / f"{PHOTO}.jpg"))
    photo = tmp_path / "photo.pfm"
    assert cv2.imwrite(str(photo), img.astype(np.float32))
    cam = Camera.from_dict(json.loads((SAMPLE / "camera.json").read_text()))
    assert read_photo(photo, cam).shape == (1000, 1500)


# -- a CSV whose last row was cut off -----------------------------------------------------------

_PRIORS = "filename,x,y,z,heading,pitch,roll\n" + "".join(
    f"IMG_{k:04d}.jpg,{331500 + 100 * k:.3f},{6228500 + 7 * k:.3f},2000.000,10.50,-1.20,0.80\n"
    for k in range(4)
)
_CORR = "id,X,Y,Z,x,y\n" + "".join(
    f"L{k},{331500 + 13 * k:.2f},{6228500 + 17 * k:.2f},{100 + k:.2f},{100 + 31 * k:.1f},"
    f"{200 + 23 * k:.1f}\n"
    for k in range(8)
)


_LANDMARKS = "id,x,y\n" + "".join(
    f"L{k},{331500 + 13 * k:.2f},{6228500 + 17 * k:.2f}\n" for k in range(5)
)


@pytest.mark.parametrize("kind", ["priors", "correspondences", "landmarks"])
def test_a_csv_cut_off_in_its_last_row_is_named(kind: str, tmp_path: Path) -> None:
    """The file ends inside its last row (``0.80`` cut to ``0.8``, ``361.0`` to ``36``): it
    kept its field count and read as a valid, wrong number."""
    from georeg.approx import read_approx_csv
    from georeg.errors import InputError
    from georeg.features.landmarks import read_landmarks
    from georeg.formats import read_correspondences

    text, cut, read = {
        "priors": (_PRIORS, 1, lambda p: read_approx_csv(p, "EPSG:32734")),
        "correspondences": (_CORR, 3, read_correspondences),
        "landmarks": (_LANDMARKS, 2, read_landmarks),
    }[kind]
    p = tmp_path / "t.csv"
    p.write_text(text[: -1 - cut])  # the line break and the last characters lost
    n = text.count("\n")
    with pytest.raises(InputError, match=rf"t\.csv, line {n}: the last row looks cut off"):
        read(p)
    # Whole, and whole without its final line break: read.
    for t in (text, text[:-1]):
        p.write_text(t)
        assert len(read(p) if kind != "correspondences" else read(p).ids) == n - 1


# -- resect: Z in feet beside X, Y in metres ------------------------------------------------------


def _resect_files(
    tmp_path: Path, view: str, z_factor: float, good: float = 1.0
) -> tuple[Path, Path]:
    import numpy as np

    from georeg.problems import aerial_problem

    prob = aerial_problem(20, good, seed=0, view=view)  # type: ignore[arg-type]
    world = np.array(prob.world, float)
    world[:, 2] *= z_factor
    rows = [f"L{i},{X[0]:.3f},{X[1]:.3f},{X[2]:.3f},{u[0]:.3f},{u[1]:.3f}"
            for i, (X, u) in enumerate(zip(world, prob.image, strict=True))]  # fmt: skip
    csv = tmp_path / "corr.csv"
    csv.write_text("id,X,Y,Z,x,y\n" + "\n".join(rows) + "\n")
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps(prob.camera.to_dict()))
    return csv, cam


@pytest.mark.parametrize("view", ["nadir", "oblique"])
def test_resect_z_in_feet_is_named(
    view: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Z in feet, X, Y in metres: a pose 600 m too high, half the landmarks "gross errors",
    exit 0. A resection with Z read as feet fits all of them, and the error says so."""
    csv, cam = _resect_files(tmp_path, view, 1 / 0.3048)
    out = tmp_path / "r.json"
    code, so, se = _run(["resect", csv, "--camera", cam, "--out", out], capsys)
    _one_line_error(code, so, se, f"{csv}: ", "with Z read as feet, 20 of 20 fit one pose",
                    "Z looks like feet", "Z x 0.3048")  # fmt: skip
    assert not out.exists()


@pytest.mark.parametrize("view", ["nadir", "oblique"])
def test_resect_z_in_metres_is_resected(
    view: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same landmarks in metres, 6 of them gross errors (a consensus that leaves some
    out, as the feet check needs to run), resect as before."""
    csv, cam = _resect_files(tmp_path, view, 1.0, good=0.7)
    code, so, se = _run(["resect", csv, "--camera", cam], capsys)
    assert code == 0 and "feet" not in so + se, se
    assert "consensus         = 14 of 20" in so, so


# -- regress ------------------------------------------------------------------------------------


def _regress(out: Path, *args: Any) -> list[Any]:
    return ["regress", "--suite", "ivc", "--quick", "--trials", "1", "--no-progress",
            "--out", out, *args]  # fmt: skip


def test_regress_bad_set_compare_and_out_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--set twice with two values (the last won, silently), --compare a missing folder ("no
    records.json") or a damaged records.json (a traceback: internal error), --out a folder
    of other files (the report written among them, over any of the same name)."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "records.csv").write_text("my,own\n")
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "records.json").write_text('{"records": [1, 2')
    new = tmp_path / "new"
    cases = [
        (_regress(new, "--set", "noise_px=2", "--set", "noise_px=3"),
         ["--set noise_px is given twice (2, 3)"]),
        (_regress(new, "--compare", tmp_path / "nodir"), ["--compare", "nodir: no such folder"]),
        (_regress(new, "--compare", damaged),
         [f"--compare {damaged}/records.json: not valid JSON"]),
        (_regress(mine), [f"--out {mine}: a folder that holds other files (records.csv)",
                          "no report (records.json)"]),
    ]  # fmt: skip
    for args, words in cases:
        _one_line_error(*_run(args, capsys), *words)
    assert (mine / "records.csv").read_text() == "my,own\n"
    assert not new.exists() or list(new.iterdir()) == []


def test_regress_into_an_earlier_report_or_an_empty_folder_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = _run(_regress(empty, "--set", "noise_px=2", "--set", "noise_px=2"), capsys)
    assert code == 0, err
    (empty / "notes.txt").write_text("mine")  # a report with the user's notes beside it
    code, _, err = _run(_regress(empty, "--compare", empty), capsys)
    assert code == 0, err
    assert (empty / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("address, words", [
    ("nonsense", ["--scheduler nonsense: not a scheduler address", "tcp://host:port"]),
    ("http://localhost:8787", ["unknown address scheme 'http'"]),
    ("tcp://127.0.0.1:9", ["--scheduler tcp://127.0.0.1:9: no Dask scheduler answers there"]),
])  # fmt: skip
def test_a_bad_scheduler_address_is_named(
    address: str, words: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A malformed address was an internal error ("missing port number in address"), an
    unreachable one "in <distributed.comm.tcp.TCPConnector object at 0x...>: ..."."""
    pytest.importorskip("distributed")
    _one_line_error(*_run(_regress(tmp_path / "r", "--scheduler", address), capsys), *words)


# -- a full disk ---------------------------------------------------------------------------------


def test_a_full_disk_names_the_file_and_keeps_the_earlier_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A disk that fills while the result is written (ENOSPC from write(), which names no
    file): "georeg: error: No space left on device", without the file. Simulated in the JSON
    writer of ``resect --out`` (``demo --out`` on a full tmpfs said the same)."""
    import errno
    import os
    import types

    import georeg.formats

    csv, cam = _resect_files(tmp_path, "nadir", 1.0)
    out = tmp_path / "RESULT.json"
    out.write_text('{"earlier": true}\n')

    def full(*args: Any, **kwargs: Any) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(georeg.formats, "json", types.SimpleNamespace(
        dump=full, dumps=json.dumps, loads=json.loads))  # fmt: skip
    code, so, se = _run(["resect", csv, "--camera", cam, "--out", out], capsys)
    _one_line_error(code, "", se, f"{out}: {os.strerror(errno.ENOSPC)}: not written",
                    "an earlier file of this name is kept")  # fmt: skip
    assert out.read_text() == '{"earlier": true}\n'
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


# -- the Python API given wrong types ------------------------------------------------------------


def _api_cases() -> list[tuple[str, Any, type[Exception], str]]:
    import numpy as np

    import georeg
    from georeg.camera import Camera, Pose

    d = json.loads((SAMPLE / "camera.json").read_text())
    cam = Camera.from_dict(d)
    pose = Pose.from_heading_pitch_roll([0.0, 0.0, 1000.0], 0.0, 0.0, 0.0)
    W = np.random.default_rng(0).normal(size=(10, 3)) * 100.0
    U = np.random.default_rng(1).uniform(0.0, 1000.0, size=(10, 2))
    photo, ortho, dem = SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif"
    err = georeg.InputError
    return [
        ("georegister options dict",
         lambda: georeg.georegister(photo, ortho, dem, cam, SAMPLE / "nadir.approx.json",
                                    options={"n_landmarks": 40}),
         TypeError, "georegister(): options must be a SolveOptions or None, got a dict"),
        ("flight options dict",
         lambda: georeg.flight(SAMPLE, ortho, dem, cam, SAMPLE / "never", options={"seed": 1}),
         TypeError, "flight(): options must be a RunOptions or None, got a dict"),
        ("flight camera int", lambda: georeg.flight(SAMPLE, ortho, dem, 5, SAMPLE / "never"),
         err, "camera must be a georeg.Camera, the path of a camera file"),
        ("pnp camera path", lambda: georeg.pnp(W, U, "camera.json"),
         err, "pnp: camera must be a georeg.Camera, got a str (a camera file: read it with "
              "georeg.read_camera('camera.json'))"),
        ("dlt camera dict", lambda: georeg.dlt(W, U, d),
         err, "dlt: camera must be a georeg.Camera, got a dict (a camera JSON mapping: "
              "georeg.Camera.from_dict(d))"),
        ("p4p camera path", lambda: georeg.p4p_planar(W[:4], U[:4], "c.json"),
         err, "p4p_planar: camera must be a georeg.Camera"),
        ("refine pose dict", lambda: georeg.refine({"center": [0, 0, 0]}, W, U, cam),
         err, "refine: pose must be a georeg.Pose, got a dict"),
        ("refine camera path", lambda: georeg.refine(pose, W, U, "c.json"),
         err, "refine: camera must be a georeg.Camera"),
        ("resect camera dict", lambda: georeg.resect(W, U, d),
         err, "resect: camera must be a georeg.Camera, got a dict"),
        ("read_camera dict", lambda: georeg.read_camera(d),  # type: ignore[arg-type]
         err, "read_camera: path must be a camera file's path, got a dict"),
        ("write_orthophoto array",
         lambda: georeg.write_orthophoto(SAMPLE / "never.tif", np.zeros((4, 4))),  # type: ignore[arg-type]
         err, "write_orthophoto: ortho must be a georeg.OrthoImage"),
        ("rectify_scan path", lambda: georeg.rectify_scan("scan.tif", None),  # type: ignore[arg-type]
         err, "rectify_scan: scan must be a grey image array, got a str"),
        ("hpr_from_rotation 2x2", lambda: georeg.hpr_from_rotation(np.eye(2)),
         err, "hpr_from_rotation: R must be a finite (3, 3) rotation matrix, got shape (2, 2)"),
        ("hpr_from_rotation no rotation", lambda: georeg.hpr_from_rotation(np.ones((3, 3))),
         err, "hpr_from_rotation: R is not a proper rotation matrix"),
        ("opk_from_rotation vector", lambda: georeg.opk_from_rotation([1.0, 2.0, 3.0]),
         err, "opk_from_rotation: R must be a finite (3, 3) rotation matrix, got shape (3,)"),
        ("rotation_from_hpr text", lambda: georeg.rotation_from_hpr("north", 0.0, 0.0),  # type: ignore[arg-type]
         err, "heading, pitch, roll must be numbers (degrees), got 'north', 0.0, 0.0"),
    ]  # fmt: skip


def test_the_api_given_wrong_types_names_the_parameter() -> None:
    """Each was an AttributeError, IndexError or a numpy error from deep inside (or, for a
    matrix that is no rotation, angles without a word); the flight's would have run."""
    for name, call, kind, words in _api_cases():
        with pytest.raises(kind) as e:
            call()
        assert words in str(e.value), (name, str(e.value))
        assert issubclass(type(e.value), kind) and type(e.value) is not AttributeError
    assert not (SAMPLE / "never").exists() and not (SAMPLE / "never.tif").exists()


def test_the_api_given_right_types_still_works() -> None:
    """Rotations read from a file (six decimals), options structs, a camera mapping."""
    import numpy as np

    import georeg
    from georeg.pnp.refine import RefineOptions
    from georeg.problems import aerial_problem

    R = georeg.rotation_from_hpr(200.0, 45.0, 1.5)
    assert georeg.hpr_from_rotation(np.round(R, 6)) == pytest.approx((200.0, 45.0, 1.5), abs=1e-3)
    o, p, k = georeg.opk_from_rotation(R.tolist())
    assert georeg.rotation_from_opk(o, p, k) == pytest.approx(R)
    prob = aerial_problem(12, 1.0, seed=3)
    pose = georeg.pnp(prob.world, prob.image, prob.camera)
    res = georeg.refine(pose, prob.world, prob.image, prob.camera, options=RefineOptions())
    assert np.allclose(res.pose.center, prob.pose.center, atol=5.0)


# -- an exterior-orientation table in gon ---------------------------------------------------


def test_a_table_of_priors_in_gon_is_warned_of(tmp_path: Path) -> None:
    """Omega, phi, kappa in gon (400 a turn, Leica's and Inpho's EO files): read as degrees
    without a word, kappa 200 gon as 200 deg for 180. A kappa in (360, 400] is no degree angle
    an export writes: a warning naming the line and the degrees. Only a warning: an INS's
    unwrapped yaw passes 360 too."""
    from georeg.approx import read_approx_csv

    head = "filename,x,y,z,omega,phi,kappa\n"
    p = tmp_path / "eo.csv"
    p.write_text(head + "A.jpg,331500,6228500,2000,0.5,-0.3,200.2\n"
                 "B.jpg,331600,6228500,2000,0.2,0.1,390.5\n")  # fmt: skip
    said = r"eo\.csv, line 3: kappa 390\.5 is beyond a turn of 360 degrees: if the angles "
    with pytest.warns(UserWarning, match=said + r"are in gon .* kappa 351\.45"):
        assert len(read_approx_csv(p, "EPSG:32734")) == 2
    # Degrees, within a turn either way: no warning.
    p.write_text(head + "A.jpg,331500,6228500,2000,0.5,-0.3,359.9\n"
                 "B.jpg,331600,6228500,2000,0.2,0.1,-179.5\n")  # fmt: skip
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_approx_csv(p, "EPSG:32734")) == 2
    # An APPROX.json likewise.
    from georeg.approx import ApproxPose

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    j = tmp_path / "a.json"
    j.write_text(json.dumps({**a, "heading": 371.2}))
    with pytest.warns(UserWarning, match=r"a\.json: heading 371\.2 is beyond a turn"):
        ApproxPose.from_json(j)
    j.write_text(json.dumps(a))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ApproxPose.from_json(j)


# -- a drone gimbal's pitch as the pose's ----------------------------------------------------------


def test_a_gimbal_pitch_in_ortho_and_synth_poses_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--pose x,y,z,15,-90,1`` (DJI's gimbal pitch, -90 looking down): "the photo's footprint
    (from the pose) does not meet the DEM", "(check the pose and its CRS)"; solve named it."""
    pose = "331500,6228500,2034.3,15,-90,1"
    words = ["(pitch -90, roll 0) looks at or near the horizon", "add 90 to it"]
    args = ["ortho", SAMPLE / "nadir.jpg", "--dem", SAMPLE / "dem.tif", "--camera",
            SAMPLE / "camera.json", "--pose", pose, "--out", tmp_path / "o.tif"]  # fmt: skip
    _one_line_error(*_run(args, capsys), "does not meet the DEM: the pose's attitude", *words)
    args = ["synth", "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif", "--camera",
            SAMPLE / "camera.json", "--pose", pose, "--out", tmp_path / "p.png"]  # fmt: skip
    _one_line_error(*_run(args, capsys), "sees none of the DEM", "--pose's attitude", *words)
    assert list(tmp_path.iterdir()) == []


# -- a focal length a thousand times too long ----------------------------------------------------


@pytest.mark.parametrize("fields, words", [
    ({"focal_mm": 8.8, "pixel_size_mm": 0.0000044},
     ["pixel_size_mm [4.4e-06, 4.4e-06] mm", "is pixel_size_mm in metres"]),
    ({"focal_mm": 8.8, "sensor_size_mm": [0.0132, 0.0088]}, ["is sensor_size_mm in metres"]),
    ({"focal_px": 2000000}, ["focal_px 2e+06 gives a 0.052° field of view", "micrometres"]),
])  # fmt: skip
def test_a_pixel_pitch_in_metres_is_named(
    fields: dict[str, Any], words: list[str], tmp_path: Path
) -> None:
    """A pixel pitch or sensor size in metres (4.4e-6 for 4.4 um): focal_px 2 000 000, a
    0.05 deg view, accepted; the solve then failed on the scale. The wide-view check had no
    narrow counterpart."""
    from georeg.camera_formats import read_camera
    from georeg.errors import InputError

    p = tmp_path / "camera.json"
    p.write_text(json.dumps({**fields, "size": [1500, 1000]}))
    with pytest.raises(InputError) as e:
        read_camera(p)
    assert "narrower than any aerial camera" in str(e.value), str(e.value)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_a_long_zoom_payloads_focal_length_is_accepted(tmp_path: Path) -> None:
    """A long zoom (a 0.7 deg view: 30x optical zoom payloads see 2 deg, the longest half of
    one) and the sample's camera pass."""
    from georeg.camera_formats import read_camera

    p = tmp_path / "camera.json"
    p.write_text(json.dumps({"focal_px": 145100, "size": [1500, 1000]}))
    assert read_camera(p).fx == 145100
    assert read_camera(SAMPLE / "camera.json").fx == 1451


# -- ortho: a resolution in metres for a CRS in degrees ------------------------------------------


def test_ortho_resolution_in_metres_for_degrees_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--crs EPSG:4326 --resolution 0.5`` (metres meant): "wrote o.tif: 1 x 1 cells of 0.5°
    (~4.61e+04 x 5.55e+04 m), 0.0 % seen", exit 0. Degrees that fit still write."""
    base = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", SAMPLE / "dem.tif", "--camera",
            SAMPLE / "camera.json", "--pose", _truth_pose(), "--crs", "EPSG:4326"]  # fmt: skip
    out = tmp_path / "o.tif"
    _one_line_error(*_run([*base, "--resolution", "0.5", "--out", out], capsys),
                    "--resolution 0.5: the orthophoto would be 1 x 1 cells",
                    "in the units of WGS 84 (degree)", "the photo's GSD is 8.")  # fmt: skip
    assert not out.exists()
    code, so, se = _run([*base, "--resolution", "0.0001", "--out", out], capsys)
    assert code == 0 and out.exists(), se


# -- a JSON output named as another format ---------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "name", "what"),
    [
        ("solve", "pose.csv", "RESULT.json"),
        ("solve", "pose.geojson", "RESULT.json"),
        ("resect", "result.txt", "the result"),
        ("synth", "truth.yaml", "the truth"),
    ],
)
def test_a_json_output_named_as_another_format_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, name: str, what: str
) -> None:
    """``solve --out pose.csv`` wrote RESULT.json's JSON under a .csv name, which a CSV (or
    GeoJSON) reader then choked on. Refused before any work, naming the format, and nothing
    is written; .json and names without an extension are written as before."""
    out = tmp_path / name
    cam = SAMPLE / "camera.json"
    if command == "solve":
        args = [
            "solve", SAMPLE / "nadir.jpg", "--ortho", SAMPLE / "ortho.tif", "--dem",
            SAMPLE / "dem.tif", "--camera", cam, "--approx", SAMPLE / "nadir.approx.json",
            "--out", out,
        ]  # fmt: skip
    elif command == "resect":
        corr = tmp_path / "corr.csv"
        corr.write_text("u,v,x,y,z\n")
        args = ["resect", corr, "--camera", cam, "--out", out]
    else:
        args = [
            "synth", "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif", "--camera",
            cam, "--pose", "331500,6228500,2034,15,0,1", "--out", tmp_path / "p.png",
            "--truth", out,
        ]  # fmt: skip
    code, so, se = _run(args, capsys)
    suffix = Path(name).suffix
    one_line_error(code, so, se, f"{out}: {what} is JSON, not the {suffix} its name says")
    assert not out.exists()


def test_a_json_output_without_an_extension_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "result"
    args = [
        "synth", "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif", "--camera",
        SAMPLE / "camera.json", "--pose", "331500,6228500,2034,15,0,1", "--out",
        tmp_path / "p.png", "--truth", out,
    ]  # fmt: skip
    code, _, err = _run(args, capsys)
    assert code == 0, err
    assert json.loads(out.read_text())


# -- a constant DEM ------------------------------------------------------------------------


@pytest.mark.parametrize("flat", [True, False], ids=["constant", "terrain"])
def test_a_constant_dem_is_warned_of(
    flat: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A DEM whose every height is one number (a zero-filled placeholder) under relief it
    does not hold: the solve returned a z 210 m off with a std of 1.2 m and no warning. The
    real DEM gives none."""
    import numpy as np
    import rasterio

    dem = tmp_path / "dem.tif"
    shutil.copyfile(SAMPLE / "dem.tif", dem)
    if flat:
        with rasterio.open(dem, "r+") as ds:
            ds.write(np.zeros((ds.height, ds.width), np.float32), 1)
    args = ["solve", SAMPLE / f"{PHOTO}.jpg", "--ortho", SAMPLE / "ortho.tif", "--dem", dem,
            "--camera", SAMPLE / "camera.json", "--approx", SAMPLE / f"{PHOTO}.approx.json",
            "--out", tmp_path / "r.json"]  # fmt: skip
    code, out, err = _run(args, capsys)
    warned = [w for w in _warnings(out + err) if "constant DEM" in w]
    if flat:
        assert warned == [
            f"WARNING: {dem}: every height under the photo is 0 m (a constant DEM: a "
            "placeholder, a fill?); the pose and its std hold only if the ground there is "
            "that flat: give a DEM of the terrain"
        ]
        d = json.loads((tmp_path / "r.json").read_text())
        assert any("constant DEM" in w for w in d["warnings"])
    else:
        assert code == 0 and warned == []
