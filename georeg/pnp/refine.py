"""Least-squares refinement of a pose on the reprojection error, with covariances.

This is the "least-squares routine" of step (5) of the RANSAC/LD algorithm (Fischler & Bolles
1980, Section IV.A) that makes the final determination of the CP location and attitude from the
consensus set.

Parametrisation (shared with :mod:`georeg.pnp._geometry`): ``C' = C + dC`` (metres, map frame)
and ``R' = expm(skew(dtheta)) @ R`` (radians about the camera axes). :func:`refine` works in
*pixels*: the residual of point i is ``(camera.pixels(project(X_i)) - uv_i) / sigma_i``, whose
Jacobian is the normalized-coordinate Jacobian chained with the focal scaling and the Brown
distortion Jacobian, so lens distortion is modelled exactly and ``sigma_px`` refers to the
measured (distorted) pixels. World points are recentred on their centroid internally.

Covariance: ``covariance_native = s^2 (J^T W J)^-1`` over (dC, dtheta) at the solution, with
``W`` the weights 1/sigma^2 (times the robust-loss weights ``rho'`` when a robust loss is used),
and ``s^2`` either ``sigma0^2`` (``variance="a-posteriori"``, the estimated variance of unit
weight ``sum w r^2 / (2n - 6)``) or 1 (``variance="a-priori"``: the given ``sigma_px`` are taken
as the true noise). ``covariance`` is the same over (x, y, z [m], heading, pitch, roll [deg]),
propagated through the Jacobian of heading/pitch/roll with respect to dtheta (analytic; central
differences on the rotation next to gimbal lock, see :func:`hpr_jacobian`).

:func:`gauss_newton` runs poses that share one point set (every use in georeg) through a
compiled transcription (:mod:`georeg.pnp._kernels`) of its numpy iteration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._options import merge_options
from ..camera import Camera, Pose, require_camera, require_pose
from ..errors import DegenerateInputError, InputError
from ..rotation import (
    _BODY_TO_CAM,
    _MAP_TO_NED,
    hpr_from_rotation,
    left_jacobian,
    rotvec_to_matrix,
)
from . import _kernels
from ._geometry import project_normalized, projection_jacobian
from .dlt import validate_correspondences

__all__ = [
    "RefineOptions",
    "RefineResult",
    "refine",
    "gauss_newton",
    "hpr_jacobian",
    "covariance_hpr",
]

_LOSSES = ("linear", "huber", "soft_l1", "cauchy")


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine`.

    Attributes
    ----------
    pose : Pose
        Refined pose.
    covariance : (6, 6) array
        Over (x, y, z [m], heading, pitch, roll [deg]).
    covariance_native : (6, 6) array
        Over (dC_x, dC_y, dC_z [m], dtheta_x, dtheta_y, dtheta_z [rad], camera axes).
    std : dict
        Standard deviations ``x, y, z`` (m), ``heading, pitch, roll`` (deg), and ``sigma0``
        (a-posteriori standard deviation of unit weight, dimensionless; ~1 when ``sigma_px``
        is right).
    rmse_px : float
        sqrt(mean over points of |residual|^2), pixels (unweighted).
    residuals_px : (n, 2) array
        Predicted minus observed pixel coordinates.
    iterations : int
        Function evaluations used by the optimiser.
    success : bool
        The optimiser converged and all points are in front of the camera.
    weights : (n, 2) array
        Robust-loss weights rho' of each residual at the solution (all 1 for the linear loss;
        scipy applies the loss to u and v residuals separately).
    message : str
    """

    pose: Pose
    covariance: NDArray[np.float64]
    covariance_native: NDArray[np.float64]
    std: dict[str, float]
    rmse_px: float
    residuals_px: NDArray[np.float64]
    iterations: int
    success: bool
    weights: NDArray[np.float64] = field(repr=False)
    message: str = ""


def _residual_jacobian(
    R: NDArray[np.float64], C: NDArray[np.float64], X: NDArray[np.float64], obs: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Residuals (..., m, 2) and Jacobian (..., m, 2, 6); the closed form of
    :func:`georeg.pnp._geometry.projection_jacobian` with fewer temporaries (tested equal)."""
    Xc = (X - C[..., None, :]) @ np.swapaxes(R, -1, -2)
    z = Xc[..., 2]
    iz = 1.0 / np.where(np.abs(z) < 1e-12, 1e-12, z)
    x = Xc[..., 0] * iz
    y = Xc[..., 1] * iz
    J = np.empty(Xc.shape[:-1] + (2, 6))
    R0, R1, R2 = R[..., None, 0, :], R[..., None, 1, :], R[..., None, 2, :]
    J[..., 0, :3] = -iz[..., None] * (R0 - x[..., None] * R2)
    J[..., 1, :3] = -iz[..., None] * (R1 - y[..., None] * R2)
    xy = x * y
    J[..., 0, 3] = -xy
    J[..., 0, 4] = 1.0 + x * x
    J[..., 0, 5] = -y
    J[..., 1, 3] = -(1.0 + y * y)
    J[..., 1, 4] = xy
    J[..., 1, 5] = x
    r = np.stack([x, y], axis=-1) - obs
    return r, J


def gauss_newton(
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    X: NDArray[np.float64],
    xy_norm: NDArray[np.float64],
    weights: NDArray[np.float64] | None = None,
    iterations: int = 5,
    tol: float | None = None,
    *,
    independent: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Batched Gauss-Newton (with a Levenberg safeguard) on normalized reprojection error.

    Minimises ``sum_i w_i |xy(R, C, X_i) - xy_norm_i|^2`` for every pose of a batch at once;
    each iteration is a handful of numpy calls. A step that increases a pose's cost is rejected
    and that pose's damping raised tenfold (accepted steps lower it), so it cannot diverge.
    Points behind a camera are not treated specially (RANSAC hypotheses have them in front).

    Parameters
    ----------
    R : (3, 3) or (b, 3, 3) array
        Initial world->camera rotations.
    C : (3,) or (b, 3) array
        Initial centres, metres. Pass world points and centres *recentred* (e.g. on the
        centroid of X) for full precision with UTM-sized coordinates.
    X : (m, 3) or (b, m, 3) array
        World points, metres.
    xy_norm : (m, 2) or (b, m, 2) array
        Observed ideal normalized image coordinates.
    weights : (m,) or (b, m) array, optional
        Weights of the squared residuals (1 if omitted), e.g. 0/1 inlier masks. With
        ``weights = (f / sigma_px)^2`` the inverse of the returned normal matrix is the
        a-priori covariance of (dC, dtheta).
    iterations : int
        Largest number of iterations.
    tol : float, optional
        Stop early once every accepted step is below ``tol`` (metres for the centre, radians
        for the rotation, after scaling the centre step by the inverse scene depth). None
        (default): always run ``iterations`` steps.
    independent : bool
        With ``tol``: each pose of a batch stops on its own step instead of the whole batch
        iterating until every pose's step is below ``tol`` (default False, the lock-step rule).

    Returns
    -------
    R : (..., 3, 3) array
    C : (..., 3) array
    normal : (..., 6, 6) array
        ``J^T W J`` at the returned pose, over (dC, dtheta) as in :mod:`georeg.pnp._geometry`.
    """
    R = np.asarray(R, dtype=float)
    C = np.asarray(C, dtype=float)
    X = np.asarray(X, dtype=float)
    obs = np.asarray(xy_norm, dtype=float)
    m = X.shape[-2]
    if (
        X.ndim == 2
        and obs.shape == (m, 2)
        and R.ndim in (2, 3)
        and R.shape[-2:] == (3, 3)
        and C.shape == R.shape[:-1]
        and (weights is None or np.shape(weights) == (m,))
    ):
        # Poses sharing one point set (every use in georeg): the compiled transcription of the
        # iteration below, same steps, damping and lock-step stopping rule.
        w1 = np.ones(m) if weights is None else np.asarray(weights, dtype=float)
        one = R.ndim == 2
        Rk, Ck, Nk = _kernels.gauss_newton_shared(
            R.reshape(-1, 3, 3), C.reshape(-1, 3), X, obs, w1, iterations, tol, independent
        )
        if one:
            return Rk[0], Ck[0], Nk[0]
        return Rk, Ck, Nk
    w = np.ones(obs.shape[:-1]) if weights is None else np.asarray(weights, dtype=float)
    if independent and tol is not None and R.ndim > 2:
        return _gauss_newton_each(R, C, X, obs, w, iterations, tol)
    return _gauss_newton_lockstep(R, C, X, obs, w, iterations, tol)


def _gauss_newton_each(
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    X: NDArray[np.float64],
    obs: NDArray[np.float64],
    w: NDArray[np.float64],
    iterations: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`gauss_newton` pose by pose, so that each stops on its own step (``independent``)."""
    outs = [
        gauss_newton(
            R[i],
            C[i] if C.ndim > 1 else C,
            X[i] if X.ndim > 2 else X,
            obs[i] if obs.ndim > 2 else obs,
            w[i] if w.ndim > 1 else w,
            iterations,
            tol,
        )
        for i in range(R.shape[0])
    ]
    return tuple(np.stack([o[j] for o in outs]) for j in range(3))  # type: ignore[return-value]


def _normal_equations(
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    X: NDArray[np.float64],
    obs: NDArray[np.float64],
    w2: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``J^T W J``, ``J^T W r`` and the cost ``r^T W r``, with ``w2`` the weight of each row."""
    m = X.shape[-2]
    r, J = _residual_jacobian(R, C, X, obs)
    Jr = J.reshape(J.shape[:-3] + (2 * m, 6))
    rr = r.reshape(r.shape[:-2] + (2 * m, 1))
    JtW = np.swapaxes(Jr * w2, -1, -2)
    return JtW @ Jr, (JtW @ rr)[..., 0], np.sum(w2 * rr * rr, axis=(-2, -1))


def _weighted_cost(
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    X: NDArray[np.float64],
    obs: NDArray[np.float64],
    w: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The cost alone (no Jacobian), to accept or reject a step."""
    Xc = (X - C[..., None, :]) @ np.swapaxes(R, -1, -2)
    z = np.where(np.abs(Xc[..., 2]) < 1e-12, 1e-12, Xc[..., 2])
    r = Xc[..., :2] / z[..., None] - obs
    return np.sum(w * np.sum(r * r, axis=-1), axis=-1)


def _damped_step(
    N: NDArray[np.float64], g: NDArray[np.float64], lam: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The Levenberg-Marquardt step over (dC, dtheta) at damping ``lam``."""
    diag = np.diagonal(N, axis1=-2, axis2=-1)
    # Levenberg-Marquardt damping on the diagonal, plus a tiny ridge so that a singular
    # normal matrix (degenerate sample) never makes the batched solve raise.
    ridge = lam * 1.0 + 0.0
    A = N + (ridge[..., None] * diag + 1e-15 * diag.sum(-1, keepdims=True) + 1e-300)[
        ..., None
    ] * np.eye(6)
    return -np.linalg.solve(A, g[..., None])[..., 0]


def _gauss_newton_lockstep(
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    X: NDArray[np.float64],
    obs: NDArray[np.float64],
    w: NDArray[np.float64],
    iterations: int,
    tol: float | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The numpy iteration of :func:`gauss_newton`: the whole batch steps until every pose's
    step is below ``tol`` (or ``iterations`` steps)."""
    batch = np.broadcast_shapes(R.shape[:-2], C.shape[:-1], X.shape[:-2], obs.shape[:-2])
    w2 = np.repeat(w, 2, axis=-1)[..., None]  # (..., 2m, 1): the weight of u and v rows
    lam = np.full(batch, 1e-6)
    for _ in range(iterations):
        N, g, cost = _normal_equations(R, C, X, obs, w2)
        delta = _damped_step(N, g, lam)
        Cn = C + delta[..., :3]
        Rn = rotvec_to_matrix(delta[..., 3:]) @ R
        ok = _weighted_cost(Rn, Cn, X, obs, w) <= cost
        R = np.where(ok[..., None, None], Rn, R)
        C = np.where(ok[..., None], Cn, C)
        lam = np.where(ok, np.maximum(lam * 0.1, 1e-12), lam * 10.0)
        if tol is not None:
            depth = np.sqrt(np.mean(np.sum((X - C[..., None, :]) ** 2, axis=-1), axis=-1))
            step = np.maximum(
                np.abs(delta[..., :3]).max(axis=-1) / depth, np.abs(delta[..., 3:]).max(axis=-1)
            )
            # A tiny step, accepted or rejected by round-off, means the minimum is reached.
            if np.all(step < tol):
                break
    N, _, _ = _normal_equations(R, C, X, obs, w2)
    return R, C, N


def hpr_jacobian(R: ArrayLike, step: float | None = None) -> NDArray[np.float64]:
    """d (heading, pitch, roll) [deg] / d dtheta [rad] at R (3, 3).

    The perturbation is ``R' = expm(skew(dtheta)) @ R``. Analytic (differentiating the
    arcsine/arctangents of :func:`georeg.rotation.hpr_from_rotation`) unless ``step`` is given
    or the pitch is within ~0.1 deg of +-90 deg, where central differences with step ``step``
    (default 1e-6 rad; heading differences wrapped to (-180, 180]) are used. Undefined at
    pitch = +-90 deg (gimbal lock).
    """
    R = np.asarray(R, dtype=float)
    if step is None:
        M = _BODY_TO_CAM.T @ R @ _MAP_TO_NED.T
        if abs(M[0, 2]) < 1.0 - 1e-6:
            return _kernels.hpr_jacobian_analytic(R, _BODY_TO_CAM.T, _MAP_TO_NED.T)
        step = 1e-6
    G = np.zeros((3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = step
        hp = np.array(hpr_from_rotation(rotvec_to_matrix(e) @ R))
        hm = np.array(hpr_from_rotation(rotvec_to_matrix(-e) @ R))
        d = hp - hm
        d[0] = (d[0] + 180.0) % 360.0 - 180.0
        d[2] = (d[2] + 180.0) % 360.0 - 180.0
        G[:, k] = d / (2.0 * step)
    return G


def covariance_hpr(R: ArrayLike, cov_native: ArrayLike) -> NDArray[np.float64]:
    """Covariance (6, 6) over (x, y, z [m], heading, pitch, roll [deg]) from one over
    (dC [m], dtheta [rad]) at rotation R (3, 3), by first-order propagation with
    :func:`hpr_jacobian`."""
    T = np.zeros((6, 6))
    T[:3, :3] = np.eye(3)
    T[3:, 3:] = hpr_jacobian(R)
    cov = np.asarray(cov_native, dtype=float)
    return T @ cov @ T.T


def _robust_weights(z: NDArray[np.float64], loss: str) -> NDArray[np.float64]:
    """rho'(z) of scipy's losses, z = (r / f_scale)^2."""
    if loss == "linear":
        return np.ones_like(z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    raise InputError(f"refine: unknown loss {loss!r}")


Loss = Literal["linear", "huber", "soft_l1", "cauchy"]
Variance = Literal["a-posteriori", "a-priori"]


@dataclass(frozen=True)
class RefineOptions:
    """Settings of :func:`refine`; every field is also accepted by :func:`refine` as a keyword
    shortcut (``refine(..., loss="huber")``).

    Attributes
    ----------
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        ``"linear"`` uses MINPACK LM (scipy ``method="lm"``); robust losses use ``"trf"``.
    f_scale : float
        Robust-loss soft threshold in units of the weighted residual, i.e. multiples of
        ``sigma_px`` (dimensionless).
    max_iterations : int
        Maximum number of function evaluations.
    variance : {"a-posteriori", "a-priori"}
        Scale the covariance by ``sigma0^2`` estimated from the residuals (needs n >= 4) or
        trust ``sigma_px`` (scale 1).
    """

    loss: Loss = "linear"
    f_scale: float = 2.0
    max_iterations: int = 100
    variance: Variance = "a-posteriori"


def _check_options(opt: RefineOptions) -> None:
    """Reject an unknown loss or variance and a non-positive ``f_scale``."""
    if opt.loss not in _LOSSES:
        raise InputError(f"refine: unknown loss {opt.loss!r} (one of {', '.join(_LOSSES)})")
    if opt.variance not in ("a-posteriori", "a-priori"):
        raise InputError(
            f"refine: variance must be 'a-posteriori' or 'a-priori', got {opt.variance!r}"
        )
    if not (np.isfinite(opt.f_scale) and opt.f_scale > 0):
        raise InputError(f"refine: f_scale must be positive, got {opt.f_scale!r}")


@dataclass(frozen=True)
class _RefineProblem:
    """One refinement's data, recentred: the residuals and Jacobian of the pose update ``p``.

    ``p = (dC, theta)`` about the initial pose (R0, C0); ``inv_sig`` (n,) is 1 / sigma_px.
    """

    Xl: NDArray[np.float64]
    uv: NDArray[np.float64]
    inv_sig: NDArray[np.float64]
    R0: NDArray[np.float64]
    C0: NDArray[np.float64]
    camera: Camera
    fxy: NDArray[np.float64]

    def pose_of(self, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The pose (R, C) of the update ``p``."""
        return rotvec_to_matrix(p[3:]) @ self.R0, self.C0 + p[:3]

    def pixel_jacobian(
        self, R: NDArray[np.float64], C: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Predicted pixels (n, 2) and their Jacobian (n, 2, 6), through the distortion."""
        xy, _, J = projection_jacobian(R, C, self.Xl)
        dist = self.camera.dist
        if dist.is_zero:
            Jp = J * self.fxy[None, :, None]
        else:
            # d pixels / d ideal normalized = diag(f) @ d distorted / d ideal.
            D = dist._jacobian(xy)
            Jp = self.fxy[None, :, None] * np.einsum("mab,mbk->mak", D, J)
        return self.camera.pixels(xy), Jp

    def fun(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weighted pixel residuals (2n,)."""
        R, C = self.pose_of(p)
        xy, _ = project_normalized(R, C, self.Xl)
        return ((self.camera.pixels(xy) - self.uv) * self.inv_sig[:, None]).ravel()

    def jac(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Jacobian (2n, 6) of :meth:`fun` with respect to ``p``."""
        R, C = self.pose_of(p)
        _, Jp = self.pixel_jacobian(R, C)
        Jp = Jp * self.inv_sig[:, None, None]
        Jp = Jp.reshape(2 * len(self.Xl), 6).copy()
        # Global parameters p = (dC, theta) about R0; the geometry Jacobian is for a
        # perturbation about R(p), related by the SO(3) left Jacobian.
        Jp[:, 3:] = Jp[:, 3:] @ left_jacobian(p[3:])
        return Jp


def _refine_problem(
    pose: Pose,
    world_points: ArrayLike,
    image_points: ArrayLike,
    camera: Camera,
    sigma_px: float | ArrayLike,
    min_n: int,
) -> tuple[_RefineProblem, NDArray[np.float64]]:
    """The checked, recentred problem and the origin it is recentred on."""
    X, uv = validate_correspondences(world_points, image_points, min_n, "refine")
    n = X.shape[0]
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(sig)) or np.any(sig <= 0):
        raise InputError("refine: sigma_px must be positive and finite")
    origin = X.mean(axis=0)
    Xl = X - origin
    R0 = np.asarray(pose.R)
    C0 = np.asarray(pose.center) - origin
    _, z0 = project_normalized(R0, C0, Xl)
    if np.any(z0 <= 0):
        raise DegenerateInputError(
            f"refine: {int(np.count_nonzero(z0 <= 0))} point(s) are behind the initial pose"
        )
    fxy = np.array([camera.fx, camera.fy])
    return _RefineProblem(Xl, uv, 1.0 / sig, R0, C0, camera, fxy), origin


def _least_squares(prob: _RefineProblem, opt: RefineOptions) -> Any:
    """scipy's least squares from the initial pose: LM for the linear loss, else TRF."""
    # Imported here: scipy.optimize costs ~0.7 s of start-up, and a photo's solve never needs it.
    from scipy.optimize import least_squares

    kwargs: dict[str, Any] = {"x_scale": "jac", "max_nfev": opt.max_iterations}
    if opt.loss == "linear":
        method = "lm"
    else:
        method = "trf"
        kwargs.update(loss=opt.loss, f_scale=opt.f_scale)
    try:
        return least_squares(prob.fun, np.zeros(6), jac=prob.jac, method=method, **kwargs)
    except ValueError as e:  # e.g. lm with 2n < 6 residuals
        raise DegenerateInputError(f"refine: {e}") from None


def _fit_statistics(
    prob: _RefineProblem, R: NDArray[np.float64], C: NDArray[np.float64], opt: RefineOptions
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, bool]:
    """Residuals (px), robust weights, native covariance, sigma0 and whether every point is in
    front, at the solution."""
    uv_hat, Jp = prob.pixel_jacobian(R, C)
    _, z = project_normalized(R, C, prob.Xl)
    res_px = uv_hat - prob.uv
    inv_sig = prob.inv_sig
    rw = res_px * inv_sig[:, None]
    # Per-residual robust weights (scipy applies the loss to each of the 2n residuals).
    rho1 = _robust_weights((rw / opt.f_scale) ** 2, opt.loss)  # (n, 2)
    Jw = Jp * inv_sig[:, None, None]
    N = np.einsum("ma,mai,maj->ij", rho1, Jw, Jw)
    dof = 2 * len(prob.Xl) - 6
    sigma0 = float(np.sqrt(np.sum(rho1 * rw * rw) / dof)) if dof > 0 else float("nan")
    try:
        cov_unit = np.linalg.inv(N)
        if not np.all(np.isfinite(cov_unit)) or np.linalg.cond(N) > 1e14:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        raise DegenerateInputError(
            "refine: the normal matrix is singular; the points do not determine the pose"
        ) from None
    scale = sigma0**2 if opt.variance == "a-posteriori" else 1.0
    return res_px, rho1, cov_unit * scale, sigma0, bool(np.all(z > 0))


def refine(
    pose: Pose,
    world_points: ArrayLike,
    image_points: ArrayLike,
    camera: Camera,
    *,
    sigma_px: float | ArrayLike = 1.0,
    options: RefineOptions | None = None,
    **shortcuts: Any,
) -> RefineResult:
    """Refine a pose by (robust) Levenberg-Marquardt on the pixel reprojection error.

    Parameters
    ----------
    pose : Pose
        Initial pose (e.g. from :func:`georeg.pnp.npoint.pnp` or a RANSAC hypothesis); all
        points must be in front of it.
    world_points : (n, 3) array_like
        Map coordinates, metres.
    image_points : (n, 2) array_like
        Measured pixel coordinates.
    camera : Camera
        Calibration, including distortion (modelled exactly).
    sigma_px : float or (n,) array_like
        Standard deviation of each image coordinate, pixels (isotropic per point).
    options : RefineOptions, optional
        The loss, its ``f_scale``, the largest number of function evaluations
        (``max_iterations``) and the covariance scaling (``variance``); None for the defaults.
    **shortcuts
        Any field of :class:`RefineOptions` by name (``loss="huber"``), applied over
        ``options``.

    Returns
    -------
    RefineResult

    Raises
    ------
    InputError
        Bad shapes, sigma, loss or variance.
    DegenerateInputError
        n < 3 (n < 4 for a-posteriori), NaN/inf, points behind the initial pose, or a
        singular normal matrix at the solution (pose not determined by the points).
    TypeError
        A keyword that is not a field of :class:`RefineOptions`.
    """
    require_pose(pose, "refine")
    require_camera(camera, "refine")
    opt = merge_options(RefineOptions, options, shortcuts, "refine")
    _check_options(opt)
    min_n = 4 if opt.variance == "a-posteriori" else 3
    prob, origin = _refine_problem(pose, world_points, image_points, camera, sigma_px, min_n)
    sol = _least_squares(prob, opt)

    R, C = prob.pose_of(sol.x)
    # Re-orthonormalise (rotvec_to_matrix is orthonormal to rounding; keep Pose's check happy).
    U, _, Vt = np.linalg.svd(R)
    R = U @ Vt
    res_px, rho1, cov_native, sigma0, in_front = _fit_statistics(prob, R, C, opt)
    cov = covariance_hpr(R, cov_native)
    sd = np.sqrt(np.diag(cov))
    std = dict(zip(("x", "y", "z", "heading", "pitch", "roll"), map(float, sd), strict=True))
    std["sigma0"] = sigma0
    msg = str(sol.message) + ("" if in_front else "; some points are behind the camera")
    return RefineResult(
        pose=Pose(R, C + origin),
        covariance=cov,
        covariance_native=cov_native,
        std=std,
        rmse_px=float(np.sqrt(np.mean(np.sum(res_px**2, axis=1)))),
        residuals_px=res_px,
        iterations=int(sol.nfev),
        success=bool(sol.success) and in_front,
        weights=rho1,
        message=msg,
    )
