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
* and, after the fit, the part of the reference error common to the whole footprint. A
  reference is georeferenced as a whole, so under one photo its pieces share a similarity: a
  common shift of every ground point by ``delta`` moves the camera by ``delta`` and leaves its
  attitude; a common rotation about the vertical and a common scale move the camera with the
  ground and turn its heading. They belong to the whole reference, so they are sized to move
  its extent's rms radius by the shift's sigma (``common_radius_m``; without it, or for a
  reference narrower than the landmarks' spread, the landmarks' own radius): a reference much
  wider than the photo is turned or scaled under the photo by a small part of its shift.
  None of these leaves a trace in the residuals, so they are added to the pose covariance
  from the stated accuracy alone.

Errors are rarely white across a frame: a reference mosaic whose parts are slightly off, a
band-to-band misregistration, relief the DEM smooths out, all displace neighbouring matches
alike. With enough matches the residuals say how much: the model error is split into a white
part and a spatially correlated part ``s_c^2 k(d / L)`` (``d`` the image distance of two
matches, ``k`` an exponential or a Gaussian correlation function), both estimated by
restricted maximum likelihood (REML, which accounts for what the pose fit itself absorbs),
with the function and the length ``L`` (a few fractions of the image diagonal) chosen by the
same likelihood. The correlated part is kept only when a likelihood-ratio test against the
white-only model finds it (5 %, Bonferroni over the candidates), screened first by Rao's score
test at the white-only fit: fitted to white noise the clamped estimate is biased up, and a
spurious field widens the std through the sandwich.
The pose stays the block-diagonal GLS estimate; its covariance is the sandwich
``N^-1 J^T W Sigma W J N^-1`` with the full ``Sigma``, so the part of a correlated error that
looks like a pose change, invisible in the residuals but implied by the estimated field, is
in the reported std.

RANSAC/LD's consensus takes every point within a loose gate of one isotropic sigma, so it
keeps the moderate tail of the errors: pieces of a reference mosaic displaced by a few of its
sigmas (relief the DEM lacks, seen from other views), a match pulled by a tree. Weighed in
with the rest, that tail moves the pose by several of its stds. So the adjustment screens its
points (Baarda's data snooping, with a robust scale): each point's residual, standardised by
its full covariance, is measured against the median of all of them, and the points beyond
``reject_sigma`` (3) such sigmas are set aside and the pose adjusted again on the others,
until the set settles. The median, not the model error, sets the scale, since the tail
inflates the model error it is estimated with. On the leave-one-out NGI frames (a mosaic of
the other frames as the reference; 20 solves of ``bench/bench_accuracy.py``) this took the
worst horizontal error from 0.82 to 0.31 GSD and the rms from 0.47 to 0.21 GSD.

The Cramér-Rao bound of the pose from the matches alone (no model error, no reference error,
no variance factor) is returned beside it: the yardstick of the matcher's efficiency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from statistics import NormalDist
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._options import merge_options
from .._threads import single_threaded_blas
from ..camera import Camera, Pose
from ..errors import DegenerateInputError
from ..rotation import rotvec_to_matrix
from ._geometry import projection_jacobian
from .refine import covariance_hpr

__all__ = ["AdjustOptions", "Adjustment", "adjust", "correlated_error", "screening_bound"]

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
        covariances and white model error), ``correlated`` (the spatially correlated model
        error), ``reference_independent`` (the landmarks' independent ground errors),
        ``reference_common`` (the footprint-wide reference error), ``interior`` (the camera's
        interior orientation, :attr:`AdjustOptions.interior_sigma`); their variances add up
        to the total. Plus ``model_error_px`` (white), ``correlated_error_px`` and
        ``correlation_length_px`` (the correlated field's std and length, pixels),
        ``sigma0`` and ``variance_factor_applied`` (1 when the components were estimated).
    residuals_px : (n, 2) array
        Observed minus predicted (ideal pixels).
    sigma0 : float
        A-posteriori standard deviation of unit weight with the estimated model error.
    model_error_px : float
    inliers : (n,) bool array
        The points the pose was adjusted on: False for those set aside by the screening
        (:attr:`AdjustOptions.reject_sigma`). ``residuals_px`` holds every point's.
    screening_distance : (n,) array
        Each point's standardised residual over the points' robust spread (see
        :func:`screening_bound`); NaN when no screening ran.
    """

    pose: Pose
    covariance: NDArray[np.float64]
    std: dict[str, float]
    crb_std: dict[str, float]
    std_terms: dict[str, object] = field(default_factory=dict)
    residuals_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    sigma0: float = math.nan
    model_error_px: float = 0.0
    inliers: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    screening_distance: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


#: Below this many matches the correlated part is not estimated (two variance components and
#: a length need data); the white model error and the variance factor are used instead.
MIN_CORRELATED_POINTS = 20

#: Candidate correlation lengths, fractions of the image diagonal.
CORRELATION_LENGTHS = (0.05, 0.1, 0.2, 0.4)

#: Candidate correlation functions of the correlated part (see :func:`correlated_error`).
CORRELATION_KERNELS = ("exponential", "gaussian")

#: Significance level of the likelihood-ratio test that adds the correlated part.
CORRELATION_TEST_LEVEL = 0.05


def _blocks(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 2, 2) blocks -> the (2n, 2n) block-diagonal matrix (point-major order)."""
    n = len(S)
    out = np.zeros((2 * n, 2 * n))
    idx = np.arange(n)
    for a in range(2):
        for b in range(2):
            out[2 * idx + a, 2 * idx + b] = S[:, a, b]
    return out


def _sandwich(Ni: NDArray, B: NDArray, Sigma: NDArray) -> NDArray[np.float64]:
    """``N^-1 (W J)^T Sigma (W J) N^-1`` with ``B = W J`` as (n, 2, 6)."""
    Bf = B.reshape(-1, 6)
    return Ni @ (Bf.T @ Sigma @ Bf) @ Ni


def _restricted(
    r: NDArray[np.float64], J: NDArray[np.float64], Sig: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The REML projector ``P = Sigma^-1 - Sigma^-1 J (J^T Sigma^-1 J)^-1 J^T Sigma^-1``,
    ``P r`` and the restricted log-likelihood of residuals ``r`` under covariance ``Sig``."""
    from scipy.linalg import lapack

    L = np.linalg.cholesky(Sig)
    # Sigma^-1 from its Cholesky factor (LAPACK potri): a third of a general inverse.
    Si, info = lapack.dpotri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed ({info})")
    Si = np.tril(Si) + np.tril(Si, -1).T
    SiJ = Si @ J
    A = J.T @ SiJ
    P = Si - SiJ @ np.linalg.solve(A, SiJ.T)
    Pr = P @ r
    logdet = 2.0 * float(np.sum(np.log(np.diag(L))))
    return P, Pr, -0.5 * (logdet + float(np.linalg.slogdet(A)[1]) + float(r @ Pr))


def _times_kron(P: NDArray[np.float64], K: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P kron(K, I_2)`` for a (2n, 2n) ``P`` (point-major) as two products with ``K``."""
    m = len(P)
    P3 = P.reshape(m, -1, 2)
    return np.stack([P3[:, :, 0] @ K, P3[:, :, 1] @ K], axis=-1).reshape(m, m)


def _reml(
    r: NDArray[np.float64],
    J: NDArray[np.float64],
    S0: NDArray[np.float64],
    K: NDArray[np.float64] | None,
    start: NDArray[np.float64],
    iterations: int = 12,
    rtol: float = 0.05,
) -> tuple[NDArray[np.float64], float, NDArray[np.float64], NDArray[np.float64]]:
    """REML variance components ``theta >= 0`` of ``Sigma = S0 + theta_0 I`` (``K`` None)
    or ``Sigma = S0 + theta_0 I + theta_1 kron(K, I_2)`` (``K`` the (n, n) correlation of
    the points, ``Sigma`` point-major).

    Fisher scoring on the restricted likelihood of the residual contrasts (fixed effects
    ``J``) from ``start``; returns the components, the restricted log-likelihood at them and
    the projector ``P`` and ``P r`` there (:func:`_restricted`). An iteration costs a
    Cholesky factor, its inverse and one product ``P kron(K, I_2)``. The tolerance is
    relative: a variance component estimated from ``m`` residuals is only known to
    ``sqrt(2 / m)`` anyway.
    """
    m = len(r)
    th = np.asarray(start, dtype=float).copy()
    floor = 1e-6 * max(float(np.trace(S0)) / m, 1e-300)
    V = None if K is None else np.kron(K, np.eye(2))
    diag = np.diag_indices(m)
    ll = -math.inf
    for it in range(iterations + 1):
        Sig = S0.copy()
        Sig[diag] += th[0]
        if V is not None:
            Sig += th[1] * V
        P, Pr, ll = _restricted(r, J, Sig)
        if it == iterations:
            break
        # Score and expected information; P is symmetric, so tr(A B) = sum(A * B^T).
        if V is None or K is None:
            score = np.array([-0.5 * np.trace(P) + 0.5 * Pr @ Pr])
            F = np.array([[0.5 * np.sum(P * P)]])
        else:
            PV = _times_kron(P, K)
            score = 0.5 * np.array([-np.trace(P) + Pr @ Pr, -np.trace(PV) + Pr @ (V @ Pr)])
            f01 = np.sum(P * PV.T)
            F = 0.5 * np.array([[np.sum(P * P), f01], [f01, np.sum(PV * PV.T)]])
        new = np.maximum(th + np.linalg.lstsq(F, score, rcond=None)[0], 0.0)
        done = bool(np.all(np.abs(new - th) <= rtol * np.maximum(new, floor)))
        th = new
        if done:
            iterations = it + 1  # one more pass for the likelihood at the final theta
    return th, ll, P, Pr


def _score_statistic(
    P: NDArray[np.float64], Pr: NDArray[np.float64], K: NDArray[np.float64], white: bool
) -> float:
    """Rao's score statistic for adding ``theta_c kron(K, I_2)`` at ``theta_c = 0``, from the
    white-only fit's projector ``P`` and ``P r``: ``U^2 / I`` where ``U > 0`` (else 0, the
    component cannot be negative), ``I`` the information of ``theta_c`` net of the white
    component's when that one was estimated inside its range (``white``)."""
    PV = _times_kron(P, K)
    w = (K @ Pr.reshape(-1, 2)).reshape(-1)
    U = 0.5 * (float(Pr @ w) - float(np.trace(PV)))
    if not U > 0:
        return 0.0
    info = 0.5 * float(np.sum(PV * PV.T))
    if white:
        i_cw = 0.5 * float(np.sum(P * PV.T))
        info -= i_cw * i_cw / (0.5 * float(np.sum(P * P)))
    return U * U / info if info > 0 else math.inf


def _kernel(name: str, d: NDArray[np.float64], length: float) -> NDArray[np.float64]:
    """Correlation matrix of a stationary field at distances ``d`` (same units as ``length``)."""
    if name == "exponential":
        return np.exp(-d / length)
    if name == "gaussian":
        return np.exp(-0.5 * (d / length) ** 2)
    raise ValueError(f"unknown correlation kernel {name!r}")


def _boundary_lrt_critical(level: float, candidates: int) -> float:
    """Critical value of the likelihood-ratio statistic for one variance component.

    Under the null the component sits on the boundary (zero), where the statistic follows
    the mixture 1/2 chi2_0 + 1/2 chi2_1 (Self & Liang 1987); the largest of ``candidates``
    such statistics (kernels x lengths) is tested at ``level`` with Bonferroni's bound, so
    ``P(chi2_1 > c) = 2 level / candidates``, i.e. ``c = z^2`` at ``1 - level / candidates``.
    """
    z = NormalDist().inv_cdf(1.0 - level / max(candidates, 1))
    return z * z


def correlated_error(
    r: NDArray[np.float64],
    J: NDArray[np.float64],
    S0: NDArray[np.float64],
    uv: NDArray[np.float64],
    size: tuple[int, int] | None,
    lengths: tuple[float, ...] = CORRELATION_LENGTHS,
    kernels: tuple[str, ...] = CORRELATION_KERNELS,
    level: float = CORRELATION_TEST_LEVEL,
) -> tuple[float, float, float, NDArray[np.float64]] | None:
    """White and spatially correlated model-error variances from the residuals (REML).

    The white-only model is fitted first, and Rao's score test there screens the candidate
    fields (a kernel at a length). When one passes, each is fitted beside the white part;
    the fields are kept, averaged by their restricted likelihood, only when the
    likelihood-ratio test of the best against the white-only model also rejects it at
    ``level``: a component fitted to noise is biased up (it is clamped at zero), and through
    the sandwich a spurious field widens the pose std far more than the residuals warrant.

    Parameters
    ----------
    r : (n, 2) array
        Residuals at the adjusted pose (ideal normalised coordinates).
    J : (n, 2, 6) array
        Their Jacobian with respect to the pose.
    S0 : (n, 2, 2) array
        Known covariance of each residual (matches and ground errors), same units.
    uv : (n, 2) array
        Image positions (pixels), for the distances.
    size : (width, height) or None
        Image size (pixels); the distances are in units of its diagonal.
    lengths : tuple of float
        Candidate correlation lengths (fractions of the diagonal).
    kernels : tuple of str
        Candidate correlation functions: ``"exponential"`` ``exp(-d / L)`` (rough fields) and
        ``"gaussian"`` ``exp(-d^2 / 2 L^2)`` (smooth ones, e.g. a warp of the reference).
    level : float
        Significance level of the test for the correlated part.

    Returns
    -------
    (s2_white, s2_correlated, length_px, K) or None
        Variances (ideal normalised units^2), the most likely length in pixels and the
        (n, n) correlation matrix, each averaged over the candidate fields with weights
        proportional to their restricted likelihood; ``s2_correlated = 0``, a NaN length and a
        zero ``K`` when the correlated part is not significant. None when the likelihood
        cannot be evaluated.
    """
    n = len(r)
    d = np.linalg.norm(uv[:, None, :] - uv[None, :, :], axis=-1)
    diag = math.hypot(*size) if size is not None else float(d.max())
    if not diag > 0:
        return None
    rf, Jf, S0f = r.reshape(-1), J.reshape(-1, 6), _blocks(S0)
    scale = float(np.trace(S0f)) / (2 * n)
    try:
        th_w, ll_w, P_w, Pr_w = _reml(rf, Jf, S0f, None, np.array([0.1 * scale]))
    except np.linalg.LinAlgError:
        return None
    white_only = (float(th_w[0]), 0.0, math.nan, np.zeros((n, n)))
    crit = _boundary_lrt_critical(level, len(kernels) * len(lengths))
    cands = [(name, frac, _kernel(name, d, frac * diag)) for name in kernels for frac in lengths]
    # Screen first (Rao's score test at the white-only fit, the same asymptotic null as the
    # likelihood ratio): no candidate significant there, no field. It costs one product
    # per candidate where the fits cost several iterations each, and residuals without a
    # field are the common case. A field is kept only when both tests find it.
    if max(_score_statistic(P_w, Pr_w, K, th_w[0] > 0) for _, _, K in cands) <= crit:
        return white_only
    start0 = np.array([max(float(th_w[0]), 0.01 * scale), 0.1 * scale])
    fits: list[tuple[float, float, float, float, NDArray]] = []
    start = start0
    for k, (name, frac, K) in enumerate(cands):
        # Neighbouring lengths give similar components: each fit starts from the last.
        if k == 0 or name != cands[k - 1][0]:
            start = start0
        try:
            th, ll, _, _ = _reml(rf, Jf, S0f, K, start)
        except np.linalg.LinAlgError:
            continue
        fits.append((ll, float(th[0]), float(th[1]), frac * diag, K))
        start = np.maximum(th, 0.01 * start0)
    if not fits:
        return None
    ll_best = max(f[0] for f in fits)
    if 2.0 * (ll_best - ll_w) <= crit:
        return white_only
    # The likelihood tells the fields apart by their short-range structure, but the pose
    # absorbs their long-range part, where the candidates differ most: average the
    # candidates' covariances by their likelihood (equal priors, equal parameter counts)
    # rather than betting on the best one.
    w = np.array([math.exp(f[0] - ll_best) for f in fits])
    w /= w.sum()
    s2_w = float(sum(wi * f[1] for wi, f in zip(w, fits, strict=True)))
    field_cov = sum(wi * f[2] * f[4] for wi, f in zip(w, fits, strict=True))
    s2_c = float(sum(wi * f[2] for wi, f in zip(w, fits, strict=True)))
    if not s2_c > 0.0:
        return white_only
    length = max(fits, key=lambda f: f[0])[3]
    return s2_w, s2_c, length, np.asarray(field_cov) / s2_c


def _ideal_cov(camera: Camera, xy: NDArray[np.float64], cov_px: NDArray[np.float64]) -> NDArray:
    """Pixel covariances (n, 2, 2) -> ideal normalised coordinates, through the distortion."""
    F = np.diag([camera.fx, camera.fy])
    if camera.dist.is_zero:
        A = np.broadcast_to(F, (len(xy), 2, 2))
    else:
        A = F @ camera.dist._jacobian(xy)
    Ai = np.linalg.inv(A)
    return Ai @ cov_px @ np.swapaxes(Ai, -1, -2)


@dataclass(frozen=True)
class AdjustOptions:
    """Settings of :func:`adjust`; every field is also accepted by :func:`adjust` as a keyword
    shortcut (``adjust(..., common_cov=c)``).

    Attributes
    ----------
    common_cov : (3, 3) array, optional
        Covariance of the ground shift shared by all points (m^2): added to the position
        covariance, with the rotation and scale that go with it (see ``_common_cov``).
    common_radius_m : float, optional
        RMS radius (m) of the region the reference was georeferenced over as a whole (its
        extent): the common rotation and scale are those that move it by the shift's sigma.
        None, or a radius under the points' own, takes the points' rms radius (the largest
        similarity a shift of that size goes with).
    iterations : int
        Gauss-Newton iterations.
    estimate_model_error : bool
        Estimate the isotropic model-error variance from the residuals.
    interior_sigma : (float, float) or (float, float, float), optional
        1-sigma of the camera's interior orientation: its focal length (relative, 0.01 =
        1 %; fx and fy together), principal point (pixels, per axis) and, third, the aspect
        fx / fy (relative, beyond the common focal error; default 0, square pixels). Propagated
        into the pose covariance (``std_terms["interior"]``); None or zeros for a camera taken
        as exact.
    reject_sigma : float, optional
        Points whose standardised residual lies beyond this many robust sigmas are set aside
        and the pose is adjusted on the others (``Adjustment.inliers``); None keeps every
        point. See the module docstring and :func:`adjust`'s notes.
    """

    common_cov: ArrayLike | None = None
    common_radius_m: float | None = None
    iterations: int = 10
    estimate_model_error: bool = True
    interior_sigma: tuple[float, ...] | None = None
    reject_sigma: float | None = 3.0


@dataclass(frozen=True)
class _Problem:
    """The adjustment's data, recentred: ground points, ideal observations and their
    covariances (ideal normalised units; ``G`` the ground covariances, m^2, or None)."""

    Xr: NDArray[np.float64]
    xy: NDArray[np.float64]
    C_m: NDArray[np.float64]
    G: NDArray[np.float64] | None
    iterations: int

    def subset(self, keep: NDArray[np.bool_]) -> _Problem:
        """The same problem on the points ``keep`` (the same recentring)."""
        G = None if self.G is None else self.G[keep]
        return _Problem(self.Xr[keep], self.xy[keep], self.C_m[keep], G, self.iterations)

    def ground_blocks(self, J: NDArray) -> NDArray:
        """The ground covariances propagated into the image through the Jacobian ``J``."""
        if self.G is None:
            return np.zeros_like(self.C_m)
        JX = -J[:, :, :3]
        return JX @ self.G @ np.swapaxes(JX, -1, -2)

    def system(
        self, R: NDArray, C: NDArray, s2: float, with_ground: bool = True
    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Normal matrix, right-hand side, residuals and weights at (R, C) with model error
        ``s2``."""
        xh, _, J = projection_jacobian(R, C, self.Xr)
        r = self.xy - xh
        S = self.C_m + s2 * np.eye(2)
        if self.G is not None and with_ground:
            JX = -J[:, :, :3]  # d xy / d X = - d xy / d C
            S = S + JX @ self.G @ np.swapaxes(JX, -1, -2)
        W = np.linalg.inv(S)
        N = np.einsum("nki,nkl,nlj->ij", J, W, J)
        b = np.einsum("nki,nkl,nl->i", J, W, r)
        return N, b, r, W

    def chi2(self, R: NDArray, C: NDArray, s2: float) -> float:
        """Weighted sum of squared residuals at (R, C) with model error ``s2``."""
        _, _, r, W = self.system(R, C, s2)
        return float(np.einsum("ni,nij,nj->", r, W, r))

    def fit(self, R: NDArray, C: NDArray, s2: float) -> tuple[NDArray, NDArray]:
        """Gauss-Newton on the pose with model error ``s2``."""
        for _ in range(self.iterations):
            N, b, _, _ = self.system(R, C, s2)
            try:
                dp = np.linalg.solve(N, b)
            except np.linalg.LinAlgError:
                raise DegenerateInputError("singular normal matrix in the adjustment") from None
            C = C + dp[:3]
            R = rotvec_to_matrix(dp[3:]) @ R
            if np.abs(dp[:3]).max() < 1e-7 and np.abs(dp[3:]).max() < 1e-12:
                break
        return R, C


def _model_error_at_dof(prob: _Problem, R: NDArray, C: NDArray, dof: int) -> float:
    """Variance component: the model-error variance at which chi^2 equals its dof (bisection)."""
    if prob.chi2(R, C, 0.0) <= dof:
        return 0.0
    lo, hi = 0.0, 1e-8
    while prob.chi2(R, C, hi) > dof and hi < 1.0:
        hi *= 4.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if prob.chi2(R, C, mid) > dof else (lo, mid)
    return hi


def _fit_white(
    prob: _Problem, R: NDArray, C: NDArray, s2_m: float, estimate: bool, dof: int
) -> tuple[NDArray, NDArray, float]:
    """The pose fitted with the white model error, re-estimated (``estimate``) and refitted
    until it settles (at most three fits)."""
    for outer in range(3):
        R, C = prob.fit(R, C, s2_m)
        if not estimate or outer == 2:
            break
        s2_new = _model_error_at_dof(prob, R, C, dof)
        if abs(s2_new - s2_m) <= 1e-3 * max(s2_new, 1e-30):
            s2_m = s2_new
            break
        s2_m = s2_new
    return R, C, s2_m


@dataclass(frozen=True)
class _CovTerms:
    """The pose covariance over (dC, dtheta) by source, and the model-error components."""

    native: NDArray  # GLS total, without the footprint-wide reference error
    white: NDArray
    correlated: NDArray
    ground: NDArray
    variance_factor: float
    s2_white: float
    s2_correlated: float
    length_px: float


def _terms_correlated(
    prob: _Problem,
    N: NDArray,
    W: NDArray,
    J: NDArray,
    corr: tuple[float, float, float, NDArray[np.float64]],
) -> _CovTerms:
    """Sandwich covariances with the REML components (which replace the variance factor)."""
    s2_m, s2_c, length_px, K = corr
    Ni = np.linalg.inv(N)
    B = np.einsum("nij,njk->nik", W, J)  # (n, 2, 6): W J, block by block
    cov_white = _sandwich(Ni, B, _blocks(prob.C_m + s2_m * np.eye(2)))
    cov_corr = s2_c * _sandwich(Ni, B, np.kron(K, np.eye(2)))
    cov_ground = _sandwich(Ni, B, _blocks(prob.ground_blocks(J)))
    cov_native = cov_white + cov_corr + cov_ground
    return _CovTerms(cov_native, cov_white, cov_corr, cov_ground, 1.0, s2_m, s2_c, length_px)


def _terms_white(
    prob: _Problem, R: NDArray, C: NDArray, N: NDArray, s2_m: float, sigma0: float, dof: int
) -> _CovTerms:
    """Inverse-normal covariances scaled by the variance factor."""
    # With many degrees of freedom sigma0 is well determined either way; with few, it
    # may widen the covariance but never narrow it.
    vf = sigma0**2 if dof >= 30 else max(sigma0**2, 1.0)
    cov_native = np.linalg.inv(N) * vf
    N_match, *_ = prob.system(R, C, s2_m, with_ground=False)
    cov_white = np.linalg.inv(N_match) * vf
    cov_ground = cov_native - cov_white
    return _CovTerms(cov_native, cov_white, np.zeros((6, 6)), cov_ground, vf, s2_m, 0.0, math.nan)


def _common_cov(
    R: NDArray, C: NDArray, Xr: NDArray, common: NDArray, radius_m: float | None = None
) -> NDArray[np.float64]:
    """Pose covariance (6 x 6, native) of the reference error common to the footprint.

    A reference is georeferenced as a whole, so what its pieces share under one photo is a
    similarity, not only a shift: the shift ``common`` (m^2) plus a rotation about the vertical
    and a scale, each of the size that moves the reference's rms radius ``radius_m`` by the
    shift's horizontal sigma (``sigma_rot = sigma_scale = sigma_xy / radius_m``). Without a
    radius, or with one under the landmarks' own rms horizontal radius ``rho``, ``rho`` is
    used: the reference cannot have been georeferenced over less ground than the landmarks
    span, so that is the largest rotation and scale the shift goes with.
    The camera follows the ground: a rotation ``w`` about the vertical through the landmarks'
    centroid ``X0`` moves it by ``w e_z x (C - X0)`` and turns the world-to-camera rotation
    by ``-w R e_z``; a scale ``s`` moves it by ``s (C - X0)``.
    """
    cov = np.zeros((6, 6))
    cov[:3, :3] = common
    sxy = math.sqrt(max(0.5 * (common[0, 0] + common[1, 1]), 0.0))
    c0 = C - Xr.mean(axis=0)
    rho = math.sqrt(float(np.mean(np.sum((Xr[:, :2] - Xr[:, :2].mean(axis=0)) ** 2, axis=1))))
    if radius_m is not None and math.isfinite(radius_m):
        rho = max(rho, float(radius_m))
    if sxy > 0.0 and rho > 0.0:
        ez = np.array([0.0, 0.0, 1.0])
        a_rot = np.concatenate([np.cross(ez, c0), -R @ ez])
        a_scale = np.concatenate([c0, np.zeros(3)])
        cov += (sxy / rho) ** 2 * (np.outer(a_rot, a_rot) + np.outer(a_scale, a_scale))
    return cov


def _interior_cov(
    xy: NDArray, N: NDArray, W: NDArray, J: NDArray, camera: Camera, sigma: tuple[float, ...]
) -> NDArray[np.float64]:
    """Pose covariance (6 x 6, native) of the interior orientation's error ``sigma`` (focal
    relative, principal point px): the estimator's linear response to the shift each
    parameter's 1-sigma error makes in the observations.

    The observations are ideal normalised coordinates, computed with the camera as given. A
    true focal length ``f (1 + e)`` moves the distorted normalised coordinates ``xd`` by
    ``-e xd``, a principal point shifted by ``d`` px by ``-d / f``; both pass into ideal
    coordinates through the distortion's Jacobian. An aspect error ``a`` (fx (1 + a / 2),
    fy (1 - a / 2)) moves them by ``(-a / 2 xd_x, a / 2 xd_y)``. The pose the GLS returns
    moves by ``N^-1 J^T W dxy``, with the normal matrix ``N``, weights ``W`` and Jacobian ``J``
    it used, at the observations ``xy``."""
    sf, spp, sa = (*(float(v) for v in sigma), 0.0)[:3]
    n = len(xy)
    xd = camera.dist.apply(xy) if not camera.dist.is_zero else xy
    shifts = [
        -sf * xd,
        np.broadcast_to([-spp / camera.fx, 0.0], (n, 2)),
        np.broadcast_to([0.0, -spp / camera.fy], (n, 2)),
    ]
    if sa > 0.0:
        shifts.append(0.5 * sa * np.stack([-xd[:, 0], xd[:, 1]], axis=1))
    if not camera.dist.is_zero:
        Di = np.linalg.inv(camera.dist._jacobian(xy))
        shifts = [np.einsum("nij,nj->ni", Di, d) for d in shifts]
    JW = np.einsum("nki,nkl->nil", J, W)  # (n, 6, 2)
    resp = [np.linalg.solve(N, np.einsum("nil,nl->i", JW, d)) for d in shifts]
    return np.asarray(sum(np.outer(v, v) for v in resp), dtype=np.float64)


def _to_std(R: NDArray, cov: NDArray) -> dict[str, float]:
    """Standard deviations (x, y, z [m], heading, pitch, roll [deg]) of a native covariance."""
    c = covariance_hpr(R, cov)
    return {k: float(np.sqrt(max(c[i, i], 0.0))) for i, k in enumerate(_KEYS)}


def _std_terms(
    R: NDArray,
    t: _CovTerms,
    cov_common: NDArray,
    cov_interior: NDArray,
    f2: float,
    sigma0: float,
) -> dict[str, object]:
    """Per axis, the standard deviation of each term alone, and the model-error components."""
    s_gls = _to_std(R, t.native)
    s_white_ground = _to_std(R, t.white + t.ground)
    s_white = _to_std(R, t.white)
    return {
        "matching": s_white,
        "correlated": {
            k: float(np.sqrt(max(s_gls[k] ** 2 - s_white_ground[k] ** 2, 0.0))) for k in _KEYS
        },
        "reference_independent": {
            k: float(np.sqrt(max(s_white_ground[k] ** 2 - s_white[k] ** 2, 0.0))) for k in _KEYS
        },
        "reference_common": _to_std(R, cov_common),
        "interior": _to_std(R, cov_interior),
        "model_error_px": float(np.sqrt(t.s2_white * f2)),
        "correlated_error_px": float(np.sqrt(t.s2_correlated * f2)),
        "correlation_length_px": t.length_px,
        "sigma0": sigma0,
        "variance_factor_applied": t.variance_factor,
    }


@single_threaded_blas
def adjust(
    pose: Pose,
    world_points: ArrayLike,
    image_points: ArrayLike,
    image_cov: ArrayLike,
    camera: Camera,
    *,
    ground_cov: ArrayLike | None = None,
    options: AdjustOptions | None = None,
    **shortcuts: Any,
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
    options : AdjustOptions, optional
        The common ground covariance (``common_cov``), the Gauss-Newton iterations and
        whether to estimate the model error; None for the defaults.
    **shortcuts
        Any field of :class:`AdjustOptions` by name (``common_cov=c``), applied over
        ``options``.

    Returns
    -------
    Adjustment

    Raises
    ------
    DegenerateInputError
        Fewer than 4 points or a singular normal matrix.
    TypeError
        A keyword that is not a field of :class:`AdjustOptions`.

    Notes
    -----
    The screening (module docstring) runs with :data:`MIN_SCREENED_POINTS` points or more
    and sets aside at most :data:`MAX_REJECTED_SHARE` of them; a point's distance is
    ``sqrt(r^T S^-1 r / s)``, ``s`` the median of ``r^T S^-1 r`` over all points over
    ``2 ln 2`` (its value for points of the model), and it is set aside beyond
    ``screening_bound(reject_sigma)``. The covariance, model error and ``sigma0`` are those
    of the points kept.
    """
    opt = merge_options(AdjustOptions, options, shortcuts, "adjust")
    X = np.asarray(world_points, dtype=float).reshape(-1, 3)
    uv = np.asarray(image_points, dtype=float).reshape(-1, 2)
    C_px = np.asarray(image_cov, dtype=float).reshape(-1, 2, 2)
    n = len(X)
    if n < 4:
        raise DegenerateInputError(f"adjust needs at least 4 points, got {n}")
    G = None
    if ground_cov is not None:
        G = np.broadcast_to(np.asarray(ground_cov, dtype=float), (n, 3, 3))
    origin = X.mean(axis=0)
    xy = camera.normalized(uv)
    # Built once: the screening's passes adjust subsets of it.
    prob = _Problem(X - origin, xy, _ideal_cov(camera, xy, C_px), G, opt.iterations)
    if opt.reject_sigma is None or n < MIN_SCREENED_POINTS:
        return _adjust_points(pose, prob, origin, uv, camera, opt)
    bound2 = screening_bound(opt.reject_sigma) ** 2
    # The screening fits with the white model error alone: the correlated part's REML costs
    # many times more (0.6 s for 250 points), and the adjustment proper runs once, on the
    # points kept. Each pass screens every point (one set aside may come back) at the last
    # pose, against the spread of all of them.
    floor = max(MIN_SCREENED_POINTS, math.ceil(MAX_REJECTED_SHARE * n))
    keep = np.ones(n, dtype=bool)
    fit = _adjust_points(pose, prob, origin, uv, camera, opt, correlated=False)
    for _ in range(SCREENING_PASSES):
        d2, _ = _screening_distances(fit, prob, origin, camera)
        new = d2 <= bound2
        if np.array_equal(new, keep) or new.sum() < floor:
            break
        keep = new
        fit = _adjust_points(
            fit.pose, prob.subset(keep), origin, uv[keep], camera, opt, correlated=False
        )
    out = _adjust_points(fit.pose, prob.subset(keep), origin, uv[keep], camera, opt)
    # Every point's residual and distance at the final pose, those set aside included.
    d2, resid = _screening_distances(out, prob, origin, camera)
    return replace(out, residuals_px=resid, inliers=keep, screening_distance=np.sqrt(d2))


def screening_bound(k: float) -> float:
    """The screening's bound on a point's distance (:attr:`Adjustment.screening_distance`)
    for ``k`` sigma: the 2-D radius with the tail probability of ``k`` sigma in 1-D
    (3 sigma, 0.27 %: 3.44)."""
    return math.sqrt(-2.0 * math.log(math.erfc(k / math.sqrt(2.0))))


#: Points needed for the screening (the robust spread needs a sample); fewer are kept whole.
MIN_SCREENED_POINTS = 12

#: The screening sets aside at most this share of the points: beyond it the spread itself
#: is in doubt (the median's breakdown point), and they are kept.
MAX_REJECTED_SHARE = 0.5

#: Passes of the screening (each a fit with the white model error); it usually settles in two.
SCREENING_PASSES = 4

#: The least spread the screening measures against (a share of the stated variance): residuals
#: a hundredth of their sigma fit the model exactly, and none is set aside for being a few
#: such hundredths off (noise-free data, rounding).
SCREENING_SCALE_FLOOR = 1e-4

#: Median of the chi-square distribution with 2 degrees of freedom, ``2 ln 2``.
_CHI2_2_MEDIAN = 2.0 * math.log(2.0)


def _screening_distances(
    a: Adjustment, prob: _Problem, origin: NDArray[np.float64], camera: Camera
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every point's squared distance at the adjusted pose, and its residual (ideal pixels).

    The distance is the standardised residual ``r^T S^-1 r`` (``S`` the point's match
    covariance, white model error and projected ground covariance: chi-square with 2 degrees
    of freedom for a point of the model) over its median-based scale, floored at
    :data:`SCREENING_SCALE_FLOOR`: measured against the points' own spread, as a tail of
    reference errors inflates the model error it is estimated with."""
    s2 = a.model_error_px**2 / (camera.fx * camera.fy)
    _, _, r, W = prob.system(a.pose.R, a.pose.center - origin, s2)
    z2 = np.asarray(np.einsum("ni,nij,nj->n", r, W, r), dtype=np.float64)
    scale = max(float(np.median(z2)) / _CHI2_2_MEDIAN, SCREENING_SCALE_FLOOR)
    return z2 / scale, r * np.array([camera.fx, camera.fy])


def _adjust_points(
    pose: Pose,
    prob: _Problem,
    origin: NDArray[np.float64],
    uv: NDArray[np.float64],
    camera: Camera,
    opt: AdjustOptions,
    correlated: bool = True,
) -> Adjustment:
    """The adjustment on the points of ``prob`` (recentred on ``origin``; ``uv`` their
    pixels), no screening; with ``correlated`` False, the model error is white only (the
    screening's fits)."""
    Xr = prob.Xr
    n = len(Xr)
    R = pose.R.copy()
    C = pose.center - origin
    s2_m = 0.0  # model-error variance, ideal normalised units
    dof = max(2 * n - 6, 1)

    corr = None
    if correlated and opt.estimate_model_error and n >= MIN_CORRELATED_POINTS:
        # White and correlated model error by REML at the fit without model error, then the
        # weights refitted with the white part (the correlated part enters the covariance).
        R, C = prob.fit(R, C, 0.0)
        _, _, r, _ = prob.system(R, C, 0.0)
        _, _, J = projection_jacobian(R, C, Xr)
        corr = correlated_error(r, J, prob.C_m + prob.ground_blocks(J), uv, camera.size)
        if corr is not None:
            s2_m = corr[0]
    R, C, s2_m = _fit_white(prob, R, C, s2_m, opt.estimate_model_error and corr is None, dof)

    N, _, r, W = prob.system(R, C, s2_m)
    sigma0 = math.sqrt(prob.chi2(R, C, s2_m) / dof)
    N_crb, *_ = prob.system(R, C, 0.0, with_ground=False)
    cov_crb = np.linalg.inv(N_crb)
    cov_common = np.zeros((6, 6))
    if opt.common_cov is not None:
        common = np.asarray(opt.common_cov, dtype=float)
        cov_common = _common_cov(R, C, Xr, common, opt.common_radius_m)
    final = Pose(R, C + origin)
    _, _, J = projection_jacobian(R, C, Xr)
    if corr is not None:
        terms = _terms_correlated(prob, N, W, J, corr)
    else:
        terms = _terms_white(prob, R, C, N, s2_m, sigma0, dof)
    cov_interior = np.zeros((6, 6))
    if opt.interior_sigma is not None and any(opt.interior_sigma):
        cov_interior = _interior_cov(prob.xy, N, W, J, camera, opt.interior_sigma)
    f2 = camera.fx * camera.fy
    total = covariance_hpr(final.R, terms.native + cov_common + cov_interior)
    return Adjustment(
        pose=final,
        covariance=total,
        std={k: float(np.sqrt(max(total[i, i], 0.0))) for i, k in enumerate(_KEYS)},
        crb_std=_to_std(final.R, cov_crb),
        std_terms=_std_terms(final.R, terms, cov_common, cov_interior, f2, sigma0),
        residuals_px=r * np.array([camera.fx, camera.fy]),
        sigma0=sigma0,
        model_error_px=float(np.sqrt(terms.s2_white * f2)),
        inliers=np.ones(n, dtype=bool),
        screening_distance=np.full(n, np.nan),
    )
