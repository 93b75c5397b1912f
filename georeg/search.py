"""Coarse global search: where a near-vertical photo was taken from, without an approximate pose.

For historical and scanned photos there is no GNSS/INS, only the photo, the camera and the
reference. The search hypothesises the camera's heading over the full circle and its height
over a range, warps the downsampled photo to the reference's north-up grid for each
hypothesis (a nadir view of flat ground at the terrain's median height is an affine map, built
here from :class:`~georeg.camera.Pose` so it follows ``docs/conventions.md`` exactly), and
correlates it with the downsampled reference over the whole search area at once
(normalised cross-correlation, computed by OpenCV through the FFT for large images). The cost
is the number of hypotheses times the search area at the coarse resolution, a few seconds.

The best peaks become approximate poses anchored on the ground point the photo's centre
sees, with an uncertainty of the search's own steps (:func:`georeg.find_pose.anchored_prior`),
ready for the guided matching and RANSAC/LD of :func:`georeg.georegister`, which decides
between them by their consensus's chance (resect's a-contrario count). Significance: the best
peak's robust z-score against the peaks found elsewhere in the search area (a photo of
another place or of noise has no peak that stands out).

Oblique photos are not modelled (the warp assumes a nadir view); photos up to about 5-10
degrees from nadir are found because correlation tolerates the resulting small distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
from numpy.typing import NDArray

from .camera import Camera, Pose
from .errors import InputError

__all__ = ["SearchOptions", "SearchCandidate", "SearchResult", "global_search", "z_threshold"]

#: Width (pixels) of the photo's central square at the coarse level of the sweep.
COARSE_TEMPLATE_PX = 20

#: Coarse peaks (distinct positions) refined at the search resolution.
REFINED_PEAKS = 6


@dataclass(frozen=True)
class SearchOptions:
    """Options of :func:`global_search`.

    Attributes
    ----------
    heading_step_deg : float
        Step of the heading sweep (degrees).
    height_step : float
        Relative step of the height hypotheses (0.1 = heights 10 % apart).
    max_search_px : int
        Longest side of the search image; sets the coarse resolution unless the photo's
        footprint would then be smaller than ``min_template_px``.
    min_template_px : int
        Smallest side (pixels at the coarse resolution) of the photo's central square.
    n_candidates : int
        Candidates returned (distinct positions, best first).
    false_alarms : float
        Expected number of positions of a photo that is not there whose score would pass
        (a-contrario, as resect's ``significance``): the best peak is significant when its
        robust z-score reaches ``Phi^-1(1 - false_alarms / N)``, N the distinct positions of
        the search (the best score at every distinct position); 3.5-4.0 for N = 50-400. The
        null is close to Gaussian: photos of another place and of noise reach z 1.1-2.8
        against N ~ 80-400, at or below the average maximum of N standard normals (2.4-2.9).
    min_z : float, optional
        A fixed z-score threshold instead (None: from ``false_alarms``).
    """

    heading_step_deg: float = 6.0
    height_step: float = 0.1
    max_search_px: int = 640
    min_template_px: int = 40
    n_candidates: int = 3
    false_alarms: float = 0.01
    min_z: float | None = None

    def __post_init__(self) -> None:
        if not 0.5 <= self.heading_step_deg <= 45.0:
            raise InputError(f"heading_step_deg must be in [0.5, 45], got {self.heading_step_deg}")
        if not 0.01 <= self.height_step <= 0.5:
            raise InputError(f"height_step must be in [0.01, 0.5], got {self.height_step}")
        if self.max_search_px < 64 or self.min_template_px < 16 or self.n_candidates < 1:
            raise InputError("max_search_px >= 64, min_template_px >= 16, n_candidates >= 1")
        if not 0.0 < self.false_alarms < 1.0:
            raise InputError(f"false_alarms must be in (0, 1), got {self.false_alarms}")
        if self.min_z is not None and not self.min_z > 0.0:
            raise InputError(f"min_z must be positive, got {self.min_z}")


@dataclass(frozen=True)
class SearchCandidate:
    """One peak of the search.

    Attributes
    ----------
    x, y : float
        Nadir point (camera position) in the reference's frame (metres).
    height_m : float
        Camera height above the ground plane.
    heading_deg : float
        Heading (grid north, ``docs/conventions.md``).
    score : float
        Normalised cross-correlation of the peak.
    z : float
        Robust z-score of the peak against the peaks elsewhere.
    """

    x: float
    y: float
    height_m: float
    heading_deg: float
    score: float
    z: float


@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`global_search`.

    Attributes
    ----------
    candidates : tuple of SearchCandidate
        Distinct positions, best first.
    resolution_m : float
        Cell size of the coarse search grid (metres): the candidates' position step.
    heading_step_deg, height_step : float
        The steps of the sweep (the candidates' attitude and height uncertainty).
    significant : bool
        The best peak's z-score reached ``significance_z``.
    margin : float
        Best score minus the best score at another position.
    hypotheses : int
        Heading x height hypotheses correlated.
    significance_z : float
        The z-score a peak needed (:attr:`SearchOptions.false_alarms` over the null's
        positions, or ``SearchOptions.min_z``).
    """

    candidates: tuple[SearchCandidate, ...]
    resolution_m: float
    heading_step_deg: float
    height_step: float
    significant: bool
    margin: float
    hypotheses: int
    significance_z: float = 4.0


def _decimate(img: NDArray[np.float32], factor: int) -> NDArray[np.float32]:
    import cv2

    if factor <= 1:
        return img
    h, w = img.shape
    return cv2.resize(
        img, (max(w // factor, 1), max(h // factor, 1)), interpolation=cv2.INTER_AREA
    ).astype(np.float32)


def _fill(img: NDArray[np.float32]) -> NDArray[np.float32]:
    out = np.array(img, dtype=np.float32)
    bad = ~np.isfinite(out)
    if bad.any():
        out[bad] = float(np.mean(out[~bad])) if (~bad).any() else 0.0
    return out


def _search_image(
    ortho: NDArray[np.float32],
    transform: tuple[float, float, float, float, float, float],
    box: tuple[float, float, float, float],
    r: float,
) -> NDArray[np.float32]:
    """The reference resampled to a north-up grid of cell ``r`` over ``box`` (top-left at
    (box[0], box[3]))."""
    import cv2

    a, b, c, d, e, f = transform
    res = math.sqrt(abs(a * e - b * d))
    k = max(int(r / res), 1)
    small = _decimate(_fill(ortho), k)
    # Ortho pixel (col, row) centre-based of the decimated image -> map: the affine scaled by k.
    A = np.array([[a * k, b * k, c], [d * k, e * k, f]])
    Ainv = np.linalg.inv(np.vstack([A, [0, 0, 1]]))[:2]
    w = int(math.ceil((box[2] - box[0]) / r))
    h = int(math.ceil((box[3] - box[1]) / r))
    # Search pixel (i, j) centre -> map (x0 + (i + 0.5) r, y1 - (j + 0.5) r) -> decimated
    # ortho corner coordinates -> cv2's centre coordinates (- 0.5).
    S = np.array([[r, 0.0, box[0] + 0.5 * r], [0.0, -r, box[3] - 0.5 * r], [0.0, 0.0, 1.0]])
    M = Ainv @ S
    M[:, 2] -= 0.5
    out = cv2.warpAffine(
        small,
        M,
        (w, h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REFLECT,
    )
    return np.asarray(out, dtype=np.float32)


def _template_affine(
    camera: Camera, heading: float, height: float, r: float, side: int, q: int
) -> NDArray[np.float64]:
    """2x3 map from template pixels (north-up grid of cell ``r``, nadir point at its centre)
    to pixels of the photo decimated by ``q``, for a nadir camera at ``height``."""
    cam = camera.without_distortion()
    pose = Pose.from_heading_pitch_roll([0.0, 0.0, height], heading, 0.0, 0.0)
    pts = np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0], [0.0, -r, 0.0]])
    uv = pose.project(pts, cam)
    p0, pi, pj = uv
    c = (side - 1) / 2.0
    M = np.column_stack([pi - p0, pj - p0, p0 - c * (pi - p0) - c * (pj - p0)])
    # Full-resolution photo pixel centres -> decimated: (u + 0.5) / q - 0.5.
    M = M / q
    M[:, 2] += 0.5 / q - 0.5
    return M


def _peaks(ncc: NDArray[np.float32], radius: int, k: int) -> list[tuple[float, int, int]]:
    """Up to ``k`` local maxima (score, row, col), at least ``radius`` apart."""
    import cv2

    size = 2 * max(radius, 1) + 1
    dil = cv2.dilate(ncc, np.ones((size, size), np.uint8))
    rows, cols = np.nonzero((ncc >= dil) & np.isfinite(ncc))
    if rows.size == 0:
        return []
    s = ncc[rows, cols]
    order = np.argsort(-s)[:k]
    return [(float(s[i]), int(rows[i]), int(cols[i])) for i in order]


def global_search(
    photo: NDArray[np.floating],
    camera: Camera,
    ortho: NDArray[np.floating],
    ortho_transform: tuple[float, float, float, float, float, float],
    area: tuple[float, float, float, float],
    height_range: tuple[float, float],
    options: SearchOptions | None = None,
) -> SearchResult:
    """Find candidate camera positions, headings and heights of a near-vertical photo.

    Parameters
    ----------
    photo : (h, w) array
        Grey photo (any scale of grey values).
    camera : Camera
        Its interior orientation (the distortion is ignored at the coarse scale).
    ortho : (H, W) array
        Grey reference in a metric, north-up-ish frame, covering ``area`` plus half a
        footprint around it; NaN for no data.
    ortho_transform : 6-tuple
        Its affine ``(a, b, c, d, e, f)`` (rasterio's, corner based):
        ``x = a col + b row + c``, ``y = d col + e row + f`` (metres).
    area : (minx, miny, maxx, maxy)
        Where the camera's nadir point may be (metres, the ortho's frame).
    height_range : (min, max)
        Camera height above the ground (metres).
    options : SearchOptions, optional

    Returns
    -------
    SearchResult
        ``candidates`` best first; ``significant`` False when nothing stands out.

    Raises
    ------
    InputError
        An empty area, a bad height range, or a photo too small for the search.
    """
    opt = options or SearchOptions()
    img, hmin, hmax, box_area = _checked_inputs(photo, area, height_range)
    plan = _plan(img.shape, camera, ortho_transform, box_area, (hmin, hmax), opt)
    ortho32 = np.asarray(ortho, dtype=np.float32)
    # Coarse to fine: the sweep over every heading and height runs at a level where the
    # photo's central square is about COARSE_TEMPLATE_PX wide; the best positions are then
    # refined at the search resolution around each, with steps a quarter as large.
    S1 = _search_image(ortho32, ortho_transform, plan.box, plan.r1)
    sweep = _Sweep(img, camera, plan.box, box_area, hmax)
    found1, n_hyp = _coarse_peaks(sweep, S1, plan, hmin)
    radius = 0.25 * plan.short_min
    seeds, rest1 = _distinct(found1, radius, REFINED_PEAKS)
    S = _search_image(ortho32, ortho_transform, plan.box, plan.r) if plan.r < plan.r1 else S1
    found, n_refined = _refine_seeds(sweep, S, plan, seeds, hmin, opt.heading_step_deg)
    if not found:
        found = list(seeds)
    found.sort(key=lambda p: -p[0])
    cands, _ = _distinct(found, radius, opt.n_candidates)
    out, margin = _scored(cands, found1, rest1, radius)
    # Under the null (the photo is not there) every distinct position's best score, the best
    # one included, is a draw from it: the best must beat len(rest1) of them.
    n_null = len(rest1) - 1
    z_needed = opt.min_z if opt.min_z is not None else z_threshold(opt.false_alarms, len(rest1))
    return SearchResult(
        candidates=out,
        resolution_m=plan.r,
        heading_step_deg=opt.heading_step_deg,
        height_step=opt.height_step,
        # Without other positions (fewer than 2) there is no null to stand out from.
        significant=n_null >= 2 and out[0].z >= z_needed,
        margin=margin,
        hypotheses=n_hyp + n_refined,
        significance_z=z_needed,
    )


def z_threshold(false_alarms: float, n_positions: int) -> float:
    """The robust z-score a best peak needs: ``Phi^-1(1 - false_alarms / n_positions)``.

    Parameters
    ----------
    false_alarms : float
        Expected number of null positions above the threshold (dimensionless).
    n_positions : int
        Distinct positions searched (at least 1 is assumed).

    Returns
    -------
    float
        The threshold (standard deviations).
    """
    return NormalDist().inv_cdf(1.0 - false_alarms / max(n_positions, 1))


_Peak = tuple[float, float, float, float, float]  # (score, x, y, height, heading)
_Box = tuple[float, float, float, float]


def _checked_inputs(
    photo: NDArray[np.floating], area: _Box, height_range: tuple[float, float]
) -> tuple[NDArray[np.float32], float, float, _Box]:
    """The photo as float32 grey, the height range and the area, rejected when unusable."""
    img = np.asarray(photo, dtype=np.float32)
    if img.ndim != 2:
        raise InputError(f"photo must be a grey (h, w) image, got shape {img.shape}")
    hmin, hmax = (float(v) for v in height_range)
    if not 0 < hmin <= hmax:
        raise InputError(f"height range must be 0 < min <= max, got {height_range}")
    x0, y0, x1, y1 = (float(v) for v in area)
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"search area must have minx < maxx and miny < maxy, got {area}")
    return img, hmin, hmax, (x0, y0, x1, y1)


@dataclass(frozen=True)
class _Plan:
    """The search's grids and steps.

    Attributes
    ----------
    r, r1 : float
        Cell of the search resolution and of the coarse sweep (metres).
    box : (minx, miny, maxx, maxy)
        The area padded by half the largest footprint (metres).
    short_min : float
        The footprint's short side at the lowest height (metres).
    step1, hstep1 : float
        The coarse sweep's heading step (degrees) and relative height step.
    """

    r: float
    r1: float
    box: _Box
    short_min: float
    step1: float
    hstep1: float


def _plan(
    shape: tuple[int, ...],
    camera: Camera,
    transform: tuple[float, float, float, float, float, float],
    area: _Box,
    heights: tuple[float, float],
    opt: SearchOptions,
) -> _Plan:
    """Resolutions and steps: as coarse as the area's size allows while the photo's central
    square keeps ``min_template_px``, never finer than the reference."""
    h, w = shape
    hmin, hmax = heights
    x0, y0, x1, y1 = area
    f = camera.f
    short_min = min(w, h) * hmin / f  # footprint's short side at the lowest height (m)
    long_max = max(w, h) * hmax / f
    r_area = max(x1 - x0, y1 - y0) / opt.max_search_px
    r_templ = short_min / (math.sqrt(2.0) * opt.min_template_px)
    a, b, _, d, e, _ = transform
    res = math.sqrt(abs(a * e - b * d))
    r = max(min(r_area, r_templ), res)
    pad = 0.5 * long_max
    return _Plan(
        r=r,
        r1=max(r, short_min / (math.sqrt(2.0) * COARSE_TEMPLATE_PX)),
        box=(x0 - pad, y0 - pad, x1 + pad, y1 + pad),
        short_min=short_min,
        step1=min(2.0 * opt.heading_step_deg, 15.0),
        hstep1=min(2.0 * opt.height_step, 0.4),
    )


def _coarse_peaks(
    sweep: _Sweep, S1: NDArray[np.float32], plan: _Plan, hmin: float
) -> tuple[list[_Peak], int]:
    """The coarse sweep over every heading and height: its peaks best first, and the number
    of hypotheses."""
    heights1 = _heights(hmin, sweep.hmax, plan.hstep1)
    headings1 = np.arange(0.0, 360.0, plan.step1)
    found1 = sweep.run(S1, plan.r1, (0, 0), heights1, headings1, peaks_per=4)
    if not found1:
        raise InputError(
            "the photo's footprint is too small or too large for the search area at the "
            "given height range (check --height-range and the camera's focal length)"
        )
    found1.sort(key=lambda p: -p[0])
    return found1, len(heights1) * len(headings1)


def _refine_seeds(
    sweep: _Sweep,
    S: NDArray[np.float32],
    plan: _Plan,
    seeds: list[_Peak],
    hmin: float,
    heading_step_deg: float,
) -> tuple[list[_Peak], int]:
    """Each seed's best peak at the search resolution, with steps a quarter of the coarse
    ones, in a window around it; and the number of hypotheses."""
    h, w = sweep.img.shape
    f = sweep.camera.f
    r, r1, box = plan.r, plan.r1, plan.box
    step1, hstep1 = plan.step1, plan.hstep1
    found: list[_Peak] = []
    n_hyp = 0
    for sd in seeds:
        _, px, py, H0, hd0 = sd
        hs = [
            H
            for H in H0 * np.exp(np.linspace(-hstep1, hstep1, 5))
            if hmin / 1.2 <= H <= sweep.hmax * 1.2
        ]
        hds = hd0 + np.arange(-step1, step1 + 1e-9, heading_step_deg / 2.0)
        # A window of a few coarse cells around the seed, plus the largest template.
        half = 3.0 * r1 + 0.5 * max(w, h) * max(hs) / f
        col0 = max(int((px - half - box[0]) / r), 0)
        row0 = max(int((box[3] - (py + half)) / r), 0)
        col1 = min(int(math.ceil((px + half - box[0]) / r)), S.shape[1])
        row1 = min(int(math.ceil((box[3] - (py - half)) / r)), S.shape[0])
        crop = S[row0:row1, col0:col1]
        got = sweep.run(crop, r, (row0, col0), hs, hds, peaks_per=1)
        n_hyp += len(hs) * len(hds)
        if got:
            found.append(max(got, key=lambda p: p[0]))
    return found, n_hyp


def _scored(
    cands: list[_Peak], found1: list[_Peak], rest1: list[float], radius: float
) -> tuple[tuple[SearchCandidate, ...], float]:
    """The candidates with their robust z-scores, and the best score's margin over the best
    elsewhere."""
    # The null: the coarse level's best score at every other distinct position. The z-score
    # compares coarse scores (the refined ones are higher by the finer steps).
    others = np.array(rest1[1:]) if len(rest1) > 2 else np.array([0.0, 0.0])
    med = float(np.median(others))
    mad = 1.4826 * float(np.median(np.abs(others - med))) or 1e-6

    def z_at(c: _Peak) -> float:
        near = [p[0] for p in found1 if math.hypot(p[1] - c[1], p[2] - c[2]) < radius]
        return ((max(near) if near else c[0]) - med) / mad

    out = tuple(
        SearchCandidate(x=c[1], y=c[2], height_m=c[3], heading_deg=c[4], score=c[0], z=z_at(c))
        for c in cands
    )
    runner = float(others.max()) if len(rest1) > 1 else 0.0
    return out, (rest1[0] if rest1 else 0.0) - runner


def _heights(hmin: float, hmax: float, step: float) -> list[float]:
    n = max(int(math.ceil(math.log(hmax / hmin) / math.log1p(step))), 0) + 1
    if n == 1:
        return [hmin]
    return [float(v) for v in hmin * np.exp(np.linspace(0.0, math.log(hmax / hmin), n))]


def _distinct(
    peaks: list[tuple[float, float, float, float, float]], radius: float, k: int
) -> tuple[list[tuple[float, float, float, float, float]], list[float]]:
    """The best ``k`` peaks at least ``radius`` apart, and the best score at every distinct
    position (best first); ``peaks`` sorted best first."""
    keep: list[tuple[float, float, float, float, float]] = []
    reps: list[tuple[float, float, float, float, float]] = []
    for p in peaks:
        if any(math.hypot(p[1] - c[1], p[2] - c[2]) < radius for c in reps):
            continue
        reps.append(p)
        if len(keep) < k:
            keep.append(p)
    return keep, [p[0] for p in reps]


class _Sweep:
    """Correlates the photo, warped for each heading and height hypothesis, over a search
    image (or a crop of it)."""

    def __init__(
        self,
        img: NDArray[np.float32],
        camera: Camera,
        box: tuple[float, float, float, float],
        area: tuple[float, float, float, float],
        hmax: float,
    ) -> None:
        self.img, self.camera, self.box, self.area, self.hmax = img, camera, box, area, hmax
        self._small: dict[int, NDArray[np.float32]] = {}

    def _photo(self, q: int) -> NDArray[np.float32]:
        import cv2

        if q not in self._small:
            # Decimated so that even at the greatest height a template pixel takes at least
            # one of its pixels; slightly blurred against aliasing at the lower heights.
            dec = _decimate(_fill(self.img), q)
            self._small[q] = np.asarray(cv2.GaussianBlur(dec, (0, 0), 0.7), dtype=np.float32)
        return self._small[q]

    def run(
        self,
        S: NDArray[np.float32],
        r: float,
        offset: tuple[int, int],
        heights: list[float] | NDArray[np.float64],
        headings: NDArray[np.float64],
        peaks_per: int,
    ) -> list[tuple[float, float, float, float, float]]:
        """Peaks (score, x, y, height, heading) whose nadir point lies in the area."""
        import cv2

        h, w = self.img.shape
        f = self.camera.f
        q = max(int(r * f / self.hmax), 1)
        small = self._photo(q)
        x0, y0, x1, y1 = self.area
        out: list[tuple[float, float, float, float, float]] = []
        for H in heights:
            fw, fh = w * H / f / r, h * H / f / r  # footprint in search pixels
            for hd in headings:
                t = math.radians(float(hd))
                side = int(0.95 * min(fw, fh) / (abs(math.cos(t)) + abs(math.sin(t))))
                if side < 8 or side >= min(S.shape):
                    continue
                M = _template_affine(self.camera, float(hd) % 360.0, float(H), r, side, q)
                templ = cv2.warpAffine(
                    small,
                    M,
                    (side, side),
                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                    borderMode=cv2.BORDER_REFLECT,
                )
                if float(np.std(templ)) <= 1e-6:
                    continue
                ncc = np.asarray(cv2.matchTemplate(S, templ, cv2.TM_CCOEFF_NORMED), np.float32)
                c = (side - 1) / 2.0
                for s, row, col in _peaks(ncc, max(side // 4, 2), peaks_per):
                    # Template top-left (col, row) -> its centre, the nadir point.
                    px = self.box[0] + (offset[1] + col + c + 0.5) * r
                    py = self.box[3] - (offset[0] + row + c + 0.5) * r
                    if x0 <= px <= x1 and y0 <= py <= y1:
                        out.append((s, px, py, float(H), float(hd) % 360.0))
        return out
