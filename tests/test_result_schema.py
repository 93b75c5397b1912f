"""One RESULT.json schema for every command (``docs/result.schema.json``), and the flight's
exterior-orientation CSVs (with their ``.prj``) and GeoJSON footprints.

Every RESULT.json written here (resect, solve, demo, flight results and failure records) is
validated with jsonschema against the schema file; the pose read back from a file is checked
against the full-precision pose (rounding moves it by less than 1e-3 of its std).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import shutil
from collections.abc import Iterator
from dataclasses import replace
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from pyproj import CRS
from result_schema import SCHEMA, assert_valid, schema_errors
from shapely.geometry import Polygon, shape

from georeg import Camera, georegister
from georeg.cli import main
from georeg.cli.ortho import pose_from_result_json
from georeg.errors import InputError
from georeg.formats import (
    COVARIANCE_ORDER,
    COVARIANCE_UNITS,
    RESULT_SCHEMA,
    created_utc,
    eo_record,
    footprints_geojson,
    georeg_result_to_dict,
    prj_path,
    read_correspondences,
    resection_to_dict,
    write_eo_csv,
    write_json,
)
from georeg.geo.crs import transform_points
from georeg.pipeline import ApproxPose, GeoregResult
from georeg.pnp.adjust import screening_bound
from georeg.pnp.resect import resect
from georeg.problems import aerial_problem
from georeg.rotation import matrix_to_rotvec, rotation_from_hpr, rotation_from_opk
from georeg.synth import load_truth_pose
from pipelines.flight import EO_CSV, FOOTPRINTS, ORTHORITY_CSV, find_jobs, run_flight

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
PHOTO = "oblique45"  # the quickest sample photo to solve
EPOCH = "1700000000"
EPOCH_UTC = "2023-11-14T22:13:20Z"


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def assert_files_recorded(d: dict[str, Any], expected: dict[str, Path]) -> None:
    """``inputs.files`` names exactly these files, with their size and SHA-256."""
    files = d["inputs"]["files"]
    assert set(files) == set(expected)
    for role, p in expected.items():
        rec = files[role]
        assert Path(rec["path"]).resolve() == Path(p).resolve(), role
        assert rec["size"] == Path(p).stat().st_size, role
        assert rec["sha256"] == sha256(p), role


def assert_pose_within(
    center: np.ndarray, R: np.ndarray, c_ref: np.ndarray, R_ref: np.ndarray, std: dict
) -> None:
    """A pose read back is within 1e-3 std of the full-precision one (per axis; the attitude
    as the rotation angle against the smallest angular std)."""
    for i, k in enumerate("xyz"):
        assert abs(center[i] - c_ref[i]) <= 1e-3 * std[k], (k, center[i] - c_ref[i], std[k])
    s_ang = min(std["heading"], std["pitch"], std["roll"])
    assert angle_deg(R, R_ref) <= 1e-3 * s_ang


def nearest_rotation(M: Any) -> np.ndarray:
    """The rotation closest to M (a rounded rotation matrix read back)."""
    u, _, vt = np.linalg.svd(np.asarray(M, dtype=float))
    return u @ vt


def angle_deg(R1: Any, R2: Any) -> float:
    """Angle of the rotation between two attitudes (well conditioned for tiny angles)."""
    D = nearest_rotation(R1) @ nearest_rotation(R2).T
    return math.degrees(float(np.linalg.norm(matrix_to_rotvec(D))))


@pytest.fixture()
def epoch(monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    return EPOCH_UTC


# -- the schema itself -----------------------------------------------------------------------------


def test_schema_file_is_draft_2020_12_and_matches_the_writer() -> None:
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    assert SCHEMA["properties"]["schema"]["const"] == RESULT_SCHEMA
    assert SCHEMA["properties"]["covariance_order"]["const"] == list(COVARIANCE_ORDER)
    assert SCHEMA["properties"]["covariance_units"]["const"] == list(COVARIANCE_UNITS)


# -- resect ----------------------------------------------------------------------------------------


def _write_problem(tmp: Path, seed: int = 21) -> tuple[Path, Path, Any]:
    prob = aerial_problem(40, 0.7, view="oblique", seed=seed)
    lines = ["id,X,Y,Z,x,y,sigma_px"]
    for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True)):
        lines.append(f"L{i:03d},{X[0]:.4f},{X[1]:.4f},{X[2]:.4f},{uv[0]:.4f},{uv[1]:.4f},1.0")
    corr = tmp / "corr.csv"
    corr.write_text("\n".join(lines) + "\n")
    cam = tmp / "camera.json"
    cam.write_text(json.dumps(prob.camera.to_dict()))
    return corr, cam, prob


def _resect(corr: Path, cam: Path, out: Path, *extra: str) -> dict[str, Any]:
    code = main(
        ["resect", str(corr), "--camera", str(cam), "--seed", "1", "--out", str(out), *extra]
    )
    assert code == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("crs", [None, "EPSG:32734"])
def test_resect_result_is_valid_and_complete(tmp_path: Path, crs: str | None) -> None:
    corr, cam, prob = _write_problem(tmp_path)
    d = _resect(corr, cam, tmp_path / "r.json", *(["--crs", crs] if crs else []))
    assert_valid(d)
    assert d["schema"] == RESULT_SCHEMA and d["command"] == "resect" and d["status"] == "ok"
    if crs is None:
        assert d["crs"] is None
    else:
        assert d["crs"]["epsg"] == 32734
        assert CRS.from_wkt(d["crs"]["wkt"]).equals(CRS.from_epsg(32734))
    assert_files_recorded(d, {"correspondences": corr, "camera": cam})
    opts = d["inputs"]["options"]
    assert opts["seed"] == 1 and opts["confidence"] == 0.99 and opts["sigma_px"] == 1.0
    assert opts["crs"] == crs
    assert not {"out_path", "quiet"} & set(opts)
    # Covariance: symmetric, its diagonal the std's squares.
    cov = np.array(d["covariance"])
    assert cov.shape == (6, 6) and np.allclose(cov, cov.T)
    std = np.array([d["std"][k] for k in d["covariance_order"]])
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), std, rtol=1e-3)
    # The rotation is the attitude's, in both angle sets.
    R = np.array(d["rotation_world_to_camera"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    hpr = rotation_from_hpr(d["heading_deg"], d["pitch_deg"], d["roll_deg"])
    opk = rotation_from_opk(d["omega_deg"], d["phi_deg"], d["kappa_deg"])
    assert angle_deg(R, hpr) < 1e-4 and angle_deg(R, opk) < 1e-4
    # Every correspondence has a residual; inliers and outliers partition them.
    ids = [f"L{i:03d}" for i in range(len(prob.world))]
    assert [r["id"] for r in d["residuals"]] == ids
    assert sorted(d["inliers"] + d["outliers"]) == ids
    assert d["n_inliers"] == len(d["inliers"]) == sum(r["inlier"] for r in d["residuals"])
    assert set(d["outliers"]) == {f"L{i:03d}" for i in np.nonzero(~prob.inlier)[0]}


def test_resect_round_trip_moves_the_pose_less_than_1e3_std(tmp_path: Path) -> None:
    corr, cam, _ = _write_problem(tmp_path)
    out = tmp_path / "r.json"
    d = _resect(corr, cam, out, "--crs", "EPSG:32734")
    # The same solve in the library, at full precision.
    c = read_correspondences(corr)
    res = resect(
        c.world, c.image, Camera.from_json(cam), sigma_px=c.sigma_px, confidence=0.99, seed=1
    )
    full = resection_to_dict(res, c.ids, crs="EPSG:32734", rounding=False)
    assert full["center"] != d["center"]  # the file is rounded ...
    pose, crs = pose_from_result_json(out)  # ... and reads back to the same pose
    assert crs.equals(CRS.from_epsg(32734))
    assert_pose_within(pose.center, pose.R, res.pose.center, res.pose.R, res.std)
    R_file = nearest_rotation(d["rotation_world_to_camera"])
    assert_pose_within(pose.center, R_file, res.pose.center, res.pose.R, res.std)
    # Rounded, but never coarser than a millimetre.
    for k in "xyz":
        assert abs(d["center"][k] - full["center"][k]) <= 0.5e-3


def test_same_seed_gives_byte_identical_results(tmp_path: Path, epoch: str) -> None:
    corr, cam, _ = _write_problem(tmp_path)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    _resect(corr, cam, a)
    _resect(corr, cam, b)
    assert a.read_bytes() == b.read_bytes()
    assert json.loads(a.read_text())["created_utc"] == epoch


def test_created_utc_is_the_clock_without_source_date_epoch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    corr, cam, _ = _write_problem(tmp_path)
    before = datetime.now(UTC).replace(microsecond=0)
    d = _resect(corr, cam, tmp_path / "r.json")
    after = datetime.now(UTC)
    t = datetime.strptime(d["created_utc"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    assert before <= t <= after + timedelta(seconds=1)


@pytest.mark.parametrize("value", ["yesterday", "1.5", "-1", "99999999999999999999"])
def test_malformed_source_date_epoch_is_an_input_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(InputError, match="SOURCE_DATE_EPOCH"):
        created_utc()
    corr, cam, _ = _write_problem(tmp_path)
    out = tmp_path / "r.json"
    code = main(["resect", str(corr), "--camera", str(cam), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "SOURCE_DATE_EPOCH" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_schema_rejects_what_the_old_and_broken_files_had(tmp_path: Path) -> None:
    corr, cam, _ = _write_problem(tmp_path)
    good = _resect(corr, cam, tmp_path / "r.json", "--crs", "EPSG:32734")
    assert_valid(good)

    def broken(**change: Any) -> dict[str, Any]:
        d = json.loads(json.dumps(good))
        for k, v in change.items():
            if v is None:
                del d[k]
            else:
                d[k] = v
        return d

    cases = {
        "crs as a string (georeg 0.1 resect)": broken(crs="EPSG:32734"),
        "no covariance": broken(covariance=None),
        "5x6 covariance": broken(covariance=good["covariance"][:5]),
        "other schema version": broken(schema="georeg-result/1"),
        "unknown command": broken(command="warp"),
        "unknown field": broken(extra_field=1),
        "failed status from resect": broken(status="failed", error="x"),
        "solve-only field in resect": broken(landmarks=[]),
        "heading 360": broken(heading_deg=360.0),
        "negative std": broken(std={**good["std"], "x": -1.0}),
        "no inputs": broken(inputs=None),
        "bad sha256": broken(
            inputs={
                "files": {"camera": {"path": "c.json", "size": 1, "sha256": "abc"}},
                "options": {},
            }
        ),
        "local time stamp": broken(created_utc="2024-01-01T12:00:00+02:00"),
    }
    for what, d in cases.items():
        assert schema_errors(d), what


# -- solve -----------------------------------------------------------------------------------------


def _sample(name: str = PHOTO) -> dict[str, Path]:
    return {
        "photo": SAMPLE / f"{name}.jpg",
        "ortho": SAMPLE / "ortho.tif",
        "dem": SAMPLE / "dem.tif",
        "camera": SAMPLE / "camera.json",
        "approx": SAMPLE / f"{name}.approx.json",
    }


def _solve_args(out: Path) -> list[str]:
    f = _sample()
    return [
        "solve",
        str(f["photo"]),
        "--ortho",
        str(f["ortho"]),
        "--dem",
        str(f["dem"]),
        "--camera",
        str(f["camera"]),
        "--approx",
        str(f["approx"]),
        "--quiet",
        "--out",
        str(out),
    ]


@pytest.fixture(scope="module")
def solve_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One ``georeg solve --out`` run with SOURCE_DATE_EPOCH set."""
    out = tmp_path_factory.mktemp("solve") / "RESULT.json"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOURCE_DATE_EPOCH", EPOCH)
        err = io.StringIO()
        with _redirect(err):
            code = main(_solve_args(out))
    assert code == 0, err.getvalue()
    return out


@pytest.fixture(scope="module")
def lib_result() -> GeoregResult:
    """The same solve in the library (the CLI's defaults), at full precision."""
    f = _sample()
    return georegister(
        f["photo"],
        f["ortho"],
        f["dem"],
        Camera.from_json(f["camera"]),
        ApproxPose.from_json(f["approx"]),
        seed=0,
    )


@contextlib.contextmanager
def _redirect(buf: io.StringIO) -> Iterator[None]:
    """stdout and stderr into one buffer (capsys is per test, the fixture is per module)."""
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        yield


def test_solve_result_is_valid_and_has_what_resect_has(solve_file: Path) -> None:
    d = json.loads(solve_file.read_text())
    assert_valid(d)
    assert d["command"] == "solve" and d["created_utc"] == EPOCH_UTC
    assert d["crs"]["epsg"] == 32734 and d["working_crs"]["epsg"] == 32734
    assert d["covariance_frame"] == "crs"
    assert_files_recorded(d, _sample())
    opts = d["inputs"]["options"]
    assert opts["seed"] == 0 and opts["landmark_count"] == 150 and opts["prediction"] == "render"
    assert not {"out_path", "quiet"} & set(opts)
    # What solve used to lack: covariance, rotation, residuals, inlier ids.
    cov = np.array(d["covariance"])
    assert cov.shape == (6, 6) and np.allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    std = np.array([d["std"][k] for k in COVARIANCE_ORDER])
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), std, rtol=1e-3)
    R = np.array(d["rotation_world_to_camera"])
    hpr = rotation_from_hpr(d["heading_deg"], d["pitch_deg"], d["roll_deg"])
    assert angle_deg(R, hpr) < 1e-4
    matched = [r for r in d["landmarks"] if r["matched"]]
    assert [r["id"] for r in d["residuals"]] == [r["id"] for r in matched]
    assert d["inliers"] == [r["id"] for r in matched if r["inlier"]]
    assert d["outliers"] == [r["id"] for r in matched if not r["inlier"]]
    assert len(d["inliers"]) == d["n_inliers"] >= 6
    by_id = {r["id"]: r for r in d["residuals"]}
    for r in matched:
        res = by_id[r["id"]]
        assert res["inlier"] == r["inlier"]
        assert abs(math.hypot(res["du_px"], res["dv_px"]) - r["residual_px"]) < 2e-4
    inl = np.array([[by_id[i]["du_px"], by_id[i]["dv_px"]] for i in d["inliers"]])
    assert abs(float(np.sqrt(np.mean(np.sum(inl**2, axis=1)))) - d["rmse_px"]) < 1e-3
    assert all(by_id[i]["mahalanobis"] < 5.0 for i in d["inliers"])


def test_points_the_adjustment_set_aside_are_outliers_with_their_reason(
    lib_result: GeoregResult,
) -> None:
    """A match in RANSAC/LD's consensus that the adjustment's screening set aside is listed
    as an outlier everywhere (``inliers``, ``n_inliers``, its landmark record), with the
    screening's reason, not the consensus gate's. The sample's nadir solve sets some aside
    (the screening itself is tested in tests/pnp/test_adjust.py)."""
    from georeg.pipeline.result import screened_consensus

    res, adj = lib_result.resection, lib_result.adjustment
    assert adj is not None
    aside = res.extra["set_aside"]
    assert len(aside) == int((~adj.inliers).sum()) >= 1
    # The consensus before the screening, folded again, gives the result's.
    gate = np.asarray(res.inliers, dtype=bool).copy()
    gate[list(aside)] = True
    before = replace(res, inliers=gate, extra={})
    again = screened_consensus(before, adj)
    np.testing.assert_array_equal(again.inliers, res.inliers)
    assert again.extra["set_aside"] == aside
    assert screened_consensus(before, replace(adj, inliers=np.ones_like(adj.inliers))) is before
    d = georeg_result_to_dict(lib_result, camera=Camera.from_json(_sample()["camera"]))
    assert_valid(d)
    ids = [m.landmark_id for m in lib_result.matches if m.ok]
    assert d["n_inliers"] == int(adj.inliers.sum()) == len(d["inliers"])
    records = {x["id"]: x for x in d["landmarks"]}
    for i, dist in aside.items():
        assert ids[i] in d["outliers"] and ids[i] not in d["inliers"]
        rec = records[ids[i]]
        assert rec["matched"] and not rec["inlier"]
        want = f"set aside by the adjustment's screening: distance {dist:.1f} robust sigma"
        assert rec["reason"] == want
        assert dist > screening_bound(3.0)
    for i in np.nonzero(~gate)[0]:
        assert records[ids[i]]["reason"].startswith("gross error: Mahalanobis distance")


def test_solve_round_trip_moves_the_pose_less_than_1e3_std(
    solve_file: Path, lib_result: GeoregResult
) -> None:
    r = lib_result
    R_ref = rotation_from_hpr(r.heading_deg, r.pitch_deg, r.roll_deg)
    pose, crs = pose_from_result_json(solve_file)
    assert crs.equals(r.crs)
    assert_pose_within(pose.center, pose.R, r.center, R_ref, r.std)
    # The library's own writer, rounded against full precision.
    cam = Camera.from_json(SAMPLE / "camera.json")
    full = georeg_result_to_dict(r, camera=cam, rounding=False)
    rounded = georeg_result_to_dict(r, camera=cam)
    assert_valid(rounded)
    c = np.array([rounded["center"][k] for k in "xyz"])
    assert c.tolist() != [full["center"][k] for k in "xyz"]
    R = rotation_from_hpr(rounded["heading_deg"], rounded["pitch_deg"], rounded["roll_deg"])
    assert_pose_within(c, R, r.center, R_ref, r.std)
    assert_pose_within(
        c, nearest_rotation(rounded["rotation_world_to_camera"]), r.center, R_ref, r.std
    )
    assert rounded["covariance"] == full["covariance"]  # kept at full precision


def test_solve_same_seed_byte_identical(solve_file: Path, tmp_path: Path, epoch: str) -> None:
    again = tmp_path / "RESULT.json"
    err = io.StringIO()
    with _redirect(err):
        code = main(_solve_args(again))
    assert code == 0, err.getvalue()
    # Same inputs, options and SOURCE_DATE_EPOCH: the same bytes (paths are as given).
    assert again.read_bytes() == solve_file.read_bytes()


def test_solve_checks_source_date_epoch_before_solving(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "soon")
    out = tmp_path / "RESULT.json"
    assert main(_solve_args(out)) == 2
    cap = capsys.readouterr()
    assert "SOURCE_DATE_EPOCH" in cap.err and "landmarks" not in cap.out
    assert not out.exists()


def test_solve_in_another_crs_says_which_frame_the_covariance_is_in(
    lib_result: GeoregResult,
) -> None:
    from georeg.pipeline import transfer_pose

    r = lib_result
    utm33 = CRS.from_epsg(32733)
    c, hpr = transfer_pose(r.center, (r.heading_deg, r.pitch_deg, r.roll_deg), r.crs, utm33)
    moved = replace(r, crs=utm33, center=c, heading_deg=hpr[0], pitch_deg=hpr[1], roll_deg=hpr[2])
    d = georeg_result_to_dict(moved, camera=Camera.from_json(SAMPLE / "camera.json"))
    assert_valid(d)
    assert d["crs"]["epsg"] == 32733 and d["working_crs"]["epsg"] == 32734
    assert d["covariance_frame"] == "working_crs"
    # Landmarks are written in the output CRS.
    lm = next(x for x in d["landmarks"] if x["matched"])
    m = next(m for m in r.matches if m.landmark_id == lm["id"])
    x, y = transform_points(r.working_crs, utm33, [m.xyz[0]], [m.xyz[1]])
    assert abs(lm["x"] - x[0]) < 1e-3 and abs(lm["y"] - y[0]) < 1e-3


# -- demo ------------------------------------------------------------------------------------------


def test_demo_results_are_valid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene"
    scene.mkdir()
    for n in (
        "camera.json",
        "ortho.tif",
        "dem.tif",
        *(f"{PHOTO}.{e}" for e in ("jpg", "approx.json", "truth.json")),
    ):
        shutil.copy(SAMPLE / n, scene / n)
    out = tmp_path / "out"
    code = main(["demo", "--data", str(scene), "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    results = sorted(out.glob("*.result.json"))
    assert [p.name for p in results] == [f"{PHOTO}.result.json"]
    d = json.loads(results[0].read_text())
    assert_valid(d)
    assert d["command"] == "demo" and d["truth_error"]["attitude_deg"] < 0.05
    assert_files_recorded(d, {k: scene / p.name for k, p in _sample().items()})
    assert d["inputs"]["options"] == {"seed": 0, "ortho_sigma": 0.0, "dem_sigma": 0.0}


# -- flight ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict[str, Any]]]:
    """A flight of one solvable photo and one whose approximate pose is broken."""
    tmp = tmp_path_factory.mktemp("flight")
    photos = tmp / "photos"
    photos.mkdir()
    shutil.copy(SAMPLE / f"{PHOTO}.jpg", photos / f"{PHOTO}.jpg")
    shutil.copy(SAMPLE / f"{PHOTO}.approx.json", photos / f"{PHOTO}.approx.json")
    shutil.copy(SAMPLE / f"{PHOTO}.jpg", photos / "broken.jpg")
    (photos / "broken.approx.json").write_text('{"crs": "EPSG:32734", "x": 1}\n')
    out = tmp / "out"
    (out).mkdir()
    (out / "broken.result.json").write_text("an earlier run's result\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOURCE_DATE_EPOCH", EPOCH)
        rows = run_flight(
            find_jobs(photos, None, None, seed=0),
            SAMPLE / "ortho.tif",
            SAMPLE / "dem.tif",
            Camera.from_json(SAMPLE / "camera.json"),
            out,
            camera_path=SAMPLE / "camera.json",
        )
    return photos, out, rows


def test_flight_results_and_failure_records_are_valid(
    flight: tuple[Path, Path, list[dict[str, Any]]],
) -> None:
    photos, out, rows = flight
    assert {r["photo"]: r["status"] for r in rows} == {f"{PHOTO}.jpg": "ok", "broken.jpg": "failed"}
    ok = json.loads((out / f"{PHOTO}.result.json").read_text())
    failed = json.loads((out / "broken.result.json").read_text())
    assert_valid(ok)
    assert_valid(failed)
    assert ok["command"] == failed["command"] == "flight"
    assert ok["status"] == "ok" and failed["status"] == "failed"
    assert "'y' is required" in failed["error"]
    base = {k: v for k, v in _sample().items() if k not in ("photo", "approx")}
    assert_files_recorded(
        ok, {**base, "photo": photos / f"{PHOTO}.jpg", "approx": photos / f"{PHOTO}.approx.json"}
    )
    assert_files_recorded(
        failed, {**base, "photo": photos / "broken.jpg", "approx": photos / "broken.approx.json"}
    )
    # Seeds follow the photos' file-name order: broken.jpg, then oblique45.jpg.
    assert failed["inputs"]["options"] == {"seed": 0} and ok["inputs"]["options"] == {"seed": 1}


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_eo_csv_names_its_crs_in_a_prj(flight: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    _, out, _ = flight
    ok = json.loads((out / f"{PHOTO}.result.json").read_text())
    table = {r["photo"]: r for r in _read_csv(out / EO_CSV)}
    assert table["broken.jpg"]["status"] == "failed" and table["broken.jpg"]["reason"]
    prj = prj_path(out / EO_CSV)
    assert prj == out / "exterior_orientations.prj"
    crs = CRS.from_wkt(prj.read_text())
    assert crs.equals(CRS.from_wkt(ok["crs"]["wkt"])) and crs.to_epsg() == 32734
    row = table[f"{PHOTO}.jpg"]
    for k in "xyz":
        assert abs(float(row[k]) - ok["center"][k]) <= 1e-3 * ok["std"][k]
    R = rotation_from_opk(float(row["omega"]), float(row["phi"]), float(row["kappa"]))
    R_ok = np.array(ok["rotation_world_to_camera"])
    assert angle_deg(R, R_ok) <= 1e-3 * min(ok["std"][k] for k in ("heading", "pitch", "roll"))
    # In that CRS the camera is where the truth is (to about a GSD).
    truth = load_truth_pose(SAMPLE / f"{PHOTO}.truth.json")
    assert math.hypot(float(row["x"]) - truth.center[0], float(row["y"]) - truth.center[1]) < 1.5
    assert not list(out.glob(".*"))  # no temporary files left


def _orthority_read(path: Path) -> tuple[dict[str, dict[str, Any]], CRS]:
    """Orthority's CsvReader contract (orthority.param_io, docs "CSV exterior parameters"):
    sniffed dialect among , ; : space tab, a header row, lower-cased field names with
    ``filename`` and x, y, z and omega, phi, kappa (degrees), every known field converted to
    float, and the CRS from ``<stem>.prj``, which must be projected."""
    text = path.read_text()
    sample = text[:10000]
    sniffer = csv.Sniffer()
    dialect = sniffer.sniff(sample, delimiters=",;: \t")
    assert dialect.delimiter == ","
    assert sniffer.has_header(sample)
    reader = csv.reader(text.splitlines(), dialect=dialect)
    header = [h.strip().lower() for h in next(reader)]
    assert {"filename", "x", "y", "z", "omega", "phi", "kappa"} <= set(header)
    numeric = {"x", "y", "z", "omega", "phi", "kappa", "roll", "pitch", "yaw"}
    params = {}
    for row in reader:
        rec = dict(zip(header, row, strict=True))
        vals = {k: float(v) for k, v in rec.items() if k in numeric}
        params[Path(rec["filename"]).name] = {
            "xyz": (vals["x"], vals["y"], vals["z"]),
            "opk": tuple(math.radians(vals[k]) for k in ("omega", "phi", "kappa")),
        }
    crs = CRS.from_user_input(path.with_suffix(".prj").read_text())
    assert crs.is_projected
    return params, crs


def test_orthority_csv_reads_as_orthority_reads_it(
    flight: tuple[Path, Path, list[dict[str, Any]]],
) -> None:
    _, out, _ = flight
    path = out / ORTHORITY_CSV
    assert path.read_text().splitlines()[0] == "filename,x,y,z,omega,phi,kappa"
    params, crs = _orthority_read(path)
    assert set(params) == {f"{PHOTO}.jpg"}  # failed photos are left out
    assert crs.to_epsg() == 32734
    row = {r["photo"]: r for r in _read_csv(out / EO_CSV)}[f"{PHOTO}.jpg"]
    p = params[f"{PHOTO}.jpg"]
    assert p["xyz"] == tuple(float(row[k]) for k in "xyz")
    assert p["opk"] == pytest.approx(
        tuple(math.radians(float(row[k])) for k in ("omega", "phi", "kappa")), abs=1e-12
    )


def test_footprints_are_counter_clockwise_lon_lat(
    flight: tuple[Path, Path, list[dict[str, Any]]], lib_result: GeoregResult
) -> None:
    _, out, _ = flight
    gj = json.loads((out / FOOTPRINTS).read_text())
    assert "crs" not in gj  # RFC 7946: WGS 84 longitude, latitude
    polys = [f for f in gj["features"] if f["geometry"]["type"] == "Polygon"]
    assert [f["properties"]["photo"] for f in polys] == [f"{PHOTO}.jpg"]
    for f in polys:
        g = shape(f["geometry"])
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and g.is_valid
        # No vertex repeats but the closing one (each image corner once).
        assert len({tuple(p) for p in ring[:-1]}) == len(ring) - 1
        assert g.exterior.is_ccw  # RFC 7946 section 3.1.6
        lon, lat = g.centroid.x, g.centroid.y
        assert 18 < lon < 24 and -35 < lat < -33
    # Whatever the order of the pipeline's polygon, the written ring is counter-clockwise,
    # and it is the footprint: the same area as the polygon in UTM.
    r = lib_result
    for fp in (r.footprint, r.footprint[::-1]):
        feats = footprints_geojson([("p.jpg", replace(r, footprint=fp))])["features"]
        poly = shape(next(f for f in feats if f["properties"]["kind"] == "footprint")["geometry"])
        assert poly.exterior.is_ccw
        x, y = transform_points(CRS.from_epsg(4326), r.crs, *np.array(poly.exterior.coords).T)
        utm = shape({"type": "Polygon", "coordinates": [np.column_stack([x, y]).tolist()]})
        assert utm.area == pytest.approx(Polygon(fp).area, rel=1e-6)


def test_eo_record_transfers_a_photo_solved_in_another_crs(lib_result: GeoregResult) -> None:
    r = lib_result
    utm33 = CRS.from_epsg(32733)
    row = eo_record("p.jpg", r, crs=utm33)
    x, y = transform_points(r.crs, utm33, [r.center[0]], [r.center[1]])
    assert abs(row["x"] - x[0]) < 1e-3 and abs(row["y"] - y[0]) < 1e-3
    assert row["z"] == pytest.approx(r.center[2], abs=1e-3)
    # Same attitude relative to true north; the grid heading moves by the convergences.
    assert row["true_heading"] == pytest.approx(r.true_heading_deg, abs=1e-4)
    assert abs(row["heading"] - r.heading_deg) > 0.5
    assert row["std_x"] == pytest.approx(r.std["x"], rel=1e-3)


# -- writers and the reader ----------------------------------------------------------------------


def test_csv_and_prj_are_written_together_and_a_stale_prj_is_removed(tmp_path: Path) -> None:
    path = tmp_path / "eo.csv"
    ok = {"photo": "a.jpg", "status": "ok", "x": 1.0, "y": 2.0, "z": 3.0}
    write_eo_csv(path, [ok], CRS.from_epsg(32734))
    assert CRS.from_wkt((tmp_path / "eo.prj").read_text()).to_epsg() == 32734
    write_eo_csv(path, [{"photo": "a.jpg", "status": "failed", "reason": "r"}], None)
    assert not (tmp_path / "eo.prj").exists()
    assert _read_csv(path)[0]["status"] == "failed"
    with pytest.raises(InputError, match="does not exist"):
        write_eo_csv(tmp_path / "nope" / "eo.csv", [ok], CRS.from_epsg(32734))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eo.csv"]


def test_pose_reader_refuses_unknown_schema_failed_records_and_no_crs(
    tmp_path: Path, solve_file: Path
) -> None:
    d = json.loads(solve_file.read_text())
    p = tmp_path / "r.json"
    write_json(p, {**d, "schema": "georeg-result/9"})
    with pytest.raises(InputError, match="schema 'georeg-result/9'.*georeg-result/2"):
        pose_from_result_json(p)
    write_json(
        p,
        {k: d[k] for k in ("schema", "command", "inputs")}
        | {"status": "failed", "error": "no consensus"},
    )
    with pytest.raises(InputError, match="failed result.*no consensus"):
        pose_from_result_json(p)
    write_json(p, {**d, "crs": None})
    with pytest.raises(InputError, match="'crs' is null"):
        pose_from_result_json(p)
    # A file of georeg 0.1 (no schema field, crs a string) still reads.
    old = {k: d[k] for k in ("center", "heading_deg", "pitch_deg", "roll_deg")}
    write_json(p, {**old, "crs": "EPSG:32734"})
    pose, crs = pose_from_result_json(p)
    assert crs.to_epsg() == 32734
    np.testing.assert_allclose(pose.center, [d["center"][k] for k in "xyz"])
