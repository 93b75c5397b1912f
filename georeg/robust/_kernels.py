"""Compiled (numba) kernel of :class:`georeg.robust.samplers.SpreadSampler`.

The sampler's rejection step (pick, per sample, the first of ``attempts`` uniform candidates
that is far enough from the members chosen so far, else the farthest) is a short loop per row
that numpy can only express by materialising every candidate-to-member distance; compiled, it
stops at the first feasible candidate. The random numbers are still drawn by the sampler, so
the samples are identical to the numpy formulation's.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._numba import kernel

__all__ = ["spread_choose"]


@kernel
def _spread_choose(
    u: NDArray[np.float64],
    pool: NDArray[np.intp],
    ranks: NDArray[np.intp],
    j: int,
    ranked: NDArray[np.float64],
    min_sep: float,
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    k, attempts = u.shape
    dim = ranked.shape[1]
    choice = np.empty(k, dtype=np.intp)
    stuck = np.zeros(k, dtype=np.bool_)
    for r in range(k):
        best = -math.inf
        best_c = -1
        found = False
        for a in range(attempts):
            c = int(math.floor(u[r, a] * pool[r]))
            if c > pool[r] - 1:
                c = pool[r] - 1
            taken = False
            dmin = math.inf
            for q in range(j):
                if ranks[r, q] == c:
                    taken = True
                acc = 0.0
                for e in range(dim):
                    t = ranked[c, e] - ranked[ranks[r, q], e]
                    acc += t * t
                dq = math.sqrt(acc)
                if dq < dmin:
                    dmin = dq
            if taken:
                dmin = -1.0
            if dmin >= min_sep:
                choice[r] = c
                found = True
                break
            if best_c < 0 or dmin > best:  # argmax: the first of equal maxima
                best = dmin
                best_c = c
        if not found:
            choice[r] = best_c
            stuck[r] = best < 0
    return choice, stuck


def spread_choose(
    u: NDArray[np.float64],
    pool: NDArray[np.intp],
    ranks: NDArray[np.intp],
    j: int,
    ranked: NDArray[np.float64],
    min_sep: float,
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Choose member ``j`` of ``k`` spread samples.

    Parameters
    ----------
    u : (k, attempts) float array
        Uniform [0, 1) draws; candidate ``a`` of row ``r`` is rank
        ``min(floor(u[r, a] * pool[r]), pool[r] - 1)``.
    pool : (k,) int array
        Pool size of each row.
    ranks : (k, n) int array
        Ranks chosen so far (columns ``0 .. j - 1`` are read).
    j : int
        Member being chosen (>= 1).
    ranked : (m, d) float array
        Coordinates in rank order.
    min_sep : float
        Minimum distance to every chosen member.

    Returns
    -------
    choice : (k,) int array
        The first feasible candidate, else the one farthest from the chosen members (the first
        of equal distances; already-chosen candidates count as distance -1).
    stuck : (k,) bool array
        Every candidate was already chosen (the caller falls back to a free rank).
    """
    return _spread_choose(
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(pool, dtype=np.intp),
        np.ascontiguousarray(ranks, dtype=np.intp),
        int(j),
        np.ascontiguousarray(ranked, dtype=np.float64),
        float(min_sep),
    )
