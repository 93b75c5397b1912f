"""The RANSAC paradigm (Fischler & Bolles 1980, Section II), model-agnostic and batched.

The engine draws minimal subsets in batches, instantiates every hypothesis of a batch at once,
scores all hypotheses on all data with one residual call, keeps the best, and stops when the
consensus reaches the threshold ``t`` or when enough subsets have been drawn for the requested
confidence (Section II.B). It then refits on the consensus and extends it until stable (the
paper's second improvement). With local optimisation (the default) that refit happens during
the search: hypotheses are compared by the key of their refined model, a least-squares fit of
exactly the consensus it selects, and the stopping rule's ``w`` comes from that consensus.
The engine knows nothing about what the data or the parameters mean: see :class:`RansacModel`
for the contract a model must fulfil.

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
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._options import merge_options
from ..errors import InputError
from .samplers import ExhaustiveSampler, Sampler, make_sampler
from .theory import consensus_threshold, trials_for_confidence

__all__ = ["RansacModel", "RansacOptions", "RansacResult", "ransac"]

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
    - ``deleted_residuals(params, data, inliers) -> (m,) float``: for ``params`` the
      least-squares fit of exactly ``inliers``, the residual of every member against the fit
      of the other members (first order suffices; non-members: any value), in the units of
      :meth:`residuals`. Local optimisation then drops members the others do not predict
      (:func:`_local_optimize`): a least-squares fit pulls towards a gross error it includes,
      which can then sit inside its own gate.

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
    fixed_point : bool
        Whether ``params`` is the least-squares fit (``model.fit``) of exactly ``inliers``.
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
    fixed_point: bool = False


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


@dataclass(frozen=True)
class RansacOptions:
    """Settings of :func:`ransac`; every field is also accepted by :func:`ransac` as a keyword
    shortcut (``ransac(data, model, 0.8, seed=0, max_trials=500)``).

    Attributes
    ----------
    confidence : float
        Desired probability ``z`` of drawing at least one error-free subset (default 0.99).
    inlier_ratio : float, optional
        A-priori ``w``. If given, the trial count is fixed by it (no adaptation) and the default
        ``min_consensus`` is :func:`~georeg.robust.theory.consensus_threshold` ``(m, n, w)`` =
        ``min(m, max(n + 5, ceil(w m)))`` (Section II.C). If None, ``w`` is estimated from the
        best consensus so far.
    min_consensus : int, optional
        ``t``, a number of data: stop as soon as a consensus of ``t`` or more is found. None
        and no ``inlier_ratio``: no early stop on consensus size.
    max_trials : int, optional
        Cap on subsets drawn (default 10000).
    seed : int or numpy.random.Generator, optional
        Seed of all random choices.
    scoring : {"ransac", "msac"}
        Hypothesis score (module docstring).
    local_optimization : bool
        LO-RANSAC (default True): a hypothesis is refined by least squares on its consensus and
        re-selection of the consensus, repeated until the set is stable (at most
        ``lo_iterations`` fits), then cleared of members the others do not predict when the
        model has ``deleted_residuals`` (see :class:`RansacModel`). Hypotheses are ranked by
        the key of their refined model; which ones are refined is ``lo_candidates``.
    lo_candidates : {"best", "all"}
        ``"best"`` (default): the batch's hypothesis with the best key, when that key beats the
        best refined key so far (the classic LO-RANSAC rule, right when a hypothesis scores
        like its refit). ``"all"``: every hypothesis whose consensus has ``min_inliers``
        members; for models whose residuals carry the hypothesis's own uncertainty, where a
        hypothesis's key says little about its refit's (:func:`_score_batch`).
    min_separation : float, optional
        Minimum member distance for spread samples, in the units of ``spread`` (default 10 %
        of the extent's diagonal).
    batch_size : int, optional
        Subsets per batch. Default: starts at 8 and doubles up to 256, so easy problems stop
        after few trials and hard ones amortise the per-batch overhead.
    preview : int, optional
        ``d`` of the T(d,d) pre-test (Chum & Matas 2002), a number of data: each batch's
        hypotheses are first scored on ``d`` random data and only those compatible with all
        ``d`` are scored fully. The ``d`` data are shared by the batch. Default None (no
        pre-test).
    preview_min_inliers : int, optional
        Relaxes the pre-test to T(d, j): a hypothesis passes with ``j`` or more compatible
        data among the ``d`` (default ``j = d``). At low inlier ratios T(d, d) rejects most
        good hypotheses while a small ``j`` still rejects almost every wrong one.
    min_inliers : int, optional
        Smallest final consensus (number of data) counted as success (default
        ``sample_size + 1``).
    n_alternatives : int
        How many alternative hypotheses to report (default 3; 0 disables).
    alternative_overlap : float
        Maximum Jaccard overlap (a fraction in [0, 1]) of an alternative's consensus with the
        winner's and with the other alternatives' (default 0.5).
    lo_iterations, final_iterations : int
        Caps on the least-squares fits of one local optimisation's fixed point (default 10; a
        set that has not settled by then keeps its last refit) and of the final
        refit/extension (default 10).
    """

    confidence: float = 0.99
    inlier_ratio: float | None = None
    min_consensus: int | None = None
    max_trials: int | None = None
    seed: int | np.random.Generator | None = None
    scoring: Literal["ransac", "msac"] = "ransac"
    local_optimization: bool = True
    lo_candidates: Literal["best", "all"] = "best"
    min_separation: float | None = None
    batch_size: int | None = None
    preview: int | None = None
    preview_min_inliers: int | None = None
    min_inliers: int | None = None
    n_alternatives: int = 3
    alternative_overlap: float = 0.5
    lo_iterations: int = 10
    final_iterations: int = 10


@dataclass(frozen=True)
class _Limits:
    """The integer settings of one call, checked and with their defaults resolved."""

    max_trials: int
    min_consensus: int | None
    batch_size: int | None
    preview: int | None
    min_inliers: int
    n_alternatives: int
    lo_iterations: int
    final_iterations: int


def _checked(opt: RansacOptions, threshold: float, n: int) -> tuple[float, _Limits]:
    """Validate the threshold and the options (InputError naming the first bad one)."""
    threshold = float(threshold)
    if not (threshold > 0.0 and math.isfinite(threshold)):
        raise InputError(f"threshold must be a positive finite number, got {threshold!r}")
    if not (0.0 < opt.confidence < 1.0):
        raise InputError(f"confidence must be strictly between 0 and 1, got {opt.confidence!r}")
    if opt.inlier_ratio is not None and not (0.0 < opt.inlier_ratio <= 1.0):
        raise InputError(f"inlier_ratio must be in (0, 1], got {opt.inlier_ratio!r}")
    if opt.scoring not in ("ransac", "msac"):
        raise InputError(f"scoring must be 'ransac' or 'msac', got {opt.scoring!r}")
    if opt.lo_candidates not in ("best", "all"):
        raise InputError(f"lo_candidates must be 'best' or 'all', got {opt.lo_candidates!r}")
    max_trials = (
        10_000 if opt.max_trials is None else _check_positive_int("max_trials", opt.max_trials)
    )
    min_consensus = opt.min_consensus
    if min_consensus is not None:
        min_consensus = _check_positive_int("min_consensus", min_consensus)
    batch_size = opt.batch_size
    if batch_size is not None:
        batch_size = _check_positive_int("batch_size", batch_size)
    preview = opt.preview
    if preview is not None:
        preview = _check_positive_int("preview", preview)
    min_inliers = (
        n + 1 if opt.min_inliers is None else _check_positive_int("min_inliers", opt.min_inliers, 0)
    )
    n_alternatives = _check_positive_int("n_alternatives", opt.n_alternatives, 0)
    if not (0.0 <= opt.alternative_overlap <= 1.0):
        raise InputError(f"alternative_overlap must be in [0, 1], got {opt.alternative_overlap!r}")
    lo_iterations = _check_positive_int("lo_iterations", opt.lo_iterations, 0)
    final_iterations = _check_positive_int("final_iterations", opt.final_iterations, 0)
    return threshold, _Limits(
        max_trials,
        min_consensus,
        batch_size,
        preview,
        min_inliers,
        n_alternatives,
        lo_iterations,
        final_iterations,
    )


def _failure(
    m: int, opt: RansacOptions, lim: _Limits, reason: str, trials: int = 0, hypotheses: int = 0
) -> RansacResult:
    """The result of a search that found no model at all."""
    return RansacResult(
        params=None,
        inliers=np.zeros(m, dtype=bool),
        n_inliers=0,
        trials=trials,
        hypotheses=hypotheses,
        score=math.inf if opt.scoring == "msac" else 0.0,
        success=False,
        reason=reason,
        stopped_by="",
        min_consensus=lim.min_consensus,
    )


def _choose_sampler(
    sampler: Sampler | Literal["exhaustive"] | None,
    quality: ArrayLike | None,
    spread: ArrayLike | None,
    opt: RansacOptions,
    max_trials: int,
    size: tuple[int, int],
    rng: np.random.Generator,
) -> Sampler:
    """The caller's sampler (checked against ``size`` = (m, n)), or one made from quality/spread."""
    m, n = size
    if sampler is not None:
        if quality is not None or spread is not None:
            raise InputError("give either sampler or quality/spread, not both")
        if isinstance(sampler, str):
            if sampler != "exhaustive":
                raise InputError(f"sampler must be a Sampler or 'exhaustive', got {sampler!r}")
            return ExhaustiveSampler(m, n)
        if sampler.m != m or sampler.n != n:
            raise InputError(f"sampler draws {sampler.n} of {sampler.m} data, need {n} of {m}")
        return sampler
    # PROSAC's T_N = max_trials: sampling has become uniform by the time the cap is hit.
    return make_sampler(
        m,
        n,
        rng,
        quality=quality,
        spread=spread,
        min_separation=opt.min_separation,
        t_n=float(max_trials),
    )


@dataclass(frozen=True)
class _Run:
    """The fixed inputs of one search: data, model, checked settings, sampler and budgets."""

    data: Any
    model: RansacModel
    n: int
    m: int
    threshold: float
    opt: RansacOptions
    lim: _Limits
    rng: np.random.Generator
    sampler: Sampler
    scorer: _Scorer
    degenerate: Any
    n_subsets: int
    fixed_budget: int | float | None

    @property
    def exhaustive(self) -> bool:
        """Whether every subset is tried once (the confidence-based count does not apply)."""
        return isinstance(self.sampler, ExhaustiveSampler)

    @property
    def pool_cap(self) -> int:
        """How many runners-up to keep so that ``n_alternatives`` distinct ones survive."""
        return 4 * self.lim.n_alternatives + 4 if self.lim.n_alternatives else 0

    def score_one(self, p: np.ndarray) -> tuple[BoolArray, int, float, float]:
        """Inlier mask, count, cost and key of the single hypothesis ``p``."""
        inl, count, cost, key = self.scorer(np.asarray(self.model.residuals(p[None], self.data)))
        return inl[0], int(count[0]), float(cost[0]), float(key[0])


#: A refitted model, the consensus it selects and its key.
_Refit = tuple[np.ndarray, BoolArray, float]


@dataclass
class _Search:
    """What the search has found so far: the best hypothesis, the runners-up, the counters."""

    best_inl: BoolArray
    pool: tuple[np.ndarray | None, BoolArray, FloatArray, IntArray]
    best_params: np.ndarray | None = None
    best_count: int = 0
    best_key: float = -math.inf
    trials: int = 0
    hypotheses: int = 0
    refined: set[bytes] = field(default_factory=set)  # consensus sets of refined hypotheses
    best_settled: bool = False  # best_params is the least-squares fit of exactly best_inl


def _budget(run: _Run, st: _Search) -> int | float:
    """Subsets to draw in all: the cap, lowered by the a-priori or the adaptive confidence count."""
    budget: int | float = run.lim.max_trials
    if run.exhaustive:
        pass
    elif run.fixed_budget is not None:
        budget = min(budget, run.fixed_budget)
    elif st.best_count > 0:
        budget = min(
            budget, trials_for_confidence(st.best_count / run.m, run.n, run.opt.confidence)
        )
    return budget


def _stop_reason(run: _Run, st: _Search, budget: int | float) -> str | None:
    """Why the search stops now (``stopped_by``), or None to draw another batch."""
    if run.lim.min_consensus is not None and st.best_count >= run.lim.min_consensus:
        return "consensus"
    if st.trials >= budget:
        if run.exhaustive and st.trials >= run.n_subsets:
            return "exhausted"
        return "max_trials" if budget == run.lim.max_trials else "confidence"
    return None


def _preview(run: _Run, params: np.ndarray) -> np.ndarray:
    """The hypotheses that pass the T(d, j) pre-test on ``d`` random data shared by the batch."""
    preview = run.lim.preview
    assert preview is not None
    idx = run.rng.choice(run.m, size=preview, replace=False)
    r_pre = np.asarray(run.model.residuals(params, run.data, idx))
    j = run.opt.preview_min_inliers
    need = preview if j is None else min(j, preview)
    passed = np.sum(np.isfinite(r_pre) & (r_pre <= run.threshold), axis=1) >= need
    return params[passed]


def _hypotheses(run: _Run, st: _Search, k: int) -> np.ndarray | None:
    """Draw ``k`` subsets and instantiate their models (None: the sampler is exhausted).

    Degenerate subsets count as trials; the returned batch may be empty.
    """
    samples = np.asarray(run.sampler.draw(k), dtype=np.intp)
    if samples.shape[0] == 0:
        return None
    st.trials += samples.shape[0]
    if run.degenerate is not None:
        samples = samples[~np.asarray(run.degenerate(run.data, samples), dtype=bool)]
        if samples.shape[0] == 0:
            return np.zeros(0)
    params, _owner = run.model.fit_minimal(run.data, samples)
    params = np.asarray(params, dtype=np.float64)
    h = params.shape[0]
    st.hypotheses += h
    if h == 0:
        return params
    if run.lim.preview is not None and run.lim.preview < run.m:
        params = _preview(run, params)
    return params


def _refit(run: _Run, p: np.ndarray, inl: BoolArray) -> _Refit | None:
    """Least squares on ``inl`` from ``p``, with the consensus and key it gives (None: failed).

    Nothing is cached by set: with an ambiguous geometry (the two-fold ambiguity of
    near-planar landmarks) the least squares of one set has several minima, and which one a
    fit reaches depends on where it starts.
    """
    q = run.model.fit(run.data, inl, init=p)
    if q is None:
        return None
    q = np.asarray(q, dtype=np.float64)
    q_inl, _, _, q_key = run.score_one(q)
    return q, q_inl, q_key


def _fixed_point(
    run: _Run, p: np.ndarray, inl: BoolArray, first: _Refit | None = None
) -> tuple[_Refit | None, bool]:
    """Least squares on a consensus and re-selection of it, repeated until the set is stable.

    Returns the last refit (the model, the consensus it selects and its key; None when the
    first refit fails) and whether it is a fixed point: the least-squares fit of exactly the
    set it selects. Fixed points are scored under the same rules and can be compared. A refit
    is taken even when it scores worse than the model it started from: that model's residuals
    may carry its own uncertainty (a vague minimal-sample model has wide gates, and a loose
    consensus inside them scores better than the sharper refit of the same data), so a "keep
    the refit only if it scores better" rule would keep exactly the vague models that admit
    gross errors. ``first``, when given, is the refit of ``inl`` already made.
    """
    out: _Refit | None = None
    for _ in range(run.lim.lo_iterations):
        if int(inl.sum()) < run.n:
            break
        r, first = (first, None) if first is not None else (_refit(run, p, inl), None)
        if r is None:
            break
        out = r
        p, q_inl, _ = r
        if np.array_equal(q_inl, inl):
            return out, True
        inl = q_inl
    return out, False


def _local_optimize(
    run: _Run, p: np.ndarray, inl: BoolArray, first: _Refit | None = None
) -> tuple[_Refit | None, bool]:
    """LO-RANSAC: the fixed point of a hypothesis's consensus, cleared of masked gross errors.

    A least-squares fit absorbs part of a gross error it includes, so a gross error can sit
    inside the gate of a fit it has pulled towards itself, and the fixed point keeps it
    (several gross errors displaced alike, as a repetitive pattern causes, do so easily).
    When the model provides ``deleted_residuals`` (each member's residual against the fit of
    the other members, the same gate test a non-member gets), the member furthest outside the
    gate is dropped and the fixed point recomputed from the rest; the move is kept only when the
    new fixed point scores better, so the loop ends (the key rises strictly, among finitely
    many sets) and never trades a better consensus for a worse one.

    It runs from every fixed point, not only from a new best: several gross errors displaced
    alike mask each other (dropping one lets the fit pull it back), and the clean set is then
    often reached from a worse-scoring fixed point that holds fewer of them.

    ``first`` is as for :func:`_fixed_point`.

    Returns
    -------
    (params, inliers, key) or None
        None when the hypothesis cannot be refitted at all.
    settled : bool
        Whether it is a fixed point (``params`` the fit of exactly ``inliers``).
    """
    out, settled = _fixed_point(run, p, inl, first)
    deleted = getattr(run.model, "deleted_residuals", None)
    # Deleted residuals need the fit of exactly the set tested: only a fixed point is pruned.
    while out is not None and settled and deleted is not None:
        p, inl, key = out
        if int(inl.sum()) <= run.n:
            break
        d = np.where(inl, np.asarray(deleted(p, run.data, inl), dtype=float), -np.inf)
        j = int(np.argmax(d))
        if not d[j] > run.threshold:
            break
        trial = inl.copy()
        trial[j] = False
        cand, cand_settled = _fixed_point(run, p, trial)
        if cand is None or not cand[2] > key:
            break
        out, settled = cand, cand_settled
    return out, settled


def _set_best(
    st: _Search, p: np.ndarray, inl: BoolArray, key: float, settled: bool = False
) -> None:
    """Make ``p`` (consensus ``inl``, key ``key``; ``settled``: a fixed point) the best model."""
    st.best_params, st.best_inl, st.best_key = p, inl, key
    st.best_count = int(inl.sum())
    st.best_settled = settled


def _score_batch(run: _Run, st: _Search, params: np.ndarray) -> None:
    """Score a batch on all data, add it to the runners-up and keep its best if it is a new best.

    With local optimisation the best is the best *refined* model (:func:`_local_optimize`),
    and a hypothesis replaces it when its refined key is higher. With ``lo_candidates="all"``
    every hypothesis whose consensus could make a success (``min_inliers`` members) is refined:
    when the residuals carry the hypothesis's own uncertainty, its key is no guide to its
    refit's in either direction. A vague minimal-sample model's wide gates hold gross errors
    and score well, then refine to a contaminated set; a correct but imprecise one can score
    worse than that set and still refine to the right one. Refining only the batch's top
    hypothesis, or only those whose own key beats the best refined key, then returns the
    contaminated set. A hypothesis whose consensus is a set already refined is not refined
    again: it selects the same data, so it is the same pose to within the ellipses (a
    near-planar set's second least-squares minimum is what :func:`georeg.resect` reports as an
    alternative).
    """
    inl, count, _cost, key = run.scorer(np.asarray(run.model.residuals(params, run.data)))
    if run.pool_cap:
        st.pool = _merge_pool(
            st.pool, (params, inl, key, count), run.pool_cap, run.opt.alternative_overlap
        )
    order = np.argsort(-key, kind="stable")
    if not run.opt.local_optimization:
        if key[order[0]] > st.best_key:
            _set_best(st, params[order[0]], inl[order[0]], float(key[order[0]]))
        return
    floor = max(run.n, run.lim.min_inliers)
    small = order[count[order] < floor]
    if small.size and st.best_count < floor and key[small[0]] > st.best_key:
        # Nothing to refine into a success: the best such hypothesis stands in only while no
        # refinable one has been found (and names the failure then).
        _set_best(st, params[small[0]], inl[small[0]], float(key[small[0]]))
    if run.opt.lo_candidates == "all":
        candidates = order[count[order] >= floor]
    elif count[order[0]] >= floor and key[order[0]] > st.best_key:
        candidates = order[:1]
    else:
        return
    for i in candidates:
        tag = np.packbits(inl[i]).tobytes()
        if tag in st.refined:
            continue
        st.refined.add(tag)
        start, first = params[i], None
        if st.best_settled and st.best_params is not None and not np.any(inl[i] & ~st.best_inl):
            # A consensus inside the leading fixed point's: its least squares starts from the
            # leader's (the nearest estimate, a few steps away), and if it selects the leader's
            # set again its fixed point is the leader itself, nothing to compare.
            start = st.best_params
            first = _refit(run, start, inl[i])
            if first is not None and np.array_equal(first[1], st.best_inl):
                continue
        lo, settled = _local_optimize(run, start, inl[i], first)
        # A set the model cannot refit keeps its hypothesis and that hypothesis's key.
        p, p_inl, p_key = lo if lo is not None else (params[i], inl[i], float(key[i]))
        if p_key > st.best_key or st.best_count < floor <= int(p_inl.sum()):
            _set_best(st, p, p_inl, p_key, settled and lo is not None)


def _search(run: _Run) -> tuple[_Search, str]:
    """Draw batches of subsets until a stopping rule holds; the findings and ``stopped_by``."""
    m = run.m
    st = _Search(
        best_inl=np.zeros(m, dtype=bool),
        pool=(None, np.zeros((0, m), dtype=bool), np.zeros(0), np.zeros(0, dtype=np.intp)),
    )
    next_batch = 8
    while True:
        budget = _budget(run, st)
        stop = _stop_reason(run, st, budget)
        if stop is not None:
            return st, stop
        k = min(int(budget) - st.trials, run.lim.batch_size or next_batch)
        next_batch = min(2 * next_batch, 256)
        params = _hypotheses(run, st, k)
        if params is None:
            return st, "exhausted"
        if params.shape[0] == 0:
            continue
        _score_batch(run, st, params)


def _final_refit(run: _Run, st: _Search) -> tuple[np.ndarray, BoolArray, bool]:
    """Least squares on the best consensus, extended until stable (Section II).

    Returns the model, its consensus, and whether the model is the least-squares fit of
    exactly that consensus (a fixed point). This runs even after local optimisation: its fits
    start at the previous fit of the same set, so they finish an iteration that a fit from a
    distant start left unconverged (slow valleys of a weak geometry, e.g. landmarks on one
    circle), which a stable set alone does not reveal.
    """
    assert st.best_params is not None
    params_f, inl_f = st.best_params, st.best_inl
    n, best_count = run.n, st.best_count
    r = _refit(run, params_f, inl_f) if inl_f.sum() >= n else None
    if r is None:
        return params_f, inl_f, False
    q, q_inl, _ = r
    # Accept the smoothed model unless it lost most of the consensus (a broken refit).
    if int(q_inl.sum()) < min(best_count, max(n, best_count // 2)):
        return params_f, inl_f, False
    converged = np.array_equal(q_inl, inl_f)
    params_f, inl_f = q, q_inl
    for _ in range(0 if converged else run.lim.final_iterations):
        r = _refit(run, params_f, inl_f)
        if r is None or int(r[1].sum()) < int(inl_f.sum()):
            break
        q, q_inl, _ = r
        converged = np.array_equal(q_inl, inl_f)
        params_f, inl_f = q, q_inl
        if converged:
            break
    return params_f, inl_f, converged


def _pick_alternatives(run: _Run, st: _Search, inl_f: BoolArray) -> list[tuple[np.ndarray, int]]:
    """The best runners-up whose consensus sets differ substantially from the winner's."""
    alternatives: list[tuple[np.ndarray, int]] = []
    pool_params, pool_inl, pool_key, pool_count = st.pool
    if not (run.pool_cap and pool_params is not None and pool_key.size):
        return alternatives
    chosen = [inl_f]
    for j in range(pool_key.size):
        cand = pool_inl[j]
        if pool_count[j] == 0:
            continue
        overlaps = [
            np.logical_and(cand, c).sum() / max(1, np.logical_or(cand, c).sum()) for c in chosen
        ]
        if max(overlaps) < run.opt.alternative_overlap:
            alternatives.append((pool_params[j].copy(), int(pool_count[j])))
            chosen.append(cand)
            if len(alternatives) >= run.lim.n_alternatives:
                break
    return alternatives


def _reason(run: _Run, st: _Search, stopped_by: str, n_final: int) -> str:
    """How the search ended, or why its final consensus is too small."""
    how = {
        "consensus": f"consensus reached t={run.lim.min_consensus}",
        "confidence": f"confidence {run.opt.confidence} reached",
        "max_trials": f"trial cap max_trials={run.lim.max_trials} reached",
        "exhausted": "all subsets tried",
    }[stopped_by]
    if n_final >= run.lim.min_inliers:
        return f"{how} after {st.trials} subsets; consensus of {n_final} of {run.m} data"
    return (
        f"largest consensus has {n_final} of {run.m} data, fewer than "
        f"min_inliers={run.lim.min_inliers} ({how} after {st.trials} subsets)"
    )


def ransac(
    data: Any,
    model: RansacModel,
    threshold: float,
    *,
    quality: ArrayLike | None = None,
    spread: ArrayLike | None = None,
    sampler: Sampler | Literal["exhaustive"] | None = None,
    options: RansacOptions | None = None,
    **shortcuts: Any,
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
    quality : (m,) array_like, optional
        Per-datum quality (higher is better): sample with PROSAC, with ``T_N = max_trials`` so
        that sampling is uniform by the time the trial cap is reached.
    spread : (m, d) array_like, optional
        Per-datum coordinates: draw spatially spread samples (Section IV.A step 1); combined
        with PROSAC when ``quality`` is also given.
    sampler : Sampler or "exhaustive", optional
        Explicit sampler (overrides ``quality``/``spread``, which must then be None);
        ``"exhaustive"`` tries every ``n``-subset once in lexicographic order (``confidence``
        is then ignored; ``min_consensus`` and ``max_trials`` still stop early).
    options : RansacOptions, optional
        Confidence, stopping, scoring, sampling and refinement settings (default
        ``RansacOptions()``).
    **shortcuts
        Any field of :class:`RansacOptions` by keyword (``seed=0``, ``max_trials=500``, ...),
        applied over ``options``.

    Returns
    -------
    RansacResult
        ``success`` is False (and ``reason`` says why) when no consensus of ``min_inliers``
        was found; the function does not raise for that.

    Raises
    ------
    InputError
        On invalid parameters (names the parameter and value) or data rejected by the model.
    TypeError
        For a keyword that is not a field of :class:`RansacOptions`.
    """
    opt = merge_options(RansacOptions, options, shortcuts, "ransac")
    n = _check_positive_int("model.sample_size", getattr(model, "sample_size", None))
    validate = getattr(model, "validate_data", None)
    if validate is not None:
        data = validate(data)
    m = len(data)
    threshold, lim = _checked(opt, threshold, n)
    if m < n:
        return _failure(m, opt, lim, f"only {m} data, but the model needs {n} to instantiate")

    seed = opt.seed
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    the_sampler = _choose_sampler(sampler, quality, spread, opt, lim.max_trials, (m, n), rng)
    n_subsets = math.comb(m, n)
    if isinstance(the_sampler, ExhaustiveSampler):
        # Trying every subset is deterministic: the confidence-based count does not apply.
        lim = replace(lim, max_trials=min(lim.max_trials, n_subsets))
    if lim.min_consensus is None and opt.inlier_ratio is not None:
        lim = replace(lim, min_consensus=consensus_threshold(m, n, opt.inlier_ratio))
    w = opt.inlier_ratio
    run = _Run(
        data=data,
        model=model,
        n=n,
        m=m,
        threshold=threshold,
        opt=opt,
        lim=lim,
        rng=rng,
        sampler=the_sampler,
        scorer=_Scorer(threshold, m, opt.scoring),
        degenerate=getattr(model, "is_degenerate_sample", None),
        n_subsets=n_subsets,
        fixed_budget=trials_for_confidence(w, n, opt.confidence) if w is not None else None,
    )

    st, stopped_by = _search(run)
    if st.best_params is None:
        return _failure(
            m,
            opt,
            lim,
            f"no model could be instantiated from {st.trials} subsets (all degenerate?)",
            st.trials,
            st.hypotheses,
        )
    params_f, inl_f, converged = _final_refit(run, st)
    _, n_final, cost_final, _ = run.score_one(params_f)
    score = cost_final if opt.scoring == "msac" else float(n_final)
    return RansacResult(
        params=params_f,
        inliers=inl_f,
        n_inliers=int(n_final),
        trials=st.trials,
        hypotheses=st.hypotheses,
        score=float(score),
        success=bool(n_final >= lim.min_inliers),
        reason=_reason(run, st, stopped_by, n_final),
        alternatives=_pick_alternatives(run, st, inl_f),
        stopped_by=stopped_by,
        min_consensus=lim.min_consensus,
        fixed_point=converged,
    )
