"""Planar perspective-4-point: Fischler & Bolles (1980) Appendix B.

:func:`fischler_bolles_p4p` is the paper's procedure, step by step, in the paper's own frame:
object plane ``Z = 0``, image coordinates in the units of ``f`` with the origin at the
principal point and y *up*. :func:`p4p_planar` wraps it for georeg's conventions (any plane
in map coordinates, pixels with y down) and adds the orientation.

Reading the paper's notation ("primed symbols represent transposed structures") against its
worked example (B.e): the printed ``[T]'`` is ``inv(Q) W P`` of B.d, i.e. the transpose of the
collineation ``T`` that maps column vectors ``[X, Y, 1]'`` to ``k [x, y, 1]'``. Lines map by
the inverse transpose, so the vanishing line ``VLI = inv(T)' [0,0,1]'`` is the third *column*
of the printed ``inv(T)'``; the point ``PPO = inv(T) [0,0,1]'`` (the preimage of the principal
point; the paper prints the same formula as for VLI) is its third *row*, and
``VLO = T' [0,0,1]'`` the third column of ``[T]'``. These readings reproduce every printed
number of the example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose, require_camera
from ..errors import DegenerateInputError
from .p3p import _checked_arrays

__all__ = ["P4PSteps", "fischler_bolles_p4p", "p4p_planar", "collineation"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class P4PSteps:
    """Every intermediate of Appendix B.c, named as in the paper.

    Attributes
    ----------
    T_prime : (3, 3) array
        ``[T]'`` = inv(Q) W P (B.d); ``T = T_prime.T`` maps ``[X, Y, 1]'`` to ``k [x, y, 1]'``.
    inv_T_prime : (3, 3) array
        ``[inv[T]]'``.
    VLI : (3,) array
        Vanishing line in the image plane (homogeneous line coordinates).
    DI : float
        Distance from the principal point to VLI (units of f); inf when the planes are parallel.
    theta : float
        Tilt (dihedral angle) between image and object planes, radians.
    VLO : (3,) array
        Vanishing line in the object plane.
    PPO : (3,) array
        Homogeneous point where the optical axis pierces the object plane.
    DO : float
        Distance from PPO to VLO (object units); inf when parallel.
    pan : float
        Angle of the normal to VLO from the object X axis, radians (0 when parallel).
    XSGN, YSGN : int
        Side of PPO on which VLO lies along X and Y (+1 / -1; 0 when parallel).
    DCP : float
        Distance from the centre of perspective to PPO, object units.
    CP : (3,) array
        (XCP, YCP, ZCP), centre of perspective in the object-plane frame, ZCP > 0.
    parallel : bool
        True when VLI = [0, 0, k] and CP came from similar triangles.
    """

    T_prime: F64
    inv_T_prime: F64
    VLI: F64
    DI: float
    theta: float
    VLO: F64
    PPO: F64
    DO: float
    pan: float
    XSGN: int
    YSGN: int
    DCP: float
    CP: F64
    parallel: bool


def collineation(object_xy: ArrayLike, image_xy: ArrayLike) -> F64:
    """``[T]'`` from four point pairs by the construction of Appendix B.d.

    Parameters
    ----------
    object_xy : (4, 2) array
        Q1..Q4 in the object plane.
    image_xy : (4, 2) array
        P1..P4 in the image plane.

    Returns
    -------
    (3, 3) array
        ``[T]' = inv(Q) W P`` (so ``T = result.T`` maps ``[X, Y, 1]'`` to ``k [x, y, 1]'``).
    """
    Qh = np.c_[np.asarray(object_xy, dtype=float), np.ones(4)]
    Ph = np.c_[np.asarray(image_xy, dtype=float), np.ones(4)]
    Q, P = Qh[:3], Ph[:3]
    # V and R express P4 and Q4 in the bases P1..P3 and Q1..Q3: [V] = inv(P)' P4.
    V = np.linalg.solve(P.T, Ph[3])
    R = np.linalg.solve(Q.T, Qh[3])
    if np.any(np.abs(V) < 1e-14 * np.abs(V).max()) or np.any(np.abs(R) < 1e-14 * np.abs(R).max()):
        raise DegenerateInputError("three of the four points are collinear (image or object)")
    w1 = V[0] / R[0] * R[2] / V[2]
    w2 = V[1] / R[1] * R[2] / V[2]
    W = np.diag([w1, w2, 1.0])
    return np.linalg.solve(Q, W @ P)


def fischler_bolles_p4p(object_xy: ArrayLike, image_xy: ArrayLike, f: float) -> P4PSteps:
    """The centre of perspective from four coplanar points, Appendix B.c, literally.

    Parameters
    ----------
    object_xy : (4, 2) array
        Q1..Q4: object points on the plane Z = 0 (any length unit).
    image_xy : (4, 2) array
        P1..P4: image points in the units of ``f``, origin at the principal point, y up.
    f : float
        Focal length (distance from the centre of perspective to the image plane).

    Returns
    -------
    P4PSteps
        All intermediates and CP = (XCP, YCP, ZCP) with ZCP > 0.
    """
    Tp = collineation(object_xy, image_xy)  # a) [T]'
    T = Tp.T
    iTp = np.asarray(np.linalg.inv(T).T, dtype=np.float64)  # [inv[T]]'
    e3 = np.array([0.0, 0.0, 1.0])
    VLI = iTp @ e3  # b) (2)
    a1, a2, a3 = VLI
    VLO = Tp @ e3  # e) (5)
    PPO = np.linalg.inv(T) @ e3  # f) (6), see the module docstring
    b1, b2, b3 = VLO
    c1, c2, c3 = PPO
    if math.hypot(a1, a2) <= 1e-12 * abs(a3):
        # Parallel planes (VLI = [0, 0, k]): looking straight down, CP is above PPO and the
        # image is the object scaled by f / ZCP (similar triangles).
        Q = np.asarray(object_xy, dtype=float)
        p = np.asarray(image_xy, dtype=float)
        i, j = np.unravel_index(np.argmax(np.linalg.norm(Q[:, None] - Q[None], axis=-1)), (4, 4))
        Z = float(f * np.linalg.norm(Q[i] - Q[j]) / np.linalg.norm(p[i] - p[j]))
        CP = np.array([c1 / c3, c2 / c3, Z])
        return P4PSteps(Tp, iTp, VLI, math.inf, 0.0, VLO, PPO, math.inf, 0.0, 0, 0, Z, CP, True)
    DI = abs(a3 / math.hypot(a1, a2))  # c) (3)
    theta = math.atan(f / DI)  # d) (4)
    bc = b1 * c1 + b2 * c2 + b3 * c3
    DO = abs(bc) / abs(c3 * math.hypot(b1, b2))  # g) (7)
    pan = math.atan(-b2 / b1) if b1 != 0 else math.copysign(math.pi / 2, -b2)  # h) (8)
    # i) (9), (10); a zero denominator means VLO is parallel to that axis: no offset along it.
    XSGN = (1 if bc / (b1 * c3) < 0 else -1) if b1 != 0 else 1
    YSGN = (1 if bc / (b2 * c3) < 0 else -1) if b2 != 0 else 1
    DCP = DO * math.sin(theta)  # j) (11)
    XCP = XSGN * abs(DCP * math.sin(theta) * math.cos(pan)) + c1 / c3  # (12)
    YCP = YSGN * abs(DCP * math.sin(theta) * math.sin(pan)) + c2 / c3  # (13)
    ZCP = DCP * math.cos(theta)  # (14)
    return P4PSteps(
        Tp, iTp, VLI, DI, theta, VLO, PPO, DO, pan, XSGN, YSGN, DCP,
        np.array([XCP, YCP, ZCP]), False,
    )  # fmt: skip


def _rotation_from_rays(U: F64, F: F64) -> F64:
    """Proper rotation minimising sum |F_i - R U_i|^2 for unit rows U, F (n, 3)."""
    H = F.T @ U
    Uh, _, Vt = np.linalg.svd(H)
    d = 1.0 if np.linalg.det(Uh @ Vt) >= 0 else -1.0
    return (Uh * np.array([1.0, 1.0, d])) @ Vt


def p4p_planar(
    world_points: ArrayLike,
    image_points: ArrayLike,
    camera: Camera,
    planarity_tol: float = 1e-6,
) -> Pose:
    """Unique pose from four coplanar map points and their pixels (Appendix B).

    Parameters
    ----------
    world_points : (4, 3) array
        Coplanar control points in map metres, no three collinear.
    image_points : (4, 2) array
        Their pixel coordinates (georeg convention: y down, pixel (0, 0) = centre of the
        top-left pixel); distortion is removed with ``camera``.
    camera : Camera
        Intrinsics.
    planarity_tol : float
        Largest accepted out-of-plane spread, relative to the in-plane spread (smallest over
        largest singular value of the centred points).

    Returns
    -------
    Pose
        The camera pose; all four points are in front of it.

    Raises
    ------
    InputError
        Wrong shapes or NaN/inf.
    DegenerateInputError
        Non-coplanar points, three collinear points, a camera in the object plane, or no
        solution with the points in front of the camera.
    """
    require_camera(camera, "p4p_planar")
    X, uv = _checked_arrays(
        ("world_points", world_points, (4, 3)), ("image_points", image_points, (4, 2))
    )
    origin = X.mean(axis=0)
    Xc = X - origin
    _, sv, Vt = np.linalg.svd(Xc)
    if sv[0] == 0 or sv[1] <= 1e-9 * sv[0]:
        raise DegenerateInputError("world_points are collinear or coincident")
    if sv[2] > planarity_tol * sv[0]:
        raise DegenerateInputError(
            f"world_points are not coplanar (out-of-plane spread {sv[2] / sv[0]:.2e} of in-plane)"
        )
    e1, e2 = Vt[0], Vt[1]
    n = np.cross(e1, e2)
    Q = np.stack([Xc @ e1, Xc @ e2], axis=1)
    for tri in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        d1, d2 = Q[tri[1]] - Q[tri[0]], Q[tri[2]] - Q[tri[0]]
        if abs(d1[0] * d2[1] - d1[1] * d2[0]) <= 1e-9 * sv[0] ** 2:
            raise DegenerateInputError(f"world_points {tri} are collinear")
    xy = camera.normalized(uv)
    # The paper's image frame: units of f (take f = 1 on normalized coordinates), y up.
    p = np.stack([xy[:, 0], -xy[:, 1]], axis=1)
    steps = fischler_bolles_p4p(Q, p, 1.0)
    if not (np.all(np.isfinite(steps.CP)) and steps.CP[2] > 0):
        raise DegenerateInputError("no finite centre of perspective (camera in the plane?)")
    F = np.c_[xy, np.ones(4)]
    F /= np.linalg.norm(F, axis=1)[:, None]
    det_f = np.linalg.det(F[:3])
    best: Pose | None = None
    # The paper's CP has ZCP > 0; in map terms the camera may be on either side of the
    # plane frame we chose. Only the side whose ray triple has the bearings' handedness
    # admits a proper rotation.
    for side in (1.0, -1.0):
        L = origin + steps.CP[0] * e1 + steps.CP[1] * e2 + side * steps.CP[2] * n
        U = X - L
        if np.sign(np.linalg.det(U[:3])) != np.sign(det_f):
            continue
        U /= np.linalg.norm(U, axis=1)[:, None]
        R = _rotation_from_rays(U, F)
        if np.all((R @ (X - L).T)[2] > 0):
            best = Pose(R, L)
    if best is None:
        raise DegenerateInputError("no pose has all four points in front of the camera")
    return best
