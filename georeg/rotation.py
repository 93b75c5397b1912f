"""Rotations and attitude conventions (stated once here, tested in ``tests/test_rotation.py``).

Frames
------
* Map frame: right-handed, x = easting, y = northing, z = up, metres.
* Camera frame: x = image right, y = image down, z = along the optical axis (into the scene).
* A rotation ``R`` of a :class:`georeg.Pose` maps map-frame vectors to camera-frame vectors:
  ``x_cam = R @ (X - center)``.

Attitude (heading, pitch, roll; degrees)
----------------------------------------
Attitude of the camera *body* frame (forward = image up, right = image right, down = optical
axis) relative to local-level north-east-down built on the map grid (N = +y, E = +x, D = -z):
``R_body<-NED = Rx(roll) @ Ry(pitch) @ Rz(heading)`` as *frame* (passive) rotations, the
aerospace z-y-x order. A nadir photo with image-up pointing north is (0, 0, 0); heading grows
clockwise seen from above; pitch > 0 tilts the optical axis toward image-up (forward); roll > 0
tilts it toward image-left.

Omega, phi, kappa (degrees)
---------------------------
The photogrammetric (PATB / Orthority) convention: the camera-to-world rotation of a camera
with axes x right, y up, z backward is ``Rx(omega) @ Ry(phi) @ Rz(kappa)`` as *active*
rotations; hence ``R_world->cam = diag(1, -1, -1) @ (Rx(omega) Ry(phi) Rz(kappa)).T``.
A nadir photo with image-up north is again (0, 0, 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = [
    "rotation_from_hpr",
    "hpr_from_rotation",
    "rotation_from_opk",
    "opk_from_rotation",
    "hpr_from_opk",
    "opk_from_hpr",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "left_jacobian",
    "skew",
    "rotation_angle_deg",
]

# Map (E, N, U) vector -> local level (N, E, D) vector.
_MAP_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Body (forward, right, down) vector -> camera (right, down, optical axis) vector.
_BODY_TO_CAM = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


def _active_x(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _active_y(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _active_z(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _radians(angles: tuple[Any, Any, Any], names: str) -> NDArray[np.float64]:
    """``angles`` (degrees) in radians; a value that is no number is an InputError naming
    ``names`` (numpy said "ufunc 'radians' not supported for the input types")."""
    try:
        out = np.radians(np.asarray(angles, dtype=float))
    except (TypeError, ValueError):
        shown = ", ".join(repr(a) for a in angles)
        raise InputError(f"{names} must be numbers (degrees), got {shown}") from None
    return out


def _rotation(R: ArrayLike, caller: str) -> NDArray[np.float64]:
    """``R`` as a (3, 3) float array, refused unless it is a proper rotation (to 1e-5: a
    matrix read from a file keeps six decimals or more): a wrong shape was a numpy matmul
    error, and any other matrix gave angles without a word."""
    try:
        M = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{caller}: R must be a (3, 3) rotation matrix of numbers") from None
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise InputError(
            f"{caller}: R must be a finite (3, 3) rotation matrix, got shape {M.shape}"
        )
    err = float(np.abs(M @ M.T - np.eye(3)).max())
    if err > 1e-5 or np.linalg.det(M) <= 0:
        raise InputError(
            f"{caller}: R is not a proper rotation matrix (R R^T - I up to {err:.2g}, det "
            f"{np.linalg.det(M):.3g}): a scaled matrix (a DLT's) or one with a mirrored "
            "axis (det -1) is none"
        )
    return M


def rotation_from_hpr(heading: float, pitch: float, roll: float) -> NDArray[np.float64]:
    """World->camera rotation (3, 3) from heading, pitch, roll in degrees (module conventions)."""
    h, p, r = _radians((heading, pitch, roll), "heading, pitch, roll")
    # A frame rotation by angle a is the transpose of the active rotation by a.
    body_from_ned = _active_x(r).T @ _active_y(p).T @ _active_z(h).T
    return _BODY_TO_CAM @ body_from_ned @ _MAP_TO_NED


def hpr_from_rotation(R: ArrayLike) -> tuple[float, float, float]:
    """Heading, pitch, roll in degrees of a world->camera rotation (3, 3).

    Heading is returned in [0, 360), pitch in [-90, 90], roll in (-180, 180]. At pitch = +-90
    (camera looking at the horizon straight ahead) heading and roll are not separable and the
    whole rotation about the vertical is put into heading.
    """
    M = _BODY_TO_CAM.T @ _rotation(R, "hpr_from_rotation") @ _MAP_TO_NED.T
    s_pitch = float(np.clip(-M[0, 2], -1.0, 1.0))
    pitch = np.arcsin(s_pitch)
    if abs(s_pitch) < 1.0 - 1e-12:
        heading = np.arctan2(M[0, 1], M[0, 0])
        roll = np.arctan2(M[1, 2], M[2, 2])
    else:
        roll = 0.0
        heading = np.arctan2(-M[1, 0], M[1, 1])
    return (
        float(np.degrees(heading) % 360.0),
        float(np.degrees(pitch)),
        float(np.degrees(roll)),
    )


def rotation_from_opk(omega: float, phi: float, kappa: float) -> NDArray[np.float64]:
    """World->camera rotation (3, 3) from photogrammetric omega, phi, kappa in degrees."""
    o, p, k = _radians((omega, phi, kappa), "omega, phi, kappa")
    cam_to_world = _active_x(o) @ _active_y(p) @ _active_z(k)
    return _FLIP_YZ @ cam_to_world.T


def opk_from_rotation(R: ArrayLike) -> tuple[float, float, float]:
    """Omega, phi, kappa in degrees of a world->camera rotation (3, 3); phi in [-90, 90]."""
    C = _rotation(R, "opk_from_rotation").T @ _FLIP_YZ
    s_phi = float(np.clip(C[0, 2], -1.0, 1.0))
    phi = np.arcsin(s_phi)
    if abs(s_phi) < 1.0 - 1e-12:
        omega = np.arctan2(-C[1, 2], C[2, 2])
        kappa = np.arctan2(-C[0, 1], C[0, 0])
    else:
        omega = 0.0
        kappa = np.arctan2(C[1, 0], C[1, 1])
    return float(np.degrees(omega)), float(np.degrees(phi)), float(np.degrees(kappa))


def hpr_from_opk(omega: float, phi: float, kappa: float) -> tuple[float, float, float]:
    """Convert omega, phi, kappa to heading, pitch, roll (all degrees)."""
    return hpr_from_rotation(rotation_from_opk(omega, phi, kappa))


def opk_from_hpr(heading: float, pitch: float, roll: float) -> tuple[float, float, float]:
    """Convert heading, pitch, roll to omega, phi, kappa (all degrees)."""
    return opk_from_rotation(rotation_from_hpr(heading, pitch, roll))


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrices: (..., 3) -> (..., 3, 3) with ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], axis=-1),
            np.stack([v[..., 2], z, -v[..., 0]], axis=-1),
            np.stack([-v[..., 1], v[..., 0], z], axis=-1),
        ],
        axis=-2,
    )


def rotvec_to_matrix(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues' formula, batched: rotation vectors (..., 3) in radians -> matrices (..., 3, 3)."""
    w = np.asarray(rotvec, dtype=float)
    t2 = np.sum(w * w, axis=-1)
    small = t2 < 1e-16
    ts = np.where(small, 1.0, np.sqrt(t2))
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    K = skew(w)
    out = a[..., None, None] * K + b[..., None, None] * (K @ K)
    out[..., 0, 0] += 1.0
    out[..., 1, 1] += 1.0
    out[..., 2, 2] += 1.0
    return out


def left_jacobian(rotvec: ArrayLike) -> NDArray[np.float64]:
    """SO(3) left Jacobian (3, 3) of a rotation vector (3,): to first order,
    ``expm([w + d]x) = expm([J_l(w) d]x) expm([w]x)``."""
    w = np.asarray(rotvec, dtype=float)
    t = float(np.linalg.norm(w))
    K = skew(w)
    if t < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1.0 - np.cos(t)) / t**2 * K + (t - np.sin(t)) / t**3 * (K @ K)


def matrix_to_rotvec(R: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`rotvec_to_matrix` for a single rotation matrix (3, 3) -> (3,)."""
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec())


def rotation_angle_deg(R1: ArrayLike, R2: ArrayLike) -> float:
    """Angle in degrees of the rotation ``R1 @ R2.T`` (the attitude difference)."""
    D = np.asarray(R1, dtype=float) @ np.asarray(R2, dtype=float).T
    c = (np.trace(D) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
