"""The P6P argument of Fischler & Bolles (1980, Section III.A): the direct linear transform.

Six or more control points in general position fix the 12 coefficients of the 3x4 matrix ``T``
that maps homogeneous world points to homogeneous image points. Each correspondence gives two
independent linear equations in those coefficients (the third eliminates its scale factor), so
the null vector of a ``2n x 12`` matrix is ``T`` up to scale. Because the calibration is known we
solve in *ideal normalized* image coordinates (``camera.normalized`` removes K and lens
distortion first), so ``T ~ [R | -R C]`` and the pose follows directly (nearest rotation by SVD,
sign fixed so that ``det R = +1`` and the points are in front of the camera).

Hartley's normalisation (both image and world points translated to their centroid and scaled
isotropically) keeps the linear system well conditioned; it also makes UTM-sized inputs safe.

The DLT is singular when the world points are coplanar (a plane only constrains a homography,
8 of the 11 degrees of freedom); such input is rejected with a message pointing to the planar
P4P solver or :func:`georeg.pnp.npoint.pnp`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose, require_camera
from ..errors import DegenerateInputError, InputError

__all__ = ["dlt", "dlt_matrix", "dlt_normalized", "validate_correspondences"]

# Relative size of the smallest singular value of the centred world points below which the
# points are treated as coplanar (the DLT's 12x12 normal matrix then has a 4-dim null space).
_PLANAR_TOL = 1e-6


def validate_correspondences(
    world_points: ArrayLike, image_points: ArrayLike, min_points: int, solver: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Check and convert a set of correspondences (shared by the n-point solvers).

    Parameters
    ----------
    world_points : (n, 3) array_like
        Map coordinates, metres.
    image_points : (n, 2) array_like
        Pixel coordinates.
    min_points : int
        Smallest n the solver accepts.
    solver : str
        Name used in error messages.

    Returns
    -------
    X : (n, 3) float array
    uv : (n, 2) float array

    Raises
    ------
    InputError
        Wrong shapes.
    DegenerateInputError
        Too few points, NaN/inf, or duplicated world points.
    """
    X = np.asarray(world_points, dtype=float)
    uv = np.asarray(image_points, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"{solver}: world_points must have shape (n, 3), got {X.shape}")
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise InputError(f"{solver}: image_points must have shape (n, 2), got {uv.shape}")
    if X.shape[0] != uv.shape[0]:
        raise InputError(
            f"{solver}: world_points and image_points differ in length "
            f"({X.shape[0]} != {uv.shape[0]})"
        )
    n = X.shape[0]
    if n < min_points:
        raise DegenerateInputError(f"{solver}: needs at least {min_points} points, got {n}")
    if not np.all(np.isfinite(X)):
        raise DegenerateInputError(f"{solver}: world_points contain NaN or inf")
    if not np.all(np.isfinite(uv)):
        raise DegenerateInputError(f"{solver}: image_points contain NaN or inf")
    # Exact duplicates (the usual failure: one landmark matched twice) carry no information but
    # would be counted towards n; a sort is O(n log n), cheap enough for RANSAC.
    order = np.lexsort(X.T)
    Xs = X[order]
    dup = np.all(Xs[1:] == Xs[:-1], axis=1)
    if np.any(dup):
        i = int(order[1:][dup][0])
        raise DegenerateInputError(
            f"{solver}: world_points contain duplicates (e.g. index {i}: {X[i].tolist()})"
        )
    return X, uv


def _similarity_normalisation(
    P: NDArray[np.float64], target: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Centroid and isotropic scale so that the mean distance to the centroid is ``target``."""
    c = P.mean(axis=0)
    d = P - c
    mean_dist = float(np.mean(np.sqrt(np.einsum("ij,ij->i", d, d))))
    if not mean_dist > 0:
        raise DegenerateInputError("all points coincide")
    s = target / mean_dist
    return d * s, c, s


def dlt_normalized(
    X: NDArray[np.float64], xy: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """DLT core on ideal normalized image coordinates, without input validation.

    For callers (RANSAC) that have already validated the data and removed the calibration.

    Parameters
    ----------
    X : (n, 3) array
        Map points, metres, n >= 6, not coplanar.
    xy : (n, 2) array
        Ideal normalized image coordinates (x/z, y/z).

    Returns
    -------
    R : (3, 3) array
        World->camera rotation.
    C : (3,) array
        Centre of perspective, metres.
    T : (3, 4) array
        The raw DLT matrix for *un-centred* world points, scaled to ``det(T[:, :3]) = 1``.

    Raises
    ------
    DegenerateInputError
        Coplanar world points, coincident image points, or a rank-deficient linear system.
    """
    n = X.shape[0]
    Xn, cw, sw = _similarity_normalisation(X, np.sqrt(3.0))
    # Coplanarity test on the scale-free, centred world points.
    sv = np.linalg.svd(Xn, compute_uv=False)
    if sv[2] < _PLANAR_TOL * sv[0]:
        raise DegenerateInputError(
            "dlt: world points are coplanar (singular values of the centred points "
            f"{sv[0]:.3g}, {sv[1]:.3g}, {sv[2]:.3g}); the DLT is singular on a plane, use the "
            "planar P4P solver (p4p_planar) or georeg.pnp.npoint.pnp instead"
        )
    try:
        xn, ci, si = _similarity_normalisation(xy, np.sqrt(2.0))
    except DegenerateInputError:
        raise DegenerateInputError("dlt: all image points coincide") from None

    # Two equations per point in the 12 entries of T (row-major):
    #   T1.Xh - x T3.Xh = 0,  T2.Xh - y T3.Xh = 0.
    Xh = np.concatenate([Xn, np.ones((n, 1))], axis=1)
    A = np.zeros((2 * n, 12))
    A[0::2, 0:4] = Xh
    A[0::2, 8:12] = -xn[:, 0:1] * Xh
    A[1::2, 4:8] = Xh
    A[1::2, 8:12] = -xn[:, 1:2] * Xh
    # QR first reduces A to 12x12 at O(n) cost; its SVD then has A's singular values and keeps
    # full accuracy (forming A.T @ A would square the condition number).
    Rf = np.linalg.qr(A, mode="r") if n > 6 else A
    _, s, Vt = np.linalg.svd(Rf)
    if s.size < 12 or s[10] <= 1e-9 * s[0]:
        raise DegenerateInputError(
            "dlt: the linear system has more than one solution (critical configuration: "
            "points and camera on a twisted cubic, or too little depth variation)"
        )
    Tn = Vt[-1].reshape(3, 4)

    # Undo the normalisations: x_img = (xn / si) + ci, Xn = (X - cw) * sw. T_local maps
    # homogeneous recentred world points (X - cw) to homogeneous ideal normalized coordinates.
    Hi = np.array([[1.0 / si, 0.0, ci[0]], [0.0, 1.0 / si, ci[1]], [0.0, 0.0, 1.0]])
    Hw = np.diag([sw, sw, sw, 1.0])
    T = Hi @ Tn @ Hw

    M = T[:, :3]
    det = np.linalg.det(M)
    if not abs(det) > 0:
        raise DegenerateInputError("dlt: the estimated projection matrix is singular")
    # T ~ lambda [R | -R C]: det(M) = lambda^3, so its sign is the sign of lambda; scale so
    # that det(M) = 1 (then M is R exactly for noise-free data).
    T = T / np.cbrt(det)
    M = T[:, :3]
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:  # cannot happen after the scaling above, kept for safety
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    C_local = -np.linalg.solve(M, T[:, 3])
    depth = (X - cw - C_local) @ R[2]
    if np.count_nonzero(depth > 0) < n / 2:
        raise DegenerateInputError(
            "dlt: most points lie behind the estimated camera (inconsistent correspondences)"
        )
    # Re-express T for un-centred points: T [X - cw; 1] = [M | t - M cw] [X; 1].
    T_world = T.copy()
    T_world[:, 3] = T[:, 3] - M @ cw
    return R, C_local + cw, T_world


def dlt(world_points: ArrayLike, image_points: ArrayLike, camera: Camera) -> Pose:
    """Camera pose from n >= 6 non-coplanar correspondences by the direct linear transform.

    Parameters
    ----------
    world_points : (n, 3) array_like
        Map coordinates of the control points, metres.
    image_points : (n, 2) array_like
        Their pixel coordinates (distorted, as measured; the camera's distortion is removed).
    camera : Camera
        Known calibration.

    Returns
    -------
    Pose
        ``x_cam = R @ (X - center)``; R is the rotation nearest (Frobenius) to the linear
        estimate, so with noisy data this is an algebraic, not a maximum-likelihood, estimate —
        refine it with :func:`georeg.pnp.refine.refine`.

    Raises
    ------
    DegenerateInputError
        Fewer than 6 points, NaN/inf, duplicated world points, coplanar world points, or a
        linear system with more than one solution.
    """
    require_camera(camera, "dlt")
    X, uv = validate_correspondences(world_points, image_points, 6, "dlt")
    R, C, _ = dlt_normalized(X, camera.normalized(uv))
    return Pose(R, C)


def dlt_matrix(
    world_points: ArrayLike, image_points: ArrayLike, camera: Camera
) -> NDArray[np.float64]:
    """The raw DLT matrix ``T`` (3, 4) in ideal normalized image coordinates.

    ``T @ [X, 1]`` is proportional to ``[x, y, 1]`` (x, y ideal normalized coordinates) for
    world points X in the original map frame; ``T`` is scaled so that ``det(T[:, :3]) = 1``,
    hence ``T ~ [R | -R C]`` with the rotation part not yet orthogonalised. Multiply by
    ``camera.K`` on the left for a pixel projection matrix (without distortion). Inputs and
    errors as in :func:`dlt`.
    """
    require_camera(camera, "dlt_matrix")
    X, uv = validate_correspondences(world_points, image_points, 6, "dlt")
    return dlt_normalized(X, camera.normalized(uv))[2]
