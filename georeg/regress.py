"""Regression on synthesized problems: the paper's experiments as seeded suites, and a report.

:func:`run` executes suites of :data:`georeg.regression_suites.SUITES` and returns per-trial
records (flat dicts); :func:`write_report` writes a report folder (``report.html``, self-contained
with its PNG plots as data URIs; ``report.md`` with the PNGs beside it; ``records.csv``;
``records.json``); :func:`compare` tests a new run against an old one, per-trial, and says
which figures got worse beyond their noise. With ``workers > 1`` or a ``scheduler``, :func:`run`
runs the trials of every suite as ``dask.distributed`` futures, in chunks (:func:`run_chunk`),
and returns the same records as in one process.

The truth of every trial comes from the generator (:func:`georeg.problems.aerial_problem`),
never from the code under test; the paper's printed numbers are shown beside ours, not asserted.

Suites
------
``ivc``
    Section IV.C. 20 landmarks, 5 gross errors (10 to 40 px from the truth), 1 px noise, in two
    layouts (:func:`ivc_problem`: independent directions, and one shifted cluster as
    correlation on a repetitive pattern makes them). The paper's least-squares pruning
    heuristic (:func:`ls_pruning`, both readings of its "three standard deviations") and
    RANSAC/LD (:func:`georeg.pnp.resect.resect`) on the same data.
``table1``
    Section IV.D, Table 1. 30 landmarks, w = 0.8 and 0.6, nadir and oblique, gross errors
    >= 10 px, 1 px noise. The paper's columns beside success, inlier precision/recall, pose error
    and the stopping theory (E(k), SD(k)).
``ive``
    Section IV.E. 4,000 ft, 6-inch lens, 2000 x 2000 px at 2 ft per pixel (f = 2000 px), 25
    landmarks, 3 gross errors. The reported standard deviations beside the paper's; the
    calibration of the reported covariance (z-scores and coverage of the 95 % region); pose
    error against the Cramer-Rao bound.
``breakdown``
    Beyond the paper. Success and wrong-pose rate against the inlier ratio, m = 30 to 1000,
    with poselib and pycolmap on the same problems when they are installed.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ._options import merge_options
from ._threads import single_threaded_blas
from .camera import Pose
from .errors import GeoregError, InputError
from .problems import LDProblem, View, aerial_problem, gross_count
from .regression_suites import (
    FEET,
    FULL_PARAMS,
    PAPER_IVC,
    PAPER_IVE_STD,
    PAPER_TABLE1,
    QUICK_PARAMS,
    SUITES,
    Suite,
)

__all__ = [
    "ALPHA",
    "EXIT_REGRESSION",
    "Comparison",
    "RUNNERS",
    "IVC_LAYOUTS",
    "IVC_METHODS",
    "RegressOptions",
    "compare",
    "ivc_problem",
    "ls_pruning",
    "pose_coverage",
    "run",
    "run_chunk",
    "write_comparison",
    "write_report",
]

#: Family-wise significance level of :func:`compare` (Holm-Bonferroni over all its tests).
ALPHA = 0.01
#: Exit status of ``georeg regress --compare`` when a figure got worse (1 and 2 are taken by
#: internal and usage errors).
EXIT_REGRESSION = 3
#: A returned pose is a success within these distances of the truth (as in bench/).
CENTER_TOL_M = 5.0
ROT_TOL_DEG = 0.5
#: The paper's threshold on the normalized error of a deleted correspondence (Section IV.C).
PRUNE_SIGMAS = 3.0
#: Paired differences smaller than this fraction of the old value are ties (rounding).
PAIRED_RTOL = 1e-6
#: Chi-square 95 % quantile with 6 degrees of freedom (the pose has 6 parameters), as
#: ``scipy.stats.chi2.ppf(0.95, 6)`` gives it (a constant: scipy.stats is slow to import).
_CHI2_95_6 = 12.591587243743977
_AXES = ("x", "y", "z", "heading", "pitch", "roll")

Record = dict[str, Any]
Progress = Callable[[str, int, int], None]


# -- helpers -----------------------------------------------------------------------------------


def _suite_seed(name: str, seed: int) -> int:
    """Base seed of a suite: independent of the other suites, shifted by the run's seed."""
    return (zlib.crc32(f"georeg-regress/{name}".encode()) + 100_003 * int(seed)) % (2**31 - 10**6)


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _hpr_error(est: Pose, truth: Pose) -> NDArray[np.float64]:
    """(dx, dy, dz [m], dheading, dpitch, droll [deg]) of ``est`` minus ``truth``."""
    dc = np.asarray(est.center, dtype=float) - np.asarray(truth.center, dtype=float)
    he, pe, re = est.heading_pitch_roll()
    ht, pt, rt = truth.heading_pitch_roll()
    return np.array([*dc, _wrap_deg(he - ht), _wrap_deg(pe - pt), _wrap_deg(re - rt)])


def _base_record(
    suite: str, group: str, method: str, trial: int, seed: int, p: LDProblem
) -> Record:
    return {
        "suite": suite,
        "group": group,
        "method": method,
        "trial": trial,
        "seed": seed,
        "m": p.m,
        "w": round(p.n_inliers / p.m, 4),
        "view": p.view,
        "n_good": p.n_inliers,
        "n_gross": p.n_outliers,
        "returned": False,
        "success": False,
        "wrong": False,
        "exact": False,
        "n_final": math.nan,
        "gross_kept": math.nan,
        "good_dropped": math.nan,
        "precision": math.nan,
        "recall": math.nan,
        "triples": math.nan,
        "positions": math.nan,
        "center_err_m": math.nan,
        "rot_err_deg": math.nan,
        "runtime_s": math.nan,
        "error": "",
    }


def _score_pose(rec: Record, p: LDProblem, pose: Pose, inliers: NDArray[np.bool_] | None) -> None:
    dc, dr = p.pose_error(pose)
    rec.update(returned=True, center_err_m=dc, rot_err_deg=dr)
    rec["success"] = bool(dc < CENTER_TOL_M and dr < ROT_TOL_DEG)
    rec["wrong"] = not rec["success"]
    if inliers is not None:
        inl = np.asarray(inliers, dtype=bool)
        tp = int(np.sum(inl & p.inlier))
        rec.update(
            n_final=int(inl.sum()),
            gross_kept=int(np.sum(inl & ~p.inlier)),
            good_dropped=int(np.sum(~inl & p.inlier)),
            precision=tp / max(int(inl.sum()), 1),
            recall=tp / max(p.n_inliers, 1),
            exact=bool(np.array_equal(inl, p.inlier)),
        )


def _run_resect(rec: Record, p: LDProblem, seed: int, max_trials: int | None) -> Any:
    from .pnp.resect import resect

    t0 = time.perf_counter()
    try:
        res = resect(
            p.world, p.image, p.camera, sigma_px=p.sigma_px, seed=seed, max_trials=max_trials
        )
    except GeoregError as e:
        rec["runtime_s"] = time.perf_counter() - t0
        rec["error"] = f"{type(e).__name__}: {e}"[:160]
        return None
    rec["runtime_s"] = time.perf_counter() - t0
    _score_pose(rec, p, res.pose, res.inliers)
    rec.update(triples=int(res.trials), positions=int(res.positions_considered))
    return res


#: The sequential count gives up after this many triples.
SEQ_MAX_TRIALS = 10_000


@dataclass(frozen=True)
class SequentialCount:
    """Result of :func:`sequential_count` (triples are 1-based draw indices)."""

    triples: int  # until the first consensus >= t (the paper's count); 0 when never reached
    positions: int  # camera positions (real P3P solutions) considered until then
    first_good: int  # index of the first triple free of gross errors (truth), same draws
    good_drawn: int  # triples free of gross errors drawn until the stop
    good_no_pose: int  # ... of which gave no usable P3P hypothesis
    good_short: int  # ... of which gave hypotheses, but none with a consensus >= t
    first_good_spread: int  # first all-good triple of resect's spread sampler (same seed)


def sequential_count(p: LDProblem, seed: int, t: int | None = None) -> SequentialCount:
    """The paper's procedure for Table 1, one uniformly random triple at a time, with the same
    P3P model and error-ellipse gates as :func:`georeg.resect` (confidence 0.99): stop at the
    first hypothesis with a consensus of ``t`` or more.

    resect itself draws batches of 8, 16, ... triples spread over the image and stops by its
    adaptive ``k = log(1 - G) / log(1 - w^3)``, so its count is not the one the stopping theory
    describes. Here every draw is also classified with the generator's truth: the index of the
    first triple free of gross errors is geometric with mean ``E(k) = w^-3`` and ``SD(k) =
    sqrt(1 - w^3) / w^3`` (the theory's quantity); the count until a consensus >= ``t`` is larger
    by the all-good triples that do not reach ``t`` (no real or well-conditioned P3P solution,
    e.g. near their danger cylinder, or ellipses that miss a good landmark). The first all-good
    index of resect's own spread sampler (:func:`georeg.robust.samplers.make_sampler` with the
    image positions, as resect calls it) is recorded too: spreading must not change E(k).

    Parameters
    ----------
    p : LDProblem
    seed : int
    t : int, optional
        Consensus threshold; default :func:`georeg.robust.theory.consensus_threshold` at the
        problem's inlier ratio (the number of good correspondences).
    """
    from .pnp.resect import _CAP_SIGMAS, LocationModel, _LDData, gate_radius
    from .robust.samplers import make_sampler
    from .robust.theory import consensus_threshold

    m = p.m
    X = p.world - p.world.mean(axis=0)
    xy = np.asarray(p.camera.normalized(p.image), dtype=np.float64)
    var = (np.broadcast_to(np.asarray(p.sigma_px, dtype=float), (m,)) / p.camera.f) ** 2
    bear = np.concatenate([xy, np.ones((m, 1))], axis=1)
    bear /= np.linalg.norm(bear, axis=1, keepdims=True)
    data = _LDData(
        X=np.ascontiguousarray(X),
        xy=np.ascontiguousarray(xy),
        bearings=bear,
        var=np.ascontiguousarray(var),
        cap=_CAP_SIGMAS**2 * 2.0 * var,
    )
    gate = gate_radius(0.99, m)
    model = LocationModel(gate)
    if t is None:
        t = consensus_threshold(m, 3, p.n_inliers / m)
    sampler = make_sampler(m, 3, np.random.default_rng([seed, 3]))
    triples = positions = first_good = good = no_pose = short = 0
    for k in range(1, SEQ_MAX_TRIALS + 1):
        tri = np.asarray(sampler.draw(1), dtype=np.intp)
        all_good = bool(p.inlier[tri[0]].all())
        if all_good:
            good += 1
            first_good = first_good or k
        params, _ = model.fit_minimal(data, tri)
        positions += int(params.shape[0])
        best = 0
        if params.shape[0]:
            r = np.asarray(model.residuals(params, data))
            best = int((r <= gate).sum(axis=1).max())
        if best >= t:
            triples = k
            break
        if all_good:
            no_pose += int(params.shape[0] == 0)
            short += int(params.shape[0] > 0)
    spread = make_sampler(m, 3, np.random.default_rng([seed, 4]), spread=p.image)
    first_spread = 0
    for k in range(1, SEQ_MAX_TRIALS + 1):
        if p.inlier[np.asarray(spread.draw(1))[0]].all():
            first_spread = k
            break
    return SequentialCount(triples, positions, first_good, good, no_pose, short, first_spread)


def resect_rule_trials(w: float, confidence: float = 0.99) -> int:
    """Triples resect draws when its adaptive estimate of ``w`` is right after the first batch:
    ``k_G = ceil(log(1 - G) / log(1 - w^3))`` completed in its batches of 8, 16, 32, ...
    (:func:`georeg.robust.ransac`)."""
    from .robust.theory import trials_for_confidence

    budget = trials_for_confidence(w, 3, confidence)
    trials, nxt = 8, 16
    while trials < budget:
        trials += int(min(budget - trials, nxt))
        nxt = min(2 * nxt, 256)
    return trials


def _crlb(p: LDProblem) -> NDArray[np.float64]:
    """Cramer-Rao bound (6, 6) of (x, y, z [m], heading, pitch, roll [deg]) at the true pose,
    from the true inliers and their image sigmas (the information of a perfect estimator)."""
    from .pnp._geometry import projection_jacobian
    from .pnp.refine import covariance_hpr

    idx = np.flatnonzero(p.inlier)
    o = p.world[idx].mean(axis=0)
    _, _, J = projection_jacobian(
        np.asarray(p.pose.R), np.asarray(p.pose.center) - o, p.world[idx] - o
    )
    J = np.asarray(J).reshape(-1, 6)
    wgt = np.repeat((p.camera.f / p.sigma_px[idx]) ** 2, 2)
    N = J.T @ (J * wgt[:, None])
    return np.asarray(covariance_hpr(p.pose.R, np.linalg.inv(N)))


# -- the paper's least-squares pruning heuristic (Section IV.C) ---------------------------------

#: How :func:`ls_pruning` scales the normalized error: ``"fit"`` by the a-posteriori standard
#: deviation of unit weight of the new model (the classical three-sigma rule), ``"prior"`` by
#: the given image sigmas alone.
PruneScale = Literal["fit", "prior"]


@dataclass(frozen=True)
class Pruning:
    """Result of :func:`ls_pruning`.

    Attributes
    ----------
    pose : Pose
        The returned least-squares pose (fitted to the ``kept`` correspondences).
    kept : (m,) bool array
        The correspondences the returned model includes.
    deletions : int
        Correspondences deleted for good (judged gross errors).
    tested : tuple of (int, float)
        Every tentative deletion in order: (index, its normalized error under the model fitted
        without it). All but the last exceed the threshold, unless the heuristic ran out of data.
    """

    pose: Pose
    kept: NDArray[np.bool_]
    deletions: int
    tested: tuple[tuple[int, float], ...] = ()


def _left_out_error(
    fit: Any, world: NDArray[np.float64], image: NDArray[np.float64], camera: Any, sigma: float
) -> float:
    """Normalized error ``sqrt(e' C^-1 e)`` of one left-out correspondence under a fitted model:
    ``e`` its predicted minus observed position, ``C = sigma^2 I + J cov J'`` the covariance of
    that difference (its own image noise plus the model's prediction uncertainty, ``J`` the
    pixel Jacobian of its projection). ``sigma`` and ``fit.covariance_native`` carry the same
    variance factor (a-posteriori or a-priori)."""
    from .pnp._geometry import projection_jacobian

    R = np.asarray(fit.pose.R)
    C0 = np.asarray(fit.pose.center, dtype=float) - world
    xy, _, J = projection_jacobian(R, C0, np.zeros((1, 3)))
    J = np.asarray(J)[0]
    if not camera.dist.is_zero:  # d pixels / d ideal normalized, as in georeg.pnp.refine
        J = np.asarray(camera.dist._jacobian(np.asarray(xy)))[0] @ J
    Jp = J * np.array([camera.fx, camera.fy])[:, None]
    cov = sigma**2 * np.eye(2) + Jp @ np.asarray(fit.covariance_native) @ Jp.T
    e = fit.pose.project(world[None, :], camera)[0] - image
    return float(np.sqrt(e @ np.linalg.solve(cov, e)))


def ls_pruning(
    world: NDArray[np.float64],
    image: NDArray[np.float64],
    camera: Any,
    start: Pose,
    *,
    sigma_px: NDArray[np.float64] | float = 1.0,
    threshold_sigmas: float = PRUNE_SIGMAS,
    min_points: int = 6,
    scale: PruneScale = "fit",
) -> Pruning:
    """The least-squares "delete the worst residual" heuristic, as described in Section IV.C.

    1. Use all correspondences to instantiate a model (least squares from ``start``).
    2. On the basis of that model, delete the correspondence with the largest deviation from its
       predicted image location (in units of its own ``sigma_px``).
    3. Instantiate a new model without it (least squares again, from the previous model).
    4. If the new model implies a normalized error for the deleted correspondence larger than
       ``threshold_sigmas`` standard deviations, it is a gross error: leave it out and continue
       deleting. Otherwise it is good: return the model that included it.

    Deletion also stops when ``min_points`` correspondences remain ("no longer sufficient data",
    Section I). The normalized error is the Mahalanobis length of the deleted datum's
    predicted-minus-observed position under the covariance of that difference: its image noise
    plus the new model's prediction uncertainty (the error ellipse of Bolles [1978] that
    RANSAC/LD's step 4 uses too). The paper does not say which standard deviation it used:
    ``scale="fit"`` (default) scales both by the new model's a-posteriori standard deviation of
    unit weight, estimated from its residuals, as a photogrammetric adjustment reports it (Wolf
    [1974]), the classical three-sigma rule; ``scale="prior"`` trusts ``sigma_px``.

    Parameters
    ----------
    world : (m, 3) array
        Landmark map coordinates, metres.
    image : (m, 2) array
        Observed image positions, pixels.
    camera : Camera
        Interior orientation.
    start : Pose
        Approximate pose the least squares start from (photogrammetric least squares needs
        one; the paper does not say which it used).
    sigma_px : float or (m,) array
        Image standard deviation of each correspondence, pixels.
    threshold_sigmas : float
        The paper's "three standard deviations".
    min_points : int
        Stop deleting when this few correspondences remain.
    scale : {"fit", "prior"}
        Standard deviation the normalized error is in units of (see above).

    Returns
    -------
    Pruning

    Raises
    ------
    InputError
        Unknown ``scale``.
    DegenerateInputError
        A least-squares fit failed (points behind the start pose, a singular normal matrix).
    """
    from .pnp.refine import refine

    if scale not in ("fit", "prior"):
        raise InputError(f"ls_pruning: scale must be 'fit' or 'prior', got {scale!r}")
    variance: Literal["a-posteriori", "a-priori"] = "a-posteriori" if scale == "fit" else "a-priori"
    m = len(world)
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=float), (m,))
    keep = np.ones(m, dtype=bool)
    pose = refine(start, world, image, camera, sigma_px=sig, variance=variance).pose
    deletions = 0
    tested: list[tuple[int, float]] = []
    while int(keep.sum()) > min_points:
        idx = np.flatnonzero(keep)
        e = np.linalg.norm(pose.project(world[idx], camera) - image[idx], axis=1) / sig[idx]
        j = int(idx[int(np.argmax(e))])
        trial = keep.copy()
        trial[j] = False
        fit = refine(
            pose, world[trial], image[trial], camera, sigma_px=sig[trial], variance=variance
        )
        s0 = float(fit.std["sigma0"]) if scale == "fit" else 1.0
        ej = _left_out_error(fit, world[j], image[j], camera, s0 * float(sig[j]))
        tested.append((j, ej))
        if ej <= threshold_sigmas:
            break  # the deleted datum is consistent with the new model: keep the old model
        keep, pose = trial, fit.pose
        deletions += 1
    return Pruning(pose=pose, kept=keep, deletions=deletions, tested=tuple(tested))


# -- suite runners -----------------------------------------------------------------------------


def _problem_with_gross(m: int, n_gross: int, seed: int, **kw: Any) -> LDProblem:
    # The w that makes aerial_problem place exactly n_gross gross errors.
    w = 1.0 - n_gross / m
    if gross_count(m, w) != n_gross:  # pragma: no cover - rounding guard
        raise InputError(f"cannot place {n_gross} gross errors among {m}")
    return aerial_problem(m, w, seed=seed, **kw)


#: Layouts of the gross errors of the IV.C suite (``layouts``), see :func:`ivc_problem`.
IVC_LAYOUTS = ("independent", "shifted")
#: Methods of the IV.C suite, in record order: the heuristic with both readings of its
#: standard deviation (:func:`ls_pruning`), and RANSAC/LD.
IVC_METHODS: dict[str, PruneScale | None] = {
    "ls_pruning": "fit",
    "ls_pruning_prior": "prior",
    "resect": None,
}


def ivc_problem(
    m: int, n_gross: int, seed: int, layout: str, min_gross_px: float, noise_px: float = 1.0
) -> LDProblem:
    """A Section IV.C problem: ``m`` landmarks of which ``n_gross`` are gross errors, each
    displaced ``min_gross_px`` to ``4 min_gross_px`` from its true image position, Gaussian
    noise of ``noise_px`` on the others (:func:`georeg.problems.aerial_problem`, nadir).

    ``layout="independent"``: each gross error in its own random direction (a mismatch at an
    unrelated spot). ``layout="shifted"``: the ``n_gross`` landmarks nearest (in the image) a
    random landmark, all displaced by one common vector -- cross-correlation locking onto the
    neighbouring period of a repetitive pattern (rows of buildings, a street grid, crop rows)
    makes the same mistake, by the pattern's period, at every landmark of that area.

    Parameters
    ----------
    m, n_gross : int
    seed : int
        Problem seed (the same landmarks, camera and noise for both layouts).
    layout : {"independent", "shifted"}
    min_gross_px, noise_px : float
        Pixels.

    Returns
    -------
    LDProblem
    """
    if layout == "independent":
        return _problem_with_gross(
            m, n_gross, seed, noise_px=noise_px, min_gross_px=min_gross_px, outliers="near"
        )
    if layout != "shifted":
        raise InputError(f"layout must be one of {IVC_LAYOUTS}, got {layout!r}")
    if not 0 < n_gross < m:
        raise InputError(f"cannot place {n_gross} gross errors among {m}")
    p = aerial_problem(m, 1.0, seed=seed, noise_px=noise_px)
    rng = np.random.default_rng([seed, 2])
    centre = int(rng.integers(m))
    gross = np.argsort(np.linalg.norm(p.image - p.image[centre], axis=1), kind="stable")[:n_gross]
    ang = rng.uniform(0.0, 2.0 * np.pi)
    shift = rng.uniform(min_gross_px, 4.0 * min_gross_px) * np.array([np.cos(ang), np.sin(ang)])
    size = np.asarray(p.camera.size, dtype=float)
    if np.any((p.true_image[gross] + shift < 0.0) | (p.true_image[gross] + shift > size)):
        shift = -shift  # keep the mistakes inside the image
    # Each mistake keeps its own measurement noise, but stays >= min_gross_px from the truth.
    d = p.image[gross] - p.true_image[gross] + shift
    r = np.linalg.norm(d, axis=1, keepdims=True)
    moved = p.true_image[gross] + d * np.maximum(1.0, min_gross_px / np.maximum(r, 1e-12))
    image = p.image.copy()
    image[gross] = moved
    inlier = np.ones(m, dtype=bool)
    inlier[gross] = False
    return replace(p, image=image, inlier=inlier, w=1.0 - n_gross / m)


# The runners' settings. Their defaults are the suites' parameters
# (:data:`georeg.regression_suites.SUITES`), which :func:`run` passes as keywords.


@dataclass(frozen=True)
class IvcOptions:
    """Settings of :func:`run_ivc` (Section IV.C).

    Attributes
    ----------
    m, n_gross : int
        Landmarks, and gross errors among them.
    noise_px : float
        Image noise of the good correspondences, pixels (standard deviation).
    min_gross_px : float
        Least displacement of a gross error from its true image position, pixels.
    layouts : tuple of str
        Gross-error layouts (:data:`IVC_LAYOUTS`, :func:`ivc_problem`).
    approx_sigma_m, approx_sigma_deg : float
        Error of the pruning heuristic's approximate pose: centre (m) and angles (degrees),
        standard deviations per axis.
    max_trials : int, optional
        Cap on resect's triples (None: its own stopping rule).
    """

    m: int = 20
    n_gross: int = 5
    noise_px: float = 1.0
    min_gross_px: float = 10.0
    layouts: tuple[str, ...] = ("independent", "shifted")
    approx_sigma_m: float = 30.0
    approx_sigma_deg: float = 1.0
    max_trials: int | None = None


def _ivc_approx(p: LDProblem, s: int, opt: IvcOptions) -> Pose:
    """The heuristic's approximate pose: the truth perturbed by trial ``s``'s own draws."""
    rng = np.random.default_rng([s, 1])
    h, pi, ro = p.pose.heading_pitch_roll()
    return Pose.from_heading_pitch_roll(
        np.asarray(p.pose.center) + rng.normal(0.0, opt.approx_sigma_m, 3),
        *(np.array([h, pi, ro]) + rng.normal(0.0, opt.approx_sigma_deg, 3)),
    )


def _ivc_pruning(rec: Record, p: LDProblem, approx: Pose, scale: PruneScale) -> None:
    """Run the pruning heuristic on ``p`` and score it into ``rec`` (a refusal is recorded)."""
    t0 = time.perf_counter()
    try:
        pr = ls_pruning(p.world, p.image, p.camera, approx, sigma_px=p.sigma_px, scale=scale)
        rec["runtime_s"] = time.perf_counter() - t0
        _score_pose(rec, p, pr.pose, pr.kept)
        rec["deletions"] = pr.deletions
    except GeoregError as e:
        rec["error"] = f"{type(e).__name__}: {e}"[:160]


def run_ivc(
    trials: int,
    seed: int,
    options: IvcOptions | None = None,
    *,
    progress: Progress | None = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """Section IV.C: the pruning heuristic (both readings of its threshold) and RANSAC/LD on
    the same problems, ``trials`` per gross-error layout (:func:`ivc_problem`). Trial ``i``
    of every layout is the same landmarks, camera and noise (seed ``seed + i``). Settings:
    :class:`IvcOptions` (or its fields as keywords)."""
    opt = merge_options(IvcOptions, options, shortcuts, "run_ivc")
    out: list[Record] = []
    total, done = trials * len(opt.layouts), 0
    for layout in opt.layouts:
        for i in range(start, start + trials):
            s = seed + i
            p = ivc_problem(opt.m, opt.n_gross, s, layout, opt.min_gross_px, opt.noise_px)
            approx = _ivc_approx(p, s, opt)
            for method, scale in IVC_METHODS.items():
                rec = _base_record("ivc", layout, method, i, s, p)
                if scale is None:
                    _run_resect(rec, p, s, opt.max_trials)
                else:
                    _ivc_pruning(rec, p, approx, scale)
                out.append(rec)
            done += 1
            if progress:
                progress("ivc", done, total)
    return out


@dataclass(frozen=True)
class Table1Options:
    """Settings of :func:`run_table1` (Section IV.D, Table 1).

    Attributes
    ----------
    m : int
        Landmarks.
    ws : tuple of float
        Inlier ratios w (fraction of good correspondences).
    views : tuple of {"nadir", "oblique"}
        Camera attitudes (:func:`georeg.problems.aerial_problem`).
    noise_px, min_gross_px : float
        Image noise of the good correspondences and least gross error, pixels.
    max_trials : int, optional
        Cap on resect's triples (None: its own stopping rule).
    """

    m: int = 30
    ws: tuple[float, ...] = (0.8, 0.6)
    views: tuple[View, ...] = ("nadir", "oblique")
    noise_px: float = 1.0
    min_gross_px: float = 10.0
    max_trials: int | None = None


def run_table1(
    trials: int,
    seed: int,
    options: Table1Options | None = None,
    *,
    progress: Progress | None = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """Table 1: ``trials`` problems per (w, view). Settings: :class:`Table1Options` (or its
    fields as keywords)."""
    opt = merge_options(Table1Options, options, shortcuts, "run_table1")
    out: list[Record] = []
    total = trials * len(opt.ws) * len(opt.views)
    done = 0
    for k, (w, view) in enumerate((w, v) for w in opt.ws for v in opt.views):
        for i in range(start, start + trials):
            s = seed + 10_000 * k + i
            p = aerial_problem(
                opt.m,
                w,
                view=view,
                seed=s,
                noise_px=opt.noise_px,
                min_gross_px=opt.min_gross_px,
            )
            rec = _base_record("table1", f"w={w:g} {view}", "resect", i, s, p)
            rec["w"] = float(w)
            _run_resect(rec, p, s, opt.max_trials)
            sc = sequential_count(p, s)
            rec.update(
                triples_seq=sc.triples or math.nan,
                positions_seq=sc.positions,
                first_good_seq=sc.first_good or math.nan,
                first_good_spread=sc.first_good_spread or math.nan,
                good_drawn_seq=sc.good_drawn,
                good_no_pose_seq=sc.good_no_pose,
                good_short_seq=sc.good_short,
            )
            out.append(rec)
            done += 1
            if progress:
                progress("table1", done, total)
    return out


@dataclass(frozen=True)
class IveOptions:
    """Settings of :func:`run_ive` (Section IV.E).

    Attributes
    ----------
    m, n_gross : int
        Landmarks, and gross errors among them.
    altitude_ft : float
        Flying height, feet.
    lens_in : float
        Focal length of the lens, inches (recorded; the geometry follows from ``gsd_ft``).
    size_px : int
        Side of the square image, pixels.
    gsd_ft : float
        Ground sample distance, feet per pixel (the focal length in pixels is
        ``altitude_ft / gsd_ft``).
    noise_px, min_gross_px : float
        Image noise of the good correspondences and least gross error, pixels.
    max_trials : int, optional
        Cap on resect's triples (None: its own stopping rule).
    """

    m: int = 25
    n_gross: int = 3
    altitude_ft: float = 4000.0
    lens_in: float = 6.0
    size_px: int = 2000
    gsd_ft: float = 2.0
    noise_px: float = 1.0
    min_gross_px: float = 10.0
    max_trials: int | None = None


def pose_coverage(d: NDArray[np.float64], cov: NDArray[np.float64]) -> dict[str, float | bool]:
    """The chi-square of a 6-dof pose error ``d`` (x, y, z, heading, pitch, roll) under its
    reported covariance ``cov``: ``chi2_pose`` = d' cov^-1 d (inf when ``cov`` is singular),
    its cdf under chi-square(6) (``pose_cdf``, uniform when the covariance is right) and
    whether the 95 % region holds the truth (``covered95``). Shared by the solver-level and the
    image-level suites."""
    from scipy.stats import chi2

    try:
        q = float(d @ np.linalg.solve(cov, d))
    except np.linalg.LinAlgError:
        q = math.inf
    return {"chi2_pose": q, "pose_cdf": float(chi2.cdf(q, 6)), "covered95": bool(q <= _CHI2_95_6)}


def _score_covariance(rec: Record, res: Any, p: LDProblem) -> None:
    """Per-axis std, error and z of resect's pose in ``rec``, and the 6-dof chi-square of its
    error under the reported covariance (:func:`pose_coverage`)."""
    d = _hpr_error(res.pose, p.pose)
    for k, ax in enumerate(_AXES):
        rec[f"std_{ax}"] = float(res.std[ax])
        rec[f"err_{ax}"] = float(d[k])
        rec[f"z_{ax}"] = float(d[k] / res.std[ax])
    rec.update(pose_coverage(d, np.asarray(res.covariance)))


def run_ive(
    trials: int,
    seed: int,
    options: IveOptions | None = None,
    *,
    progress: Progress | None = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """Section IV.E: std, z-scores, 95 % coverage and the Cramer-Rao ratio per trial.
    Settings: :class:`IveOptions` (or its fields as keywords)."""
    opt = merge_options(IveOptions, options, shortcuts, "run_ive")
    focal_px = opt.altitude_ft / opt.gsd_ft  # GSD = H / f_px
    out: list[Record] = []
    for i in range(start, start + trials):
        s = seed + i
        p = _problem_with_gross(
            opt.m,
            opt.n_gross,
            s,
            size=(opt.size_px, opt.size_px),
            focal_px=focal_px,
            altitude_m=opt.altitude_ft * FEET,
            noise_px=opt.noise_px,
            min_gross_px=opt.min_gross_px,
        )
        rec = _base_record("ive", "all", "resect", i, s, p)
        rec["lens_in"] = opt.lens_in
        res = _run_resect(rec, p, s, opt.max_trials)
        crlb = _crlb(p)
        rec["crlb_center_m"] = float(np.sqrt(np.trace(crlb[:3, :3])))
        if res is not None:
            _score_covariance(rec, res, p)
        out.append(rec)
        if progress:
            progress("ive", i + 1, trials)
    return out


def _peer_methods() -> dict[str, Callable[[LDProblem, int], Pose | None]]:
    """poselib and pycolmap wrappers (only those installed), with the settings of
    ``bench/bench_resect.py``: 4 px threshold, 99 % confidence, 10000 iterations."""
    methods: dict[str, Callable[[LDProblem, int], Pose | None]] = {}
    try:
        import poselib

        def run_poselib(p: LDProblem, seed: int) -> Pose | None:
            cam = p.camera
            assert cam.size is not None
            cam_dict = {
                "model": "PINHOLE",
                "width": cam.size[0],
                "height": cam.size[1],
                "params": [cam.fx, cam.fy, cam.pp[0], cam.pp[1]],
            }
            opts = {
                "max_reproj_error": 4.0,
                "success_prob": 0.99,
                "max_iterations": 10000,
                "seed": seed,
            }
            pose, info = poselib.estimate_absolute_pose(p.image, p.world, cam_dict, opts, {})
            if info.get("num_inliers", 0) < 3:
                return None
            return Pose.from_Rt(pose.R, pose.t)

        methods["poselib"] = run_poselib
    except ImportError:
        pass
    try:
        import pycolmap

        def run_pycolmap(p: LDProblem, seed: int) -> Pose | None:
            cam = p.camera
            assert cam.size is not None
            pc = pycolmap.Camera(
                model="PINHOLE",
                width=cam.size[0],
                height=cam.size[1],
                params=[cam.fx, cam.fy, cam.pp[0], cam.pp[1]],
            )
            opts = pycolmap.AbsolutePoseEstimationOptions()
            opts.ransac.max_error = 4.0
            opts.ransac.random_seed = seed
            res = pycolmap.estimate_and_refine_absolute_pose(p.image, p.world, pc, opts)
            if res is None:
                return None
            T = np.asarray(res["cam_from_world"].matrix())
            return Pose.from_Rt(T[:, :3], T[:, 3])

        methods["pycolmap"] = run_pycolmap
    except ImportError:
        pass
    return methods


@dataclass(frozen=True)
class BreakdownOptions:
    """Settings of :func:`run_breakdown`.

    Attributes
    ----------
    ms : tuple of int
        Landmark counts.
    ws : tuple of float
        Inlier ratios w.
    noise_px, min_gross_px : float
        Image noise of the good correspondences and least gross error, pixels.
    peers : bool
        Also run poselib and pycolmap (those installed) on the same problems.
    max_trials : int, optional
        Cap on resect's triples (None: its own stopping rule).
    """

    ms: tuple[int, ...] = (30, 100, 300, 1000)
    ws: tuple[float, ...] = (0.9, 0.7, 0.5, 0.3, 0.2, 0.1, 0.05)
    noise_px: float = 1.0
    min_gross_px: float = 10.0
    peers: bool = True
    max_trials: int | None = None


def _run_peer(
    rec: Record, p: LDProblem, fn: Callable[[LDProblem, int], Pose | None], s: int
) -> None:
    """Run one peer method on ``p`` and score it into ``rec`` (a crash is recorded)."""
    t0 = time.perf_counter()
    try:
        pose = fn(p, s)
    except Exception as e:  # a peer's crash is its refusal, and is recorded
        pose = None
        rec["error"] = f"{type(e).__name__}: {e}"[:160]
    rec["runtime_s"] = time.perf_counter() - t0
    if pose is not None:
        _score_pose(rec, p, pose, None)


def run_breakdown(
    trials: int,
    seed: int,
    options: BreakdownOptions | None = None,
    *,
    progress: Progress | None = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """Success and wrong-pose rate per (m, w), for resect and the installed peers. Settings:
    :class:`BreakdownOptions` (or its fields as keywords)."""
    opt = merge_options(BreakdownOptions, options, shortcuts, "run_breakdown")
    others = _peer_methods() if opt.peers else {}
    out: list[Record] = []
    total = trials * len(opt.ms) * len(opt.ws)
    done = 0
    for a, m in enumerate(opt.ms):
        for b, w in enumerate(opt.ws):
            for i in range(start, start + trials):
                s = seed + 1_000_000 * a + 10_000 * b + i
                p = aerial_problem(
                    int(m), w, seed=s, noise_px=opt.noise_px, min_gross_px=opt.min_gross_px
                )
                group = f"m={m} w={w:g}"
                rec = _base_record("breakdown", group, "resect", i, s, p)
                rec["w"] = float(w)
                _run_resect(rec, p, s, opt.max_trials)
                out.append(rec)
                for name, fn in others.items():
                    rec = _base_record("breakdown", group, name, i, s, p)
                    rec["w"] = float(w)
                    _run_peer(rec, p, fn, s)
                    out.append(rec)
                done += 1
                if progress:
                    progress("breakdown", done, total)
    return out


def run_image(trials: int, seed: int, **kw: Any) -> list[Record]:
    """The image-level suites (:mod:`georeg.regress_image`)."""
    from .regress_image import run_image as run

    return run(trials, seed, **kw)


def run_danger(trials: int, seed: int, **kw: Any) -> list[Record]:
    """The danger-cylinder suite (:mod:`georeg.regress_danger`)."""
    from .regress_danger import run_danger as run

    return run(trials, seed, **kw)


#: The suite runners. Each is called as ``runner(trials, seed, *, progress, start, **params)``
#: and runs trials ``start`` to ``start + trials - 1`` of every setting, trial ``i``'s problems
#: and draws seeded by ``seed + i`` (plus a fixed offset per setting) alone, so that any split
#: of the trials into chunks gives the same records (:func:`run_chunk`).
RUNNERS: dict[str, Callable[..., list[Record]]] = {
    "ivc": run_ivc,
    "table1": run_table1,
    "ive": run_ive,
    "breakdown": run_breakdown,
    "danger": run_danger,
    "image": run_image,
}


def _coerce(value: str, like: Any, key: str = "value") -> Any:
    """Parse ``--set`` text ``value`` as the type of the default ``like``.

    Raises
    ------
    InputError
        ``"--set KEY: not a number: 'abc'"``, ``"--set KEY must be a whole number, got
        '2.5'"`` or ``"--set KEY: not true or false: ..."``, for the whole value or one item
        of a comma-separated list.
    """
    text = value.strip()
    if text.lower() in ("none", "null"):
        return None
    if isinstance(like, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise InputError(f"--set {key}: not true or false: {value!r}")
    if isinstance(like, tuple):
        item = like[0] if like else 0.0
        return tuple(_coerce(v, item, key) for v in text.split(","))
    if isinstance(like, int):
        try:
            return int(text)
        except ValueError:
            pass
        try:
            float(text)
        except ValueError:
            raise InputError(f"--set {key}: not a number: {value!r}") from None
        raise InputError(f"--set {key} must be a whole number, got {value!r}")
    if isinstance(like, float) or like is None:
        try:
            return int(text) if like is None else float(text)
        except ValueError:
            pass
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"--set {key}: not a number: {value!r}") from None
        if not math.isfinite(v):
            raise InputError(f"--set {key}: not a finite number: {value!r}")
        return v
    return text


def _check_params(suite: str, params: dict[str, Any], overrides: dict[str, str]) -> None:
    """Refuse parameters that make no problem, naming the ``--set`` that caused it: a gross
    error count larger than the landmark count, negative counts or noise."""

    def given(*keys: str) -> str:
        set_ = [f"{k}={overrides[k]}" for k in keys if k in overrides]
        return f" (--set {', '.join(set_)})" if set_ else ""

    m, n_gross = params.get("m"), params.get("n_gross")
    if isinstance(m, int) and m < 1:
        raise InputError(f"{suite}: m must be >= 1 landmark, got {m}{given('m')}")
    if isinstance(n_gross, int) and n_gross < 0:
        raise InputError(f"{suite}: n_gross must be >= 0, got {n_gross}{given('n_gross')}")
    if isinstance(m, int) and isinstance(n_gross, int) and m < n_gross:
        raise InputError(
            f"{suite}: m = {m} landmarks is fewer than the n_gross = {n_gross} gross errors "
            f"among them{given('m', 'n_gross')}; give m >= n_gross (the suite's m is "
            f"{SUITES[suite].params.get('m')})"
        )
    for k in ("noise_px", "min_gross_px"):
        v = params.get(k)
        if isinstance(v, float) and v < 0:
            raise InputError(f"{suite}: {k} must be >= 0, got {v:g}{given(k)}")
    for k in ("ws",):
        for v in params.get(k) or ():
            if isinstance(v, float) and not 0.0 <= v <= 1.0:
                raise InputError(f"{suite}: each of {k} must be in [0, 1], got {v:g}{given(k)}")


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    """Trial ranges ``(start, count)`` of ``n`` trials in chunks of at most ``size``."""
    return [(a, min(size, n - a)) for a in range(0, n, max(size, 1))]


@single_threaded_blas
def run_chunk(
    runner: str,
    start: int,
    count: int,
    seed: int,
    params: dict[str, Any],
    progress: Progress | None = None,
) -> list[Record]:
    """Trials ``start`` to ``start + count - 1`` of a suite: what a Dask worker runs (and a
    run in one process, as one chunk). BLAS is limited to one thread, as for a photo's solve
    (:mod:`georeg._threads`): the matrices are small, parallelism is one chunk per worker, and
    a local run and a distributed one compute with the same threads.

    Parameters
    ----------
    runner : str
        Name in :data:`RUNNERS`.
    start, count : int
        First trial index and number of trials.
    seed : int
        The suite's base seed (trial ``i``'s problems and draws derive from it and ``i``).
    params : dict
        The runner's keyword parameters.
    progress : callable, optional
        Passed to the runner.

    Returns
    -------
    list of dict
        The runner's records of those trials.
    """
    return RUNNERS[runner](count, seed, start=start, progress=progress, **params)


def _canonical(records: list[Record]) -> list[Record]:
    """The records of one suite in a fixed order, whatever the chunks they came from: by
    setting (group, in order of first appearance), then trial, then the order the runner wrote
    them in. A run in one chunk and a run in many give the same list."""
    rank: dict[Any, int] = {}
    for r in records:
        rank.setdefault(r["group"], len(rank))
    order = sorted(
        range(len(records)), key=lambda k: (rank[records[k]["group"]], records[k]["trial"], k)
    )
    return [records[k] for k in order]


@dataclass(frozen=True)
class _Job:
    suite: str
    runner: str
    start: int
    count: int
    seed: int
    params: dict[str, Any]


def _run_dask(
    jobs: list[_Job],
    totals: dict[str, int],
    workers: int,
    scheduler: str | None,
    processes: bool,
    progress: Progress | None,
) -> tuple[dict[str, list[list[Record]]], dict[str, float], list[str]]:
    """Run the chunks as Dask futures (as :func:`georeg.flight._executor` does: a local
    cluster of ``workers`` single-threaded workers, or the scheduler at ``scheduler``). A chunk
    whose worker was lost (or that raised) is run again here -- its trials are seeded, so the
    result is the same -- and named in the returned list.

    Returns
    -------
    (records per suite as a list per chunk in trial order, seconds until each suite's last
    chunk, lost chunks)
    """
    import asyncio

    from ._dask import dask_client

    out: dict[str, list[tuple[int, list[Record]]]] = {j.suite: [] for j in jobs}
    done = dict.fromkeys(totals, 0)
    seconds: dict[str, float] = {}
    lost: list[str] = []
    t0 = time.perf_counter()
    with dask_client(workers, scheduler, processes) as client:
        from dask.distributed import as_completed

        futures = {
            client.submit(
                run_chunk,
                j.runner,
                j.start,
                j.count,
                j.seed,
                j.params,
                key=f"georeg-regress-{j.suite}-{j.start}-{j.count}-{j.seed}",
                pure=False,
            ): j
            for j in jobs
        }
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                recs = fut.result()
            except (Exception, asyncio.CancelledError) as e:  # KilledWorker, lost, ...
                lost.append(f"{job.suite}[{job.start}:{job.start + job.count}]: {e!r}"[:200])
                recs = run_chunk(job.runner, job.start, job.count, job.seed, job.params)
            fut.release()
            out[job.suite].append((job.start, recs))
            done[job.suite] += job.count
            if done[job.suite] == totals[job.suite]:
                seconds[job.suite] = time.perf_counter() - t0
            if progress:
                progress(job.suite, done[job.suite], totals[job.suite])
    return {k: [r for _, r in sorted(v, key=lambda x: x[0])] for k, v in out.items()}, seconds, lost


@dataclass(frozen=True)
class RegressOptions:
    """What :func:`run` runs, and where.

    Attributes
    ----------
    trials : int, optional
        Trials per setting, overriding the suite's count for ``mode``.
    seed : int
        Run seed; every problem and every RANSAC draw is a function of it.
    mode : {"default", "quick", "full"}
        Trial counts (and, for ``quick``, a smaller breakdown grid).
    overrides : dict of str to str, optional
        ``KEY=VALUE`` parameter overrides applied to every suite that has the key (e.g.
        ``noise_px`` or ``max_trials``); recorded in the report as a deliberate change.
    workers : int
        Workers of a local ``dask.distributed`` cluster; 1 runs in this process (no Dask
        needed).
    scheduler : str, optional
        Address of an existing ``dask.distributed`` scheduler (then ``workers`` is ignored;
        its workers need georeg installed).
    processes : bool
        Local cluster workers as processes (default) or threads.
    chunk : int, optional
        Trials per Dask future (default: about four futures per worker and suite).
    """

    trials: int | None = None
    seed: int = 0
    mode: str = "default"
    overrides: dict[str, str] | None = None
    workers: int = 1
    scheduler: str | None = None
    processes: bool = True
    chunk: int | None = None


#: A run's plan: per suite, (trials, the runner's keyword parameters).
_Plan = dict[str, tuple[int, dict[str, Any]]]


def _check_run(names: list[str], opt: RegressOptions, overrides: dict[str, str]) -> None:
    """Refuse unknown suites, modes and ``--set`` keys, and impossible worker counts."""
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        raise InputError(f"unknown suite(s) {unknown}; known: {sorted(SUITES)}")
    if opt.mode not in ("default", "quick", "full"):
        raise InputError(f"mode must be default, quick or full, got {opt.mode!r}")
    if opt.workers < 1:
        raise InputError(f"workers must be >= 1, got {opt.workers}")
    if opt.chunk is not None and opt.chunk < 1:
        raise InputError(f"chunk must be >= 1, got {opt.chunk}")
    known_keys = {k for s in SUITES.values() for k in s.params}
    bad = sorted(set(overrides) - known_keys)
    if bad:
        raise InputError(f"--set: unknown parameter(s) {bad}; known: {sorted(known_keys)}")


def _plan(names: list[str], opt: RegressOptions, overrides: dict[str, str]) -> _Plan:
    """Each suite's trial count and parameters: its own, the mode's, then the overrides."""
    plan: _Plan = {}
    for name in names:
        suite: Suite = SUITES[name]
        params = dict(suite.params)
        if opt.mode == "quick":
            params.update(QUICK_PARAMS.get(name, {}))
        elif opt.mode == "full":
            params.update(FULL_PARAMS.get(name, {}))
        for k, v in overrides.items():
            if k in params:
                params[k] = _coerce(v, params[k], k)
        _check_params(name, params, overrides)
        n = (
            opt.trials
            if opt.trials is not None
            else {"default": suite.trials, "quick": suite.quick, "full": suite.full}[opt.mode]
        )
        if n < 1:
            raise InputError(f"trials must be >= 1, got {n}")
        plan[name] = (n, params)
    return plan


def _dask_jobs(plan: _Plan, opt: RegressOptions) -> list[_Job]:
    """The plan cut into chunks, the suites cut into the fewest chunks first."""
    jobs: list[_Job] = []
    for name, (n, params) in plan.items():
        size = opt.chunk or max(1, math.ceil(n / (4 * opt.workers)))
        base = _suite_seed(name, opt.seed)
        jobs += [_Job(name, SUITES[name].runner, a, c, base, params) for a, c in _chunks(n, size)]
    # The suites cut into the fewest chunks first: their chunks are the long poles (e.g. the
    # image suite, one trial per setting). The order changes no record.
    per_suite = {name: sum(j.suite == name for j in jobs) for name in plan}
    jobs.sort(key=lambda j: per_suite[j.suite])
    return jobs


def _run_local(
    plan: _Plan, seed: int, progress: Progress | None
) -> tuple[dict[str, list[Record]], dict[str, float]]:
    """Every suite in this process, as one chunk: (records per suite, seconds per suite)."""
    by_suite: dict[str, list[Record]] = {}
    seconds: dict[str, float] = {}
    for name, (n, params) in plan.items():
        t0 = time.perf_counter()
        base = _suite_seed(name, seed)
        recs = run_chunk(SUITES[name].runner, 0, n, base, params, progress)
        by_suite[name] = _canonical(recs)
        seconds[name] = time.perf_counter() - t0
    return by_suite, seconds


def _meta_suites(plan: _Plan, seconds: dict[str, float]) -> dict[str, Any]:
    """The report's record of each suite: title, trials, parameters (JSON) and seconds."""
    return {
        name: {
            "title": SUITES[name].title,
            "trials": n,
            "params": {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()},
            "seconds": round(seconds.get(name, math.nan), 3),
        }
        for name, (n, params) in plan.items()
    }


def run(
    suites: Iterable[str] | None = None,
    options: RegressOptions | None = None,
    *,
    progress: Progress | None = None,
    **shortcuts: Any,
) -> dict[str, Any]:
    """Run suites and return ``{"meta": ..., "records": [...]}``.

    Parameters
    ----------
    suites : iterable of str, optional
        Names in :data:`SUITES` (default: all).
    options : RegressOptions, optional
        Trials, seed, mode, overrides and the Dask settings (``workers``, ``scheduler``,
        ``processes``, ``chunk``); default ``RegressOptions()``.
    progress : callable, optional
        Called as ``progress(suite, done, total)``.
    **shortcuts
        Fields of :class:`RegressOptions` as keywords (e.g. ``trials=3, mode="quick"``),
        applied over ``options``.

    Returns
    -------
    dict
        The records do not depend on ``workers``, ``scheduler`` or ``chunk``: trial ``i`` of a
        suite is seeded by the suite's seed and ``i`` alone, and the records are put in one
        order (:func:`_canonical`). Only their wall times (``runtime_s``, ``render_s``) differ
        between runs.
    """
    opt = merge_options(RegressOptions, options, shortcuts, "run")
    names = list(SUITES) if suites is None else list(suites)
    overrides = dict(opt.overrides or {})
    _check_run(names, opt, overrides)
    plan = _plan(names, opt, overrides)
    distributed = opt.scheduler is not None or opt.workers > 1
    t_all = time.perf_counter()
    jobs: list[_Job] = []
    lost: list[str] = []
    if distributed:
        jobs = _dask_jobs(plan, opt)
        totals = {k: v[0] for k, v in plan.items()}
        parts, seconds, lost = _run_dask(
            jobs, totals, opt.workers, opt.scheduler, opt.processes, progress
        )
        by_suite = {name: _canonical([r for part in parts[name] for r in part]) for name in plan}
    else:
        by_suite, seconds = _run_local(plan, opt.seed, progress)
    records: list[Record] = [r for name in plan for r in by_suite[name]]
    import georeg

    meta = {
        "georeg_version": getattr(georeg, "__version__", "unknown"),
        "seed": opt.seed,
        "mode": opt.mode,
        "overrides": overrides,
        "suites": _meta_suites(plan, seconds),
        "seconds": round(time.perf_counter() - t_all, 3),
        "alpha": ALPHA,
        "dask": (
            {
                "workers": opt.workers,
                "scheduler": opt.scheduler,
                "chunks": len(jobs),
                "rerun_here": lost,
            }
            if distributed
            else None
        ),
    }
    return {"meta": meta, "records": records}


# -- summaries ---------------------------------------------------------------------------------


def _finite(x: Iterable[Any]) -> NDArray[np.float64]:
    a = np.asarray([float(v) for v in x if v is not None], dtype=float)
    return a[np.isfinite(a)]


def _median(x: Iterable[Any]) -> float:
    a = _finite(x)
    return float(np.median(a)) if a.size else math.nan


def _mean(x: Iterable[Any]) -> float:
    a = _finite(x)
    return float(np.mean(a)) if a.size else math.nan


def _select(records: list[Record], **kw: Any) -> list[Record]:
    return [r for r in records if all(r.get(k) == v for k, v in kw.items())]


def _groups(records: list[Record], suite: str) -> list[tuple[str, str]]:
    seen: dict[tuple[str, str], None] = {}
    for r in records:
        if r["suite"] == suite:
            seen[(r["group"], r["method"])] = None
    return list(seen)


def _fmt(v: Any, nd: int = 3) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.{nd}g}" if abs(v) >= 1e4 or (v != 0 and abs(v) < 1e-3) else f"{v:.{nd}f}"
    return str(v)


@dataclass
class Table:
    """A report table: a caption, a header and rows of cells (already formatted)."""

    caption: str
    header: list[str]
    rows: list[list[str]]


@dataclass
class Section:
    """A report section: a title, paragraphs, tables and plots (name -> PNG bytes)."""

    title: str
    text: list[str]
    tables: list[Table]
    plots: list[tuple[str, str, bytes]]  # (file name, caption, png)


def _rate(rs: list[Record], key: str) -> str:
    k = sum(1 for r in rs if r.get(key))
    return f"{k}/{len(rs)}"


#: A column of :func:`_column_table`: its header and the function that formats its cell from
#: the records of one row.
Column = tuple[str, Callable[[list[Record]], str]]


def _column_table(caption: str, columns: Sequence[Column], groups: Iterable[list[Record]]) -> Table:
    """A table of one row per group of records, each column given as its header beside the
    function of its cell, so that a header and its cells cannot drift apart."""
    return Table(
        caption, [head for head, _ in columns], [[cell(g) for _, cell in columns] for g in groups]
    )


def _plt() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise InputError(
            "georeg regress draws its plots with matplotlib: pip install 'georeg[plot]'"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    # A fixed metadata set keeps the PNGs of two identical runs byte-identical.
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    _plt().close(fig)
    return buf.getvalue()


def _ivc_kept_any(rs: list[Record]) -> tuple[int, int]:
    """(trials whose returned set keeps >= 1 gross error, trials that returned a set)."""
    kept = _finite(r["gross_kept"] for r in rs)
    return int(np.sum(kept > 0)), len(kept)


#: Row labels of the IV.C methods.
_IVC_LABEL = {
    "ls_pruning": "LS pruning (sigma from the fit)",
    "ls_pruning_prior": "LS pruning (a-priori sigma)",
    "resect": "RANSAC/LD",
}


def _ivc_rows(rs: list[Record], layouts: list[str]) -> list[list[str]]:
    """The IV.C table: per layout and method, gross errors kept, precision, errors, success."""
    rows = []
    for layout in layouts:
        for method in IVC_METHODS:
            mr = _select(rs, group=layout, method=method)
            if not mr:
                continue
            k, n = _ivc_kept_any(mr)
            lo, hi = _wilson(k, n) if n else (math.nan, math.nan)
            rows.append(
                [
                    layout,
                    _IVC_LABEL.get(method, method),
                    str(len(mr)),
                    f"{k}/{n} ({_fmt(k / max(n, 1), 2)}; 95 % {_fmt(lo, 2)}-{_fmt(hi, 2)})",
                    _fmt(_mean(r["gross_kept"] for r in mr)),
                    _fmt(_mean(r["good_dropped"] for r in mr)),
                    _fmt(_mean(r["precision"] for r in mr)),
                    _fmt(_mean(r["recall"] for r in mr)),
                    _fmt(_median(r["center_err_m"] for r in mr)),
                    _fmt(_median(r["rot_err_deg"] for r in mr)),
                    _rate(mr, "success"),
                ]
            )
    return rows


def _ivc_setting(m: int, n_gross: int) -> list[str]:
    """The IV.C section's fixed paragraphs: the setting, the heuristic, the paper's finding."""
    return [
        f"{m} landmarks, {n_gross} gross errors 10-40 px from their true image positions, 1 px "
        "noise on the others (nadir). Two layouts of the gross errors, on the same landmarks, "
        "camera and noise: 'independent', each displaced in its own random direction (the "
        "issue's stated setting); 'shifted', the landmarks nearest one landmark all displaced "
        "by one common vector, as cross-correlation makes its mistakes on a repetitive pattern "
        "(locking onto the neighbouring period at every landmark of that area). All methods "
        "run on the same data. The pruning heuristic is the paper's, as real code: least "
        "squares on all correspondences from an approximate pose (within ~30 m and ~1 degree); "
        "delete the worst; refit without it; if the deleted datum's normalized error under the "
        f"new model exceeds {PRUNE_SIGMAS:g} standard deviations, leave it out and continue, "
        "otherwise return the model that included it. The paper does not say which standard "
        "deviation it normalized by: 'sigma from the fit' is the new model's a-posteriori "
        "standard deviation (the classical three-sigma rule), 'a-priori sigma' the known 1 px; "
        "both include the model's prediction uncertainty.",
        f"The paper (Section IV.C) reports one problem it found: the heuristic returned "
        f"{PAPER_IVC['heuristic_kept']} correspondences of which "
        f"{PAPER_IVC['heuristic_gross_kept']} were gross errors; RANSAC found the correct "
        f"solution on its {PAPER_IVC['ransac_triples']}nd triple with no gross error. Our rows "
        "are rates over seeded problems, so they show how often each method keeps a gross "
        "error on each layout, not that the heuristic always fails.",
    ]


def _ivc_findings(rs: list[Record], layouts: list[str]) -> list[str]:
    """What the numbers show, computed (no expected outcome is written here): per layout, how
    often each method kept a gross error, then the paper's own method -- a problem on which
    the heuristic fails, and RANSAC on it."""
    text = []
    for layout in layouts:
        parts = []
        for method in IVC_METHODS:
            k, n = _ivc_kept_any(_select(rs, group=layout, method=method))
            if n:
                parts.append(f"{_IVC_LABEL.get(method, method)} {k}/{n}")
        if parts:
            text.append(
                f"'{layout}': trials whose returned set keeps a gross error: "
                + ", ".join(parts)
                + "."
            )
    for layout in layouts:
        fail = [
            r
            for r in _select(rs, group=layout, method="ls_pruning")
            if math.isfinite(float(r["gross_kept"])) and r["gross_kept"] > 0
        ]
        if not fail:
            text.append(f"'{layout}': the heuristic kept no gross error in any trial.")
            continue
        f0 = fail[0]
        other = _select(rs, group=layout, method="resect", trial=f0["trial"])
        tail = (
            f"; RANSAC/LD on the same problem kept {_fmt(other[0]['n_final'])} with "
            f"{_fmt(other[0]['gross_kept'])} gross"
            if other
            else ""
        )
        text.append(
            f"'{layout}', first problem on which the heuristic failed (trial {f0['trial']}, as "
            f"the paper 'found a specific problem'): it kept {_fmt(f0['n_final'])} "
            f"correspondences with {_fmt(f0['gross_kept'])} gross errors, after "
            f"{_fmt(f0.get('deletions', math.nan))} deletions{tail}."
        )
    return text


def _ivc_plot(rs: list[Record], layouts: list[str], n_gross: int) -> bytes:
    """PNG: histograms of the gross errors kept per trial, one panel per layout."""
    plt = _plt()
    fig, axes = plt.subplots(1, max(len(layouts), 1), figsize=(4.2 * max(len(layouts), 1), 3.2))
    axes = np.atleast_1d(axes)
    bins = np.arange(-0.5, n_gross + 1.5, 1.0)
    width = 0.8 / len(IVC_METHODS)
    for ax, layout in zip(axes, layouts, strict=False):
        for j, method in enumerate(IVC_METHODS):
            kept = _finite(r["gross_kept"] for r in _select(rs, group=layout, method=method))
            h, _ = np.histogram(kept, bins=bins)
            off = (j - (len(IVC_METHODS) - 1) / 2) * width
            ax.bar(
                np.arange(n_gross + 1) + off, h, width=width, label=_IVC_LABEL.get(method, method)
            )
        ax.set_title(layout)
        ax.set_xlabel("gross errors kept in the returned set")
        ax.set_ylabel("trials")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def _section_ivc(records: list[Record]) -> Section:
    rs = _select(records, suite="ivc")
    _plt()  # fail before any work when matplotlib is missing
    layouts = [g for g in IVC_LAYOUTS if _select(rs, group=g)]
    layouts += sorted({r["group"] for r in rs} - set(layouts))
    rows = _ivc_rows(rs, layouts)
    m = rs[0]["m"] if rs else PAPER_IVC["m"]
    n_gross = rs[0]["n_gross"] if rs else PAPER_IVC["gross"]
    text = _ivc_setting(m, n_gross) + _ivc_findings(rs, layouts)
    table = Table(
        "Section IV.C over seeded problems",
        [
            "layout",
            "method",
            "trials",
            "kept >= 1 gross",
            "mean gross kept",
            "mean good dropped",
            "precision",
            "recall",
            "median centre err (m)",
            "median rot err (deg)",
            "success",
        ],
        rows,
    )
    return Section(
        "Section IV.C: least-squares pruning against RANSAC/LD",
        text,
        [table],
        [
            (
                "ivc_gross_kept.png",
                "Gross errors kept per trial, per layout and method",
                _ivc_plot(rs, layouts, n_gross),
            )
        ],
    )


def _seq_stats(g: list[Record], w: float, key: str) -> tuple[str, str]:
    """(mean +- standard error, z of the mean against E(k) = w^-3) of the per-trial counts
    ``key`` of ``g``."""
    from .robust.theory import expected_trials, trials_sd

    k = _finite(r.get(key) for r in g)
    if not k.size:
        return "-", "-"
    ek, sdk = expected_trials(w, 3), trials_sd(w, 3)
    mean = float(k.mean())
    se = float(k.std(ddof=1)) / math.sqrt(k.size) if k.size > 1 else math.nan
    z = (mean - ek) / (sdk / math.sqrt(k.size))
    return f"{mean:.2f} ± {se:.2f}", f"{z:+.2f}"


def _good_success(g: list[Record]) -> float:
    """Share of the all-good triples drawn (sequential count) that reached the threshold."""
    drawn = sum(int(r.get("good_drawn_seq", 0) or 0) for r in g)
    failed = sum(
        int(r.get("good_no_pose_seq", 0) or 0) + int(r.get("good_short_seq", 0) or 0) for r in g
    )
    return (drawn - failed) / drawn if drawn else math.nan


def _theory_cells(g: list[Record], w: float) -> list[str]:
    """The stopping-theory columns of trials ``g`` at inlier ratio ``w``: E(k) +- SD(k), the
    first all-good triple (uniform and spread sampler) with its z, the paper's count, q and
    E(k) / q."""
    from .robust.theory import expected_trials, trials_sd

    fg, fg_z = _seq_stats(g, w, "first_good_seq")
    fs, fs_z = _seq_stats(g, w, "first_good_spread")
    seq, _ = _seq_stats(g, w, "triples_seq")
    q = _good_success(g)
    return [
        f"{expected_trials(w, 3):.2f} ± {trials_sd(w, 3):.2f}",
        fg,
        fg_z,
        fs,
        fs_z,
        seq,
        _fmt(q, 2),
        _fmt(expected_trials(w, 3) / q if q > 0 else math.nan, 2),
    ]


def _table1_rows(records: list[Record], rs: list[Record]) -> list[list[str]]:
    """Our Table 1 rows: one per (w, view), then one per w over both views (theory only)."""
    rows = []
    for group, _method in _groups(records, "table1"):
        g = _select(rs, group=group)
        w = float(g[0]["w"])
        rows.append(
            [
                group,
                str(len(g)),
                _fmt(_mean(r["n_good"] for r in g), 1),
                _fmt(_mean(r["n_final"] for r in g), 1),
                *_theory_cells(g, w),
                _fmt(_mean(r.get("positions_seq") for r in g), 1),
                _fmt(_mean(r["triples"] for r in g), 1),
                str(resect_rule_trials(w)),
                _fmt(_mean(r["positions"] for r in g), 1),
                _rate(g, "success"),
                _rate(g, "exact"),
                _fmt(_mean(r["precision"] for r in g)),
                _fmt(_mean(r["recall"] for r in g)),
                _fmt(_median(r["center_err_m"] for r in g)),
                _fmt(_median(r["rot_err_deg"] for r in g), 4),
            ]
        )
    for w in sorted({float(r["w"]) for r in rs}, reverse=True):
        g = [r for r in rs if abs(float(r["w"]) - w) < 1e-9]
        rows.append(
            [f"w={w:g} (both views)", str(len(g)), "", ""] + _theory_cells(g, w) + [""] * 10
        )
    return rows


def _table1_ours(rows: list[list[str]]) -> Table:
    """Our Table 1, with its columns."""
    return Table(
        "Ours: per (w, view), means over the trials. Sequential: the paper's count (one "
        "uniformly random triple at a time until a consensus >= t); resect: its own stopping "
        "rule",
        [
            "setting",
            "trials",
            "good corresp.",
            "final consensus",
            "theory: E(k) ± SD(k)",
            "first all-good triple, uniform draws (mean ± s.e.)",
            "z vs E(k)",
            "first all-good triple, resect's spread sampler",
            "z vs E(k) (spread)",
            "until consensus >= t (paper's count)",
            "q: all-good triples reaching t",
            "E(k) / q",
            "sequential: positions",
            "resect: triples",
            "resect rule: k_G in batches",
            "resect: positions",
            "success",
            "exact set",
            "precision",
            "recall",
            "median centre err (m)",
            "median rot err (deg)",
        ],
        rows,
    )


def _table1_paper(rs: list[Record]) -> Table:
    """The paper's Table 1 rows beside our first trials at the same w."""
    side = []
    for w, prow in PAPER_TABLE1.items():
        # Our first trials at this w, alternating between the views.
        mine = sorted(
            (r for r in rs if abs(float(r["w"]) - w) < 1e-9), key=lambda r: (r["trial"], r["view"])
        )
        for k, row in enumerate(prow):
            r = mine[k] if k < len(mine) else None
            side.append(
                [f"{w:g}", *(str(v) for v in row)]
                + (
                    [
                        r["group"],
                        _fmt(r["n_good"]),
                        _fmt(r["n_final"]),
                        _fmt(r.get("triples_seq", math.nan)),
                        _fmt(r.get("positions_seq", math.nan)),
                    ]
                    if r
                    else ["-"] * 5
                )
            )
    return Table(
        "The paper's Table 1 (Fischler & Bolles 1980, Section IV.D, 'ten typical problems') "
        "beside our first trials at the same w (triples and positions: the sequential count)",
        [
            "w",
            "paper: good",
            "paper: final consensus",
            "paper: triples",
            "paper: positions",
            "ours: setting",
            "ours: good",
            "ours: final consensus",
            "ours: triples",
            "ours: positions",
        ],
        side,
    )


#: The Table 1 section's paragraphs: the setting, and how to read the counts.
_TABLE1_TEXT = [
    "30 landmarks, gross errors >= 10 px (uniform over the image), 1 px noise, w = 0.8 and "
    "0.6, nadir (pitch and roll within 3 degrees) and oblique (pitch 30-45 degrees).",
    "Triples considered. The stopping theory of Section II.B, E(k) = w^-3 and SD(k) = "
    "sqrt(1 - w^3) / w^3, is the number of random triples drawn until the first one free "
    "of gross errors. resect's own 'triples' are not that count: it draws batches of 8, 16, "
    "32, ... triples and stops when it has drawn k_G = ceil(log(1 - G) / log(1 - w^3)) of "
    "them (G = 0.99, w re-estimated from the best consensus): 7 at w = 0.8 and 19 at w = "
    "0.6, i.e. 8 and 19 with the first batch of 8 ('resect rule' column, which its counts "
    "match). They measure the assurance it buys, not the wait for a good triple, so they sit "
    "far above E(k) by design.",
    "The comparable counts come from the paper's procedure run with the same P3P model and "
    "error ellipses, one uniformly random triple at a time until a consensus >= t = ceil(w "
    "m) (the number of good correspondences), every draw classified with the generator's "
    "truth. (1) The index of the first all-good triple is the theory's k: its mean must "
    "agree with E(k) within the standard error SD(k) / sqrt(n), |z| < 3; so must the first "
    "all-good triple of resect's spread sampler. (2) The paper's count, until a consensus "
    ">= t, is larger: only a share q of the all-good triples reach t (the rest give no real "
    "or well-conditioned P3P solution, as near their danger cylinder, or ellipses whose "
    "model part is capped at 5 image sigmas and so miss far good landmarks), so its "
    "expectation is E(k) / q, shown beside it. The paper's printed triples (1 to 11) are "
    "single problems and lie within that spread.",
    "Final consensus: the paper's is sometimes smaller than its good count; ours is the "
    "exact inlier set when 'exact set' says so.",
]


def _table1_plot(rs: list[Record]) -> bytes:
    """PNG: per w, the triples considered against the geometric law, the paper's values and
    resect's own count."""
    from .robust.theory import expected_trials, trials_sd

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, w in zip(axes, PAPER_TABLE1, strict=True):
        g = [r for r in rs if abs(float(r["w"]) - w) < 1e-9]
        seq_k = _finite(r.get("triples_seq") for r in g)
        fgood = _finite(r.get("first_good_seq") for r in g)
        res_t = _finite(r["triples"] for r in g)
        paper_t = [row[2] for row in PAPER_TABLE1[w]]
        kmax = int(
            max([*seq_k.tolist(), *fgood.tolist(), *paper_t, *res_t.tolist(),
                 2 * expected_trials(w, 3) + 4])
        )  # fmt: skip
        ks = np.arange(1, kmax + 1)
        b = w**3
        for vals, off, lab in ((fgood, -0.2, "first all-good"), (seq_k, 0.2, "consensus >= t")):
            if vals.size:
                h = np.bincount(vals.astype(int), minlength=kmax + 1)[1 : kmax + 1] / vals.size
                ax.bar(ks + off, h, width=0.4, alpha=0.7, label=f"{lab} (n={vals.size})")
        ax.plot(ks, b * (1 - b) ** (ks - 1), "r.-", lw=1, label="geometric, p = w^3")
        ax.scatter(paper_t, np.zeros(len(paper_t)) + 0.02, marker="v", color="k", label="paper")
        if res_t.size:
            ax.axvline(float(np.median(res_t)), color="g", ls=":", label="resect (median)")
        ax.axvline(expected_trials(w, 3), color="r", ls="--", lw=0.8, label="E(k)")
        ax.set_title(f"w = {w:g}: E(k) = {expected_trials(w, 3):.2f}, SD = {trials_sd(w, 3):.2f}")
        ax.set_xlabel("triples considered")
        ax.set_ylabel("fraction of problems")
        ax.set_xlim(0.3, min(kmax, 40) + 0.7)
        ax.legend(fontsize=6)
    fig.tight_layout()
    return _png(fig)


def _section_table1(records: list[Record]) -> Section:
    rs = _select(records, suite="table1")
    _plt()  # fail before any work when matplotlib is missing
    ours = _table1_ours(_table1_rows(records, rs))
    paper = _table1_paper(rs)
    return Section(
        "Table 1: synthetic problems of 30 landmarks",
        list(_TABLE1_TEXT),
        [paper, ours],
        [
            (
                "table1_triples.png",
                "Triples considered until the first consensus >= t against the geometric law "
                "of the stopping theory, the paper's values and resect's own count",
                _table1_plot(rs),
            )
        ],
    )


def _section_ive(records: list[Record]) -> Section:
    from scipy.stats import norm

    rs = [r for r in _select(records, suite="ive") if r.get("returned")]
    allr = _select(records, suite="ive")
    plt = _plt()
    rows = []
    for ax in _AXES:
        std = _median(r.get(f"std_{ax}") for r in rs)
        z = _finite(r.get(f"z_{ax}") for r in rs)
        err = _finite(r.get(f"err_{ax}") for r in rs)
        if ax in ("x", "y", "z"):
            ours, unit = std / FEET, "ft"
            rmse = float(np.sqrt(np.mean(err**2))) / FEET if err.size else math.nan
        else:
            ours, unit = std, "deg"
            rmse = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
        rows.append(
            [
                ax,
                unit,
                _fmt(PAPER_IVE_STD[ax], 2),
                _fmt(ours, 3),
                _fmt(rmse, 3),
                _fmt(float(np.std(z)) if z.size else math.nan, 3),
                _fmt(float(np.mean(np.abs(z) <= 1.96)) if z.size else math.nan, 3),
            ]
        )
    cov = [bool(r.get("covered95")) for r in rs]
    n = len(allr)
    k = sum(cov)
    crlb = _finite(r.get("crlb_center_m") for r in rs)
    err_c = _finite(r.get("center_err_m") for r in rs)
    ratio = (
        float(np.sqrt(np.mean(err_c**2)) / np.sqrt(np.mean(crlb**2)))
        if err_c.size and crlb.size
        else math.nan
    )
    lo, hi = _wilson(k, len(rs))
    text = [
        "The geometry of Section IV.E: 4,000 ft flying height, 6-inch lens, 2000 x 2000 px at "
        "about 2 ft per pixel (so f = 2000 px), 25 landmarks of which 3 are gross errors, 1 px "
        "noise, nadir view over random relief (the paper's terrain, lens distortion and "
        "landmark layout are not given, so only the orders of magnitude are comparable).",
        f"Returned a pose: {len(rs)}/{n}; exact inlier set: {_rate(allr, 'exact')}. "
        f"Coverage of the 95 % region of the reported 6x6 covariance: {k}/{len(rs)} = "
        f"{(k / len(rs) if rs else math.nan):.3f} (Wilson 95 % interval {lo:.3f}-{hi:.3f}). "
        f"Centre RMSE over the Cramer-Rao bound (true inliers, true sigmas): {ratio:.3f}.",
        "resect scales its covariance by max(sigma0^2, 1) (it never claims more precision than "
        "the given image sigmas), so a spread of error / sigma slightly below 1 and a coverage "
        "slightly above the nominal level are the expected side of calibration.",
    ]
    table = Table(
        "Standard deviations: the paper's beside ours (median reported std), the RMSE of our "
        "errors, and the calibration (std of error / reported sigma should be ~1; |z| <= 1.96 "
        "should hold ~95 %)",
        ["axis", "unit", "paper std", "ours: median std", "ours: RMSE", "std of z", "|z| <= 1.96"],
        rows,
    )
    fig, axes = plt.subplots(2, 3, figsize=(8, 4.5))
    xs = np.linspace(-4, 4, 200)
    for a, ax in zip(axes.ravel(), _AXES, strict=True):
        z = _finite(r.get(f"z_{ax}") for r in rs)
        if z.size:
            a.hist(np.clip(z, -4, 4), bins=24, range=(-4, 4), density=True, alpha=0.7)
        a.plot(xs, norm.pdf(xs), "r-", lw=1)
        a.set_title(f"error / sigma: {ax}", fontsize=9)
    fig.tight_layout()
    z_png = _png(fig)
    fig, a = plt.subplots(figsize=(4.5, 4.2))
    cdf = np.sort(_finite(r.get("pose_cdf") for r in rs))
    levels = np.linspace(0.0, 1.0, 101)
    if cdf.size:
        emp = np.searchsorted(cdf, levels, side="right") / cdf.size
        band = 1.96 * np.sqrt(levels * (1 - levels) / cdf.size)
        a.fill_between(levels, levels - band, levels + band, color="0.85", label="±1.96 binomial")
        a.plot(levels, emp, "b-", label="empirical")
    a.plot([0, 1], [0, 1], "k--", lw=1)
    a.axvline(0.95, color="r", lw=0.8)
    a.set_xlabel("nominal level (chi-square, 6 dof)")
    a.set_ylabel("fraction of truths inside")
    a.legend(fontsize=8)
    fig.tight_layout()
    return Section(
        "Section IV.E: the 'real' problem's geometry, calibration of the reported sigmas",
        text,
        [table],
        [
            ("ive_zscores.png", "Error over reported sigma per axis, against N(0, 1)", z_png),
            ("ive_coverage.png", "Coverage of the pose confidence regions", _png(fig)),
        ],
    )


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def _section_breakdown(records: list[Record]) -> Section:
    rs = _select(records, suite="breakdown")
    plt = _plt()
    methods = list(dict.fromkeys(r["method"] for r in rs))
    ms = sorted({int(r["m"]) for r in rs})
    ws = sorted({float(r["w"]) for r in rs}, reverse=True)
    rows = []
    for m in ms:
        for w in ws:
            row = [str(m), f"{w:g}"]
            for meth in methods:
                g = [
                    r
                    for r in rs
                    if int(r["m"]) == m and abs(float(r["w"]) - w) < 1e-9 and r["method"] == meth
                ]
                row.append(f"{_rate(g, 'success')} / {_rate(g, 'wrong')}")
            rows.append(row)
    table = Table(
        "Success / wrong pose per (m, w) and method (a refusal is neither)",
        ["m", "w", *methods],
        rows,
    )
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for meth, ls in zip(methods, ("-", "--", ":", "-."), strict=False):
        for c, m in enumerate(ms):
            succ, wrong = [], []
            for w in ws:
                g = [
                    r
                    for r in rs
                    if int(r["m"]) == m and abs(float(r["w"]) - w) < 1e-9 and r["method"] == meth
                ]
                succ.append(np.mean([r["success"] for r in g]) if g else math.nan)
                wrong.append(np.mean([r["wrong"] for r in g]) if g else math.nan)
            # Colour = m, line style = method.
            style = {"ls": ls, "marker": "o", "ms": 3, "color": f"C{c}", "label": f"{meth} m={m}"}
            axes[0].plot(ws, succ, **style)
            axes[1].plot(ws, wrong, **style)
    for a, t in zip(axes, ("success rate", "wrong-pose rate"), strict=True):
        a.set_xlabel("inlier ratio w")
        a.set_ylabel(t)
        a.invert_xaxis()
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    text = [
        "Seeded problems of m landmarks at inlier ratio w (gross errors uniform over the image), "
        f"the same problems for every method. Success: within {CENTER_TOL_M:g} m and "
        f"{ROT_TOL_DEG:g} degrees of the truth; wrong: a pose returned that is not a success. "
        "Peers (poselib, pycolmap) run with a 4 px threshold and 10000 iterations when "
        "installed; methods present in this run: " + ", ".join(methods) + ".",
    ]
    return Section(
        "Beyond the paper: breakdown against the inlier ratio",
        text,
        [table],
        [("breakdown.png", "Success and wrong-pose rate against w", _png(fig))],
    )


def _section_image(records: list[Record]) -> Section:
    from .regress_image import section_image

    return section_image(records)


def _section_danger(records: list[Record]) -> Section:
    from .regress_danger import section_danger

    return section_danger(records)


SECTIONS: dict[str, Callable[[list[Record]], Section]] = {
    "ivc": _section_ivc,
    "table1": _section_table1,
    "ive": _section_ive,
    "breakdown": _section_breakdown,
    "danger": _section_danger,
    "image": _section_image,
}


# -- writing -----------------------------------------------------------------------------------


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_value(v.item())
    return v


def _md_table(t: Table) -> str:
    lines = [
        f"*{t.caption}*",
        "",
        "| " + " | ".join(h.replace("|", "\\|") for h in t.header) + " |",
    ]
    lines.append("|" + "---|" * len(t.header))
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in t.rows]
    return "\n".join(lines)


def _html_table(t: Table) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in t.rows
    )
    return (
        f"<table><caption>{html.escape(t.caption)}</caption><thead><tr>{head}</tr></thead>"
        f"<tbody>{body}</tbody></table>"
    )


_CSS = (
    "body{font-family:sans-serif;max-width:70em;margin:1em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
    "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
    "caption{text-align:left;font-style:italic;padding:4px 0}"
    "img{max-width:100%}.bad{color:#b00;font-weight:bold}.ok{color:#070}"
)


def _header_lines(meta: dict[str, Any]) -> list[str]:
    over = meta.get("overrides") or {}
    lines = [
        f"georeg {meta.get('georeg_version')}, seed {meta.get('seed')}, mode {meta.get('mode')}, "
        f"{meta.get('seconds')} s.",
        "Truth comes from the seeded generator (georeg.problems.aerial_problem); the paper's "
        "printed values are shown beside ours for comparison, not used as pass marks.",
    ]
    dk = meta.get("dask")
    if dk:
        where = dk.get("scheduler") or f"a local cluster of {dk.get('workers')} workers"
        lines.append(
            f"Trials ran as {dk.get('chunks')} Dask futures on {where} (the same records as a "
            "run in one process: every trial is seeded by its suite's seed and its index)."
        )
        if dk.get("rerun_here"):
            lines.append(
                "Chunks lost on the cluster and rerun here: " + "; ".join(dk["rerun_here"])
            )
    if over:
        lines.append(
            "DELIBERATE PARAMETER OVERRIDES (this run is not the standard suite): "
            + ", ".join(f"{k}={v}" for k, v in over.items())
        )
    return lines


def write_report(
    result: dict[str, Any], out: Path, comparison: Comparison | None = None
) -> dict[str, Path]:
    """Write ``report.html``, ``report.md``, the PNG plots, ``records.csv`` and
    ``records.json`` into ``out`` (created when missing).

    Parameters
    ----------
    result : dict
        The return value of :func:`run`.
    out : Path
        Report folder.
    comparison : Comparison, optional
        Shown as a section of the report when given.

    Returns
    -------
    dict of str to Path
        The files written, by role.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records: list[Record] = result["records"]
    meta: dict[str, Any] = result["meta"]
    sections = [SECTIONS[name](records) for name in meta["suites"] if name in SECTIONS]
    files: dict[str, Path] = {}

    jrecs = [{k: _json_value(v) for k, v in r.items()} for r in records]
    (out / "records.json").write_text(
        json.dumps({"meta": meta, "records": jrecs}, indent=1, allow_nan=False) + "\n"
    )
    files["json"] = out / "records.json"
    keys: list[str] = list(dict.fromkeys(k for r in records for k in r))
    with open(out / "records.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys, restval="")
        wr.writeheader()
        for r in jrecs:
            wr.writerow({k: "" if v is None else v for k, v in r.items()})
    files["csv"] = out / "records.csv"

    title = "georeg regression report (Fischler & Bolles 1980 reproduced)"
    md = [f"# {title}", ""] + [f"{line}  " for line in _header_lines(meta)] + [""]
    hb = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    hb += [f"<p>{html.escape(line)}</p>" for line in _header_lines(meta)]
    if comparison is not None:
        md += comparison.markdown().splitlines() + [""]
        hb.append(comparison.html())
    for sec in sections:
        md += [f"## {sec.title}", ""]
        hb.append(f"<h2>{html.escape(sec.title)}</h2>")
        for para in sec.text:
            md += [para, ""]
            hb.append(f"<p>{html.escape(para)}</p>")
        for t in sec.tables:
            md += [_md_table(t), ""]
            hb.append(_html_table(t))
        for fname, caption, png in sec.plots:
            (out / fname).write_bytes(png)
            files[fname] = out / fname
            md += [f"![{caption}]({fname})", ""]
            uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
            hb.append(
                f"<figure><img alt='{html.escape(caption)}' src='{uri}'>"
                f"<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    md += ["Raw per-trial results: [records.csv](records.csv), [records.json](records.json).", ""]
    hb.append("<p>Raw per-trial results: records.csv and records.json beside this file.</p>")
    # Lets a headless browser say whether every embedded plot decoded (see the tests).
    hb.append(
        "<script>addEventListener('load',()=>{const im=[...document.images];"
        "const ok=im.filter(i=>i.complete&&i.naturalWidth>0).length;"
        "document.body.setAttribute('data-images-loaded',ok+'/'+im.length)})</script>"
    )
    hb.append("</body></html>")
    (out / "report.md").write_text("\n".join(md))
    (out / "report.html").write_text("\n".join(hb) + "\n")
    files["md"] = out / "report.md"
    files["html"] = out / "report.html"
    return files


def load(folder: Path) -> dict[str, Any]:
    """Read a report folder's ``records.json`` back (``None`` stands for NaN)."""
    from ._jsonfile import read_json

    p = Path(folder) / "records.json"
    if not Path(folder).exists():
        raise InputError(f"{folder}: no such folder (give a report folder of georeg regress)")
    if not p.is_file():
        raise InputError(f"{folder}: no records.json (not a georeg regress report folder)")
    doc = read_json(p, "regress records file")  # a damaged one: named, not a traceback
    rows = doc.get("records") if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise InputError(f"{p}: not a georeg regress records file (no list of 'records')")
    recs = [{k: (math.nan if v is None else v) for k, v in r.items()} for r in rows]
    return {"meta": doc.get("meta", {}), "records": recs}


# -- comparison --------------------------------------------------------------------------------


@dataclass
class Test:
    """One one-sided test of "the new run is worse" on per-trial values."""

    suite: str
    method: str
    group: str
    figure: str
    old: str
    new: str
    test: str
    p: float
    worse: bool = False  # set after the Holm-Bonferroni step


@dataclass
class Comparison:
    """The tests of :func:`compare` and their verdict."""

    tests: list[Test]
    alpha: float
    old_meta: dict[str, Any]
    new_meta: dict[str, Any]

    @property
    def regressed(self) -> list[Test]:
        """The tests that flag a figure as worse."""
        return [t for t in self.tests if t.worse]

    def _rows(self) -> list[list[str]]:
        return [
            [
                t.suite,
                t.method,
                t.group,
                t.figure,
                t.old,
                t.new,
                t.test,
                f"{t.p:.3g}",
                "WORSE" if t.worse else "ok",
            ]
            for t in self.tests
        ]

    _HEADER = ("suite", "method", "group", "figure", "old", "new", "test", "p", "verdict")

    def _summary(self) -> str:
        n = len(self.regressed)
        return (
            f"{len(self.tests)} one-sided tests of 'new is worse' at family-wise alpha = "
            f"{self.alpha:g} (Holm-Bonferroni): "
            + (f"{n} figure(s) got worse beyond their noise." if n else "no figure got worse.")
        )

    def markdown(self) -> str:
        """The comparison as a Markdown section."""
        t = Table("Comparison with the old run", list(self._HEADER), self._rows())
        return "\n".join(["## Comparison with an old run", "", self._summary(), "", _md_table(t)])

    def html(self) -> str:
        """The comparison as an HTML section."""
        t = Table("Comparison with the old run", list(self._HEADER), self._rows())
        cls = "bad" if self.regressed else "ok"
        return (
            "<h2>Comparison with an old run</h2>"
            f"<p class='{cls}'>{html.escape(self._summary())}</p>" + _html_table(t)
        )


def _fisher_worse(k_old: int, n_old: int, k_new: int, n_new: int) -> float:
    """p-value of "the new success proportion is lower" (Fisher's exact test, one-sided)."""
    from scipy.stats import fisher_exact

    if n_old == 0 or n_new == 0:
        return 1.0
    table = [[k_old, n_old - k_old], [k_new, n_new - k_new]]
    return float(fisher_exact(table, alternative="greater")[1])


def _mwu_worse(old: NDArray[np.float64], new: NDArray[np.float64]) -> float:
    """p-value of "the new errors are stochastically larger" (Mann-Whitney U, one-sided)."""
    from scipy.stats import mannwhitneyu

    if old.size < 3 or new.size < 3:
        return 1.0
    return float(mannwhitneyu(new, old, alternative="greater").pvalue)


def _value(r: Record, fig: str) -> float:
    """The per-trial value of an error figure (NaN when the trial has none)."""
    if fig == "abs_z":
        if not r.get("returned"):
            return math.nan
        return max(abs(float(r.get(f"z_{a}", math.nan))) for a in _AXES)
    return float(r.get(fig, math.nan)) if r.get("returned") else math.nan


def _trial_key(r: Record) -> tuple[Any, ...]:
    return (r["group"], r["seed"], r["trial"])


def _group_tests(
    suite: str, method: str, group: str, og: list[Record], ng: list[Record]
) -> list[Test]:
    """The tests of one (suite, method, group): paired when both runs hold the same problems
    (same seeds), unpaired otherwise."""
    from scipy.stats import binom, wilcoxon

    o_by = {_trial_key(r): r for r in og}
    paired = len(o_by) == len(og) and all(_trial_key(r) in o_by for r in ng)
    out: list[Test] = []
    rate_figs = ["success", "covered95"]
    if method in ("resect", "ls_pruning"):
        rate_figs.insert(1, "exact")
    for fig in rate_figs:
        if not any(fig in r for r in og) or not any(fig in r for r in ng):
            continue
        ko = sum(1 for r in og if r.get(fig) is True)
        kn = sum(1 for r in ng if r.get(fig) is True)
        if paired:
            # Exact McNemar: among the discordant pairs, are new failures more common?
            lost = sum(
                1 for r in ng if o_by[_trial_key(r)].get(fig) is True and r.get(fig) is not True
            )
            won = sum(
                1 for r in ng if o_by[_trial_key(r)].get(fig) is not True and r.get(fig) is True
            )
            p = float(binom.sf(lost - 1, lost + won, 0.5)) if lost + won else 1.0
            name = "McNemar exact (paired)"
        else:
            p = _fisher_worse(ko, len(og), kn, len(ng))
            name = "Fisher exact"
        out.append(Test(suite, method, group, fig, f"{ko}/{len(og)}", f"{kn}/{len(ng)}", name, p))
    for fig in ("center_err_m", "rot_err_deg", "abs_z"):
        if fig == "abs_z" and suite != "ive":
            continue
        ov = _finite(_value(r, fig) for r in og)
        nv = _finite(_value(r, fig) for r in ng)
        if ov.size < 3 or nv.size < 3:
            continue
        if paired:
            pairs = [(_value(o_by[_trial_key(r)], fig), _value(r, fig)) for r in ng]
            fin = [(o, n) for o, n in pairs if math.isfinite(o) and math.isfinite(n)]
            # A difference below a millionth of the value is rounding (another BLAS, another
            # CPU), not a change: a tie, dropped like an exact one.
            d = np.array([n - o for o, n in fin if abs(n - o) > PAIRED_RTOL * max(abs(o), 1e-9)])
            p = float(wilcoxon(d, alternative="greater").pvalue) if d.size >= 3 else 1.0
            name = "Wilcoxon signed-rank (paired)"
        else:
            p = _mwu_worse(ov, nv)
            name = "Mann-Whitney U"
        out.append(
            Test(
                suite,
                method,
                group,
                f"{fig} (median)",
                _fmt(float(np.median(ov)), 4),
                _fmt(float(np.median(nv)), 4),
                name,
                p,
            )
        )
    return out


def compare(old: dict[str, Any], new: dict[str, Any], alpha: float = ALPHA) -> Comparison:
    """Test every figure of ``new`` against ``old`` on their per-trial records.

    For every (suite, method) pooled over its groups, and for every (suite, method, group):

    - rates that should be high (``success``, ``exact`` inlier set, ``covered95`` of the IV.E
      coverage): Fisher's exact test, one-sided (new proportion lower);
    - errors (``center_err_m``, ``rot_err_deg`` and, for IV.E, ``abs_z`` = largest
      |error / sigma|) of the trials that returned a pose: Mann-Whitney U, one-sided (new
      stochastically larger).

    When both runs hold the same problems (the same seeds: the usual case of comparing a change
    against a baseline) the tests are paired, which is far more powerful: exact McNemar for the
    rates (do the discordant trials lean to new failures?) and the Wilcoxon signed-rank test of
    the per-trial error differences (ties, i.e. unchanged trials, are dropped).

    The p-values are corrected together by Holm-Bonferroni at family-wise level ``alpha``: the
    chance that two runs of the same code with different seeds flag anything is at most
    ``alpha``. Runs with different suites are compared on what they share.

    Parameters
    ----------
    old, new : dict
        Results of :func:`run` or :func:`load`.
    alpha : float
        Family-wise significance level.

    Returns
    -------
    Comparison
    """
    tests: list[Test] = []
    o_recs, n_recs = old["records"], new["records"]
    keys = list(dict.fromkeys((r["suite"], r["method"]) for r in n_recs))
    for suite, method in keys:
        o_all = _select(o_recs, suite=suite, method=method)
        n_all = _select(n_recs, suite=suite, method=method)
        if not o_all:
            continue
        groups = ["(all)"] + sorted({r["group"] for r in n_all} & {r["group"] for r in o_all})
        if groups == ["(all)", "all"]:
            groups = ["(all)"]
        for group in groups:
            og = o_all if group == "(all)" else _select(o_all, group=group)
            ng = n_all if group == "(all)" else _select(n_all, group=group)
            tests += _group_tests(suite, method, group, og, ng)
    # Holm-Bonferroni step-down.
    order = sorted(range(len(tests)), key=lambda i: tests[i].p)
    n = len(tests)
    for rank, i in enumerate(order):
        if tests[i].p <= alpha / (n - rank):
            tests[i].worse = True
        else:
            break
    return Comparison(tests, alpha, old.get("meta", {}), new.get("meta", {}))


def write_comparison(cmp: Comparison, out: Path) -> Path:
    """Write ``comparison.md`` and ``comparison.json`` into ``out``; returns the Markdown path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.md").write_text(cmp.markdown() + "\n")
    doc = {
        "alpha": cmp.alpha,
        "regressed": len(cmp.regressed),
        "tests": [dict(vars(t)) for t in cmp.tests],
    }
    (out / "comparison.json").write_text(json.dumps(doc, indent=1) + "\n")
    return out / "comparison.md"


def stderr_progress(suite: str, done: int, total: int) -> None:
    """A one-line progress bar on stderr."""
    width = 30
    k = int(width * done / max(total, 1))
    sys.stderr.write(f"\r{suite:<10s} [{'#' * k}{'.' * (width - k)}] {done}/{total}")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()
