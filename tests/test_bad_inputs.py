"""An adversarial user: bad files, fields and options for every ``georeg`` command.

Each bad input must give exit status 2 and one line on stderr, ``georeg: error: ...``, that
names the file, field or value and what is wrong, never a traceback; no output file may be
created, and an earlier one must survive. Valid but unusual inputs (16-bit and RGBA photos,
rasters in different CRSs, a single-band 16-bit ortho with nodata) must solve, to within a
ground pixel of the truth.

Complements ``test_cli_resect.py`` / ``test_cli_solve.py`` (their cases are not repeated).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
import rasterio.errors
import rasterio.warp
import rasterio.windows
from affine import Affine
from correspondence_files import write_correspondences

from georeg.cli import main
from georeg.problems import aerial_problem
from georeg.rotation import rotation_angle_deg
from georeg.synth import load_truth_pose

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
PHOTO = "oblique45"  # the quickest of the sample photos to solve
FAST = ["--landmark-count", "40", "--quiet"]


def _run(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _assert_one_line_error(code: int, out: str, err: str, *words: str) -> str:
    """Exit 2, a single ``georeg: error:`` line containing every word, no traceback."""
    assert code == 2, (code, err)
    assert "Traceback" not in out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("georeg: error: "), line
    for w in words:
        assert w in line, (w, line)
    return line


# ---------------------------------------------------------------------------------------------
# resect: correspondence CSV, camera JSON, options


@pytest.fixture(scope="module")
def resect_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("resect")
    csv, cam = write_correspondences(
        d, aerial_problem(20, 1.0, seed=0), sigma_px=1.0, name="good.csv"
    )
    return {"dir": d, "csv": csv, "camera": cam}


_HEADER = "id,X,Y,Z,x,y,sigma_px"


@pytest.mark.parametrize(
    "content, words",
    [
        (b"", ["empty file"]),
        (_HEADER.encode() + b"\n", ["no correspondences"]),
        (b"id,X,Y,Z,x,y\nA\xe9,1,2,3,4,5\n", ["not a text CSV"]),  # Latin-1
        (bytes(range(256)) * 4, ["not a text CSV"]),  # binary
        # Semicolons and tabs are read (test_unusual_but_valid_csv); another separator is not.
        (b"id|X|Y|Z|x|y\nA|1|2|3|4|5\n", ["line 1", "header", "commas, semicolons or tabs"]),
        (b"id;X;Y;Z;x\nA;1;2;3;4\n", ["line 1", "header", "missing y (or v)", "semicolons"]),
        (b"id;X;Y;Z;x;y\nA;1,5;2;3;4;5\n", ["line 2", "'X'", "'1,5'", "decimal comma"]),
        (_HEADER.encode() + b"\nA,nan,2,3,4,5,1\n", ["line 2", "'X'", "not finite"]),
        (_HEADER.encode() + b"\nA,1,inf,3,4,5,1\n", ["line 2", "'Y'", "not finite"]),
        (_HEADER.encode() + b"\nA,1,2,1e400,4,5,1\n", ["line 2", "'Z'", "not finite"]),
        (_HEADER.encode() + b"\nA,1,2,3,4,5,0\n", ["line 2", "'sigma_px'", "> 0"]),
        (_HEADER.encode() + b"\nA,1,2,3\x00,4,5,1\n", ["line 2", "'Z'", "not a number"]),
        (b"id,X,Y,Z,x,y,x\nA,1,2,3,4,5,6\n", ["line 1", "both give"]),  # duplicate column
        (b"<html><body>oops</body></html>\n", ["line 1", "header"]),
        # Three rows pass the reader; the solver's refusal must still name the file.
        (
            (_HEADER + "\nA,0,0,0,1,1,1\nB,9,0,0,2,1,1\nC,0,9,1,1,2,1\n").encode(),
            ["at least"],
        ),
        (
            (_HEADER + "\n" + "\n".join(f"L{i},1,2,3,4,5,1" for i in range(8)) + "\n").encode(),
            ["duplicate world points"],
        ),
    ],
    ids=[
        "empty",
        "header-only",
        "latin1",
        "binary",
        "pipes",
        "semicolons-missing-column",
        "semicolons-decimal-comma",
        "nan",
        "inf",
        "1e400",
        "sigma-0",
        "nul",
        "duplicate-column",
        "html",
        "3-rows",
        "all-same-point",
    ],
)
def test_bad_correspondence_csv(
    content: bytes,
    words: list[str],
    resect_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content)
    out = tmp_path / "result.json"
    code, so, se = _run(["resect", bad, "--camera", resect_files["camera"], "--out", out], capsys)
    _assert_one_line_error(code, so, se, "bad.csv", *words)
    assert not out.exists()


@pytest.mark.parametrize(
    "transform",
    [
        lambda t: "\ufeff" + t,  # byte-order mark
        lambda t: t.replace("\n", "\n\n"),  # blank lines
        lambda t: t.replace("\n", "\r\n"),  # Windows line ends
        lambda t: t.replace(",", ", "),  # spaces after commas
        lambda t: "\n".join(ln + "," for ln in t.splitlines()) + "\n",  # trailing commas
        lambda t: t.replace(",", ";"),  # semicolons (a spreadsheet in a decimal-comma locale)
        lambda t: t.replace(",", "\t"),  # tabs
        lambda t: t.replace(",", "; "),  # semicolons and spaces
    ],
    ids=[
        "bom",
        "blank-lines",
        "crlf",
        "spaces",
        "trailing-commas",
        "semicolons",
        "tabs",
        "semicolons-spaces",
    ],
)
def test_unusual_but_valid_csv(
    transform: Any,
    resect_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    p = tmp_path / "c.csv"
    p.write_bytes(transform(resect_files["csv"].read_text()).encode("utf-8"))
    out = tmp_path / "r.json"
    code, _, err = _run(["resect", p, "--camera", resect_files["camera"], "--out", out], capsys)
    assert code == 0, err
    assert json.loads(out.read_text())["n_inliers"] == 20


_CAM = {"focal_px": 2000.0, "principal_point": [999.5, 999.5], "size": [2000, 2000]}


@pytest.mark.parametrize(
    "camera, words",
    [
        ("", ["not valid JSON"]),
        ("[1, 2, 3]", ["expected a JSON object"]),
        ({**_CAM, "focal_px": "2000"}, ["'focal_px'", "must be a number"]),
        ({**_CAM, "focal_px": True}, ["'focal_px'", "True"]),
        ({**_CAM, "focal_px": {"f": 1}}, ["'focal_px'"]),
        ({**_CAM, "focal_px": 0}, ["focal_px", "positive"]),
        ({**_CAM, "focal_px": -5}, ["focal_px", "positive"]),
        ('{"focal_px": NaN, "principal_point": [1, 1]}', ["focal_px", "nan"]),
        ({**_CAM, "size": [0, 10]}, ["size", "[0, 10]"]),
        ({**_CAM, "size": [10, 10, 3]}, ["size", "[10, 10, 3]"]),
        ({**_CAM, "size": [2000.5, 2000]}, ["size", "whole numbers"]),
        ({**_CAM, "size": "2000x2000"}, ["'size'", "2000x2000"]),
        ('{"focal_px": 2000, "principal_point": [NaN, 1]}', ["principal_point", "nan"]),
        ({**_CAM, "principal_point": "centre"}, ["'principal_point'", "centre"]),
        ({**_CAM, "distortion": [0.0, 0.0, 0.0, 0.0]}, ["distortion", "k1, k2, k3, p1, p2"]),
        ({**_CAM, "distortion": "none"}, ["'distortion'", "none"]),
        ({**_CAM, "distortion": {"k1": "0.1"}}, ["'distortion.k1'", "must be a number"]),
        ('{"focal_px": 2000, "size": [10, 10], "distortion": {"k1": NaN}}', ["k1", "finite"]),
        ({**_CAM, "distortion": {"k4": 0.1}}, ["k4"]),
        ({"size": [10, 10]}, ["focal_px"]),
        ({"focal_mm": 50, "pixel_mm": 0.01}, ["size is required"]),
        ({"focal_mm": "50", "pixel_mm": 0.01, "size": [10, 10]}, ["'focal_mm'"]),
        ({"focal_mm": 50, "pixel_mm": 0, "size": [10, 10]}, ["pixel_mm", "positive"]),
    ],
    ids=[
        "empty",
        "list",
        "focal-string",
        "focal-bool",
        "focal-object",
        "focal-0",
        "focal-negative",
        "focal-nan",
        "size-0",
        "size-3",
        "size-fraction",
        "size-string",
        "pp-nan",
        "pp-string",
        "distortion-4",
        "distortion-string",
        "distortion-string-value",
        "distortion-nan",
        "distortion-unknown",
        "no-focal",
        "metric-no-size",
        "focal-mm-string",
        "pixel-mm-0",
    ],
)
def test_bad_camera_json(
    camera: Any,
    words: list[str],
    resect_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    p = tmp_path / "badcam.json"
    p.write_text(camera if isinstance(camera, str) else json.dumps(camera))
    code, so, se = _run(["resect", resect_files["csv"], "--camera", p], capsys)
    _assert_one_line_error(code, so, se, "badcam.json", *words)


def test_binary_camera_and_approx_files(
    resect_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "binary.json"
    p.write_bytes(b"\xff\xfe\x00\x01 not json")
    code, so, se = _run(["resect", resect_files["csv"], "--camera", p], capsys)
    _assert_one_line_error(code, so, se, "binary.json", "UTF-8")
    code, so, se = _run(_solve_args(approx=p), capsys)
    _assert_one_line_error(code, so, se, "binary.json", "UTF-8")


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--sigma", "0"], ["--sigma", "> 0"]),
        (["--sigma", "nan"], ["--sigma", "nan"]),
        (["--crs", "garbage"], ["--crs", "garbage"]),
        (["--crs", "EPSG:5773"], ["--crs", "no horizontal"]),  # a vertical CRS
        (["--seed", "-1"], ["--seed", "-1"]),
        (["--confidence", "1.5"], ["--confidence", "1.5"]),
        (["--bogus"], ["--bogus"]),
    ],
    ids=["sigma-0", "sigma-nan", "crs-garbage", "crs-vertical", "seed-negative", "conf", "bogus"],
)
def test_bad_resect_options(
    extra: list[str],
    words: list[str],
    resect_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "r.json"
    out.write_text("earlier\n")
    args = ["resect", resect_files["csv"], "--camera", resect_files["camera"], "--out", out]
    code, so, se = _run(args + extra, capsys)
    _assert_one_line_error(code, so, se, *words)
    assert out.read_text() == "earlier\n"


def _rewrite_rows(src: Path, dst: Path, change: Any) -> Path:
    """``src``'s correspondence CSV with each row's fields (a list of str) passed through
    ``change``."""
    head, *rows = src.read_text().splitlines()
    dst.write_text("\n".join([head, *(",".join(change(r.split(","))) for r in rows)]) + "\n")
    return dst


def test_image_points_from_the_image_centre_are_refused(
    resect_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """x, y from the image centre with y up: a pose under the ground was written, exit 0."""
    cam = json.loads(resect_files["camera"].read_text())
    cx, cy = cam["principal_point"]
    csv = _rewrite_rows(
        resect_files["csv"],
        tmp_path / "centred.csv",
        lambda f: [*f[:4], f"{float(f[4]) - cx:.4f}", f"{cy - float(f[5]):.4f}", *f[6:]],
    )
    out = tmp_path / "R.json"
    code, so, se = _run(["resect", csv, "--camera", resect_files["camera"], "--out", out], capsys)
    _assert_one_line_error(
        code,
        so,
        se,
        "centred.csv: 12 of 20 correspondences have x, y outside the 2000 x 2000",
        "L000 at (779.6, -869.4)",
        "from the image centre, y up",
    )
    assert not out.exists()
    # One point off the image is a gross error: a warning, and the pose as before.
    csv = _rewrite_rows(
        resect_files["csv"],
        tmp_path / "one_off.csv",
        lambda f: [*f[:4], "-40.0", *f[5:]] if f[0] == "L007" else f,
    )
    code, so, se = _run(["resect", csv, "--camera", resect_files["camera"]], capsys)
    assert code == 0 and se.startswith("WARNING: ") and se.count("\n") == 1, se
    assert "1 of 20 correspondences have x, y outside" in se and "L007 at (-40.0," in se


@pytest.mark.parametrize("mirror", ["X-Y", "x-y", "y-up"])
def test_a_mirrored_frame_is_warned_of(
    resect_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], mirror: str
) -> None:
    """A mirrored frame solves, from under the ground looking up; it was written silently."""
    height = json.loads(resect_files["camera"].read_text())["size"][1]
    change = {
        "X-Y": lambda f: [f[0], f[2], f[1], *f[3:]],
        "x-y": lambda f: [*f[:4], f[5], f[4], *f[6:]],
        "y-up": lambda f: [*f[:5], f"{height - 1 - float(f[5]):.4f}", *f[6:]],
    }[mirror]
    csv = _rewrite_rows(resect_files["csv"], tmp_path / "m.csv", change)
    code, so, se = _run(["resect", csv, "--camera", resect_files["camera"]], capsys)
    assert code == 0 and se.count("\n") == 1, se
    assert se.startswith(f"WARNING: {csv}: the camera is below all 16 landmarks of its consensus")
    assert "X and Y swapped (northing first), x and y swapped, or y counted up" in se
    code, so, se = _run(["resect", resect_files["csv"], "--camera", resect_files["camera"]], capsys)
    assert code == 0 and se == ""


def test_directories_and_missing_dirs_as_files(
    resect_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv, cam = resect_files["csv"], resect_files["camera"]
    for args, words in [
        (["resect", tmp_path, "--camera", cam], ["CORRESPONDENCES", "is a directory"]),
        (["resect", csv, "--camera", tmp_path], ["--camera", "is a directory"]),
        (["resect", csv, "--camera", cam, "--out", tmp_path], ["--out", "is a directory"]),
        (
            ["resect", csv, "--camera", cam, "--out", tmp_path / "no" / "r.json"],
            ["does not exist"],
        ),
        (["resect", tmp_path / "nope.csv", "--camera", cam], ["nope.csv", "cannot read"]),
    ]:
        code, so, se = _run(args, capsys)
        _assert_one_line_error(code, so, se, str(tmp_path), *words)
    assert not (tmp_path / "no").exists()


# ---------------------------------------------------------------------------------------------
# solve: photo, rasters, approximate pose, landmarks, options


def _solve_args(
    photo: Any = None,
    ortho: Any = None,
    dem: Any = None,
    camera: Any = None,
    approx: Any = None,
    extra: list[Any] | tuple[Any, ...] = (),
    use_approx: bool = True,
) -> list[Any]:
    a = [
        "solve",
        photo or SAMPLE / f"{PHOTO}.jpg",
        "--ortho",
        ortho or SAMPLE / "ortho.tif",
        "--dem",
        dem or SAMPLE / "dem.tif",
        "--camera",
        camera or SAMPLE / "camera.json",
    ]
    if use_approx:
        a += ["--approx", approx or SAMPLE / f"{PHOTO}.approx.json"]
    # A landmark list is matched whole: --landmark-count beside it is refused.
    fast = ["--quiet"] if "--landmarks" in extra else FAST
    return a + fast + list(extra)


def _approx(**changes: Any) -> dict[str, Any]:
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    a.update(changes)
    return {k: v for k, v in a.items() if v is not _DROP}


_DROP = object()


def _dem_profile() -> tuple[np.ndarray, dict[str, Any]]:
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        return ds.read(1), dict(ds.profile)


def _photo_grey() -> np.ndarray:
    img = cv2.imread(str(SAMPLE / f"{PHOTO}.jpg"), cv2.IMREAD_COLOR)
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))


def _case_photo(case: str, tmp: Path) -> tuple[list[Any], list[str]]:
    p = tmp / "photo.jpg"
    if case == "zero-bytes":
        p.write_bytes(b"")
        return _solve_args(photo=p), ["photo.jpg", "not a readable image"]
    if case == "text-as-jpg":
        p.write_text("hello, I am not a photo\n")
        return _solve_args(photo=p), ["photo.jpg", "not a readable image"]
    if case == "directory":
        # It was click's "File '...' is a directory": now with the command that takes one.
        return _solve_args(photo=tmp), ["a folder, not a photo", "georeg flight takes a folder"]
    if case == "truncated-jpeg":  # a partial download: the first 5000 bytes
        p.write_bytes((SAMPLE / f"{PHOTO}.jpg").read_bytes()[:5000])
        return _solve_args(photo=p), ["photo.jpg", "truncated or corrupt image", "Premature end"]
    if case == "1x1":
        p = tmp / "one.png"
        cv2.imwrite(str(p), np.zeros((1, 1), np.uint8))
        return _solve_args(photo=p), ["one.png", "1x1", "too small"]
    if case == "blank":
        p = tmp / "blank.png"
        cv2.imwrite(str(p), np.full((1000, 1500), 128, np.uint8))  # the sample camera's size
        return _solve_args(photo=p), ["blank.png", "no texture", "every valid pixel is 128"]
    raise AssertionError(case)


def _case_raster(case: str, tmp: Path) -> tuple[list[Any], list[str]]:
    z, prof = _dem_profile()
    p = tmp / "raster.tif"
    if case == "png-renamed":
        cv2.imwrite(str(tmp / "x.png"), _photo_grey()[:200, :200])
        (tmp / "x.png").rename(p)
        return _solve_args(dem=p), ["raster.tif: a PNG file named .tif, not a GeoTIFF"]
    if case == "empty-tif":
        p.write_bytes(b"")
        return _solve_args(ortho=p), ["raster.tif: not a raster but an empty file (0 bytes)"]
    if case == "identity-transform":
        prof["transform"] = Affine.identity()
        with pytest.warns(rasterio.errors.NotGeoreferencedWarning):
            with rasterio.open(p, "w", **prof) as ds:
                ds.write(z, 1)
        return _solve_args(dem=p), ["raster.tif", "identity geotransform"]
    if case == "degrees-tag-on-metres":
        prof["crs"] = "EPSG:4326"  # the grid is UTM metres: the tag is wrong
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(z, 1)
        return _solve_args(dem=p), ["raster.tif", "not in degrees", "geographic"]
    if case == "dem-off-the-footprint":
        prof.update(width=20, height=20)  # a 100 m corner of the scene
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(z[:20, :20], 1)
        return _solve_args(dem=p), ["raster.tif", "footprint", "outside the raster"]
    if case in ("dem-undeclared-nodata", "dem-undeclared-float-nodata"):
        # SRTM voids (-32768) or float32's lowest, under part of the footprint, undeclared.
        value = -32768.0 if case == "dem-undeclared-nodata" else float(np.finfo(np.float32).min)
        z = z.copy()
        z[250:330, 250:330] = value
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(z, 1)
        text = "-32768" if case == "dem-undeclared-nodata" else repr(value)
        return _solve_args(dem=p), [
            "raster.tif",
            f"6400 cell(s) in the photo's region hold {text}",
            "nodata value the file does not declare",
            f"gdal_edit -a_nodata {text} ",
            f"--dem-nodata {text}",
        ]
    if case == "ortho-all-nodata":
        with rasterio.open(SAMPLE / "ortho.tif") as ds:
            op = dict(ds.profile)
        op["nodata"] = 0
        with rasterio.open(p, "w", **op) as ds:
            ds.write(np.zeros((op["count"], op["height"], op["width"]), np.uint8))
        return _solve_args(ortho=p), ["raster.tif", "no valid pixels"]
    if case == "ortho-featureless":
        with rasterio.open(SAMPLE / "ortho.tif") as ds:
            op = dict(ds.profile)
        with rasterio.open(p, "w", **op) as ds:
            ds.write(np.full((op["count"], op["height"], op["width"]), 120, np.uint8))
        return _solve_args(ortho=p), ["raster.tif", "landmarks could be selected"]
    raise AssertionError(case)


def _case_approx(case: str, tmp: Path) -> tuple[list[Any], list[str]]:
    p = tmp / "approx.json"
    bad: dict[str, tuple[Any, list[str]]] = {
        "crs-unknown": (_approx(crs="EPSG:999999"), ["'crs'", "EPSG:999999"]),
        "crs-vertical": (_approx(crs="EPSG:5773"), ["'crs'", "no horizontal"]),
        "crs-null": (_approx(crs=None), ["'crs'", "None"]),
        "x-string": (_approx(x="331460.9"), ["'x'", "must be a number"]),
        "z-bool": (_approx(z=True), ["'z'", "must be a number"]),
        "missing-heading": (_approx(heading=_DROP), ["'heading'", "required"]),
        "sigma-0": (_approx(sigma_xy_m=0), ["'sigma_xy_m'", "> 0"]),
        "sigma-string": (_approx(sigma_angle_deg="5"), ["'sigma_angle_deg'", "number"]),
        "latitude-100": (
            _approx(crs="EPSG:4326", x=21.1, y=100.0),
            ["x=21.1, y=100", "longitude, latitude"],
        ),
        # Degrees in a projected CRS: the footprint is nowhere near the rasters.
        "lonlat-in-utm": (
            _approx(x=21.1, y=-33.95),
            ["footprint", "x=21.1, y=-33.95 look like longitude and latitude", "EPSG:4326"],
        ),
        # Northing first: the message named the UTM zone 49S the swapped point fell in, and
        # the raster's extent there (x -7030287.9..-7024766.4).
        "xy-swapped": (
            _approx(x=6229319.57, y=331650.84),
            [
                "at x=6229319.6, y=331650.8 in WGS 84 / UTM zone 34S",
                "extent x 330000.0..",
                "x and y look swapped",
                "x=331650.84, y=6229319.57 is on",
            ],
        ),
        "latlon-swapped": (
            _approx(crs="EPSG:4326", x=-34.0788, y=19.169),
            ["x=-34.078800, y=19.169000 in WGS 84", "x and y look swapped", "x=19.169, y=-34.0788"],
        ),
        # A hemisphere lost (GPSLatitudeRef S dropped; a longitude's sign added).
        "latitude-sign": (
            _approx(crs="EPSG:4326", x=19.169, y=34.0788),
            [
                "x=19.169000, y=34.078800 in WGS 84",
                "the latitude's sign looks wrong",
                "x=19.169, y=-34.0788 is on the raster",
            ],
        ),  # fmt: skip
        "longitude-sign": (
            _approx(crs="EPSG:4326", x=-19.169, y=-34.0788),
            ["the longitude's sign looks wrong", "x=19.169, y=-34.0788 is on the raster"],
        ),
        "outside-the-rasters": (
            _approx(x=351650.84),
            ["footprint", "outside the raster", "check the approximate pose and its CRS"],
        ),
        "below-terrain": (_approx(z=100.0), ["camera height z=100.0", "terrain"]),
        "looking-up": (_approx(pitch=200.0), ["horizon"]),
        # a drone gimbal's pitch (-90 down) given as georeg's (0 down): 'check the pose'
        "gimbal-pitch": (_approx(pitch=-90.0), ["pitch -90", "horizon", "add 90"]),
        "list": ([], ["expected a JSON object"]),
    }
    if case in bad:
        doc, words = bad[case]
        p.write_text(json.dumps(doc))
        off = ("lonlat-in-utm", "xy-swapped", "latlon-swapped", "latitude-sign", "longitude-sign")
        off += ("outside-the-rasters",)
        named = (
            [] if case in (*off, "below-terrain", "looking-up", "gimbal-pitch") else ["approx.json"]
        )
        return _solve_args(approx=p), named + words
    if case == "zero-bytes":  # was "not valid JSON (line 1: Expecting value)"
        p.write_bytes(b"")
        return _solve_args(approx=p), ["approx.json: empty file (no JSON in it)"]
    if case == "nan":
        p.write_text(json.dumps(_approx(x=math.nan)))  # json writes NaN, which JSON lacks
        return _solve_args(approx=p), ["approx.json", "'x'", "not finite"]
    if case == "xyzhpr-letters":
        return _solve_args(extra=["--approx-xyzhpr", "a,b,c,d,e,f"], use_approx=False), [
            "--approx-xyzhpr",
            "'a'",
        ]
    if case == "xyzhpr-5":
        return _solve_args(extra=["--approx-xyzhpr", "1,2,3,4,5"], use_approx=False), [
            "--approx-xyzhpr",
            "6",
        ]
    if case == "approx-crs-garbage":
        extra = ["--approx-xyzhpr", "331460,6228459,1997,10,-4,-3", "--approx-crs", "garbage"]
        return _solve_args(extra=extra, use_approx=False), ["--approx-crs", "garbage"]
    if case == "both":
        return _solve_args(extra=["--approx-xyzhpr", "1,2,3,4,5,6"]), ["not both"]
    if case == "and-search-area":
        # The search area was ignored silently: the prior alone decided.
        area = ["--search-area", "331000,6228000,332000,6229000"]
        return _solve_args(extra=area), ["--search-area", "--approx", "not both"]
    raise AssertionError(case)


def _landmark_doc(features: list[dict[str, Any]]) -> str:
    return json.dumps({"type": "FeatureCollection", "features": features})


def _feature(ident: Any, geometry: Any) -> dict[str, Any]:
    return {"type": "Feature", "id": ident, "properties": {}, "geometry": geometry}


def _case_landmarks(case: str, tmp: Path) -> tuple[list[Any], list[str]]:
    pt = {"type": "Point", "coordinates": [331600.0, 6229000.0]}
    files: dict[str, tuple[str, str, list[str]]] = {
        "line-geometry": (
            "gcp.geojson",
            _landmark_doc([_feature("a", {"type": "LineString", "coordinates": [[0, 0], [1, 1]]})]),
            ["feature 0", "Point"],
        ),
        "null-geometry": ("gcp.geojson", _landmark_doc([_feature("a", None)]), ["Point"]),
        "string-coords": (
            "gcp.geojson",
            _landmark_doc([_feature("a", {"type": "Point", "coordinates": ["331600", "1"]})]),
            ["feature 0", "x is not a number: '331600'"],
        ),
        "bool-coords": (
            "gcp.geojson",
            _landmark_doc([_feature("a", {"type": "Point", "coordinates": [True, 1.0]})]),
            ["x is not a number: True"],
        ),
        "object-id": (
            "gcp.geojson",
            _landmark_doc([_feature({"n": 1}, pt)]),
            ["feature 0", "id must be"],
        ),
        "duplicate-ids-geojson": (
            "gcp.geojson",
            _landmark_doc([_feature("a", pt), _feature("a", pt)]),
            ["duplicate landmark id 'a'"],
        ),
        "single-feature": ("gcp.geojson", json.dumps(_feature("a", pt)), ["FeatureCollection"]),
        "nan-z": ("gcp.csv", "id,x,y,z\nA,331600,6229000,nan\n", ["line 2", "z", "not finite"]),
        "semicolons": ("gcp.csv", "id;x;y\nA;331600;6229000\n", ["line 1", "header"]),
        "short-row": ("gcp.csv", "id,x,y,z\nA,331600\n", ["line 2", "fields"]),
        "wrong-crs": (  # degrees where metres are expected: nothing lands on the DEM
            "gcp.csv",
            "id,x,y\n" + "".join(f"L{i},{21 + i / 100},-33.9\n" for i in range(10)),
            ["only 0 of 10", "CRS"],
        ),
    }
    name, text, words = files[case]
    p = tmp / name
    p.write_text(text)
    return _solve_args(extra=["--landmarks", p]), [name, *words]


def _case_options(case: str, tmp: Path) -> tuple[list[Any], list[str]]:
    if case == "crs-garbage":
        return _solve_args(extra=["--crs", "garbage"]), ["--crs", "garbage"]
    if case == "crs-vertical":
        return _solve_args(extra=["--crs", "EPSG:5773"]), ["--crs", "no horizontal"]
    if case == "seed-negative":
        return _solve_args(extra=["--seed", "-3"]), ["--seed", "-3"]
    if case == "landmark-count-2":
        return _solve_args(extra=["--landmark-count", "2"]), ["--landmark-count", "2"]
    if case == "out-directory":
        return _solve_args(extra=["--out", tmp]), ["--out", "is a directory"]
    if case == "out-missing-dir":
        return _solve_args(extra=["--out", tmp / "no" / "R.json"]), ["does not exist"]
    if case == "out-trailing-slash":
        # A folder that does not exist yet: the result was written as a file of its name.
        return _solve_args(extra=["--out", f"{tmp / 'results'}/"]), [
            "--out",
            "ends with '/', a folder",
        ]
    if case == "out-under-a-file":
        # It said 'directory ... does not exist' of the file there.
        (tmp / "results").write_text("a file\n")
        return _solve_args(extra=["--out", tmp / "results" / "R.json"]), [
            "results is a file, not a folder"
        ]
    raise AssertionError(case)


_SOLVE_CASES = (
    [
        ("photo", c)
        for c in ("zero-bytes", "text-as-jpg", "directory", "truncated-jpeg", "1x1", "blank")
    ]
    + [
        ("raster", c)
        for c in (
            "png-renamed",
            "empty-tif",
            "identity-transform",
            "degrees-tag-on-metres",
            "dem-off-the-footprint",
            "dem-undeclared-nodata",
            "dem-undeclared-float-nodata",
            "ortho-all-nodata",
            "ortho-featureless",
        )
    ]
    + [
        ("approx", c)
        for c in (
            "crs-unknown",
            "crs-vertical",
            "crs-null",
            "x-string",
            "z-bool",
            "missing-heading",
            "sigma-0",
            "sigma-string",
            "latitude-100",
            "lonlat-in-utm",
            "xy-swapped",
            "latlon-swapped",
            "latitude-sign",
            "longitude-sign",
            "outside-the-rasters",
            "below-terrain",
            "looking-up",
            "gimbal-pitch",
            "list",
            "zero-bytes",
            "nan",
            "xyzhpr-letters",
            "xyzhpr-5",
            "approx-crs-garbage",
            "both",
            "and-search-area",
        )
    ]
    + [
        ("landmarks", c)
        for c in (
            "line-geometry",
            "null-geometry",
            "string-coords",
            "bool-coords",
            "object-id",
            "duplicate-ids-geojson",
            "single-feature",
            "nan-z",
            "semicolons",
            "short-row",
            "wrong-crs",
        )
    ]
    + [
        ("options", c)
        for c in (
            "crs-garbage",
            "crs-vertical",
            "seed-negative",
            "landmark-count-2",
            "out-directory",
            "out-missing-dir",
            "out-under-a-file",
            "out-trailing-slash",
        )
    ]
)
_BUILDERS = {
    "photo": _case_photo,
    "raster": _case_raster,
    "approx": _case_approx,
    "landmarks": _case_landmarks,
    "options": _case_options,
}


@pytest.mark.parametrize("kind, case", _SOLVE_CASES, ids=[f"{k}-{c}" for k, c in _SOLVE_CASES])
def test_bad_solve_input(
    kind: str, case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args, words = _BUILDERS[kind](case, tmp_path)
    out = tmp_path / "RESULT.json"
    out.write_text("earlier result\n")
    if "--out" not in [str(a) for a in args]:
        args = args + ["--out", out]
    code, so, se = _run(args, capsys)
    _assert_one_line_error(code, so, se, *words)
    assert out.read_text() == "earlier result\n"
    assert not list(tmp_path.glob(".RESULT.json*"))  # no temporary left behind


def test_truncated_photo_is_one_line_on_the_process_stderr(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """libjpeg's own "Premature end of JPEG file" (written to file descriptor 2, past Python)
    is not printed: the error line is all."""
    args, _ = _case_photo("truncated-jpeg", tmp_path)
    capfd.readouterr()
    code = main([str(a) for a in args + ["--out", tmp_path / "R.json"]])
    cap = capfd.readouterr()
    _assert_one_line_error(code, cap.out, cap.err, "photo.jpg: truncated or corrupt image")
    assert not (tmp_path / "R.json").exists()


#: A folder that exists and in which no file can be created, whoever runs the test (root too).
UNWRITABLE = Path("/proc")


def _out_cases(tmp: Path, cam: Path, csv: Path) -> list[tuple[list[Any], str, str]]:
    """(arguments, option, output path) of every command's outputs, each in UNWRITABLE."""
    u = UNWRITABLE
    syn = ["synth", "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
           "--camera", SAMPLE / "camera.json", "--pose", "331600,6229000,2000,0,0,0"]  # fmt: skip
    refs = ["--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json"]  # fmt: skip
    return [
        (_solve_args() + ["--out", u / "R.json"], "--out", f"{u}/R.json"),
        (_solve_args() + ["--report", u / "rep"], "--report", f"{u}/rep"),
        (["resect", csv, "--camera", cam, "--out", u / "r.json"], "--out", f"{u}/r.json"),
        (syn + ["--out", u / "p.png"], "--out", f"{u}/p.png"),
        (syn + ["--out", tmp / "p.png", "--truth", u / "t.json"], "--truth", f"{u}/t.json"),
        (
            [
                "ortho",
                SAMPLE / f"{PHOTO}.jpg",
                "--dem",
                SAMPLE / "dem.tif",
                "--camera",
                SAMPLE / "camera.json",
                "--pose",
                "331600,6229000,2000,0,0,0",
                "--out",
                u / "o.tif",
            ],
            "--out",
            f"{u}/o.tif",
        ),  # fmt: skip
        (["flight", SAMPLE, *refs, "--out", u / "fl"], "--out", f"{u}/fl"),
        (
            ["flight", SAMPLE, *refs, "--out", tmp / "fl", "--ortho-dir", u / "orthos"],
            "--ortho-dir",
            f"{u}/orthos",
        ),  # fmt: skip
        (["regress", "--out", u / "rg", "--suite", "ivc", "--trials", "2"], "--out", f"{u}/rg"),
        (["demo", "--out", u / "demo"], "--out", f"{u}/demo"),
    ]


@pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="needs Linux's /proc")
def test_unwritable_outputs_are_refused_before_any_work(
    resect_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An output where no file can be created is refused at once, naming the option and the
    path, not after the whole run naming an internal temporary file."""
    import time

    from georeg._atomic import TEMP_MARK

    for args, option, path in _out_cases(tmp_path, resect_files["camera"], resect_files["csv"]):
        t0 = time.perf_counter()
        code, so, se = _run(args, capsys)
        line = _assert_one_line_error(code, so, se, f"{option} {path}: cannot create", "/proc")
        assert TEMP_MARK not in line, line
        assert time.perf_counter() - t0 < 2.0, (args, "checked only after the work")
    assert sorted(q.name for q in tmp_path.iterdir()) == []  # nothing made elsewhere either


# -- camera-check warnings: one clean line each -----------------------------------------------


@pytest.mark.parametrize(
    "change, category, words",
    [
        ({"focal_px": 420.0}, "FieldOfView", ["focal_px 420", "field of view"]),
        ({"distortion": {"k1": 2.0}}, "Distortion", ["distortion k1=2", "corner"]),
        ({"principal_point": [1200.0, 499.5]}, "PrincipalPoint", ["principal_point (1200"]),
    ],
    ids=["wide-field", "strong-distortion", "principal-point"],
)
def test_camera_warnings_are_one_clean_line(
    change: dict[str, Any],
    category: str,
    words: list[str],
    resect_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A camera check's warning is ``WARNING: <message>`` on stderr, as solve's result warnings
    read: no source path and line number, no code line, no warning class."""
    cam = json.loads((SAMPLE / "camera.json").read_text())
    cam.update(change)
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(cam))
    # resect (no size check against a photo) and solve both read the camera at once.
    for args in (
        ["resect", resect_files["csv"], "--camera", p],
        _solve_args(camera=p, photo=tmp_path / "missing.jpg"),
    ):
        _, _, err = _run(args, capsys)
        warned = [ln for ln in err.splitlines() if ln.startswith("WARNING: ")]
        assert len(warned) == 1, err
        assert all(w in warned[0] for w in ["cam.json", *words]), warned
        assert ".py:" not in err and category not in err and "read_camera(" not in err, err


# -- valid but unusual inputs -----------------------------------------------------------------


def _check_solution(out: Path) -> None:
    """Within a ground pixel (about 0.7 m for this photo) and 0.05 degrees of the truth."""
    from georeg.camera import Pose

    d = json.loads(out.read_text())
    truth = load_truth_pose(SAMPLE / f"{PHOTO}.truth.json")
    c = d["center"]
    est = Pose.from_heading_pitch_roll(
        [c["x"], c["y"], c["z"]], d["heading_deg"], d["pitch_deg"], d["roll_deg"]
    )
    assert math.hypot(c["x"] - truth.center[0], c["y"] - truth.center[1]) < 1.0
    assert rotation_angle_deg(est.R, truth.R) < 0.05


def _warp(src: Path, dst: Path, crs: str) -> None:
    with rasterio.open(src) as ds:
        tr, w, h = rasterio.warp.calculate_default_transform(
            ds.crs, crs, ds.width, ds.height, *ds.bounds
        )
        prof = dict(ds.profile)
        prof.update(crs=crs, transform=tr, width=w, height=h)
        with rasterio.open(dst, "w", **prof) as out:
            for b in range(1, ds.count + 1):
                rasterio.warp.reproject(
                    rasterio.band(ds, b),
                    rasterio.band(out, b),
                    resampling=rasterio.warp.Resampling.bilinear,
                )


def _unusual(case: str, tmp: Path) -> list[Any]:
    if case == "photo-16bit-tiff":
        p = tmp / "photo16.tif"
        cv2.imwrite(str(p), _photo_grey().astype(np.uint16) * 257)
        return _solve_args(photo=p)
    if case == "photo-rgba-png":
        img = cv2.imread(str(SAMPLE / f"{PHOTO}.jpg"), cv2.IMREAD_COLOR)
        p = tmp / "photo.png"
        cv2.imwrite(str(p), np.dstack([img, np.full(img.shape[:2], 255, np.uint8)]))
        return _solve_args(photo=p)
    if case == "dem-in-web-mercator":
        # Ortho in UTM 34S, DEM in EPSG:3857 (metres, but a different projection).
        p = tmp / "dem3857.tif"
        _warp(SAMPLE / "dem.tif", p, "EPSG:3857")
        return _solve_args(dem=p)
    if case == "dem-int16-scale-offset":
        # Heights kept as int16 decimetres above 100 m, stated by GDAL's scale/offset tags.
        z, prof = _dem_profile()
        prof.update(dtype="int16")
        p = tmp / "dem_dm.tif"
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(np.round((z - 100.0) / 0.1).astype(np.int16), 1)
            ds.scales, ds.offsets = (0.1,), (100.0,)
        return _solve_args(dem=p)
    if case == "ortho-palette":
        # The ortho as 256 colours and a colour table (GIF-like exports, old scanned maps).
        from PIL import Image

        with rasterio.open(SAMPLE / "ortho.tif") as ds:
            rgb = ds.read()
            prof = dict(ds.profile)
        im = Image.fromarray(np.ascontiguousarray(np.moveaxis(rgb, 0, -1))).quantize(256)
        table = np.asarray(im.getpalette(), dtype=int).reshape(-1, 3)
        prof.update(count=1, compress="deflate")
        del prof["photometric"]
        p = tmp / "ortho_palette.tif"
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(np.asarray(im), 1)
            ds.write_colormap(1, {i: (*map(int, c), 255) for i, c in enumerate(table)})
        return _solve_args(ortho=p)
    if case == "ortho-grey16-nodata":
        with rasterio.open(SAMPLE / "ortho.tif") as ds:
            rgb = ds.read().astype(np.float32)
            prof = dict(ds.profile)
        g16 = (rgb.mean(axis=0) * 200.0).astype(np.uint16) + 1
        g16[:300] = 0  # a nodata strip along the north edge
        prof.update(count=1, dtype="uint16", nodata=0, photometric="minisblack", compress="deflate")
        p = tmp / "ortho16.tif"
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(g16, 1)
        return _solve_args(ortho=p)
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "photo-16bit-tiff",
        "photo-rgba-png",
        "dem-in-web-mercator",
        "ortho-grey16-nodata",
        "dem-int16-scale-offset",
        "ortho-palette",
    ],
)
def test_unusual_but_valid_solve_inputs(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "R.json"
    code, _, err = _run(_unusual(case, tmp_path) + ["--out", out], capsys)
    assert code == 0, err
    _check_solution(out)


def _equivalent(case: str, tmp: Path) -> list[Any]:
    """The sample's reference rasters in another form holding the same cells."""
    if case in ("ortho-vrt-mosaic", "ortho-vrt-handwritten"):
        from georeg.flight_ortho import write_mosaic_vrt

        with rasterio.open(SAMPLE / "ortho.tif") as ds:
            prof = dict(ds.profile)
            h, w = ds.height, ds.width
            tiles = []
            for i, (r0, c0) in enumerate([(0, 0), (0, w // 2), (h // 2, 0), (h // 2, w // 2)]):
                win = rasterio.windows.Window(c0, r0, w // 2 if c0 == 0 else w - c0,
                                              h // 2 if r0 == 0 else h - r0)  # fmt: skip
                # Lossless tiles (the original is JPEG-compressed: recompressing would change it).
                prof.update(width=win.width, height=win.height, transform=ds.window_transform(win),
                            compress="deflate", photometric="rgb")  # fmt: skip
                tiles.append(tmp / f"tile{i}.tif")
                with rasterio.open(tiles[-1], "w", **prof) as out:
                    out.write(ds.read(window=win))
            if case == "ortho-vrt-mosaic":  # as georeg flight --ortho-dir writes mosaic.vrt
                vrt = write_mosaic_vrt(tmp / "mosaic.vrt", tiles)
            else:
                vrt = tmp / "hand.vrt"
                bands = []
                for b in (1, 2, 3):
                    srcs = "".join(
                        f"<SimpleSource><SourceFilename relativeToVRT='1'>{t.name}"
                        f"</SourceFilename><SourceBand>{b}</SourceBand>"
                        f"<SrcRect xOff='0' yOff='0' xSize='{ww}' ySize='{hh}'/>"
                        f"<DstRect xOff='{c0}' yOff='{r0}' xSize='{ww}' ySize='{hh}'/>"
                        "</SimpleSource>"
                        for t, (r0, c0, hh, ww) in zip(
                            tiles,
                            [
                                (0, 0, h // 2, w // 2),
                                (0, w // 2, h // 2, w - w // 2),
                                (h // 2, 0, h - h // 2, w // 2),
                                (h // 2, w // 2, h - h // 2, w - w // 2),
                            ],  # fmt: skip
                            strict=True,
                        )
                    )
                    bands.append(f"<VRTRasterBand dataType='Byte' band='{b}'>{srcs}")
                    bands.append("</VRTRasterBand>")
                vrt.write_text(
                    f"<VRTDataset rasterXSize='{w}' rasterYSize='{h}'><SRS>EPSG:32734</SRS>"
                    f"<GeoTransform>330000, 1, 0, 6230000, 0, -1</GeoTransform>{''.join(bands)}"
                    "</VRTDataset>\n"
                )
            return _solve_args(ortho=vrt)
    if case == "dem-south-up":
        z, prof = _dem_profile()
        t = prof["transform"]
        prof["transform"] = Affine(t.a, 0.0, t.c, 0.0, -t.e, t.f + t.e * z.shape[0])
        p = tmp / "dem_south.tif"
        with rasterio.open(p, "w", **prof) as ds:
            ds.write(z[::-1], 1)
        return _solve_args(dem=p)
    raise AssertionError(case)


@pytest.fixture(scope="module")
def reference_solution(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("reference") / "R.json"
    assert main([str(a) for a in _solve_args() + ["--out", out]]) == 0
    return dict(json.loads(out.read_text()))


@pytest.mark.parametrize("case", ["ortho-vrt-mosaic", "ortho-vrt-handwritten", "dem-south-up"])
def test_equivalent_rasters_solve_like_the_originals(
    case: str,
    reference_solution: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A VRT mosaic of the ortho's tiles (the flight's own mosaic.vrt, a hand-written one) and
    a south-up DEM (positive y pixel size) hold the same cells: the same pose."""
    out = tmp_path / "R.json"
    code, _, err = _run(_equivalent(case, tmp_path) + ["--out", out], capsys)
    assert code == 0, err
    d, ref = json.loads(out.read_text()), reference_solution
    for k in "xyz":
        assert abs(d["center"][k] - ref["center"][k]) < 1e-3, (k, d["center"], ref["center"])
    for k in ("heading_deg", "pitch_deg", "roll_deg"):
        assert abs(d[k] - ref[k]) < 1e-4, (k, d[k], ref[k])
    assert d["n_inliers"] == ref["n_inliers"]


# ---------------------------------------------------------------------------------------------
# synth and demo


@pytest.fixture(scope="module")
def small_camera(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("synth") / "cam.json"
    p.write_text(json.dumps({"focal_px": 145.1, "size": [150, 100]}))
    return p


def _synth_args(camera: Path, out: Path, *extra: Any, pose: str = "331600,6229000,2000,0,0,0"):
    return [
        "synth",
        "--ortho",
        SAMPLE / "ortho.tif",
        "--dem",
        SAMPLE / "dem.tif",
        "--camera",
        camera,
        "--pose",
        pose,
        "--out",
        out,
        *extra,
    ]


@pytest.mark.parametrize(
    "pose, extra, words",
    [
        ("nan,6229000,2000,0,0,0", [], ["--pose", "not finite"]),
        ("1,2,3,4,5", [], ["--pose", "6"]),
        ("331600,6229000,2000,0,0,0", ["--seed", "-1"], ["--seed", "-1"]),
        ("331600,6229000,2000,0,0,0", ["--crs", "EPSG:5773"], ["crs", "EGM96"]),
        ("0,0,2000,0,0,0", [], ["sees none of the DEM", "dem.tif"]),
    ],
    ids=["pose-nan", "pose-5", "seed-negative", "crs-vertical", "pose-off-the-map"],
)
def test_bad_synth_input_keeps_old_photo(
    pose: str,
    extra: list[str],
    words: list[str],
    small_camera: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "p.png"
    out.write_bytes(b"earlier photo")
    code, so, se = _run(_synth_args(small_camera, out, *extra, pose=pose), capsys)
    _assert_one_line_error(code, so, se, *words)
    assert out.read_bytes() == b"earlier photo"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["p.png"]


def test_undeclared_dem_nodata_is_named_by_synth_and_ortho(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """-32768 voids the DEM does not declare: synth rendered those under the photo as pits
    (100 % of pixels seen), ortho said "the requested bounds do not overlap the raster" even
    for voids beside the photo; both name the value, and with --dem-nodata ortho reads it."""
    z, prof = _dem_profile()
    dems = {}
    for name, rows, cols in [("under", slice(250, 330), slice(250, 330)),
                             ("beside", slice(0, 80), slice(0, 80))]:  # fmt: skip
        v = z.copy()
        v[rows, cols] = -32768.0
        dems[name] = tmp_path / f"voids_{name}.tif"
        with rasterio.open(dems[name], "w", **prof) as ds:
            ds.write(v, 1)
    truth = json.loads((SAMPLE / f"{PHOTO}.truth.json").read_text())["pose"]
    hpr = [truth["heading"], truth["pitch"], truth["roll"]]
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"focal_px": 145.1, "size": [150, 100]}))
    synth = ["synth", "--ortho", SAMPLE / "ortho.tif", "--dem", dems["under"], "--camera", cam,
             "--pose", ",".join(str(v) for v in [*truth["center"], *hpr]),
             "--out", tmp_path / "p.png"]  # fmt: skip
    words = ["hold -32768", "nodata value the file does not declare", "--dem-nodata -32768"]
    _assert_one_line_error(*_run(synth, capsys), "voids_under.tif", *words)
    result = tmp_path / "R.json"
    result.write_text(json.dumps({"crs": "EPSG:32734", "center": dict(zip("xyz", truth["center"],
                                  strict=True)), "heading_deg": hpr[0], "pitch_deg": hpr[1],
                                  "roll_deg": hpr[2]}))  # fmt: skip
    for name in ("under", "beside"):
        ortho = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", dems[name],
                 "--camera", SAMPLE / "camera.json", "--pose-json", result,
                 "--out", tmp_path / "o.tif"]  # fmt: skip
        _assert_one_line_error(*_run(ortho, capsys), f"voids_{name}.tif", *words)
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "o.tif").exists()
    code, _, err = _run(ortho + ["--dem-nodata", "-32768"], capsys)
    assert code == 0, err


def test_synth_missing_truth_dir_writes_no_photo(
    small_camera: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "p.png"
    truth = tmp_path / "no" / "t.json"
    code, so, se = _run(_synth_args(small_camera, out, "--truth", truth), capsys)
    _assert_one_line_error(code, so, se, str(truth), "does not exist")
    assert not out.exists()  # the photo without its truth would be a half-written result
    code, so, se = _run(_synth_args(small_camera, out, "--truth", tmp_path), capsys)
    _assert_one_line_error(code, so, se, "--truth", "is a directory")
    assert list(tmp_path.iterdir()) == []


def test_demo_names_a_broken_scene_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene"
    scene.mkdir()
    for f in ("camera.json", "ortho.tif", "dem.tif", f"{PHOTO}.jpg", f"{PHOTO}.approx.json"):
        os.symlink(SAMPLE / f, scene / f)
    (scene / f"{PHOTO}.truth.json").write_text('{"pose": {"R": "identity"}}')
    args = ["demo", "--data", scene, "--out", tmp_path / "out", "--quiet"]
    code, so, se = _run(args, capsys)
    _assert_one_line_error(code, so, se, f"{PHOTO}.truth.json", "pose")
    code, so, se = _run(["demo", "--data", SAMPLE / "camera.json"], capsys)
    _assert_one_line_error(code, so, se, "--data", "is a file")


# ---------------------------------------------------------------------------------------------
# last resort, and the real process


def test_unexpected_error_is_one_line_internal_error(
    resect_files: dict[str, Path],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import georeg.formats

    def boom(path: Any) -> Any:
        raise ZeroDivisionError("division by zero\nsecond line")

    monkeypatch.setattr(georeg.formats, "read_correspondences", boom)
    code, so, se = _run(["resect", resect_files["csv"], "--camera", resect_files["camera"]], capsys)
    assert code == 1
    assert "Traceback" not in so + se and len(se.strip().splitlines()) == 1
    assert "internal error (ZeroDivisionError: division by zero second line)" in se
    monkeypatch.setenv("GEOREG_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["resect", str(resect_files["csv"]), "--camera", str(resect_files["camera"])])


@pytest.mark.parametrize(
    "args, words",
    [
        (["resect", "{d}/nope.csv", "--camera", "{d}/cam.json"], ["nope.csv", "cannot read"]),
        (["resect", "{d}", "--camera", "{d}/cam.json"], ["is a directory"]),
        (["solve", "{d}/photo.jpg", "--ortho", "o.tif"], ["Missing option", "--dem"]),
        (["synth", "--nonsense"], ["--nonsense"]),
    ],
    ids=["missing-file", "directory", "missing-option", "unknown-option"],
)
def test_real_process_exit_status_and_stderr(
    args: list[str], words: list[str], tmp_path: Path
) -> None:
    cmd = [sys.executable, "-m", "georeg.cli", *(a.format(d=tmp_path) for a in args)]
    # A cold kernel cache, as in a fresh clone: its notice must not come before the error.
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    env.pop("NUMBA_DISABLE_JIT", None)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=tmp_path, env=env)
    _assert_one_line_error(r.returncode, r.stdout, r.stderr, *words)


def test_geotiff_photo_reads_without_libtiff_noise(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """A photo delivered as a GeoTIFF is valid; OpenCV's libtiff must not write a warning per
    unknown GeoTIFF tag to the process's stderr (it bypasses Python's sys.stderr)."""
    from georeg.pipeline import read_photo

    z, prof = _dem_profile()
    p = tmp_path / "photo.tif"
    with rasterio.open(p, "w", **prof) as ds:
        ds.write(z, 1)
    capfd.readouterr()
    img = read_photo(p)
    assert img.shape == z.shape and np.allclose(img, z)
    assert capfd.readouterr().err == ""
