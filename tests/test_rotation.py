"""Attitude conventions of docs/conventions.md, checked on analytic cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from georeg import (
    Pose,
    hpr_from_opk,
    hpr_from_rotation,
    opk_from_hpr,
    opk_from_rotation,
    rotation_from_hpr,
    rotation_from_opk,
)
from georeg.rotation import matrix_to_rotvec, rotation_angle_deg, rotvec_to_matrix

NADIR_NORTH = np.diag([1.0, -1.0, -1.0])  # camera x = east, y = south, z = down


def test_nadir_north_is_zero_in_both_conventions():
    np.testing.assert_allclose(rotation_from_hpr(0, 0, 0), NADIR_NORTH, atol=1e-15)
    np.testing.assert_allclose(rotation_from_opk(0, 0, 0), NADIR_NORTH, atol=1e-15)


def test_heading_is_clockwise_from_grid_north():
    # Image-up (camera -y) points where the camera's forward is.
    up = -rotation_from_hpr(90, 0, 0)[1]
    np.testing.assert_allclose(up, [1, 0, 0], atol=1e-12)  # east
    up = -rotation_from_hpr(180, 0, 0)[1]
    np.testing.assert_allclose(up, [0, -1, 0], atol=1e-12)  # south


def test_pitch_tilts_axis_forward_and_roll_left():
    axis = rotation_from_hpr(0, 30, 0)[2]  # optical axis in the map frame
    np.testing.assert_allclose(axis, [0, np.sin(np.radians(30)), -np.cos(np.radians(30))])
    axis = rotation_from_hpr(0, 0, 20)[2]
    np.testing.assert_allclose(axis, [-np.sin(np.radians(20)), 0, -np.cos(np.radians(20))])
    # Heading 90 then pitch: the axis tilts toward east.
    axis = rotation_from_hpr(90, 10, 0)[2]
    assert axis[0] > 0.17 and abs(axis[1]) < 1e-12


def test_opk_matches_orthority_formula():
    # Orthority: R = Rx(o) Ry(p) Rz(k) diag(1,-1,-1) is camera->world with OpenCV axes.
    o, p, k = np.radians([2.0, -3.0, 120.0])
    Rx = np.array([[1, 0, 0], [0, np.cos(o), -np.sin(o)], [0, np.sin(o), np.cos(o)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(k), -np.sin(k), 0], [np.sin(k), np.cos(k), 0], [0, 0, 1]])
    cam_to_world = Rx @ Ry @ Rz @ np.diag([1, -1, -1])
    np.testing.assert_allclose(rotation_from_opk(2.0, -3.0, 120.0), cam_to_world.T, atol=1e-12)


def test_kappa_and_heading_for_nadir_are_opposite():
    # For a level camera, kappa rotates the image counter-clockwise, heading clockwise.
    h, p, r = hpr_from_opk(0.0, 0.0, 30.0)
    assert h == pytest.approx(330.0) and abs(p) < 1e-9 and abs(r) < 1e-9


angles = st.tuples(st.floats(0, 359.9), st.floats(-85, 85), st.floats(-179, 179))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(angles)
def test_hpr_round_trip(hpr):
    R = rotation_from_hpr(*hpr)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation_from_hpr(*hpr_from_rotation(R)), R, atol=1e-9)
    np.testing.assert_allclose(rotation_from_opk(*opk_from_rotation(R)), R, atol=1e-9)
    np.testing.assert_allclose(rotation_from_hpr(*hpr_from_opk(*opk_from_hpr(*hpr))), R, atol=1e-9)


def test_rodrigues_round_trip_and_angle():
    rng = np.random.default_rng(1)
    for v in rng.uniform(-1.5, 1.5, size=(20, 3)):  # |v| < pi: the rotation vector is unique
        R = rotvec_to_matrix(v)
        np.testing.assert_allclose(matrix_to_rotvec(R), v, atol=1e-9)
        assert rotation_angle_deg(R, np.eye(3)) == pytest.approx(np.degrees(np.linalg.norm(v)))
    np.testing.assert_allclose(rotvec_to_matrix(np.zeros(3)), np.eye(3))


def test_pose_projection_of_nadir_camera():
    pose = Pose.from_heading_pitch_roll([1000.0, 2000.0, 500.0], 0, 0, 0)
    from georeg import Camera

    cam = Camera(1000.0, size=(1001, 801))
    # A point 50 m north and 100 m east of nadir, 400 m below the camera.
    uv = pose.project([[1100.0, 2050.0, 100.0]], cam)[0]
    np.testing.assert_allclose(uv, [500 + 1000 * 100 / 400, 400 - 1000 * 50 / 400])
