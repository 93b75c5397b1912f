"""Compiled kernels (georeg.pnp._kernels, georeg.robust._kernels) against their numpy
references: same answers to rounding on random and degenerate inputs."""

import importlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from georeg.pnp import _kernels as K
from georeg.pnp.refine import gauss_newton, hpr_jacobian
from georeg.problems import aerial_problem

p3p_mod = importlib.import_module("georeg.pnp.p3p")
resect_mod = importlib.import_module("georeg.pnp.resect")


def _triples(k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random triples seen by random cameras: world (k, 3, 3), bearings (k, 3, 3)."""
    rng = np.random.default_rng(seed)
    R = Rotation.random(k, random_state=seed).as_matrix()
    C = rng.normal(size=(k, 3)) * 100 + 5e5  # UTM-sized offsets
    Xc = rng.normal(size=(k, 3, 3)) * [30, 30, 5] + [0, 0, 200]  # camera frame, in front
    X = np.einsum("kji,kpj->kpi", R, Xc) + C[:, None, :]
    F = Xc * rng.uniform(0.5, 2.0, size=(k, 3, 1))
    return X, F


def _match(Ra, Ca, va, Rb, Cb, vb) -> float:  # type: ignore[no-untyped-def]
    """Largest distance from a solution of one set to the nearest of the other (per triple)."""
    worst = 0.0
    for i in range(va.shape[0]):
        assert va[i].sum() == vb[i].sum()
        for j in np.flatnonzero(va[i]):
            e = [
                max(np.abs(Rb[i, q] - Ra[i, j]).max(), np.abs(Cb[i, q] - Ca[i, j]).max() / 100)
                for q in np.flatnonzero(vb[i])
            ]
            worst = max(worst, min(e))
    return worst


def test_lambda_twist_matches_numpy_reference() -> None:
    X, F = _triples(3000, 1)
    R, C, v = p3p_mod.p3p_batch(X, F)
    R0, C0, v0 = p3p_mod.p3p_batch_reference(X, F)
    assert v.sum() > 3000  # several solutions per triple on average
    assert _match(R, C, v, R0, C0, v0) < 1e-8
    assert np.all(np.isnan(R[~v])) and np.all(np.isnan(C[~v]))
    assert np.all(v[:, 1:] <= v[:, :-1])  # valid slots first


def test_lambda_twist_degenerate_rows_match_reference() -> None:
    X, F = _triples(6, 2)
    X[1, 2] = X[1, 0] + 2 * (X[1, 1] - X[1, 0])  # collinear
    F[2, 0, 0] = np.nan
    F[3] = -F[3]  # behind the camera
    X[4, 1] = X[4, 0]  # coincident points
    F[5, 1] = 0.0  # zero bearing
    _, _, v = p3p_mod.p3p_batch(X, F)
    _, _, v0 = p3p_mod.p3p_batch_reference(X, F)
    np.testing.assert_array_equal(v, v0)
    assert v[0].any() and not v[[1, 2, 3, 5]].any()


def _ld_problem(m: int, w: float, seed: int):  # type: ignore[no-untyped-def]
    prob = aerial_problem(m, w, view="oblique", seed=seed)
    X = prob.world - prob.world.mean(axis=0)
    xy = prob.camera.normalized(prob.image)
    var = np.full(m, (1.0 / prob.camera.f) ** 2)
    bear = np.c_[xy, np.ones(m)]
    bear /= np.linalg.norm(bear, axis=1, keepdims=True)
    return X, np.ascontiguousarray(xy), bear, var, 50.0 * var


def test_p3p_covariances_and_mahalanobis_match_reference() -> None:
    X, xy, bear, var, cap = _ld_problem(200, 0.5, 3)
    rng = np.random.default_rng(4)
    s = np.stack([rng.choice(200, 3, replace=False) for _ in range(300)])
    R, C, valid = p3p_mod.p3p_batch(X[s], bear[s])
    owner = np.nonzero(valid)[0]
    R, C = R[valid], C[valid]
    cov, ok = K.p3p_covariances(R, C, X[s[owner]], var[s[owner]])
    cov0, ok0 = resect_mod._p3p_covariances_reference(R, C, X[s[owner]], var[s[owner]])
    np.testing.assert_array_equal(ok, ok0)
    assert ok.mean() > 0.9
    scale = np.abs(cov0[ok]).max(axis=(1, 2))[:, None, None]
    np.testing.assert_allclose(cov[ok] / scale, cov0[ok] / scale, rtol=0, atol=1e-9)
    params = resect_mod._pack(R[ok], C[ok], cov[ok])
    gate = resect_mod.gate_radius(0.99, 200)
    d = K.mahalanobis(params, X, xy, var, cap, gate)
    d0 = resect_mod._mahalanobis(R[ok], C[ok], cov[ok], X, xy, var, cap, gate)
    np.testing.assert_allclose(d, d0, rtol=1e-9, atol=1e-9)
    assert np.array_equal(d <= gate, d0 <= gate)
    idx = rng.choice(200, 32, replace=False)
    np.testing.assert_array_equal(K.mahalanobis(params, X, xy, var, cap, gate, idx), d[:, idx])


def test_deleted_mahalanobis_matches_reference() -> None:
    X, xy, _, var, _ = _ld_problem(120, 0.6, 7)
    prob = aerial_problem(120, 0.6, view="oblique", seed=7)
    inl = prob.inlier
    R0 = np.asarray(prob.pose.R)
    C0 = np.asarray(prob.pose.center) - prob.world.mean(axis=0)
    R, C, N = gauss_newton(R0, C0, X[inl], xy[inl], 1.0 / var[inl], iterations=20, tol=1e-12)
    cov = np.linalg.inv(N)
    params = resect_mod._pack(R[None], C[None], cov[None])[0]
    idx = np.flatnonzero(inl)
    d = K.deleted_mahalanobis(params, X, xy, var, idx)
    d0 = resect_mod._deleted_mahalanobis(R, C, cov, X[idx], xy[idx], var[idx])
    np.testing.assert_allclose(d, d0, rtol=1e-9, atol=1e-12)
    # A datum the others cannot predict (its leave-one-out covariance is not positive) gets 0
    # in both: a covariance as large as the image variance leaves nothing to test it against.
    big = resect_mod._pack(R[None], C[None], (cov * 1e9)[None])[0]
    assert np.all(K.deleted_mahalanobis(big, X, xy, var, idx) == 0.0)
    assert np.all(resect_mod._deleted_mahalanobis(R, C, cov * 1e9, X[idx], xy[idx], var[idx]) == 0)


def test_gauss_newton_fast_path_matches_numpy_path() -> None:
    X, xy, bear, var, _ = _ld_problem(60, 1.0, 5)
    rng = np.random.default_rng(6)
    s = rng.choice(60, 3, replace=False)
    R, C, valid = p3p_mod.p3p_batch(X[s][None], bear[s][None])
    R0 = R[0, valid[0]]
    C0 = C[0, valid[0]]
    w = 1.0 / var
    for tol in (None, 1e-9):
        Rk, Ck, Nk = gauss_newton(R0, C0, X, xy, w, iterations=10, tol=tol)
        # The broadcasting (numpy) path: X given per pose.
        b = R0.shape[0]
        Xb = np.broadcast_to(X, (b,) + X.shape)
        Rn, Cn, Nn = gauss_newton(R0, C0, Xb, xy, w, iterations=10, tol=tol)
        np.testing.assert_allclose(Rk, Rn, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Ck, Cn, rtol=0, atol=1e-8)
        np.testing.assert_allclose(Nk, Nn, rtol=1e-9)
    # Independent stopping reaches the same minima.
    Ri, Ci, _ = gauss_newton(R0, C0, X, xy, w, iterations=30, tol=1e-9, independent=True)
    Rl, Cl, _ = gauss_newton(R0, C0, X, xy, w, iterations=30, tol=1e-9)
    np.testing.assert_allclose(Ci, Cl, rtol=0, atol=1e-6)


@pytest.mark.parametrize("hpr", [(123.0, 30.0, -20.0), (10.0, -80.0, 170.0), (300.0, 5.0, 2.0)])
def test_analytic_hpr_jacobian_equals_central_differences(hpr: tuple[float, float, float]) -> None:
    from georeg.rotation import rotation_from_hpr

    R = rotation_from_hpr(*hpr)
    np.testing.assert_allclose(hpr_jacobian(R), hpr_jacobian(R, step=1e-6), rtol=0, atol=1e-7)


def test_duplicate_rows_matches_numpy_unique() -> None:
    rng = np.random.default_rng(7)
    for trial in range(20):
        X = rng.integers(0, 4, size=(40, 3)).astype(float)
        if trial % 4 == 0:
            X = rng.normal(size=(40, 3))
        _, first, counts = np.unique(X, axis=0, return_index=True, return_counts=True)
        expect = sorted(first[np.nonzero(counts > 1)[0][:5]].tolist())
        assert K.duplicate_rows(X).tolist() == expect
