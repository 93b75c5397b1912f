"""RANSAC engine: the paper's Figure 1 and Section II.D example, circles with gross errors,
stopping rules, determinism, failure reporting, MSAC/LO, PROSAC and alternatives."""

from __future__ import annotations

import numpy as np
import pytest

from georeg.errors import InputError
from georeg.robust import Circle2D, Line2D, RansacResult, ransac, trials_for_confidence

# Figure 1: seven points, the last, (10, 2), is the gross error.
FIG1 = np.array([(0, 0), (1, 1), (2, 2), (3, 2), (3, 3), (4, 4), (10, 2)], dtype=float)

# The table "Successive Least Squares Approximations" / "Computation of Residuals".
FIG1_ITERATIONS = [
    # (data set (1-based), intercept, slope, {point: |residual|})
    (
        [1, 2, 3, 4, 5, 6, 7],
        1.48,
        0.16,
        {1: 1.48, 2: 0.64, 3: 0.20, 4: 0.05, 5: 1.05, 6: 1.89, 7: 1.06},
    ),
    ([1, 2, 3, 4, 5, 7], 1.25, 0.13, {1: 1.25, 2: 0.38, 3: 0.49, 4: 0.36, 5: 1.36, 7: 0.57}),
    ([1, 2, 3, 4, 7], 0.96, 0.14, {1: 0.96, 2: 0.10, 3: 0.76, 4: 0.63, 7: 0.33}),
    ([2, 3, 4, 7], 1.51, 0.06, {2: 0.57, 3: 0.37, 4: 0.31, 7: 0.11}),
]


def _near(value: float, printed: float) -> bool:
    return abs(value - printed) <= 0.005 + 1e-9


def test_figure1_least_squares_heuristic_fails_as_printed() -> None:
    """Ordinary least squares of y on x, deleting the worst (vertical) residual while it
    exceeds .8, reproduces the four printed iterations and ends with {2, 3, 4, 7}."""
    keep = list(range(7))
    for data_set, a_printed, b_printed, res_printed in FIG1_ITERATIONS:
        assert [i + 1 for i in keep] == data_set
        slope, intercept = np.polyfit(FIG1[keep, 0], FIG1[keep, 1], 1)
        assert _near(intercept, a_printed) and _near(slope, b_printed), (intercept, slope)
        res = np.abs(FIG1[:, 1] - (intercept + slope * FIG1[:, 0]))
        for point, r in res_printed.items():
            assert _near(res[point - 1], r), (data_set, point, res[point - 1], r)
        worst = keep[int(np.argmax(res[keep]))]
        if res[worst] <= 0.8:
            break
        keep.remove(worst)
    assert [i + 1 for i in keep] == [2, 3, 4, 7]  # includes the gross error (10, 2)


def _check_fig1_consensus(r: RansacResult) -> None:
    assert r.success
    assert r.inliers.tolist() == [True] * 6 + [False]
    # The reported line is the total-least-squares line of the six valid points: independent
    # computation from the principal axis of their scatter.
    p = FIG1[:6]
    c = p.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((p - c).T))
    normal = evecs[:, 0]
    assert abs(abs(r.params[:2] @ normal) - 1) < 1e-9
    dist_tls = np.abs((p - c) @ normal)
    assert np.all(dist_tls <= 0.8)  # the six valid points are within tolerance of their line
    assert np.allclose(Line2D().residuals(r.params, FIG1)[0, :6], dist_tls, atol=1e-9)
    # ... and the gross error is far from it.
    assert abs((FIG1[6] - c) @ normal) > 0.8


def test_figure1_ransac_random() -> None:
    """Section II.D: tolerance .8 (perpendicular distance), pairs of points."""
    r = ransac(FIG1, Line2D(), 0.8, seed=0)
    _check_fig1_consensus(r)
    assert r.n_inliers == 6


def test_figure1_ransac_all_21_pairs() -> None:
    r = ransac(FIG1, Line2D(), 0.8, sampler="exhaustive", local_optimization=False)
    assert r.trials == 21 and r.stopped_by == "exhausted"
    _check_fig1_consensus(r)


def test_figure1_two_or_three_trials() -> None:
    """ "We should expect to find a suitable consensus set within two or three trials": of the
    21 pairs, the 10 drawn from the five points on y = x give the six-point consensus (the
    point (3, 2) is 1/sqrt(2) = .71 from y = x), so trials ~ geometric with p = 10/21."""
    trials = [
        ransac(
            FIG1, Line2D(), 0.8, seed=s, min_consensus=6, batch_size=1, local_optimization=False
        ).trials
        for s in range(300)
    ]
    p = 10 / 21
    sd = np.sqrt(1 - p) / p
    assert np.mean(trials) == pytest.approx(1 / p, abs=4 * sd / np.sqrt(300))


def _circle_data(
    seed: int, m: int = 300, outlier_frac: float = 0.5, noise: float = 0.05
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-5, 5, 2)
    radius = rng.uniform(3, 8)
    theta = rng.uniform(0, 2 * np.pi, m)
    pts = centre + radius * np.column_stack([np.cos(theta), np.sin(theta)])
    pts += rng.normal(0, noise, (m, 2))
    out = rng.random(m) < outlier_frac
    pts[out] = centre + rng.uniform(-2 * radius, 2 * radius, (out.sum(), 2))
    return pts, out, centre, radius


def test_circle_with_gross_errors_success_rate() -> None:
    ok = 0
    for s in range(20):
        pts, out, centre, radius = _circle_data(s)
        r = ransac(pts, Circle2D(), 0.2, seed=100 + s)
        err_c = np.linalg.norm(r.params[:2] - centre)
        err_r = abs(r.params[2] - radius)
        # Inliers found should be (nearly) exactly the true inliers; error at noise level.
        recall = np.mean(r.inliers[~out])
        ok += bool(r.success and err_c < 0.05 and err_r < 0.05 and recall > 0.97)
    assert ok == 20


def test_circle_fit_is_geometric_least_squares() -> None:
    # Noise-free points on an arc: the refined fit must recover the circle exactly, and
    # the Kasa+Gauss-Newton fit must be a stationary point of the geometric cost.
    theta = np.linspace(0.2, 1.5, 30)
    pts = np.column_stack([2 + 4 * np.cos(theta), -1 + 4 * np.sin(theta)])
    p = Circle2D().fit(pts, np.ones(30, dtype=bool))
    assert p is not None and np.allclose(p, [2, -1, 4], atol=1e-9)
    rng = np.random.default_rng(0)
    noisy = pts + rng.normal(0, 0.05, pts.shape)
    q = Circle2D().fit(noisy, np.ones(30, dtype=bool))
    assert q is not None
    d = noisy - q[:2]
    dist = np.linalg.norm(d, axis=1)
    res = dist - q[2]
    grad = np.array([-(res * d[:, 0] / dist).sum(), -(res * d[:, 1] / dist).sum(), -res.sum()])
    assert np.max(np.abs(grad)) < 1e-8
    # Collinear data: no circle.
    line = np.column_stack([np.arange(5.0), 2 * np.arange(5.0)])
    assert Circle2D().fit(line, np.ones(5, dtype=bool)) is None
    assert Circle2D().is_degenerate_sample(line, np.array([[0, 1, 2]])).all()


def test_determinism() -> None:
    pts, *_ = _circle_data(3)
    a = ransac(pts, Circle2D(), 0.2, seed=7)
    b = ransac(pts, Circle2D(), 0.2, seed=7)
    assert np.array_equal(a.params, b.params)
    assert np.array_equal(a.inliers, b.inliers)
    assert (a.trials, a.hypotheses, a.score) == (b.trials, b.hypotheses, b.score)
    others = [ransac(pts, Circle2D(), 0.2, seed=s, local_optimization=False) for s in range(8)]
    assert len({o.trials for o in others}) > 1  # different seeds take different paths


def test_adaptive_stopping_uses_fewer_trials_when_w_is_high() -> None:
    hi, *_ = _circle_data(1, outlier_frac=0.1)
    lo, *_ = _circle_data(1, outlier_frac=0.6)
    r_hi = ransac(hi, Circle2D(), 0.2, seed=0, batch_size=1)
    r_lo = ransac(lo, Circle2D(), 0.2, seed=0, batch_size=1)
    assert r_hi.stopped_by == r_lo.stopped_by == "confidence"
    assert r_hi.trials < r_lo.trials
    # With ~90 % inliers the adaptive count is that of w ~ .9, far below the 10000 cap.
    assert r_hi.trials <= trials_for_confidence(0.85, 3, 0.99)
    # With w known the count is fixed by theory.
    r_fixed = ransac(
        lo, Circle2D(), 0.2, seed=0, batch_size=1, inlier_ratio=0.4, min_consensus=10**6
    )
    assert r_fixed.trials == trials_for_confidence(0.4, 3, 0.99)


def test_min_consensus_early_stop() -> None:
    pts, out, *_ = _circle_data(2, outlier_frac=0.5)
    full = ransac(pts, Circle2D(), 0.2, seed=1, confidence=0.9999, batch_size=4)
    early = ransac(pts, Circle2D(), 0.2, seed=1, confidence=0.9999, batch_size=4, min_consensus=100)
    assert early.stopped_by == "consensus" and early.min_consensus == 100
    assert early.trials < full.trials
    assert early.n_inliers >= 100
    # Default t from inlier_ratio: the Section II.C rule.
    r = ransac(pts, Circle2D(), 0.2, seed=1, inlier_ratio=0.3)
    assert r.min_consensus == int(np.ceil(0.3 * len(pts)))


def test_failure_is_reported_not_raised() -> None:
    rng = np.random.default_rng(0)
    noise = rng.uniform(0, 100, (60, 2))
    r = ransac(noise, Circle2D(), 0.01, seed=0, min_inliers=20, max_trials=300)
    assert not r.success and "min_inliers=20" in r.reason
    assert r.inliers.shape == (60,)
    # All samples degenerate: no model at all.
    line = np.column_stack([np.arange(10.0), np.arange(10.0)])
    r = ransac(line, Circle2D(), 0.1, seed=0, max_trials=50)
    assert not r.success and r.params is None and "no model" in r.reason
    # Too few data.
    r = ransac(FIG1[:2], Circle2D(), 0.1)
    assert not r.success and "needs 3" in r.reason


def test_input_validation() -> None:
    with pytest.raises(InputError):
        ransac(FIG1, Line2D(), 0.0)
    with pytest.raises(InputError):
        ransac(FIG1, Line2D(), 0.8, confidence=1.0)
    with pytest.raises(InputError):
        ransac(FIG1, Line2D(), 0.8, scoring="lmeds")
    with pytest.raises(InputError):
        ransac(FIG1, Line2D(), 0.8, max_trials=0)
    with pytest.raises(InputError):
        ransac(FIG1[:, :1], Line2D(), 0.8)
    with pytest.raises(InputError):
        ransac(FIG1, Line2D(), 0.8, quality=np.ones(3))
    with pytest.raises(InputError, match="lo_candidates"):
        ransac(FIG1, Line2D(), 0.8, lo_candidates="every")


def _line_error(params: np.ndarray, normal: np.ndarray, offset: float) -> float:
    p = params if params[:2] @ normal > 0 else -params
    return float(np.linalg.norm(p[:2] - normal) + abs(p[2] - offset))


def test_msac_and_local_optimization_do_not_hurt_accuracy() -> None:
    """On a small trial budget, LO and MSAC give equal or better line estimates on average."""
    errs: dict[str, list[float]] = {"plain": [], "lo": [], "msac": []}
    for s in range(30):
        rng = np.random.default_rng(s)
        m = 200
        angle = rng.uniform(0, np.pi)
        normal = np.array([np.cos(angle), np.sin(angle)])
        offset = rng.uniform(-3, 3)
        t = rng.uniform(-10, 10, m)
        pts = -offset * normal + t[:, None] * np.array([-normal[1], normal[0]])
        pts += rng.normal(0, 0.1, (m, 2))
        out = rng.random(m) < 0.4
        pts[out] = rng.uniform(-12, 12, (out.sum(), 2))
        kw = dict(seed=1000 + s, max_trials=6, batch_size=6, final_iterations=0)
        plain = ransac(pts, Line2D(), 0.3, local_optimization=False, **kw)
        lo = ransac(pts, Line2D(), 0.3, local_optimization=True, **kw)
        msac = ransac(pts, Line2D(), 0.3, local_optimization=True, scoring="msac", **kw)
        errs["plain"].append(_line_error(plain.params, normal, offset))
        errs["lo"].append(_line_error(lo.params, normal, offset))
        errs["msac"].append(_line_error(msac.params, normal, offset))
    med = {k: float(np.median(v)) for k, v in errs.items()}
    assert med["lo"] <= med["plain"] * 1.001
    assert med["msac"] <= med["plain"] * 1.001


def test_prosac_needs_fewer_trials_on_high_outlier_problem() -> None:
    uni, pro = [], []
    for s in range(10):
        pts, out, *_ = _circle_data(50 + s, m=400, outlier_frac=0.85)
        rng = np.random.default_rng(s)
        # Informative quality: inliers tend to score higher (but overlap with outliers).
        quality = np.where(out, 0.0, 1.0) + rng.normal(0, 0.6, len(pts))
        t = int(0.9 * (~out).sum())
        kw = dict(seed=s, min_consensus=t, max_trials=20_000, batch_size=1)
        kw["local_optimization"] = False  # count the trials of the bare samplers
        r_u = ransac(pts, Circle2D(), 0.2, **kw)
        r_p = ransac(pts, Circle2D(), 0.2, quality=quality, **kw)
        assert r_u.success and r_p.success
        uni.append(r_u.trials)
        pro.append(r_p.trials)
    # Uniform needs ~ E(k) = .15**-3 ~ 300 subsets; PROSAC starts among the best-ranked data.
    assert 100 < np.median(uni) < 900
    assert np.median(pro) * 10 < np.median(uni)


class _TwoPerSample:
    """A multi-solution model (like P3P): every sample gives the line through it and a wrong
    line, and samples whose first index is even give nothing at all."""

    sample_size = 2

    def __init__(self) -> None:
        self.line = Line2D()

    def fit_minimal(self, data: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        keep = np.flatnonzero(samples[:, 0] % 2 == 1)
        p, owner = self.line.fit_minimal(data, samples[keep])
        wrong = p.copy()
        wrong[:, 2] += 50.0
        return np.concatenate([wrong, p]), np.concatenate([keep[owner], keep[owner]])

    def residuals(
        self, params: np.ndarray, data: np.ndarray, index: np.ndarray | None = None
    ) -> np.ndarray:
        return self.line.residuals(params, data, index)

    def fit(self, data: np.ndarray, inliers: np.ndarray, init: np.ndarray | None = None):
        return self.line.fit(data, inliers, init)


def test_multiple_or_no_hypotheses_per_sample() -> None:
    r = ransac(FIG1, _TwoPerSample(), 0.8, sampler="exhaustive")
    # Pairs (i, j), i < j, with i odd (0-based): i = 1, 3, 5 -> 5 + 3 + 1 = 9 pairs, 2 each.
    assert r.trials == 21 and r.hypotheses == 18
    assert r.inliers.tolist() == [True] * 6 + [False]


def test_spread_and_preview_options_still_find_the_circle() -> None:
    pts, out, centre, radius = _circle_data(9)
    for kw in (
        dict(spread=pts),
        dict(preview=1),
        dict(preview=2, spread=pts, quality=(~out).astype(float)),
    ):
        r = ransac(pts, Circle2D(), 0.2, seed=3, **kw)
        assert r.success
        assert np.linalg.norm(r.params[:2] - centre) < 0.05 and abs(r.params[2] - radius) < 0.05


def test_alternatives_report_a_second_structure() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(-10, 10, 120)
    line_a = np.column_stack([t[:70], 0.5 * t[:70] + 1])  # 70 points on y = .5 x + 1
    line_b = np.column_stack([t[70:], -2 * t[70:] + 3])  # 50 points on y = -2 x + 3
    pts = np.vstack([line_a, line_b]) + rng.normal(0, 0.02, (120, 2))
    r = ransac(pts, Line2D(), 0.1, seed=1, confidence=0.999)
    assert r.n_inliers >= 68 and r.inliers[:70].mean() > 0.95
    assert r.alternatives, "the 50-point line should be reported"
    params, count = r.alternatives[0]
    assert 45 <= count <= 52
    b, a = Line2D.slope_intercept(params)[::-1]
    assert b == pytest.approx(-2, abs=0.05) and a == pytest.approx(3, abs=0.2)


def test_models_follow_the_protocol_and_are_public() -> None:
    import georeg
    from georeg.robust import RansacModel

    assert georeg.Line2D is Line2D and georeg.Circle2D is Circle2D
    assert isinstance(Line2D(), RansacModel) and isinstance(Circle2D(), RansacModel)


class _Mean1D:
    """A location with unit noise: one datum is a hypothesis, the fit is the mean."""

    sample_size = 1

    def fit_minimal(self, data, samples):  # type: ignore[no-untyped-def]
        return data[samples[:, 0]][:, None], np.arange(samples.shape[0])

    def residuals(self, params, data, index=None):  # type: ignore[no-untyped-def]
        x = data if index is None else data[index]
        return np.abs(x[None, :] - params[:, :1])

    def fit(self, data, inliers, init=None):  # type: ignore[no-untyped-def]
        return np.array([data[inliers].mean()]) if inliers.any() else None


class _Mean1DLeaveOneOut(_Mean1D):
    def deleted_residuals(self, params, data, inliers):  # type: ignore[no-untyped-def]
        # The mean of the k - 1 others predicts a member with variance 1 / (k - 1), its own
        # datum has variance 1: the distance is the gap over sqrt(1 + 1 / (k - 1)).
        k = int(inliers.sum())
        others = (data[inliers].sum() - data) / (k - 1)
        return np.where(inliers, np.abs(data - others) / np.sqrt(1.0 + 1.0 / (k - 1)), 0.0)


def test_local_optimization_drops_a_gross_error_its_fit_has_absorbed() -> None:
    """Six unit-noise data around 0 and a gross error at 3.4, tolerance 3 (3 sigma). The mean
    of all seven, 0.49, holds the gross error within 3 of it (a fixed point of least squares
    on the consensus), but the mean of the other six predicts it 3.4 off, 3.15 sigma once the
    prediction's own variance 1/6 is counted: the leave-one-out test drops it, and the clean
    fixed point has the lower truncated cost (2.5 + 9 against 12.4)."""
    data = np.array([0.5, -1.0, -0.5, 0.0, 0.0, 1.0, 3.4])
    kw = dict(sampler="exhaustive", max_trials=1, scoring="msac", seed=0)
    # The only hypothesis, 0.5, holds all seven; its refit keeps them.
    plain = ransac(data, _Mean1D(), 3.0, **kw)
    assert plain.inliers.all() and plain.params[0] == pytest.approx(data.mean())
    pruned = ransac(data, _Mean1DLeaveOneOut(), 3.0, **kw)
    np.testing.assert_array_equal(pruned.inliers, np.arange(7) < 6)
    assert pruned.params[0] == pytest.approx(0.0, abs=1e-12)
    assert pruned.fixed_point and pruned.score == pytest.approx(2.5 + 3.0**2)
