"""EPnP n-point solver on synthetic scenes with known poses (planar and non-planar)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _pnp_scenes import CAM, CAM_DIST, UTM, make_scene, scene_pose
from hypothesis import given, settings
from hypothesis import strategies as st

from georeg import DegenerateInputError, InputError, Pose
from georeg.pnp.npoint import epnp_normalized, pnp


@pytest.mark.parametrize("relief", [0.0, 1.0, 150.0], ids=["planar", "near-planar", "relief"])
@pytest.mark.parametrize("n", [4, 5, 6, 30, 500])
@pytest.mark.parametrize("polish", [0, 2])
def test_noise_free_recovery(relief: float, n: int, polish: int) -> None:
    rng = np.random.default_rng(n + int(relief))
    truth = scene_pose(37.0, 20.0, -10.0)
    X, uv = make_scene(rng, n, truth, CAM_DIST, relief)
    est = pnp(X, uv, CAM_DIST, polish_iterations=polish)
    assert np.abs(est.R - truth.R).max() < 1e-8
    assert np.abs(est.center - truth.center).max() < 1e-6


def test_tilted_plane_and_vertical_wall() -> None:
    """Planar case for planes that are not horizontal (a facade seen obliquely)."""
    rng = np.random.default_rng(11)
    truth = Pose.from_heading_pitch_roll(UTM + [0.0, 0.0, 50.0], 0.0, 80.0, 0.0)
    # Points on the vertical plane y = 300 m north of the camera.
    X = UTM + np.c_[rng.uniform(-100, 100, 25), np.full(25, 300.0), rng.uniform(0, 100, 25)]
    uv = truth.project(X, CAM)
    est = pnp(X, uv, CAM)
    assert np.abs(est.R - truth.R).max() < 1e-8
    assert np.abs(est.center - truth.center).max() < 1e-6


def test_utm_matches_local() -> None:
    """The same noisy scene in a local frame and in UTM gives the same answer (recentring)."""
    rng = np.random.default_rng(12)
    local = scene_pose(120.0, 10.0, 4.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 40, local, CAM)
    uv = uv + rng.normal(0.0, 1.0, uv.shape)
    a = pnp(X, uv, CAM)
    b = pnp(X + UTM, uv, CAM)
    assert np.abs(a.R - b.R).max() < 1e-9
    assert np.abs((b.center - UTM) - a.center).max() < 1e-6


def test_noisy_close_to_opencv_epnp() -> None:
    """Independent check: with noise, bare EPnP agrees with OpenCV's EPnP to noise level."""
    rng = np.random.default_rng(13)
    truth = scene_pose(300.0, 15.0, -5.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 100, truth, CAM)
    uv = uv + rng.normal(0.0, 0.5, uv.shape)
    est = pnp(X, uv, CAM, polish_iterations=0)
    ok, rvec, tvec = cv2.solvePnP(X, uv, CAM.K, None, flags=cv2.SOLVEPNP_EPNP)
    assert ok
    Rcv = cv2.Rodrigues(rvec)[0]
    Ccv = -Rcv.T @ tvec.ravel()
    err_ours = np.linalg.norm(est.center - truth.center)
    err_cv = np.linalg.norm(Ccv - truth.center)
    # Both are EPnP (different control points); both must be metre-level, neither far worse.
    assert err_ours < 3.0 and err_cv < 3.0
    assert err_ours < 3 * err_cv + 0.5


def test_epnp_normalized_core() -> None:
    rng = np.random.default_rng(14)
    truth = scene_pose(5.0, 0.0, 0.0)
    X, uv = make_scene(rng, 8, truth, CAM)
    R, C = epnp_normalized(X, CAM.normalized(uv), polish_iterations=0)
    assert np.abs(R - truth.R).max() < 1e-8
    assert np.abs(C - truth.center).max() < 1e-6


def test_rejects_too_few() -> None:
    rng = np.random.default_rng(15)
    X, uv = make_scene(rng, 3, scene_pose(0, 0, 0), CAM)
    with pytest.raises(DegenerateInputError, match="at least 4"):
        pnp(X, uv, CAM)


def test_rejects_collinear() -> None:
    truth = scene_pose(0, 0, 0)
    t = np.linspace(-200.0, 200.0, 10)
    X = truth.center + np.c_[t, 0.5 * t, np.full(10, -1500.0)]
    uv = truth.project(X, CAM)
    with pytest.raises(DegenerateInputError, match="collinear"):
        pnp(X, uv, CAM)


def test_rejects_non_finite_and_duplicates() -> None:
    rng = np.random.default_rng(16)
    X, uv = make_scene(rng, 10, scene_pose(0, 0, 0), CAM)
    Xn = X.copy()
    Xn[0, 2] = np.nan
    with pytest.raises(DegenerateInputError, match="NaN"):
        pnp(Xn, uv, CAM)
    Xd = X.copy()
    Xd[5] = Xd[9]
    with pytest.raises(DegenerateInputError, match="duplicate"):
        pnp(Xd, uv, CAM)


def test_rejects_unknown_method() -> None:
    with pytest.raises(InputError, match="method"):
        pnp(np.zeros((5, 3)), np.zeros((5, 2)), CAM, method="sqpnp")


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    heading=st.floats(0.0, 360.0),
    pitch=st.floats(-45.0, 45.0),
    roll=st.floats(-45.0, 45.0),
    n=st.integers(4, 60),
    planar=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_random_poses(
    heading: float, pitch: float, roll: float, n: int, planar: bool, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    truth = scene_pose(heading, pitch, roll)
    X, uv = make_scene(rng, n, truth, CAM_DIST, relief=0.0 if planar else 300.0)
    est = pnp(X, uv, CAM_DIST)
    assert np.abs(est.R - truth.R).max() < 1e-6
    assert np.abs(est.center - truth.center).max() < 1e-6
