"""The matching and adjustment stages of one round: landmarks found in the photo
(:func:`match`), the pose adjusted on the consensus (:func:`adjust_pose`), and the screening
of a round's matches for the next one."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import diagnose
from .._options import merge_options
from .._timing import stage
from ..camera import Camera, Pose
from ..errors import ResectionError
from ..features.landmarks import Landmark
from ..features.locate import MatchOptions, match_rendered
from ..features.matching import Match, match_landmarks
from ..geo.raster import Raster
from ..geo.scene import Scene
from ..pnp.adjust import Adjustment, adjust
from ..pnp.resect import MIN_CONSENSUS, Resection


@dataclass(frozen=True)
class MatchRoundOptions:
    """Options of :func:`match`; every field is also accepted by it as a keyword shortcut
    (``match(..., template_px=64)``).

    Attributes
    ----------
    template_px : int
        Side of the correlation template (pixels of the photo given); required.
    legacy : (Raster, Raster), optional
        Working-frame ortho and DEM rasters: the local-plane matcher runs instead of the
        rendered prediction.
    min_sigma_px : float
        Floor of a match's sigma for the plane matcher (pixels).
    aligned : bool
        Whole-pixel predictions and fit starts (rendered prediction only; see
        :class:`~georeg.features.locate.MatchOptions`), for a pose already good to a
        fraction of a pixel.
    progress : callable(i, n), optional
        Called per matched landmark; ends with ``i == n``.
    pose_cov : (6, 6) array, optional
        Full pose covariance for the search windows, replacing ``sigmas`` there (an
        image-anchored prior from the global search, :attr:`ApproxPose.pose_cov`).
    fit_steps : int, optional
        Re-rendering Gauss-Newton steps of each sub-pixel fit (rendered prediction only;
        None: :attr:`MatchOptions.max_iterations <georeg.features.locate.MatchOptions>`).
        Given (the first round), a fit within its own std also counts as settled
        (``MatchOptions.settled_sd`` 1).
    local_contrast_px : float
        Fit on both images' local contrast of this Gaussian sigma (photo pixels; rendered
        prediction only; 0: the photo itself; see :mod:`georeg.features.locate`).
    """

    template_px: int | None = None
    legacy: tuple[Raster, Raster] | None = None
    min_sigma_px: float = 0.3
    aligned: bool = False
    progress: Callable[[int, int], None] | None = None
    pose_cov: NDArray[np.float64] | None = None
    fit_steps: int | None = None
    local_contrast_px: float = 0.0


@stage("matching (render + NCC)")
def match(
    img: NDArray[np.float32],
    camera: Camera,
    pose: Pose,
    scene: Scene,
    lms: list[Landmark],
    sigmas: tuple[float, float, float],
    *,
    options: MatchRoundOptions | None = None,
    **shortcuts: Any,
) -> list[Match]:
    """Prediction and matching: every landmark located in the photo around its prediction
    from ``pose`` with uncertainty ``sigmas`` (xy m, z m, angle deg), with templates of
    ``template_px``. With ``legacy`` (working-frame ortho and DEM rasters) the local-plane
    matcher runs instead. ``progress(i, n)`` ends with ``i == n`` (the matchers report
    matched landmarks only). Settings in ``options`` (:class:`MatchRoundOptions`) or as
    keywords."""
    opt = merge_options(MatchRoundOptions, options, shortcuts, "match")
    if opt.template_px is None:
        raise TypeError("match() missing the setting 'template_px'")
    progress = opt.progress
    if progress is None:
        return _match(img, camera, pose, scene, lms, sigmas, opt)
    last = [0]

    def report(i: int, n: int) -> None:
        last[0] = i
        progress(i, n)

    out = _match(img, camera, pose, scene, lms, sigmas, replace(opt, progress=report))
    if last[0] < len(lms):
        progress(len(lms), len(lms))
    return out


def _match(
    img: NDArray[np.float32],
    camera: Camera,
    pose: Pose,
    scene: Scene,
    lms: list[Landmark],
    sigmas: tuple[float, float, float],
    opt: MatchRoundOptions,
) -> list[Match]:
    """The matcher ``opt`` asks for (plane or rendered), run over every landmark."""
    template_px, legacy, min_sigma_px, progress = (
        opt.template_px,
        opt.legacy,
        opt.min_sigma_px,
        opt.progress,
    )
    assert template_px is not None
    if legacy is not None:
        return match_landmarks(
            img,
            camera,
            pose,
            lms,
            legacy[0],
            legacy[1],
            sigma_xy_m=sigmas[0],
            sigma_z_m=sigmas[1],
            sigma_angle_deg=sigmas[2],
            template_px=template_px,
            sigma_min_px=min_sigma_px,
            progress=progress,
            pose_cov=opt.pose_cov,
        )
    mo = MatchOptions(
        template_px=template_px,
        aligned=opt.aligned,
        pose_cov=opt.pose_cov,
        local_contrast_px=opt.local_contrast_px,
    )
    if opt.fit_steps is not None:
        # The first round: its fits predict the next round's, so one within its own precision
        # counts as settled (at a coarse pyramid level most stop short of 0.1 px in two steps).
        mo = replace(mo, max_iterations=opt.fit_steps, settled_sd=1.0)
    return match_rendered(
        img,
        camera,
        pose,
        scene,
        np.array([[lm.x, lm.y, lm.z] for lm in lms]),
        [lm.id for lm in lms],
        sigma_xy_m=sigmas[0],
        sigma_z_m=sigmas[1],
        sigma_angle_deg=sigmas[2],
        options=mo,
        progress=progress,
    )


@stage("refinement")
def adjust_pose(
    res: Resection,
    good: list[Match],
    camera: Camera,
    scene: Scene,
    interior_sigma: tuple[float, ...] | None = None,
) -> Adjustment:
    """Refinement: generalised least squares on the consensus with each match's covariance,
    the reference's accuracy and the camera's (``interior_sigma``: focal relative, principal
    point in ``camera``'s pixels) (:func:`georeg.pnp.adjust.adjust`)."""
    inl = np.nonzero(res.inliers)[0]
    X = np.array([good[i].xyz for i in inl])
    uv = np.array([good[i].uv for i in inl])
    cov = np.array([_match_cov(good[i]) for i in inl])
    acc = scene.accuracy
    return adjust(
        res.pose,
        X,
        uv,
        cov,
        camera,
        ground_cov=acc.random_cov,
        common_cov=acc.common_cov,
        common_radius_m=acc.extent_radius_m,
        interior_sigma=interior_sigma,
    )


def _match_cov(m: Match) -> NDArray[np.float64]:
    c = np.asarray(m.cov, dtype=float)
    if c.shape == (2, 2) and np.all(np.isfinite(c)) and np.linalg.det(c) > 0:
        return c
    s = m.sigma_px if math.isfinite(m.sigma_px) else 1.0
    return np.eye(2) * s * s


def _screen(matches: list[Match], max_sigma_px: float) -> list[Match]:
    """Matches good enough for RANSAC/LD; fails when fewer than the six-member rule."""
    for m in matches:
        if m.ok and not m.sigma_px <= max_sigma_px:
            m.ok = False
            m.reason = f"imprecise: sigma {m.sigma_px:.2f} px > {max_sigma_px:g} px"
    good = [m for m in matches if m.ok]
    if len(good) < MIN_CONSENSUS:
        raise ResectionError(
            f"only {diagnose.count(len(good), 'landmark')} matched with sufficient quality "
            f"(of {len(matches)}); at least {MIN_CONSENSUS} are needed. Most common reasons: "
            f"{_top_reasons(matches)}"
        )
    return good


def _next_windows(res: Resection, gsd: float, camera: Camera) -> tuple[float, float, float]:
    """The pose sigmas that size the next round's search windows: the improved pose's
    standard deviations (the matcher makes windows of ``n_sigma`` of them), floored so that a
    window still spans 2 GSD and 2 px of rotation, to cover the matches' own errors.

    They are sigmas, not windows: multiplying them by a few standard deviations here as well
    made the windows 9 sigma wide, wide enough to take in the next repeat of a periodic texture
    (crop rows, roof tiles) and refuse its landmark as ambiguous."""
    sd = res.std
    n = MatchOptions.n_sigma
    return (
        max(math.hypot(sd["x"], sd["y"]), 2.0 * gsd / n),
        max(sd["z"], 2.0 * gsd / n),
        max(max(sd["heading"], sd["pitch"], sd["roll"]), math.degrees(2.0 / camera.f) / n),
    )


def _enough_selected(lms: list[Landmark], ortho: str | Path) -> None:
    if len(lms) < MIN_CONSENSUS:
        raise ResectionError(
            f"{ortho}: only {diagnose.count(len(lms), 'landmark')} could be selected in the "
            "photo's footprint "
            f"(too little texture there?); at least {MIN_CONSENSUS} are needed (the "
            "six-member rule)"
        )


def _top_reasons(matches: list[Match], k: int = 3) -> str:
    from collections import Counter

    # Group by kind: numbers in the reasons (peak values, percentages) would split them.
    kinds = (re.sub(r"\s*-?\d+(\.\d+)?%?", "", m.reason.split(":")[0]).strip() for m in matches)
    reasons = Counter(
        k.replace("peak below", "correlation peak too low")
        for k, m in zip(kinds, matches, strict=True)
        if not m.ok and m.reason
    )
    return "; ".join(f"{r} ({n})" for r, n in reasons.most_common(k)) or "none recorded"
