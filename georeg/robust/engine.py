"""The RANSAC paradigm (Fischler & Bolles 1980, Section II), model-agnostic and batched.

The engine draws minimal subsets in batches, instantiates every hypothesis of a batch at once,
scores all hypotheses on all data with one residual call, keeps the best, and stops when the
consensus reaches the threshold ``t`` or when enough subsets have been drawn for the requested
confidence (Section II.B). It then refits on the consensus and extends it until stable (the
paper's second improvement). It knows nothing about what the data or the parameters mean: see
:class:`RansacModel` for the contract a model must fulfil.

Scoring
-------
``"ransac"``: number of inliers (``residual <= threshold``); ties are broken by the truncated
quadratic cost. ``"msac"`` (Torr & Zisserman 2000): ``sum(min(r**2, threshold**2))``, lower is
better. The reported ``n_inliers``/``inliers`` always use ``residual <= threshold``.

Stopping
--------
Trials (subsets drawn, including degenerate ones) stop at the first of

- the consensus of the best model reaches ``min_consensus`` (``t``);
- ``trials_for_confidence(w, n, confidence)`` subsets, with ``w = inlier_ratio`` if given, else
  ``w = best consensus / m`` updated after every batch (adaptive termination);
- ``max_trials`` (default 10000);
- an exhausted deterministic sampler.

Determinism: every random choice comes from ``numpy.random.default_rng(seed)``; the same seed
and data give an identical result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .samplers import ExhaustiveSampler, Sampler, make_sampler
from .theory import consensus_threshold, trials_for_confidence

__all__ = ["RansacModel", "RansacResult", "ransac"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


@runtime_checkable
class RansacModel(Protocol):
    """What the engine needs from a model. All methods are batched over hypotheses.

    The data object is opaque to the engine except for ``len(data)``, the number ``m`` of data
    (e.g. an ``(m, 2)`` point array, or a dataclass of correspondences with ``__len__``).
    Parameters of one hypothesis are an ndarray of any fixed shape ``(p...)``; a batch of ``h``
    hypotheses is an array ``(h, p...)``.

    Optional methods (looked up with ``getattr``):

    - ``is_degenerate_sample(data, samples) -> (k,) bool``: cheap rejection of samples before
      :meth:`fit_minimal` (e.g. collinear triples).
    - ``validate_data(data) -> data``: called once on entry; should raise
      :class:`~georeg.errors.InputError` on unusable data and may return a converted object.

    Attributes
    ----------
    sample_size : int
        ``n``, the number of data in a minimal subset.
    """

    sample_size: int

    def fit_minimal(self, data: Any, samples: IntArray) -> tuple[np.ndarray, IntArray]:
        """Instantiate models from minimal subsets.

        Parameters
        ----------
        data : model-specific, ``len(data) == m``
        samples : (k, n) int array
            Data indices, distinct within a row.

        Returns
        -------
        params : (h, p...) array
            ``h >= 0`` hypotheses: zero or more per sample (P3P gives up to four).
        owner : (h,) int array
            Row of ``samples`` each hypothesis came from.
        """
        ...

    def residuals(self, params: np.ndarray, data: Any, index: IntArray | None = None) -> FloatArray:
        """Non-negative residuals of every hypothesis on every datum.

        Parameters
        ----------
        params : (h, p...) array
        data : model-specific
        index : (m',) int array, optional
            Only score ``data[index]`` (default: all ``m`` data).

        Returns
        -------
        (h, m') float array
            Compared with the engine's ``threshold`` (``<=`` is an inlier). Any monotone error
            measure works (e.g. pixels, or a Mahalanobis distance); non-finite values count as
            outliers.
        """
        ...

    def fit(self, data: Any, inliers: BoolArray, init: np.ndarray | None = None) -> Any:
        """Least-squares model on a consensus set.

        Parameters
        ----------
        data : model-specific
        inliers : (m,) bool array
        init : (p...) array, optional
            Current best parameters (a start for iterative models).

        Returns
        -------
        (p...) array or None
            None when the set is too small or degenerate.
        """
        ...


@dataclass
class RansacResult:
    """Outcome of :func:`ransac`.

    Attributes
    ----------
    params : (p...) array or None
        Final model (least squares on the final consensus when possible); None if no hypothesis
        was ever instantiated.
    inliers : (m,) bool array
        Final consensus set: data with ``residual(params) <= threshold``.
    n_inliers : int
        ``inliers.sum()``.
    trials : int
        Minimal subsets drawn (including degenerate ones).
    hypotheses : int
        Models instantiated by ``fit_minimal`` (several per subset for multi-solution solvers).
    score : float
        Score of the final model: inlier count for ``"ransac"``, truncated quadratic cost for
        ``"msac"`` (lower is better).
    success : bool
        Whether the final consensus has at least ``min_inliers`` members.
    reason : str
        How the search ended, or why it failed.
    alternatives : list of (params, n_inliers)
        The best other hypotheses whose consensus sets differ substantially from the winner's
        (Jaccard overlap below ``alternative_overlap``), best first; for reporting ambiguities.
    stopped_by : str
        ``"consensus"`` (t reached), ``"confidence"``, ``"max_trials"`` or ``"exhausted"``.
    min_consensus : int or None
        The threshold ``t`` used (None: no t-based early stop).
    """

    params: np.ndarray | None
    inliers: BoolArray
    n_inliers: int
    trials: int
    hypotheses: int
    score: float
    success: bool
    reason: str
    alternatives: list[tuple[np.ndarray, int]] = field(default_factory=list)
    stopped_by: str = ""
    min_consensus: int | None = None


class _Scorer:
    """Residuals -> (inlier masks, counts, costs, keys); keys are "higher is better"."""

    def __init__(self, threshold: float, m: int, scoring: str):
        self.thr = threshold
        self.thr2 = threshold * threshold
        self.m = m
        self.msac = scoring == "msac"
        # The truncated cost lies in [0, m thr^2]; dividing by slightly more keeps it < 1, so
        # it only breaks ties of the inlier count.
        self.tie = 1.0 / (m * self.thr2 * (1.0 + 1e-9) + 1e-300)

    def __call__(self, r: FloatArray) -> tuple[BoolArray, IntArray, FloatArray, FloatArray]:
        # NaN compares False (an outlier) and fmin drops NaN, so no isfinite pass is needed.
        inl = r <= self.thr
        count = inl.sum(axis=-1)
        cost = np.fmin(r * r, self.thr2).sum(axis=-1)
        key = -cost if self.msac else count - cost * self.tie
        return inl, count, cost, key


def _merge_pool(
    pool: tuple[np.ndarray | None, BoolArray, FloatArray, IntArray],
    batch: tuple[np.ndarray, BoolArray, FloatArray, IntArray],
    cap: int,
    overlap: float,
) -> tuple[np.ndarray, BoolArray, FloatArray, IntArray]:
    """Keep the ``cap`` best hypotheses with mutually different consensus sets.

    The batch's ``cap`` best are merged with the pool; a candidate is dropped when its Jaccard
    overlap with a better kept one is ``>= overlap``, so near-copies of the leading hypothesis
    do not crowd out a genuinely different one.
    """
    p_par, p_inl, p_key, p_cnt = pool
    b_par, b_inl, b_key, b_cnt = batch
    top = min(cap, b_key.shape[0])
    sel = np.argpartition(-b_key, top - 1)[:top] if top < b_key.shape[0] else np.arange(top)
    par = b_par[sel] if p_par is None else np.concatenate([p_par, b_par[sel]])
    inl = np.concatenate([p_inl, b_inl[sel]])
    key = np.concatenate([p_key, b_key[sel]])
    cnt = np.concatenate([p_cnt, b_cnt[sel]])
    order = np.argsort(-key, kind="stable")
    par, inl, key, cnt = par[order], inl[order], key[order], cnt[order]
    f = inl.astype(np.float32)
    inter = f @ f.T
    union = cnt[:, None] + cnt[None, :] - inter
    similar = inter >= overlap * np.maximum(union, 1)
    keep: list[int] = []
    for j in range(key.shape[0]):
        if not any(similar[i, j] for i in keep):
            keep.append(j)
            if len(keep) >= cap:
                break
    kk = np.asarray(keep, dtype=np.intp)
    return par[kk], inl[kk], key[kk], cnt[kk]


def _check_positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {name}={value!r}")
    return int(value)


def ransac(
    data: Any,
    model: RansacModel,
    threshold: float,
    *,
    confidence: float = 0.99,
    inlier_ratio: float | None = None,
    min_consensus: int | None = None,
    max_trials: int | None = None,
    seed: int | np.random.Generator | None = None,
    scoring: Literal["ransac", "msac"] = "ransac",
    local_optimization: bool = True,
    quality: ArrayLike | None = None,
    spread: ArrayLike | None = None,
    min_separation: float | None = None,
    sampler: Sampler | Literal["exhaustive"] | None = None,
    batch_size: int | None = None,
    preview: int | None = None,
    preview_min_inliers: int | None = None,
    min_inliers: int | None = None,
    n_alternatives: int = 3,
    alternative_overlap: float = 0.5,
    lo_iterations: int = 5,
    final_iterations: int = 10,
) -> RansacResult:
    """Fit ``model`` to ``data`` containing gross errors by random sample consensus.

    Parameters
    ----------
    data : model-specific
        ``len(data)`` is the number of data ``m``.
    model : RansacModel
        See :class:`RansacModel`.
    threshold : float
        Error tolerance (paper Section II.A), same units as ``model.residuals``; a datum with
        residual ``<= threshold`` is compatible with the model.
    confidence : float, optional
        Desired probability ``z`` of drawing at least one error-free subset (default 0.99).
    inlier_ratio : float, optional
        A-priori ``w``. If given, the trial count is fixed by it (no adaptation) and the default
        ``min_consensus`` is :func:`~georeg.robust.theory.consensus_threshold` ``(m, n, w)`` =
        ``min(m, max(n + 5, ceil(w m)))`` (Section II.C). If None, ``w`` is estimated from the
        best consensus so far.
    min_consensus : int, optional
        ``t``: stop as soon as a consensus of ``t`` or more is found. None and no
        ``inlier_ratio``: no early stop on consensus size.
    max_trials : int, optional
        Cap on subsets drawn (default 10000).
    seed : int or numpy.random.Generator, optional
        Seed of all random choices.
    scoring : {"ransac", "msac"}, optional
        Hypothesis score (module docstring).
    local_optimization : bool, optional
        LO-RANSAC: whenever a new best hypothesis appears, iterate least squares on its inliers
        and re-selection of inliers (at most ``lo_iterations`` times) and keep the result if it
        scores better (default True).
    quality : (m,) array_like, optional
        Per-datum quality (higher is better): sample with PROSAC, with ``T_N = max_trials`` so
        that sampling is uniform by the time the trial cap is reached.
    spread : (m, d) array_like, optional
        Per-datum coordinates: draw spatially spread samples (Section IV.A step 1); combined
        with PROSAC when ``quality`` is also given.
    min_separation : float, optional
        Minimum member distance for spread samples (default 10 % of the extent's diagonal).
    sampler : Sampler or "exhaustive", optional
        Explicit sampler (overrides ``quality``/``spread``, which must then be None);
        ``"exhaustive"`` tries every ``n``-subset once in lexicographic order (``confidence``
        is then ignored; ``min_consensus`` and ``max_trials`` still stop early).
    batch_size : int, optional
        Subsets per batch. Default: starts at 8 and doubles up to 256, so easy problems stop
        after few trials and hard ones amortise the per-batch overhead.
    preview : int, optional
        ``d`` of the T(d,d) pre-test (Chum & Matas 2002): each batch's hypotheses are first
        scored on ``d`` random data and only those compatible with all ``d`` are scored fully.
        The ``d`` data are shared by the batch. Default None (no pre-test).
    preview_min_inliers : int, optional
        Relaxes the pre-test to T(d, j): a hypothesis passes with ``j`` or more compatible
        data among the ``d`` (default ``j = d``). At low inlier ratios T(d, d) rejects most
        good hypotheses while a small ``j`` still rejects almost every wrong one.
    min_inliers : int, optional
        Smallest final consensus counted as success (default ``sample_size + 1``).
    n_alternatives : int, optional
        How many alternative hypotheses to report (default 3; 0 disables).
    alternative_overlap : float, optional
        Maximum Jaccard overlap of an alternative's consensus with the winner's and with the
        other alternatives' (default 0.5).
    lo_iterations, final_iterations : int, optional
        Iteration caps of local optimisation and of the final refit/extension.

    Returns
    -------
    RansacResult
        ``success`` is False (and ``reason`` says why) when no consensus of ``min_inliers``
        was found; the function does not raise for that.

    Raises
    ------
    InputError
        On invalid parameters (names the parameter and value) or data rejected by the model.
    """
    # ---- validation -------------------------------------------------------------------------
    n = _check_positive_int("model.sample_size", getattr(model, "sample_size", None))
    validate = getattr(model, "validate_data", None)
    if validate is not None:
        data = validate(data)
    m = len(data)
    threshold = float(threshold)
    if not (threshold > 0.0 and math.isfinite(threshold)):
        raise InputError(f"threshold must be a positive finite number, got {threshold!r}")
    if not (0.0 < confidence < 1.0):
        raise InputError(f"confidence must be strictly between 0 and 1, got {confidence!r}")
    if inlier_ratio is not None and not (0.0 < inlier_ratio <= 1.0):
        raise InputError(f"inlier_ratio must be in (0, 1], got {inlier_ratio!r}")
    if scoring not in ("ransac", "msac"):
        raise InputError(f"scoring must be 'ransac' or 'msac', got {scoring!r}")
    max_trials = 10_000 if max_trials is None else _check_positive_int("max_trials", max_trials)
    if min_consensus is not None:
        min_consensus = _check_positive_int("min_consensus", min_consensus)
    if batch_size is not None:
        batch_size = _check_positive_int("batch_size", batch_size)
    if preview is not None:
        preview = _check_positive_int("preview", preview)
    min_inliers = (
        n + 1 if min_inliers is None else _check_positive_int("min_inliers", min_inliers, 0)
    )
    n_alternatives = _check_positive_int("n_alternatives", n_alternatives, 0)
    if not (0.0 <= alternative_overlap <= 1.0):
        raise InputError(f"alternative_overlap must be in [0, 1], got {alternative_overlap!r}")
    lo_iterations = _check_positive_int("lo_iterations", lo_iterations, 0)
    final_iterations = _check_positive_int("final_iterations", final_iterations, 0)

    def failure(reason: str, trials: int = 0, hypotheses: int = 0) -> RansacResult:
        return RansacResult(
            params=None,
            inliers=np.zeros(m, dtype=bool),
            n_inliers=0,
            trials=trials,
            hypotheses=hypotheses,
            score=math.inf if scoring == "msac" else 0.0,
            success=False,
            reason=reason,
            stopped_by="",
            min_consensus=min_consensus,
        )

    if m < n:
        return failure(f"only {m} data, but the model needs {n} to instantiate")

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if sampler is not None:
        if quality is not None or spread is not None:
            raise InputError("give either sampler or quality/spread, not both")
        if isinstance(sampler, str):
            if sampler != "exhaustive":
                raise InputError(f"sampler must be a Sampler or 'exhaustive', got {sampler!r}")
            sampler = ExhaustiveSampler(m, n)
        elif sampler.m != m or sampler.n != n:
            raise InputError(f"sampler draws {sampler.n} of {sampler.m} data, need {n} of {m}")
        the_sampler: Sampler = sampler
    else:
        # PROSAC's T_N = max_trials: sampling has become uniform by the time the cap is hit.
        the_sampler = make_sampler(
            m,
            n,
            rng,
            quality=quality,
            spread=spread,
            min_separation=min_separation,
            t_n=float(max_trials),
        )
    exhaustive = isinstance(the_sampler, ExhaustiveSampler)
    n_subsets = math.comb(m, n)
    if exhaustive:
        # Trying every subset is deterministic: the confidence-based count does not apply.
        max_trials = min(max_trials, n_subsets)

    if min_consensus is None and inlier_ratio is not None:
        min_consensus = consensus_threshold(m, n, inlier_ratio)
    fixed_budget = (
        trials_for_confidence(inlier_ratio, n, confidence) if inlier_ratio is not None else None
    )

    scorer = _Scorer(threshold, m, scoring)
    degenerate = getattr(model, "is_degenerate_sample", None)

    # ---- best-so-far state ------------------------------------------------------------------
    best_params: np.ndarray | None = None
    best_inl = np.zeros(m, dtype=bool)
    best_count = 0
    best_key = -math.inf
    # Pool of the top hypotheses for alternatives: parameters, inlier masks, keys, counts.
    pool_cap = 4 * n_alternatives + 4 if n_alternatives else 0
    pool_params: np.ndarray | None = None
    pool_inl = np.zeros((0, m), dtype=bool)
    pool_key = np.zeros(0)
    pool_count = np.zeros(0, dtype=np.intp)

    def score_one(p: np.ndarray) -> tuple[BoolArray, int, float, float]:
        inl, count, cost, key = scorer(np.asarray(model.residuals(p[None], data)))
        return inl[0], int(count[0]), float(cost[0]), float(key[0])

    def local_optimize(
        p: np.ndarray, inl: BoolArray, key: float
    ) -> tuple[np.ndarray, BoolArray, float]:
        for _ in range(lo_iterations):
            q = model.fit(data, inl, init=p)
            if q is None:
                break
            q = np.asarray(q, dtype=np.float64)
            q_inl, _, _, q_key = score_one(q)
            if not q_key > key:
                break
            same = np.array_equal(q_inl, inl)
            p, inl, key = q, q_inl, q_key
            if same:
                break
        return p, inl, key

    trials = 0
    hypotheses = 0
    stopped_by = "max_trials"
    next_batch = 8
    while True:
        budget: int | float = max_trials
        if exhaustive:
            pass
        elif fixed_budget is not None:
            budget = min(budget, fixed_budget)
        elif best_count > 0:
            budget = min(budget, trials_for_confidence(best_count / m, n, confidence))
        if min_consensus is not None and best_count >= min_consensus:
            stopped_by = "consensus"
            break
        if trials >= budget:
            if exhaustive and trials >= n_subsets:
                stopped_by = "exhausted"
            else:
                stopped_by = "max_trials" if budget == max_trials else "confidence"
            break
        k = min(int(budget) - trials, batch_size or next_batch)
        next_batch = min(2 * next_batch, 256)
        samples = np.asarray(the_sampler.draw(k), dtype=np.intp)
        if samples.shape[0] == 0:
            stopped_by = "exhausted"
            break
        trials += samples.shape[0]
        if degenerate is not None:
            samples = samples[~np.asarray(degenerate(data, samples), dtype=bool)]
            if samples.shape[0] == 0:
                continue
        params, _owner = model.fit_minimal(data, samples)
        params = np.asarray(params, dtype=np.float64)
        h = params.shape[0]
        hypotheses += h
        if h == 0:
            continue
        if preview is not None and preview < m:
            idx = rng.choice(m, size=preview, replace=False)
            r_pre = np.asarray(model.residuals(params, data, idx))
            need = preview if preview_min_inliers is None else min(preview_min_inliers, preview)
            passed = np.sum(np.isfinite(r_pre) & (r_pre <= threshold), axis=1) >= need
            params = params[passed]
            if params.shape[0] == 0:
                continue
        inl, count, _cost, key = scorer(np.asarray(model.residuals(params, data)))

        if pool_cap:
            pool_params, pool_inl, pool_key, pool_count = _merge_pool(
                (pool_params, pool_inl, pool_key, pool_count),
                (params, inl, key, count),
                pool_cap,
                alternative_overlap,
            )

        i = int(np.argmax(key))
        if key[i] > best_key:
            p, p_inl, p_key = params[i], inl[i], float(key[i])
            if local_optimization:
                p, p_inl, p_key = local_optimize(p, p_inl, p_key)
            best_params, best_inl, best_key = p, p_inl, p_key
            best_count = int(p_inl.sum())

    if best_params is None:
        return failure(
            f"no model could be instantiated from {trials} subsets (all degenerate?)",
            trials,
            hypotheses,
        )

    # ---- final least squares on the consensus, extended until stable (Section II) ------------
    params_f, inl_f = best_params, best_inl
    q = model.fit(data, inl_f, init=params_f) if inl_f.sum() >= n else None
    if q is not None:
        q = np.asarray(q, dtype=np.float64)
        q_inl, q_count, _, _ = score_one(q)
        # Accept the smoothed model unless it lost most of the consensus (a broken refit).
        if q_count >= min(best_count, max(n, best_count // 2)):
            params_f, inl_f = q, q_inl
            for _ in range(final_iterations):
                q = model.fit(data, inl_f, init=params_f)
                if q is None:
                    break
                q = np.asarray(q, dtype=np.float64)
                q_inl, q_count, _, _ = score_one(q)
                if q_count < int(inl_f.sum()):
                    break
                same = np.array_equal(q_inl, inl_f)
                params_f, inl_f = q, q_inl
                if same:
                    break
    _, n_final, cost_final, _ = score_one(params_f)
    score = cost_final if scoring == "msac" else float(n_final)

    # ---- alternatives: best hypotheses with substantially different consensus sets ---------
    alternatives: list[tuple[np.ndarray, int]] = []
    if pool_cap and pool_params is not None and pool_key.size:
        chosen = [inl_f]
        for j in range(pool_key.size):
            cand = pool_inl[j]
            if pool_count[j] == 0:
                continue
            overlaps = [
                np.logical_and(cand, c).sum() / max(1, np.logical_or(cand, c).sum()) for c in chosen
            ]
            if max(overlaps) < alternative_overlap:
                alternatives.append((pool_params[j].copy(), int(pool_count[j])))
                chosen.append(cand)
                if len(alternatives) >= n_alternatives:
                    break

    how = {
        "consensus": f"consensus reached t={min_consensus}",
        "confidence": f"confidence {confidence} reached",
        "max_trials": f"trial cap max_trials={max_trials} reached",
        "exhausted": "all subsets tried",
    }[stopped_by]
    success = n_final >= min_inliers
    if success:
        reason = f"{how} after {trials} subsets; consensus of {n_final} of {m} data"
    else:
        reason = (
            f"largest consensus has {n_final} of {m} data, fewer than min_inliers={min_inliers} "
            f"({how} after {trials} subsets)"
        )
    return RansacResult(
        params=params_f,
        inliers=inl_f,
        n_inliers=int(n_final),
        trials=trials,
        hypotheses=hypotheses,
        score=float(score),
        success=bool(success),
        reason=reason,
        alternatives=alternatives,
        stopped_by=stopped_by,
        min_consensus=min_consensus,
    )
