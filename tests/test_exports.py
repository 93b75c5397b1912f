"""COLMAP and OpenDroneMap exports (georeg/exports.py), read back by their consumers: pycolmap
for the COLMAP model; for ``gcp_list.txt`` (ODM is not installable here) an independent parser
written from ODM's documentation (https://docs.opendronemap.org/gcp/), with pyproj for the
header's CRS."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pycolmap
import pytest
from pyproj import CRS

from georeg import Camera, Distortion
from georeg.exports import odm_crs_header, write_colmap, write_odm_gcp_list
from georeg.synth import load_truth_pose

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def _result(photo: str, camera: Camera, rng: np.random.Generator) -> dict:
    """A RESULT.json (the fields the exports read) of a sample photo at its true pose, with
    ground points seen by the photo as inlier landmarks (and one outlier)."""
    truth = load_truth_pose(SAMPLE / f"{photo}.truth.json")
    crs = json.loads((SAMPLE / f"{photo}.approx.json").read_text())["crs"]
    w, h = camera.size
    uv = rng.uniform([50, 50], [w - 50, h - 50], size=(12, 2))
    rays = camera.bearings(uv) @ truth.R  # camera -> map directions
    X = truth.center + rays * rng.uniform(500.0, 1500.0, size=(12, 1))  # in front
    uv_back = truth.project(X, camera)
    h_, p_, r_ = truth.heading_pitch_roll()
    lms = [
        {"id": f"L{i:03d}", "x": x, "y": y, "z": z, "u_px": u, "v_px": v, "inlier": i != 0}
        for i, ((x, y, z), (u, v)) in enumerate(zip(X.tolist(), uv_back.tolist(), strict=True))
    ]
    c = truth.center
    return {
        "status": "ok",
        "crs": {"wkt": CRS.from_user_input(crs).to_wkt()},
        "center": {"x": c[0], "y": c[1], "z": c[2]},
        "heading_deg": h_,
        "pitch_deg": p_,
        "roll_deg": r_,
        "landmarks": lms,
    }


@pytest.mark.parametrize(
    "distortion,model",
    [
        (None, "PINHOLE"),
        (Distortion(k1=-0.05, k2=0.01, p1=1e-3, p2=-5e-4), "OPENCV"),
        (Distortion(k1=-0.05, k2=0.01, k3=0.002, p1=1e-3, p2=-5e-4), "FULL_OPENCV"),
    ],
)
def test_colmap_model_read_by_pycolmap_projects_as_georeg(tmp_path, distortion, model):
    base = Camera.from_json(SAMPLE / "camera.json")
    camera = Camera(
        focal_px=(base.fx, base.fy * 1.001),
        principal_point=(base.pp[0] + 3.25, base.pp[1] - 2.5),
        size=base.size,
        distortion=distortion,
    )
    rng = np.random.default_rng(1)
    results = [(f"{p}.jpg", _result(p, camera, rng)) for p in ("nadir", "oblique30", "oblique45")]
    write_colmap(tmp_path, results, camera)
    rec = pycolmap.Reconstruction(str(tmp_path))
    assert len(rec.images) == 3 and len(rec.cameras) == 1 and len(rec.points3D) == 0
    cam = rec.cameras[1]
    assert cam.model_name == model and (cam.width, cam.height) == tuple(camera.size)
    by_name = {im.name: im for im in rec.images.values()}
    for photo, d in results:
        im = by_name[photo]
        truth = load_truth_pose(SAMPLE / f"{Path(photo).stem}.truth.json")
        X = np.array([[m["x"], m["y"], m["z"]] for m in d["landmarks"] if m["inlier"]])
        cam_pts = np.array([im.cam_from_world() * x for x in X])
        uv_colmap = cam.img_from_cam(cam_pts) - 0.5  # COLMAP's origin: the image corner
        uv_georeg = truth.project(X, camera)
        assert np.abs(uv_colmap - uv_georeg).max() < 1e-3
        # The camera centre is georeg's, and the 2-D points are the inliers' pixels (+0.5).
        assert np.allclose(im.projection_center(), truth.center, atol=1e-6)
        pts = np.array([p.xy for p in im.points2D])
        uv = np.array([[m["u_px"], m["v_px"]] for m in d["landmarks"] if m["inlier"]])
        assert np.allclose(pts - 0.5, uv, atol=1e-9)


def parse_odm_gcp_list(path: Path) -> tuple[str, list[dict]]:
    """ODM's documented format: the first line names the projection (a PROJ string, an EPSG
    code ``EPSG:xxxx`` or ``WGS84 UTM <zone>[N|S]``); each next line is ``geo_x geo_y geo_z
    im_x im_y image_name [gcp_name] [extra1] [extra2]``, separated by tabs or spaces; lines
    starting with ``#`` and blank lines are ignored."""
    lines = path.read_text().splitlines()
    header = lines[0].strip()
    rows = []
    for line in lines[1:]:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        f = line.split()
        assert len(f) >= 6, line
        rows.append(
            {
                "geo": tuple(float(v) for v in f[:3]),
                "im": (float(f[3]), float(f[4])),
                "image": f[5],
                "name": f[6] if len(f) > 6 else None,
            }
        )
    return header, rows


def test_odm_gcp_list_has_inlier_landmarks_and_a_pyproj_crs(tmp_path):
    camera = Camera.from_json(SAMPLE / "camera.json")
    rng = np.random.default_rng(2)
    results = [(f"{p}.jpg", _result(p, camera, rng)) for p in ("nadir", "oblique45")]
    write_odm_gcp_list(tmp_path / "gcp_list.txt", results)
    header, rows = parse_odm_gcp_list(tmp_path / "gcp_list.txt")
    want = CRS.from_user_input(results[0][1]["crs"]["wkt"])
    assert CRS.from_user_input(header).equals(want)
    assert header.startswith("EPSG:")  # UTM: ODM accepts the code
    for photo, d in results:
        inl = [m for m in d["landmarks"] if m["inlier"]]
        mine = [r for r in rows if r["image"] == photo]
        assert len(mine) == len(inl) == 11
        for r, m in zip(mine, inl, strict=True):
            assert np.allclose(r["geo"], (m["x"], m["y"], m["z"]), atol=1e-9)
            assert np.allclose(r["im"], (m["u_px"], m["v_px"]), atol=1e-9)
            assert r["name"] == f"{Path(photo).stem}:{m['id']}"
    assert len({r["name"] for r in rows}) == len(rows)  # names never merge two points


def test_odm_header_of_a_crs_without_epsg_code_is_a_quiet_proj_string():
    # Orthority's NGI .prj: Lo25 as a PROJ string, with no EPSG code; as WKT and as the
    # compound CRS a DEM carries it (+ EGM2008 height), the header is its horizontal part.
    lo25 = CRS.from_proj4("+proj=tmerc +lat_0=0 +lon_0=25 +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m")
    compound = CRS.from_user_input(
        f'COMPD_CS["Lo25 + EGM2008",{lo25.to_wkt("WKT1_GDAL")},'
        'VERT_CS["EGM2008 height",VERT_DATUM["EGM2008 geoid",2005,AUTHORITY["EPSG","1027"]],'
        'UNIT["metre",1],AXIS["Up",UP]]]'
    )
    for crs in (lo25, lo25.to_wkt(), compound):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # pyproj's "lose important information" warning
            header = odm_crs_header(crs)
        assert header.startswith("+proj=tmerc"), header
        assert CRS.from_user_input(header).equals(lo25), header


def _in_web_mercator(d: dict, working: bool) -> dict:
    """A UTM RESULT.json of :func:`_result` as the solve writes it with ``--crs EPSG:3857``,
    converted independently of georeg: positions by pyproj, the heading as the true azimuth
    (pyproj's Geod) of a step along the UTM grid heading (Web Mercator's grid north is true
    north); with ``working_crs`` (the UTM zone) when ``working``."""
    from pyproj import Geod, Transformer

    utm, merc = CRS.from_user_input(d["crs"]["wkt"]), CRS.from_epsg(3857)
    to_m = Transformer.from_crs(utm, merc, always_xy=True)
    to_ll = Transformer.from_crs(utm, CRS.from_epsg(4326), always_xy=True)
    c, h = d["center"], np.radians(d["heading_deg"])
    (lo0, lo1), (la0, la1) = to_ll.transform(
        [c["x"], c["x"] + 10 * np.sin(h)], [c["y"], c["y"] + 10 * np.cos(h)]
    )
    x, y = to_m.transform(c["x"], c["y"])
    lms = []
    for m in d["landmarks"]:
        mx, my = to_m.transform(m["x"], m["y"])
        lms.append({**m, "x": float(mx), "y": float(my)})
    out = {
        **d,
        "crs": {"wkt": merc.to_wkt()},
        "center": {"x": float(x), "y": float(y), "z": c["z"]},
        "heading_deg": float(Geod(ellps="WGS84").inv(lo0, la0, lo1, la1)[0]) % 360.0,
        "landmarks": lms,
    }
    if working:
        out["working_crs"] = {"wkt": utm.to_wkt()}
    return out


@pytest.mark.parametrize("working", [True, False])
def test_colmap_model_of_a_web_mercator_flight_is_in_its_true_to_scale_frame(tmp_path, working):
    """COLMAP's world is Cartesian: a flight in Web Mercator (1.2x too large here) is
    exported in the UTM zone it was solved in, named in images.txt's header, so that its
    inlier landmarks (taken to UTM by pyproj) project through pycolmap's reading of the
    model onto their pixels; in Web Mercator they missed by ~100 px."""
    camera = Camera.from_json(SAMPLE / "camera.json")
    rng = np.random.default_rng(3)
    results = [
        (f"{p}.jpg", _in_web_mercator(_result(p, camera, rng), working))
        for p in ("nadir", "oblique30")
    ]
    write_colmap(tmp_path, results, camera)
    header = (tmp_path / "images.txt").read_text().splitlines()[:6]
    assert any("World frame: WGS 84 / UTM zone 34S (EPSG:32734)" in ln for ln in header), header
    rec = pycolmap.Reconstruction(str(tmp_path))
    cam = rec.cameras[1]
    by_name = {im.name: im for im in rec.images.values()}
    from pyproj import Transformer

    to_utm = Transformer.from_crs(3857, 32734, always_xy=True)
    for photo, d in results:
        im = by_name[photo]
        inl = [m for m in d["landmarks"] if m["inlier"]]
        x, y = to_utm.transform([m["x"] for m in inl], [m["y"] for m in inl])
        X = np.stack([x, y, [m["z"] for m in inl]], axis=1)
        uv = cam.img_from_cam(np.array([im.cam_from_world() * p for p in X])) - 0.5
        want = np.array([[m["u_px"], m["v_px"]] for m in inl])
        assert np.abs(uv - want).max() < 0.01, np.abs(uv - want).max()
