"""The photo's gain field (vignetting): recovered from patch means, ignored when absent, and
removed before the sub-pixel fit so that it costs the matches no precision."""

from pathlib import Path

import numpy as np
import pytest
from _feature_scenes import SAMPLE, sample_view

from georeg.features.radiometry import fit_gain_field


def _patch_means(
    rng: np.random.Generator, vignetting: float, n: int = 150
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Patch centres over an 800 x 600 photo, reference means, and photo means under a
    gamma tone curve, a gain field ``1 - vignetting (r / r_corner)^2`` and 2 % scatter."""
    w, h = 800, 600
    uv = rng.uniform([0, 0], [w - 1, h - 1], size=(n, 2))
    ref = rng.uniform(2000, 20000, n)  # 16-bit DN
    r2 = ((uv[:, 0] - (w - 1) / 2) ** 2 + (uv[:, 1] - (h - 1) / 2) ** 2) / (
        ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
    )
    field = 1.0 - vignetting * r2
    tone = 30.0 + 200.0 * (ref / 20000.0) ** 0.8
    photo = field * tone * np.exp(rng.normal(0.0, 0.02, n))
    return uv, photo, ref, field


@pytest.mark.parametrize("vignetting", [0.15, 0.35])
def test_a_vignetting_field_is_recovered_from_the_patch_means(vignetting: float) -> None:
    rng = np.random.default_rng(5)
    uv, photo, ref, field = _patch_means(rng, vignetting)
    # A few gross mismatches (a patch on a cloud shadow, a wrong peak).
    photo[:6] *= 0.4
    g = fit_gain_field(uv, photo, ref, (399.5, 299.5), (800, 600))
    assert g is not None
    got = g(uv[:, 0], uv[:, 1])
    # The field is 1 at the principal point; the truth relative to its own centre value (1).
    # 150 means with 2 % scatter fit 10 terms: a few per mille, far below the field itself.
    assert np.max(np.abs(got[6:] / field[6:] - 1.0)) < 0.02
    assert g.fall_off((800, 600)) == pytest.approx(vignetting, abs=0.02)


def test_no_field_is_reported_without_one() -> None:
    # No fall-off: only the tone curve and the scatter; over seeds the test at the 0.999
    # chi-square quantile keeps almost every photo exactly as it was.
    found = 0
    for seed in range(40):
        uv, photo, ref, _ = _patch_means(np.random.default_rng(seed), 0.0)
        found += fit_gain_field(uv, photo, ref, (399.5, 299.5), (800, 600)) is not None
    assert found <= 2
    uv, photo, ref, _ = _patch_means(np.random.default_rng(0), 0.3, n=20)
    assert fit_gain_field(uv, photo, ref, (399.5, 299.5), (800, 600)) is None  # too few


def test_the_field_removed_before_the_fit_restores_the_match_precision(tmp_path: Path) -> None:
    # A photo of a smoothed bundled ortho by the independent renderer, without and with a
    # 30 % fall-off to the corners, matched at the true pose. A gain ramp across a template
    # is a residual the shift-only fit cannot absorb, so its covariance (from the residuals)
    # widens; with the field divided out it is as without vignetting. The radial error (the
    # direction in which a fall-off would pull the matches) stays within its standard error.
    import cv2
    import rasterio

    from georeg.features.locate import match_rendered

    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        bands = ds.read().astype(np.float32)
        profile = dict(
            driver="GTiff",
            width=ds.width,
            height=ds.height,
            count=ds.count,
            dtype="uint8",
            crs=ds.crs,
            transform=ds.transform,
        )
    smooth = tmp_path / "smooth.tif"
    with rasterio.open(smooth, "w", **profile) as ds:
        # Longer-correlated texture, where a ramp weighs more (the bias goes as l^2).
        ds.write(
            np.stack([cv2.GaussianBlur(b, (0, 0), 2.5) for b in bands]).round().astype(np.uint8)
        )
    view = sample_view(smooth, 24, 10)
    w, h = view.camera.size
    kw = dict(sigma_xy_m=0.5, sigma_z_m=0.5, sigma_angle_deg=0.01, template_px=32)

    def matched(vignetting: float, gain_field: bool) -> tuple[float, float, float]:
        photo = view.photo(smooth, noise_sigma=2.0, blur_sigma_px=0.5, vignetting=vignetting)
        ms = match_rendered(
            photo, view.camera, view.pose, view.scene, view.xyz, view.ids,
            gain_field=gain_field, **kw,
        )  # fmt: skip
        ms = [m for m in ms if m.ok]
        assert len(ms) >= 80
        radial, var = [], []
        for m in ms:
            r = m.uv - [(w - 1) / 2, (h - 1) / 2]
            if np.hypot(*r) > 50:
                e = r / np.hypot(*r)
                radial.append(float((m.uv - view.projected(m.xyz)[0]) @ e))
                var.append(float(e @ m.cov @ e))
        sigma = float(np.median([np.sqrt(np.trace(m.cov) / 2) for m in ms]))
        return sigma, float(np.mean(radial)), float(np.sqrt(np.sum(var)) / len(var))

    plain, _, _ = matched(0.0, True)
    widened, _, _ = matched(0.3, False)
    restored, bias, se = matched(0.3, True)
    assert widened > 1.5 * plain
    assert restored < 1.15 * plain
    assert abs(bias) < 3.0 * se
