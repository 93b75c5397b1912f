"""Sub-pixel localisation of correlation peaks.

:func:`parabola_peak` fits a quadratic through the 3 x 3 neighbourhood of an integer
correlation peak. It is cheap but biased toward integer positions ("pixel locking", up to about
0.1-0.2 px for typical textures), so it serves as the starting point of :func:`lsm_refine`,
least-squares matching (Gruen 1985): an affine geometric and linear radiometric model
``T(x) ~ r0 + r1 * P(A x + s)`` fitted by Gauss-Newton with bilinear resampling of the photo,
whose normal equations give the covariance of the shift ``s``.

Coordinates: photo pixels (u, v) with (0, 0) at the centre of the top-left pixel; a template
of size (th, tw) is referenced to its centre ``((tw - 1) / 2, (th - 1) / 2)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LSMResult", "lsm_refine", "parabola_peak", "peak_curvature"]


def parabola_peak(ncc: NDArray[Any], r: int, c: int) -> tuple[float, float]:
    """Sub-pixel (row, col) of a correlation peak from a quadratic fit to its 3 x 3 neighbours.

    The 2-D quadratic (with the cross term, so tilted elongated peaks are handled) is fitted
    by finite differences; when it is not a proper maximum, or at the border of ``ncc``,
    separable 1-D parabolas (or no refinement) are used instead.

    Parameters
    ----------
    ncc : (h, w) array
        Correlation surface.
    r, c : int
        Integer position of the maximum.

    Returns
    -------
    row, col : float
        Refined position; each offset is clipped to [-0.5, 0.5].
    """
    h, w = ncc.shape
    if 0 < r < h - 1 and 0 < c < w - 1:
        n = ncc[r - 1 : r + 2, c - 1 : c + 2].astype(np.float64)
        gx = 0.5 * (n[1, 2] - n[1, 0])
        gy = 0.5 * (n[2, 1] - n[0, 1])
        hxx = n[1, 2] - 2 * n[1, 1] + n[1, 0]
        hyy = n[2, 1] - 2 * n[1, 1] + n[0, 1]
        hxy = 0.25 * (n[2, 2] - n[2, 0] - n[0, 2] + n[0, 0])
        det = hxx * hyy - hxy * hxy
        if hxx < 0 and det > 0:
            dc = -(hyy * gx - hxy * gy) / det
            dr = -(hxx * gy - hxy * gx) / det
            if abs(dc) <= 1.0 and abs(dr) <= 1.0:
                return r + float(np.clip(dr, -0.5, 0.5)), c + float(np.clip(dc, -0.5, 0.5))
    dr = dc = 0.0
    if 0 < r < h - 1:
        a, b, d = float(ncc[r - 1, c]), float(ncc[r, c]), float(ncc[r + 1, c])
        den = a - 2.0 * b + d
        if den < 0:
            dr = float(np.clip(0.5 * (a - d) / den, -0.5, 0.5))
    if 0 < c < w - 1:
        a, b, d = float(ncc[r, c - 1]), float(ncc[r, c]), float(ncc[r, c + 1])
        den = a - 2.0 * b + d
        if den < 0:
            dc = float(np.clip(0.5 * (a - d) / den, -0.5, 0.5))
    return r + dr, c + dc


def peak_curvature(ncc: NDArray[Any], r: int, c: int) -> tuple[float, float]:
    """Negative second differences (row, col) of the correlation at an interior peak (per px^2).

    Positive for a proper maximum; 0 on the border of ``ncc``.
    """
    h, w = ncc.shape
    cr = float(2 * ncc[r, c] - ncc[r - 1, c] - ncc[r + 1, c]) if 0 < r < h - 1 else 0.0
    cc = float(2 * ncc[r, c] - ncc[r, c - 1] - ncc[r, c + 1]) if 0 < c < w - 1 else 0.0
    return cr, cc


@dataclass(frozen=True)
class LSMResult:
    """Outcome of :func:`lsm_refine`.

    Attributes
    ----------
    uv : (2,) float
        Refined photo position of the template centre (pixels).
    cov : (2, 2) float
        Covariance of ``uv`` (px^2) from the normal equations scaled by the residual variance;
        NaN when not converged.
    sigma_px : float
        sqrt(trace(cov) / 2), the RMS per-axis standard deviation (px).
    converged : bool
    iterations : int
    affine : (2, 2) float
        Fitted linear part mapping template offsets to photo offsets.
    gain, offset : float
        Radiometric model ``template ~ offset + gain * photo``.
    residual_std : float
        RMS residual in template grey units.
    ncc : float
        Correlation of the template with the fitted (resampled) photo patch: the match quality
        after shape and radiometry are compensated; NaN when not converged.
    """

    uv: NDArray[np.float64]
    cov: NDArray[np.float64]
    sigma_px: float
    converged: bool
    iterations: int
    affine: NDArray[np.float64]
    gain: float
    offset: float
    residual_std: float
    ncc: float = np.nan


def _failed(uv0: NDArray[np.float64], it: int) -> LSMResult:
    nan2 = np.full((2, 2), np.nan)
    return LSMResult(uv0.copy(), nan2, np.nan, False, it, np.eye(2), np.nan, np.nan, np.nan)


@dataclass(frozen=True)
class _TemplateModel:
    """The template's side of the least-squares matching, fixed over the iterations."""

    Tc: NDArray[np.float32]  # centred template (flat), zero off the mask
    wgt: NDArray[np.float32]  # 1 on the pixels that take part, else 0 (flat)
    npx: float  # number of those pixels
    t_mean: float
    t_var: float
    J0: NDArray[np.float32]  # (n_geo, th * tw) Jacobian in the template frame
    N0: NDArray[np.float64]  # J0 J0^T


def _template_model(
    T: NDArray[np.float32], template_mask: NDArray[np.bool_] | None, affine: bool
) -> _TemplateModel | None:
    """Gradients, weights and normal matrix of the template; None when too few pixels or no
    texture take part."""
    th, tw = T.shape
    m = np.ones((th, tw), bool) if template_mask is None else np.asarray(template_mask, bool)
    # Central differences need both neighbours: drop the border and pixels next to the mask.
    mi = np.zeros((th, tw), np.uint8)
    mi[1:-1, 1:-1] = m[1:-1, 1:-1]
    if not m.all():
        k3 = np.ones((3, 3), np.uint8)
        mi = np.asarray(
            cv2.erode(mi, k3, borderType=cv2.BORDER_CONSTANT, borderValue=0), dtype=np.uint8
        )
    wgt = mi.astype(np.float32).reshape(-1)
    npx = float(wgt.sum())
    n_geo = 6 if affine else 2
    if npx <= n_geo + 4:
        return None
    cx, cy = (tw - 1) / 2.0, (th - 1) / 2.0
    x = np.broadcast_to(np.arange(tw, dtype=np.float32) - np.float32(cx), (th, tw)).reshape(-1)
    y = np.broadcast_to(
        (np.arange(th, dtype=np.float32) - np.float32(cy))[:, None], (th, tw)
    ).reshape(-1)
    gx = np.zeros((th, tw), np.float32)
    gy = np.zeros((th, tw), np.float32)
    gx[:, 1:-1] = 0.5 * (T[:, 2:] - T[:, :-2])
    gy[1:-1, :] = 0.5 * (T[2:, :] - T[:-2, :])
    gx = gx.reshape(-1) * wgt
    gy = gy.reshape(-1) * wgt
    Tf = T.reshape(-1)
    t_mean = float(Tf @ wgt) / npx
    Tc = (Tf - np.float32(t_mean)) * wgt
    t_var = float(Tc @ Tc) / npx
    if not t_var > 0:
        return None
    J0 = np.stack([gx, gy, gx * x, gx * y, gy * x, gy * y] if affine else [gx, gy])
    N0 = (J0 @ J0.T).astype(np.float64)
    return _TemplateModel(Tc, wgt, npx, t_mean, t_var, J0, N0)


def _photo_crop(
    photo: NDArray[np.floating], uv0: NDArray[np.float64], size: tuple[int, int], max_shift: float
) -> tuple[NDArray[np.float32], int, int] | None:
    """The photo crop holding every sample the iteration may need (generous for the affine)
    and its top-left (col, row); None when too little of it is in the photo."""
    th, tw = size
    h, w = photo.shape
    half = 0.5 * np.hypot(tw, th) * 1.25 + max_shift + 3
    c0 = max(int(np.floor(uv0[0] - half)), 0)
    c1 = min(int(np.ceil(uv0[0] + half)) + 1, w)
    r0 = max(int(np.floor(uv0[1] - half)), 0)
    r1 = min(int(np.ceil(uv0[1] + half)) + 1, h)
    if c1 - c0 < 4 or r1 - r0 < 4:
        return None
    return np.ascontiguousarray(photo[r0:r1, c0:c1], dtype=np.float32), c0, r0


def _jacobian_map(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """(6, 6) map of the template-frame Jacobian to the photo frame (gradients through A^-T)."""
    i00, i01, i10, i11 = np.linalg.inv(A).ravel()
    return np.array(
        [
            [i00, i01, 0, 0, 0, 0],
            [i10, i11, 0, 0, 0, 0],
            [0, 0, i00, 0, i01, 0],
            [0, 0, 0, i00, 0, i01],
            [0, 0, i10, 0, i11, 0],
            [0, 0, 0, i10, 0, i11],
        ]
    )


def _diverged(
    uv0: NDArray[np.float64],
    s: NDArray[np.float64],
    A: NDArray[np.float64],
    max_shift: float,
    shape: tuple[int, int],
) -> bool:
    """The guard of the iteration: moved too far, shape degenerate, or left the photo."""
    h, w = shape
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return bool(
        np.hypot(*(s - uv0)) > max_shift
        or not 0.5 < det < 2.0
        or not (-0.5 <= s[0] <= w - 0.5 and -0.5 <= s[1] <= h - 0.5)
    )


def lsm_refine(
    photo: NDArray[np.floating],
    template: NDArray[np.floating],
    template_mask: NDArray[np.bool_] | None,
    uv0: ArrayLike,
    *,
    affine: bool = True,
    max_iter: int = 15,
    tol: float = 2e-3,
    max_shift: float = 2.0,
) -> LSMResult:
    """Least-squares matching of a template in a photo, starting at ``uv0``.

    Model: ``template(x) = offset + gain * photo(A x + s)`` over template offsets x from the
    template centre, photo resampled bilinearly. Gauss-Newton with the Jacobian taken from the
    template's gradients mapped through ``A`` (at the optimum ``gain * grad photo`` equals
    ``A^-T grad template``), so the normal matrix is built once and each iteration costs one
    resampling and one product; gain and offset are solved in closed form every iteration.

    Parameters
    ----------
    photo : (h, w) float array
        Grey photo.
    template : (th, tw) float array
        Template (reference), e.g. from :func:`georeg.features.warp.warp_template`.
    template_mask : (th, tw) bool array or None
        Pixels that take part (None = all).
    uv0 : (2,) array
        Start position (photo pixels) of the template centre ``((tw-1)/2, (th-1)/2)``.
    affine : bool
        Estimate the 4 affine shape parameters (else shift only); gain/offset always.
    max_iter, tol : int, float
        Iterations; convergence when the shift update is below ``tol`` px.
    max_shift : float
        Divergence guard: moving further than this from ``uv0`` (px) fails.

    Returns
    -------
    LSMResult
        ``converged`` False (with ``uv == uv0``) when the iteration diverged, became singular,
        left the photo or ran out of iterations. ``cov`` is ``s0^2 (J^T J)^-1`` restricted to
        the shift, with ``s0^2`` the residual variance (pixels treated as independent).
    """
    uv0 = np.asarray(uv0, dtype=float).reshape(2)
    T = np.ascontiguousarray(template, dtype=np.float32)
    th, tw = T.shape
    h, w = photo.shape
    if th < 5 or tw < 5:
        return _failed(uv0, 0)
    tm = _template_model(T, template_mask, affine)
    if tm is None:
        return _failed(uv0, 0)
    found = _photo_crop(photo, uv0, (th, tw), max_shift)
    if found is None:
        return _failed(uv0, 0)
    crop, c0, r0 = found
    n_geo = 6 if affine else 2
    cx, cy = (tw - 1) / 2.0, (th - 1) / 2.0
    npx, wgt, Tc = tm.npx, tm.wgt, tm.Tc

    A = np.eye(2)
    s = uv0.copy()
    Mt = np.eye(n_geo)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    for it in range(1, max_iter + 1):
        # Template offset (x, y) samples the photo at A (x, y) + s.
        tx = s[0] - c0 - A[0, 0] * cx - A[0, 1] * cy
        ty = s[1] - r0 - A[1, 0] * cx - A[1, 1] * cy
        M = np.array([[A[0, 0], A[0, 1], tx], [A[1, 0], A[1, 1], ty]])
        P = cv2.warpAffine(crop, M, (tw, th), flags=flags, borderMode=cv2.BORDER_REPLICATE)
        Pf = P.reshape(-1)
        p_mean = float(Pf @ wgt) / npx
        Pc = (Pf - np.float32(p_mean)) * wgt
        p_var = float(Pc @ Pc) / npx
        if not p_var > 0:
            return _failed(uv0, it)
        cov_tp = float(Tc @ Pc) / npx
        gain = cov_tp / p_var
        if not gain > 0:
            return _failed(uv0, it)
        e = Tc - np.float32(gain) * Pc  # residual of the best radiometric fit
        # Jacobian columns J = J0^T Mt: photo-frame gradient = A^-T template gradient.
        if affine:
            Mt = _jacobian_map(A)
        N = Mt.T @ tm.N0 @ Mt
        b = Mt.T @ (tm.J0 @ e).astype(np.float64)
        try:
            dp = np.linalg.solve(N, b)
        except np.linalg.LinAlgError:
            return _failed(uv0, it)
        if not np.all(np.isfinite(dp)):
            return _failed(uv0, it)
        s = s + dp[:2]
        if affine:
            A = A + np.array([[dp[2], dp[3]], [dp[4], dp[5]]])
        if _diverged(uv0, s, A, max_shift, (h, w)):
            return _failed(uv0, it)
        if np.hypot(dp[0], dp[1]) < tol:
            s0 = float(e @ e) / max(npx - n_geo - 2, 1.0)
            try:
                cov = np.asarray(np.linalg.inv(N)[:2, :2] * s0, dtype=np.float64)
            except np.linalg.LinAlgError:
                return _failed(uv0, it)
            sig = float(np.sqrt(max(np.trace(cov), 0.0) / 2.0))
            rho = cov_tp / np.sqrt(tm.t_var * p_var)
            offset = tm.t_mean - gain * p_mean
            return LSMResult(s, cov, sig, True, it, A, gain, offset, np.sqrt(s0), float(rho))
    return _failed(uv0, max_iter)
