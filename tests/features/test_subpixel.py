"""Sub-pixel peak location: parabola vs least-squares matching on exactly shifted textures."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from georeg.features.subpixel import lsm_refine, parabola_peak, peak_curvature


def smooth_texture(n: int, sigma: float, seed: int) -> np.ndarray:
    """Periodic Gaussian-filtered white noise (exact in the Fourier domain), grey ~100 +- 50."""
    rng = np.random.default_rng(seed)
    F = np.fft.fft2(rng.standard_normal((n, n)))
    k2 = (np.fft.fftfreq(n)[:, None] ** 2 + np.fft.fftfreq(n)[None, :] ** 2) * (2 * np.pi) ** 2
    img = np.real(np.fft.ifft2(F * np.exp(-0.5 * k2 * sigma**2)))
    return (img / img.std() * 50 + 100).astype(np.float32)


def fourier_shift(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """Content moved by (+dx, +dy) pixels, exactly for a band-limited periodic image."""
    ky = np.fft.fftfreq(img.shape[0])[:, None]
    kx = np.fft.fftfreq(img.shape[1])[None, :]
    F = np.fft.fft2(img) * np.exp(-2j * np.pi * (kx * dx + ky * dy))
    return np.real(np.fft.ifft2(F)).astype(np.float32)


def locate(photo: np.ndarray, tpl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integer NCC peak + parabola -> photo position of the template centre; also the NCC."""
    ncc = cv2.matchTemplate(photo, tpl, cv2.TM_CCOEFF_NORMED)
    _, _, _, (c, r) = cv2.minMaxLoc(ncc)
    rr, cc = parabola_peak(ncc, r, c)
    th, tw = tpl.shape
    return np.array([cc + (tw - 1) / 2, rr + (th - 1) / 2]), ncc


SHIFTS = np.linspace(-0.45, 0.45, 10)


def _run(sigma: float, noise: float = 0.0, seed: int = 3):
    base = smooth_texture(192, sigma, seed)
    tpl = base[64:128, 64:128]
    rng = np.random.default_rng(seed + 100)
    rows = []
    for i, sh in enumerate(SHIFTS):
        dy = 0.25 - 0.1 * i / len(SHIFTS)
        photo = fourier_shift(base, sh, dy)
        if noise:
            photo = photo + rng.normal(0, noise, photo.shape).astype(np.float32)
        truth = np.array([95.5 + sh, 95.5 + dy])
        uv_par, _ = locate(photo, tpl)
        res = lsm_refine(photo, tpl, None, uv_par)
        rows.append((truth, uv_par, res))
    return rows


def test_parabola_exact_on_quadratic_surface():
    r, c = np.mgrid[0:7, 0:9].astype(float)
    surf = 1.0 - 0.1 * (r - 3.3) ** 2 - 0.2 * (c - 4.7) ** 2
    rr, cc = parabola_peak(surf, 3, 5)
    assert rr == pytest.approx(3.3, abs=1e-12)
    assert cc == pytest.approx(4.7, abs=1e-12)
    cr, ccv = peak_curvature(surf, 3, 5)
    assert cr == pytest.approx(0.2) and ccv == pytest.approx(0.4)


@pytest.mark.parametrize("sigma", [0.9, 2.5])
def test_lsm_noise_free_error_below_005(sigma):
    rows = _run(sigma=sigma)
    err_lsm = np.array([np.abs(res.uv - t).max() for t, _, res in rows])
    assert all(res.converged for _, _, res in rows)
    assert err_lsm.max() < 0.05


def test_parabola_pixel_locks_on_sharp_texture():
    # The quadratic fit pulls the estimate toward the integer pixel: its error has the sign
    # opposite to the true fraction (zero near integer and half-integer positions).
    rows = _run(sigma=0.9)
    frac_true = np.array([t[0] - 95.5 for t, _, _ in rows])
    err_par = np.array([p[0] - t[0] for t, p, _ in rows])
    inner = (np.abs(frac_true) > 0.1) & (np.abs(frac_true) < 0.4)
    assert np.all(np.sign(err_par[inner]) == -np.sign(frac_true[inner]))
    assert np.abs(err_par).max() > 0.015


def test_lsm_sharp_texture_still_below_005():
    rows = _run(sigma=0.9, seed=5)
    err = np.array([np.abs(res.uv - t).max() for t, _, res in rows])
    assert err.max() < 0.05


def test_lsm_recovers_affine_distortion():
    # Template = texture rotated by 3 deg and scaled 4 %, rendered analytically (no resampling).
    rng = np.random.default_rng(7)
    k = rng.uniform(-0.8, 0.8, (60, 2))
    ph = rng.uniform(0, 2 * np.pi, 60)

    def tex(u, v):
        return np.cos(u[..., None] * k[:, 0] + v[..., None] * k[:, 1] + ph).sum(-1) * 10 + 100

    v, u = np.mgrid[0:160, 0:160].astype(float)
    photo = tex(u, v).astype(np.float32)
    a = np.radians(3.0)
    A = 1.04 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array([80.3, 79.6])
    y, x = np.mgrid[0:48, 0:48].astype(float) - 23.5
    pu = A[0, 0] * x + A[0, 1] * y + centre[0]
    pv = A[1, 0] * x + A[1, 1] * y + centre[1]
    tpl = (tex(pu, pv) * 0.7 + 20).astype(np.float32)  # also a gain / offset change
    res = lsm_refine(photo, tpl, None, centre + [0.6, -0.5])
    assert res.converged
    assert np.abs(res.uv - centre).max() < 0.01
    assert np.abs(res.affine - A).max() < 1e-3
    # Bilinear resampling damps the photo contrast a little, which the gain absorbs.
    assert res.gain == pytest.approx(0.7, rel=0.05)


def test_lsm_sigma_tracks_actual_error_under_noise():
    errs, sigs = [], []
    for seed in range(6):
        for t, _, res in _run(sigma=1.5, noise=12.0, seed=seed):
            assert res.converged
            errs.append(res.uv - t)
            sigs.append(res.sigma_px)
    rms = float(np.sqrt(np.mean(np.square(errs))))
    mean_sigma = float(np.mean(sigs))
    assert rms > 0.005  # the noise does move the estimate
    assert 1 / 3 < mean_sigma / rms < 3


def test_lsm_mask_excludes_corrupted_pixels():
    base = smooth_texture(160, 2.0, 11)
    photo = fourier_shift(base, 0.3, -0.2)
    tpl = base[48:112, 48:112].copy()
    mask = np.ones(tpl.shape, bool)
    tpl[:, :20] = 255.0  # e.g. a car that is not in the photo
    mask[:, :20] = False
    res = lsm_refine(photo, tpl, mask, (79.5 + 0.3, 79.5 - 0.2) + np.array([0.4, 0.3]))
    assert res.converged
    assert np.abs(res.uv - [79.8, 79.3]).max() < 0.02


def test_lsm_flat_template_fails_cleanly():
    photo = np.full((100, 100), 50.0, np.float32)
    tpl = np.full((32, 32), 10.0, np.float32)
    res = lsm_refine(photo, tpl, None, (50.0, 50.0))
    assert not res.converged
    assert np.allclose(res.uv, [50.0, 50.0])
