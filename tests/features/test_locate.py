"""Render-then-match pieces: the match covariance (a Cramer-Rao bound) against Monte Carlo,
and its compiled lag products against a numpy transcription."""

import cv2
import numpy as np
from _feature_scenes import SAMPLE, sample_view
from numpy.typing import NDArray

from georeg.features._kernels import coloured_products, gn_step
from georeg.features.locate import _gn_step, shift_covariance


def _gn_step_reference(
    P: NDArray[np.float64], T: NDArray[np.float64], m: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float] | None:
    """The numpy formulation the compiled step transcribes."""
    gx = np.zeros_like(T)
    gy = np.zeros_like(T)
    gx[:, 1:-1] = 0.5 * (T[:, 2:] - T[:, :-2])
    gy[1:-1, :] = 0.5 * (T[2:, :] - T[:-2, :])
    # Central differences need both neighbours inside the mask.
    mi = m.copy()
    mi[:, 0] = mi[:, -1] = mi[0, :] = mi[-1, :] = False
    mi[:, 1:-1] &= m[:, 2:] & m[:, :-2]
    mi[1:-1, :] &= m[2:, :] & m[:-2, :]
    if mi.sum() < 16:
        return None
    t = T[mi]
    p = P[mi]
    tc = t - t.mean()
    pc = p - p.mean()
    tv = float(tc @ tc)
    pv = float(pc @ pc)
    if not (tv > 0 and pv > 0):
        return None
    b = float(tc @ pc) / tv
    rho = float(tc @ pc) / np.sqrt(tv * pv)
    if not b > 0:
        return None
    e = np.zeros_like(T)
    e[mi] = pc - b * tc
    # d/dd of b T(q - d) = -b grad T; the offset a is projected out by centring.
    J = np.zeros(T.shape + (2,))
    jx = -b * gx[mi]
    jy = -b * gy[mi]
    J[mi, 0] = jx - jx.mean()
    J[mi, 1] = jy - jy.mean()
    Jm = J[mi]
    N = Jm.T @ Jm
    try:
        delta = np.linalg.solve(N, Jm.T @ e[mi])
    except np.linalg.LinAlgError:
        return None
    return np.asarray(delta, float), J, np.where(mi, e, 0.0), float(rho)


def _coloured_reference(J, e, m, max_lag):
    M = np.zeros((2, 2))
    th, tw = m.shape
    for dy in range(0, max_lag + 1):
        for dx in range(-max_lag, max_lag + 1):
            if dy == 0 and dx < 0:
                continue
            ys, yd = slice(0, th - dy), slice(dy, th)
            xs = slice(max(0, -dx), tw - max(0, dx))
            xd = slice(max(0, dx), tw - max(0, -dx))
            mm = m[ys, xs] & m[yd, xd]
            if mm.sum() < 8:
                continue
            ee = float((e[ys, xs] * e[yd, xd])[mm].sum()) / mm.sum()
            JJ = J[ys, xs][mm].T @ J[yd, xd][mm]
            M += ee * (JJ if (dy, dx) == (0, 0) else JJ + JJ.T)
    return M


def test_compiled_lag_products_equal_the_numpy_transcription() -> None:
    rng = np.random.default_rng(3)
    J = rng.normal(size=(20, 24, 2))
    e = rng.normal(size=(20, 24))
    m = rng.uniform(size=(20, 24)) > 0.2
    assert np.allclose(coloured_products(J, e, m, 4), _coloured_reference(J, e, m, 4))


def _pattern(n: int, shift: tuple[float, float]) -> np.ndarray:
    """A smooth analytic texture sampled at pixel centres displaced by ``shift`` (exact)."""
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    x, y = xx - shift[0], yy - shift[1]
    return (
        100
        + 20 * np.sin(0.45 * x + 0.2 * y)
        + 15 * np.cos(0.31 * y - 0.17 * x)
        + 8 * np.sin(0.9 * x * 0.5 + 0.7 * y * 0.5)
    )


def test_white_noise_bound_matches_monte_carlo_and_coloured_noise_is_widened() -> None:
    rng = np.random.default_rng(7)
    n, sd = 32, 2.0
    m = np.ones((n, n), bool)
    for blur in (0.0, 1.0):
        est, bounds = [], []
        for _ in range(300):
            noise = rng.normal(0, sd, (n, n))
            if blur:
                noise = cv2.GaussianBlur(noise, (0, 0), blur) * (sd / 0.28)
            P = _pattern(n, (0.3, -0.2)) + noise
            # Three Gauss-Newton steps on the exact model (re-rendering = re-evaluating T).
            d = np.zeros(2)
            for _ in range(3):
                out = _gn_step(P, _pattern(n, tuple(d)), m)
                assert out is not None
                delta, J, e, _ = out
                d = d + delta
            white, coloured = shift_covariance(J, e, np.abs(J).sum(axis=2) > 0)
            est.append(d)
            bounds.append(coloured if blur else white)
        est = np.array(est)
        mc = np.cov(est.T)
        bound = np.mean(bounds, axis=0)
        # The estimator is unbiased and the bound describes its scatter (Monte-Carlo error
        # of a variance from 300 draws is about 8 %; 25 % covers it).
        assert np.allclose(est.mean(axis=0), [0.3, -0.2], atol=4 * np.sqrt(np.diag(mc) / 300))
        ratio = np.diag(mc) / np.diag(bound)
        assert np.all((ratio > 0.75) & (ratio < 1.33)), (blur, ratio)


def test_aligned_fit_start_at_the_true_pose_finds_what_the_parabola_start_finds() -> None:
    # A photo of the bundled scene by the independent renderer; the landmarks matched at
    # the true pose with the fit started at the parabola peak and, aligned, at the
    # whole-pixel peak (reusing the prediction as the first render): the same landmarks are
    # found, and both sets sit where the true pose projects their ground points within what
    # their covariances say.
    from georeg.features.locate import match_rendered

    view = sample_view(SAMPLE / "ortho.tif", 60, 6)  # a grid over the inner photo
    photo = view.photo(SAMPLE / "ortho.tif", noise_sigma=2.0, blur_sigma_px=0.5)
    camera, pose, scene, xyz, ids = view.camera, view.pose, view.scene, view.xyz, view.ids
    kw = dict(sigma_xy_m=0.5, sigma_z_m=0.5, sigma_angle_deg=0.01, template_px=32)
    out = {
        a: match_rendered(photo, camera, pose, scene, xyz, ids, aligned=a, **kw)
        for a in (False, True)
    }
    found = {a: {m.landmark_id: m for m in ms if m.ok} for a, ms in out.items()}
    assert len(found[False]) >= 30
    assert len(set(found[False]) - set(found[True])) <= 1
    for a, ms in found.items():
        z = []
        for m in ms.values():
            d = m.uv - view.projected(m.xyz)[0]
            z.append(float(d @ np.linalg.solve(m.cov, d)))
        # Squared Mahalanobis errors: chi-square with 2 dof has mean 2; allow the spread of
        # a mean of ~30 of them (sd ~0.5) and the bias of a covariance estimated per chip.
        assert np.mean(z) < 4.0, (a, np.mean(z))
    assert all(np.isfinite(m.ratio) for m in found[True].values())  # the same gates


def test_compiled_gn_step_equals_the_numpy_formulation() -> None:
    rng = np.random.default_rng(4)
    for k in range(40):
        th, tw = (28, 28) if k % 2 else (17, 23)
        T = cv2.GaussianBlur(rng.normal(0, 30, (th, tw)), (0, 0), 1.2) + 100
        P = 0.8 * np.roll(T, 1, axis=1) + 5 + rng.normal(0, 2, (th, tw))
        m = rng.uniform(size=(th, tw)) > (0.05 if k % 3 else 0.6)
        ref = _gn_step_reference(P, T, m)
        got = gn_step(P, T, m)
        assert (ref is None) == (got is None)
        if ref is None or got is None:
            continue
        for a, b in zip(ref[:3], got[:3], strict=True):
            assert np.allclose(a, b, rtol=1e-9, atol=1e-9)
        assert abs(ref[3] - got[3]) < 1e-12
    # Too few pixels, a flat patch and a negative gain give no step.
    T = rng.normal(size=(10, 10))
    assert gn_step(T, T, np.zeros((10, 10), bool)) is None
    assert gn_step(T, np.ones((10, 10)), np.ones((10, 10), bool)) is None
    assert gn_step(-T, T, np.ones((10, 10), bool)) is None


def test_local_contrast_is_affine_invariant_and_shift_equivariant() -> None:
    """The local contrast removes any gain and offset exactly (both its moments and its floor
    scale with the gain), and commutes with a shift: so the fit on it has the same fixed point
    as the fit on the images."""
    from georeg.features.locate import local_contrast

    rng = np.random.default_rng(5)
    X = cv2.GaussianBlur(rng.normal(size=(60, 60)), (0, 0), 1.5)
    valid = np.ones(X.shape, bool)
    L, ok = local_contrast(X, valid, 1.5)
    L2, ok2 = local_contrast(3.0 * X + 7.0, valid, 1.5)
    assert np.array_equal(ok, ok2)
    assert np.allclose(L, L2, atol=1e-9)
    # Shift by (3, 2) px; away from the borders (two passes of OpenCV's 4-sigma kernel, plus
    # the shift) the filter sees the same pixels.
    # The patch's own floor is its median local sd, which a shift changes slightly: a given
    # floor above it (the local sd of this texture is below 0.2) fixes the denominator.
    Ls, _ = local_contrast(np.roll(X, (2, 3), axis=(0, 1)), valid, 1.5, floor=0.3)
    L0, _ = local_contrast(X, valid, 1.5, floor=0.3)
    inner = (slice(16, 44), slice(16, 44))
    assert np.allclose(Ls[inner], np.roll(L0, (2, 3), axis=(0, 1))[inner], atol=1e-9)
    # Masked pixels are left out of the moments, not read as zeros.
    m = valid.copy()
    m[:, :20] = False
    Lm, okm = local_contrast(np.where(m, X, 1e6), m, 1.5, floor=0.3)
    assert not okm[:, :20].any()
    assert np.allclose(Lm[:, 30:], L0[:, 30:], atol=1e-6)


def test_noise_sigma_reads_white_noise_on_a_ramp() -> None:
    """Immerkaer's mask cancels locally linear structure: on a ramp plus white noise of sigma
    4 it reads 4. Its estimate is a mean of |r| over ~2.5e5 pixels whose responses correlate
    over 3x3 neighbourhoods; a relative standard error of well under 1 %: 3 % allowed."""
    from georeg.photo import noise_sigma

    rng = np.random.default_rng(6)
    v, u = np.mgrid[0:500, 0:500]
    img = 0.3 * u + 0.1 * v + rng.normal(0.0, 4.0, size=u.shape)
    assert abs(noise_sigma(img) / 4.0 - 1.0) < 0.03
    assert noise_sigma(0.3 * u + 0.1 * v) < 1e-3
