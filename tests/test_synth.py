"""Synthetic photos: features land where Pose.project / Camera.pixels say (sub-pixel),
radiometry follows its formulas, landmark visibility, the file edge and the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from affine import Affine
from click.testing import CliRunner
from pyproj import CRS

from georeg.camera import Camera, Pose
from georeg.cli.synth import synth_command
from georeg.errors import InputError
from georeg.geo.raster import Raster, read_dem, read_ortho, write_geotiff
from georeg.synth import project_landmarks, render_photo, synthesize

CRS_ = CRS.from_epsg(32734)
X0, Y1 = 300000.0, 6201000.0  # north-west corner of the test scene
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
BG, AMP, SIG = 40.0, 180.0, 4.0  # background, blob amplitude (DN) and sigma (m)


def _blob_ortho(
    points: np.ndarray,
    res: float = 1.0,
    size_m: float = 2000.0,
    sig: float = SIG,
    corner: tuple[float, float] = (X0, Y1),
) -> Raster:
    n = int(size_m / res)
    tr = Affine(res, 0, corner[0], 0, -res, corner[1])
    x = corner[0] + (np.arange(n) + 0.5) * res
    y = corner[1] - (np.arange(n) + 0.5) * res
    data = np.full((n, n), BG, np.float32)
    for px, py in points:
        gx = np.exp(-((x - px) ** 2) / (2 * sig**2)).astype(np.float32)
        gy = np.exp(-((y - py) ** 2) / (2 * sig**2)).astype(np.float32)
        data += AMP * gy[:, None] * gx[None, :]
    return Raster(data, np.ones_like(data, bool), tr, CRS_)


def _plane_dem(a: float = 0.0, b: float = 0.0, c: float = 100.0, res: float = 10.0) -> Raster:
    n = int(2000 / res)
    tr = Affine(res, 0, X0, 0, -res, Y1)
    x = X0 + (np.arange(n) + 0.5) * res
    y = Y1 - (np.arange(n) + 0.5) * res
    z = c + a * (x[None, :] - X0) + b * (y[:, None] - (Y1 - 2000))
    return Raster(z.astype(np.float32), np.ones((n, n), bool), tr, CRS_)


def _plane_z(dem_abc: tuple[float, float, float], x: float, y: float) -> float:
    a, b, c = dem_abc
    return c + a * (x - X0) + b * (y - (Y1 - 2000))


def _centroid(img: np.ndarray, uv_guess: np.ndarray, radius: int) -> np.ndarray:
    """Background-subtracted intensity centroid around the brightest pixel near a guess."""
    g = img.astype(float)
    u0, v0 = int(round(uv_guess[0])), int(round(uv_guess[1]))
    win = g[v0 - 2 * radius : v0 + 2 * radius + 1, u0 - 2 * radius : u0 + 2 * radius + 1]
    dv, du = np.unravel_index(np.argmax(win), win.shape)
    uc, vc = u0 - 2 * radius + du, v0 - 2 * radius + dv
    w = g[vc - radius : vc + radius + 1, uc - radius : uc + radius + 1] - BG
    w = np.clip(w, 0, None)
    vv, uu = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return np.array([uc + (w * uu).sum() / w.sum(), vc + (w * vv).sum() / w.sum()])


# Blob positions: spread over the middle of the scene.
BLOBS = np.array(
    [[X0 + 1000 + dx, Y1 - 1000 + dy] for dx in (-160, 0, 170) for dy in (-120, 0, 110)]
)


@pytest.fixture(scope="module")
def ortho() -> Raster:
    return _blob_ortho(BLOBS)


@pytest.mark.parametrize(
    "abc, hpr, height",
    [
        ((0.0, 0.0, 100.0), (0.0, 0.0, 0.0), 1000.0),  # flat, nadir
        ((0.0, 0.0, 100.0), (35.0, 0.0, 3.0), 1000.0),  # flat, rotated, slight roll
        ((0.0, 0.0, 100.0), (60.0, 30.0, -2.0), 800.0),  # flat, oblique 30
        ((0.15, -0.1, 150.0), (200.0, 45.0, 1.5), 700.0),  # tilted terrain, oblique 45
    ],
)
def test_feature_lands_where_pose_projects(
    ortho: Raster,
    abc: tuple[float, float, float],
    hpr: tuple[float, float, float],
    height: float,
) -> None:
    dem = _plane_dem(*abc)
    cam = Camera(1000.0, size=(640, 480))
    h, p, r = hpr
    aim = np.array([X0 + 1000.0, Y1 - 1000.0])
    d = height * math.tan(math.radians(p))
    c = [
        aim[0] - d * math.sin(math.radians(h)),
        aim[1] - d * math.cos(math.radians(h)),
        _plane_z(abc, *aim) + height,
    ]
    pose = Pose.from_heading_pitch_roll(c, h, p, r)
    img, valid = render_photo(ortho, dem, cam, pose)
    assert img.dtype == np.uint8 and img.shape == (480, 640) and valid.mean() > 0.99
    X = np.array([[bx, by, _plane_z(abc, bx, by)] for bx, by in BLOBS])
    uv, vis = project_landmarks(X, cam, pose, dem)
    checked = 0
    for k in np.nonzero(vis & cam.contains(uv, margin=25))[0]:
        # Blob sigma in photo pixels, from the local scale of the projection.
        e = pose.project(X[k] + [SIG, 0, 0], cam) - uv[k]
        rad = int(np.clip(3 * np.hypot(*e), 4, 12))
        got = _centroid(img, uv[k], rad)
        assert np.hypot(*(got - uv[k])) < 0.15, (k, got, uv[k])
        checked += 1
    assert checked >= 4


def test_distortion_renders_at_camera_pixels() -> None:
    # Small blobs (sigma 2 m ~ 2 px): a strong lens distortion also warps the blob itself, which
    # moves its centroid off the distorted centre by O(sigma^2 * distortion curvature).
    ortho = _blob_ortho(BLOBS, res=0.5, size_m=700.0, sig=2.0, corner=(X0 + 650, Y1 - 650))
    dem = _plane_dem()
    ideal = Camera(900.0, size=(640, 480))
    dist = Camera(900.0, size=(640, 480), distortion={"k1": -0.12, "k2": 0.03, "p1": 0.002})
    pose = Pose.from_heading_pitch_roll([X0 + 1000.0, Y1 - 1000.0, 700.0], 0.0, 0.0, 0.0)
    img_i, _ = render_photo(ortho, dem, ideal, pose)
    img_d, _ = render_photo(ortho, dem, dist, pose)
    moved = 0
    for bx, by in BLOBS:
        X = np.array([[bx, by, 100.0]])
        xy = pose.to_camera(X)[:, :2] / pose.to_camera(X)[:, 2:]
        uv_i = ideal.pixels(xy)[0]
        uv_d = dist.pixels(xy)[0]  # where a distorting lens records it
        if not (ideal.contains(uv_i, 25) and dist.contains(uv_d, 25)):
            continue
        assert np.hypot(*(_centroid(img_i, uv_i, 6) - uv_i)) < 0.15
        assert np.hypot(*(_centroid(img_d, uv_d, 6) - uv_d)) < 0.15
        moved += np.hypot(*(uv_d - uv_i)) > 2.0
    assert moved >= 4  # the distortion really moved the features


def test_radiometry_formulas() -> None:
    flat = Raster(
        np.full((400, 400), 100.0, np.float32),
        np.ones((400, 400), bool),
        Affine(5.0, 0, X0, 0, -5.0, Y1),
        CRS_,
    )
    dem = Raster(
        np.zeros((50, 50), np.float32),
        np.ones((50, 50), bool),
        Affine(40.0, 0, X0, 0, -40.0, Y1),
        CRS_,
    )
    cam = Camera(300.0, size=(200, 160))
    pose = Pose.from_heading_pitch_roll([X0 + 1000, Y1 - 1000, 1000.0], 0, 0, 0)
    img, _ = render_photo(flat, dem, cam, pose, gain=1.5, gamma=0.8)
    assert np.all(img == round(255 * (1.5 * 100 / 255) ** 0.8))
    img, _ = render_photo(flat, dem, cam, pose, vignetting=1.0)
    # Corner pixel (0, 0): cos^2 theta = 1 / (1 + x^2 + y^2) with ideal normalized x, y.
    x, y = (0 - 99.5) / 300.0, (0 - 79.5) / 300.0
    assert img[0, 0] == round(100 * (1 / (1 + x * x + y * y)) ** 2)
    assert img[80, 100] == 100
    a, _ = render_photo(flat, dem, cam, pose, noise_std=5.0, seed=3)
    b, _ = render_photo(flat, dem, cam, pose, noise_std=5.0, seed=3)
    c, _ = render_photo(flat, dem, cam, pose, noise_std=5.0, seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.astype(float).std() == pytest.approx(5.0, rel=0.05)
    assert a.astype(float).mean() == pytest.approx(100.0, abs=0.2)
    with pytest.raises(InputError):
        render_photo(flat, dem, cam, pose, vignetting=2.0)
    with pytest.raises(InputError, match="colour"):
        render_photo(flat, dem, cam, pose, colour=True)


def test_blur_keeps_feature_position(ortho: Raster) -> None:
    dem = _plane_dem()
    cam = Camera(1000.0, size=(640, 480))
    pose = Pose.from_heading_pitch_roll([X0 + 1000.0, Y1 - 1000.0, 1100.0], 0, 0, 0)
    img, _ = render_photo(ortho, dem, cam, pose, blur_sigma=1.5)
    uv = pose.project([[X0 + 1000.0, Y1 - 1000.0, 100.0]], cam)[0]
    assert np.hypot(*(_centroid(img, uv, 10) - uv)) < 0.15


def test_landmark_occlusion() -> None:
    # A 300 m high ridge at x = X0 + 1000 (north-south), flat 0 elsewhere.
    res = 10.0
    n = 200
    x = X0 + (np.arange(n) + 0.5) * res
    z = np.maximum(0.0, 300.0 - 3.0 * np.abs(x - (X0 + 1005.0)))[None, :].repeat(n, 0)
    dem = Raster(z.astype(np.float32), np.ones((n, n), bool), Affine(res, 0, X0, 0, -res, Y1), CRS_)
    cam = Camera(500.0, size=(800, 600))
    # Camera west of the ridge, low, looking east (heading 90) at the ridge.
    pose = Pose.from_heading_pitch_roll([X0 + 300.0, Y1 - 1000.0, 200.0], 90.0, 75.0, 0.0)
    pts = np.array(
        [
            [X0 + 800.0, Y1 - 1000.0, 0.0],  # open ground in front of the ridge: visible
            [X0 + 1400.0, Y1 - 1000.0, 0.0],  # behind the ridge: hidden
            [X0 + 1005.0, Y1 - 1000.0, 300.0],  # on the crest: visible
        ]
    )
    uv, vis = project_landmarks(pts, cam, pose, dem)
    assert np.allclose(uv, pose.project(pts, cam))
    assert cam.contains(uv).all()
    assert vis.tolist() == [True, False, True]
    _, vis_no_dem = project_landmarks(pts, cam, pose)
    assert vis_no_dem.all()


def _write_scene(tmp: Path) -> tuple[Path, Path]:
    o = _blob_ortho(BLOBS, res=2.0)
    rgb = np.stack([o.data, o.data * 0.9, o.data * 0.8]).astype(np.uint8)
    op = write_geotiff(tmp / "ortho.tif", rgb, o.transform, CRS_)
    dem = _plane_dem(res=20.0)
    dp = write_geotiff(tmp / "dem.tif", dem.data, dem.transform, CRS_)
    return op, dp


def test_synthesize_files_and_truth(tmp_path: Path) -> None:
    op, dp = _write_scene(tmp_path)
    cam = Camera(800.0, size=(320, 240))
    pose = Pose.from_heading_pitch_roll([X0 + 1000, Y1 - 1000, 1200.0], 20.0, 10.0, 0.0)
    truth = synthesize(
        op, dp, cam, pose, tmp_path / "p.png", tmp_path / "t.json", noise_std=1.0, seed=5
    )
    img = cv2.imread(str(tmp_path / "p.png"), cv2.IMREAD_UNCHANGED)
    # synthesize crops the ortho to the footprint, which shifts the pyramid's sample lattice;
    # otherwise it is the same rendering.
    ref, _ = render_photo(read_ortho(op), read_dem(dp), cam, pose, noise_std=1.0, seed=5)
    diff = np.abs(img.astype(int) - ref)
    assert img.shape == (240, 320) and diff.mean() < 0.3 and diff.max() <= 3
    t = json.loads((tmp_path / "t.json").read_text())
    assert t == json.loads(json.dumps(truth))
    assert np.allclose(t["pose"]["center"], pose.center)
    assert np.allclose(t["pose"]["R"], pose.R)
    assert t["pose"]["heading"] == pytest.approx(20.0) and t["pose"]["pitch"] == pytest.approx(10)
    assert Camera.from_dict(t["camera"]) == cam
    assert t["crs"]["epsg"] == 32734 and t["seed"] == 5
    # Colour JPEG.
    synthesize(op, dp, cam, pose, tmp_path / "c.jpg", colour=True)
    c = cv2.imread(str(tmp_path / "c.jpg"))
    assert c.shape == (240, 320, 3)
    # BGR on disk from RGB render: blue (0.8 x) darker than red.
    assert c[..., 0].mean() < c[..., 2].mean()
    with pytest.raises(InputError, match="projected in metres"):
        synthesize(op, dp, cam, pose, tmp_path / "x.png", crs=4326)
    assert sorted(f.name for f in tmp_path.iterdir()) == [
        "c.jpg",
        "dem.tif",
        "ortho.tif",
        "p.png",
        "t.json",
    ]


def test_cli(tmp_path: Path) -> None:
    op, dp = _write_scene(tmp_path)
    (tmp_path / "cam.json").write_text(json.dumps({"focal_px": 800, "size": [160, 120]}))
    runner = CliRunner()
    args = [
        "--ortho",
        str(op),
        "--dem",
        str(dp),
        "--camera",
        str(tmp_path / "cam.json"),
        "--pose",
        f"{X0 + 1000},{Y1 - 1000},1200,0,0,0",
        "--noise",
        "2",
        "--seed",
        "1",
        "--out",
        str(tmp_path / "o.png"),
        "--truth",
        str(tmp_path / "o.json"),
    ]
    res = runner.invoke(synth_command, args)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "o.png").exists() and json.loads((tmp_path / "o.json").read_text())
    bad = list(args)
    bad[bad.index("--pose") + 1] = "1,2,3"
    res = runner.invoke(synth_command, bad)
    assert res.exit_code == 2 and "--pose" in res.output
    bad = list(args)
    bad[bad.index("--ortho") + 1] = str(tmp_path / "nope.tif")
    res = runner.invoke(synth_command, bad)
    assert res.exit_code == 2 and "nope.tif" in res.output and "Traceback" not in res.output


def test_cli_swapped_rasters_and_camera_under_the_ground_are_named(tmp_path: Path) -> None:
    """As georeg solve: exit 2 with its one-line causes, nothing written (the sample scene's
    DEM has relief, unlike the plane above, so that it looks like one)."""
    sample = Path(__file__).resolve().parents[1] / "sample_imagery"
    ortho, dem = str(sample / "ortho.tif"), str(sample / "dem.tif")
    (tmp_path / "cam.json").write_text(json.dumps({"focal_px": 800, "size": [160, 120]}))
    x, y = 331500.0, 6228500.0  # the scene's centre; terrain about 230 m
    runner = CliRunner()

    def run(o: str, d: str, z: float) -> str:
        args = ["--ortho", o, "--dem", d, "--camera", str(tmp_path / "cam.json"),
                "--pose", f"{x},{y},{z},0,0,0", "--out", str(tmp_path / "o.png")]  # fmt: skip
        res = runner.invoke(synth_command, args)
        assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
        assert not (tmp_path / "o.png").exists()
        return res.output

    out = run(dem, ortho, 2000.0)
    assert "ortho.tif looks like an orthophoto" in out and "--ortho and --dem swapped?" in out
    out = run(dem, dem, 2000.0)
    assert "dem.tif looks like a DEM" in out and "--ortho and --dem swapped?" in out
    out = run(ortho, dem, 50.0)
    assert "z=50.0 m is below the terrain" in out and "is z height above ground?" in out
    assert "--pose" in out


@pytest.mark.shared_data
@pytest.mark.skipif(not SHARED.exists(), reason="shared data absent")
def test_shared_ngi_ortho_srtm_render(tmp_path: Path) -> None:
    base = SHARED / "swellendam_ngi_ortho_srtm"
    cam = Camera(1000.0, size=(400, 300))
    # Over the 3320D tile (lon 20.5126, lat -33.987 -> UTM 34S), 2.5 km above the gorge.
    pose = Pose.from_heading_pitch_roll([454982.0, 6239178.0, 3500.0], 20.0, 15.0, 0.0)
    truth = synthesize(
        base / "3320D_2010_315_RGB_LATLNG.tif",
        base / "srtm_41_19.tif",
        cam,
        pose,
        tmp_path / "ngi.png",
        tmp_path / "ngi.json",
        dem_nodata=0,
        colour=True,
    )
    assert truth["crs"]["epsg"] == 32734  # the ortho is EPSG:4326: UTM zone chosen
    assert truth["valid_fraction"] > 0.95
    img = cv2.imread(str(tmp_path / "ngi.png"))
    assert img.shape == (300, 400, 3) and img.std() > 5
    # The nadir-most pixel shows the ortho at the ground point below (through the same CRS
    # chain, computed independently here via pyproj -> lon/lat -> the 4326 ortho grid).
    from georeg.geo.crs import transform_points
    from georeg.synth import photo_ground_points

    dem = read_dem(base / "srtm_41_19.tif", dst_crs=32734, nodata=0)
    P, ok = photo_ground_points(dem, cam, pose, [[200.0, 150.0]])
    assert ok[0]
    lon, lat = transform_points(32734, 4326, P[:, 0], P[:, 1])
    o4326 = read_ortho(base / "3320D_2010_315_RGB_LATLNG.tif")
    assert o4326.bands is not None
    row, col = o4326.map_to_pixel(lon, lat)
    patch = o4326.bands[:, int(row[0]) - 1 : int(row[0]) + 2, int(col[0]) - 1 : int(col[0]) + 2]
    ref = patch.reshape(3, -1).mean(axis=1)
    got = img[149:152, 199:202, ::-1].reshape(-1, 3).mean(axis=0)
    assert np.abs(got - ref).max() < 25


@pytest.mark.shared_data
@pytest.mark.skipif(not SHARED.exists(), reason="shared data absent")
def test_a_dem_in_another_crs_is_sampled_as_the_solve_samples_it(tmp_path: Path) -> None:
    # SRTM in UTM 33S under a photo posed in UTM 34S: synth's rays meet the DEM on its own
    # grid (as georeg solve and the independent renderer sample it), not a copy reprojected
    # into 34S, which is another surface (heights metres apart on this relief; the photo's
    # local shifts against the independent render were 0.36 px median, 1.2 px at the 90th
    # percentile). Both renders see the same ground within what their different sampling
    # (supersampled rays, synth's bilinear copy of the 4326 ortho) leaves to phase
    # correlation on 64 px windows: about 0.1 px.
    from georeg.testing import render as ir

    base = SHARED / "swellendam_ngi_ortho_srtm"
    ortho, dem = base / "3320D_2010_315_RGB_LATLNG.tif", base / "srtm_41_19.tif"
    cam = Camera(1000.0, size=(400, 300))
    pose = Pose.from_heading_pitch_roll([454982.0, 6239178.0, 3500.0], 20.0, 15.0, 0.0)
    synthesize(ortho, dem, cam, pose, tmp_path / "a.png", dem_nodata=0, noise_std=0, blur_sigma=0)
    a = cv2.imread(str(tmp_path / "a.png"), cv2.IMREAD_GRAYSCALE).astype(np.float64)
    pc = ir.PinholeCamera(fx=1000.0, fy=1000.0, cx=199.5, cy=149.5, width=400, height=300)
    b = ir.render(
        ir.Ortho(ortho), ir.Dem(dem, extra_nodata=0), "EPSG:32734", pc, pose.R, pose.center
    ).image.astype(np.float64)
    win = np.outer(np.hanning(64), np.hanning(64))
    shifts = []
    for r in range(10, 300 - 74, 32):
        for c in range(10, 400 - 74, 32):
            (dx, dy), _ = cv2.phaseCorrelate(
                a[r : r + 64, c : c + 64], b[r : r + 64, c : c + 64], win
            )
            shifts.append(math.hypot(dx, dy))
    assert np.median(shifts) < 0.15
    assert np.percentile(shifts, 90) < 0.35


def test_a_dem_in_feet_renders_as_the_same_dem_in_metres(tmp_path: Path) -> None:
    # The unit tag is honoured as georeg solve honours it (docs/conventions.md): the same
    # heights in feet give the same photo.
    import rasterio

    sample = Path(__file__).resolve().parents[1] / "sample_imagery"
    with rasterio.open(sample / "dem.tif") as ds:
        z = ds.read(1).astype(np.float32)
        profile = ds.profile
    profile.update(dtype="float32", nodata=None)
    feet = tmp_path / "dem_ft.tif"
    with rasterio.open(feet, "w", **profile) as ds:
        ds.write(z / np.float32(0.3048), 1)
        ds.set_band_unit(1, "ft")
    cam = Camera(800.0, size=(160, 120))
    pose = Pose.from_heading_pitch_roll([331500.0, 6228500.0, 1500.0], 10.0, 5.0, 0.0)
    kw = dict(noise_std=0, blur_sigma=0)
    synthesize(sample / "ortho.tif", sample / "dem.tif", cam, pose, tmp_path / "m.png", **kw)
    synthesize(sample / "ortho.tif", feet, cam, pose, tmp_path / "ft.png", **kw)
    a = cv2.imread(str(tmp_path / "m.png"), cv2.IMREAD_GRAYSCALE).astype(int)
    b = cv2.imread(str(tmp_path / "ft.png"), cv2.IMREAD_GRAYSCALE).astype(int)
    assert np.abs(a - b).max() <= 1  # float32 rounding of the heights, nothing more


def test_a_pose_in_web_mercator_renders_the_camera_it_names(tmp_path: Path) -> None:
    """``--crs EPSG:3857`` with the pose pyproj gives in it renders the photo of the same camera
    as the pose in UTM (the truth written in UTM, with a warning saying so), not that of a
    camera 1.21 times nearer the ground (before: the footprint 29 px off in a 300 px photo)."""
    from pyproj import Transformer

    from georeg.geo.crs import meridian_convergence

    sample = Path(__file__).resolve().parents[1] / "sample_imagery"
    cam = Camera(290.2, size=(300, 200))
    pose = Pose.from_heading_pitch_roll([331600.0, 6229000.0, 2000.0], 30.0, 10.0, 0.0)
    x, y = Transformer.from_crs(32734, 3857, always_xy=True).transform(331600.0, 6229000.0)
    # Grid heading in 3857 = true heading - its convergence; true = UTM grid + UTM convergence.
    true = 30.0 + meridian_convergence(CRS.from_epsg(32734), 331600.0, 6229000.0)
    heading = true - meridian_convergence(CRS.from_epsg(3857), x, y)
    merc = Pose.from_heading_pitch_roll([x, y, 2000.0], heading, 10.0, 0.0)
    kw = dict(noise_std=0, blur_sigma=0)
    o, d = sample / "ortho.tif", sample / "dem.tif"
    synthesize(o, d, cam, pose, tmp_path / "utm.png", **kw)
    with pytest.warns(UserWarning, match="Pseudo-Mercator.*scale error 21.*UTM zone 34S"):
        t = synthesize(o, d, cam, merc, tmp_path / "merc.png", crs=3857, **kw)
    a = cv2.imread(str(tmp_path / "utm.png"), cv2.IMREAD_GRAYSCALE).astype(int)
    b = cv2.imread(str(tmp_path / "merc.png"), cv2.IMREAD_GRAYSCALE).astype(int)
    assert np.abs(a - b).mean() < 0.5, np.abs(a - b).mean()
    assert t["crs"]["epsg"] == 32734
    assert np.allclose(t["pose"]["center"], pose.center, atol=1e-4)
    assert t["pose"]["heading"] == pytest.approx(30.0, abs=1e-6)
