"""P3P solvers against the paper's Figure 5 example and synthetic poses with known truth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from georeg.errors import DegenerateInputError, InputError
from georeg.pnp.p3p import (
    center_from_legs,
    fischler_bolles_legs,
    fischler_bolles_quartic,
    iterative_legs,
    p3p,
    p3p_batch,
    p3p_fischler_bolles_batch,
    p3p_kneip_batch,
)
from georeg.rotation import rotation_from_hpr, rotvec_to_matrix

METHODS = ["fischler-bolles", "iterative", "lambda-twist", "kneip"]
R3 = 2 * np.sqrt(3.0)
COS = 20 / 32
# Appendix A.b, columns ROOT a b y c: the leg triples (a, b, c).
FIG5_LEGS = sorted([(4.0, 4.0, 4.0), (4.0, 4.0, 1.0), (1.0, 4.0, 4.0), (4.0, 1.0, 4.0)])


def _sorted_legs(legs: list) -> list:
    """Sort leg triples robustly against last-digit noise."""
    return sorted(legs, key=lambda t: tuple(round(v, 4) for v in t))


# ---------------------------------------------------------------------------------------
# Appendix A.b worked example (Figure 5)
# ---------------------------------------------------------------------------------------
def test_figure5_quartic_coefficients() -> None:
    G = fischler_bolles_quartic(R3, R3, R3, COS, COS, COS)
    np.testing.assert_allclose(G, [-0.5625, 3.515625, -5.90625, 3.515625, -0.5625], atol=1e-12)


def test_figure5_quartic_roots() -> None:
    G = fischler_bolles_quartic(R3, R3, R3, COS, COS, COS)
    roots = np.sort(np.roots(G).real)
    # The double root at 1 is only determined to ~sqrt(eps).
    np.testing.assert_allclose(roots, [0.25, 1.0, 1.0, 4.0], atol=1e-6)
    for r in (0.25, 1.0, 4.0):
        assert abs(np.polyval(G, r)) < 1e-12


def test_figure5_legs_closed_form() -> None:
    legs = fischler_bolles_legs(R3, R3, R3, COS, COS, COS)
    assert len(legs) == 4
    np.testing.assert_allclose(_sorted_legs(legs), FIG5_LEGS, atol=1e-6)


def test_figure5_legs_iterative() -> None:
    legs = iterative_legs(R3, R3, R3, COS, COS, COS)
    assert len(legs) == 4
    np.testing.assert_allclose(_sorted_legs(legs), FIG5_LEGS, atol=1e-9)


def _figure5_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Equilateral base of side 2 sqrt(3) (circumradius 2) at z = 0, L above at legs 4."""
    ang = np.radians([90.0, 210.0, 330.0])
    X = np.stack([2 * np.cos(ang), 2 * np.sin(ang), np.zeros(3)], axis=1) + [1000.0, 2000.0, 0]
    L = np.array([1000.0, 2000.0, np.sqrt(16.0 - 4.0)])
    R = np.diag([1.0, -1.0, -1.0])  # looking straight down
    F = (X - L) @ R.T
    return X, F, R, L


KNEIP_FIG5 = pytest.mark.xfail(
    strict=True,
    reason="Kneip's quartic in cos(theta) has a double root where Figure 5's solutions "
    "(1, 4, 4) and (4, 1, 4) share theta, and alpha(theta) cannot separate them: 2 of 4 found",
)


@pytest.mark.parametrize(
    "method", [m if m != "kneip" else pytest.param(m, marks=KNEIP_FIG5) for m in METHODS]
)
def test_figure5_tetrahedron_all_four_solutions(method: str) -> None:
    X, F, R, L = _figure5_scene()
    sols = p3p(X, F, method=method)  # type: ignore[arg-type]
    assert len(sols) == 4
    legs = [tuple(np.linalg.norm(X - s.center, axis=1)) for s in sols]
    np.testing.assert_allclose(_sorted_legs(legs), FIG5_LEGS, atol=1e-6)
    # the true pose is among them
    assert min(np.abs(s.center - L).max() + np.abs(s.R - R).max() for s in sols) < 1e-6
    for s in sols:
        _assert_reprojects(s.R, s.center, X, F)


def test_center_from_legs_figure5_both_sides_and_handedness() -> None:
    X, F, _, L = _figure5_scene()
    c = center_from_legs(X[0], X[1], X[2], 4.0, 4.0, 4.0)
    assert c.shape == (2, 3)
    h = np.sqrt(12.0)
    # AB x AC points up for this counter-clockwise triangle: candidate 0 above, 1 below.
    np.testing.assert_allclose(c[0], L, atol=1e-9)
    np.testing.assert_allclose(c[1], L - [0, 0, 2 * h], atol=1e-9)
    np.testing.assert_allclose(center_from_legs(X[0], X[1], X[2], 4.0, 4.0, 4.0, F), L, atol=1e-9)
    # mirrored rays (a reflected camera) select the other side
    Fm = F * [1.0, 1.0, -1.0]
    np.testing.assert_allclose(
        center_from_legs(X[0], X[1], X[2], 4.0, 4.0, 4.0, Fm), c[1], atol=1e-9
    )


# ---------------------------------------------------------------------------------------
# synthetic problems
# ---------------------------------------------------------------------------------------
def _assert_reprojects(R: np.ndarray, C: np.ndarray, X: np.ndarray, F: np.ndarray) -> None:
    Xc = (X - C) @ R.T
    assert np.all(Xc[:, 2] > 0)
    u = Xc / np.linalg.norm(Xc, axis=1)[:, None]
    f = F / np.linalg.norm(F, axis=1)[:, None]
    np.testing.assert_allclose(u, f, atol=1e-7)


def _random_problem(seed: int, aerial: bool = False) -> tuple[np.ndarray, ...]:
    """A well-conditioned (or aerial-like) problem: world points, bearings, R, C, scale."""
    rng = np.random.default_rng(seed)
    if aerial:
        R = rotation_from_hpr(rng.uniform(0, 360), rng.uniform(-15, 15), rng.uniform(-15, 15))
        C = np.array([500_000.0, 4_500_000.0, 0.0]) + rng.uniform(-500, 500, 3)
        C[2] = rng.uniform(1500, 2500)
        while True:
            xy = C[:2] + rng.uniform(-600, 600, (3, 2))
            X = np.c_[xy, rng.normal(0, 10, 3)]
            a = np.linalg.norm(np.cross(X[1] - X[0], X[2] - X[0]))
            if a > 0.1 * 600**2:
                break
    else:
        R = rotvec_to_matrix(rng.normal(size=3))
        C = rng.uniform(-100, 100, 3)
        while True:
            Xc = np.c_[rng.uniform(-1, 1, (3, 2)), np.ones(3)] * rng.uniform(2, 6, (3, 1))
            X = Xc @ R + C
            a = np.linalg.norm(np.cross(X[1] - X[0], X[2] - X[0]))
            if a > 0.2:
                break
    F = (X - C) @ R.T
    F = F * rng.uniform(0.5, 2.0, (3, 1))  # bearings need not be unit
    scale = float(np.max(np.linalg.norm(X - C, axis=1)))
    return X, F, R, C, scale


def _best_error(sols: list, R: np.ndarray, C: np.ndarray, scale: float) -> tuple[float, float]:
    errs = [(np.abs(s.R - R).max(), np.abs(s.center - C).max() / scale) for s in sols]
    return min(errs, key=lambda e: e[0] + e[1]) if errs else (np.inf, np.inf)


@pytest.mark.parametrize("method", METHODS)
@settings(derandomize=True, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_pose_recovered(method: str, seed: int) -> None:
    X, F, R, C, scale = _random_problem(seed)
    sols = p3p(X, F, method=method)  # type: ignore[arg-type]
    assert 1 <= len(sols) <= 4
    eR, eC = _best_error(sols, R, C, scale)
    assert eR < 1e-6 and eC < 1e-6
    for s in sols:
        _assert_reprojects(s.R, s.center, X, F)


@pytest.mark.parametrize("method", METHODS)
@settings(derandomize=True, max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_aerial_utm_pose_recovered(method: str, seed: int) -> None:
    X, F, R, C, scale = _random_problem(seed, aerial=True)
    sols = p3p(X, F, method=method)  # type: ignore[arg-type]
    assert 1 <= len(sols) <= 4
    eR, eC = _best_error(sols, R, C, scale)
    assert eR < 1e-6 and eC < 1e-6
    for s in sols:
        _assert_reprojects(s.R, s.center, X, F)


@pytest.mark.parametrize("method", ["lambda-twist", "iterative", "kneip"])
@settings(derandomize=True, max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_narrow_field_of_view(method: str, seed: int) -> None:
    """1 degree field of view from 2 km: nearly parallel rays (FB's quartic is too ill-posed)."""
    rng = np.random.default_rng(seed)
    R = rotation_from_hpr(rng.uniform(0, 360), rng.uniform(-10, 10), rng.uniform(-10, 10))
    C = np.array([600_000.0, 5_100_000.0, 2000.0])
    while True:
        xy = rng.uniform(-0.009, 0.009, (3, 2))
        if abs(np.linalg.det(np.c_[xy, np.ones(3)])) > 1e-4:
            break
    rays = np.c_[xy, np.ones(3)] @ R
    X = C + ((rng.normal(0, 1, 3) - C[2]) / rays[:, 2])[:, None] * rays
    F = (X - C) @ R.T
    sols = p3p(X, F, method=method)  # type: ignore[arg-type]
    eR, eC = _best_error(sols, R, C, 2000.0)
    assert eR < 1e-6 and eC < 1e-6


@pytest.mark.parametrize("seed", range(12))
def test_iterative_coarse_scan_finds_close_pairs(seed: int) -> None:
    """Close solution pairs inside one scan cell are found via the extremum search."""
    X, F, *_ = _random_problem(seed, aerial=True)
    Xc = X - X.mean(axis=0)
    f = F / np.linalg.norm(F, axis=1)[:, None]
    d = [np.linalg.norm(Xc[i] - Xc[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    c = [f[i] @ f[j] for i, j in ((0, 1), (0, 2), (1, 2))]
    fine = iterative_legs(*d, *c, n_scan=1 << 16)
    coarse = iterative_legs(*d, *c, n_scan=24)
    assert len(coarse) == len(fine) >= 1
    np.testing.assert_allclose(_sorted_legs(coarse), _sorted_legs(fine), rtol=1e-9)


@pytest.mark.parametrize("fn", [p3p_batch, p3p_fischler_bolles_batch, p3p_kneip_batch])
def test_batch_matches_truth_and_scalar(fn) -> None:  # type: ignore[no-untyped-def]
    probs = [_random_problem(s, aerial=s % 2 == 0) for s in range(200)]
    X = np.stack([p[0] for p in probs])
    F = np.stack([p[1] for p in probs])
    R, C, valid = fn(X, F)
    assert R.shape == (200, 4, 3, 3) and C.shape == (200, 4, 3) and valid.shape == (200, 4)
    # valid slots come first
    assert np.all(valid[:, 1:] <= valid[:, :-1])
    for i, (_, _, Rt, Ct, scale) in enumerate(probs):
        e = [
            max(np.abs(R[i, j] - Rt).max(), np.abs(C[i, j] - Ct).max() / scale)
            for j in range(4)
            if valid[i, j]
        ]
        assert e and min(e) < 1e-6
        assert np.all(np.isnan(C[i, ~valid[i]]))
    # the scalar API returns the same solution set
    name = {p3p_batch: "lambda-twist", p3p_kneip_batch: "kneip"}.get(fn, "fischler-bolles")
    sols = p3p(X[3], F[3], method=name)  # type: ignore[arg-type]
    assert len(sols) == valid[3].sum()


def test_batch_tolerates_degenerate_and_nan_rows() -> None:
    X, F, *_ = _random_problem(1)
    Xb = np.stack([X, X, X])
    Fb = np.stack([F, F, F])
    Xb[1, 2] = Xb[1, 0] + 2 * (Xb[1, 1] - Xb[1, 0])  # collinear
    Fb[2, 0, 0] = np.nan
    _, _, valid = p3p_batch(Xb, Fb)
    assert valid[0].any() and not valid[1].any() and not valid[2].any()


def test_points_behind_camera_give_no_solution() -> None:
    X, F, *_ = _random_problem(5)
    for m in METHODS:
        assert p3p(X, -F, method=m) == []  # type: ignore[arg-type]


def test_bad_input_raises() -> None:
    X, F, *_ = _random_problem(2)
    with pytest.raises(InputError, match="world_points"):
        p3p(X[:2], F)
    with pytest.raises(InputError, match="NaN"):
        p3p(np.where(np.eye(3) > 0, np.nan, X), F)
    with pytest.raises(InputError, match="zero"):
        p3p(X, np.zeros((3, 3)))
    with pytest.raises(DegenerateInputError, match="collinear"):
        p3p(np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]]), F)
    with pytest.raises(InputError, match="method"):
        p3p(X, F, method="nope")  # type: ignore[arg-type]
