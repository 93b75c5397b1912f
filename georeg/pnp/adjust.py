"""Final adjustment of a pose on its consensus set, with full observation covariances.

RANSAC/LD (:func:`georeg.pnp.resect.resect`) decides which correspondences belong together,
with one isotropic sigma per datum. The reported pose and its standard deviations then come
from this generalised least-squares adjustment, which weighs each correspondence by what is
actually known about it (Fischler & Bolles' error ellipses include the landmark's own
uncertainty):

* the match's own covariance (a Cramér-Rao bound from the chip, 2 x 2, pixels);
* a model-error term ``sigma_m^2 I`` (pixels), estimated from the residuals by variance
  component estimation (what neither the chip nor the reference accounts for: relief missing
  from the DEM, trees, lens residuals); it is zero when the residuals are explained;
* the landmark's ground covariance (the reference's independent error) propagated into the
  image through the projection Jacobian;
* and, after the fit, the part of the reference error common to the whole footprint: a
  common shift of every ground point by ``delta`` moves the camera by ``delta`` and leaves its
  attitude, so its covariance adds to the position covariance as it is.

The Cramér-Rao bound of the pose from the matches alone (no model error, no reference error,
no variance factor) is returned beside it: the yardstick of the matcher's efficiency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose
from ..errors import DegenerateInputError
from ..rotation import rotvec_to_matrix
from ._geometry import projection_jacobian
from .refine import covariance_hpr

__all__ = ["Adjustment", "adjust"]

_KEYS = ("x", "y", "z", "heading", "pitch", "roll")


@dataclass(frozen=True)
class Adjustment:
    """Outcome of :func:`adjust`.

    Attributes
    ----------
    pose : Pose
    covariance : (6, 6) array
        Over (x, y, z [m], heading, pitch, roll [deg]), every term included.
    std : dict
        Its standard deviations (keys x, y, z, heading, pitch, roll).
    crb_std : dict
        Standard deviations from the matches' own covariances alone (the Cramér-Rao bound).
    std_terms : dict
        Per axis, the standard deviation each term would give alone: ``matching`` (match
        covariances and model error), ``reference_independent`` (added by the landmarks'
        independent ground errors), ``reference_common`` (the footprint-wide reference error);
        plus ``model_error_px`` and ``sigma0`` (after the model-error estimate).
    residuals_px : (n, 2) array
        Observed minus predicted (ideal pixels).
    sigma0 : float
        A-posteriori standard deviation of unit weight with the estimated model error.
    model_error_px : float
    """

    pose: Pose
    covariance: NDArray[np.float64]
    std: dict[str, float]
    crb_std: dict[str, float]
    std_terms: dict[str, object] = field(default_factory=dict)
    residuals_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    sigma0: float = math.nan
    model_error_px: float = 0.0


def _ideal_cov(camera: Camera, xy: NDArray[np.float64], cov_px: NDArray[np.float64]) -> NDArray:
    """Pixel covariances (n, 2, 2) -> ideal normalised coordinates, through the distortion."""
    F = np.diag([camera.fx, camera.fy])
    if camera.dist.is_zero:
        A = np.broadcast_to(F, (len(xy), 2, 2))
    else:
        A = F @ camera.dist._jacobian(xy)
    Ai = np.linalg.inv(A)
    return Ai @ cov_px @ np.swapaxes(Ai, -1, -2)


def adjust(
    pose: Pose,
    world_points: ArrayLike,
    image_points: ArrayLike,
    image_cov: ArrayLike,
    camera: Camera,
    *,
    ground_cov: ArrayLike | None = None,
    common_cov: ArrayLike | None = None,
    iterations: int = 10,
    estimate_model_error: bool = True,
) -> Adjustment:
    """Generalised least squares of the pose on correspondences with full covariances.

    Parameters
    ----------
    pose : Pose
        Start (e.g. the RANSAC/LD pose).
    world_points : (n, 3) array
        Ground points (metres).
    image_points : (n, 2) array
        Observed pixels (distorted, as recorded).
    image_cov : (n, 2, 2) array
        Covariance of each observation (px^2).
    camera : Camera
    ground_cov : (3, 3) or (n, 3, 3) array, optional
        Independent ground covariance of each point (m^2).
    common_cov : (3, 3) array, optional
        Ground covariance shared by all points (m^2), added to the position covariance.
    iterations : int
        Gauss-Newton iterations.
    estimate_model_error : bool
        Estimate the isotropic model-error variance from the residuals.

    Returns
    -------
    Adjustment

    Raises
    ------
    DegenerateInputError
        Fewer than 4 points or a singular normal matrix.
    """
    X = np.asarray(world_points, dtype=float).reshape(-1, 3)
    uv = np.asarray(image_points, dtype=float).reshape(-1, 2)
    C_px = np.asarray(image_cov, dtype=float).reshape(-1, 2, 2)
    n = len(X)
    if n < 4:
        raise DegenerateInputError(f"adjust needs at least 4 points, got {n}")
    origin = X.mean(axis=0)
    Xr = X - origin
    xy = camera.normalized(uv)
    C_m = _ideal_cov(camera, xy, C_px)
    f2 = camera.fx * camera.fy
    G = None
    if ground_cov is not None:
        G = np.broadcast_to(np.asarray(ground_cov, dtype=float), (n, 3, 3))
    R = pose.R.copy()
    C = pose.center - origin
    s2_m = 0.0  # model-error variance, ideal normalised units

    def system(
        R: NDArray, C: NDArray, s2: float, with_ground: bool = True
    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        xh, _, J = projection_jacobian(R, C, Xr)
        r = xy - xh
        S = C_m + s2 * np.eye(2)
        if G is not None and with_ground:
            JX = -J[:, :, :3]  # d xy / d X = - d xy / d C
            S = S + JX @ G @ np.swapaxes(JX, -1, -2)
        W = np.linalg.inv(S)
        N = np.einsum("nki,nkl,nlj->ij", J, W, J)
        b = np.einsum("nki,nkl,nl->i", J, W, r)
        return N, b, r, W

    def chi2(R: NDArray, C: NDArray, s2: float) -> float:
        _, _, r, W = system(R, C, s2)
        return float(np.einsum("ni,nij,nj->", r, W, r))

    dof = max(2 * n - 6, 1)
    for outer in range(3):
        for _ in range(iterations):
            N, b, r, W = system(R, C, s2_m)
            try:
                dp = np.linalg.solve(N, b)
            except np.linalg.LinAlgError:
                raise DegenerateInputError("singular normal matrix in the adjustment") from None
            C = C + dp[:3]
            R = rotvec_to_matrix(dp[3:]) @ R
            if np.abs(dp[:3]).max() < 1e-7 and np.abs(dp[3:]).max() < 1e-12:
                break
        if not estimate_model_error or outer == 2:
            break
        # Variance component: the model-error variance at which chi^2 equals its dof.
        if chi2(R, C, 0.0) <= dof:
            s2_new = 0.0
        else:
            lo, hi = 0.0, 1e-8
            while chi2(R, C, hi) > dof and hi < 1.0:
                hi *= 4.0
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if chi2(R, C, mid) > dof else (lo, mid)
            s2_new = hi
        if abs(s2_new - s2_m) <= 1e-3 * max(s2_new, 1e-30):
            s2_m = s2_new
            break
        s2_m = s2_new

    N, _, r, _ = system(R, C, s2_m)
    sigma0 = math.sqrt(chi2(R, C, s2_m) / dof)
    # With many degrees of freedom sigma0 is well determined either way; with few, it may
    # widen the covariance but never narrow it.
    vf = sigma0**2 if dof >= 30 else max(sigma0**2, 1.0)
    cov_native = np.linalg.inv(N) * vf
    N_match, *_ = system(R, C, s2_m, with_ground=False)
    cov_match = np.linalg.inv(N_match) * vf
    N_crb, *_ = system(R, C, 0.0, with_ground=False)
    cov_crb = np.linalg.inv(N_crb)
    cov_common = np.zeros((6, 6))
    if common_cov is not None:
        cov_common[:3, :3] = np.asarray(common_cov, dtype=float)
    final = Pose(R, C + origin)

    def to_std(cov: NDArray) -> dict[str, float]:
        c = covariance_hpr(final.R, cov)
        return {k: float(np.sqrt(max(c[i, i], 0.0))) for i, k in enumerate(_KEYS)}

    total = covariance_hpr(final.R, cov_native + cov_common)
    std = {k: float(np.sqrt(max(total[i, i], 0.0))) for i, k in enumerate(_KEYS)}
    s_match = to_std(cov_match)
    s_gls = to_std(cov_native)
    s_common = to_std(cov_common)
    terms: dict[str, object] = {
        "matching": s_match,
        "reference_independent": {
            k: float(np.sqrt(max(s_gls[k] ** 2 - s_match[k] ** 2, 0.0))) for k in _KEYS
        },
        "reference_common": s_common,
        "model_error_px": float(np.sqrt(s2_m * f2)),
        "sigma0": sigma0,
        "variance_factor_applied": vf,
    }
    return Adjustment(
        pose=final,
        covariance=total,
        std=std,
        crb_std=to_std(cov_crb),
        std_terms=terms,
        residuals_px=r * np.array([camera.fx, camera.fy]),
        sigma0=sigma0,
        model_error_px=float(np.sqrt(s2_m * f2)),
    )
