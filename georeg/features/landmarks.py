"""Landmarks: ground control points to find in the photo.

A landmark is a map point (x, y, z in metres, the ortho/DEM CRS) whose surroundings in the
orthophoto are distinctive enough to be located by correlation. They are either selected
automatically from the ortho (:func:`select_landmarks`) or read from a file
(:func:`read_landmarks`, CSV or GeoJSON); heights missing from a file come from the DEM
(:func:`fill_heights`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from affine import Affine
from numpy.typing import ArrayLike, NDArray

from .._jsonfile import parse_json
from .._options import merge_options
from .._textfile import check_last_row_whole
from ..errors import InputError
from ..geo.raster import Raster
from .matching import second_peak

__all__ = ["Landmark", "LandmarkOptions", "fill_heights", "read_landmarks", "select_landmarks"]


#: Default corner-strength floor, as a fraction of the region's 99th percentile. Low, because
#: a match's covariance comes from its own chip (a weak chip is weighted as such): a high floor
#: lets a few strong edges (roads, roofs) crowd out the texture that covers the rest of the
#: footprint.
MIN_STRENGTH_FRACTION = 0.01

#: Largest ortho window (pixels) on which landmarks are selected at full resolution; larger
#: ones are reduced by a whole factor first (selection needs a chip's texture, not every
#: pixel of it: the landmark's position is found again by matching).
SELECT_MAX_PX = 1 << 24


class HeightSampler(Protocol):
    """Anything with ``sample(x, y) -> (heights, ok)`` in the ortho's CRS (a DEM
    :class:`~georeg.geo.raster.Raster`, or :meth:`georeg.geo.scene.Scene.dem_in`)."""

    def sample(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]: ...


@dataclass(frozen=True)
class Landmark:
    """A ground point to locate in the photo.

    Attributes
    ----------
    id : str
    x, y, z : float
        Map coordinates (metres); ``z`` is NaN when unknown (see :func:`fill_heights`).
    source : str
        Where it came from ("auto", or "file:line").
    strength : float
        Corner strength (structure-tensor minimum eigenvalue, grey^2 / px^2), NaN if unknown.
    distinctiveness : float
        1 - (second-best self-correlation peak within the search radius), NaN if unknown.
    """

    id: str
    x: float
    y: float
    z: float = math.nan
    source: str = ""
    strength: float = math.nan
    distinctiveness: float = math.nan

    @property
    def xyz(self) -> NDArray[np.float64]:
        return np.array([self.x, self.y, self.z])


# --------------------------------------------------------------------------------------------
# automatic selection


def _region_polygon(region: Any) -> NDArray[np.float64]:
    """A region given as a polygon ((k, 2) map vertices) or a bbox (left, bottom, right,
    top), as (k, 2) vertices; checked."""
    arr = np.asarray(region, dtype=float)
    if arr.ndim == 1 and arr.size == 4:
        left, bottom, right, top = arr
        if not (right > left and top > bottom):
            raise InputError(f"region bbox must be (left, bottom, right, top), got {region!r}")
        arr = np.array([[left, bottom], [right, bottom], [right, top], [left, top]])
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 3 or not np.all(np.isfinite(arr)):
        raise InputError("region must be a bbox (left, bottom, right, top) or (k>=3, 2) polygon")
    return arr


def _grid_sides(chip: int, rad: int, f: int) -> tuple[int, int]:
    """Chip side and search radius in pixels of a grid reduced by ``f`` (at least 8 and 2)."""
    return max(chip // f, 8), max(rad // f, 2)


def _cropped(ortho: Raster, region: Any, f: int, chip: int, rad: int) -> Raster:
    """The ortho cut to ``region``'s bounding box plus all that selection reads around it
    (a chip, its search radius and the filters' support), so that the filters run over the
    region rather than a window widened by the prior's uncertainty (7x the region's area for
    a wide prior). The cut starts on multiples of the reduction and of the half-chip bins
    :func:`_corner_peaks` uses, so the selection is the same as on the whole window."""
    h, w = ortho.shape
    arr = _region_polygon(region)
    row, col = ortho.map_to_pixel(arr[:, 0], arr[:, 1])
    c_px, r_px = _grid_sides(chip, rad, f)
    margin = (c_px // 2 + r_px + c_px + 2) * f
    step = f * max(c_px // 2, 1)
    r0 = max(int(math.floor(float(row.min()))) - margin, 0) // step * step
    c0 = max(int(math.floor(float(col.min()))) - margin, 0) // step * step
    r1 = min(int(math.ceil(float(row.max()))) + margin + 1, h)
    c1 = min(int(math.ceil(float(col.max()))) + margin + 1, w)
    if r1 - r0 <= 0 or c1 - c0 <= 0 or (r0, c0, r1, c1) == (0, 0, h, w):
        return ortho
    return replace(
        ortho,
        data=ortho.data[r0:r1, c0:c1],
        valid=ortho.valid[r0:r1, c0:c1],
        transform=ortho.transform * Affine.translation(c0, r0),
        bands=None,
    )


def _region_mask(ortho: Raster, region: Any, step: int = 1) -> NDArray[np.bool_]:
    """Ortho-pixel mask of a polygon ((k, 2) map vertices) or bbox (left, bottom, right, top),
    at every ``step``-th pixel of each axis."""
    h, w = ortho.shape
    arr = _region_polygon(region)
    row, col = ortho.map_to_pixel(arr[:, 0], arr[:, 1])
    mask = np.zeros((h, w), np.uint8)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)  # 4 fractional bits
    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
    # 0/1 bytes viewed as bool: no second window-sized copy.
    return mask.view(bool) if step == 1 else mask.view(bool)[::step, ::step].copy()


#: Full-resolution pixels per strip when a large ortho window is reduced.
_STRIP_PX = 1 << 22


def _reduced(ortho: Raster, f: int) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The ortho (0 where invalid) reduced by the whole factor ``f`` (block means, as
    ``cv2.INTER_AREA``) and its validity (True where the whole block is valid), computed in
    strips of ``f``-row multiples."""
    h, w = ortho.shape
    hh, ww = h // f, w // f
    img = np.empty((hh, ww), np.float32)
    valid = np.empty((hh, ww), bool)
    rows = max(1, (_STRIP_PX // max(w, 1)) // f)  # reduced rows per strip
    for s0 in range(0, hh, rows):
        n = min(rows, hh - s0)
        d = ortho.data[s0 * f : (s0 + n) * f, : ww * f]
        v = ortho.valid[s0 * f : (s0 + n) * f, : ww * f]
        block = np.where(v, d, np.float32(0)).astype(np.float32, copy=False)
        img[s0 : s0 + n] = cv2.resize(block, (ww, n), interpolation=cv2.INTER_AREA)
        valid[s0 : s0 + n] = v.reshape(n, f, ww, f).all(axis=(1, 3))
    return img, valid


def _min_eigen(img: NDArray[np.float32], win: int) -> NDArray[np.float32]:
    """Structure-tensor minimum eigenvalue averaged over ``win`` x ``win`` (vectorized)."""
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    k = (win, win)
    a = np.asarray(cv2.boxFilter(gx * gx, -1, k, borderType=cv2.BORDER_REFLECT), np.float32)
    b = np.asarray(cv2.boxFilter(gx * gy, -1, k, borderType=cv2.BORDER_REFLECT), np.float32)
    c = np.asarray(cv2.boxFilter(gy * gy, -1, k, borderType=cv2.BORDER_REFLECT), np.float32)
    del gx, gy
    # 0.5 (a + c) - sqrt(0.25 (a - c)^2 + b^2), in place (the same operations in the same
    # order): a window-sized temporary less per term on a large ortho.
    t = a - c
    t *= t
    t *= np.float32(0.25)
    b *= b
    t += b
    np.sqrt(t, out=t)
    a += c
    a *= np.float32(0.5)
    a -= t
    return a


@dataclass(frozen=True)
class LandmarkOptions:
    """Settings of :func:`select_landmarks`.

    Attributes
    ----------
    chip_m : float, optional
        Chip side in metres (overrides ``chip_px``).
    chip_px : int
        Chip side in ortho pixels.
    search_radius_px : int
        Radius (ortho pixels) over which a chip must not resemble its own surroundings.
    min_distinctiveness : float
        Minimum of 1 - (second self-correlation peak outside the central lobe), dimensionless.
    min_strength : float, optional
        Minimum corner strength (grey^2 / px^2); default :data:`MIN_STRENGTH_FRACTION` (1 %) of
        the 99th percentile over the region.
    seed : int, optional
        Jitters the spreading grid's origin; None = no jitter (fully deterministic).
    """

    chip_m: float | None = None
    chip_px: int = 64
    search_radius_px: int = 32
    min_distinctiveness: float = 0.25
    min_strength: float | None = None
    seed: int | None = None


@dataclass(frozen=True)
class _Grid:
    """The image selection works on: the (possibly reduced) ortho and the chip geometry."""

    img: NDArray[np.float32]  # grey, 0 where invalid
    f: int  # reduction factor: grid pixel (r, c) covers ortho pixels f r .. f r + f - 1
    chip: int  # chip side, full-resolution ortho pixels
    c_px: int  # chip side, grid pixels
    r_px: int  # self-similarity search radius, grid pixels


@dataclass(frozen=True)
class _Candidates:
    """Candidate chip centres: grid (row, col), corner strength, map (x, y), and whether the
    candidate only fills a bin without a corner (:func:`_corner_peaks`)."""

    pr: NDArray[np.intp]
    pc: NDArray[np.intp]
    ps: NDArray[np.float32]
    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    fill: NDArray[np.bool_]

    def take(self, sel: NDArray[Any]) -> _Candidates:
        """The candidates at ``sel`` (a boolean mask or an index array)."""
        return _Candidates(
            self.pr[sel], self.pc[sel], self.ps[sel], self.xs[sel], self.ys[sel], self.fill[sel]
        )


def _chip_sides(ortho: Raster, opt: LandmarkOptions) -> tuple[int, int]:
    """Chip side and search radius in full-resolution ortho pixels, checked."""
    chip = (
        int(round(opt.chip_m / ortho.resolution[0])) if opt.chip_m is not None else int(opt.chip_px)
    )
    if chip < 8:
        raise InputError(f"chip must be >= 8 ortho pixels, got {chip}")
    rad = int(opt.search_radius_px)
    if rad < 2:
        raise InputError(f"search_radius_px must be >= 2, got {opt.search_radius_px}")
    return chip, rad


def _reduction(shape: tuple[int, int], chip: int) -> int:
    """The factor selection reduces an ortho window of ``shape`` by, for ``chip`` px chips."""
    h, w = shape
    # Very large chips: work on a reduced ortho so the filters stay cheap (chip ~ 48 px).
    f = max(1, chip // 48)
    # A large window (a fine ortho under a wide prior) is reduced too, so that the filters'
    # window-sized temporaries (~32 bytes a pixel) stay bounded; chips keep >= 8 pixels.
    return max(f, min(math.ceil(math.sqrt(h * w / SELECT_MAX_PX)), max(1, chip // 8)))


def _selection_grid(ortho: Raster, chip: int, rad: int, f: int) -> tuple[_Grid, NDArray[np.bool_]]:
    """The ortho reduced by ``f`` (:func:`_reduction`), and its validity."""
    if f > 1:
        # Reduced strip by strip: no full-resolution copy of a (possibly large) window.
        img, valid = _reduced(ortho, f)
    else:
        img = np.where(ortho.valid, ortho.data, np.float32(0)).astype(np.float32, copy=False)
        valid = ortho.valid.copy()
    return _Grid(img, f, chip, *_grid_sides(chip, rad, f)), valid


def _usable(
    ortho: Raster, grid: _Grid, valid: NDArray[np.bool_], region: ArrayLike | None
) -> NDArray[np.bool_]:
    """Grid pixels that can centre a chip: every ortho pixel of it valid, the centre in the
    region, the chip and its search radius inside the grid."""
    hh, ww = grid.img.shape
    k_odd = grid.c_px | 1  # odd, so the footprint is symmetric about the centre pixel
    vf = cv2.boxFilter(valid.astype(np.float32), -1, (k_odd, k_odd), borderType=cv2.BORDER_CONSTANT)
    usable = vf > 0.999
    if region is not None:
        usable &= _region_mask(ortho, region, step=grid.f)[:hh, :ww]
    half = grid.c_px // 2 + grid.r_px
    usable[:half] = False
    usable[-half:] = False
    usable[:, :half] = False
    usable[:, -half:] = False
    return usable


def _corner_peaks(
    grid: _Grid, usable: NDArray[np.bool_], min_strength: float | None, n: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float32], NDArray[np.bool_]]:
    """Local maxima of corner strength above the floor, one per half-chip bin: (row, col,
    strength, fill) in grid pixels.

    When there are fewer than ``n`` maxima (a footprint only a few chips wide, as under a
    reference much coarser than the photo), the strongest pixel of every other half-chip bin
    above the floor joins them, flagged ``fill``: a chip matches on the texture it holds,
    not on a corner at its centre, and without them most of a small footprint would go
    unused. They are picked only after the corners (:func:`select_landmarks`), their chips
    sharing no pixel with any other pick's.
    """
    c_px = grid.c_px
    strength = _min_eigen(grid.img, c_px)
    s_thr = (
        min_strength
        if min_strength is not None
        else MIN_STRENGTH_FRACTION * float(np.percentile(strength[usable], 99))
    )
    above = usable & (strength > s_thr)
    # Non-maximum suppression over a chip-sized neighbourhood.
    dil = cv2.dilate(strength, np.ones((c_px // 2 * 2 + 1,) * 2, np.uint8))
    pr, pc = np.nonzero(above & (strength >= dil))
    # Plateaus (e.g. periodic texture) pass the >= test everywhere: keep the strongest
    # candidate per half-chip bin.
    b = max(c_px // 2, 1)
    nb = grid.img.shape[1] // b + 1
    pr, pc = _strongest_per_bin(pr, pc, strength, b, nb)
    fill = np.zeros(pr.size, bool)
    if pr.size < n:
        ar, ac = np.nonzero(above)
        fr, fc = _strongest_per_bin(ar, ac, strength, b, nb)
        free = ~np.isin((fr // b) * nb + fc // b, (pr // b) * nb + pc // b)
        pr, pc = np.r_[pr, fr[free]], np.r_[pc, fc[free]]
        fill = np.r_[fill, np.ones(int(free.sum()), bool)]
    return pr, pc, strength[pr, pc], fill


def _strongest_per_bin(
    pr: NDArray[np.intp], pc: NDArray[np.intp], strength: NDArray[np.float32], b: int, nb: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Of the pixels (pr, pc), the strongest in every ``b`` x ``b`` bin (``nb`` bins a row),
    bins in row-major order, ties to the first pixel in row-major order.

    One argmax per bin over a padded copy of ``strength`` (blocks as an axis): linear in the
    image, where sorting the candidates by bin and strength cost 14x more on a plateau."""
    if pr.size == 0:
        return pr, pc
    nr = -(-strength.shape[0] // b)
    s = np.full((nr * b, nb * b), -np.inf, np.float32)
    s[pr, pc] = strength[pr, pc]
    blocks = s.reshape(nr, b, nb, b).transpose(0, 2, 1, 3).reshape(nr, nb, b * b)
    arg = blocks.argmax(axis=2)
    best = np.take_along_axis(blocks, arg[..., None], axis=2)[..., 0]
    bi, bj = np.nonzero(best > -np.inf)
    a = arg[bi, bj]
    return bi * b + a // b, bj * b + a % b


def _on_dem(
    ortho: Raster,
    dem: HeightSampler,
    grid: _Grid,
    peaks: tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float32], NDArray[np.bool_]],
) -> _Candidates:
    """The peaks whose chip has a valid DEM height at its centre and around its footprint
    (9 points), with their map coordinates."""
    pr, pc, ps, fill = peaks
    f, chip = grid.f, grid.chip
    xs, ys = ortho.pixel_to_map(pr * f + (f - 1) / 2.0, pc * f + (f - 1) / 2.0)
    hw_m = 0.5 * chip * np.array(ortho.resolution)
    offs = np.array([[i, j] for i in (-1, 0, 1) for j in (-1, 0, 1)], float) * hw_m
    _, okd = dem.sample(xs[:, None] + offs[None, :, 0], ys[:, None] + offs[None, :, 1])
    keep = np.asarray(okd.all(axis=1))
    return _Candidates(pr, pc, ps, xs, ys, fill).take(keep)


def _spreading_cells(
    usable: NDArray[np.bool_], cand: _Candidates, n: int, seed: int | None
) -> NDArray[np.intp]:
    """Cell index of every candidate in a grid of about ``n`` cells over the usable area's
    bounding box (its origin jittered by ``seed``)."""
    ur, uc = np.nonzero(usable.any(axis=1))[0], np.nonzero(usable.any(axis=0))[0]
    r0, r1, c0, c1 = ur.min(), ur.max() + 1, uc.min(), uc.max() + 1
    aspect = (c1 - c0) / max(r1 - r0, 1)
    gx = max(1, int(round(math.sqrt(n * aspect))))
    gy = max(1, int(math.ceil(n / gx)))
    jitter = np.random.default_rng(seed).random(2) if seed is not None else np.zeros(2)
    cell_h, cell_w = (r1 - r0) / gy, (c1 - c0) / gx
    cy = np.clip(((cand.pr - r0) / cell_h + jitter[0]).astype(int), 0, gy)
    cx = np.clip(((cand.pc - c0) / cell_w + jitter[1]).astype(int), 0, gx)
    return np.asarray(cy * (gx + 1) + cx)


def _distinctiveness(grid: _Grid, r: int, c: int) -> float:
    """1 - the second self-correlation peak of the chip centred at grid pixel (r, c)."""
    img, c_px, r_px = grid.img, grid.c_px, grid.r_px
    t0 = c_px // 2
    tpl = img[r - t0 : r - t0 + c_px, c - t0 : c - t0 + c_px]
    win = img[r - t0 - r_px : r - t0 + c_px + r_px, c - t0 - r_px : c - t0 + c_px + r_px]
    if float(tpl.std()) <= 1e-6:
        return 0.0
    ncc = cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
    return 1.0 - max(second_peak(ncc, r_px, r_px, radius=r_px), 0.0)


def _pick_spread(
    grid: _Grid,
    cand: _Candidates,
    cell: NDArray[np.intp],
    n: int,
    min_distinctiveness: float,
    among: NDArray[np.bool_],
    chosen: list[tuple[int, float]],
    disjoint: bool = False,
) -> list[tuple[int, float]]:
    """``chosen`` topped up to ``n`` distinctive candidates of those flagged ``among``, spread
    over the cells and a chip from every other pick (centres a chip apart; with ``disjoint``
    a chip apart along a grid axis, so that no two chips share a pixel): (index into
    ``cand``, distinctiveness); ``cand`` and ``cell`` sorted by cell, strongest first."""
    pr, pc, ps = cand.pr, cand.pc, cand.ps
    idx = np.flatnonzero(among)
    if idx.size == 0 or len(chosen) >= n:
        return chosen
    cell = cell[idx]
    starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    ends = np.r_[starts[1:], len(cell)]
    chosen = list(chosen)
    min_dist2 = float(grid.c_px) ** 2
    # Round 1: the best distinctive candidate of every cell (strongest cells first when there
    # are more cells than wanted); later rounds fill up with runners-up kept a chip apart.
    # Self-similarity tests are the expensive part: a few per cell (repetitive or flat cells
    # would otherwise be tried exhaustively).
    ptr = starts.copy()
    tries = np.zeros(len(starts), int)
    max_tries = 6
    for _round in range(4):
        picks: list[tuple[int, float]] = []
        for ci in range(len(starts)):
            while ptr[ci] < ends[ci] and tries[ci] < max_tries:
                k = int(idx[ptr[ci]])
                ptr[ci] += 1
                if chosen or picks:
                    prev = np.array([q for q, _ in chosen + picks])
                    dr, dc = np.abs(pr[prev] - pr[k]), np.abs(pc[prev] - pc[k])
                    d2 = np.maximum(dr, dc) ** 2 if disjoint else dr**2 + dc**2
                    if d2.min() < min_dist2:
                        continue
                tries[ci] += 1
                dv = _distinctiveness(grid, int(pr[k]), int(pc[k]))
                if dv >= min_distinctiveness:
                    picks.append((k, dv))
                    break
        picks.sort(key=lambda t: -ps[t[0]])
        chosen.extend(picks[: n - len(chosen)])
        if len(chosen) >= n or not picks:
            break
    return chosen


def select_landmarks(
    ortho: Raster,
    dem: HeightSampler,
    n: int,
    *,
    region: ArrayLike | None = None,
    options: LandmarkOptions | None = None,
    **shortcuts: Any,
) -> list[Landmark]:
    """Automatically select well-textured, distinctive, well-spread landmarks.

    Parameters
    ----------
    ortho : Raster
        Grey orthophoto.
    dem : Raster or HeightSampler
        Heights (metres) at (x, y) in the ortho's CRS; landmark z is interpolated bilinearly.
    n : int
        Number of landmarks wanted (fewer are returned when the ortho has fewer good chips).
    region : bbox (left, bottom, right, top) or (k, 2) polygon in map coords, optional
        Expected photo footprint; default the whole ortho.
    options : LandmarkOptions, optional
        Chip size, search radius, thresholds and seed (defaults: ``LandmarkOptions()``).
    **shortcuts
        Fields of :class:`LandmarkOptions` as keywords (``chip_m``, ``chip_px``,
        ``search_radius_px``, ``min_distinctiveness``, ``min_strength``, ``seed``), applied
        over ``options``.

    Returns
    -------
    list of Landmark
        Sorted by id ("A0000", ...), ``source="auto"``.
    """
    opt = merge_options(LandmarkOptions, options, shortcuts, "select_landmarks")
    if n <= 0:
        raise InputError(f"n must be positive, got {n}")
    chip, rad = _chip_sides(ortho, opt)
    f = _reduction(ortho.shape, chip)
    if region is not None:
        ortho = _cropped(ortho, region, f, chip, rad)
    grid, valid = _selection_grid(ortho, chip, rad, f)
    usable = _usable(ortho, grid, valid, region)
    if not usable.any():
        return []
    peaks = _corner_peaks(grid, usable, opt.min_strength, n)
    if peaks[0].size == 0:
        return []
    cand = _on_dem(ortho, dem, grid, peaks)
    if cand.pr.size == 0:
        return []
    cell = _spreading_cells(usable, cand, n, opt.seed)
    order = np.lexsort((-cand.ps, cell))  # by cell, strongest first
    cand, cell = cand.take(order), cell[order]
    # Corners first, as if there were no fills; fills only top up what corners leave, their
    # chips sharing no pixel with any other (errors of matches on shared pixels correlate).
    md = opt.min_distinctiveness
    chosen = _pick_spread(grid, cand, cell, n, md, ~cand.fill, [])
    chosen = _pick_spread(grid, cand, cell, n, md, cand.fill, chosen, disjoint=True)

    zs, _ = dem.sample(cand.xs, cand.ys)
    out = []
    # Stable ids: ordered north-west to south-east.
    chosen.sort(key=lambda t: (cand.pr[t[0]], cand.pc[t[0]]))
    for j, (k, dv) in enumerate(chosen):
        out.append(
            Landmark(
                f"A{j:04d}",
                float(cand.xs[k]),
                float(cand.ys[k]),
                float(zs[k]),
                "auto",
                float(cand.ps[k]),
                float(dv),
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# files


def _num(v: Any, what: str, where: str, allow_empty: bool = False) -> float:
    if allow_empty and (v is None or (isinstance(v, str) and v.strip() == "")):
        return math.nan
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {what} is not a number: {v!r}") from None
    except OverflowError:  # an int beyond float range
        raise InputError(
            f"{where}: {what} is not finite: a number of {len(str(v))} digits"
        ) from None
    if not math.isfinite(x):
        raise InputError(f"{where}: {what} is not finite: {v!r}")
    return x


def _csv_lines(p: Path, text: str) -> Iterator[tuple[int, list[str]]]:
    """(line number, record) of a CSV text; a record the csv module cannot read (e.g. a field
    beyond its 128 KiB limit) is an InputError naming the line."""
    reader = csv.reader(text.splitlines())
    try:
        for row in reader:
            yield reader.line_num, row
    except csv.Error as e:
        raise InputError(f"{p}, line {reader.line_num}: not readable as CSV ({e})") from None


def _read_csv(p: Path, text: str) -> list[Landmark]:
    records = _csv_lines(p, text)
    try:
        _, header = next(records)
    except StopIteration:
        raise InputError(f"{p}: empty landmark file") from None
    cols = [c.strip().lower() for c in header]
    for need in ("id", "x", "y"):
        if need not in cols:
            shown = repr(header) if len(repr(header)) <= 120 else repr(header)[:117] + "..."
            degrees = {"lat", "latitude", "lon", "long", "longitude", "lng"} & set(cols)
            hint = (
                "; latitude and longitude are not read from a CSV (its x, y are eastings "
                "and northings in the ortho's CRS): convert them, or give a GeoJSON of "
                "Points in longitude, latitude"
                if degrees
                else ""
            )
            raise InputError(f"{p}, line 1: header needs columns id,x,y[,z]; got {shown}{hint}")
    ii, ix, iy = cols.index("id"), cols.index("x"), cols.index("y")
    iz = cols.index("z") if "z" in cols else None
    out = []
    rows = [
        (lineno, row)
        for lineno, row in records
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    check_last_row_whole(p, text, rows)  # a cut-off file's last x or y reads as a number
    for lineno, row in rows:
        where = f"{p}, line {lineno}"
        if len(row) < len(cols):
            raise InputError(f"{where}: expected {len(cols)} fields, got {len(row)}")
        lid = row[ii].strip()
        if not lid:
            raise InputError(f"{where}: empty id")
        x = _num(row[ix], "x", where)
        y = _num(row[iy], "y", where)
        z = _num(row[iz], "z", where, allow_empty=True) if iz is not None else math.nan
        out.append(Landmark(lid, x, y, z, f"{p.name}:{lineno}"))
    return out


def _read_geojson(p: Path, text: str) -> list[Landmark]:
    doc = parse_json(text, p)
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise InputError(f"{p}: expected a GeoJSON FeatureCollection")
    feats = doc.get("features")
    if not isinstance(feats, list):
        raise InputError(f"{p}: 'features' must be a list")
    out = []
    for k, ft in enumerate(feats):
        where = f"{p}, feature {k}"
        if not isinstance(ft, dict):
            raise InputError(f"{where}: not a JSON object")
        props = ft.get("properties") or {}
        if not isinstance(props, dict):
            raise InputError(f"{where}: 'properties' must be an object")
        lid = ft.get("id", props.get("id"))
        if lid is None or str(lid).strip() == "":
            raise InputError(f"{where}: no id (feature 'id' or properties.id)")
        if isinstance(lid, bool) or not isinstance(lid, str | int | float):
            raise InputError(f"{where}: id must be a string or a number, got {lid!r}")
        where = f"{p}, feature {k} (id {lid})"
        geom = ft.get("geometry")
        if not isinstance(geom, dict) or geom.get("type") != "Point":
            raise InputError(f"{where}: geometry must be a Point")
        coords = geom.get("coordinates")
        if not isinstance(coords, list) or not 2 <= len(coords) <= 3:
            raise InputError(f"{where}: Point coordinates must be [x, y] or [x, y, z]")
        # JSON numbers only: Python would read "331600" or true as numbers.
        for name, c in zip("xyz", coords, strict=False):
            if isinstance(c, bool) or not isinstance(c, int | float):
                raise InputError(f"{where}: {name} is not a number: {c!r}")
        x = _num(coords[0], "x", where)
        y = _num(coords[1], "y", where)
        if len(coords) == 3:
            z = _num(coords[2], "z", where)
        else:
            z = _num(props.get("z"), "z", where, allow_empty=True)
        out.append(Landmark(str(lid), x, y, z, f"{p.name}#{k}"))
    return out


def landmarks_crs(path: str | Path, landmarks: Sequence[Landmark], default: Any) -> Any:
    """The CRS of a landmark file's coordinates.

    A GeoJSON's ``crs`` member (GeoJSON 2008; GDAL and QGIS write one for a layer that is not
    in WGS 84) names it. A GeoJSON without one whose coordinates all lie within longitude and
    latitude ranges while ``default`` is projected is in WGS 84 longitude, latitude: RFC 7946's
    only CRS, what QGIS exports by default. Otherwise (a CSV; a GeoJSON in map units) it is
    ``default``, the ortho's CRS.

    Parameters
    ----------
    path : str or Path
        The file :func:`read_landmarks` read ``landmarks`` from.
    landmarks : sequence of Landmark
        Its landmarks.
    default : pyproj.CRS
        The ortho's CRS.

    Returns
    -------
    pyproj.CRS

    Raises
    ------
    InputError
        A ``crs`` member that names no CRS pyproj knows.
    """
    from ..geo.crs import parse_crs

    p = Path(path)
    text = p.read_text(encoding="utf-8-sig")
    if not (p.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{")):
        return default
    doc = parse_json(text, p)
    member = doc.get("crs") if isinstance(doc, dict) else None
    if isinstance(member, dict):
        props = member.get("properties")
        name = props.get("name") if isinstance(props, dict) else None
        try:
            return parse_crs(str(name))
        except InputError:
            raise InputError(f"{p}: the GeoJSON's crs {name!r} is not a CRS pyproj knows") from None
    lon_lat = all(abs(lm.x) <= 180.0 and abs(lm.y) <= 90.0 for lm in landmarks)
    if lon_lat and parse_crs(default).is_projected:
        return parse_crs("OGC:CRS84")
    return default


def read_landmarks(path: str | Path) -> list[Landmark]:
    """Read landmarks from a CSV or GeoJSON file.

    CSV: a header with columns ``id, x, y`` and optionally ``z`` (any order, case-insensitive,
    extra columns ignored; empty z = unknown; lines starting with ``#`` are skipped).
    GeoJSON: a FeatureCollection of Points; id from the feature ``id`` or ``properties.id``;
    z from the third coordinate or ``properties.z``. Coordinates are as in the file: map
    metres in the ortho's CRS, or for a GeoJSON in the CRS :func:`landmarks_crs` finds (its
    ``crs`` member, else WGS 84 longitude, latitude when they are degrees). Unknown heights
    are NaN (see :func:`fill_heights`).

    Raises
    ------
    InputError
        Unreadable file, bad header, bad number, duplicate id; the message names the file and
        the line (CSV) or feature index (GeoJSON).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise InputError(f"{p}: cannot read landmark file ({e.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a UTF-8 text file") from None
    is_json = p.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{")
    lms = _read_geojson(p, text) if is_json else _read_csv(p, text)
    seen: dict[str, str] = {}
    for lm in lms:
        if lm.id in seen:
            raise InputError(f"{p}: duplicate landmark id {lm.id!r} ({seen[lm.id]}, {lm.source})")
        seen[lm.id] = lm.source
    if not lms:
        raise InputError(f"{p}: no landmarks")
    return lms


def fill_heights(
    landmarks: Sequence[Landmark], dem: Raster
) -> tuple[list[Landmark], list[tuple[Landmark, str]]]:
    """Give landmarks without z the bilinear DEM height.

    Returns
    -------
    kept : list of Landmark
        Landmarks with a height (given or filled), input order.
    dropped : list of (Landmark, reason)
        Landmarks whose height is unknown and not available from the DEM.
    """
    need = [i for i, lm in enumerate(landmarks) if not math.isfinite(lm.z)]
    filled: dict[int, float] = {}
    if need:
        x = np.array([landmarks[i].x for i in need])
        y = np.array([landmarks[i].y for i in need])
        z, ok = dem.sample(x, y)
        filled = {i: float(zz) for i, zz, o in zip(need, z, ok, strict=True) if o}
    kept: list[Landmark] = []
    dropped: list[tuple[Landmark, str]] = []
    for i, lm in enumerate(landmarks):
        if math.isfinite(lm.z):
            kept.append(lm)
        elif i in filled:
            kept.append(replace(lm, z=filled[i]))
        else:
            dropped.append((lm, f"no DEM height at ({lm.x:.2f}, {lm.y:.2f})"))
    return kept, dropped
