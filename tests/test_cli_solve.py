"""``georeg solve`` and ``georeg demo``: RESULT.json fields, prior options, landmark files,
progress output, and one-line errors (exit 2, no traceback, no --out written)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from affine import Affine
from result_schema import read_valid

from georeg.camera import Camera
from georeg.cli import main
from georeg.features.landmarks import select_landmarks
from georeg.geo.raster import read_dem, read_ortho
from georeg.rotation import rotation_angle_deg
from georeg.synth import load_truth_pose, photo_ground_points

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
PHOTO = "oblique45"  # the quickest of the three to solve


def _files(name: str = PHOTO) -> dict[str, str]:
    return {
        "photo": str(SAMPLE / f"{name}.jpg"),
        "ortho": str(SAMPLE / "ortho.tif"),
        "dem": str(SAMPLE / "dem.tif"),
        "camera": str(SAMPLE / "camera.json"),
        "approx": str(SAMPLE / f"{name}.approx.json"),
    }


def _args(f: dict[str, str], *extra: str, approx: bool = True) -> list[str]:
    a = ["solve", f["photo"], "--ortho", f["ortho"], "--dem", f["dem"], "--camera", f["camera"]]
    if approx:
        a += ["--approx", f["approx"]]
    return a + list(extra)


def _gsd_and_truth(name: str = PHOTO) -> tuple[float, object]:
    truth = load_truth_pose(SAMPLE / f"{name}.truth.json")
    cam = Camera.from_json(SAMPLE / "camera.json")
    assert cam.size is not None
    P, ok = photo_ground_points(
        read_dem(SAMPLE / "dem.tif"),
        cam,
        truth,
        [[(cam.size[0] - 1) / 2, (cam.size[1] - 1) / 2]],
    )
    return float(np.linalg.norm(P[0] - truth.center)) / cam.f, truth


def _check_close_to_truth(d: dict, name: str = PHOTO) -> None:
    from georeg.camera import Pose

    gsd, truth = _gsd_and_truth(name)
    assert isinstance(truth, Pose)
    c = d["center"]
    est = Pose.from_heading_pitch_roll(
        np.array([c["x"], c["y"], c["z"]]), d["heading_deg"], d["pitch_deg"], d["roll_deg"]
    )
    assert math.hypot(c["x"] - truth.center[0], c["y"] - truth.center[1]) <= gsd
    assert rotation_angle_deg(est.R, truth.R) <= 0.05


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, str, str]:
    """One ``georeg solve --out`` run, shared by the field checks (capsys is per test)."""
    out = tmp_path_factory.mktemp("solve") / "RESULT.json"
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main(_args(_files(), "--out", str(out)))
    assert code == 0, err.getvalue()
    return read_valid(out), std.getvalue(), err.getvalue()


def test_solve_result_fields(solved: tuple[dict, str, str]) -> None:
    d, stdout, _ = solved
    assert d["crs"]["epsg"] == 32734
    assert set(d["center"]) == {"x", "y", "z"}
    for key in (
        "heading_deg",
        "pitch_deg",
        "roll_deg",
        "true_heading_deg",
        "omega_deg",
        "phi_deg",
        "kappa_deg",
        "rmse_px",
        "sigma0",
    ):
        assert math.isfinite(d[key]), key
    assert set(d["std"]) == {"x", "y", "z", "heading", "pitch", "roll"}
    assert all(v > 0 for v in d["std"].values())
    assert d["trials"] >= 1 and d["n_inliers"] >= 6
    # UTM 34S at 21 E: the central meridian and grid north differ by a degree near 34 S.
    assert 0.3 < (d["true_heading_deg"] - d["heading_deg"]) % 360 < 2.0
    _check_close_to_truth(d)

    recs = d["landmarks"]
    assert len(recs) == d["n_landmarks"]
    assert len({r["id"] for r in recs}) == len(recs)
    inl = [r for r in recs if r["inlier"]]
    assert len(inl) == d["n_inliers"]
    for r in recs:
        assert isinstance(r["matched"], bool) and isinstance(r["inlier"], bool)
        if r["matched"]:
            for k in ("x", "y", "z", "u_px", "v_px", "score", "sigma_px", "residual_px"):
                assert math.isfinite(r[k]), (r["id"], k)
        if not r["inlier"]:
            assert r["reason"], r["id"]
    assert all(r["residual_px"] < 2.0 for r in inl)
    assert "camera centre" in stdout and "wrote" in stdout
    assert d["local_contrast"] is False


def test_local_contrast_from_the_command_line(tmp_path: Path) -> None:
    """``--local-contrast`` reaches the solve: RESULT.json says the final fit was on local
    contrast (the default run above says it was not), and the pose is still within a GSD of
    the truth (the sample's photo and ortho share their tones, so the option costs some
    precision there, not the pose)."""
    out = tmp_path / "RESULT.json"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(_args(_files(), "--local-contrast", "--quiet", "--out", str(out)))
    assert code == 0, err.getvalue()
    d = read_valid(out)
    assert d["local_contrast"] is True
    _check_close_to_truth(d)


def test_progress_is_one_line_per_stage(solved: tuple[dict, str, str]) -> None:
    _, _, stderr = solved
    # A cold numba cache adds the one-time compile notice before the stages (test_startup.py).
    lines = [ln for ln in stderr.splitlines() if not ln.startswith("georeg: compiling")]
    assert lines and all(ln.startswith("matching round ") for ln in lines)
    assert "\r" not in stderr  # not a terminal: completed stages only, no carriage returns
    assert all(ln.endswith("landmarks") for ln in lines)


def test_approx_xyzhpr_and_quiet(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    xyzhpr = ",".join(str(a[k]) for k in ("x", "y", "z", "heading", "pitch", "roll"))
    out = tmp_path / "r.json"
    f = _files()
    code = main(_args(f, "--approx-xyzhpr", xyzhpr, "--quiet", "--out", str(out), approx=False))
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert cap.err == ""
    _check_close_to_truth(read_valid(out))


_FT_TM = (
    "+proj=tmerc +lat_0=-34 +lon_0=20.5 +k=0.9999 +x_0=200000 +y_0=0 +ellps=WGS84 "
    "+units=us-ft +no_defs"
)


@pytest.mark.parametrize(
    "crs, unit, tol", [("EPSG:4326", "°", 2e-5), (_FT_TM, " ftUS", 8.0)], ids=["degrees", "feet"]
)
def test_summary_gives_the_centre_in_the_units_of_its_crs(
    crs: str, unit: str, tol: float, capsys: pytest.CaptureFixture[str]
) -> None:
    """With ``--crs`` in degrees or US survey feet, the printed x, y are in that unit (with the
    digits a degree needs) and the std in metres, not "19.18 m (sd 1.66)"; the values are
    pyproj's of the truth."""
    from pyproj import Transformer

    _, truth = _gsd_and_truth()
    c = truth.center  # type: ignore[attr-defined]
    tx, ty = Transformer.from_crs("EPSG:32734", crs, always_xy=True).transform(c[0], c[1])
    code = main(_args(_files(), "--crs", crs, "--landmark-count", "40", "--quiet"))
    out = capsys.readouterr().out
    assert code == 0
    lines = {ln.split("=")[0].split()[-1]: ln.split("=", 1)[1] for ln in out.splitlines()[1:4]}
    for axis, want in (("x", tx), ("y", ty)):
        value, rest = lines[axis].split(unit + " (sd ")
        assert abs(float(value) - want) < tol, (axis, lines[axis], want)
        assert rest.endswith(" m)"), lines[axis]
    assert abs(float(lines["z"].split(" m (sd ")[0]) - c[2]) < 1.0, lines["z"]


def test_heights_in_feet_of_a_compound_crs_in_and_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """APPROX.json in EPSG:32734+6360 (NAVD88 height in US survey feet) with z in those feet
    solves (before: read as metres, 3.28 times too high, "no part of the photo matched");
    ``--crs EPSG:32734+6360`` writes z in ftUS (the truth's metres / (1200/3937)), and
    ``georeg ortho`` reads that RESULT.json back as the UTM one."""
    ftus = 1200.0 / 3937.0
    _, truth = _gsd_and_truth()
    c = truth.center  # type: ignore[attr-defined]
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    a.update(crs="EPSG:32734+6360", z=a["z"] / ftus)
    approx = tmp_path / "a.json"
    approx.write_text(json.dumps(a))
    f = dict(_files(), approx=str(approx))
    out = tmp_path / "R.json"
    fast = ["--landmark-count", "40", "--quiet"]
    code = main(_args(f, *fast, "--crs", "EPSG:32734+6360", "--out", str(out)))
    cap = capsys.readouterr()
    assert code == 0, cap.err
    d = json.loads(out.read_text())
    assert abs(d["center"]["z"] - c[2] / ftus) < 1.0 / ftus, (d["center"], c)
    assert abs(d["center"]["x"] - c[0]) < 1.0 and abs(d["center"]["y"] - c[1]) < 1.0
    assert " ftUS (sd " in cap.out
    # The same pose written in UTM orthorectifies to the same grid.
    utm = tmp_path / "utm.json"
    assert main(_args(_files(), *fast, "--out", str(utm))) == 0
    grids = []
    for pose_json in (out, utm):
        o = tmp_path / f"{pose_json.stem}.tif"
        ortho = ["ortho", f["photo"], "--dem", f["dem"], "--camera", f["camera"],
                 "--pose-json", str(pose_json), "--out", str(o)]  # fmt: skip
        assert main(ortho) == 0, capsys.readouterr().err
        with rasterio.open(o) as ds:
            grids.append((ds.crs.to_epsg(), ds.width, ds.height, ds.transform))
    assert grids[0] == grids[1]


def test_an_ortho_in_a_compound_crs_in_feet_takes_and_gives_heights_in_feet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The ortho in EPSG:32734+6360 (UTM, NAVD88 height in ftUS): a prior without a CRS is in
    it, z in ftUS, and the result is written in it, z and the landmarks' heights in ftUS. The
    working frame is its horizontal part, in metres. Before, the frame was the compound CRS
    itself, so z in feet was taken as metres ('no part of the photo matched'), and z in metres
    was written as feet."""
    ftus = 1200.0 / 3937.0
    _, truth = _gsd_and_truth()
    c = truth.center  # type: ignore[attr-defined]
    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        prof = dict(ds.profile, crs="EPSG:32734+6360")
        data = ds.read()
    ortho = tmp_path / "ortho_6360.tif"
    with rasterio.open(ortho, "w", **prof) as ds:
        ds.write(data)
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    xyzhpr = [a["x"], a["y"], a["z"] / ftus, a["heading"], a["pitch"], a["roll"]]
    f = dict(_files(), ortho=str(ortho))
    out = tmp_path / "R.json"
    args = ["--approx-xyzhpr", ",".join(map(str, xyzhpr)), "--landmark-count", "40", "--quiet"]
    code = main(_args(f, *args, "--out", str(out), approx=False))
    assert code == 0, capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["crs"]["name"].endswith("NAVD88 height (ftUS)")
    assert d["working_crs"]["epsg"] == 32734
    assert abs(d["center"]["z"] - c[2] / ftus) < 1.0 / ftus, (d["center"], c)
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        lm = d["landmarks"][0]
        z_m = next(ds.sample([(lm["x"], lm["y"])]))[0]
    assert abs(lm["z"] * ftus - z_m) < 2.0, (lm, z_m)


def _landmark_list(n: int = 40) -> list[tuple[str, float, float, float]]:
    _, truth = _gsd_and_truth()
    cam = Camera.from_json(SAMPLE / "camera.json")
    dem = read_dem(SAMPLE / "dem.tif")
    assert cam.size is not None
    w, h = cam.size
    uv = np.array([[u, v] for u in (100, w - 101) for v in (100, h - 101)], float)
    P, ok = photo_ground_points(dem, cam, truth, uv[[0, 1, 3, 2]])  # type: ignore[arg-type]
    assert ok.all()
    ortho = read_ortho(SAMPLE / "ortho.tif")
    lms = select_landmarks(ortho, dem, n, region=P[:, :2], chip_m=40.0, seed=1)
    assert len(lms) >= 20
    return [(f"GCP-{k}", lm.x, lm.y, lm.z) for k, lm in enumerate(lms)]


@pytest.mark.parametrize("n_inside", [0, 1, 2])
def test_too_few_usable_landmarks_in_the_right_number(
    n_inside: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Landmarks at the sample DEM's centre (usable) and 50 km off it (no height there).
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        b = ds.bounds
    cx, cy = (b.left + b.right) / 2, (b.bottom + b.top) / 2
    rows = ["id,x,y"] + [f"in{k},{cx + 10 * k},{cy}" for k in range(n_inside)]
    rows += [f"out{k},{cx + 50_000.0},{cy + 10 * k}" for k in range(3)]
    path = tmp_path / "gcp.csv"
    path.write_text("\n".join(rows) + "\n")
    code = main(_args(_files(), "--landmarks", str(path), "--quiet"))
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    verb = "is" if n_inside == 1 else "are"
    assert f"{path}: only {n_inside} of {n_inside + 3} landmarks {verb} usable" in err, err


def test_landmark_count_beside_a_landmark_list_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # It was ignored silently: the whole list is matched. Its default beside a list is fine.
    path = tmp_path / "gcp.csv"
    path.write_text("id,x,y\nA,331600,6229000\n")
    code = main(_args(_files(), "--landmarks", str(path), "--landmark-count", "40", "--quiet"))
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "--landmark-count" in err and "--landmarks every listed landmark" in err, err


# A GeoJSON in longitude, latitude (RFC 7946, QGIS's default export) or with a crs member
# (GDAL's and QGIS's for another CRS) was read as metres in the ortho's CRS: 'only 0 of 40
# landmarks are usable'.
@pytest.mark.parametrize("kind", ["csv", "geojson", "geojson-lonlat", "geojson-3857"])
def test_landmark_files(kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pyproj import Transformer

    lms = _landmark_list()
    if kind != "csv" and kind != "geojson":
        to = "EPSG:4326" if kind == "geojson-lonlat" else "EPSG:3857"
        t = Transformer.from_crs("EPSG:32734", to, always_xy=True)
        lms = [(i, *t.transform(x, y), z) for i, x, y, z in lms]
    path = tmp_path / f"gcp.{kind.split('-')[0]}"
    if kind == "csv":
        # Upper-case header, heights given for half of them (the rest from the DEM).
        rows = ["ID,X,Y,Z"] + [
            f"{i},{x:.3f},{y:.3f},{z:.3f}" if k % 2 else f"{i},{x:.3f},{y:.3f},"
            for k, (i, x, y, z) in enumerate(lms)
        ]
        path.write_text("\n".join(rows) + "\n")
    else:
        feats = [
            {
                "type": "Feature",
                "id": i,
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [x, y] + ([z] if k % 2 else [])},
            }
            for k, (i, x, y, z) in enumerate(lms)
        ]
        doc: dict[str, Any] = {"type": "FeatureCollection", "features": feats}
        if kind == "geojson-3857":
            doc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
        path.write_text(json.dumps(doc))
    out = tmp_path / "r.json"
    code = main(_args(_files(), "--landmarks", str(path), "--quiet", "--out", str(out)))
    cap = capsys.readouterr()
    assert code == 0, cap.err
    d = read_valid(out)
    assert {r["id"] for r in d["landmarks"]} == {i for i, *_ in lms}
    assert d["n_inliers"] >= 15
    _check_close_to_truth(d)


def test_too_short_a_landmark_list_asks_for_more(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Three good landmarks: the error asks for three more. It blamed their CRS, which is a
    likely cause only when some of the list was lost."""
    lms = _landmark_list()[:3]
    path = tmp_path / "gcp.csv"
    path.write_text("\n".join(["id,x,y"] + [f"{i},{x:.3f},{y:.3f}" for i, x, y, _ in lms]) + "\n")
    code = main(_args(_files(), "--landmarks", str(path), "--quiet"))
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "only 3 of 3 landmarks are usable" in err and "give 3 more" in err, err
    assert "CRS" not in err, err


def test_demo_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["demo", "--data", str(SAMPLE), "--out", str(tmp_path), "--quiet"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    for name in ("nadir", "oblique30", "oblique45"):
        d = read_valid(tmp_path / f"{name}.result.json")
        gsd, _ = _gsd_and_truth(name)
        assert d["truth_error"]["horizontal_m"] <= gsd
        assert d["truth_error"]["attitude_deg"] <= 0.05
    assert "horizontal error" in cap.out


# -- errors -----------------------------------------------------------------------------------


def _write_geotiff(path: Path, data: np.ndarray, crs: str | None, nodata: float | None) -> None:
    profile = {
        "driver": "GTiff",
        "height": data.shape[0],
        "width": data.shape[1],
        "count": 1,
        "dtype": data.dtype.name,
        "transform": Affine(5.0, 0, 330000.0, 0, -5.0, 6230000.0),
    }
    if crs is not None:
        profile["crs"] = crs
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data, 1)


def _bad_inputs(case: str, tmp: Path) -> tuple[dict[str, str], list[str], str, list[str]]:
    """Files for one failure case, extra options, the file to be named, words to expect."""
    f = _files()
    extra: list[str] = []
    if case == "ortho-not-geotiff":
        shutil.copy(SAMPLE / f"{PHOTO}.jpg", tmp / "ortho.tif")
        f["ortho"] = str(tmp / "ortho.tif")
        return f, extra, f["ortho"], ["not a", "GeoTIFF"]
    if case == "dem-no-crs":
        _write_geotiff(tmp / "dem.tif", np.full((600, 600), 300, np.float32), None, None)
        f["dem"] = str(tmp / "dem.tif")
        return f, extra, f["dem"], ["coordinate reference system"]
    if case == "photo-size":
        cam = json.loads((SAMPLE / "camera.json").read_text())
        cam["size"] = [1400, 900]
        (tmp / "camera.json").write_text(json.dumps(cam))
        f["camera"] = str(tmp / "camera.json")
        return f, extra, f["photo"], ["1500x1000", "1400x900"]
    if case == "footprint-outside":
        a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
        a["x"] += 50000.0
        (tmp / "approx.json").write_text(json.dumps(a))
        f["approx"] = str(tmp / "approx.json")
        return f, extra, "", ["footprint"]
    if case == "dem-all-nodata":
        _write_geotiff(tmp / "dem.tif", np.full((600, 600), -9999, np.float32), "EPSG:32734", -9999)
        f["dem"] = str(tmp / "dem.tif")
        return f, extra, f["dem"], ["nodata"]
    if case == "no-approx":
        return f, ["--no-approx"], "", ["approximate pose", "--approx"]
    if case == "photo-missing":
        f["photo"] = str(tmp / "nope.jpg")
        return f, extra, f["photo"], ["not found"]
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "ortho-not-geotiff",
        "dem-no-crs",
        "photo-size",
        "footprint-outside",
        "dem-all-nodata",
        "no-approx",
        "photo-missing",
    ],
)
@pytest.mark.parametrize("existing_out", [False, True], ids=["new-out", "old-out"])
def test_bad_input_one_line_error(
    case: str, existing_out: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f, extra, named, words = _bad_inputs(case, tmp_path)
    out = tmp_path / "RESULT.json"
    if existing_out:
        out.write_text("earlier result\n")
    no_approx = "--no-approx" in extra
    extra = [e for e in extra if e != "--no-approx"]
    code = main(_args(f, *extra, "--quiet", "--out", str(out), approx=not no_approx))
    cap = capsys.readouterr()
    assert code == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("georeg: error: ")
    assert "Traceback" not in cap.err + cap.out
    assert named in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    if existing_out:
        assert out.read_text() == "earlier result\n"
    else:
        assert not out.exists()
    assert not list(tmp_path.glob(".RESULT.json*"))  # no temporary left behind


def test_a_result_json_as_approx_and_files_given_to_the_wrong_option(
    solved: tuple[dict, str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An earlier RESULT.json as --approx was 'field x is required': it is read as its pose
    with the default sigmas. A camera file as --approx, an APPROX.json or RESULT.json as
    --camera were named by their missing fields ('not a recognised camera file')."""
    from georeg.approx import ApproxPose

    d, _, _ = solved
    result = tmp_path / "RESULT.json"
    result.write_text(json.dumps(d))
    a = ApproxPose.from_json(result)
    assert (a.x, a.y, a.z) == (d["center"]["x"], d["center"]["y"], d["center"]["z"])
    assert (a.heading, a.sigma_xy_m) == (d["heading_deg"], 100.0)
    out = tmp_path / "again.json"
    f = {**_files(), "approx": str(result)}
    assert main(_args(f, "--out", str(out), "--landmark-count", "40")) == 0
    assert abs(json.loads(out.read_text())["center"]["x"] - d["center"]["x"]) < 1.0
    capsys.readouterr()
    for option, given, words in [
        ("approx", _files()["camera"], "camera.json: this is a camera file, not an approximate"),
        ("camera", _files()["approx"], "approx.json: this is an APPROX.json (the approximate"),
        ("camera", str(result), "RESULT.json: this is a RESULT.json, not a camera file"),
    ]:
        code = main(_args({**_files(), option: given}, "--out", str(tmp_path / "x.json")))
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1 and words in err, err


def test_a_drone_photo_without_approx_is_posed_by_its_tags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A drone photo with GPS EXIF and DJI gimbal XMP solved by georeg flight but not by
    georeg solve ('an approximate pose is needed'): solve reads the same tags."""
    from PIL import Image
    from pyproj import CRS

    from georeg.geo.crs import transform_points, true_heading

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    crs = CRS.from_user_input(a["crs"])
    lon, lat = (float(v[0]) for v in transform_points(crs, CRS.from_epsg(4326), [a["x"]], [a["y"]]))
    yaw = float(true_heading(a["heading"], crs, a["x"], a["y"]))

    def dms(v: float) -> tuple[float, float, float]:
        d, m = int(abs(v)), int((abs(v) - int(abs(v))) * 60)
        return (float(d), float(m), round((abs(v) - d - m / 60) * 3600, 4))

    exif = Image.Exif()
    exif.get_ifd(0x8825).update({1: "S", 2: dms(lat), 3: "E", 4: dms(lon), 5: 0, 6: float(a["z"])})
    xmp = (
        '<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF '
        'xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"><rdf:Description '
        'xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/" '
        f'drone-dji:GimbalRollDegree="{a["roll"]:+.2f}" '
        f'drone-dji:GimbalPitchDegree="{a["pitch"] - 90:+.2f}" '
        f'drone-dji:GimbalYawDegree="{yaw:+.2f}"/></rdf:RDF></x:xmpmeta>'
    ).encode()
    photo = tmp_path / "DJI_0001.jpg"
    with Image.open(SAMPLE / "nadir.jpg") as im:
        im.save(photo, quality=95, exif=exif, xmp=xmp)
    out = tmp_path / "R.json"
    f = {**_files("nadir"), "photo": str(photo)}
    code = main(_args(f, "--out", str(out), "--landmark-count", "40", approx=False))
    err = capsys.readouterr().err
    assert code == 0, err
    assert "WARNING: " in err and "taken from the photo's GPS and gimbal tags" in err
    d = json.loads(out.read_text())
    assert "GPS and gimbal tags" in d["warnings"][0]
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    assert np.hypot(d["center"]["x"] - truth.center[0], d["center"]["y"] - truth.center[1]) < 1
