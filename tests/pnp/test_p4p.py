"""Planar P4P (Appendix B) against the paper's worked example and synthetic planar scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from georeg import Camera, Pose
from georeg.errors import DegenerateInputError, InputError
from georeg.pnp.p4p import collineation, fischler_bolles_p4p, p4p_planar
from georeg.rotation import rotation_from_hpr

# Appendix B.e
F_EX = 0.3048
P_EX = np.array(
    [(-0.071263, 0.029665), (-0.053033, -0.006379), (-0.014063, 0.061579), (0.080120, -0.030305)]
)
Q_EX = np.array([(-30.0, 80.0), (-100.0, -20.0), (140.0, 50.0), (-40.0, -240.0)])
T_PRIME = np.array(
    [
        [0.000212, 0.000236, 0.000925],
        [-0.000368, 0.000137, 0.000534],
        [-0.025404, 0.021650, 0.843879],
    ]
)
# The paper prints 1117.14 for element [0, 0]; every other digit of the example (and the
# identity inv(T)' = inv(T') ) gives 1177.1, so that entry is a misprint.
INV_T_PRIME = np.array(
    [[1177.14, -2038.86, 0.0], [3371.56, 2302.22, -5.14991], [-51.0636, -120.442, 1.31713]]
)
CP_EX = np.array([-400.202, -300.117, 350.196])


def _exact_image_points() -> np.ndarray:
    """The example's image points before their rounding to 6 decimals.

    The printed P_i are the projections of Q_i from the printed CP, rounded; we recover the
    camera rotation from the printed P_i (best ray alignment from the printed CP), reproject,
    and check that the result rounds back to the printed values (to ~1 unit in the 6th
    decimal, the printed CP being rounded itself).
    """
    Q3 = np.c_[Q_EX, np.zeros(4)]
    U = Q3 - CP_EX
    U /= np.linalg.norm(U, axis=1)[:, None]
    B = np.c_[P_EX, -F_EX * np.ones(4)]  # paper frame: x right, y up, looking along -z
    B /= np.linalg.norm(B, axis=1)[:, None]
    u, _, vt = np.linalg.svd(B.T @ U)
    R = u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt
    Xc = (Q3 - CP_EX) @ R.T
    P = -F_EX * Xc[:, :2] / Xc[:, 2:]
    assert np.abs(P - P_EX).max() < 1e-6
    # the tilt of that camera is the printed 50 degrees
    assert math.degrees(math.acos(abs(R[2, 2]))) == pytest.approx(50.0, abs=1e-4)
    return P


def test_worked_example_to_printed_precision() -> None:
    s = fischler_bolles_p4p(Q_EX, _exact_image_points(), F_EX)
    np.testing.assert_allclose(s.T_prime, T_PRIME, atol=1.5e-6)  # 6 decimals (+-1 last digit)
    np.testing.assert_allclose(s.inv_T_prime, INV_T_PRIME, rtol=2e-5, atol=1e-4)
    # "0.0" is printed without decimals; ours is 2e-5 (from the rounded CP used to rebuild P_i)
    np.testing.assert_allclose(s.VLI, [0.0, -5.14991, 1.31713], atol=5e-5)
    assert s.DI == pytest.approx(0.255758, abs=1e-6)
    assert s.theta == pytest.approx(0.872665, abs=1e-6)
    assert math.degrees(s.theta) == pytest.approx(50.0, abs=1e-4)
    np.testing.assert_allclose(s.VLO, [0.000925, 0.000534, 0.843880], atol=1e-6)
    np.testing.assert_allclose(s.PPO, [-51.0636, -120.442, 1.31713], atol=1e-3)
    assert s.DO == pytest.approx(711.196, abs=2e-3)
    assert s.pan == pytest.approx(-0.523599, abs=1e-6)
    assert (s.XSGN, s.YSGN) == (-1, -1)
    assert s.DCP == pytest.approx(544.8081, abs=1e-4)
    np.testing.assert_allclose(s.CP, CP_EX, atol=1e-3)
    assert not s.parallel


def test_worked_example_from_rounded_inputs() -> None:
    """With the printed (rounded) P_i the results agree to what that rounding allows."""
    s = fischler_bolles_p4p(Q_EX, P_EX, F_EX)
    np.testing.assert_allclose(s.T_prime, T_PRIME, rtol=5e-3, atol=2e-6)
    np.testing.assert_allclose(s.T_prime, collineation(Q_EX, P_EX))
    assert s.DI == pytest.approx(0.255758, rel=2e-4)
    assert math.degrees(s.theta) == pytest.approx(50.0, abs=0.01)
    assert math.degrees(s.pan) == pytest.approx(-30.0, abs=0.01)
    assert (s.XSGN, s.YSGN) == (-1, -1)
    np.testing.assert_allclose(s.CP, CP_EX, rtol=2e-4)


def test_collineation_maps_the_four_points() -> None:
    T = collineation(Q_EX, P_EX).T
    h = np.c_[Q_EX, np.ones(4)] @ T.T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], P_EX, atol=1e-12)


def test_parallel_planes_similar_triangles() -> None:
    # Camera 500 m above (10, 20), looking straight down, paper frame (x right, y up).
    f, H, c = 0.15, 500.0, np.array([10.0, 20.0])
    Q = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 80.0], [120.0, 90.0]])
    P = (Q - c) * f / H
    s = fischler_bolles_p4p(Q, P, f)
    assert s.parallel and s.theta == 0.0
    np.testing.assert_allclose(s.CP, [10.0, 20.0, 500.0], atol=1e-9)


# ---------------------------------------------------------------------------------------
# public API on synthetic planar scenes
# ---------------------------------------------------------------------------------------
CAM = Camera(1200.0, (639.5, 479.5), size=(1280, 960))


def _planar_scene(seed: int, nadir: bool = False) -> tuple[np.ndarray, np.ndarray, Pose]:
    rng = np.random.default_rng(seed)
    if nadir:
        R = rotation_from_hpr(rng.uniform(0, 360), 0.0, 0.0)
    else:
        R = rotation_from_hpr(rng.uniform(0, 360), rng.uniform(-45, 45), rng.uniform(-45, 45))
    C = np.array([500_000.0, 4_500_000.0, 0.0]) + rng.uniform(-300, 300, 3)
    C[2] = rng.uniform(300, 3000)
    pose = Pose(R, C)
    # an arbitrary (sloping) plane in front of the camera, points spread over the image
    nrm = np.array([*rng.normal(0, 0.3, 2), 1.0])
    nrm /= np.linalg.norm(nrm)
    O = np.array([C[0], C[1], rng.normal(0, 50)])
    while True:
        uv = rng.uniform([40, 40], [1240, 920], (4, 2))
        M = np.c_[uv, np.ones(4)] - [*uv.mean(0), 0]
        areas = [
            abs(np.linalg.det(M[list(t)])) for t in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))
        ]
        if min(areas) > 4e4:
            break
    rays = CAM.bearings(uv) @ R  # map-frame directions
    t = ((O - C) @ nrm) / (rays @ nrm)
    if np.any(t <= 0):  # plane seen edge-on or behind: use a level plane instead
        nrm = np.array([0.0, 0.0, 1.0])
        t = ((O - C) @ nrm) / (rays @ nrm)
    X = C + t[:, None] * rays
    return X, uv, pose


@settings(derandomize=True, max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nadir=st.booleans())
def test_planar_pose_recovered(seed: int, nadir: bool) -> None:
    X, uv, truth = _planar_scene(seed, nadir)
    if np.any(truth.to_camera(X)[:, 2] <= 0):
        return  # the level-plane fallback can still be behind for steep views; nothing to test
    pose = p4p_planar(X, uv, CAM)
    scale = np.linalg.norm(X - truth.center, axis=1).max()
    assert np.abs(pose.R - truth.R).max() < 1e-6
    assert np.abs(pose.center - truth.center).max() < 1e-6 * scale
    assert np.all(pose.to_camera(X)[:, 2] > 0)


def test_exact_nadir_uses_similar_triangles() -> None:
    R = rotation_from_hpr(0.0, 0.0, 0.0)
    C = np.array([1000.0, 2000.0, 800.0])
    X = np.array([[900.0, 1900, 0], [1150, 1950, 0], [1000, 2200, 0], [1120, 2150, 0]])
    pose0 = Pose(R, C)
    uv = pose0.project(X, CAM)
    pose = p4p_planar(X, uv, CAM)
    np.testing.assert_allclose(pose.center, C, atol=1e-6)
    np.testing.assert_allclose(pose.R, R, atol=1e-9)


def test_distortion_is_removed() -> None:
    cam = Camera(1200.0, (639.5, 479.5), size=(1280, 960), distortion=(-0.1, 0.02, 0, 1e-3, 0))
    X, _, truth = _planar_scene(3)
    uv = truth.project(X, cam)
    pose = p4p_planar(X, uv, cam)
    np.testing.assert_allclose(pose.center, truth.center, atol=1e-4)


def test_bad_input() -> None:
    X, uv, _ = _planar_scene(7)
    with pytest.raises(DegenerateInputError, match="coplanar"):
        p4p_planar(X + [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 50.0]], uv, CAM)
    Xc = X.copy()
    Xc[2] = Xc[0] + 0.5 * (Xc[1] - Xc[0])
    with pytest.raises(DegenerateInputError, match="collinear"):
        p4p_planar(Xc, uv, CAM)
    with pytest.raises(InputError, match="NaN"):
        p4p_planar(X, np.where(np.eye(4, 2) > 0, np.nan, uv), CAM)
    with pytest.raises(InputError, match="NaN"):
        p4p_planar(np.full((4, 3), np.inf), uv, CAM)
    with pytest.raises(InputError, match="shape"):
        p4p_planar(X[:3], uv, CAM)
