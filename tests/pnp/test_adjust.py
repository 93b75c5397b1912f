"""The final adjustment's standard deviations against simulated truth.

The observations are projected here with a pinhole written in the test and perturbed by noise
whose law the test knows: white, or white plus a spatially correlated field drawn by Cholesky
from an exponential covariance. Over many seeded trials the pose error over the reported std
must behave like a unit normal: within 1 in about 68 % of cases and within 2 in about 95 %.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from georeg import Camera, Pose

adjust_mod = importlib.import_module("georeg.pnp.adjust")

W, H, F = 1000, 800, 900.0
AXES = ("x", "y", "z", "heading", "pitch", "roll")


def _scene(rng: np.random.Generator, n: int) -> tuple[Pose, np.ndarray, np.ndarray, Camera]:
    cam = Camera(focal_px=F, size=(W, H))
    pose = Pose.from_heading_pitch_roll([500.0, -300.0, 1500.0], 35.0, -4.0, 3.0)
    # Pixels first, then their ground points on a hilly surface, so every point is seen.
    uv = np.column_stack([rng.uniform(20, W - 20, n), rng.uniform(20, H - 20, n)])
    cx, cy = (W - 1) / 2, (H - 1) / 2
    rays_cam = np.column_stack([(uv[:, 0] - cx) / F, (uv[:, 1] - cy) / F, np.ones(n)])
    rays = rays_cam @ pose.R  # camera -> world (R is world -> camera)
    X = np.empty((n, 3))
    for i, d in enumerate(rays):
        t = 1000.0
        for _ in range(30):  # fixed point on z = 80 sin(x / 300) cos(y / 250)
            p = pose.center + t * d
            z = 80.0 * np.sin(p[0] / 300.0) * np.cos(p[1] / 250.0)
            t = (z - pose.center[2]) / d[2]
        X[i] = pose.center + t * d
    return pose, X, uv, cam


def _project(pose: Pose, X: np.ndarray) -> np.ndarray:
    xc = (X - pose.center) @ pose.R.T
    return np.column_stack(
        [F * xc[:, 0] / xc[:, 2] + (W - 1) / 2, F * xc[:, 1] / xc[:, 2] + (H - 1) / 2]
    )


def _errors(adj: object, truth: Pose) -> dict[str, float]:
    p = adj.pose  # type: ignore[attr-defined]
    e = dict(zip(("x", "y", "z"), p.center - truth.center, strict=True))
    for k, a, b in zip(
        ("heading", "pitch", "roll"),
        p.heading_pitch_roll(),
        truth.heading_pitch_roll(),
        strict=True,
    ):
        e[k] = (a - b + 180.0) % 360.0 - 180.0
    return e


def _field(uv: np.ndarray, kernel: str, sigma_px: float, length_frac: float) -> np.ndarray:
    """Covariance (n, n) of a stationary field over the pixels, written here independently."""
    d = np.linalg.norm(uv[:, None] - uv[None], axis=-1) / (length_frac * np.hypot(W, H))
    if kernel == "exponential":
        return sigma_px**2 * np.exp(-d)
    return sigma_px**2 * np.exp(-0.5 * d**2)


def _trials(
    n_trials: int,
    n: int,
    white_px: float,
    corr_px: float,
    length_frac: float,
    kernel: str = "exponential",
) -> tuple[np.ndarray, list[float]]:
    z_all, corr_est = [], []
    for seed in range(n_trials):
        rng = np.random.default_rng(seed)
        truth, X, uv_true, cam = _scene(rng, n)
        np.testing.assert_allclose(_project(truth, X), uv_true, atol=1e-6)
        noise = rng.normal(0.0, white_px, (n, 2))
        if corr_px > 0:
            K = _field(uv_true, kernel, corr_px, length_frac)
            Lc = np.linalg.cholesky(K + 1e-9 * corr_px**2 * np.eye(n))
            noise += Lc @ rng.normal(size=(n, 2))
        cov = np.broadcast_to(np.eye(2) * white_px**2, (n, 2, 2))
        start = Pose.from_heading_pitch_roll(
            truth.center + [3.0, -2.0, 1.0], *np.add(truth.heading_pitch_roll(), 0.1)
        )
        adj = adjust_mod.adjust(start, X, uv_true + noise, cov, cam)
        e = _errors(adj, truth)
        z_all.append([e[a] / adj.std[a] for a in AXES])
        corr_est.append(float(adj.std_terms["correlated_error_px"]))
    return np.abs(np.array(z_all)), corr_est


def test_white_noise_std_is_calibrated_and_finds_no_correlation() -> None:
    z, corr = _trials(120, 60, 0.5, 0.0, 0.2)
    # 720 z-values: the binomial 99.9 % band around 68.3 % / 95.4 % is about +-6 / +-2.6 %.
    assert 0.62 <= np.mean(z <= 1) <= 0.75
    assert np.mean(z <= 2) >= 0.92
    # No field was added: the likelihood-ratio test (5 %) keeps none in about 95 % of the
    # trials (a binomial 99.9 % floor of ~88 % over 120), so the clamped REML estimate's
    # upward bias does not widen the std.
    assert np.mean(np.array(corr) == 0.0) >= 0.88


def test_correlated_noise_std_covers_the_error() -> None:
    z, corr = _trials(120, 60, 0.3, 0.6, 0.2)
    assert 0.60 <= np.mean(z <= 1) <= 0.78
    assert np.mean(z <= 2) >= 0.92
    # The estimated field's std is near the simulated 0.6 px (REML from ~120 residuals).
    assert 0.3 < np.median(corr) < 1.0


def test_smooth_correlated_noise_std_covers_the_error() -> None:
    """A smooth (Gaussian-covariance) field, as a warped reference gives: the candidates'
    likelihood-weighted covariance still covers it."""
    z, corr = _trials(120, 60, 0.3, 0.6, 0.2, kernel="gaussian")
    assert 0.60 <= np.mean(z <= 1) <= 0.78
    assert np.mean(z <= 2) >= 0.92
    assert 0.3 < np.median(corr) < 1.0


def test_boundary_likelihood_ratio_critical_value() -> None:
    # 1/2 chi2_0 + 1/2 chi2_1 at 5 %: P(chi2_1 > c) = 10 %, c = 2.7055 (chi-square tables).
    assert adjust_mod._boundary_lrt_critical(0.05, 1) == pytest.approx(2.7055, abs=1e-4)
    # Bonferroni over 8 candidates: P(chi2_1 > c) = 1.25 %, c = 6.2385.
    assert adjust_mod._boundary_lrt_critical(0.05, 8) == pytest.approx(6.2385, abs=1e-3)


def _similar_ground(X: np.ndarray, angle_rad: float, scale: float) -> np.ndarray:
    """The ground points turned about the vertical through their centroid and scaled."""
    c = X.mean(axis=0)
    ca, sa = np.cos(angle_rad), np.sin(angle_rad)
    Rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    return c + (1.0 + scale) * (X - c) @ Rz.T


def test_common_reference_error_is_a_similarity() -> None:
    """The common reference term: a shift, and a rotation and a scale of the size that moves
    the landmarks at their rms radius by the shift's sigma. Its pose std is checked against
    re-solving on a reference actually turned (scaled) by one sigma, noise free."""
    rng = np.random.default_rng(7)
    truth, X, uv, cam = _scene(rng, 80)
    cov = np.broadcast_to(np.eye(2) * 0.01, (80, 2, 2))
    s_xy, s_z = 2.0, 3.0
    common = np.diag([s_xy**2, s_xy**2, s_z**2])
    adj = adjust_mod.adjust(truth, X, uv, cov, cam, common_cov=common)
    terms = adj.std_terms["reference_common"]
    rho = np.sqrt(np.mean(np.sum((X[:, :2] - X[:, :2].mean(axis=0)) ** 2, axis=1)))
    step = s_xy / rho  # one sigma of the rotation (rad) and of the scale
    turned = adjust_mod.adjust(truth, _similar_ground(X, step, 0.0), uv, cov, cam)
    scaled = adjust_mod.adjust(truth, _similar_ground(X, 0.0, step), uv, cov, cam)
    e_rot, e_scale = _errors(turned, truth), _errors(scaled, truth)
    # Noise-free data: the re-solved pose follows the ground exactly (to Gauss-Newton's end).
    assert abs(e_rot["heading"]) == pytest.approx(np.degrees(step), rel=1e-6)
    assert abs(e_rot["pitch"]) < 1e-9 and abs(e_rot["roll"]) < 1e-9
    assert e_rot["z"] == pytest.approx(0.0, abs=1e-6)
    assert terms["heading"] == pytest.approx(abs(e_rot["heading"]), rel=1e-6)
    # The std is linear in the rotation; a finite turn by `step` differs from it in the
    # second order (cos(step) - 1 ~ step^2 / 2 of the lever arm): relative `step`.
    for k, s in (("x", s_xy), ("y", s_xy), ("z", s_z)):
        want = np.sqrt(s**2 + e_rot[k] ** 2 + e_scale[k] ** 2)
        assert terms[k] == pytest.approx(want, rel=step)
    for k in ("pitch", "roll"):
        assert terms[k] == pytest.approx(0.0, abs=1e-9)


def test_white_model_alone_does_not_cover_correlated_noise(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same correlated data with the white model error only (what the adjustment used
    before, and still uses below MIN_CORRELATED_POINTS) under-covers: the term is needed."""
    monkeypatch.setattr(adjust_mod, "MIN_CORRELATED_POINTS", 10**9)
    z, _ = _trials(120, 60, 0.3, 0.6, 0.2)
    assert np.mean(z <= 2) < 0.85


def test_common_rotation_and_scale_are_sized_over_the_reference_extent() -> None:
    """With the reference's rms radius given, the common rotation and scale are those that
    move that radius (not the landmarks') by the shift's sigma: three times the landmarks'
    radius turns the heading a third as much; a radius under theirs changes nothing."""
    rng = np.random.default_rng(7)
    truth, X, uv, cam = _scene(rng, 80)
    cov = np.broadcast_to(np.eye(2) * 0.01, (80, 2, 2))
    s_xy = 2.0
    common = np.diag([s_xy**2, s_xy**2, 0.0])
    rho = np.sqrt(np.mean(np.sum((X[:, :2] - X[:, :2].mean(axis=0)) ** 2, axis=1)))

    def terms(radius: float | None) -> dict[str, float]:
        adj = adjust_mod.adjust(truth, X, uv, cov, cam, common_cov=common, common_radius_m=radius)
        return adj.std_terms["reference_common"]

    own, wide, narrow = terms(None), terms(3.0 * rho), terms(0.5 * rho)
    assert wide["heading"] == pytest.approx(own["heading"] / 3.0, rel=1e-9)
    # z moves with the scale only (no vertical shift here): a third as much too.
    assert wide["z"] == pytest.approx(own["z"] / 3.0, rel=1e-9)
    # x keeps the whole shift; the similarity's part of its variance falls by 9.
    sim = own["x"] ** 2 - s_xy**2
    assert wide["x"] == pytest.approx(np.sqrt(s_xy**2 + sim / 9.0), rel=1e-9)
    assert narrow == pytest.approx(own, rel=1e-12)


def _tail_trial(seed: int, reject_sigma: float | None) -> tuple[dict, dict, np.ndarray, np.ndarray]:
    """80 points with 0.3 px white noise, 8 of them displaced a further 5-8 sigma (the
    moderate tail a loose consensus gate keeps): the errors of the adjustment with
    ``reject_sigma`` and of least squares on the 72 clean points (the oracle), which points
    the adjustment kept, and which were displaced."""
    rng = np.random.default_rng(1000 + seed)
    n, s = 80, 0.3
    truth, X, uv, cam = _scene(rng, n)
    noise = rng.normal(0.0, s, (n, 2))
    bad = np.zeros(n, bool)
    bad[rng.choice(n, 8, replace=False)] = True
    ang = rng.uniform(0.0, 2 * np.pi, bad.sum())
    noise[bad] += (
        s * rng.uniform(5.0, 8.0, bad.sum())[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    )
    cov = np.broadcast_to(np.eye(2) * s**2, (n, 2, 2))
    adj = adjust_mod.adjust(truth, X, uv + noise, cov, cam, reject_sigma=reject_sigma)
    clean = ~bad
    oracle = adjust_mod.adjust(
        truth, X[clean], uv[clean] + noise[clean], cov[clean], cam, reject_sigma=None
    )
    return _errors(adj, truth), _errors(oracle, truth), adj.inliers, bad


def test_screening_sets_aside_a_tail_and_recovers_the_clean_fit() -> None:
    """Data snooping with a robust scale: the displaced points are set aside, the clean ones
    kept, and the pose is as good as least squares on the clean points alone, where keeping
    the tail costs accuracy."""
    rms = {"screened": [], "kept whole": [], "oracle": []}
    recall, false_share = [], []
    for seed in range(30):
        e, e_oracle, keep, bad = _tail_trial(seed, 3.0)
        e_all, *_ = _tail_trial(seed, None)
        for name, err in (("screened", e), ("kept whole", e_all), ("oracle", e_oracle)):
            rms[name].append(np.hypot(err["x"], err["y"]))
        recall.append(np.mean(~keep[bad]))
        false_share.append(np.mean(~keep[~bad]))
    r = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in rms.items()}
    # A point displaced 5 sigma or more passes the 3-sigma bound (3.44 in 2-D) with under
    # 10 % chance; a clean one is set aside with 0.27 % (a little more, as the median of a
    # sample with a tail is larger than the clean one's).
    assert np.mean(recall) >= 0.9
    assert np.mean(false_share) <= 0.02
    assert r["screened"] <= 1.1 * r["oracle"]
    assert r["kept whole"] >= 1.2 * r["oracle"]


def test_screening_leaves_clean_data_alone() -> None:
    """White noise only: about 0.27 % of the points beyond 3 sigma, so nearly none is set
    aside, and the pose is the unscreened one where none is."""
    aside = []
    for seed in range(40):
        rng = np.random.default_rng(2000 + seed)
        truth, X, uv, cam = _scene(rng, 60)
        obs = uv + rng.normal(0.0, 0.5, (60, 2))
        cov = np.broadcast_to(np.eye(2) * 0.25, (60, 2, 2))
        adj = adjust_mod.adjust(truth, X, obs, cov, cam)
        aside.append(np.mean(~adj.inliers))
        if adj.inliers.all():
            plain = adjust_mod.adjust(truth, X, obs, cov, cam, reject_sigma=None)
            np.testing.assert_allclose(adj.pose.center, plain.pose.center, atol=1e-9)
    # 2400 points at 0.27 %: about 6.5 expected; a binomial 99.9 % ceiling near 0.7 %.
    assert np.mean(aside) <= 0.01


def test_screening_bound_is_the_2d_radius_of_the_1d_tail() -> None:
    # P(chi2_2 > r^2) = exp(-r^2 / 2) = P(|N(0, 1)| > 3) = 0.0026998: r = 3.4393.
    assert adjust_mod.screening_bound(3.0) == pytest.approx(3.4393, abs=1e-4)
