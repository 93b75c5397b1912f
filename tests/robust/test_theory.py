"""Trial-count theory against the paper's Section II.B numbers and a Monte-Carlo simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from georeg.errors import InputError
from georeg.robust import UniformSampler
from georeg.robust.theory import (
    consensus_threshold,
    expected_trials,
    trials_for_confidence,
    trials_sd,
)

# The paper's tabulation of E(k) (Section II.B), rows w, columns n = 1..6 (None: not printed).
PAPER_TABLE = {
    0.9: [1.1, 1.2, 1.4, 1.5, 1.7, 1.9],
    0.8: [1.3, 1.6, 2.0, 2.4, 3.0, 3.8],
    0.7: [1.4, 2.0, 2.9, 4.2, 5.9, 8.5],
    0.6: [1.7, 2.8, 4.6, 7.7, 13, 21],
    0.5: [2.0, 4.0, 8.0, 16, 32, 64],
    0.4: [2.5, 6.3, 16, 39, 98, 244],
    0.3: [3.3, 11, 37, 123, 412, None],
    0.2: [5.0, 25, 125, 625, None, None],
}


def _printed_unit(value: float) -> float:
    """Unit of the last printed digit: one decimal below 10, integers above (as printed)."""
    return 0.1 if value < 10 else 1.0


@pytest.mark.parametrize("w", sorted(PAPER_TABLE))
def test_expected_trials_reproduces_paper_table(w: float) -> None:
    for n, printed in enumerate(PAPER_TABLE[w], start=1):
        if printed is None:
            continue
        value = expected_trials(w, n)
        assert value == pytest.approx(w**-n)
        unit = _printed_unit(printed)
        if (w, n) == (0.8, 5):
            # 0.8**-5 = 3.052, which rounds to 3.1; the paper prints 3.0 (its only entry off by
            # more than half a unit -- apparently truncated). Accept one unit here.
            assert abs(value - printed) <= unit + 1e-9
        else:
            assert abs(value - printed) <= 0.5 * unit + 1e-9, (w, n, value, printed)


def test_paper_sd_example() -> None:
    # "if (w = .5) and (n = 4), then E(k) = 16 and SD(k) = 15.5"
    assert expected_trials(0.5, 4) == 16.0
    assert round(trials_sd(0.5, 4), 1) == 15.5
    assert trials_sd(0.5, 4) == pytest.approx(math.sqrt(15 / 16) * 16)


def test_paper_confidence_example() -> None:
    # "k = log(.1) / log(15/16) = 35.7" -> 36 selections for 90 % assurance.
    assert math.log(0.1) / math.log(15 / 16) == pytest.approx(35.7, abs=0.05)
    assert trials_for_confidence(0.5, 4, 0.9) == 36


def test_confidence_edge_cases_and_validation() -> None:
    assert trials_for_confidence(1.0, 3, 0.99) == 1
    assert trials_for_confidence(0.0, 3, 0.99) == math.inf
    assert expected_trials(0.0, 2) == math.inf
    assert trials_sd(1.0, 3) == 0.0
    # log(.25)/log(.5) == 2 exactly; must not be rounded up to 3 by float noise.
    assert trials_for_confidence(0.5, 1, 0.75) == 2
    # Tiny b: log1p keeps it finite and close to -log(1-z)/b.
    k = trials_for_confidence(0.1, 8, 0.99)
    assert k == pytest.approx(-math.log(0.01) / 1e-8, rel=1e-6)
    for bad in (
        lambda: trials_for_confidence(1.2, 3, 0.9),
        lambda: trials_for_confidence(-0.1, 3, 0.9),
        lambda: trials_for_confidence(0.5, 0, 0.9),
        lambda: trials_for_confidence(0.5, 2.5, 0.9),
        lambda: trials_for_confidence(0.5, 3, 1.0),
        lambda: trials_for_confidence(0.5, 3, 0.0),
        lambda: expected_trials(float("nan"), 3),
        lambda: consensus_threshold(-1, 3, 0.5),
    ):
        with pytest.raises(InputError):
            bad()


def test_confidence_is_achieved() -> None:
    # Independent check of the formula: the failure probability (1 - b)^k must be <= 1 - z,
    # and k - 1 subsets must not suffice.
    for w in (0.3, 0.5, 0.8):
        for n in (2, 3, 4):
            for z in (0.9, 0.99, 0.999):
                k = trials_for_confidence(w, n, z)
                b = w**n
                assert (1 - b) ** k <= 1 - z + 1e-12
                assert (1 - b) ** (k - 1) > 1 - z


def test_consensus_threshold_rule() -> None:
    # t - n = 5 at least (Section II.C), and at least the expected number of good data.
    assert consensus_threshold(100, 3, 0.5) == 50
    assert consensus_threshold(10, 3, 0.5) == 8
    assert consensus_threshold(6, 3, 0.5) == 6  # capped at m
    assert consensus_threshold(10, 2, 0.7) == 7


def test_monte_carlo_trials_until_error_free_subset() -> None:
    """Draw real samples with UniformSampler from data of which a fraction w is good and
    count the subsets drawn until the first all-good one: mean ~ E(k), SD ~ SD(k)."""
    w, n = 0.5, 4
    m = 20_000  # large m: drawing without replacement is ~ independent Bernoulli(w)
    good = np.zeros(m, dtype=bool)
    good[: int(w * m)] = True
    runs, horizon = 4000, 320  # P(no good subset within 320) = (15/16)^320 ~ 1e-9
    sampler = UniformSampler(m, n, np.random.default_rng(12345))
    samples = sampler.draw(runs * horizon).reshape(runs, horizon, n)
    ok = good[samples].all(axis=2)
    assert ok.any(axis=1).all()
    k = ok.argmax(axis=1) + 1.0
    e, sd = expected_trials(w, n), trials_sd(w, n)
    # Standard error of the mean is sd / sqrt(runs) ~ 0.25; of the SD about 0.35.
    assert k.mean() == pytest.approx(e, abs=4 * sd / math.sqrt(runs))
    assert k.std(ddof=1) == pytest.approx(sd, abs=1.5)


def test_monte_carlo_geometric_sd_small_n() -> None:
    rng = np.random.default_rng(7)
    for w, n in ((0.8, 2), (0.6, 3)):
        b = w**n
        k = rng.geometric(b, size=200_000)
        assert k.mean() == pytest.approx(expected_trials(w, n), rel=0.01)
        assert k.std() == pytest.approx(trials_sd(w, n), rel=0.02)
