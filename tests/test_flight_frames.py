"""A flight over a Web Mercator orthophoto (EPSG:3857, 1.2x too large at the sample scene's
latitude): the photos are solved in the UTM zone and written in EPSG:3857, and every product
that treats the world as Cartesian is checked by its consumer or against independent truth:
the COLMAP model read by pycolmap (inlier landmarks, taken to UTM by pyproj, project onto
their pixels), Orthority's exterior parameters (in the UTM zone, its .prj saying so), the
orthophotos (in EPSG:3857, warped by GDAL onto the reference orthophoto the photos were
rendered from), and the EO CSV's omega/phi/kappa (RESULT.json's to the last digit)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from pyproj import CRS, Transformer

from georeg import flight
from georeg.sample_flight import make_sample_flight

rasterio = pytest.importorskip("rasterio")
pycolmap = pytest.importorskip("pycolmap")

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
STEMS = ("photo_000", "photo_001")


def _warp(src_path: Path, dst_path: Path, crs: str) -> None:
    """``src_path`` reprojected into ``crs`` by GDAL (rasterio), bilinear."""
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    with rasterio.open(src_path) as src:
        t, w, h = calculate_default_transform(src.crs, crs, src.width, src.height, *src.bounds)
        profile = {**src.profile, "crs": crs, "transform": t, "width": w, "height": h}
        with rasterio.open(dst_path, "w", **profile) as dst:
            for b in range(1, src.count + 1):
                reproject(rasterio.band(src, b), rasterio.band(dst, b),
                          resampling=Resampling.bilinear)  # fmt: skip


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    base = tmp_path_factory.mktemp("frames")
    f = make_sample_flight(base / "photos", len(STEMS), scale=0.5, seed=5, sample_dir=SAMPLE)
    merc = base / "ortho_3857.tif"
    _warp(Path(f["ortho"]), merc, "EPSG:3857")
    out, od = base / "out", base / "orthos"
    s = flight(base / "photos", merc, f["dem"], f["camera"], out, ortho_dir=od)
    assert s.exit_status == 0, s.photos
    results = {s: json.loads((out / f"{s}.result.json").read_text()) for s in STEMS}
    for d in results.values():
        assert CRS.from_wkt(d["crs"]["wkt"]).to_epsg() == 3857
        assert CRS.from_wkt(d["working_crs"]["wkt"]).to_epsg() == 32734
    return out, od, f, results


def test_colmap_model_projects_the_inliers_onto_their_pixels(flown):
    out, _, _, results = flown
    header = (out / "colmap" / "images.txt").read_text()
    assert "World frame: WGS 84 / UTM zone 34S (EPSG:32734)" in header
    rec = pycolmap.Reconstruction(str(out / "colmap"))
    cam = rec.cameras[1]
    by_name = {im.name: im for im in rec.images.values()}
    to_utm = Transformer.from_crs(3857, 32734, always_xy=True)
    for stem, d in results.items():
        im = by_name[f"{stem}.jpg"]
        inl = [m for m in d["landmarks"] if m.get("inlier")]
        x, y = to_utm.transform([m["x"] for m in inl], [m["y"] for m in inl])
        X = np.stack([x, y, [m["z"] for m in inl]], axis=1)
        uv = cam.img_from_cam(np.array([im.cam_from_world() * p for p in X])) - 0.5
        err = np.hypot(*(uv - [[m["u_px"], m["v_px"]] for m in inl]).T)
        # The solve's own residuals (the UTM flight's model: 0.16 px at most); ~100 px when
        # Web Mercator was taken as the Cartesian world.
        assert len(inl) > 20 and err.max() < 1.0, err.max()


def _opk_rotation(omega: float, phi: float, kappa: float) -> np.ndarray:
    """World -> camera (x right, y down, z forward) of Orthority's / PATB omega, phi, kappa,
    from their definition (docs/conventions.md): ``diag(1, -1, -1) (Rx Ry Rz).T``."""
    o, p, k = np.radians([omega, phi, kappa])
    rx = np.array([[1, 0, 0], [0, np.cos(o), -np.sin(o)], [0, np.sin(o), np.cos(o)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(k), -np.sin(k), 0], [np.sin(k), np.cos(k), 0], [0, 0, 1]])
    return np.diag([1.0, -1.0, -1.0]) @ (rx @ ry @ rz).T


def test_orthority_exterior_parameters_are_in_the_utm_zone(flown):
    """Orthority's world is Cartesian too: its exterior parameters are in the UTM zone (the
    .prj says so) and, read by their definition, project the inlier landmarks (taken to UTM
    by pyproj) onto their pixels (the intrinsics as pycolmap reads the flight's camera)."""
    out, _, _, results = flown
    prj = CRS.from_wkt((out / "orthority_ext_param.prj").read_text())
    assert prj.to_epsg() == 32734
    assert CRS.from_wkt((out / "exterior_orientations.prj").read_text()).to_epsg() == 3857
    cam = pycolmap.Reconstruction(str(out / "colmap")).cameras[1]
    to_utm = Transformer.from_crs(3857, 32734, always_xy=True)
    with open(out / "orthority_ext_param.csv") as fh:
        rows = {Path(r["filename"]).stem: r for r in csv.DictReader(fh)}
    assert set(rows) == set(STEMS)
    for stem, d in results.items():
        c = d["center"]
        x, y = to_utm.transform(c["x"], c["y"])
        r = rows[stem]
        C = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        assert np.allclose(C, [x, y, c["z"]], atol=2e-3)
        R = _opk_rotation(float(r["omega"]), float(r["phi"]), float(r["kappa"]))
        inl = [m for m in d["landmarks"] if m.get("inlier")]
        lx, ly = to_utm.transform([m["x"] for m in inl], [m["y"] for m in inl])
        X = np.stack([lx, ly, [m["z"] for m in inl]], axis=1)
        uv = cam.img_from_cam((X - C) @ R.T) - 0.5
        err = np.hypot(*(uv - [[m["u_px"], m["v_px"]] for m in inl]).T)
        # Angles to 1e-5 deg move a pixel by ~1e-4 px at this focal length.
        assert err.max() < 1.0, err.max()


def test_eo_csv_angles_are_result_json_s(flown):
    out, _, _, results = flown
    with open(out / "exterior_orientations.csv") as fh:
        rows = {Path(r["photo"]).stem: r for r in csv.DictReader(fh)}
    for stem, d in results.items():
        for col in ("omega", "phi", "kappa", "heading", "pitch", "roll"):
            assert float(rows[stem][col]) == d[f"{col}_deg"], (stem, col)


def test_orthophotos_are_in_web_mercator_and_on_the_reference_ground(flown):
    from rasterio.warp import Resampling, reproject

    _, od, f, _ = flown
    with rasterio.open(f["ortho"]) as ref_ds:
        ref = ref_ds.read().astype(np.float32)
        ref_t, ref_crs = ref_ds.transform, ref_ds.crs
    for stem in STEMS:
        with rasterio.open(od / f"{stem}.ortho.tif") as ds:
            assert CRS.from_wkt(ds.crs.to_wkt()).to_epsg() == 3857
            data, t, crs = ds.read().astype(np.float32), ds.transform, ds.crs
        warped = np.zeros((1, *ref.shape[1:]), np.float32)
        reproject(data.mean(axis=0, keepdims=True), warped, src_transform=t, src_crs=crs,
                  dst_transform=ref_t, dst_crs=ref_crs, src_nodata=0, dst_nodata=0,
                  resampling=Resampling.bilinear)  # fmt: skip
        m = warped[0] > 0
        assert m.sum() > 1000
        a, b = warped[0][m] - warped[0][m].mean(), ref.mean(axis=0)[m]
        b = b - b.mean()
        assert (a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()) > 0.9
