"""How many random subsets to try, and how large a consensus is convincing (paper, Section II.B-C).

Notation follows Fischler & Bolles (1980): ``w`` is the probability that a datum is within the
error tolerance of the correct model (the inlier ratio), ``n`` the number of data in a minimal
subset, ``b = w**n`` the probability that a random subset is free of gross errors, and ``z`` the
desired probability that at least one error-free subset is drawn.

The number of subsets ``k`` drawn until the first error-free one is geometric with success
probability ``b``, hence ``E(k) = 1/b = w**-n`` and ``SD(k) = sqrt(1 - b) / b``; ``z``-assurance
needs ``k = ceil(log(1 - z) / log(1 - b))`` subsets.
"""

from __future__ import annotations

import math

from ..errors import InputError

__all__ = [
    "expected_trials",
    "trials_sd",
    "trials_for_confidence",
    "consensus_threshold",
]

# Relative slack so that a ratio that is mathematically an integer but lands a few ulps above
# it in floating point (e.g. log(.25)/log(.5)) is not rounded up to the next integer.
_CEIL_SLACK = 1e-12


def _check_w(w: float) -> float:
    w = float(w)
    if not (0.0 <= w <= 1.0) or math.isnan(w):
        raise InputError(f"inlier ratio w must be in [0, 1], got w={w!r}")
    return w


def _check_n(n: int) -> int:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise InputError(f"sample size n must be a positive integer, got n={n!r}")
    return int(n)


def _error_free_probability(w: float, n: int) -> float:
    """``b = w**n``, the chance that a random ``n``-subset is free of gross errors (checked)."""
    w = _check_w(w)
    n = _check_n(n)
    return w**n


def expected_trials(w: float, n: int) -> float:
    """Expected number of subsets drawn until the first error-free one, ``E(k) = w**-n``.

    Parameters
    ----------
    w : float
        Probability in [0, 1] that a datum is within tolerance of the correct model.
    n : int
        Minimal subset size (>= 1).

    Returns
    -------
    float
        ``w**-n``; ``math.inf`` when ``w == 0`` (no error-free subset can ever be drawn).
    """
    b = _error_free_probability(w, n)
    return math.inf if b == 0.0 else 1.0 / b


def trials_sd(w: float, n: int) -> float:
    """Standard deviation of that number, ``SD(k) = sqrt(1 - w**n) / w**n``.

    Parameters
    ----------
    w, n : float, int
        The inlier ratio and the minimal subset size, as for :func:`expected_trials`.

    Returns
    -------
    float
        ``sqrt(1 - w**n) / w**n``; ``math.inf`` when ``w == 0``, ``0.0`` when ``w == 1``.
    """
    b = _error_free_probability(w, n)
    return math.inf if b == 0.0 else math.sqrt(1.0 - b) / b


def trials_for_confidence(w: float, n: int, z: float) -> int | float:
    """Subsets needed so that, with probability ``z``, at least one is error-free.

    ``k = ceil(log(1 - z) / log(1 - w**n))`` (paper, Section II.B). The paper's example
    ``w = .5, n = 4, z = .9`` gives ``log(.1) / log(15/16) = 35.7``, i.e. 36 subsets.

    Parameters
    ----------
    w : float
        Probability in [0, 1] that a datum is within tolerance of the correct model.
    n : int
        Minimal subset size (>= 1).
    z : float
        Desired assurance, strictly between 0 and 1.

    Returns
    -------
    int or float
        The number of subsets (an ``int`` >= 1); 1 when ``w == 1``; ``math.inf`` when
        ``w == 0`` or ``w**n`` underflows to 0 (no finite number of subsets suffices).

    Raises
    ------
    InputError
        If ``w`` is outside [0, 1], ``n`` is not a positive integer or ``z`` is outside (0, 1).
    """
    b = _error_free_probability(w, n)
    z = float(z)
    if not (0.0 < z < 1.0):
        raise InputError(f"confidence z must be strictly between 0 and 1, got z={z!r}")
    if b >= 1.0:
        return 1
    if b == 0.0:
        return math.inf
    # log1p keeps precision when b is tiny (log(1 - b) would round to -b or 0).
    k = math.log1p(-z) / math.log1p(-b)
    return max(1, math.ceil(k * (1.0 - _CEIL_SLACK)))


def consensus_threshold(m: int, n: int, w: float, margin: int = 5) -> int:
    """Consensus size ``t`` that lets RANSAC stop early (paper, Section II.C and IV.A step 5).

    Two requirements bound ``t`` from below: ``t - n`` data beyond the minimal subset must agree,
    so that agreement with a wrong model (probability ``y**(t - n)`` with ``y < .5``) is unlikely
    -- the paper's ``t - n = 5`` gives better than 95 %; and the consensus should be as large as
    the expected number of correct data ``w * m`` (the upper end of the paper's "between 7 and
    m w"), so that a good-but-incomplete model does not stop the search. The rule used is

        ``t = min(m, max(n + margin, ceil(w * m)))``.

    Parameters
    ----------
    m : int
        Number of data.
    n : int
        Minimal subset size.
    w : float
        Expected inlier ratio in [0, 1].
    margin : int, optional
        Required agreeing data beyond the minimal subset (default 5, as in the paper).

    Returns
    -------
    int
        The threshold ``t`` (a consensus of ``t`` or more members stops the search).
    """
    w = _check_w(w)
    n = _check_n(n)
    if isinstance(m, bool) or int(m) != m or m < 0:
        raise InputError(f"number of data m must be a non-negative integer, got m={m!r}")
    if isinstance(margin, bool) or int(margin) != margin or margin < 0:
        raise InputError(f"margin must be a non-negative integer, got margin={margin!r}")
    # The tiny slack keeps e.g. ceil(0.7 * 10) at 7 despite 0.7 * 10 == 7.000000000000001.
    expected = math.ceil(w * m * (1.0 - _CEIL_SLACK))
    return int(min(int(m), max(n + int(margin), expected)))
