"""Locate landmarks in the photo against the rendered prediction (render, then match).

For each landmark the current pose predicts a photo position and (from its uncertainty) a
search window. The reference is rendered into photo geometry around the prediction
(:func:`georeg.features.prediction.render_templates`) and found in the photo by normalized
cross-correlation (coarse to fine for large windows). The sub-pixel shift ``d`` is then
estimated without ever resampling the photo: the model is

    photo(q) = a + b * R(q - d)

over the integer photo pixels ``q`` of a patch, with ``R`` the rendering at the current pose
(``a``, ``b`` absorb another band, season, sensor or 16-bit DN scale). Each Gauss-Newton step
*re-renders* the template at the shifted positions, so no interpolation of either image biases
the fixed point. The match is the pair (ground point seen at the template centre, the photo
position that shows it).

Where the photo's tones are not an affine function of the reference's over a whole template
(another band: vegetation bright in one, dark in the other), the fit can instead run on both
images' local contrast (``MatchOptions.local_contrast_px``): each divided by its local,
Gaussian-weighted standard deviation after removing the local mean,

    L(X) = (X - G*X) / sqrt(G*(X - G*X)^2 + f^2),

computed on the photo patch and on each re-rendered template after rendering, so that the
filter commutes with the shift (``L`` is translation-equivariant) and the fixed point is the
same. ``f`` keeps flat, noise-only areas from being amplified to unit contrast: at least twice
the photo's noise sigma (:func:`georeg.photo.noise_sigma`) for the photo, and half the median local
standard deviation of each patch for both. The local model costs precision where the affine
one holds (``georegister(local_contrast=True)`` asks for it; ``docs/conventions.md`` has what
it changed on the bench).

The match covariance is the Cramér-Rao bound of the shift, ``N^-1 (J^T C J) N^-1`` with
``J = b grad R``, ``N = J^T J`` and ``C`` the residuals' autocovariance estimated from the patch
itself (lags up to 4 px): residuals that are correlated between neighbouring
pixels (blur, resampling, relief the DEM lacks) carry less information than white noise of the
same variance, and the white-noise bound would claim too much precision.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._options import merge_options
from ..camera import Camera, Pose
from ..errors import InputError
from ..geo.scene import Scene
from ..photo import noise_sigma
from .matching import (
    Match,
    _coarsest_level,
    _fill_masked,
    _gate,
    _LazyPyramid,
    _no_match,
    _search,
    _textured,
    _Window,
    search_ellipses,
)
from .prediction import Prediction, render_templates
from .radiometry import GainField, fit_gain_field
from .subpixel import parabola_peak

__all__ = ["MatchOptions", "local_contrast", "match_rendered", "shift_covariance"]


@dataclass(frozen=True)
class MatchOptions:
    """Options of :func:`match_rendered`.

    Attributes
    ----------
    template_px : int
        Template side (photo pixels).
    n_sigma : float
        Half-width of the search box in standard deviations of the prediction.
    min_score : float
        Lowest admitted correlation (after the sub-pixel fit).
    max_ratio : float
        Highest admitted second-peak / peak ratio (ambiguity).
    min_valid : float
        Lowest admitted fraction of rendered template pixels.
    max_iterations : int
        Re-rendering Gauss-Newton steps of the sub-pixel fit.
    tolerance_px : float
        The fit stops when a step is smaller than this (px).
    settled_px : float
        A fit whose last step is larger than this (px) did not converge: the landmark fails.
    settled_sd : float
        ... unless that step is also smaller than this many of the fit's own standard
        deviations (0: never). A fit stopped short of 0.1 px but within its own precision is
        as good a prediction as a settled one; a solve's first round, which has fewer steps
        and only predicts the next round, takes 1. The last rounds keep 0: there such fits
        are mostly where render and photo differ (reference errors, view-dependent
        differences) and their std is too small; admitting them made the leave-one-out
        suites of ``bench/bench_accuracy.py`` worse (an NGI frame 0.69 -> 1.14 GSD).
    sigma_xy_m, sigma_z_m : float
        Uncertainty of the pose's camera centre, horizontal and vertical (metres, one sigma):
        with ``sigma_angle_deg`` it sets the search windows. Required (None: not given).
    sigma_angle_deg : float
        Uncertainty of each attitude angle (degrees, one sigma). Required.
    aligned : bool
        Render the prediction at whole photo pixels and start each sub-pixel fit at the
        whole-pixel correlation peak, not at its parabola: the fit's first step then takes
        the prediction as its render (one render fewer per template), starting up to half
        a pixel off. For a pose already good to a fraction of a pixel (the wider-template
        round at the converged pose). The search and its gates are the same.
    progress : callable(i, n), optional
        Called after each matched landmark.
    pose_cov : (6, 6) array, optional
        Full pose covariance for the windows (:func:`~georeg.features.matching.search_ellipses`),
        e.g. an image-anchored prior; replaces the three sigmas there (still required).
    gain_field : bool
        Divide the photo by its smooth gain field against the reference (vignetting,
        illumination fall-off; :func:`georeg.features.radiometry.fit_gain_field`), fitted to
        the found templates, before the sub-pixel fit. Only a significant field is used.
    local_contrast_px : float
        Gaussian sigma (photo pixels) of the local contrast the sub-pixel fit runs on (see
        the module notes); 0 (default) fits the photo itself, with one gain and offset per
        template.
    """

    template_px: int = 32
    n_sigma: float = 3.0
    min_score: float = 0.5
    max_ratio: float = 0.85
    min_valid: float = 0.7
    max_iterations: int = 3
    tolerance_px: float = 0.02
    settled_px: float = 0.1
    settled_sd: float = 0.0
    sigma_xy_m: float | None = None
    sigma_z_m: float | None = None
    sigma_angle_deg: float | None = None
    aligned: bool = False
    progress: Callable[[int, int], None] | None = None
    pose_cov: NDArray[np.float64] | None = None
    gain_field: bool = True
    local_contrast_px: float = 0.0


def shift_covariance(
    J: NDArray[np.float64], e: NDArray[np.float64], m: NDArray[np.bool_], max_lag: int = 4
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cramér-Rao covariance (2, 2) of a patch shift, white and correlation-corrected.

    Parameters
    ----------
    J : (th, tw, 2) array
        Derivative of the model with respect to the shift at each pixel (grey / px), with the
        radiometric nuisance projected out.
    e : (th, tw) array
        Residuals (grey).
    m : (th, tw) bool array
        Pixels that took part.
    max_lag : int
        Largest residual lag (px) of the autocovariance.

    Returns
    -------
    white, coloured : (2, 2) arrays (px^2)
        ``s^2 N^-1`` and the sandwich ``N^-1 (J^T C J) N^-1``; the second falls back to the
        first when the autocovariance estimate is not positive definite.
    """
    Jm = J[m]
    npx = len(Jm)
    N = Jm.T @ Jm
    Ninv = np.linalg.inv(N)
    em = e[m]
    s2 = float(em @ em) / max(npx - 4, 1)
    white = s2 * Ninv
    from ._kernels import coloured_products

    M = coloured_products(J, e, m, max_lag)
    coloured = Ninv @ M @ Ninv
    coloured = 0.5 * (coloured + coloured.T)
    if not (np.all(np.isfinite(coloured)) and np.linalg.eigvalsh(coloured).min() > 0):
        coloured = white
    return np.asarray(white, float), np.asarray(coloured, float)


@dataclass
class _Fit:
    xyz: NDArray[np.float64]  # ground point of the final render's centre ray
    uv: NDArray[np.float64]  # where the photo shows it
    cov: NDArray[np.float64]  # Cramer-Rao covariance of uv (px^2)
    rho: float  # post-fit correlation
    converged: bool


def _gn_step(
    P: NDArray[np.float64], T: NDArray[np.float64], m: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float] | None:
    """One Gauss-Newton step of ``P = a + b T(q - d)``: (delta d, J, e, rho), or None.

    ``b`` and ``a`` are the least-squares gain and offset (the offset projected out by
    centring), ``J = -b grad T`` by central differences over the pixels whose neighbours
    are inside ``m`` (centred), ``e`` the residuals; compiled (``features/_kernels.py``)."""
    from ._kernels import gn_step

    return gn_step(P, T, m)


@dataclass
class _Outcomes:
    """Every landmark's match, filled in as the stages decide (None: still open)."""

    ids: Sequence[str]
    xyz: NDArray[np.float64]
    uv_pred: NDArray[np.float64]
    out: list[Match | None]

    def fail(self, i: int, reason: str, score: float = np.nan, ratio: float = np.nan) -> None:
        """Landmark ``i`` is not matched, for ``reason``."""
        self.out[i] = _no_match(self.ids[i], self.uv_pred[i], self.xyz[i], reason, score, ratio)

    def matches(self) -> list[Match]:
        """The decided matches, in landmark order."""
        return [m for m in self.out if m is not None]


def _pose_sigmas(opt: MatchOptions) -> tuple[float, float, float]:
    """The pose uncertainty (xy m, z m, angle deg): required, as it sets the search windows."""
    xy, z, a = opt.sigma_xy_m, opt.sigma_z_m, opt.sigma_angle_deg
    if xy is None or z is None or a is None:
        names = ("sigma_xy_m", "sigma_z_m", "sigma_angle_deg")
        missing = [f"'{k}'" for k, v in zip(names, (xy, z, a), strict=True) if v is None]
        raise TypeError(
            f"match_rendered() missing required keyword argument(s): {', '.join(missing)}"
        )
    return xy, z, a


def _in_view(
    res: _Outcomes, front: NDArray[np.bool_], shape: tuple[int, int], c: tuple[float, float]
) -> list[int]:
    """The landmarks whose template may overlap the photo; the others fail."""
    h, w = shape
    cx, cy = c
    uv_pred = res.uv_pred
    live = []
    for i in range(len(uv_pred)):
        if not front[i] or not np.all(np.isfinite(uv_pred[i])):
            res.fail(i, "behind the camera")
        elif not (-cx <= uv_pred[i, 0] <= w - 1 + cx and -cy <= uv_pred[i, 1] <= h - 1 + cy):
            res.fail(i, "outside photo")
        else:
            live.append(i)
    return live


def _find_template(
    img: NDArray[np.float32],
    pyr: _LazyPyramid,
    pred: Prediction,
    k: int,
    half: NDArray[np.float64],
    max_level: int,
    opt: MatchOptions,
) -> tuple[NDArray[np.float64], tuple[float, float, bool]] | str:
    """Integer search of rendered template ``k`` within ``half`` (u, v) px of its predicted
    top-left: (shift of the parabola peak from the prediction, (score, ratio, on the
    window's edge)), or the reason it failed."""
    h, w = img.shape
    th, tw = pred.templates.shape[1:]
    frac = float(pred.masks[k].mean())
    if frac < opt.min_valid:
        return f"on nodata: template {100 * frac:.0f}% valid"
    mk = pred.masks[k]
    tpl = _fill_masked(pred.templates[k], mk)
    if not _textured(tpl[mk]):
        return "no texture in the template"
    o = pred.origins[k]
    box = _Window.clamped(o - half, o + half, w - tw, h - th)
    if box.empty:
        return "outside photo"
    pk = _search(img, pyr, tpl, box, max_level, opt.min_score)
    if isinstance(pk, str):
        return pk
    rr, cc = parabola_peak(pk.ncc, pk.pr, pk.pc)
    top_left = np.array([pk.u0 + cc, pk.v0 + rr])
    return top_left - o, (pk.score, pk.ratio, box.on_edge(pk.bu, pk.bv))


def _fitted_match(
    lid: str,
    uv_pred: NDArray[np.float64],
    fit: _Fit,
    found: tuple[float, float, bool],
    opt: MatchOptions,
) -> Match:
    """The match of a converged sub-pixel fit, gated."""
    score, ratio, on_edge = found
    sigma = float(np.sqrt(max(np.trace(fit.cov), 0.0) / 2.0))
    quality = max(fit.rho, score) if np.isfinite(fit.rho) else score
    m = Match(
        lid,
        fit.uv,
        uv_pred.copy(),
        quality,
        ratio,
        sigma,
        True,
        "",
        fit.xyz,
        fit.cov,
        "render-lsm",
        score,
    )
    _gate(m, opt.min_score, opt.max_ratio, on_edge)
    return m


def match_rendered(
    photo: NDArray[np.floating],
    camera: Camera,
    pose: Pose,
    scene: Scene,
    xyz: NDArray[np.float64],
    ids: Sequence[str],
    *,
    options: MatchOptions | None = None,
    **shortcuts: Any,
) -> list[Match]:
    """Find landmarks in the photo by correlation with the reference rendered at ``pose``.

    Parameters
    ----------
    photo : (h, w) array
        Grey photo.
    camera : Camera
    pose : Pose
        Current pose (working frame).
    scene : Scene
    xyz : (n, 3) array
        Landmarks (working frame, metres; on the DEM).
    ids : sequence of str
    options : MatchOptions, optional
        Template, search and fit settings; its ``sigma_xy_m``, ``sigma_z_m`` and
        ``sigma_angle_deg`` (the uncertainty of ``pose``, which sets the search windows) are
        required, here or as keywords.
    **shortcuts
        Fields of :class:`MatchOptions` as keywords (``sigma_xy_m``, ``sigma_z_m``,
        ``sigma_angle_deg``, ``progress``, ``template_px``, ...), applied over ``options``.

    Returns
    -------
    list of Match
        One per landmark, in order. ``xyz`` of a match is the ground point seen at the
        template centre (the correspondence's 3-D point), ``uv`` where the photo shows it,
        ``cov`` its Cramér-Rao covariance (correlation-corrected).
    """
    opt = merge_options(MatchOptions, options, shortcuts, "match_rendered")
    sig_xy, sig_z, sig_a = _pose_sigmas(opt)
    img = np.ascontiguousarray(photo, dtype=np.float32)
    if img.ndim != 2:
        raise InputError(f"photo must be a 2-D grey image, got shape {img.shape}")
    h, w = img.shape
    tw = th = int(opt.template_px)
    n = len(xyz)
    if n == 0:
        return []
    cx, cy = (tw - 1) / 2.0, (th - 1) / 2.0
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    uv_pred, cov, front = search_ellipses(
        camera,
        pose,
        xyz,
        sigma_xy_m=sig_xy,
        sigma_z_m=sig_z,
        sigma_angle_deg=sig_a,
        pose_cov=opt.pose_cov,
    )
    half = opt.n_sigma * np.sqrt(np.maximum(np.stack([cov[:, 0, 0], cov[:, 1, 1]], -1), 0))
    half = np.maximum(half, 4.0)
    res = _Outcomes(ids, xyz, uv_pred, [None] * n)
    live = _in_view(res, front, (h, w), (cx, cy))
    if not live:
        return res.matches()
    idx = np.array(live)
    pred, shifts, searched = _searched(img, scene, pose, camera, uv_pred[idx], half[idx], opt)
    found_info: dict[int, tuple[float, float, bool]] = {}
    for k, got in searched.items():
        if isinstance(got, str):
            res.fail(idx[k], got)
        else:
            found_info[k] = got
    field = _gain_field(img, camera, pred, shifts, list(found_info)) if opt.gain_field else None
    fits = _refine(img, scene, pose, camera, pred, shifts, list(found_info), opt, field)
    for k, i in enumerate(idx):
        if k not in found_info:
            continue
        score, ratio, _ = found_info[k]
        fit = fits.get(k)
        if fit is None or not fit.converged:
            res.fail(i, "sub-pixel fit did not converge", score, ratio)
            continue
        if not np.all(np.isfinite(fit.xyz)):
            res.fail(i, "template centre ray misses the DEM", score, ratio)
            continue
        res.out[i] = _fitted_match(ids[i], uv_pred[i], fit, found_info[k], opt)
        if opt.progress is not None:
            opt.progress(i + 1, n)
    return res.matches()


#: Per template: (score, ratio, on the window's edge) when found, else why not.
_Found = dict[int, tuple[float, float, bool] | str]


def _searched(
    img: NDArray[np.float32],
    scene: Scene,
    pose: Pose,
    camera: Camera,
    uv: NDArray[np.float64],
    half: NDArray[np.float64],
    opt: MatchOptions,
) -> tuple[Prediction, NDArray[np.float64], _Found]:
    """The templates rendered at their predicted centres ``uv`` (n, 2) (at the nearest
    whole pixels with ``opt.aligned``) and searched for by NCC within ``half`` (n, 2) px:
    (prediction, shift of each found template from its prediction, what each search
    gave). With ``opt.aligned`` the shifts are whole pixels, so the fit's first render is
    the prediction (see :func:`_refine`)."""
    th = tw = int(opt.template_px)
    cx, cy = (tw - 1) / 2.0, (th - 1) / 2.0
    origins = uv - [cx, cy]
    if opt.aligned:
        origins = np.round(origins)
    pred = render_templates(scene, pose, camera, origins, (th, tw))
    max_level = _coarsest_level(tw, 12)
    pyr = _LazyPyramid(img)
    # Integer search: top-left positions of the template in the photo.
    shifts = np.full((len(uv), 2), np.nan)
    found_info: _Found = {}
    for k in range(len(uv)):
        found = _find_template(img, pyr, pred, k, half[k], max_level, opt)
        if isinstance(found, str):
            found_info[k] = found
        else:
            shifts[k], found_info[k] = found
    if opt.aligned:
        shifts = np.round(shifts)
    return pred, shifts, found_info


def _taken(pred: Prediction, ks: NDArray[np.intp]) -> Prediction:
    """The templates ``ks`` of ``pred``."""
    return Prediction(
        pred.templates[ks],
        pred.masks[ks],
        pred.origins[ks],
        pred.ground[ks],
        pred.ranges[ks],
        pred.scale[ks],
    )


def _gain_field(
    img: NDArray[np.float32],
    camera: Camera,
    pred: Prediction,
    shifts: NDArray[np.float64],
    which: list[int],
) -> GainField | None:
    """The photo's gain field (:func:`georeg.features.radiometry.fit_gain_field`) from the
    found templates, each against the photo patch at its integer-search position."""
    h, w = img.shape
    th, tw = pred.templates.shape[1:]
    uv, mp, mt = [], [], []
    for k in which:
        u0, v0 = (int(a) for a in np.round(pred.origins[k] + shifts[k]))
        if not (0 <= u0 <= w - tw and 0 <= v0 <= h - th):
            continue
        m = pred.masks[k]
        uv.append((u0 + (tw - 1) / 2.0, v0 + (th - 1) / 2.0))
        mp.append(float(img[v0 : v0 + th, u0 : u0 + tw][m].mean()))
        mt.append(float(pred.templates[k][m].mean()))
    return fit_gain_field(uv, mp, mt, camera.pp, (w, h))


def _refine(
    img: NDArray[np.float32],
    scene: Scene,
    pose: Pose,
    camera: Camera,
    pred: Prediction,
    shifts: NDArray[np.float64],
    which: list[int],
    opt: MatchOptions,
    field: GainField | None = None,
) -> dict[int, _Fit]:
    """Re-rendering Gauss-Newton on the shift of every template in ``which`` (batched: one
    render per iteration for all of them), on the photo divided by its gain ``field``; on
    both images' local contrast with ``opt.local_contrast_px``."""
    h, w = img.shape
    th, tw = pred.templates.shape[1:]
    cx, cy = (tw - 1) / 2.0, (th - 1) / 2.0
    s = float(opt.local_contrast_px)
    # The local contrast of a template pixel needs its neighbours to 3 sigma: the patches
    # are rendered and cut that much larger, and cropped after the filter.
    pad = int(math.ceil(3.0 * s)) if s > 0 else 0
    size = (th + 2 * pad, tw + 2 * pad)
    floor = 2.0 * noise_sigma(img) if s > 0 else 0.0
    d = shifts.copy()
    ranges = pred.ranges.copy() if pad == 0 else np.full((len(d), *size), np.nan)
    rendered = np.zeros(len(d), bool)
    active = np.zeros(len(d), bool)
    active[which] = True
    done: dict[int, _Fit] = {}
    # An aligned start is up to half a pixel off, and its first step costs no render: it
    # gets one step more.
    steps = opt.max_iterations + (1 if opt.aligned else 0)
    for it in range(steps):
        ks = np.nonzero(active)[0]
        if ks.size == 0:
            break
        # The photo patch is integer-aligned: render at positions shifted by -d from it.
        q0 = np.round(pred.origins[ks] + d[ks])
        inside = (q0[:, 0] >= 0) & (q0[:, 1] >= 0) & (q0[:, 0] <= w - tw) & (q0[:, 1] <= h - th)
        for k in ks[~inside]:
            active[k] = False
        ks, q0 = ks[inside], q0[inside]
        if ks.size == 0:
            break
        if pad == 0 and np.array_equal(q0 - d[ks], pred.origins[ks]):
            rp = _taken(pred, ks)  # the prediction is this render already
        else:
            # The chips move by about a pixel at most: the last ranges start the ray casting.
            start = ranges[ks] if pad == 0 or rendered[ks].all() else None
            rp = render_templates(scene, pose, camera, q0 - d[ks] - pad, size, ranges=start)
            rendered[ks] = True
        ranges[ks] = rp.ranges
        for j, k in enumerate(ks):
            u0, v0 = int(q0[j, 0]) - pad, int(q0[j, 1]) - pad
            P, pm = _photo_patch(img, u0, v0, size)
            if field is not None:
                P /= field(
                    np.arange(u0, u0 + size[1])[None, :], np.arange(v0, v0 + size[0])[:, None]
                )
            T = rp.templates[j].astype(np.float64)
            m = rp.masks[j]
            if s > 0:
                P, pm = local_contrast(P, pm, s, floor)
                T, m = local_contrast(T, m, s)
                inner = (slice(pad, pad + th), slice(pad, pad + tw))
                P, T, m = P[inner], T[inner], m[inner] & pm[inner]
            step = _gn_step(P, T, m)
            if step is None:
                active[k] = False
                continue
            delta, J, e, rho = step
            if not np.all(np.isfinite(delta)) or np.hypot(*delta) > 3.0:
                active[k] = False
                continue
            d[k] = d[k] + delta
            moved = float(np.hypot(*delta))
            small = moved < opt.tolerance_px
            if small or it == steps - 1:
                _, coloured = shift_covariance(J, e, np.abs(J).sum(axis=2) > 0)
                # The ground point of this render's centre ray, at (q0 - d_old) + (cx, cy),
                # shows in the photo at that position + d_new = q0 + (cx, cy) + delta.
                uv = q0[j] + np.array([cx, cy]) + delta
                sd = math.sqrt(max(float(np.linalg.eigvalsh(coloured)[-1]), 0.0))
                settled = moved < max(opt.settled_px, opt.settled_sd * sd)
                done[k] = _Fit(rp.ground[j].copy(), uv, coloured, rho, settled)
                active[k] = False
    return done


def _photo_patch(
    img: NDArray[np.float32], u0: int, v0: int, size: tuple[int, int]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The photo's (th, tw) patch with top-left (u0, v0) as float, and where it is inside
    the photo (a padded patch may reach past the border)."""
    h, w = img.shape
    th, tw = size
    if 0 <= u0 and 0 <= v0 and u0 + tw <= w and v0 + th <= h:
        return img[v0 : v0 + th, u0 : u0 + tw].astype(np.float64), np.ones(size, bool)
    P = np.zeros(size)
    m = np.zeros(size, bool)
    a0, a1, b0, b1 = max(u0, 0), min(u0 + tw, w), max(v0, 0), min(v0 + th, h)
    P[b0 - v0 : b1 - v0, a0 - u0 : a1 - u0] = img[b0:b1, a0:a1]
    m[b0 - v0 : b1 - v0, a0 - u0 : a1 - u0] = True
    return P, m


def local_contrast(
    X: NDArray[np.float64], valid: NDArray[np.bool_], sigma_px: float, floor: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Local contrast of an image patch (see the module notes).

    Parameters
    ----------
    X : (h, w) array
        Grey levels.
    valid : (h, w) bool array
        Pixels that carry data; the local moments are normalised convolutions over them.
    sigma_px : float
        Gaussian sigma of the local moments (px).
    floor : float
        Least denominator (grey levels, e.g. twice the noise sigma); the patch's own floor
        is half its median local standard deviation.

    Returns
    -------
    L : (h, w) array
        Dimensionless; 0 where not defined.
    ok : (h, w) bool array
        ``valid`` pixels whose window is at least half valid.
    """
    import cv2

    wgt = cv2.GaussianBlur(valid.astype(np.float64), (0, 0), sigma_px)
    ok = valid & (wgt > 0.5)
    wgt = np.maximum(wgt, 1e-12)
    mean = cv2.GaussianBlur(np.where(valid, X, 0.0), (0, 0), sigma_px) / wgt
    dev = np.where(valid, X - mean, 0.0)
    var = np.maximum(cv2.GaussianBlur(dev * dev, (0, 0), sigma_px) / wgt, 0.0)
    f = max(floor, 0.5 * float(np.median(np.sqrt(var[ok])))) if ok.any() else floor
    if not f > 0:
        return np.zeros_like(X), np.zeros_like(valid)
    return np.where(ok, dev / np.sqrt(var + f * f), 0.0), ok
