"""The procedural sample scene: byte-for-byte determinism, relief, texture for NCC, priors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from georeg.camera import Camera, Pose
from georeg.geo.raster import read_dem, read_ortho
from georeg.sample_scene import make_sample_scene
from georeg.synth import project_landmarks

SMALL = {"extent_m": 600.0, "ortho_res": 1.0, "dem_res": 10.0, "photo_size": (300, 200)}


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("scene_a")
    make_sample_scene(out, seed=0, **SMALL)
    return out


def test_deterministic_bytes(scene: Path, tmp_path: Path) -> None:
    make_sample_scene(tmp_path, seed=0, **SMALL)
    names = sorted(p.name for p in scene.iterdir())
    assert names == sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 12
    for n in names:
        assert (scene / n).read_bytes() == (tmp_path / n).read_bytes(), n


def test_other_seed_differs(scene: Path, tmp_path: Path) -> None:
    make_sample_scene(tmp_path, seed=1, **SMALL)
    assert (scene / "dem.tif").read_bytes() != (tmp_path / "dem.tif").read_bytes()
    a = read_ortho(scene / "ortho.tif").data
    b = read_ortho(tmp_path / "ortho.tif").data
    assert np.abs(a - b).mean() > 5


def test_relief_and_crs(scene: Path) -> None:
    dem = read_dem(scene / "dem.tif")
    assert dem.crs.to_epsg() == 32734 and dem.resolution == (10.0, 10.0)
    relief = float(dem.data.max() - dem.data.min())
    s = 600.0 / 3000.0  # relief scales with the scene size: 150-400 m at full size
    assert 150 * s < relief < 400 * s
    left, bottom, right, top = dem.bounds
    assert (left, right - left, top - bottom) == (330000.0, 600.0, 600.0)
    assert 6_220_000 < bottom < 6_230_000


def test_texture_supports_ncc(scene: Path) -> None:
    """Random 32 x 32 ortho patches are found at their own position by NCC, unambiguously."""
    g = read_ortho(scene / "ortho.tif").data
    rng = np.random.default_rng(0)
    good = 0
    trials = 30
    for _ in range(trials):
        r, c = rng.integers(40, g.shape[0] - 72, 2)
        tpl = g[r : r + 32, c : c + 32]
        search = g[r - 16 : r + 48, c - 16 : c + 48]
        ncc = cv2.matchTemplate(search, tpl, cv2.TM_CCOEFF_NORMED)
        pk = np.unravel_index(np.argmax(ncc), ncc.shape)
        second = ncc.copy()
        second[max(0, pk[0] - 4) : pk[0] + 5, max(0, pk[1] - 4) : pk[1] + 5] = -1
        if pk == (16, 16) and ncc[pk] - second.max() > 0.1:
            good += 1
    assert good >= 0.9 * trials


def test_photos_truth_and_priors(scene: Path) -> None:
    cam = Camera.from_json(scene / "camera.json")
    assert cam.size == (300, 200)
    # Mapping-camera field of view (UltraCam-like): ~55 x 38 degrees.
    assert 2 * math.degrees(math.atan(150 / cam.fx)) == pytest.approx(54.6, abs=0.5)
    dem = read_dem(scene / "dem.tif")
    pitches = {}
    for name in ("nadir", "oblique30", "oblique45"):
        t = json.loads((scene / f"{name}.truth.json").read_text())
        a = json.loads((scene / f"{name}.approx.json").read_text())
        pose = Pose(np.array(t["pose"]["R"]), np.array(t["pose"]["center"]))
        pitches[name] = t["pose"]["pitch"]
        assert t["crs"]["epsg"] == 32734 and t["valid_fraction"] > 0.9
        img = cv2.imread(str(scene / t["photo"]))
        assert img.shape == (200, 300, 3) and img.std() > 10
        # The prior is off by 50-100 m horizontally and 3-5 degrees per angle.
        dxy = math.hypot(a["x"] - pose.center[0], a["y"] - pose.center[1])
        assert 50 <= dxy <= 100.01
        for k in ("heading", "pitch", "roll"):
            d = (a[k] - t["pose"][k] + 180) % 360 - 180
            assert 3 - 1e-6 <= abs(d) <= 5 + 1e-6
        assert set(a) >= {"crs", "x", "y", "z", "sigma_xy_m", "sigma_z_m", "sigma_angle_deg"}
        # The image centre sees terrain, and that ground point projects back to the centre.
        from georeg.synth import photo_ground_points

        P, ok = photo_ground_points(dem, cam, pose, [[149.5, 99.5]])
        assert ok[0]
        uv, vis = project_landmarks(P, cam, pose, dem)
        assert vis[0] and np.allclose(uv[0], [149.5, 99.5], atol=1e-4)
    assert pitches["nadir"] == pytest.approx(0.0, abs=1e-9)
    assert pitches["oblique30"] == pytest.approx(30.0) and pitches["oblique45"] == pytest.approx(45)
