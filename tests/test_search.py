"""Coarse global search against photos rendered here, with no code from georeg.

The renderer follows ``docs/conventions.md`` directly: for a nadir camera with heading ``t``
(clockwise from grid north, image-up along azimuth ``t``), image right points along
(cos t, -sin t) and image up along (sin t, cos t) in (east, north); a pixel (u, v) sees the
ground at ``C + H / f * ((u - cx) * right + (cy - v) * up)`` on flat ground.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from result_schema import assert_valid

from georeg import Camera, InputError
from georeg.formats import georeg_result_to_dict
from georeg.search import SearchOptions, global_search

RES = 5.0  # ortho cell (m)
N = 1600  # ortho side (px): 8 km
X0, Y1 = 300000.0, 6200000.0  # top-left corner of the ortho
W, H, F = 300, 200, 1000.0


def _texture(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.zeros((N, N), np.float32)
    for sigma, amp in ((2.0, 1.0), (6.0, 2.0), (20.0, 3.0)):
        t += amp * cv2.GaussianBlur(rng.normal(size=(N, N)).astype(np.float32), (0, 0), sigma)
    return (t - t.min()) / (t.max() - t.min())


def _render(ortho: np.ndarray, cx_m: float, cy_m: float, height: float, heading: float):
    t = math.radians(heading)
    right = np.array([math.cos(t), -math.sin(t)])
    up = np.array([math.sin(t), math.cos(t)])
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    s = height / F
    gx = cx_m + s * ((u - (W - 1) / 2) * right[0] + ((H - 1) / 2 - v) * up[0])
    gy = cy_m + s * ((u - (W - 1) / 2) * right[1] + ((H - 1) / 2 - v) * up[1])
    col = ((gx - X0) / RES - 0.5).astype(np.float32)
    row = ((Y1 - gy) / RES - 0.5).astype(np.float32)
    return cv2.remap(ortho, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


TRANSFORM = (RES, 0.0, X0, 0.0, -RES, Y1)
AREA = (X0 + 2000.0, Y1 - 6000.0, X0 + 6000.0, Y1 - 2000.0)  # 4 km square, inside the ortho
CAM = Camera(focal_px=F, size=(W, H))


@pytest.fixture(scope="module")
def ortho() -> np.ndarray:
    return _texture(7)


@pytest.mark.parametrize("seed", range(4))
def test_finds_position_heading_and_height(ortho: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    x = rng.uniform(AREA[0], AREA[2])
    y = rng.uniform(AREA[1], AREA[3])
    hgt = rng.uniform(3500.0, 6500.0)
    hd = rng.uniform(0.0, 360.0)
    photo = _render(ortho, x, y, hgt, hd)
    # Another sensor: gamma, gain and noise.
    photo = 200.0 * photo**0.7 + 20.0 + rng.normal(0, 3.0, photo.shape)
    res = global_search(photo, CAM, ortho, TRANSFORM, AREA, (3000.0, 7000.0))
    best = res.candidates[0]
    assert res.significant, res
    # Within two cells of the coarse grid, a heading step and a height step (plus the rest
    # of a step lost to the discretisation).
    assert math.hypot(best.x - x, best.y - y) <= 2.0 * res.resolution_m
    dh = (best.heading_deg - hd + 180.0) % 360.0 - 180.0
    assert abs(dh) <= res.heading_step_deg
    assert abs(math.log(best.height_m / hgt)) <= 1.5 * res.height_step


def test_photo_of_another_place_is_not_significant(ortho: np.ndarray) -> None:
    other = _texture(99)
    photo = _render(other, X0 + 4000.0, Y1 - 4000.0, 5000.0, 30.0)
    res = global_search(photo, CAM, ortho, TRANSFORM, AREA, (3000.0, 7000.0))
    assert not res.significant, res.candidates[0]


def test_photo_of_noise_is_not_significant(ortho: np.ndarray) -> None:
    photo = np.random.default_rng(5).normal(100.0, 20.0, (H, W)).astype(np.float32)
    res = global_search(photo, CAM, ortho, TRANSFORM, AREA, (3000.0, 7000.0))
    assert not res.significant, res.candidates[0]


def test_bad_inputs_are_input_errors(ortho: np.ndarray) -> None:
    photo = np.zeros((H, W), np.float32)
    with pytest.raises(InputError, match="height range"):
        global_search(photo, CAM, ortho, TRANSFORM, AREA, (0.0, 100.0))
    with pytest.raises(InputError, match="search area"):
        global_search(photo, CAM, ortho, TRANSFORM, (1, 1, 0, 0), (3000.0, 7000.0))
    with pytest.raises(InputError, match="heading_step_deg"):
        SearchOptions(heading_step_deg=0.0)


def _geotiffs(ortho: np.ndarray, tmp_path):
    """The ortho as a GeoTIFF (EPSG:32734, 5 m) and a flat DEM at 100 m (50 m cells)."""
    import rasterio
    from rasterio.transform import from_origin

    o_path, d_path = tmp_path / "ortho.tif", tmp_path / "dem.tif"
    prof = {"driver": "GTiff", "crs": "EPSG:32734", "count": 1}
    with rasterio.open(
        o_path,
        "w",
        **prof,
        width=N,
        height=N,
        dtype="uint8",
        transform=from_origin(X0, Y1, RES, RES),
    ) as ds:
        ds.write((255 * ortho).astype(np.uint8), 1)
    with rasterio.open(
        d_path,
        "w",
        **prof,
        width=160,
        height=160,
        dtype="float32",
        transform=from_origin(X0, Y1, 50.0, 50.0),
    ) as ds:
        ds.write(np.full((160, 160), 100.0, np.float32), 1)
    return o_path, d_path


def test_georegister_without_approximate_pose(ortho: np.ndarray, tmp_path) -> None:
    """The whole pipeline from the search's prior: real GeoTIFFs, a flat DEM, the pose from
    the guided solve checked against the rendered truth (GSD 5 m)."""
    import georeg

    o_path, d_path = _geotiffs(ortho, tmp_path)
    x, y, hgt, hd = X0 + 3700.0, Y1 - 4400.0, 4800.0, 237.0
    photo = 200.0 * _render(ortho, x, y, hgt, hd) + 20.0
    r = georeg.georegister(
        photo.astype(np.float32),
        o_path,
        d_path,
        CAM,
        None,
        search_area=AREA,
        search_crs="EPSG:32734",
        height_range=(3000.0, 7000.0),
    )
    assert math.hypot(r.center[0] - x, r.center[1] - y) < RES
    assert abs(r.center[2] - (100.0 + hgt)) < 2 * RES
    assert abs((r.heading_deg - hd + 180.0) % 360.0 - 180.0) < 0.2
    assert any("global search" in w for w in r.warnings)
    # Its RESULT.json (what ``georeg solve`` without --approx writes) is valid.
    d = georeg_result_to_dict(r, camera=CAM, command="solve")
    assert_valid(d)
    assert any("global search" in w for w in d["warnings"])


def test_a_peak_that_is_not_significant_alone_is_decided_by_the_consensus(
    ortho: np.ndarray, tmp_path, monkeypatch
) -> None:
    """Low-resolution views of one landscape correlate well almost everywhere, so a right
    peak may not stand out of the search's null; its guided solve's consensus then decides,
    at the a-contrario level over the candidates tried. Forced here by an unreachable z:
    the photo is still found, a photo of noise still is not."""
    import georeg
    import georeg.find_pose as fp

    o_path, d_path = _geotiffs(ortho, tmp_path)
    monkeypatch.setattr(fp, "SearchOptions", lambda: SearchOptions(min_z=1e9))
    x, y, hgt, hd = X0 + 3700.0, Y1 - 4400.0, 4800.0, 237.0
    kw = dict(search_area=AREA, search_crs="EPSG:32734", height_range=(3000.0, 7000.0))
    photo = 200.0 * _render(ortho, x, y, hgt, hd) + 20.0
    r = georeg.georegister(photo.astype(np.float32), o_path, d_path, CAM, None, **kw)
    assert math.hypot(r.center[0] - x, r.center[1] - y) < RES
    assert any("not significant alone" in w for w in r.warnings)
    noise = np.random.default_rng(3).uniform(20, 220, (H, W)).astype(np.float32)
    with pytest.raises(georeg.ResectionError, match="not found in the search area") as e:
        georeg.georegister(noise, o_path, d_path, CAM, None, **kw)
    # Both the area and the heights were given: only the approximate pose is left to ask for.
    assert "narrow it with" not in str(e.value) and "give an approximate pose" in str(e.value)


@pytest.mark.parametrize("n", [1, 10, 100, 1000])
def test_z_threshold_is_the_gaussian_tail_for_the_false_alarms(n: int) -> None:
    """``n`` standard normals exceed the threshold ``false_alarms`` times on average (the
    tail from math.erfc, not the inverse the code uses)."""
    from georeg.search import z_threshold

    z = z_threshold(0.01, n)
    assert n * 0.5 * math.erfc(z / math.sqrt(2.0)) == pytest.approx(0.01, rel=1e-9)
