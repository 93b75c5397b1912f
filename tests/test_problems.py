"""Synthetic LDPs: the stored truth must be self-consistent and match the requested statistics."""

from __future__ import annotations

import numpy as np
import pytest

from georeg import Camera, Pose
from georeg.errors import DegenerateInputError, InputError
from georeg.problems import (
    LDProblem,
    aerial_problem,
    camera_from_problem,
    gross_count,
    ls_floor,
)
from georeg.rotation import rotation_angle_deg


@pytest.mark.parametrize("view", ["nadir", "oblique"])
@pytest.mark.parametrize("m,w", [(30, 0.8), (200, 0.4), (1000, 0.1), (7, 0.5)])
def test_counts_and_shapes(view: str, m: int, w: float) -> None:
    p = aerial_problem(m, w, view=view, seed=m)
    assert p.world.shape == (m, 3) and p.image.shape == (m, 2)
    assert p.sigma_px.shape == (m,) and p.inlier.shape == (m,) and p.inlier.dtype == bool
    # Exactly round((1 - w) m) gross errors, computed independently of gross_count.
    expected = {(30, 0.8): 6, (200, 0.4): 120, (1000, 0.1): 900, (7, 0.5): 4}[(m, w)]
    assert p.n_outliers == expected == gross_count(m, w)
    assert p.n_inliers == m - expected
    assert np.all(np.isfinite(p.world)) and np.all(np.isfinite(p.image))


def test_gross_count_rounding() -> None:
    assert gross_count(30, 0.8) == 6
    assert gross_count(5, 0.9) == 1  # 0.5 rounds up even though (1 - 0.9) * 5 < 0.5 in floats
    assert gross_count(20, 0.75) == 5
    assert gross_count(10, 1.0) == 0
    assert gross_count(10, 0.0) == 10


@pytest.mark.parametrize("view", ["nadir", "oblique"])
def test_truth_is_consistent(view: str) -> None:
    p = aerial_problem(2000, 0.5, view=view, seed=11, noise_px=1.0, min_gross_px=10.0)
    # The stored exact projections are the projections of the stored points through the truth,
    # computed here by the pinhole formula directly rather than through Pose.project.
    Xc = (p.world - p.pose.center) @ p.pose.R.T
    assert np.all(Xc[:, 2] > 0)
    uv = Xc[:, :2] / Xc[:, 2:] * 2000.0 + 999.5
    np.testing.assert_allclose(p.true_image, uv, atol=1e-6)
    # Good points: N(0, 1 px) per axis around the truth.
    d = p.image[p.inlier] - uv[p.inlier]
    assert abs(d.mean()) < 0.1
    assert 0.93 < d.std() < 1.07
    assert np.abs(d).max() < 6.0
    # Gross errors: at least 10 px away, inside the image, spread over it.
    g = p.image[~p.inlier]
    assert np.linalg.norm(g - uv[~p.inlier], axis=1).min() >= 10.0
    assert g.min() >= -0.5 and g.max() <= 1999.5
    assert np.all(np.abs(g.mean(axis=0) - 999.5) < 60.0)  # uniform mean, 1000 samples
    # The landmarks themselves were sampled uniformly over the image.
    assert p.true_image.min() >= -0.5 - 1e-6 and p.true_image.max() <= 1999.5 + 1e-6
    assert np.all(np.abs(p.true_image.mean(axis=0) - 999.5) < 40.0)
    # reprojection_error agrees with the direct computation.
    np.testing.assert_allclose(p.reprojection_error(), np.linalg.norm(p.image - uv, axis=1))


def test_landmarks_lie_on_terrain_with_relief() -> None:
    p = aerial_problem(500, 0.8, view="oblique", seed=5, relief_m=120.0, ground_m=300.0)
    assert p.terrain is not None
    np.testing.assert_allclose(p.world[:, 2], p.terrain.height(p.world[:, :2]), atol=1e-6)
    relief = np.ptp(p.world[:, 2])
    assert 5.0 < relief <= 120.0
    assert abs(np.mean(p.world[:, 2]) - 300.0) < 60.0
    # Each landmark is the *first* terrain hit of its ray: sample the segment from the camera
    # to the landmark and check it stays above the terrain.
    s = np.linspace(0.0, 0.995, 200)[:, None, None]
    P = p.pose.center + s * (p.world - p.pose.center)
    above = P[..., 2] - p.terrain.height(P[..., :2].reshape(-1, 2)).reshape(P.shape[:2])
    assert above.min() > -1e-6


def test_planar_problem_is_flat() -> None:
    p = aerial_problem(100, 0.8, seed=2, planar=True, ground_m=42.0)
    np.testing.assert_allclose(p.world[:, 2], 42.0, atol=1e-6)


@pytest.mark.parametrize("view", ["nadir", "oblique"])
def test_geometry_matches_the_paper_case(view: str) -> None:
    for seed in range(5):
        p = aerial_problem(50, 0.8, view=view, seed=seed)
        h, pitch, roll = p.pose.heading_pitch_roll()
        assert abs(roll) <= 3.0 + 1e-9
        if view == "nadir":
            assert abs(pitch) <= 3.0 + 1e-9
        else:
            assert 30.0 - 1e-9 <= pitch <= 45.0 + 1e-9
        assert 0.0 <= h < 360.0
        # Flying height about 1 km above the landmarks.
        height = p.pose.center[2] - p.world[:, 2]
        assert 850.0 < height.min() and height.max() < 1150.0
        # Camera: f = 2000 px, 2000 x 2000, principal point at the image centre.
        cam = camera_from_problem(p)
        assert cam.size == (2000, 2000) and cam.fx == cam.fy == 2000.0
        assert cam.pp == (999.5, 999.5)


def test_headings_are_random() -> None:
    hs = [aerial_problem(10, 1.0, seed=s).pose.heading_pitch_roll()[0] for s in range(20)]
    assert np.ptp(hs) > 180.0


def test_utm_sized_coordinates() -> None:
    p = aerial_problem(100, 0.6, seed=8)
    assert np.all(np.abs(p.world[:, 0] - 500000.0) < 3000.0)
    assert np.all(np.abs(p.world[:, 1] - 6200000.0) < 3000.0)
    assert np.all(np.abs(p.pose.center[:2] - [500000.0, 6200000.0]) <= 500.0)
    q = aerial_problem(100, 0.6, seed=8, origin=(300000.0, 4100000.0))
    assert np.all(np.abs(q.world[:, 1] - 4100000.0) < 3000.0)


def test_deterministic_per_seed() -> None:
    a = aerial_problem(300, 0.3, view="oblique", seed=123)
    b = aerial_problem(300, 0.3, view="oblique", seed=123)
    c = aerial_problem(300, 0.3, view="oblique", seed=124)
    for f in ("world", "image", "sigma_px", "inlier", "true_image"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_array_equal(a.pose.R, b.pose.R)
    assert not np.allclose(a.world, c.world)


def test_near_outliers() -> None:
    p = aerial_problem(400, 0.5, seed=3, outliers="near", min_gross_px=10.0)
    d = np.linalg.norm(p.image - p.true_image, axis=1)[~p.inlier]
    assert d.min() >= 10.0 and d.max() <= 40.0 + 1e-9


def test_zero_noise_and_all_inliers() -> None:
    p = aerial_problem(40, 1.0, seed=1, noise_px=0.0)
    assert p.n_outliers == 0
    np.testing.assert_allclose(p.image, p.true_image)
    assert p.reprojection_error().max() < 1e-6


def test_pose_error_and_success() -> None:
    p = aerial_problem(20, 0.8, seed=4)
    assert p.pose_error(p.pose) == (0.0, 0.0)
    moved = Pose(p.pose.R, p.pose.center + [3.0, 0.0, 4.0])
    dc, dr = p.pose_error(moved)
    assert dc == pytest.approx(5.0) and dr == pytest.approx(0.0, abs=1e-6)
    assert not p.is_success(moved)  # 5 m is not < 5 m
    assert p.is_success(Pose(p.pose.R, p.pose.center + [3.0, 0.0, 3.9]))
    assert not p.is_success(None)


def test_shifted_keeps_geometry() -> None:
    p = aerial_problem(50, 0.7, seed=9)
    q = p.shifted(p.world.mean(axis=0))
    assert np.abs(q.world).max() < 5000.0
    np.testing.assert_allclose(q.pose.project(q.world, q.camera), p.true_image, atol=1e-6)


def test_ls_floor_matches_opencv_on_true_inliers() -> None:
    cv2 = pytest.importorskip("cv2")
    p = aerial_problem(300, 0.5, view="oblique", seed=21)
    f = ls_floor(p)
    # Independent estimate: OpenCV's iterative LM on the true inliers in a centred frame.
    o = p.world[p.inlier].mean(axis=0)
    ok, rv, tv = cv2.solvePnP(
        p.world[p.inlier] - o, p.image[p.inlier], p.camera.K, None, flags=cv2.SOLVEPNP_ITERATIVE
    )
    assert ok
    R, _ = cv2.Rodrigues(rv)
    ref = Pose.from_Rt(R, tv.ravel())
    assert np.linalg.norm(f.center - (ref.center + o)) < 1e-3
    assert rotation_angle_deg(f.R, ref.R) < 1e-5
    # It is a least-squares optimum: no worse than the truth on the inliers.
    e_f = np.sum(p.reprojection_error(f)[p.inlier] ** 2)
    e_t = np.sum(p.reprojection_error()[p.inlier] ** 2)
    assert e_f <= e_t
    # Its error is small (sub-metre at 150 good points, 1 px noise, 1 km).
    assert p.pose_error(f)[0] < 2.0 and p.pose_error(f)[1] < 0.1


def test_ls_floor_exact_without_noise_from_a_perturbed_start() -> None:
    p = aerial_problem(60, 0.5, seed=13, noise_px=0.0)
    from georeg.rotation import rotvec_to_matrix

    start = Pose(rotvec_to_matrix(np.array([0.01, -0.02, 0.015])) @ p.pose.R, p.pose.center + 20)
    f = ls_floor(p, start=start)
    dc, dr = p.pose_error(f)
    # 1e-5 deg is the resolution of the arccos in rotation_angle_deg.
    assert dc < 1e-5 and dr < 1e-5


def test_ls_floor_needs_three_inliers() -> None:
    p = aerial_problem(20, 0.1, seed=1)
    assert p.n_inliers == 2
    with pytest.raises(DegenerateInputError, match="inliers"):
        ls_floor(p)


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"m": 0, "w": 0.5}, "m"),
        ({"m": 10, "w": 1.5}, "w"),
        ({"m": 10, "w": 0.5, "view": "side"}, "view"),
        ({"m": 10, "w": 0.5, "noise_px": -1.0}, "noise_px"),
        ({"m": 10, "w": 0.5, "focal_px": 0.0}, "focal_px"),
        ({"m": 10, "w": 0.5, "altitude_m": float("nan")}, "altitude_m"),
        ({"m": 10, "w": 0.5, "outliers": "clustered"}, "outliers"),
        ({"m": 10, "w": 0.5, "relief_m": 2000.0}, "relief_m"),
    ],
)
def test_bad_input(kwargs: dict, field: str) -> None:
    with pytest.raises(InputError, match=field):
        aerial_problem(seed=0, **kwargs)


def test_problem_types() -> None:
    p = aerial_problem(10, 0.5, seed=0)
    assert isinstance(p, LDProblem) and isinstance(p.camera, Camera) and isinstance(p.pose, Pose)
