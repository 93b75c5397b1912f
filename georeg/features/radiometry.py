"""The photo's smooth gain field against the reference: vignetting and illumination fall-off.

A lens darkens the photo towards its corners (vignetting: 10-40 % for drone and small-format
cameras, less after a provider's flat-field), and a low sun or haze adds a gradient across a
wide or oblique view. Within one template such a field is a gain ramp, and a ramp biases the
least-squares shift: with a relative gain slope ``g`` (1/px) over a texture of correlation
length ``l`` (px) the shift moves by about ``g l^2 / 2`` px, radially for vignetting, which the
resection reads as a height and a tilt error common to the whole frame.

:func:`fit_gain_field` estimates the field from the matches themselves: the mean grey of each
landmark's photo patch against the mean of its rendered template, over the frame. The model is

    log mean(photo) = log V(x, y) + log F(mean(reference))

with ``V = exp(a1 x + a2 y + a3 x^2 + a4 x y + a5 y^2 + a6 r^4)`` (``x``, ``y`` the image
position from the principal point in half-diagonals, ``r^2 = x^2 + y^2``; the ``r^4`` term
follows a cos^4-like fall-off) and ``log F`` a cubic in the reference mean: the tone curve
between reference and photo (another band, a gamma, a 16-bit DN scale), common to the frame.
One linear least-squares problem, made robust by Huber weights; the field is returned only when
it explains significantly more than the tone curve alone (a Wald-type test at the chi-square
0.999 quantile), so a photo without a field is matched exactly as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GainField", "fit_gain_field"]

#: chi-square quantile 0.999 with 6 degrees of freedom: a field that explains less than this
#: over the tone curve alone is not distinguished from the scatter of the patch means.
_CHI2_6_999 = 22.458
#: Huber's constant (in robust sigmas).
_HUBER_K = 1.5
#: Fewer landmarks than this do not determine 6 field and 4 tone-curve terms with a margin.
_MIN_POINTS = 30


@dataclass(frozen=True)
class GainField:
    """A smooth multiplicative gain over the photo, 1 at the principal point.

    Attributes
    ----------
    coef : (6,) float
        Coefficients of ``x, y, x^2, x y, y^2, r^4`` in ``log V``.
    center : (2,) float
        Principal point (u, v) in photo pixels.
    scale : float
        Half-diagonal of the photo (px): the unit of ``x`` and ``y``.
    """

    coef: NDArray[np.float64]
    center: NDArray[np.float64]
    scale: float

    def __call__(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """Gain ``V`` at photo pixels (u, v) (broadcast together), dimensionless."""
        uu, vv = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        b = _basis(uu, vv, self.center, self.scale)
        return np.asarray(np.exp(np.tensordot(self.coef, b, axes=1)), dtype=np.float64)

    def fall_off(self, size: tuple[int, int]) -> float:
        """Largest relative change of ``V`` over a ``size`` = (w, h) photo, sampled on a
        coarse grid: 0.3 for a 30 % darkening of the corners."""
        w, h = size
        u, v = np.meshgrid(np.linspace(0, w - 1, 17), np.linspace(0, h - 1, 17))
        g = self(u, v)
        return float(1.0 - g.min() / g.max())


def _basis(
    u: NDArray[np.float64], v: NDArray[np.float64], center: NDArray[np.float64], scale: float
) -> NDArray[np.float64]:
    x = (u - center[0]) / scale
    y = (v - center[1]) / scale
    r2 = x * x + y * y
    return np.stack([x, y, x * x, x * y, y * y, r2 * r2])


def fit_gain_field(
    uv: ArrayLike,
    photo_mean: ArrayLike,
    reference_mean: ArrayLike,
    center: ArrayLike,
    size: tuple[int, int],
    *,
    iterations: int = 8,
) -> GainField | None:
    """Fit the photo's gain field to the means of matched patches (see the module notes).

    Parameters
    ----------
    uv : (n, 2) array
        Photo position (px) of each patch centre.
    photo_mean : (n,) array
        Mean grey of each photo patch (photo DN); only positive means take part.
    reference_mean : (n,) array
        Mean of the rendered reference over the same pixels (reference units).
    center : (2,) array
        Principal point (px).
    size : (w, h)
        Photo size (px).
    iterations : int
        Reweighting passes of the Huber fit.

    Returns
    -------
    GainField or None
        None when fewer than 30 patches take part, the fit is singular, or the field is not
        significant against the tone curve alone.
    """
    pts = np.asarray(uv, dtype=float).reshape(-1, 2)
    mp = np.asarray(photo_mean, dtype=float).reshape(-1)
    mt = np.asarray(reference_mean, dtype=float).reshape(-1)
    c = np.asarray(center, dtype=float).reshape(2)
    ok = np.isfinite(mp) & np.isfinite(mt) & np.all(np.isfinite(pts), axis=1) & (mp > 0)
    if ok.sum() < _MIN_POINTS:
        return None
    pts, mp, mt = pts[ok], mp[ok], mt[ok]
    scale = 0.5 * math.hypot(*size)
    field = _basis(pts[:, 0], pts[:, 1], c, scale).T
    spread = float(np.std(mt))
    if not spread > 0:
        return None
    t = (mt - float(np.mean(mt))) / spread
    tone = np.stack([np.ones_like(t), t, t * t, t**3], axis=1)
    y = np.log(mp)
    full = np.hstack([field, tone])
    w = np.ones(len(y))
    for _ in range(iterations):
        beta, res = _weighted_fit(full, y, w)
        if beta is None:
            return None
        w = _huber_weights(res)
    beta, res = _weighted_fit(full, y, w)
    _, res0 = _weighted_fit(tone, y, w)
    if beta is None or res0 is None:
        return None
    s2 = float(np.sum(w * res**2)) / max(len(y) - full.shape[1], 1)
    gain = float(np.sum(w * res0**2) - np.sum(w * res**2))
    if not (s2 > 0 and gain / s2 > _CHI2_6_999):
        return None
    return GainField(np.asarray(beta[:6], dtype=np.float64), c, scale)


def _weighted_fit(
    A: NDArray[np.float64], y: NDArray[np.float64], w: NDArray[np.float64]
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64]]:
    """Weighted least squares ``A beta ~ y``: (beta or None when rank deficient, residuals)."""
    sw = np.sqrt(w)
    beta, _, rank, _ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
    if rank < A.shape[1]:
        return None, y
    return np.asarray(beta, dtype=np.float64), y - A @ beta


def _huber_weights(res: NDArray[np.float64]) -> NDArray[np.float64]:
    """Huber weights of residuals at ``_HUBER_K`` robust sigmas (MAD)."""
    s = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    if not s > 0:
        return np.ones_like(res)
    a = np.abs(res) / (_HUBER_K * s)
    return np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-12))
