"""Photo pyramids: the level's pixel mapping, decimated reads of every format, the level's
camera, the choice of level, and a solve of a photo ten times finer than its reference.

Truth of the pixel mapping is analytic (a linear ramp's block means); the solve's photo is
rendered by the independent renderer (``tests/independent_render.py``), its pose known.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
from pyproj import CRS

import georeg
from georeg.camera import Camera, Pose
from georeg.errors import InputError
from georeg.photo import decimate, read_photo, read_photo_level
from georeg.pipeline import pyramid_level
from georeg.pipeline.photo_input import MIN_LEVEL_SIDE_PX
from georeg.testing import render as ir  # the independent renderer (tests/independent_render.py)

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def _ramp(h: int, w: int) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return 0.37 * u + 0.11 * v + 3.0


@pytest.mark.parametrize("level", [1, 2, 3, 4])
def test_decimate_maps_pixel_centres(level: int) -> None:
    # A linear ramp's block mean is the ramp at the block's centre: level position u maps to
    # s (u + 0.5) - 0.5 at full resolution, the convention Camera.at_level follows.
    h, w = 203, 317
    out = decimate(_ramp(h, w), level)
    s = 2**level
    assert out.shape == (h // s, w // s)
    vl, ul = np.mgrid[0 : h // s, 0 : w // s].astype(np.float64)
    expect = 0.37 * (s * (ul + 0.5) - 0.5) + 0.11 * (s * (vl + 0.5) - 0.5) + 3.0
    np.testing.assert_allclose(out, expect, rtol=0, atol=1e-3)  # float32 of values ~100


def test_decimate_level_zero_is_the_image() -> None:
    img = (np.arange(12, dtype=np.uint8).reshape(3, 4)).copy()
    np.testing.assert_array_equal(decimate(img, 0), img.astype(np.float32))


@pytest.mark.parametrize("fmt", ["tif", "tif-overviews", "png", "jpg"])
@pytest.mark.parametrize("level", [1, 3, 4])
def test_read_photo_level_matches_block_means(tmp_path: Path, fmt: str, level: int) -> None:
    rng = np.random.default_rng(3)
    h, w = 357, 530
    # Smooth texture so that JPEG's loss stays small next to the values compared.
    base = cv2.GaussianBlur(rng.uniform(0, 255, (h, w, 3)), (0, 0), 3.0)
    rgb = np.clip(base * 1.8 - 100, 0, 255).astype(np.uint8)
    path = tmp_path / f"photo.{fmt.split('-')[0]}"
    if fmt.startswith("tif"):
        with rasterio.open(
            path, "w", driver="GTiff", width=w, height=h, count=3, dtype="uint8", photometric="RGB"
        ) as ds:
            ds.write(np.moveaxis(rgb, -1, 0))
            if fmt == "tif-overviews":
                ds.build_overviews([2, 4, 8, 16], rasterio.enums.Resampling.average)
    else:
        cv2.imwrite(str(path), rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 98])
    full = read_photo(path)
    expect = decimate(full, level)
    got = read_photo_level(path, level)
    assert got.dtype == np.float32
    assert got.shape == expect.shape == (h // 2**level, w // 2**level)
    diff = np.abs(got.astype(float) - expect)
    if fmt != "jpg":
        # Block means of the same pixels (read in bands of rows), up to float32.
        assert diff.max() < 1e-3
    else:
        # libjpeg's scaled IDCT: within a few grey levels of the block means, no offset.
        assert np.median(diff) < 1.0 and diff.max() < 8.0
        assert abs(float(np.mean(got - expect))) < 0.5


def test_read_photo_level_zero_is_read_photo() -> None:
    p = SAMPLE / "nadir.jpg"
    np.testing.assert_array_equal(read_photo_level(p, 0), read_photo(p))


def test_read_photo_level_checks_the_camera_size(tmp_path: Path) -> None:
    p = tmp_path / "p.png"
    cv2.imwrite(str(p), np.zeros((100, 120), np.uint8))
    with pytest.raises(InputError, match="does not match the camera size"):
        read_photo_level(p, 2, Camera(100.0, size=(100, 120)))


def test_camera_at_level_projects_consistently() -> None:
    cam = Camera(
        (1520.0, 1510.0), (760.3, 498.1), (1501, 1003), distortion=(-0.04, 0.01, 0, 1e-3, -5e-4)
    )
    pose = Pose.from_heading_pitch_roll(np.array([0.0, 0.0, 1000.0]), 30.0, 4.0, -2.0)
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-300, 300, (50, 2)), rng.uniform(-20, 40, 50)])
    uv = pose.project(X, cam)
    for level in (1, 2, 3):
        s = 2**level
        lc = cam.at_level(level)
        assert lc.size == (1501 // s, 1003 // s)
        np.testing.assert_allclose(pose.project(X, lc), (uv + 0.5) / s - 0.5, atol=1e-9)
    assert cam.at_level(0) is cam


def test_pyramid_level_rule() -> None:
    size = (12000, 8000)
    assert pyramid_level(0.1, 0.1, size) == 0
    assert pyramid_level(0.1, 0.05, size) == 0  # a finer reference: full resolution
    assert pyramid_level(0.1, 0.19, size) == 0  # level 1 would be coarser than the reference
    assert pyramid_level(0.1, 0.2, size) == 1
    assert pyramid_level(0.1, 1.0, size) == 3
    assert pyramid_level(0.1, 3.0, size) == 4
    assert pyramid_level(0.1, 1.0, None) == 0  # size unknown before decoding
    # A small photo keeps MIN_LEVEL_SIDE_PX on its short side.
    level = pyramid_level(0.1, 0.4, (1500, 300))
    assert 300 >> level >= MIN_LEVEL_SIDE_PX and 300 >> (level + 1) < MIN_LEVEL_SIDE_PX


def test_pyramid_level_refuses_a_reference_too_coarse() -> None:
    with pytest.raises(InputError, match=r"p\.jpg: .* cover only about 50x33 pixels"):
        pyramid_level(0.1, 3.0, (1500, 1000), "p.jpg")


def test_solve_cli_refuses_a_bad_level(capsys: pytest.CaptureFixture[str]) -> None:
    from georeg.cli import main

    code = main(
        [
            "solve",
            str(SAMPLE / "nadir.jpg"),
            "--ortho",
            str(SAMPLE / "ortho.tif"),
            "--dem",
            str(SAMPLE / "dem.tif"),
            "--camera",
            str(SAMPLE / "camera.json"),
            "--approx",
            str(SAMPLE / "nadir.approx.json"),
            "--photo-level",
            "two",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "--photo-level must be 'auto' or a whole number >= 0, got 'two'" in err


@pytest.fixture(scope="module")
def fine_photo(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 2000x1500 JPEG at 0.12 m GSD of the bundled scene, whose ortho has 1 m pixels
    (GSD ratio 8.3), rendered by the independent renderer."""
    w, h = 2000, 1500
    f = 0.97 * w
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        zg = float(next(ds.sample([(331500.0, 6228500.0)]))[0])
    C = np.array([331500.0, 6228500.0, zg + 0.12 * f])
    hpr = (25.0, 2.0, -1.5)
    R = ir.world_to_camera_hpr(*hpr)
    cam = ir.PinholeCamera(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    out = ir.render(
        ir.Ortho(SAMPLE / "ortho.tif"),
        ir.Dem(SAMPLE / "dem.tif"),
        "EPSG:32734",
        cam,
        R,
        C,
        supersample=1,
        photometric=ir.Photometric(noise_sigma=2.0, blur_sigma_px=0.5, gamma=0.9),
        seed=5,
        dtype="uint8",
    )
    path = tmp_path_factory.mktemp("pyramid") / "fine.jpg"
    cv2.imwrite(str(path), out.image, [cv2.IMWRITE_JPEG_QUALITY, 92])
    return {"path": path, "C": C, "hpr": hpr, "camera": Camera(f, size=(w, h))}


def test_solve_at_level_three_of_a_photo_eight_times_finer(fine_photo: dict[str, Any]) -> None:
    C = np.asarray(fine_photo["C"])
    h0, p0, r0 = (float(a) for a in fine_photo["hpr"])
    camera = fine_photo["camera"]
    assert isinstance(camera, Camera)
    approx = georeg.ApproxPose(
        crs=CRS("EPSG:32734"),
        x=C[0] + 4.0,
        y=C[1] - 3.0,
        z=C[2] + 3.0,
        heading=h0 + 0.6,
        pitch=p0 - 0.4,
        roll=r0 + 0.3,
        sigma_xy_m=10.0,
        sigma_z_m=10.0,
        sigma_angle_deg=1.0,
    )
    res = georeg.georegister(
        fine_photo["path"],
        SAMPLE / "ortho.tif",
        SAMPLE / "dem.tif",
        camera,
        approx,
    )
    assert res.photo_level == 3  # GSD 0.12 m x 8 = 0.96 m, just finer than the ortho's 1 m
    c = np.asarray(res.center)
    # Within three times the matches' Cramér-Rao bound (the bound is ~0.1 reference pixel
    # here: 250x187 level pixels hold only a few dozen templates).
    crb = res.crb_std
    assert math.hypot(c[0] - C[0], c[1] - C[1]) <= 3.0 * math.hypot(crb["x"], crb["y"])
    assert abs(((res.heading_deg - h0) + 180) % 360 - 180) < 0.01
    # Everything in full-resolution pixels: the matches sit where the true pose projects
    # their ground points (well within one level-3 pixel, 8 px), inside the full image.
    cam = ir.PinholeCamera(fx=camera.fx, fy=camera.fy, cx=999.5, cy=749.5, width=2000, height=1500)
    good = [m for m in res.matches if m.ok]
    X = np.array([m.xyz for m in good])
    u, v = cam.project(ir.world_to_camera_hpr(h0, p0, r0), C, X)
    uv = np.array([m.uv for m in good])
    d = np.hypot(uv[:, 0] - u, uv[:, 1] - v)
    assert np.median(d) < 1.0 and uv[:, 0].max() > 1000 and uv[:, 1].max() > 750


def test_to_full_resolution_scales_positions_and_sigma() -> None:
    from georeg.features.matching import Match
    from georeg.pipeline import to_full_resolution

    m = Match(
        "a",
        np.array([10.0, 20.0]),
        np.array([11.0, 19.0]),
        0.9,
        0.3,
        0.05,
        True,
        cov=np.array([[0.0025, 0.001], [0.001, 0.004]]),
    )
    f = to_full_resolution(m, 3)
    np.testing.assert_allclose(f.uv, [83.5, 163.5])  # 8 (u + 0.5) - 0.5
    np.testing.assert_allclose(f.uv_pred, [91.5, 155.5])
    assert f.sigma_px == pytest.approx(0.4)
    np.testing.assert_allclose(f.cov, 64 * m.cov)
    assert m.uv[0] == 10.0  # the level's match is left as it was
