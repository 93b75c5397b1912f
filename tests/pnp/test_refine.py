"""Pose refinement and covariances, checked against known poses and Monte-Carlo statistics."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _pnp_scenes import CAM, CAM_DIST, UTM, make_scene, scene_pose
from scipy.spatial.transform import Rotation

from georeg import Camera, DegenerateInputError, InputError, Pose
from georeg.pnp._geometry import projection_jacobian
from georeg.pnp.refine import _residual_jacobian, gauss_newton, hpr_jacobian, refine

HPR = ("heading", "pitch", "roll")


def _perturb(pose: Pose, rng: np.random.Generator, dc: float, dang_deg: float) -> Pose:
    w = rng.normal(size=3)
    w *= np.radians(dang_deg) / np.linalg.norm(w)
    return Pose(Rotation.from_rotvec(w).as_matrix() @ pose.R, pose.center + rng.normal(0, dc, 3))


def _native_error(est: Pose, truth: Pose) -> np.ndarray:
    """(dC, dtheta) with est.R = expm([dtheta]x) truth.R, the refine parametrisation."""
    dtheta = Rotation.from_matrix(est.R @ truth.R.T).as_rotvec()
    return np.concatenate([est.center - truth.center, dtheta])


def _hpr_error(est: Pose, truth: Pose) -> np.ndarray:
    d = np.array(est.heading_pitch_roll()) - np.array(truth.heading_pitch_roll())
    return (d + 180.0) % 360.0 - 180.0


# -- noise-free ---------------------------------------------------------------------------


@pytest.mark.parametrize("camera", [CAM, CAM_DIST], ids=["pinhole", "distorted"])
@pytest.mark.parametrize("loss", ["linear", "huber", "soft_l1", "cauchy"])
def test_noise_free_recovery(camera: Camera, loss: str) -> None:
    rng = np.random.default_rng(1)
    truth = scene_pose(37.0, 20.0, -10.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 40, truth, camera)
    start = _perturb(truth, rng, 20.0, 2.0)
    res = refine(start, X, uv, camera, loss=loss, variance="a-priori")  # type: ignore[arg-type]
    assert res.success
    assert np.abs(res.pose.R - truth.R).max() < 1e-8
    assert np.abs(res.pose.center - truth.center).max() < 1e-8
    assert res.rmse_px < 1e-6
    assert res.residuals_px.shape == (40, 2)


def test_noise_free_utm() -> None:
    rng = np.random.default_rng(2)
    truth = scene_pose(250.0, -30.0, 15.0)
    X, uv = make_scene(rng, 25, truth, CAM_DIST)
    res = refine(_perturb(truth, rng, 30.0, 3.0), X, uv, CAM_DIST, variance="a-priori")
    assert np.abs(res.pose.R - truth.R).max() < 1e-8
    # 1e-8 m is ~10 ulp of a northing of 6.2e6 m: the limit of the representation itself.
    assert np.abs(res.pose.center - truth.center).max() < 2e-8


# -- statistics ---------------------------------------------------------------------------


def _monte_carlo(
    camera: Camera, sigma: np.ndarray, trials: int, seed: int, variance: str = "a-priori"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Refine ``trials`` noisy copies of one scene; returns native and hpr errors, predicted
    covariances (native and x/y/z/h/p/r) and the sigma0 estimates."""
    rng = np.random.default_rng(seed)
    truth = scene_pose(60.0, 15.0, 5.0)
    X, uv = make_scene(rng, sigma.size, truth, camera)
    e_nat, e_user, cov_nat, cov_user, s0 = [], [], [], [], []
    for _ in range(trials):
        noisy = uv + rng.normal(size=uv.shape) * sigma[:, None]
        res = refine(truth, X, noisy, camera, sigma_px=sigma, variance=variance)  # type: ignore[arg-type]
        assert res.success
        e_nat.append(_native_error(res.pose, truth))
        e_user.append(np.concatenate([res.pose.center - truth.center, _hpr_error(res.pose, truth)]))
        cov_nat.append(res.covariance_native)
        cov_user.append(res.covariance)
        s0.append(res.std["sigma0"])
    return (
        np.array(e_nat),
        np.array(e_user),
        np.array(cov_nat),
        np.array(cov_user),
        np.array(s0),
    )


@pytest.mark.parametrize(
    ("camera", "hetero"), [(CAM, False), (CAM_DIST, True)], ids=["pinhole", "distorted-hetero"]
)
def test_covariance_matches_monte_carlo(camera: Camera, hetero: bool) -> None:
    n, trials = 30, 200
    rng = np.random.default_rng(10)
    sigma = rng.uniform(0.5, 2.0, n) if hetero else np.full(n, 1.0)
    e_nat, e_user, cov_nat, cov_user, s0 = _monte_carlo(camera, sigma, trials, seed=11)
    # Empirical vs predicted standard deviations, user parameters (x, y, z, h, p, r): the
    # sampling error of a std from 200 trials is ~5 %, so 15 % is a 3-sigma bound.
    emp = e_user.std(axis=0, ddof=0)
    pred = np.sqrt(np.diag(cov_user.mean(axis=0)))
    assert np.all(np.abs(emp / pred - 1.0) < 0.15), emp / pred
    # Biases are negligible compared with the spread.
    assert np.all(np.abs(e_user.mean(axis=0)) < 4 * pred / np.sqrt(trials))
    # NEES over (dC, dtheta): mean of chi2(6) is 6, its std over 200 trials sqrt(12/200).
    nees = np.einsum("ti,tij,tj->t", e_nat, np.linalg.inv(cov_nat), e_nat)
    assert abs(nees.mean() - 6.0) < 4 * np.sqrt(12.0 / trials)
    # ~95 % of the trials inside the 95 % chi2(6) region (12.59).
    frac = np.mean(nees < 12.592)
    assert 0.91 < frac < 0.99
    # The variance of unit weight is ~1 when sigma_px is the true noise (dof = 54).
    assert abs(np.mean(s0**2) - 1.0) < 4 * np.sqrt(2.0 / 54 / trials)


def test_a_priori_and_a_posteriori_agree_when_sigma_is_true() -> None:
    rng = np.random.default_rng(20)
    truth = scene_pose(10.0, 5.0, -3.0)
    X, uv = make_scene(rng, 500, truth, CAM)
    noisy = uv + rng.normal(0.0, 0.7, uv.shape)
    a = refine(truth, X, noisy, CAM, sigma_px=0.7, variance="a-priori")
    b = refine(truth, X, noisy, CAM, sigma_px=0.7, variance="a-posteriori")
    assert np.allclose(a.pose.center, b.pose.center) and np.allclose(a.pose.R, b.pose.R)
    assert a.std["sigma0"] == pytest.approx(1.0, abs=0.06)  # dof = 994: 1 +- 0.022
    for k in ("x", "y", "z", *HPR):
        assert b.std[k] / a.std[k] == pytest.approx(a.std["sigma0"], rel=1e-9)
        assert b.std[k] == pytest.approx(a.std[k], rel=0.06)
    # Underestimated sigma: a-posteriori rescales by sigma0 (~2), a-priori does not.
    c = refine(truth, X, noisy, CAM, sigma_px=0.35, variance="a-posteriori")
    assert c.std["sigma0"] == pytest.approx(2.0, rel=0.06)
    assert c.std["x"] == pytest.approx(b.std["x"], rel=1e-6)


# -- robust losses ------------------------------------------------------------------------


@pytest.mark.parametrize("loss", ["huber", "soft_l1", "cauchy"])
def test_robust_loss_downweights_outlier(loss: str) -> None:
    rng = np.random.default_rng(30)
    truth = scene_pose(100.0, 10.0, 0.0)
    X, uv = make_scene(rng, 60, truth, CAM)
    noisy = uv + rng.normal(0.0, 1.0, uv.shape)
    bad = noisy.copy()
    bad[7] += [60.0, -45.0]  # one gross mismatch
    clean = refine(truth, np.delete(X, 7, 0), np.delete(noisy, 7, 0), CAM)
    lin = refine(truth, X, bad, CAM)
    rob = refine(truth, X, bad, CAM, loss=loss, f_scale=2.0)  # type: ignore[arg-type]
    d_lin = np.linalg.norm(lin.pose.center - clean.pose.center)
    d_rob = np.linalg.norm(rob.pose.center - clean.pose.center)
    assert d_lin > 3 * clean.std["x"]  # the outlier visibly pulls least squares
    assert d_rob < 0.3 * d_lin
    assert rob.weights[7].max() < 0.1
    assert np.median(rob.weights) == pytest.approx(1.0, abs=0.2)
    # The outlier's residual stays large under the robust fit.
    assert np.linalg.norm(rob.residuals_px[7]) > 50.0


# -- precision and cross-checks -----------------------------------------------------------


def test_utm_same_as_local() -> None:
    rng = np.random.default_rng(40)
    local = scene_pose(200.0, 25.0, 10.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 50, local, CAM_DIST)
    noisy = uv + rng.normal(0.0, 1.0, uv.shape)
    start = _perturb(local, rng, 10.0, 1.0)
    a = refine(start, X, noisy, CAM_DIST)
    b = refine(Pose(start.R, start.center + UTM), X + UTM, noisy, CAM_DIST)
    assert np.abs(a.pose.R - b.pose.R).max() < 1e-10
    assert np.abs((b.pose.center - UTM) - a.pose.center).max() < 1e-7
    assert np.allclose(a.covariance, b.covariance, rtol=1e-6, atol=0)


def test_matches_opencv_lm() -> None:
    """Independent ML estimate: OpenCV's LM refinement reaches the same minimum."""
    rng = np.random.default_rng(50)
    truth = scene_pose(45.0, 10.0, 5.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 80, truth, CAM)
    noisy = uv + rng.normal(0.0, 1.0, uv.shape)
    res = refine(truth, X, noisy, CAM)
    rvec = cv2.Rodrigues(truth.R)[0]
    tvec = truth.t.reshape(3, 1).copy()
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 200, 1e-14)
    rvec, tvec = cv2.solvePnPRefineLM(X, noisy, CAM.K, None, rvec, tvec, criteria=crit)
    cv_pose = Pose(cv2.Rodrigues(rvec)[0], -cv2.Rodrigues(rvec)[0].T @ tvec.ravel())

    def cost(p: Pose) -> float:
        return float(np.sum((p.project(X, CAM) - noisy) ** 2))

    # Same minimum (to ~1e-4 of the standard deviations); ours is at least as converged.
    assert np.abs(cv_pose.R - res.pose.R).max() < 1e-7
    assert np.abs(cv_pose.center - res.pose.center).max() < 1e-4
    assert cost(res.pose) <= cost(cv_pose) * (1 + 1e-12)


def test_hpr_jacobian_against_rotation_differences() -> None:
    """d(h, p, r)/d dtheta predicts the attitude change of a small rotation."""
    R = scene_pose(123.0, 30.0, -20.0).R
    G = hpr_jacobian(R)
    rng = np.random.default_rng(60)
    for _ in range(5):
        d = rng.normal(size=3) * 1e-4
        h1 = np.array(
            Pose(Rotation.from_rotvec(d).as_matrix() @ R, np.zeros(3)).heading_pitch_roll()
        )
        h0 = np.array(Pose(R, np.zeros(3)).heading_pitch_roll())
        assert np.allclose(h1 - h0, G @ d, rtol=0, atol=1e-6)


# -- gauss_newton ---------------------------------------------------------------------------


def test_fast_jacobian_equals_geometry() -> None:
    rng = np.random.default_rng(70)
    R = Rotation.random(4, random_state=1).as_matrix()
    C = rng.normal(size=(4, 3))
    X = rng.normal(size=(4, 15, 3)) + 10 * R[:, None, 2, :] + C[:, None, :]
    obs = rng.normal(size=(15, 2))
    r, J = _residual_jacobian(R, C, X, obs)
    xy, _, J_ref = projection_jacobian(R, C, X)
    assert np.allclose(J, J_ref, rtol=1e-12, atol=1e-14)
    assert np.allclose(r, xy - obs, rtol=1e-12, atol=1e-14)


def test_gauss_newton_batch() -> None:
    rng = np.random.default_rng(80)
    truth = scene_pose(80.0, 20.0, 10.0)
    X, uv = make_scene(rng, 100, truth, CAM)
    noisy = uv + rng.normal(0.0, 1.0, uv.shape)
    origin = X.mean(axis=0)
    Xl = X - origin
    xy = CAM.normalized(noisy)
    starts = [_perturb(truth, rng, 5.0, 0.5) for _ in range(8)]
    R0 = np.stack([s.R for s in starts])
    C0 = np.stack([s.center - origin for s in starts])
    w = np.full(100, (CAM.f / 1.0) ** 2)  # 1 px in normalized units
    R, C, N = gauss_newton(R0, C0, Xl, xy, w, iterations=8)
    assert R.shape == (8, 3, 3) and C.shape == (8, 3) and N.shape == (8, 6, 6)
    ref = refine(truth, X, noisy, CAM, variance="a-priori")
    for k in range(8):
        assert np.abs(R[k] - ref.pose.R).max() < 1e-9
        assert np.abs(C[k] + origin - ref.pose.center).max() < 1e-6
        # Normal matrix -> the same a-priori covariance as refine's.
        assert np.allclose(np.linalg.inv(N[k]), ref.covariance_native, rtol=1e-6, atol=0)
    # A batch of one gives the same answer as a single pose.
    R1, C1, _ = gauss_newton(R0[3], C0[3], Xl, xy, w, iterations=8)
    assert np.allclose(R1, R[3], atol=1e-14) and np.allclose(C1, C[3], atol=1e-9)


def test_gauss_newton_mask_weights_ignore_outliers() -> None:
    rng = np.random.default_rng(90)
    truth = scene_pose(0.0, 0.0, 0.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 40, truth, CAM)
    uv[:5] += 100.0  # outliers
    xy = CAM.normalized(uv)
    w = np.ones(40)
    w[:5] = 0.0
    start = _perturb(truth, rng, 5.0, 0.5)
    R, C, _ = gauss_newton(start.R, start.center, X, xy, w, iterations=10)
    assert np.abs(R - truth.R).max() < 1e-10
    assert np.abs(C - truth.center).max() < 1e-7


def test_gauss_newton_does_not_diverge_from_bad_start() -> None:
    rng = np.random.default_rng(100)
    truth = scene_pose(0.0, 0.0, 0.0, offset=np.zeros(3))
    X, uv = make_scene(rng, 30, truth, CAM)
    xy = CAM.normalized(uv)
    start = _perturb(truth, rng, 300.0, 15.0)

    def cost(R: np.ndarray, C: np.ndarray) -> float:
        Xc = (X - C) @ R.T
        return float(np.sum((Xc[:, :2] / Xc[:, 2:] - xy) ** 2))

    R, C, _ = gauss_newton(start.R, start.center, X, xy, None, iterations=3)
    assert cost(R, C) <= cost(start.R, start.center)
    R, C, _ = gauss_newton(R, C, X, xy, None, iterations=30)
    assert np.abs(R - truth.R).max() < 1e-9


# -- bad input ----------------------------------------------------------------------------


def test_bad_input() -> None:
    rng = np.random.default_rng(110)
    truth = scene_pose(0.0, 0.0, 0.0)
    X, uv = make_scene(rng, 10, truth, CAM)
    with pytest.raises(InputError, match="loss"):
        refine(truth, X, uv, CAM, loss="tukey")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="variance"):
        refine(truth, X, uv, CAM, variance="both")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="sigma_px"):
        refine(truth, X, uv, CAM, sigma_px=0.0)
    with pytest.raises(InputError, match="sigma_px"):
        refine(truth, X, uv, CAM, sigma_px=np.r_[np.ones(9), -1.0])
    with pytest.raises(DegenerateInputError, match="at least 4"):
        refine(truth, X[:3], uv[:3], CAM)
    behind = Pose(truth.R, truth.center - [0.0, 0.0, 3000.0])
    with pytest.raises(DegenerateInputError, match="behind"):
        refine(behind, X, uv, CAM)
