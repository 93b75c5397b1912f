"""Minimal-subset samplers for the RANSAC engine.

Every sampler returns batches of samples as an ``(k, n)`` int array of data indices, the ``n``
entries of a row being distinct. Generation is vectorized across the ``k`` rows (the only Python
loops run over the ``n`` positions of a sample).

- :class:`UniformSampler` -- the paper's random selection.
- :class:`ProsacSampler` -- PROSAC (Chum & Matas, CVPR 2005): data ranked by a quality score are
  drawn from a progressively growing pool of the top-ranked data; after ``T_N`` samples the
  sampler is exactly uniform.
- :class:`SpreadSampler` -- the paper's "quasi-random method that ensures a reasonable spatial
  distribution" (Section IV.A step 1): members of a sample are chosen at least a minimum
  distance apart (the farthest available datum when none is that far); works on top of either
  of the above.
- :class:`ExhaustiveSampler` -- every ``n``-subset once, in lexicographic order (the paper's
  "try all 21 combinations", and its first improvement, deterministic selection).

Use :func:`make_sampler` to build the sampler the engine would build from ``quality``/``spread``.
"""

from __future__ import annotations

import itertools
import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._kernels import spread_choose

__all__ = [
    "Sampler",
    "UniformSampler",
    "ProsacSampler",
    "SpreadSampler",
    "ExhaustiveSampler",
    "make_sampler",
    "prosac_schedule",
]

IntArray = NDArray[np.intp]


@runtime_checkable
class Sampler(Protocol):
    """What the engine needs from a sampler.

    Attributes
    ----------
    m : int
        Number of data.
    n : int
        Sample size.
    """

    m: int
    n: int

    def draw(self, k: int) -> IntArray:
        """Return the next ``k`` samples, an ``(k', n)`` int array with ``k' <= k``.

        ``k' < k`` only when the sampler is exhausted (deterministic samplers); random samplers
        always return ``k`` rows.
        """
        ...


def _check_sizes(m: int, n: int) -> tuple[int, int]:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise InputError(f"sample size n must be a positive integer, got n={n!r}")
    if isinstance(m, bool) or int(m) != m or m < n:
        raise InputError(f"number of data m={m!r} must be an integer >= sample size n={n}")
    return int(m), int(n)


def _distinct_below(rng: np.random.Generator, upper: IntArray, n: int) -> IntArray:
    """Draw ``n`` distinct integers uniformly from ``[0, upper[i])`` for every row ``i``.

    Sequential selection without replacement: the j-th member is uniform over the
    ``upper - j`` values not yet taken, obtained by drawing from ``[0, upper - j)`` and stepping
    over the already-taken values in ascending order. Cost O(k n^2), independent of ``upper``.

    Parameters
    ----------
    rng : numpy.random.Generator
    upper : (k,) int array
        Exclusive upper bounds, each ``>= n``.
    n : int
        Members per row.

    Returns
    -------
    (k, n) int array
        Row members in drawing order (each position is marginally uniform).
    """
    k = upper.shape[0]
    out = np.empty((k, n), dtype=np.intp)
    taken = np.empty((k, 0), dtype=np.intp)  # sorted ascending per row
    for j in range(n):
        r = np.floor(rng.random(k) * (upper - j)).astype(np.intp)
        # Guard the measure-zero case random() * u rounding up to u.
        np.minimum(r, upper - j - 1, out=r)
        for c in range(j):
            r += r >= taken[:, c]
        out[:, j] = r
        taken = np.sort(np.concatenate([taken, r[:, None]], axis=1), axis=1)
    return out


class _PoolSampler:
    """Shared machinery: a schedule of pool sizes over ranked data, realised as index rows.

    A sample is described by ``(pool, forced)``: its members are drawn from the ``pool``
    top-ranked data, and when ``forced`` the member of rank ``pool - 1`` is included and the
    other ``n - 1`` drawn from the ``pool - 1`` above it (PROSAC's semi-random sample).
    """

    m: int
    n: int

    def __init__(self, m: int, n: int, rng: np.random.Generator, order: IntArray | None):
        self.m, self.n = _check_sizes(m, n)
        if not isinstance(rng, np.random.Generator):
            raise InputError("rng must be a numpy.random.Generator (np.random.default_rng(seed))")
        self.rng = rng
        self.order = order  # rank -> datum index (None: identity)

    def _schedule(self, k: int) -> tuple[IntArray, NDArray[np.bool_]]:
        raise NotImplementedError

    def _realize(self, pool: IntArray, forced: NDArray[np.bool_]) -> IntArray:
        k = pool.shape[0]
        ranks = np.empty((k, self.n), dtype=np.intp)
        free = ~forced
        if free.any():
            ranks[free] = _distinct_below(self.rng, pool[free], self.n)
        if forced.any():
            f = np.flatnonzero(forced)
            ranks[f, : self.n - 1] = _distinct_below(self.rng, pool[f] - 1, self.n - 1)
            ranks[f, self.n - 1] = pool[f] - 1
        return ranks if self.order is None else self.order[ranks]

    def draw(self, k: int) -> IntArray:
        """Return the next ``k`` samples as an ``(k, n)`` int array of distinct indices."""
        k = int(k)
        if k < 0:
            raise InputError(f"number of samples k must be >= 0, got k={k}")
        pool, forced = self._schedule(k)
        return self._realize(pool, forced)


class UniformSampler(_PoolSampler):
    """Uniform random ``n``-subsets of ``m`` data (without replacement within a sample).

    Parameters
    ----------
    m : int
        Number of data.
    n : int
        Sample size (``1 <= n <= m``).
    rng : numpy.random.Generator
        Source of randomness (pass ``np.random.default_rng(seed)`` for reproducibility).
    """

    def __init__(self, m: int, n: int, rng: np.random.Generator):
        super().__init__(m, n, rng, None)

    def _schedule(self, k: int) -> tuple[IntArray, NDArray[np.bool_]]:
        return np.full(k, self.m, dtype=np.intp), np.zeros(k, dtype=bool)


def prosac_schedule(m: int, n: int, t_n: float = 200_000.0) -> IntArray:
    """PROSAC's growth function ``T'_k`` for pool sizes ``k = n .. m``.

    With ``T_N = t_n`` the number of samples after which PROSAC must have drawn as many
    samples as RANSAC would from all ``m`` data, ``T_k = T_N * C(k, n) / C(m, n)`` is the
    expected number of those samples that lie entirely within the top ``k`` data, and

        ``T'_n = 1``,  ``T'_{k+1} = T'_k + ceil(T_{k+1} - T_k)``

    (Chum & Matas 2005, eqs. 3-5). The pool grows to ``k + 1`` at sample ``t = T'_k``.

    Parameters
    ----------
    m : int
        Number of data ``N``.
    n : int
        Sample size.
    t_n : float, optional
        ``T_N`` (default 200000, the paper's choice).

    Returns
    -------
    (m - n + 1,) int array
        ``T'_k`` for ``k = n, ..., m`` (strictly increasing).
    """
    m, n = _check_sizes(m, n)
    if not (t_n >= 1.0) or not math.isfinite(t_n):
        raise InputError(f"PROSAC T_N must be a finite number >= 1, got {t_n!r}")
    ks = np.arange(n, m + 1, dtype=np.float64)
    # T_k = T_N * prod_{i<n} (k - i) / (m - i), in logs to avoid overflow for large m.
    i = np.arange(n, dtype=np.float64)
    log_tk = math.log(t_n) + np.sum(np.log(ks[:, None] - i) - np.log(m - i), axis=1)
    t_k = np.exp(log_tk)
    steps = np.ceil(np.diff(t_k) * (1.0 - 1e-12)).astype(np.int64)
    steps = np.maximum(steps, 1)  # T_{k+1} > T_k strictly, so ceil >= 1 mathematically
    return np.concatenate([[1], 1 + np.cumsum(steps)]).astype(np.intp)


class ProsacSampler(_PoolSampler):
    """PROSAC: progressive sampling from the top-ranked data (Chum & Matas 2005).

    Data are ranked by decreasing ``quality`` (ties keep input order). Sample ``t`` (1-based)
    uses pool size ``k(t) = n + #{k < m : T'_k <= t}`` (see :func:`prosac_schedule`); while the
    pool is growing the sample consists of the newest pool member (rank ``k - 1``) and ``n - 1``
    data drawn uniformly from the ``k - 1`` above it; once ``t > T'_m`` samples are uniform over
    all data, i.e. PROSAC has turned into RANSAC. The stopping-rule-driven shrinking of the
    maximal pool ``n*`` from the paper is not used (the pool always grows to all data).

    Parameters
    ----------
    quality : (m,) array_like
        Quality score of each datum, higher is better (e.g. a matching score).
    n : int
        Sample size.
    rng : numpy.random.Generator
    t_n : float, optional
        ``T_N``, the number of samples after which sampling is uniform (default 200000).
    """

    def __init__(self, quality: ArrayLike, n: int, rng: np.random.Generator, t_n: float = 200_000):
        q = np.asarray(quality, dtype=np.float64)
        if q.ndim != 1 or not np.all(np.isfinite(q)):
            raise InputError(f"quality must be a finite 1-D array, got shape {q.shape}")
        order = np.argsort(-q, kind="stable").astype(np.intp)
        super().__init__(q.shape[0], n, rng, order)
        self.t_prime = prosac_schedule(self.m, self.n, t_n)
        self.t = 0  # samples drawn so far

    @property
    def pool_size(self) -> int:
        """Pool size used by the most recent sample (``n`` before any sample)."""
        if self.t == 0:
            return self.n
        return int(self.n + np.searchsorted(self.t_prime[:-1], self.t, side="right"))

    def _schedule(self, k: int) -> tuple[IntArray, NDArray[np.bool_]]:
        t = np.arange(self.t + 1, self.t + k + 1, dtype=np.intp)
        self.t += k
        pool = self.n + np.searchsorted(self.t_prime[:-1], t, side="right").astype(np.intp)
        # While t <= T'_k the sample must contain the newest pool member (rank k - 1).
        forced = self.t_prime[pool - self.n] >= t
        return pool, forced


class SpreadSampler:
    """Samples whose members are spatially spread out (paper, Section IV.A step 1).

    The first member of a sample is drawn as the base sampler would draw it (uniform, or
    PROSAC's newest pool member / a pool member when ``quality`` is given); each further member
    is drawn uniformly among the remaining pool data that lie at least ``min_separation`` from
    all members chosen so far (by rejection, see :meth:`draw`). When no such datum turns up,
    the candidate farthest from the chosen ones is taken instead, so :meth:`draw` always
    returns ``k`` rows of distinct indices even when the data cannot be spread that far.

    Parameters
    ----------
    coords : (m, d) array_like
        Position of each datum (e.g. image pixel coordinates).
    n : int
        Sample size.
    rng : numpy.random.Generator
    quality : (m,) array_like, optional
        When given, the pool schedule is PROSAC's (:class:`ProsacSampler`) on it.
    min_separation : float, optional
        Minimum pairwise distance, in the units of ``coords``. Default: ``fraction`` times the
        diagonal of the bounding box of ``coords``.
    fraction : float, optional
        See ``min_separation`` (default 0.1).
    t_n : float, optional
        PROSAC's ``T_N`` when ``quality`` is given.
    attempts : int, optional
        Uniform candidate draws per member before falling back to the farthest (default 64).
    """

    def __init__(
        self,
        coords: ArrayLike,
        n: int,
        rng: np.random.Generator,
        *,
        quality: ArrayLike | None = None,
        min_separation: float | None = None,
        fraction: float = 0.1,
        t_n: float = 200_000,
        attempts: int = 64,
    ):
        self.attempts = int(attempts)
        xy = np.asarray(coords, dtype=np.float64)
        if xy.ndim == 1:
            xy = xy[:, None]
        if xy.ndim != 2 or not np.all(np.isfinite(xy)):
            raise InputError(f"spread coords must be a finite (m, d) array, got shape {xy.shape}")
        self.base: _PoolSampler
        if quality is not None:
            q = np.asarray(quality)
            if q.shape != (xy.shape[0],):
                raise InputError(
                    f"quality has shape {q.shape} but spread coords have {xy.shape[0]} rows"
                )
            self.base = ProsacSampler(q, n, rng, t_n)
        else:
            self.base = UniformSampler(xy.shape[0], n, rng)
        self.m, self.n = self.base.m, self.base.n
        self.rng = rng
        self.coords = xy
        order = self.base.order
        # coordinates in rank order (contiguous for the compiled kernel)
        self._ranked = np.ascontiguousarray(xy if order is None else xy[order])
        if min_separation is None:
            if not (0.0 <= fraction < 1.0):
                raise InputError(f"spread fraction must be in [0, 1), got {fraction!r}")
            diag = float(np.linalg.norm(xy.max(axis=0) - xy.min(axis=0)))
            min_separation = fraction * diag
        if not (min_separation >= 0.0) or not math.isfinite(min_separation):
            raise InputError(f"min_separation must be finite and >= 0, got {min_separation!r}")
        self.min_separation = float(min_separation)

    def min_pairwise_distance(self, samples: IntArray) -> NDArray[np.float64]:
        """Smallest distance between two members of each sample, ``(k,)`` (inf when n == 1)."""
        if self.n < 2:
            return np.full(samples.shape[0], np.inf)
        p = self.coords[samples]  # (k, n, d)
        iu, ju = np.triu_indices(self.n, 1)
        d = np.linalg.norm(p[:, iu] - p[:, ju], axis=-1)
        return d.min(axis=1)

    def draw(self, k: int) -> IntArray:
        """Return the next ``k`` samples as an ``(k, n)`` int array of distinct indices.

        Each further member is found by rejection: up to ``attempts`` uniform draws from the
        pool, the first one far enough from the members chosen so far is taken (so it is
        uniform among the feasible data); when none of the draws is feasible, the draw
        farthest from the chosen members is taken. The work is ``O(k * attempts * n)``,
        independent of ``m``.
        """
        k = int(k)
        if k < 0:
            raise InputError(f"number of samples k must be >= 0, got k={k}")
        n = self.n
        attempts = self.attempts
        pool, forced = self.base._schedule(k)
        ranks = np.empty((k, n), dtype=np.intp)
        first = np.minimum(np.floor(self.rng.random(k) * pool).astype(np.intp), pool - 1)
        ranks[:, 0] = np.where(forced, pool - 1, first)
        for j in range(1, n):
            # Compiled rejection step (stops at the first feasible candidate); the random draws
            # are the same as a numpy formulation's, so are the samples.
            choice, stuck = spread_choose(
                self.rng.random((k, attempts)), pool, ranks, j, self._ranked, self.min_separation
            )
            # All draws already taken (tiny pools): fall back to the first free rank.
            if stuck.any():
                for r in np.nonzero(stuck)[0]:
                    free = np.setdiff1d(np.arange(pool[r]), ranks[r, :j])
                    choice[r] = self.rng.choice(free)
            ranks[:, j] = choice
        return ranks if self.base.order is None else self.base.order[ranks]


class ExhaustiveSampler:
    """Every ``n``-subset of ``m`` data exactly once, in lexicographic order.

    Parameters
    ----------
    m : int
        Number of data.
    n : int
        Sample size.
    """

    def __init__(self, m: int, n: int):
        self.m, self.n = _check_sizes(m, n)
        self.total = math.comb(self.m, self.n)
        self._it = itertools.combinations(range(self.m), self.n)
        self.drawn = 0

    def draw(self, k: int) -> IntArray:
        """Return the next ``min(k, remaining)`` subsets, ``(k', n)``."""
        rows = list(itertools.islice(self._it, max(0, int(k))))
        self.drawn += len(rows)
        return np.array(rows, dtype=np.intp).reshape(len(rows), self.n)


def make_sampler(
    m: int,
    n: int,
    rng: np.random.Generator,
    *,
    quality: ArrayLike | None = None,
    spread: ArrayLike | None = None,
    min_separation: float | None = None,
    t_n: float = 200_000,
) -> Sampler:
    """Build the sampler implied by the optional per-datum ``quality`` and ``spread`` arrays.

    Parameters
    ----------
    m : int
        Number of data.
    n : int
        Sample size.
    rng : numpy.random.Generator
    quality : (m,) array_like, optional
        Higher is better; enables PROSAC.
    spread : (m, d) array_like, optional
        Per-datum coordinates; enables spatially spread samples.
    min_separation : float, optional
        Passed to :class:`SpreadSampler`.
    t_n : float, optional
        PROSAC's ``T_N``.

    Returns
    -------
    Sampler
    """
    if quality is not None:
        q = np.asarray(quality)
        if q.shape != (m,):
            raise InputError(f"quality must have shape ({m},), got {q.shape}")
    if spread is not None:
        s = np.asarray(spread)
        if s.ndim not in (1, 2) or s.shape[0] != m:
            raise InputError(f"spread must have shape ({m}, d), got {s.shape}")
        return SpreadSampler(s, n, rng, quality=quality, min_separation=min_separation, t_n=t_n)
    if quality is not None:
        return ProsacSampler(quality, n, rng, t_n)
    return UniformSampler(m, n, rng)
