"""The blur estimate of a photo (:func:`georeg.photo.blur_sigma_px`) on analytic images.

The images are dead-leaves textures (opaque disks of random grey, radii with density
``r^-3``, painted over each other: the ISO 12233 texture-sharpness target, whose spectrum is
a natural image's ``k^-2``), drawn at 4x and block-averaged (a 4 x 4 box: Gaussian-equivalent
sigma ``sqrt((1 - 1/16) / 12) = 0.28`` px), then blurred by Gaussians of known sigma. Nothing
here comes from georeg's renderer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from georeg.photo import blur_sigma_px
from georeg.pipeline.photo_input import SHARP_PSF_PX

cv2 = pytest.importorskip("cv2")

#: The drawing's own blur: the 4 x 4 block mean of the supersampled disks (see above).
DRAWN_SIGMA_PX = math.sqrt((1 - 1 / 16) / 12)

#: Relative accuracy on edges much longer than the blur is wide. Across an isolated straight
#: step the estimator's log-parabola is exact (the gradient profile is a Gaussian); what is
#: left is the disks' curvature (radius >= 2.5 blur widths here) and the sampled derivative
#: kernels: a few percent. 5 % is 0.07 of an octave, where the pyramid's levels are one
#: octave apart.
REL_TOL = 0.05


def _dead_leaves(n: int, rmin: float, seed: int = 0, ss: int = 4) -> NDArray[np.float32]:
    rng = np.random.default_rng(seed)
    rmax = 200.0
    canvas = np.zeros((n * ss, n * ss), np.float32)
    u = rng.uniform(size=3000)
    radii = (rmin**-2 - u * (rmin**-2 - rmax**-2)) ** -0.5  # density ~ r^-3 on [rmin, rmax]
    for r in radii:
        cx, cy = rng.uniform(-rmax, n + rmax, 2) * ss
        cv2.circle(canvas, (int(cx), int(cy)), int(r * ss), float(rng.uniform(0, 255)), -1)
    return canvas.reshape(n, ss, n, ss).mean(axis=(1, 3))


def _blurred(img: NDArray[np.float32], sigma: float, noise: float = 3.0) -> NDArray[np.float32]:
    out = cv2.GaussianBlur(img, (0, 0), sigma) if sigma else img.copy()
    # 3 DN of white noise on an 8-bit range: a camera's at mid-grey.
    out += np.random.default_rng(1).normal(0.0, noise, out.shape).astype(np.float32)
    return out


@pytest.fixture(scope="module")
def large_leaves() -> NDArray[np.float32]:
    return _dead_leaves(640, rmin=25.0)


@pytest.mark.parametrize("sigma", [0.7, 1.0, 1.5, 2.0, 3.0, 4.5, 6.0, 10.0])
def test_blur_of_a_gaussian_blurred_texture(
    large_leaves: NDArray[np.float32], sigma: float
) -> None:
    # Blurs beyond 2.5 px are read on decimated levels (their block means taken out).
    expect = math.hypot(sigma, DRAWN_SIGMA_PX)
    got = blur_sigma_px(_blurred(large_leaves, sigma))
    assert got == pytest.approx(expect, rel=REL_TOL)


def test_a_sharp_texture_keeps_the_sharp_level() -> None:
    # Small disks (radius 3 px) and no blur beyond the drawing's: what a sharp camera sees.
    got = blur_sigma_px(_blurred(_dead_leaves(512, rmin=3.0), 0.0))
    assert got < SHARP_PSF_PX  # the level rule moves at 2 SHARP_PSF_PX


@pytest.mark.parametrize("sigma", [2.0, 4.5, 8.0])
def test_structures_smaller_than_the_blur_read_sharper_never_blurrier(sigma: float) -> None:
    # A disk narrower than the blur is a blob, whose gradient profile is narrower than an
    # edge's: the estimate errs toward sharp (today's level), never toward a coarser level.
    got = blur_sigma_px(_blurred(_dead_leaves(512, rmin=3.0), sigma))
    expect = math.hypot(sigma, DRAWN_SIGMA_PX)
    assert 0.7 * expect < got < (1 + REL_TOL) * expect


def test_contrast_and_offset_do_not_change_it(large_leaves: NDArray[np.float32]) -> None:
    img = _blurred(large_leaves, 3.0)
    # A gain and offset scale the gradients and the noise alike: the same edges are kept.
    assert blur_sigma_px(0.25 * img + 1000.0) == pytest.approx(blur_sigma_px(img), rel=1e-3)


def test_no_edges_no_estimate() -> None:
    noise = np.random.default_rng(0).normal(100.0, 3.0, (500, 500)).astype(np.float32)
    assert math.isnan(blur_sigma_px(noise))
    assert math.isnan(blur_sigma_px(np.full((300, 300), 7.0, np.float32)))


def test_invalid_pixels_are_left_out(large_leaves: NDArray[np.float32]) -> None:
    img = _blurred(large_leaves, 3.0)
    holed = img.copy()
    holed[100:300, 200:260] = np.nan  # the median fill's border is a sharp edge, not the photo's
    assert blur_sigma_px(holed) == pytest.approx(blur_sigma_px(img), rel=REL_TOL)
