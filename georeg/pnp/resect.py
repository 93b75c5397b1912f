"""RANSAC/LD: the location determination algorithm of Fischler & Bolles, Section IV.A.

The algorithm, as the paper states it and as implemented here:

1. Triples of 6-tuples are drawn by a quasi-random method that spreads them over the image
   (``georeg.robust`` spatially spread sampler; PROSAC ordering when a match quality is given).
2. Every real P3P solution of a triple is a separate hypothesis ("camera position considered").
3. The error of each hypothesis is estimated by propagating the image errors of its three
   points (the 6th element of the 6-tuples, default one pixel) to the pose: the pose of a P3P
   sample is an exactly determined function of its six image coordinates, so its covariance
   is ``J^-1 diag(sigma^2) J^-T`` with ``J`` the 6x6 Jacobian of those coordinates with respect
   to the pose (first-order equivalent of the paper's perturbation experiment).
4. That covariance is propagated to an error ellipse around every landmark's predicted image
   position; a landmark is in the consensus set when its observed position lies inside the
   ellipse (Mahalanobis gate, chi-square with 2 degrees of freedom). The ellipses' size comes
   from the confidence number G: the probability that *every* good landmark of the ``m`` lies
   inside its ellipse is at least G (per landmark ``1 - (1 - G) / m``, Bonferroni), so that the
   consensus set is exact with probability G rather than missing ``(1 - G) m`` good landmarks.
5. Every consensus set of six or more is refined by least squares, re-selected with the refined
   pose's ellipses and refined again, until it is stable; a member that lies outside the
   ellipse of the pose fitted to the other members (a gross error the fit has pulled inside its
   own ellipse) is then dropped while that lowers the fit's cost. Consensus sets compete by
   the truncated quadratic cost (MSAC) of their refined pose, never by the P3P pose's own
   score: a P3P pose's ellipses are wide, and a loose consensus with gross errors inside them
   scores better than the correct consensus does under its sharp least-squares ellipses.
6. The trial count follows ``k = ceil(log(1 - G) / log(1 - w^3))`` (with ``w`` re-estimated
   from the best refined consensus so far when not given); a consensus with fewer than six
   members (the paper's rule) or one that chance could explain is a failure, never a pose.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import MIN_CONSENSUS, check_int, check_real, check_seed
from .._options import merge_options
from ..camera import Camera, Pose, _shown, require_camera
from ..errors import DegenerateInputError, InputError, ResectionError
from ..robust import ransac
from . import _kernels
from ._geometry import projection_jacobian
from .p3p import p3p_batch
from .refine import covariance_hpr, gauss_newton

__all__ = ["Resection", "Alternative", "ResectOptions", "resect", "gate_radius", "MIN_CONSENSUS"]

# The paper's six-member rule, MIN_CONSENSUS (in georeg._checks, shared with the command line's
# --landmark-count): fewer consistent landmarks than this is a failure.
#: Largest model-induced standard deviation of a predicted image position admitted in a gate,
#: in image sigmas (per axis); see :func:`_mahalanobis`.
_CAP_SIGMAS = 5.0
#: Gauss-Newton budget and convergence tolerance (relative step) of every least-squares fit.
_GN_ITERATIONS = 20
_GN_TOL = 1e-9
#: Landmarks in the pre-test of each hypothesis (large problems only).
_PREVIEW = 32


def gate_radius(confidence: float, m: int) -> float:
    """Mahalanobis gate radius such that all ``m`` good data fall inside with probability
    ``>= confidence`` (chi-square, 2 degrees of freedom, Bonferroni over the ``m``)."""
    alpha = (1.0 - confidence) / max(m, 1)
    # The chi-square survival function with 2 degrees of freedom is exp(-c / 2).
    return math.sqrt(-2.0 * math.log(alpha))


@dataclass(frozen=True)
class Alternative:
    """Another pose that explains much of the data (a real ambiguity, reported not hidden)."""

    pose: Pose
    n_inliers: int
    rmse_px: float
    cost_ratio: float  # weighted SSR of this pose / SSR of the returned one, on the same set


def _xyz(v: Any, degrees: bool = False) -> str:
    """A position for a ``repr``, no array syntax: millimetres, or x, y to 1e-8 degrees."""
    places = (8, 8, 3) if degrees else (3, 3, 3)
    return "(" + ", ".join(f"{float(c):.{n}f}" for c, n in zip(v, places, strict=True)) + ")"


def _short(std: Mapping[str, float]) -> str:
    """Standard deviations for a ``repr``: 4 significant digits."""
    return "{" + ", ".join(f"{k}: {float(v):.4g}" for k, v in std.items()) + "}"


@dataclass(frozen=True)
class Resection:
    """Result of :func:`resect`.

    Attributes
    ----------
    pose : Pose
        Least-squares pose on the final consensus set.
    covariance : (6, 6) array
        Covariance of (x, y, z [m], heading, pitch, roll [deg]).
    std : dict
        Standard deviations with keys x, y, z (m), heading, pitch, roll (deg).
    inliers : (n,) bool array
        The final consensus set, recomputed against ``pose``.
    residuals_px : (n, 2) array
        Observed minus predicted image position for every datum, in pixels of the ideal
        (distortion-free) image.
    mahalanobis : (n,) array
        Normalized residual of every datum against ``pose``.
    gate : float
        Mahalanobis radius of the consensus gate (see :func:`gate_radius`).
    trials : int
        Triples considered.
    positions_considered : int
        P3P solutions (camera positions) considered.
    rmse_px : float
        Root mean square reprojection error over the inliers (pixels).
    sigma0 : float
        A-posteriori standard deviation of unit weight.
    alternatives : list of Alternative
        Other poses whose consensus or fit came close.
    """

    pose: Pose
    covariance: NDArray[np.float64]
    std: dict[str, float]
    inliers: NDArray[np.bool_]
    residuals_px: NDArray[np.float64]
    mahalanobis: NDArray[np.float64]
    trials: int
    positions_considered: int
    rmse_px: float
    sigma0: float
    gate: float
    alternatives: list[Alternative] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def center(self) -> NDArray[np.float64]:
        return self.pose.center

    def __repr__(self) -> str:
        # The dataclass's would print every residual and the covariance: pages for a result.
        return (
            f"Resection(center={_xyz(self.center)}, heading_deg={self.heading_deg:.4f}, "
            f"pitch_deg={self.pitch_deg:.4f}, roll_deg={self.roll_deg:.4f}, "
            f"std={_short(self.std)}, n_inliers={self.n_inliers} of {len(self.inliers)}, "
            f"rmse_px={self.rmse_px:.3f}, sigma0={self.sigma0:.3f}, "
            f"alternatives={len(self.alternatives)})"
        )

    @property
    def heading_deg(self) -> float:
        return self.pose.heading_pitch_roll()[0]

    @property
    def pitch_deg(self) -> float:
        return self.pose.heading_pitch_roll()[1]

    @property
    def roll_deg(self) -> float:
        return self.pose.heading_pitch_roll()[2]

    @property
    def n_inliers(self) -> int:
        return int(self.inliers.sum())


# -- the LD model plugged into the generic engine ------------------------------------------


@dataclass
class _LDData:
    X: NDArray[np.float64]  # (m, 3) recentred map points
    xy: NDArray[np.float64]  # (m, 2) ideal normalized image coordinates
    bearings: NDArray[np.float64]  # (m, 3)
    var: NDArray[np.float64]  # (m,) image variance, normalized units^2
    cap: NDArray[np.float64]  # (m,) largest model-induced variance admitted per datum

    def __len__(self) -> int:
        return int(self.X.shape[0])


_NP = 9 + 3 + 36  # R, C, pose covariance


def _pack(R: NDArray, C: NDArray, cov: NDArray) -> NDArray[np.float64]:
    h = R.shape[0]
    return np.concatenate([R.reshape(h, 9), C.reshape(h, 3), cov.reshape(h, 36)], axis=1)


def _unpack(params: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    p = np.atleast_2d(params)
    return p[:, :9].reshape(-1, 3, 3), p[:, 9:12], p[:, 12:].reshape(-1, 6, 6)


class LocationModel:
    """The Location Determination Problem as a model of the RANSAC engine.

    Hypotheses are P3P poses with their first-order covariance; residuals are Mahalanobis
    distances of the observed image positions from the predicted ones.
    """

    sample_size = 3

    def __init__(self, gate: float):
        self.gate = gate

    def fit_minimal(self, data: _LDData, samples: NDArray[np.intp]) -> tuple[NDArray, NDArray]:
        R, C, valid = p3p_batch(data.X[samples], data.bearings[samples])
        owner = np.nonzero(valid)[0]
        R = R[valid]
        C = C[valid]
        if R.shape[0] == 0:
            return np.zeros((0, _NP)), owner
        s = samples[owner]  # (h, 3)
        # cov = J^-1 diag(var) J^-T with J the 6x6 Jacobian of the three image points (compiled
        # transcription of _p3p_covariances_reference); singular triples are dropped.
        cov, ok = _kernels.p3p_covariances(R, C, data.X[s], data.var[s])
        return _pack(R[ok], C[ok], cov[ok]), owner[ok]

    def residuals(
        self, params: NDArray, data: _LDData, index: NDArray[np.intp] | None = None
    ) -> NDArray[np.float64]:
        # Compiled transcription of _mahalanobis (the numpy reference, kept for the tests).
        return _kernels.mahalanobis(
            np.atleast_2d(params), data.X, data.xy, data.var, data.cap, self.gate, index
        )

    def deleted_residuals(
        self, params: NDArray, data: _LDData, inliers: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """Mahalanobis distance of every member of ``inliers`` from the pose of the others.

        ``params`` must be the least-squares pose of exactly ``inliers`` (a fixed point of
        the consensus), whose covariance is the inverse normal matrix; non-members get 0.
        Compiled transcription of :func:`_deleted_mahalanobis`.
        """
        idx = np.flatnonzero(inliers)
        out = np.zeros(len(data))
        out[idx] = _kernels.deleted_mahalanobis(params, data.X, data.xy, data.var, idx)
        return out

    def fit(self, data: _LDData, inliers: NDArray[np.bool_], init: NDArray | None = None) -> Any:
        if init is None or inliers.sum() < 4:
            return None
        R0, C0, _ = _unpack(init)
        R, C, N = gauss_newton(
            R0[0],
            C0[0],
            data.X[inliers],
            data.xy[inliers],
            1.0 / data.var[inliers],
            iterations=_GN_ITERATIONS,
            tol=_GN_TOL,
        )
        try:
            cov = np.linalg.inv(N)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(cov)):
            return None
        return _pack(R[None], C[None], cov[None])[0]


def _p3p_covariances_reference(
    R: NDArray, C: NDArray, X: NDArray, var: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Numpy reference of :func:`georeg.pnp._kernels.p3p_covariances` (poses (h, 3, 3),
    (h, 3), their triples (h, 3, 3) and image variances (h, 3)) -> cov (h, 6, 6), ok (h,)."""
    _, z, J = projection_jacobian(R, C, X)  # J (h, 3, 2, 6)
    Js = J.reshape(-1, 6, 6)
    v = np.repeat(var, 2, axis=1)  # (h, 6)
    with np.errstate(all="ignore"):
        ok = np.abs(np.linalg.det(Js)) > 1e-300
        Jinv = np.linalg.inv(np.where(ok[:, None, None], Js, np.eye(6)))
        cov = np.einsum("hij,hj,hkj->hik", Jinv, v, Jinv)
    ok &= np.all(np.isfinite(cov.reshape(-1, 36)), axis=1) & np.all(z > 0, axis=1)
    return np.where(ok[:, None, None], cov, 0.0), ok


def _mahalanobis(
    R: NDArray,
    C: NDArray,
    cov: NDArray,
    X: NDArray,
    xy: NDArray,
    var: NDArray,
    cap: NDArray,
    gate: float,
) -> NDArray[np.float64]:
    """Mahalanobis distances (h, m) of observations from predictions under pose uncertainty.

    Numpy reference of :func:`georeg.pnp._kernels.mahalanobis`, which
    :meth:`LocationModel.residuals` uses.

    The ellipse of datum i under hypothesis h has covariance ``S = J cov J^T + var_i I`` with
    ``J`` the 2x6 projection Jacobian. A degenerate hypothesis has a huge ``cov`` and would
    accept everything, so its model-induced part is limited to trace ``cap_i`` (a few image
    sigmas). Since then ``lambda_max(S) <= var_i + cap_i``, any datum with
    ``|e|^2 > gate^2 (var_i + cap_i)`` is outside the gate whatever ``S`` is: its distance is
    reported as the lower bound ``|e| / sqrt(var_i + cap_i)`` and ``S`` is only formed for the
    few data that could pass (wrong hypotheses have almost none).
    """
    RC = np.einsum("hij,hj->hi", R, C)
    Xc = np.matmul(X[None, :, :], np.swapaxes(R, 1, 2)) - RC[:, None, :]  # (h, m, 3)
    z = Xc[..., 2]
    zs = np.where(z > 1e-12, z, 1e-12)
    u = Xc[..., 0] / zs
    v = Xc[..., 1] / zs
    e0 = xy[:, 0] - u
    e1 = xy[:, 1] - v
    e2 = e0 * e0 + e1 * e1
    wide = var + cap
    d = np.sqrt(e2 / wide)
    cand = (e2 <= gate * gate * wide) & (z > 1e-12)
    d[z <= 1e-12] = np.inf
    hi, mi = np.nonzero(cand)
    if hi.size:
        uu, vv, iz = u[hi, mi], v[hi, mi], 1.0 / zs[hi, mi]
        Rk = R[hi]
        J = np.empty((hi.size, 2, 6))
        J[:, 0, :3] = -(Rk[:, 0] - uu[:, None] * Rk[:, 2]) * iz[:, None]
        J[:, 1, :3] = -(Rk[:, 1] - vv[:, None] * Rk[:, 2]) * iz[:, None]
        J[:, 0, 3] = -uu * vv
        J[:, 0, 4] = 1.0 + uu * uu
        J[:, 0, 5] = -vv
        J[:, 1, 3] = -(1.0 + vv * vv)
        J[:, 1, 4] = uu * vv
        J[:, 1, 5] = uu
        S = J @ cov[hi] @ np.swapaxes(J, 1, 2)  # (k, 2, 2)
        s00, s01, s11 = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
        tr = s00 + s11
        ck = cap[mi]
        scale = np.where(tr > ck, ck / np.where(tr > 0, tr, 1.0), 1.0)
        vk = var[mi]
        s00 = s00 * scale + vk
        s11 = s11 * scale + vk
        s01 = s01 * scale
        a, b = e0[hi, mi], e1[hi, mi]
        det = s00 * s11 - s01 * s01
        d[hi, mi] = np.sqrt(np.maximum((s11 * a * a - 2 * s01 * a * b + s00 * b * b) / det, 0.0))
    return d


def _deleted_mahalanobis(
    R: NDArray, C: NDArray, cov: NDArray, X: NDArray, xy: NDArray, var: NDArray
) -> NDArray[np.float64]:
    """Leave-one-out Mahalanobis distances (k,) of the data a least-squares pose was fitted to.

    Numpy reference of :func:`georeg.pnp._kernels.deleted_mahalanobis`, which
    :meth:`LocationModel.deleted_residuals` uses. ``R``, ``C`` is the least-squares pose of
    the k points ``X``, ``xy`` (image variances ``var``) and ``cov`` the inverse of its normal
    matrix. To first order the residual ``e_i`` of datum i has covariance
    ``var_i I - J_i cov J_i^T`` (its own observation pulls the fit towards it), and the
    residual it would have against the fit of the other k - 1 data is
    ``(I - H_ii)^-1 e_i`` with ``H_ii = J_i cov J_i^T / var_i``. The Mahalanobis distance of
    that prediction error under its covariance ``var_i (I - H_ii)^-1`` is

        ``d_i^2 = e_i^T (var_i I - J_i cov J_i^T)^-1 e_i``,

    the same gate test :func:`_mahalanobis` applies to a datum outside the fit (there
    ``var_i I + J cov J^T``), without refitting. A datum the others cannot predict
    (``H_ii`` singular to rounding) cannot be tested and gets 0.
    """
    xy_hat, _, J = projection_jacobian(R, C, X)
    e = xy - xy_hat
    S = var[:, None, None] * np.eye(2) - J @ cov @ np.swapaxes(J, 1, 2)
    s00, s01, s11 = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    det = s00 * s11 - s01 * s01
    a, b = e[:, 0], e[:, 1]
    ok = (det > 0) & (s00 > 0)
    with np.errstate(all="ignore"):
        d2 = (s11 * a * a - 2 * s01 * a * b + s00 * b * b) / np.where(ok, det, 1.0)
    return np.where(ok, np.sqrt(np.maximum(d2, 0.0)), 0.0)


# -- input checking ----------------------------------------------------------------------


def _checked_sigma(sigma_px: ArrayLike, n: int) -> NDArray[np.float64]:
    """``sigma_px`` as (n,) floats: one number for all, or one per correspondence."""
    want = f"sigma_px must be a number or an array of shape ({n},), one per correspondence"
    try:
        s = np.asarray(sigma_px, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{want}, got {_shown(sigma_px)}") from None
    if s.ndim > 1 or (s.ndim == 1 and s.shape not in ((n,), (1,))):
        raise InputError(f"{want}, got shape {s.shape}")
    return np.broadcast_to(s.reshape(-1), (n,)).copy()


def _check_options(opt: ResectOptions) -> None:
    """Refuse a setting out of range or of the wrong type, naming it and its value."""
    check_real("confidence", opt.confidence, minimum=0.0, maximum=1.0, min_open=True, max_open=True)
    check_real(
        "outlier_prob", opt.outlier_prob, minimum=0.0, maximum=1.0, max_open=True, optional=True
    )
    check_real("significance", opt.significance, minimum=0.0, min_open=True)
    if opt.min_consensus is not None:
        check_int("min_consensus", opt.min_consensus, 1)
    if opt.max_trials is not None:
        check_int("max_trials", opt.max_trials, 1)
    if not isinstance(opt.seed, np.random.Generator):  # a Generator passes on to the engine
        check_seed("seed", opt.seed)


def _check_inputs(
    world: ArrayLike, image: ArrayLike, sigma_px: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    X = np.asarray(world, dtype=float)
    uv = np.asarray(image, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"world_points must have shape (n, 3), got {X.shape}")
    if uv.ndim != 2 or uv.shape[1] != 2 or uv.shape[0] != X.shape[0]:
        raise InputError(f"image_points must have shape ({X.shape[0]}, 2), got {uv.shape}")
    n = X.shape[0]
    sig = _checked_sigma(sigma_px, n)
    for name, a in (("world_points", X), ("image_points", uv), ("sigma_px", sig)):
        bad = ~np.all(np.isfinite(a.reshape(n, -1)), axis=1)
        if bad.any():
            raise InputError(f"{name} has NaN/inf at row(s) {np.nonzero(bad)[0][:10].tolist()}")
    if np.any(sig <= 0):
        raise InputError("sigma_px must be positive")
    if n < 4:
        raise DegenerateInputError(f"need at least 4 correspondences, got {n}")
    dup = _kernels.duplicate_rows(X)  # numpy.unique(axis=0) semantics, without its overhead
    if dup.size:
        raise DegenerateInputError(f"duplicate world points (first at row(s) {dup.tolist()})")
    Xc = X - X.mean(axis=0)
    s = np.linalg.svd(Xc, compute_uv=False)
    if s[1] <= 1e-9 * max(s[0], 1e-300):
        raise DegenerateInputError("all world points are collinear")
    return X, uv, sig


# -- the algorithm ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ResectOptions:
    """Settings of :func:`resect`; every field is also accepted by :func:`resect` as a keyword
    shortcut (``resect(world, image, camera, seed=0)``).

    Attributes
    ----------
    outlier_prob : float, optional
        Probability ``1 - w`` (in [0, 1)) that a correspondence is a gross mismatch. When
        omitted, ``w`` is re-estimated from the best consensus found so far.
    confidence : float
        The paper's confidence number G, a probability in (0, 1): used for the error-ellipse
        gates and for the number of trials (default 0.99).
    min_consensus : int, optional
        The paper's threshold t, a number of landmarks: stop as soon as a consensus this large
        is found.
    max_trials : int, optional
        Upper bound on the triples drawn.
    significance : float
        Largest admitted expected number of consensus sets this large arising by chance from
        wrong hypotheses (an a-contrario test guarding the six-member rule; default 0.01).
    seed : int, optional
        Seed of every random choice.
    """

    outlier_prob: float | None = None
    confidence: float = 0.99
    min_consensus: int | None = None
    max_trials: int | None = None
    significance: float = 0.01
    seed: int | None = None


@dataclass(frozen=True)
class _Solution:
    """The returned pose (recentred frame) on its final consensus, with its fit statistics."""

    R: NDArray[np.float64]
    C: NDArray[np.float64]
    cov: NDArray[np.float64]  # (6, 6), scaled by the variance factor when it exceeds one
    inliers: NDArray[np.bool_]
    residuals_px: NDArray[np.float64]
    ssr: float  # weighted sum of squared residuals over the inliers
    sigma0: float
    rmse_px: float


def _ld_data(
    world_points: ArrayLike, image_points: ArrayLike, sigma_px: ArrayLike, camera: Camera
) -> tuple[_LDData, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Checked inputs as the model's data (map points recentred): data, origin, uv, sigma."""
    X_raw, uv, sig = _check_inputs(world_points, image_points, sigma_px)
    n = X_raw.shape[0]
    origin = X_raw.mean(axis=0)
    X = X_raw - origin
    xy = camera.normalized(uv)
    if not np.all(np.isfinite(xy)):
        raise InputError("image_points could not be undistorted")
    var = (sig / camera.f) ** 2
    bear = np.concatenate([xy, np.ones((n, 1))], axis=1)
    bear /= np.linalg.norm(bear, axis=1, keepdims=True)
    # Contiguous float64 arrays: the compiled kernels read them in place.
    data = _LDData(
        X=np.ascontiguousarray(X),
        xy=np.ascontiguousarray(xy, dtype=np.float64),
        bearings=bear,
        var=np.ascontiguousarray(var),
        cap=_CAP_SIGMAS**2 * 2.0 * var,
    )
    return data, origin, uv, sig


def _consensus_search(
    data: _LDData,
    uv: NDArray[np.float64],
    quality: ArrayLike | None,
    opt: ResectOptions,
    gate: float,
) -> Any:
    """The RANSAC engine on the LD model (Section IV.A steps 1-4 and 6); raises on failure."""
    n = len(data)
    w = None if opt.outlier_prob is None else 1.0 - opt.outlier_prob
    result = ransac(
        data,
        LocationModel(gate),
        gate,
        confidence=opt.confidence,
        inlier_ratio=w,
        min_consensus=opt.min_consensus,
        max_trials=opt.max_trials,
        seed=opt.seed,
        scoring="msac",
        local_optimization=True,
        # The LD residuals carry each hypothesis's own uncertainty (its error ellipses), so a
        # P3P pose's score says little about its least-squares refit's: every consensus that
        # could make a pose is refined, and consensus sets compete by their refined fit.
        lo_candidates="all",
        quality=None if quality is None else np.asarray(quality, dtype=float),
        spread=uv,
        min_inliers=MIN_CONSENSUS,
        # Pre-test T(d, 1): almost no wrong pose has even one of d random landmarks inside its
        # small ellipses, while a right one misses all d only with probability (1 - w)^d.
        preview=_PREVIEW if n > 2 * _PREVIEW else None,
        preview_min_inliers=1,
    )
    if result.params is None or not result.success:
        raise ResectionError(
            f"no significant consensus: {result.reason} "
            f"({int(result.trials)} triples, {int(result.hypotheses)} camera positions "
            "considered)"
        )
    return result


def _solution(
    data: _LDData,
    pose: tuple[NDArray, NDArray],
    cov_native: NDArray,
    inl: NDArray[np.bool_],
    sig: NDArray[np.float64],
    camera: Camera,
) -> _Solution:
    """Residuals, a-posteriori sigma, RMSE and the scaled covariance of the final pose."""
    R, C = pose
    k = int(inl.sum())
    xy_hat, _ = _project(R, C, data.X)
    res_px = (data.xy - xy_hat) * np.array([camera.fx, camera.fy])
    ssr = float(np.sum(res_px[inl] ** 2 / sig[inl, None] ** 2))
    dof = max(2 * k - 6, 1)
    sigma0 = math.sqrt(ssr / dof)
    rmse = float(np.sqrt(np.mean(np.sum(res_px[inl] ** 2, axis=1))))
    # Covariances are scaled by the a-posteriori variance factor only when it exceeds one:
    # residuals larger than the given sigmas widen them, but residuals smaller than the
    # sigmas never claim more precision than the observations were said to have.
    cov_n = cov_native * max(sigma0**2, 1.0)
    return _Solution(R, C, cov_n, inl, res_px, ssr, sigma0, rmse)


def resect(
    world_points: ArrayLike,
    image_points: ArrayLike,
    camera: Camera,
    *,
    sigma_px: ArrayLike = 1.0,
    quality: ArrayLike | None = None,
    options: ResectOptions | None = None,
    **shortcuts: Any,
) -> Resection:
    """Find the camera pose from landmark correspondences containing gross errors.

    Parameters
    ----------
    world_points : (n, 3) array
        Landmark map coordinates in metres (raw, e.g. UTM; recentred internally).
    image_points : (n, 2) array
        Observed image positions in pixels (pixel-centre convention, distorted as recorded).
    camera : Camera
        Interior orientation (focal length, principal point, distortion).
    sigma_px : float or (n,) array
        Expected image error of each observation in pixels (the 6-tuples' sixth element).
    quality : (n,) array, optional
        Match quality (higher is better) for PROSAC ordering of the samples.
    options : ResectOptions, optional
        Outlier probability, confidence, stopping, significance and seed (default
        ``ResectOptions()``).
    **shortcuts
        Any field of :class:`ResectOptions` by keyword (``seed=0``, ``confidence=0.999``,
        ...), applied over ``options``.

    Returns
    -------
    Resection

    Raises
    ------
    InputError, DegenerateInputError
        Malformed or degenerate input.
    ResectionError
        No significant consensus (fewer than six consistent landmarks, or one chance explains).
    TypeError
        For a keyword that is not a field of :class:`ResectOptions`.
    """
    opt = merge_options(ResectOptions, options, shortcuts, "resect")
    _check_options(opt)
    require_camera(camera, "resect")  # a file's path was an AttributeError in the kernels
    data, origin, uv, sig = _ld_data(world_points, image_points, sigma_px, camera)
    n = len(data)
    gate = gate_radius(opt.confidence, n)
    result = _consensus_search(data, uv, quality, opt, gate)
    trials = int(result.trials)
    considered = int(result.hypotheses)

    fitted = result.inliers if result.fixed_point else None
    pose, inl, cov_native = _final_least_squares(data, result.params, gate, fitted)
    k = int(inl.sum())
    if k < MIN_CONSENSUS:
        raise ResectionError(
            f"no significant consensus: the best pose is consistent with {k} landmarks, "
            f"fewer than the {MIN_CONSENSUS} the six-member rule requires "
            f"({trials} triples, {considered} camera positions considered)"
        )
    R, C = pose
    params = _pack(R[None], C[None], cov_native[None])
    d = _LD_distances(params, data, gate)
    nfa = _chance_consensus(data, params, gate, k, max(considered, 1), camera)
    if nfa > opt.significance:
        raise ResectionError(
            f"no significant consensus: {k} consistent landmarks out of {n} could arise by "
            f"chance (expected {nfa:.2g} such sets among {considered} hypotheses)"
        )
    best = _solution(data, pose, cov_native, inl, sig, camera)
    final_pose = Pose(R, C + origin)
    cov_hpr = covariance_hpr(final_pose.R, best.cov)
    std = {
        key: float(np.sqrt(cov_hpr[i, i]))
        for i, key in enumerate(("x", "y", "z", "heading", "pitch", "roll"))
    }
    return Resection(
        pose=final_pose,
        covariance=cov_hpr,
        std=std,
        inliers=inl,
        residuals_px=best.residuals_px,
        mahalanobis=d,
        trials=trials,
        positions_considered=considered,
        rmse_px=best.rmse_px,
        sigma0=best.sigma0,
        gate=gate,
        alternatives=_alternatives(data, result, best, origin, gate, camera.f),
        extra={"chance_consensus": nfa, "origin": origin},
    )


def _project(R: NDArray, C: NDArray, X: NDArray) -> tuple[NDArray, NDArray]:
    Xc = (X - C) @ R.T
    return Xc[:, :2] / Xc[:, 2:3], Xc[:, 2]


def _LD_distances(params: NDArray, data: _LDData, gate: float) -> NDArray[np.float64]:
    return LocationModel(gate).residuals(params, data)[0]


def _final_least_squares(
    data: _LDData,
    params: NDArray,
    gate: float,
    fitted: NDArray[np.bool_] | None = None,
    max_rounds: int = 10,
) -> tuple[tuple[NDArray, NDArray], NDArray[np.bool_], NDArray]:
    """Least squares on the consensus, extended with every consistent datum, until stable.

    ``params`` is the engine's result, the least-squares fit of the set ``fitted`` when the
    engine reports one (then nothing is refitted if that set is its consensus); the loop ends
    when the consensus recomputed against the current least-squares pose is the set that pose
    was fitted to, so the returned inlier set belongs to the returned pose.
    """
    R, C, cov = _unpack(params)
    R, C, cov = R[0], C[0], cov[0]
    for _ in range(max_rounds):
        inl = _LD_distances(_pack(R[None], C[None], cov[None]), data, gate) <= gate
        if fitted is not None and np.array_equal(inl, fitted):
            break
        if inl.sum() < 4:
            break
        R, C, N = gauss_newton(
            R,
            C,
            data.X[inl],
            data.xy[inl],
            1.0 / data.var[inl],
            iterations=_GN_ITERATIONS,
            tol=_GN_TOL,
        )
        cov = np.linalg.inv(N)
        fitted = inl
    return (R, C), inl, cov


def _chance_consensus(
    data: _LDData, params: NDArray, gate: float, k: int, tests: int, camera: Camera
) -> float:
    """Expected number of wrong hypotheses with a consensus of ``k`` or more (a-contrario).

    A wrong pose puts a gross error inside a gate with probability about the gate's area over
    the image area; among ``tests`` hypotheses, each fitted exactly to 3 data, the chance of
    ``k - 3`` further agreements is a binomial tail. This quantifies the paper's argument
    (Section II.C) that ``y^(t - n)`` must be very small.
    """
    m = len(data)
    if k <= 3 or m <= 3:
        return float(tests)
    if camera.size is not None:
        area_px = float(camera.size[0] * camera.size[1])
    else:
        uv = data.xy * camera.f
        span = np.ptp(uv, axis=0)
        area_px = float(max(span[0], 1.0) * max(span[1], 1.0))
    # Ellipse area pi * gate^2 * sqrt(det S) with S at its largest admitted size.
    var_px = float(np.median(data.var)) * camera.f**2
    ellipse = math.pi * gate**2 * var_px * (1.0 + _CAP_SIGMAS**2)
    p = min(ellipse / area_px, 1.0)
    # P(N > k - 4), N ~ B(m - 3, p).
    return float(tests * binomial_tail(k - 4, m - 3, p))


def binomial_tail(k: int, n: int, p: float) -> float:
    """``P(N > k)`` for ``N ~ B(n, p)``: scipy's ``bdtrc(k, n, p)``.

    Summed term by term in logs (at most ``n`` terms), so a tail far below 1e-300 of a large
    ``n`` underflows to 0 instead of losing digits; written here because importing
    ``scipy.special`` costs about 0.15 s of every command's start-up.
    """
    if k < 0:
        return 1.0
    if k >= n or p <= 0.0:
        return 0.0
    if p >= 1.0:
        return 1.0
    j = np.arange(k + 1, n + 1, dtype=float)
    # log C(n, j) from log C(n, k + 1), stepping by (n - j) / (j + 1).
    log_c0 = math.lgamma(n + 1.0) - math.lgamma(k + 2.0) - math.lgamma(n - k)
    steps = np.log(n - j[:-1]) - np.log(j[:-1] + 1.0)
    log_c = log_c0 + np.concatenate([[0.0], np.cumsum(steps)])
    log_pmf = log_c + j * math.log(p) + (n - j) * math.log1p(-p)
    return float(min(np.exp(log_pmf).sum(), 1.0))


def _planar_candidates(
    X: NDArray[np.float64], xy: NDArray[np.float64], flatness: float = 0.1
) -> list[tuple[NDArray, NDArray]]:
    """Both poses of the planar two-fold ambiguity (IPPE, Collins & Bartoli 2014, via OpenCV)
    for a near-planar landmark set, as starting points; empty when the set is not flat."""
    if X.shape[0] < 4:
        return []
    Xc = X - X.mean(axis=0)
    _, sv, vt = np.linalg.svd(Xc, full_matrices=False)
    if sv[2] > flatness * sv[0]:
        return []
    flat = X - np.outer(Xc @ vt[2], vt[2])  # landmarks projected onto their best-fit plane
    import cv2

    try:
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(
            flat.astype(np.float64),
            xy.astype(np.float64),
            np.eye(3),
            None,
            flags=cv2.SOLVEPNP_IPPE,
        )
    except cv2.error:
        return []
    out = []
    for rv, tv in zip(rvecs, tvecs, strict=True):
        R = cv2.Rodrigues(rv)[0]
        out.append((R, -R.T @ np.asarray(tv, dtype=float).ravel()))
    return out


def _alternatives(
    data: _LDData, result: Any, best: _Solution, origin: NDArray, gate: float, f: float
) -> list[Alternative]:
    """Distinct poses that explain the data nearly as well as the returned one.

    Candidates are the engine's runners-up (hypotheses with a different consensus, e.g. the
    other P3P solutions of a winning triple) and, for a near-planar landmark set, both IPPE
    poses of the final consensus: these find the two-fold planar ambiguity, where both poses
    explain the *same* consensus. All candidates are refined together (one batched
    Gauss-Newton) by least squares on the final consensus set.
    """
    C0, cov_best, inl, ssr_best = best.C, best.cov, best.inliers, best.ssr
    cands = [_unpack(p)[:2] for p, _ in (getattr(result, "alternatives", None) or [])]
    Rs = [R[0] for R, _ in cands]
    Cs = [C[0] for _, C in cands]
    planar = _planar_candidates(data.X[inl], data.xy[inl])
    Rs += [R for R, _ in planar]
    Cs += [C for _, C in planar]
    if not Rs:
        return []
    w_in = 1.0 / data.var[inl]
    Rb, Cb, Nb = gauss_newton(
        np.stack(Rs),
        np.stack(Cs),
        data.X[inl],
        data.xy[inl],
        w_in,
        iterations=30,
        tol=_GN_TOL,
        independent=True,  # a slowly converging candidate does not keep the others iterating
    )
    # Candidates are refined to convergence, so two poses are the same minimum when their
    # centres agree to a fraction of the returned pose's standard deviation (an ambiguity
    # itself inflates that deviation, so a multiple of it would merge distinct minima).
    tol = 0.5 * float(np.sqrt(np.trace(cov_best[:3, :3])))
    seen = [C0]
    out: list[Alternative] = []
    for R, C, N in zip(Rb, Cb, Nb, strict=True):
        if any(np.linalg.norm(C - s) < tol for s in seen):
            continue
        xy_hat, z = _project(R, C, data.X[inl])
        if np.any(z <= 0):
            continue
        try:
            cov = np.linalg.inv(N)
        except np.linalg.LinAlgError:
            continue
        ssr = float(np.sum((data.xy[inl] - xy_hat) ** 2 * w_in[:, None]))
        ratio = ssr / max(ssr_best, 1e-12)
        # A competitor matters when its fit of the same set is comparable (a few times the
        # winner's chi-square) and it keeps a consensus the six-member rule accepts.
        if ratio >= 4.0 or not np.all(np.isfinite(cov)):
            continue
        n_alt = int(np.sum(_LD_distances(_pack(R[None], C[None], cov[None]), data, gate) <= gate))
        if n_alt >= MIN_CONSENSUS:
            seen.append(C)
            rmse = float(np.sqrt(np.mean(np.sum((data.xy[inl] - xy_hat) ** 2, axis=1)))) * f
            out.append(Alternative(Pose(R, C + origin), n_alt, rmse, ratio))
    out.sort(key=lambda a: a.cost_ratio)
    return out
