"""The global search's image-anchored prior (``anchored_pose_cov``) against closed forms.

Truth from first-order perspective geometry, derived by hand (independent of the code's
parametrisation): for a vertical camera at height D over flat ground, a ground point seen at
normalised image offset p = (x, y) moves, to first order, by

* f (x^2 + x y, ...) under a tilt dt about the camera's axes with the camera kept on the
  ray through the principal point's ground point: f r^2 sigma_t^2 p p^T as covariance
  (r = |p|), i.e. nothing at the centre;
* f dh (-y, x) under a rotation dh about the optical axis;
* -f (dD / D) p under a range change dD along the principal ray;
* f dG / D under a horizontal shift dG of the ground point (any direction).
"""

from __future__ import annotations

import numpy as np
import pytest

import georeg
from georeg.camera import Pose
from georeg.features.matching import anchored_pose_cov, search_ellipses

F = 400.0
D = 500.0


def _nadir(heading: float) -> tuple[georeg.Camera, Pose]:
    cam = georeg.Camera(focal_px=F, size=(640, 480))
    return cam, Pose.from_heading_pitch_roll([100.0, -50.0, D], heading, 0.0, 0.0)


def _ground(pose: Pose, p: np.ndarray, depth: float) -> np.ndarray:
    """World points at normalised image offsets ``p`` (n, 2) and camera depth ``depth``."""
    Xc = np.column_stack([p * depth, np.full(len(p), depth)])
    return np.asarray(pose.center) + Xc @ np.asarray(pose.R)


@pytest.mark.parametrize("heading", [0.0, 37.0, 200.0])
def test_anchored_window_matches_closed_form(heading: float) -> None:
    cam, pose = _nadir(heading)
    p = np.array([[0.0, 0.0], [0.4, 0.0], [0.3, -0.25], [-0.5, 0.35]])
    X = _ground(pose, p, D)
    s_g, s_r, s_t, s_h = 2.0, 30.0, 3.0, 1.5
    cov6 = anchored_pose_cov(
        pose, D, sigma_ground_m=s_g, sigma_range_m=s_r, sigma_tilt_deg=s_t, sigma_roll_deg=s_h
    )
    _, cov, front = search_ellipses(
        cam, pose, X, sigma_xy_m=0.0, sigma_z_m=0.0, sigma_angle_deg=0.0, pose_cov=cov6
    )
    assert front.all()
    st, sh = np.radians(s_t), np.radians(s_h)
    for (x, y), c in zip(p, cov, strict=True):
        pp = np.outer([x, y], [x, y])
        qq = np.outer([-y, x], [-y, x])
        r2 = x * x + y * y
        want = F**2 * ((st**2 * r2 + (s_r / D) ** 2) * pp + sh**2 * qq + (s_g / D) ** 2 * np.eye(2))
        np.testing.assert_allclose(c, want, rtol=1e-9, atol=1e-9 * F**2 * (s_g / D) ** 2)


def test_anchored_window_is_the_ground_sigma_at_the_centre_of_a_tilted_photo() -> None:
    """Off nadir too, the principal point's ground point is blind to the range and rotation:
    only the ground sigma moves it (f s_g / range along the ground's image axes)."""
    cam = georeg.Camera(focal_px=F, size=(640, 480))
    pose = Pose.from_heading_pitch_roll([0.0, 0.0, D], 123.0, 4.0, -3.0)
    rng = float(D / abs(np.asarray(pose.R)[2, 2]))  # range to z = 0 along the principal ray
    X = _ground(pose, np.zeros((1, 2)), rng)
    assert abs(X[0, 2]) < 1e-9
    only_angles = anchored_pose_cov(
        pose, rng, sigma_ground_m=0.0, sigma_range_m=50.0, sigma_tilt_deg=5.0, sigma_roll_deg=5.0
    )
    _, cov, _ = search_ellipses(
        cam, pose, X, sigma_xy_m=0.0, sigma_z_m=0.0, sigma_angle_deg=0.0, pose_cov=only_angles
    )
    assert np.abs(cov).max() < 1e-12
    # The independent prior with the same marginal sigmas puts a wide window there.
    s_xy = float(np.sqrt(only_angles[0, 0]))
    _, wide, _ = search_ellipses(cam, pose, X, sigma_xy_m=s_xy, sigma_z_m=50.0, sigma_angle_deg=5.0)
    assert np.sqrt(wide[0, 0, 0]) > 0.05 * F


def test_anchored_prior_marginals() -> None:
    """The prior's scalar sigmas are the marginals of its covariance."""
    from pyproj import CRS

    from georeg.find_pose import SEARCH_TILT_SIGMA_DEG, anchored_prior
    from georeg.search import SearchCandidate, SearchResult

    c = SearchCandidate(x=1000.0, y=2000.0, height_m=800.0, heading_deg=30.0, score=0.6, z=9.0)
    res = SearchResult((c,), 3.0, 6.0, 0.1, True, 0.2, 100)
    a = anchored_prior(c, res, CRS.from_epsg(32634), 120.0)
    assert (a.x, a.y, a.z, a.pitch, a.roll) == (1000.0, 2000.0, 920.0, 0.0, 0.0)
    # Horizontal: the ground sigma (2 cells) and the range times the tilt sigma.
    want = np.hypot(6.0, 800.0 * np.radians(SEARCH_TILT_SIGMA_DEG))
    assert a.sigma_xy_m == pytest.approx(want, rel=1e-9)
    assert a.sigma_z_m == pytest.approx(0.1 * 800.0, rel=1e-9)
    assert a.pose_cov.shape == (6, 6)
    np.testing.assert_allclose(a.pose_cov, a.pose_cov.T, atol=1e-9)
    assert np.linalg.eigvalsh(a.pose_cov).min() > -1e-9
