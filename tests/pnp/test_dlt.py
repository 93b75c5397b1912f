"""DLT (the paper's P6P argument, Section III.A) on synthetic scenes with known poses."""

from __future__ import annotations

import numpy as np
import pytest
from _pnp_scenes import CAM, CAM_DIST, make_scene, scene_pose
from hypothesis import given, settings
from hypothesis import strategies as st

from georeg import Camera, DegenerateInputError, InputError
from georeg.pnp.dlt import dlt, dlt_matrix, dlt_normalized


@pytest.mark.parametrize("n", [6, 7, 30, 200])
@pytest.mark.parametrize("camera", [CAM, CAM_DIST], ids=["pinhole", "distorted"])
def test_noise_free_recovery(n: int, camera: Camera) -> None:
    rng = np.random.default_rng(n)
    truth = scene_pose(37.0, 20.0, -10.0)
    X, uv = make_scene(rng, n, truth, camera)
    est = dlt(X, uv, camera)
    assert np.abs(est.R - truth.R).max() < 1e-8
    assert np.abs(est.center - truth.center).max() < 1e-6  # metres, UTM-sized coordinates


def test_matrix_is_projection() -> None:
    rng = np.random.default_rng(1)
    truth = scene_pose(200.0, 5.0, 3.0)
    X, uv = make_scene(rng, 20, truth, CAM_DIST)
    T = dlt_matrix(X, uv, CAM_DIST)
    assert T.shape == (3, 4)
    assert np.linalg.det(T[:, :3]) == pytest.approx(1.0)
    # Noise-free, T equals [R | -R C] exactly (scale fixed by det = 1).
    expected = np.hstack([truth.R, (-truth.R @ truth.center)[:, None]])
    assert np.allclose(T, expected, rtol=0, atol=1e-6 * np.abs(expected).max())
    h = np.c_[X, np.ones(len(X))] @ T.T
    assert np.abs(h[:, :2] / h[:, 2:] - CAM_DIST.normalized(uv)).max() < 1e-10


def test_normalized_core_matches() -> None:
    rng = np.random.default_rng(2)
    truth = scene_pose(10.0, 0.0, 0.0)
    X, uv = make_scene(rng, 12, truth, CAM)
    R, C, _ = dlt_normalized(X, CAM.normalized(uv))
    assert np.abs(R - truth.R).max() < 1e-8
    assert np.abs(C - truth.center).max() < 1e-6


def test_noisy_estimate_is_close() -> None:
    """With 0.5 px noise the algebraic estimate is a usable seed (metres, tenths of a degree).

    The DLT fits all 11 projective degrees of freedom, so near-nadir with modest relief its
    error is several times the 6-dof maximum-likelihood bound (~0.15 m here)."""
    rng = np.random.default_rng(3)
    truth = scene_pose(75.0, 10.0, 5.0)
    X, uv = make_scene(rng, 100, truth, CAM)
    est = dlt(X, uv + rng.normal(0.0, 0.5, uv.shape), CAM)
    assert np.linalg.norm(est.center - truth.center) < 5.0
    assert np.abs(est.R - truth.R).max() < 5e-3
    assert np.linalg.det(est.R) == pytest.approx(1.0)


def test_rejects_too_few_points() -> None:
    rng = np.random.default_rng(4)
    X, uv = make_scene(rng, 5, scene_pose(0, 0, 0), CAM)
    with pytest.raises(DegenerateInputError, match="at least 6"):
        dlt(X, uv, CAM)


def test_rejects_coplanar() -> None:
    rng = np.random.default_rng(5)
    X, uv = make_scene(rng, 30, scene_pose(0, 10, 0), CAM, relief=0.0)
    with pytest.raises(DegenerateInputError, match="coplanar.*(p4p_planar|pnp)"):
        dlt(X, uv, CAM)


def test_rejects_tilted_plane() -> None:
    """Coplanarity is detected for any plane, not only horizontal ones."""
    rng = np.random.default_rng(6)
    truth = scene_pose(30, 0, 0)
    a = rng.uniform(-500, 500, (20, 2))
    X = truth.center + np.c_[a, -1500 + 0.3 * a[:, 0] - 0.2 * a[:, 1]]
    uv = truth.project(X, CAM)
    with pytest.raises(DegenerateInputError, match="coplanar"):
        dlt(X, uv, CAM)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_rejects_non_finite(bad: float) -> None:
    rng = np.random.default_rng(7)
    X, uv = make_scene(rng, 10, scene_pose(0, 0, 0), CAM)
    X2 = X.copy()
    X2[3, 1] = bad
    with pytest.raises(DegenerateInputError, match="world_points"):
        dlt(X2, uv, CAM)
    uv2 = uv.copy()
    uv2[0, 0] = bad
    with pytest.raises(DegenerateInputError, match="image_points"):
        dlt(X, uv2, CAM)


def test_rejects_duplicates() -> None:
    rng = np.random.default_rng(8)
    X, uv = make_scene(rng, 10, scene_pose(0, 0, 0), CAM)
    X[7] = X[2]
    with pytest.raises(DegenerateInputError, match="duplicate"):
        dlt(X, uv, CAM)


def test_rejects_bad_shapes() -> None:
    with pytest.raises(InputError, match=r"\(n, 3\)"):
        dlt(np.zeros((8, 2)), np.zeros((8, 2)), CAM)
    with pytest.raises(InputError, match=r"\(n, 2\)"):
        dlt(np.zeros((8, 3)), np.zeros((8, 3)), CAM)
    with pytest.raises(InputError, match="differ in length"):
        dlt(np.zeros((8, 3)), np.zeros((7, 2)), CAM)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    heading=st.floats(0.0, 360.0),
    pitch=st.floats(-45.0, 45.0),
    roll=st.floats(-45.0, 45.0),
    n=st.integers(6, 60),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_random_poses(
    heading: float, pitch: float, roll: float, n: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    truth = scene_pose(heading, pitch, roll)
    X, uv = make_scene(rng, n, truth, CAM_DIST, relief=300.0)
    est = dlt(X, uv, CAM_DIST)
    assert np.abs(est.R - truth.R).max() < 1e-6
    assert np.abs(est.center - truth.center).max() < 1e-6
