"""Samplers: distinctness, determinism, PROSAC growth and uniformity, spatial spread."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from georeg.errors import InputError
from georeg.robust import (
    ExhaustiveSampler,
    ProsacSampler,
    SpreadSampler,
    UniformSampler,
    make_sampler,
    prosac_schedule,
)


def _rows_distinct(s: np.ndarray) -> bool:
    ss = np.sort(s, axis=1)
    return bool(np.all(ss[:, 1:] != ss[:, :-1]))


@pytest.mark.parametrize(("m", "n"), [(3, 3), (5, 2), (10, 4), (1000, 3), (7, 1)])
def test_uniform_distinct_in_range(m: int, n: int) -> None:
    s = UniformSampler(m, n, np.random.default_rng(0)).draw(5000)
    assert s.shape == (5000, n)
    assert s.min() >= 0 and s.max() < m
    assert _rows_distinct(s)


def test_uniform_subsets_equally_likely() -> None:
    # m=5, n=2: each of the 10 unordered pairs has probability 1/10.
    s = UniformSampler(5, 2, np.random.default_rng(1)).draw(50_000)
    counts = Counter(map(tuple, np.sort(s, axis=1).tolist()))
    assert len(counts) == 10
    freq = np.array(list(counts.values())) / 50_000
    # Binomial SD of a frequency ~ sqrt(.1 * .9 / 5e4) = 0.0013
    assert np.all(np.abs(freq - 0.1) < 0.006)
    # Every position is marginally uniform too.
    for j in range(2):
        f = np.bincount(s[:, j], minlength=5) / 50_000
        assert np.all(np.abs(f - 0.2) < 0.008)


def test_uniform_determinism() -> None:
    a = UniformSampler(100, 3, np.random.default_rng(42)).draw(100)
    b = UniformSampler(100, 3, np.random.default_rng(42)).draw(100)
    c = UniformSampler(100, 3, np.random.default_rng(43)).draw(100)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_sampler_validation() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(InputError):
        UniformSampler(2, 3, rng)
    with pytest.raises(InputError):
        UniformSampler(5, 0, rng)
    with pytest.raises(InputError):
        ProsacSampler([1.0, np.nan, 2.0], 2, rng)
    with pytest.raises(InputError):
        make_sampler(4, 2, rng, quality=[1.0, 2.0, 3.0])
    with pytest.raises(InputError):
        make_sampler(4, 2, rng, spread=np.zeros((3, 2)))


def test_prosac_schedule_matches_definition() -> None:
    # Independent evaluation with exact binomial coefficients (Chum & Matas 2005, eqs. 3-5).
    m, n, t_n = 40, 3, 5000.0
    tp = prosac_schedule(m, n, t_n)
    t_k = [t_n * math.comb(k, n) / math.comb(m, n) for k in range(n, m + 1)]
    expected = [1]
    for k in range(len(t_k) - 1):
        expected.append(expected[-1] + math.ceil(t_k[k + 1] - t_k[k]))
    assert tp.tolist() == expected
    # T'_N ~ T_N: PROSAC has drawn about as many samples as RANSAC by then.
    assert t_n <= tp[-1] <= t_n + (m - n)


def test_prosac_prefers_top_ranked_then_becomes_uniform() -> None:
    m, n = 60, 3
    rng = np.random.default_rng(5)
    quality = rng.random(m)
    rank_of = np.empty(m, dtype=int)
    rank_of[np.argsort(-quality)] = np.arange(m)
    t_n = 2000.0
    sampler = ProsacSampler(quality, n, rng, t_n=t_n)
    tp = prosac_schedule(m, n, t_n)

    first = sampler.draw(20)
    assert _rows_distinct(first)
    ranks = rank_of[first]
    # Sample t (1-based) uses the top n + #(T'_k <= t) data and contains the newest of them.
    for t in range(1, 21):
        pool = n + int(np.sum(tp[:-1] <= t))
        assert ranks[t - 1].max() == pool - 1
    # Early on, only top-ranked data are used: the first 200 samples stay in the top half.
    early = sampler.draw(180)
    assert rank_of[early].max() < m // 2
    assert sampler.pool_size < m // 2

    # After T'_N samples it is plain uniform sampling.
    sampler.draw(int(tp[-1]) - 200)
    late = sampler.draw(60_000)
    assert sampler.pool_size == m
    assert _rows_distinct(late)
    f = np.bincount(late.ravel(), minlength=m) / late.size
    # Each datum ~ 1/60 = 0.0167; SD of the frequency ~ 0.0003.
    assert np.all(np.abs(f - 1 / m) < 0.0015)


def test_prosac_determinism() -> None:
    q = np.linspace(0, 1, 50)
    a = ProsacSampler(q, 4, np.random.default_rng(3)).draw(300)
    b = ProsacSampler(q, 4, np.random.default_rng(3)).draw(300)
    assert np.array_equal(a, b)


def test_exhaustive_enumerates_every_subset_once() -> None:
    s = ExhaustiveSampler(7, 2)
    rows = np.concatenate([s.draw(5), s.draw(5), s.draw(100), s.draw(3)])
    assert rows.shape == (21, 2)
    assert len({tuple(r) for r in rows.tolist()}) == 21
    assert s.draw(4).shape == (0, 2)


def test_spread_samples_are_spread() -> None:
    rng = np.random.default_rng(11)
    # A dense cluster holding 80 % of the data plus scattered points: uniform samples are
    # usually clumped in the cluster.
    cluster = rng.normal(0, 2, (400, 2)) + 50
    scatter = rng.uniform(0, 100, (100, 2))
    xy = np.vstack([cluster, scatter])
    sep = 15.0
    sp = SpreadSampler(xy, 3, np.random.default_rng(2), min_separation=sep)
    s = sp.draw(2000)
    assert s.shape == (2000, 3) and _rows_distinct(s)
    d = sp.min_pairwise_distance(s)
    assert np.mean(d >= sep) > 0.99
    u = UniformSampler(len(xy), 3, np.random.default_rng(2)).draw(2000)
    assert np.mean(sp.min_pairwise_distance(u) >= sep) < 0.2
    # Deterministic.
    s2 = SpreadSampler(xy, 3, np.random.default_rng(2), min_separation=sep).draw(2000)
    assert np.array_equal(s, s2)


def test_spread_default_separation_and_fallback() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, (30, 2))
    sp = SpreadSampler(xy, 3, rng)
    diag = np.linalg.norm(xy.max(0) - xy.min(0))
    assert sp.min_separation == pytest.approx(0.1 * diag)
    # Impossible separation: still returns distinct samples, as spread as it could find.
    sp_bad = SpreadSampler(xy, 3, np.random.default_rng(1), min_separation=1e6)
    s = sp_bad.draw(50)
    assert s.shape == (50, 3) and _rows_distinct(s)
    # Fallback rows are the best of several candidates, so better than a single uniform draw.
    u = UniformSampler(30, 3, np.random.default_rng(1)).draw(50)
    assert sp_bad.min_pairwise_distance(s).mean() > sp_bad.min_pairwise_distance(u).mean()


def test_spread_with_prosac_keeps_schedule() -> None:
    rng = np.random.default_rng(4)
    m = 200
    xy = rng.uniform(0, 100, (m, 2))
    quality = rng.random(m)
    rank_of = np.empty(m, dtype=int)
    rank_of[np.argsort(-quality)] = np.arange(m)
    sp = make_sampler(m, 3, np.random.default_rng(9), quality=quality, spread=xy)
    assert isinstance(sp, SpreadSampler)
    s = sp.draw(100)
    tp = prosac_schedule(m, 3)
    for t in range(1, 101):
        pool = 3 + int(np.sum(tp[:-1] <= t))
        assert rank_of[s[t - 1]].max() == pool - 1  # PROSAC's newest member is still there
    assert _rows_distinct(s)


def _spread_reference(sp, k):  # type: ignore[no-untyped-def]
    """SpreadSampler.draw in plain numpy (the formulation the compiled kernel replaced)."""
    n, attempts = sp.n, sp.attempts
    pool, forced = sp.base._schedule(k)
    ranks = np.empty((k, n), dtype=np.intp)
    first = np.minimum(np.floor(sp.rng.random(k) * pool).astype(np.intp), pool - 1)
    ranks[:, 0] = np.where(forced, pool - 1, first)
    rows = np.arange(k)
    for j in range(1, n):
        u = sp.rng.random((k, attempts))
        cand = np.minimum(np.floor(u * pool[:, None]).astype(np.intp), pool[:, None] - 1)
        d = np.linalg.norm(
            sp._ranked[cand][:, :, None, :] - sp._ranked[ranks[:, :j]][:, None, :, :], axis=-1
        )
        taken = np.any(cand[:, :, None] == ranks[:, None, :j], axis=-1)
        dmin = np.where(taken, -1.0, d.min(axis=-1))
        feasible = dmin >= sp.min_separation
        pick = np.where(feasible.any(axis=1), np.argmax(feasible, axis=1), np.argmax(dmin, axis=1))
        choice = cand[rows, pick]
        for r in np.nonzero(dmin[rows, pick] < 0)[0]:
            choice[r] = sp.rng.choice(np.setdiff1d(np.arange(pool[r]), ranks[r, :j]))
        ranks[:, j] = choice
    return ranks if sp.base.order is None else sp.base.order[ranks]


@pytest.mark.parametrize("seed", range(8))
def test_spread_sampler_equals_numpy_formulation(seed: int) -> None:
    from georeg.robust import SpreadSampler

    rng = np.random.default_rng(seed)
    m = [5, 8, 30, 200][seed % 4]
    xy = rng.random((m, 2)) * 2000
    q = rng.random(m) if seed % 3 == 0 else None
    sep = [None, 0.0, 500.0, 3000.0][seed % 4]
    a = SpreadSampler(xy, 3, np.random.default_rng(seed), quality=q, min_separation=sep)
    b = SpreadSampler(xy, 3, np.random.default_rng(seed), quality=q, min_separation=sep)
    for k in (8, 16, 256):
        np.testing.assert_array_equal(a.draw(k), _spread_reference(b, k))
