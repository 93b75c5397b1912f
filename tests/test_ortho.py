"""Orthorectification: a rendered photo, orthorectified with its true pose, gives back the
reference orthophoto it was rendered from (same grid, no shift); nodata exactly outside the
photo's footprint and in the terrain's shadow; GeoTIFF and CLI round trips.

Truth is independent of :mod:`georeg.ortho`: the photos come from :func:`render_photo` (rays
cast from the camera into the DEM), the comparison ortho is the bundled one sampled at the output
cell centres, the footprint is the polygon of border rays cast into the DEM, and the terrain
shadow of the occlusion test is computed by hand for a straight wall.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine
from click.testing import CliRunner
from pyproj import CRS
from skimage.measure import points_in_poly

from georeg.camera import Camera, Pose
from georeg.cli.ortho import ortho_command
from georeg.errors import InputError
from georeg.geo.crs import crs_to_dict
from georeg.geo.raster import Raster, read_dem, read_ortho
from georeg.ortho import (
    OrthoImage,
    orthorectify,
    orthorectify_to_file,
    photo_gsd,
    write_orthophoto,
)
from georeg.synth import load_truth_pose, photo_ground_points, render_photo

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"


@pytest.fixture(scope="module")
def scene() -> tuple[Raster, Raster, Camera]:
    return read_ortho(SAMPLE / "ortho.tif"), read_dem(SAMPLE / "dem.tif"), _camera()


def _camera() -> Camera:
    return Camera.from_json(SAMPLE / "camera.json")


@pytest.fixture(scope="module")
def rendered(scene: tuple[Raster, Raster, Camera]) -> dict[str, tuple[np.ndarray, Pose]]:
    ortho, dem, camera = scene
    out = {}
    for name in ("nadir", "oblique30"):
        pose = load_truth_pose(SAMPLE / f"{name}.truth.json")
        img, valid = render_photo(ortho, dem, camera, pose)
        assert valid.all()
        out[name] = (img, pose)
    return out


def _cell_centres(o: OrthoImage) -> tuple[np.ndarray, np.ndarray]:
    h, w = o.shape
    c, r = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x, y = o.transform * (c, r)
    return np.asarray(x), np.asarray(y)


def _dft_size(n: int) -> int:
    """Largest even m <= n that OpenCV's DFT uses as is: cv2.phaseCorrelate reports a spurious
    half-pixel shift, even for identical images, when it has to pad to another size."""
    m = n - (n % 2)
    while m > 2 and (cv2.getOptimalDFTSize(m) != m or m % 2):
        m -= 2
    return m


def _compare(o: OrthoImage, ref: Raster) -> tuple[float, tuple[float, float]]:
    """NCC and phase-correlation shift (output cells) between the ortho and the reference
    sampled at the same cell centres, over the cells both have (eroded by 2 cells)."""
    x, y = _cell_centres(o)
    b, ok = ref.sample(x, y)
    m = cv2.erode((o.valid & ok).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    a = o.data[0].astype(float)
    am, bm = a[m] - a[m].mean(), b[m] - b[m].mean()
    ncc = float((am * bm).sum() / np.sqrt((am * am).sum() * (bm * bm).sum()))
    ys, xs = np.nonzero(m)
    r0, c0 = ys.min(), xs.min()
    hh, ww = _dft_size(ys.max() - r0 + 1), _dft_size(xs.max() - c0 + 1)
    sl = (slice(r0, r0 + hh), slice(c0, c0 + ww))
    fa = np.where(m, a - a[m].mean(), 0.0)[sl].astype(np.float32)
    fb = np.where(m, np.nan_to_num(b) - b[m].mean(), 0.0)[sl].astype(np.float32)
    (dx, dy), _ = cv2.phaseCorrelate(fb, fa)
    return ncc, (float(dx), float(dy))


@pytest.mark.parametrize("name", ["nadir", "oblique30"])
@pytest.mark.parametrize("resolution", [None, 2.0])
def test_orthorectified_render_matches_reference(
    scene: tuple[Raster, Raster, Camera],
    rendered: dict[str, tuple[np.ndarray, Pose]],
    name: str,
    resolution: float | None,
) -> None:
    ortho, dem, camera = scene
    img, pose = rendered[name]
    o = orthorectify(img, camera, pose, dem, resolution=resolution)
    if resolution is None:
        gsd = photo_gsd(pose, camera, dem)
        assert o.resolution[0] == pytest.approx(gsd, rel=0.005)
    else:
        assert o.resolution == (2.0, 2.0)
    assert o.transform.b == 0 and o.transform.d == 0 and o.transform.e < 0
    ncc, (dx, dy) = _compare(o, ortho)
    assert ncc > 0.99, ncc
    assert abs(dx) < 0.2 and abs(dy) < 0.2, (dx, dy)


def test_nodata_exactly_outside_the_footprint(
    scene: tuple[Raster, Raster, Camera], rendered: dict[str, tuple[np.ndarray, Pose]]
) -> None:
    _, dem, camera = scene
    img, pose = rendered["nadir"]
    o = orthorectify(img, camera, pose, dem, resolution=4.0)
    # The footprint polygon: the photo's border rays cast into the DEM.
    w, h = camera.size  # type: ignore[misc]
    t = np.linspace(0.0, 1.0, 200)
    u = np.concatenate([t * (w - 1), np.full_like(t, w - 1.0), (1 - t) * (w - 1), 0 * t])
    v = np.concatenate([0 * t, t * (h - 1), np.full_like(t, h - 1.0), (1 - t) * (h - 1)])
    P, ok = photo_ground_points(dem, camera, pose, np.stack([u, v], axis=1))
    assert ok.all()
    x, y = _cell_centres(o)
    inside = points_in_poly(np.stack([x.ravel(), y.ravel()], 1), P[:, :2])
    inside = inside.reshape(o.shape)
    assert 0.3 < o.valid.mean() < 0.9  # a rotated footprint in its bounding box
    # Disagreement only in a band of about one cell along the outline.
    perimeter_cells = np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1).sum() / 4.0
    assert (inside != o.valid).sum() < 1.5 * perimeter_cells
    assert np.all(o.data[:, ~o.valid] == 0)
    # The bounding box of the seen cells touches all four edges of the default grid.
    rows, cols = np.nonzero(o.valid)
    assert rows.min() <= 1 and cols.min() <= 1
    assert rows.max() >= o.shape[0] - 2 and cols.max() >= o.shape[1] - 2


def _wall_scene() -> tuple[Raster, Camera, Pose]:
    """Flat ground at z = 0 with a 50 m high wall at x in [150, 160] m across the DEM, seen
    from x = 50 m, 200 m up, looking east 45 degrees off nadir."""
    res = 2.0
    xc = np.arange(200) * res + res / 2
    z = np.zeros((100, 200), np.float32)
    z[:, (xc >= 150) & (xc <= 160)] = 50.0
    dem = Raster(z, np.ones_like(z, bool), Affine(res, 0, 0, 0, -res, 200.0), CRS.from_epsg(32634))
    camera = Camera(300.0, size=(400, 300))
    pose = Pose.from_heading_pitch_roll([50.0, 100.0, 200.0], 90.0, 45.0, 0.0)
    return dem, camera, pose


def test_occlusion_masks_the_terrain_shadow() -> None:
    dem, camera, pose = _wall_scene()
    rng = np.random.default_rng(3)
    img = rng.integers(1, 255, size=(300, 400), dtype=np.uint8)
    plain = orthorectify(img, camera, pose, dem, resolution=1.0, bounds=(0, 0, 400, 200))
    occl = orthorectify(
        img, camera, pose, dem, resolution=1.0, bounds=(0, 0, 400, 200), occlusion=True
    )
    x, _ = _cell_centres(plain)
    # Ground at horizontal distance D from the camera is hidden where the ray from 200 m
    # passes under the wall's far top edge (x = 160, 110 m away; the bilinear DEM reaches
    # 50 m up to x = 159): D < 110 / (1 - 50/200), i.e. x < 196.7.
    shadow = (x > 165) & (x < 192)
    lit = ((x > 202) | ((x > 100) & (x < 147))) & plain.valid
    assert shadow[plain.valid].sum() > 1000 and lit.sum() > 1000
    assert plain.valid[shadow & plain.valid].all()  # without the test: double-mapped
    assert not occl.valid[shadow].any()
    assert occl.valid[lit].all()
    # Where both are valid, the values agree.
    both = occl.valid & plain.valid
    np.testing.assert_array_equal(occl.data[:, both], plain.data[:, both])


def test_behind_camera_and_off_dem_are_nodata() -> None:
    dem, camera, _ = _wall_scene()
    # Looking horizontally east from x = 50: ground west of the camera is behind it.
    pose = Pose.from_heading_pitch_roll([50.0, 100.0, 20.0], 90.0, 80.0, 0.0)
    img = np.full((300, 400), 100, np.uint8)
    o = orthorectify(img, camera, pose, dem, resolution=2.0, bounds=(-100, 0, 400, 200))
    x, _ = _cell_centres(o)
    assert not o.valid[x < 50].any()
    assert not o.valid[x < 0].any()  # off the DEM
    assert o.valid.any()


def test_colour_photo_keeps_bands(
    scene: tuple[Raster, Raster, Camera],
) -> None:
    ortho, dem, camera = scene
    pose = load_truth_pose(SAMPLE / "nadir.truth.json")
    img, _ = render_photo(ortho, dem, camera, pose, colour=True)
    o = orthorectify(img, camera, pose, dem, resolution=3.0)
    assert o.data.shape[0] == 3 and o.dtype == np.uint8
    assert ortho.bands is not None
    # Each output band matches its own reference band best (R, G, B order kept); at 3 m cells
    # the reference is sampled without antialiasing, hence only ~0.97.
    nccs = np.zeros((3, 3))
    for k in range(3):
        single = OrthoImage(o.data[k : k + 1], o.valid, o.transform, o.crs, o.dtype)
        for j in range(3):
            band = Raster(ortho.bands[j], ortho.valid, ortho.transform, ortho.crs)
            nccs[k, j] = _compare(single, band)[0]
    assert np.all(np.diag(nccs) > 0.95), nccs
    assert np.all(np.argmax(nccs, axis=1) == np.arange(3)), nccs


def test_bad_input() -> None:
    dem, camera, pose = _wall_scene()
    with pytest.raises(InputError, match="does not match the camera size"):
        orthorectify(np.zeros((10, 10)), camera, pose, dem)
    with pytest.raises(InputError, match="resolution"):
        orthorectify(np.zeros((300, 400)), camera, pose, dem, resolution=-1.0)
    with pytest.raises(InputError, match="bounds"):
        orthorectify(np.zeros((300, 400)), camera, pose, dem, resolution=1, bounds=(5, 0, 0, 5))
    up = Pose.from_heading_pitch_roll([50.0, 100.0, 200.0], 0.0, 180.0, 0.0)  # looking up
    with pytest.raises(InputError, match="footprint|misses"):
        orthorectify(np.zeros((300, 400)), camera, up, dem)


# -- writing -------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [False, True])
def test_geotiff_round_trip(tmp_path: Path, alpha: bool) -> None:
    rng = np.random.default_rng(0)
    data = rng.integers(0, 256, size=(3, 40, 50)).astype(np.float32)
    valid = np.ones((40, 50), bool)
    valid[:10, :7] = False
    data[:, ~valid] = 0
    data[:, 20, 20] = 0  # a real black cell: must stay valid
    tr = Affine(0.37, 0.0, 331234.5, 0.0, -0.37, 6228765.25)
    crs = CRS.from_epsg(32734)
    o = OrthoImage(data, valid, tr, crs, np.dtype(np.uint8))
    p = write_orthophoto(tmp_path / "o.tif", o, alpha=alpha)
    with rasterio.open(p) as ds:
        assert ds.transform == tr
        assert CRS.from_wkt(ds.crs.to_wkt()).equals(crs)
        assert ds.dtypes[0] == "uint8"
        arr = ds.read()
        mask = ds.dataset_mask() > 0
        assert ds.count == (4 if alpha else 3)
        assert ds.nodata == (None if alpha else 0)
    np.testing.assert_array_equal(mask, valid)
    got = arr[:3].astype(np.float32)
    expected = data.copy()
    if not alpha:
        # GDAL's nodata is per band: a seen 0 in any band is nudged to 1, or it would read
        # back as nodata.
        assert np.all(got[:, 20, 20] == 1)
        expected[(expected == 0) & valid[None]] = 1
    np.testing.assert_array_equal(got[:, valid], expected[:, valid])
    back = read_ortho(p)
    np.testing.assert_array_equal(back.valid, valid)


# -- CLI -----------------------------------------------------------------------------------------


def test_cli_round_trip(tmp_path: Path, scene: tuple[Raster, Raster, Camera]) -> None:
    _, dem, camera = scene
    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    pose = load_truth_pose(truth)
    # A RESULT.json as `georeg solve` writes it (docs/formats.md): crs, centre, grid attitude.
    h, p, r = pose.heading_pitch_roll()
    result = {
        "crs": crs_to_dict(CRS.from_epsg(32734)),
        "center": dict(zip("xyz", map(float, pose.center), strict=True)),
        "heading_deg": h,
        "pitch_deg": p,
        "roll_deg": r,
    }
    (tmp_path / "result.json").write_text(json.dumps(result))
    common = ["--dem", str(SAMPLE / "dem.tif"), "--camera", str(SAMPLE / "camera.json")]
    common += ["--resolution", "3"]
    runner = CliRunner()
    photo = str(SAMPLE / "nadir.jpg")
    a = runner.invoke(
        ortho_command,
        [
            photo,
            *common,
            "--pose-json",
            str(tmp_path / "result.json"),
            "--out",
            str(tmp_path / "a.tif"),
        ],
    )
    assert a.exit_code == 0, a.output
    xyz = ",".join(f"{v:.6f}" for v in (*pose.center, h, p, r))
    b = runner.invoke(
        ortho_command, [photo, *common, "--pose", xyz, "--out", str(tmp_path / "b.tif")]
    )
    assert b.exit_code == 0, b.output
    # The library on the same inputs gives the same file content.
    rgb = cv2.imread(photo)[..., ::-1]
    lib = orthorectify(rgb, camera, pose, dem, resolution=3.0)
    for name in ("a.tif", "b.tif"):
        with rasterio.open(tmp_path / name) as ds:
            assert ds.transform == lib.transform
            assert ds.count == 3
            arr = ds.read().astype(np.float32)
            m = ds.dataset_mask() > 0
        assert (m == lib.valid).mean() > 0.999
        both = m & lib.valid
        assert np.abs(arr[:, both] - np.rint(lib.data[:, both])).max() <= 1
        ncc, (dx, dy) = _compare(
            OrthoImage(arr.mean(axis=0, keepdims=True), m, lib.transform, lib.crs, np.uint8),
            read_ortho(SAMPLE / "ortho.tif"),
        )
        # The bundled JPEG photo has noise, blur, vignetting; still the same picture.
        assert ncc > 0.9 and abs(dx) < 0.2 and abs(dy) < 0.2


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    runner = CliRunner()
    base = [str(SAMPLE / "nadir.jpg"), "--dem", str(SAMPLE / "dem.tif")]
    base += ["--camera", str(SAMPLE / "camera.json"), "--out", str(tmp_path / "o.tif")]
    r = runner.invoke(ortho_command, base)
    assert r.exit_code == 2
    assert "exactly one of --pose-json" in r.output and r.output.count("\n") == 1
    r = runner.invoke(ortho_command, [*base, "--pose", "1,2,3"])
    assert r.exit_code == 2 and "6 comma-separated" in r.output
    (tmp_path / "bad.json").write_text('{"crs": 32734, "center": {"x": 1}}')
    r = runner.invoke(ortho_command, [*base, "--pose-json", str(tmp_path / "bad.json")])
    assert r.exit_code == 2 and "field" in r.output and r.output.count("\n") == 1
    r = runner.invoke(
        ortho_command,
        [*base[:1], "--dem", str(tmp_path / "none.tif"), *base[3:], "--pose", "0,0,0,0,0,0"],
    )
    assert r.exit_code == 2 and "none.tif" in r.output


@pytest.mark.parametrize(
    ("pose", "words"),
    [
        # x + 20 km: the DEM read said only "the requested bounds do not overlap the raster".
        (
            ["--pose", "351460,6228459,1997,10,0,0"],
            [
                "dem.tif: the photo's footprint (from the pose at x=351460.0, y=6228459.0",
                "check the pose and its CRS",
            ],
        ),
        (
            ["--pose", "6228459,331460,1997,10,0,0"],
            [
                "from the pose at x=6228459.0, y=331460.0 in WGS 84 / UTM zone 34S",
                "x and y look swapped",
                "x=331460, y=6228459 is on the raster",
            ],
        ),
        (
            ["--pose", "19.1689,-34.0706,1997,10,0,0"],
            ["look like longitude and latitude", "EPSG:4326"],
        ),
        # The approximate pose given for the solved one: "field 'center' is required".
        (
            ["--pose-json", str(SAMPLE / "nadir.approx.json")],
            [
                "nadir.approx.json: field 'center' is required (this looks like an APPROX.json",
                "georeg solve",
            ],
        ),
        (
            ["--pose-json", str(SAMPLE / "camera.json")],
            ["camera.json: field 'crs' is required (this looks like a camera file"],
        ),
    ],
    ids=["off-the-dem", "xy-swapped", "degrees-in-utm", "approx-json", "camera-json"],
)
def test_cli_pose_mistakes_are_named(tmp_path: Path, pose: list[str], words: list[str]) -> None:
    base = [str(SAMPLE / "nadir.jpg"), "--dem", str(SAMPLE / "dem.tif")]
    base += ["--camera", str(SAMPLE / "camera.json"), "--out", str(tmp_path / "o.tif")]
    r = CliRunner().invoke(ortho_command, [*base, *pose])
    assert r.exit_code == 2 and r.output.count("\n") == 1, r.output
    assert r.output.startswith("georeg: error: ") and "Traceback" not in r.output
    for w in words:
        assert w in r.output, (w, r.output)
    assert not (tmp_path / "o.tif").exists()


# -- frames and height units (the pose's CRS, the DEM's unit) ------------------------------------


def _result_in(crs: str, working: bool = True) -> dict:
    """The nadir truth pose (UTM 34S) as a RESULT.json in ``crs``, converted independently of
    georeg: the centre by pyproj, the heading as the true azimuth (pyproj's Geod) of a step
    along the UTM grid heading -- Web Mercator's and a geographic CRS's grid north is true
    north -- pitch and roll unchanged (the local level frame is built on grid north)."""
    from pyproj import Geod, Transformer

    pose = load_truth_pose(SAMPLE / "nadir.truth.json")
    h, p, r = pose.heading_pitch_roll()
    utm = CRS.from_epsg(32734)
    x, y, z = (float(v) for v in pose.center)
    if crs == "EPSG:32734":
        c, heading = (x, y), h
    else:
        to_ll = Transformer.from_crs(utm, CRS.from_epsg(4326), always_xy=True)
        step = 10.0 * np.array([np.sin(np.radians(h)), np.cos(np.radians(h))])
        (lo0, lo1), (la0, la1) = to_ll.transform([x, x + step[0]], [y, y + step[1]])
        heading = float(Geod(ellps="WGS84").inv(lo0, la0, lo1, la1)[0]) % 360.0
        c = Transformer.from_crs(utm, CRS.from_user_input(crs), always_xy=True).transform(x, y)
    d = {
        "crs": crs_to_dict(CRS.from_user_input(crs)),
        "center": {"x": float(c[0]), "y": float(c[1]), "z": z},
        "heading_deg": heading,
        "pitch_deg": p,
        "roll_deg": r,
    }
    if working:
        d["working_crs"] = crs_to_dict(utm)
    return d


def _ortho_cli(tmp_path: Path, name: str, *args: str) -> tuple[np.ndarray, rasterio.Affine, CRS]:
    """Run ``georeg ortho`` on the nadir photo; (data, transform, crs) of the file."""
    runner = CliRunner()
    out = tmp_path / f"{name}.tif"
    cmd = [str(SAMPLE / "nadir.jpg"), "--camera", str(SAMPLE / "camera.json"), *args]
    r = runner.invoke(ortho_command, [*cmd, "--out", str(out)])
    assert r.exit_code == 0, r.output
    with rasterio.open(out) as ds:
        return ds.read(), ds.transform, CRS.from_wkt(ds.crs.to_wkt())


def _write_result(tmp_path: Path, crs: str, working: bool = True) -> str:
    p = tmp_path / f"result_{crs.replace(':', '')}_{int(working)}.json"
    p.write_text(json.dumps(_result_in(crs, working)))
    return str(p)


@pytest.mark.parametrize("crs", ["EPSG:3857", "EPSG:4326"])
@pytest.mark.parametrize("working", [True, False])
def test_cli_pose_in_web_mercator_or_geographic_gives_the_utm_orthophoto(
    tmp_path: Path, crs: str, working: bool
) -> None:
    """A pose in Web Mercator (1.2x too large here) or in degrees is orthorectified in a
    true-to-scale frame: the file's working_crs, else the UTM zone. On UTM's grid the
    orthophoto is the UTM pose's; by default it is written in the pose's CRS and holds the
    same ground (GDAL warps it onto the UTM orthophoto's grid)."""
    from rasterio.warp import Resampling, reproject

    dem = ["--dem", str(SAMPLE / "dem.tif")]
    utm = _write_result(tmp_path, "EPSG:32734")
    other = _write_result(tmp_path, crs, working)
    on_utm = ["--crs", "EPSG:32734", "--resolution", "3"]
    ref, tr, _ = _ortho_cli(tmp_path, "utm", *dem, "--pose-json", utm, *on_utm)
    got, tr2, _ = _ortho_cli(tmp_path, "other_utm", *dem, "--pose-json", other, *on_utm)
    assert tr2 == tr and got.shape == ref.shape
    seen = (ref > 0).all(axis=0) & (got > 0).all(axis=0)
    assert seen.mean() > 0.5
    # Same ground in the same cells: only the pose's rounding-free transfer differs.
    diff = np.abs(got.astype(float) - ref.astype(float))[:, seen]
    assert diff.max() <= 2 and diff.mean() < 0.05, (diff.max(), diff.mean())
    # Default: written in the pose's CRS.
    native, tr3, out_crs = _ortho_cli(tmp_path, "other", *dem, "--pose-json", other)
    assert out_crs.equals(CRS.from_user_input(crs))
    warped = np.zeros(ref.shape, np.float32)
    reproject(native.astype(np.float32), warped, src_transform=tr3, src_crs=crs,
              dst_transform=tr, dst_crs="EPSG:32734", src_nodata=0, dst_nodata=0,
              resampling=Resampling.bilinear)  # fmt: skip
    both = seen & (warped > 0).all(axis=0)
    assert both.mean() > 0.5
    a, b = ref[0][both].astype(float), warped[0][both].astype(float)
    a, b = a - a.mean(), b - b.mean()
    assert (a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()) > 0.99


def _dem_copy(path: Path, scale: float, unit: str | None = None, crs: str | None = None) -> str:
    """The sample DEM with heights divided by ``scale`` (metres per unit), tagged ``unit``
    (band unit) and/or georeferenced in ``crs``."""
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        profile, z = ds.profile.copy(), ds.read(1).astype(np.float32)
    profile.update(dtype="float32")
    if crs is not None:
        profile["crs"] = rasterio.crs.CRS.from_wkt(CRS.from_user_input(crs).to_wkt())
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z / np.float32(scale), 1)
        if unit is not None:
            dst.set_band_unit(1, unit)
    return str(path)


def test_cli_dem_in_feet_is_converted_and_the_ortho_is_in_the_horizontal_crs(
    tmp_path: Path,
) -> None:
    utm = _write_result(tmp_path, "EPSG:32734")
    common = ["--pose-json", utm, "--resolution", "3"]
    ref, tr, _ = _ortho_cli(tmp_path, "m", "--dem", str(SAMPLE / "dem.tif"), *common)
    ft = _dem_copy(tmp_path / "dem_ft.tif", 0.3048, unit="ft")
    us = _dem_copy(tmp_path / "dem_usft.tif", 1200.0 / 3937.0, crs="EPSG:32734+6360")
    for name, dem in (("ft", ft), ("usft", us)):
        got, tr2, crs = _ortho_cli(tmp_path, name, "--dem", dem, *common)
        assert tr2 == tr and crs.equals(CRS.from_epsg(32734)), (name, crs.name)
        seen = (ref > 0).all(axis=0)
        assert seen.mean() > 0.5
        assert np.abs(got.astype(float) - ref.astype(float))[:, seen].max() <= 1, name


def test_cli_swapped_dem_and_camera_under_the_ground_are_named(tmp_path: Path) -> None:
    runner = CliRunner()
    base = [str(SAMPLE / "nadir.jpg"), "--camera", str(SAMPLE / "camera.json")]
    base += ["--out", str(tmp_path / "o.tif")]
    swapped = ["--dem", str(SAMPLE / "ortho.tif")]
    r = runner.invoke(
        ortho_command, [*base, *swapped, "--pose-json", _write_result(tmp_path, "EPSG:32734")]
    )
    assert r.exit_code == 2 and "--ortho and --dem swapped?" in r.output, r.output
    assert r.output.count("\n") == 1
    pose = load_truth_pose(SAMPLE / "nadir.truth.json")
    low = f"{pose.center[0]},{pose.center[1]},50,0,0,0"  # z as height above a ~250 m terrain
    r = runner.invoke(ortho_command, [*base, "--dem", str(SAMPLE / "dem.tif"), "--pose", low])
    assert r.exit_code == 2 and r.output.count("\n") == 1
    assert "z=50.0 m is below the terrain" in r.output and "height above ground?" in r.output
    assert not (tmp_path / "o.tif").exists()


def test_channels_first_photo_is_named() -> None:
    camera = _camera()
    w, h = camera.size  # type: ignore[misc]
    pose = load_truth_pose(SAMPLE / "nadir.truth.json")
    dem = read_dem(SAMPLE / "dem.tif")
    with pytest.raises(InputError, match=rf"channels-first.*\({h}, {w}, 3\)"):
        orthorectify(np.zeros((3, h, w), np.uint8), camera, pose, dem)


def test_api_arguments_of_another_kind_are_named(tmp_path: Path) -> None:
    """A path for the DEM, camera or photo, a tuple for the pose: AttributeErrors inside."""
    camera = Camera.from_json(SAMPLE / "camera.json")
    pose = Pose.from_heading_pitch_roll([331460.9, 6228459.24, 1997.89], 10.5, -4.2, -3.1)
    dem = read_dem(SAMPLE / "dem.tif")
    img = np.zeros((1000, 1500), np.uint8)
    for args, message in [
        ((img, camera, pose, str(SAMPLE / "dem.tif")), "dem must be a georeg.Raster, got a str"),
        (
            (img, str(SAMPLE / "camera.json"), pose, dem),
            "camera must be a georeg.Camera, got a str",
        ),
        ((img, camera, (pose.R, pose.center), dem), "pose must be a georeg.Pose, got a tuple"),
        ((SAMPLE / "nadir.jpg", camera, pose, dem), "photo must be an image array, got the path"),
    ]:
        with pytest.raises(InputError, match="^" + re.escape(message)):
            orthorectify(*args)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="^" + re.escape(message)):
            orthorectify_to_file(tmp_path / "o.tif", *args)  # type: ignore[arg-type]
    assert not (tmp_path / "o.tif").exists()
