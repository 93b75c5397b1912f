"""Scanned film: fiducial marks, the interior orientation, and the frame image a pose is solved in.

A scanned aerial photo is a raster of the film, not of the camera's image plane: the film sits
anywhere on the scanner's glass, a little rotated, and the scanner's pixels are not exactly the
nominal size. The camera report fixes the image plane by its fiducial marks, whose calibrated
coordinates (mm) it lists. The interior orientation is the affine map from scan pixels to those
coordinates, fitted to the marks found in the scan; its residuals (micrometres) say how well the
scan was measured (a good scan: a few micrometres).

Conventions (stated once here, and in ``docs/conventions.md``):

- **Film coordinates** are the camera report's: millimetres, x to the right and y up when the
  photo is viewed with the data strip where the report puts it, origin where the report puts it
  (usually the fiducial centre). The principal point is given in the same frame.
- **Scan pixels** are (column, row) with georeg's pixel-centre convention: the centre of the
  top-left pixel is (0, 0).
- The **interior orientation** is ``film_mm = A @ (col, row) + t`` (a 2 x 3 affine).
- The **frame image** resamples the scan onto a grid aligned with the film axes: its pixel
  (c, r) is the film point ``(x0 + c * p, y1 - r * p)``, with ``p`` the frame pixel size (mm)
  and ``(x0, y1)`` the top-left of the fiducials' bounding box. The pose, and every image-space
  output, refer to the frame image, as MicMac's resampled images do; the interior orientation
  in RESULT.json maps them back to the scan.

Mark detection correlates a model of the mark (a dot, a cross or a ring, or the user's own
template image) with the scan in a window around where the report puts each mark, keeps the
best few peaks per mark, and takes the set of peaks that agree with one similarity transform
(a film that is shifted and turned on the glass), so that a scratch or a bright roof near a
mark does not take its place. Lens distortion of film cameras (the report's radial table) is
not modelled.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from .camera import Camera
from .errors import InputError

__all__ = [
    "FiducialMark",
    "FilmCamera",
    "InteriorOrientation",
    "RectifiedScan",
    "detect_fiducials",
    "fit_interior_orientation",
    "rectify_scan",
]

#: Peaks kept per mark for the consistency search.
PEAKS_PER_MARK = 3

#: Lowest correlation a mark's peak may have.
MIN_MARK_NCC = 0.5

#: Rows of the frame image resampled at a time (bounds the remap's coordinate maps).
RESAMPLE_ROWS = 1024
#: The finest frame pixel, as a fraction of the scan pixel: a frame image finer than half the
#: scan pixel holds no more detail, only up to 4 times the scan's memory (and far more: a
#: frame_pixel_mm in the wrong unit asked for terabytes).
MIN_FRAME_PIXEL_FRACTION = 0.5

_SHAPES = ("dot", "cross", "ring")


@dataclass(frozen=True)
class FiducialMark:
    """The look of a fiducial mark, to find it by correlation.

    Attributes
    ----------
    shape : {"dot", "cross", "ring"}
        A filled disc, two crossed bars, or a circle line with a dot in its centre.
    size_mm : float
        Diameter of the dot or ring, or length of the cross's bars (mm on the film).
    line_mm : float
        Width of the cross's bars or of the ring's line (mm).
    polarity : {"bright", "dark"}
        The mark against its surroundings in the scan (bright on a dark frame in a positive).
    template : (h, w) float array, optional
        The user's own image of the mark, centred on its reference point, with
        ``template_pixel_mm``; used instead of the shape.
    template_pixel_mm : float, optional
        Pixel size (mm) of ``template``.
    """

    shape: str = "dot"
    size_mm: float = 1.0
    line_mm: float = 0.15
    polarity: str = "bright"
    template: NDArray[np.float32] | None = field(default=None, compare=False, repr=False)
    template_pixel_mm: float | None = None

    def __post_init__(self) -> None:
        if self.shape not in _SHAPES:
            raise InputError(
                f"fiducial_mark.shape must be one of {list(_SHAPES)}, got {self.shape!r}"
            )
        if self.polarity not in ("bright", "dark"):
            raise InputError(
                f"fiducial_mark.polarity must be 'bright' or 'dark', got {self.polarity!r}"
            )
        for name in ("size_mm", "line_mm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"fiducial_mark.{name} must be a positive number (mm), got {v!r}")
        if self.template is not None and not (
            self.template_pixel_mm is not None and self.template_pixel_mm > 0
        ):
            raise InputError("fiducial_mark: a template image needs its template_pixel_mm")

    def image(self, pixel_mm: float) -> NDArray[np.float32]:
        """The mark at ``pixel_mm`` (mm per scan pixel): odd-sided, its reference point at the
        centre pixel, with a margin of background for the correlation to see the edge."""
        if self.template is not None:
            assert self.template_pixel_mm is not None
            k = self.template_pixel_mm / pixel_mm
            t = np.asarray(self.template, np.float32)
            h, w = t.shape
            side = max(int(round(max(h, w) * k)) | 1, 5)
            # Resampled about its centre so that the reference point stays at the centre pixel.
            m = np.array(
                [
                    [1 / k, 0, (w - 1) / 2 - (side - 1) / 2 / k],
                    [0, 1 / k, (h - 1) / 2 - (side - 1) / 2 / k],
                ]
            )
            if k < 1:  # smooth before shrinking, as a scanner's optics would
                t = np.asarray(cv2.GaussianBlur(t, (0, 0), 0.5 / k), np.float32)
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            out = cv2.warpAffine(t, m, (side, side), flags=flags, borderMode=cv2.BORDER_REPLICATE)
            return np.asarray(out, np.float32)
        reach = 0.5 * self.size_mm + self.line_mm
        half = int(math.ceil(1.5 * reach / pixel_mm)) + 2
        ss = 5  # supersampling: the edges' partial coverage, so the centre is sub-pixel exact
        n = (2 * half + 1) * ss
        g = (np.arange(n) + 0.5) / ss - (half + 0.5)
        x, y = np.meshgrid(g * pixel_mm, g * pixel_mm)
        r = np.hypot(x, y)
        if self.shape == "dot":
            on = r <= 0.5 * self.size_mm
        elif self.shape == "ring":
            on = (np.abs(r - 0.5 * self.size_mm) <= 0.5 * self.line_mm) | (r <= self.line_mm)
        else:
            arm = 0.5 * self.size_mm
            lw = 0.5 * self.line_mm
            on = ((np.abs(x) <= lw) & (np.abs(y) <= arm)) | ((np.abs(y) <= lw) & (np.abs(x) <= arm))
        img = on.reshape(2 * half + 1, ss, 2 * half + 1, ss).mean(axis=(1, 3)).astype(np.float32)
        return img if self.polarity == "bright" else 1.0 - img


@dataclass(frozen=True)
class FilmCamera:
    """A metric film camera, as its calibration report gives it, and how it was scanned.

    Attributes
    ----------
    focal_mm : float
        Calibrated focal length (mm).
    fiducials_mm : dict of str to (float, float)
        Calibrated fiducial coordinates (mm, film frame: x right, y up).
    scan_pixel_mm : float
        Nominal scan pixel size (mm; 25.4 / dpi). The fitted interior orientation gives the
        actual one; this only predicts where the marks are.
    principal_point_mm : (float, float)
        Principal point in the film frame (mm).
    mark : FiducialMark
        The look of the marks.
    search_mm : float
        Radius (mm on the film) around its predicted place within which each mark is sought:
        how far the film may sit from the scan's centre.
    frame_pixel_mm : float, optional
        Pixel size (mm) of the frame image; default the nominal scan pixel.
    """

    focal_mm: float
    fiducials_mm: dict[str, tuple[float, float]]
    scan_pixel_mm: float
    principal_point_mm: tuple[float, float] = (0.0, 0.0)
    mark: FiducialMark = field(default_factory=FiducialMark)
    search_mm: float = 10.0
    frame_pixel_mm: float | None = None

    def __post_init__(self) -> None:
        for name in ("focal_mm", "scan_pixel_mm", "search_mm"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number (mm), got {v!r}")
        fp = self.frame_pixel_mm
        if fp is not None and not (isinstance(fp, int | float) and math.isfinite(fp) and fp > 0):
            raise InputError(f"frame_pixel_mm must be positive, got {fp!r}")
        if fp is not None and fp < MIN_FRAME_PIXEL_FRACTION * self.scan_pixel_mm:
            # Sized before anything is allocated: finer than the scan adds no detail, only
            # memory (the frame image is built whole).
            raise InputError(
                f"frame_pixel_mm {fp:g} is finer than {MIN_FRAME_PIXEL_FRACTION:g} of the scan "
                f"pixel (scan_pixel_mm {self.scan_pixel_mm:g}): the frame image would have "
                f"{(self.scan_pixel_mm / fp) ** 2:.3g} times the scan's pixels and no more "
                "detail; is it in another unit? (default: the scan pixel)"
            )
        if len(self.fiducials_mm) < 3:
            raise InputError(
                f"fiducials_mm needs at least 3 fiducials (an affine has 6 unknowns), got "
                f"{len(self.fiducials_mm)}"
            )
        xy = np.array(list(self.fiducials_mm.values()), float)
        if xy.shape[1:] != (2,) or not np.all(np.isfinite(xy)):
            raise InputError("fiducials_mm: each fiducial must be [x, y] in mm")
        if abs(np.linalg.det(np.cov(xy.T))) < 1e-6:
            raise InputError(
                "fiducials_mm: the fiducials lie on a line; the affine is undetermined"
            )

    @property
    def frame_bounds_mm(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the frame image: the fiducials' bounding box."""
        xy = np.array(list(self.fiducials_mm.values()), float)
        return (
            float(xy[:, 0].min()),
            float(xy[:, 1].min()),
            float(xy[:, 0].max()),
            float(xy[:, 1].max()),
        )

    def frame_camera(self, pixel_mm: float | None = None) -> Camera:
        """The pinhole camera of the frame image at ``pixel_mm`` (default
        :attr:`frame_pixel_mm`, else the scan pixel)."""
        p = pixel_mm or self.frame_pixel_mm or self.scan_pixel_mm
        x0, y0, x1, y1 = self.frame_bounds_mm
        size = (int(math.floor((x1 - x0) / p)) + 1, int(math.floor((y1 - y0) / p)) + 1)
        px, py = self.principal_point_mm
        return Camera(self.focal_mm / p, principal_point=((px - x0) / p, (y1 - py) / p), size=size)


@dataclass(frozen=True)
class InteriorOrientation:
    """The affine from scan pixels to film millimetres, and how well the marks fit it.

    Attributes
    ----------
    affine : (2, 3) float
        ``film_mm = affine[:, :2] @ (col, row) + affine[:, 2]``.
    names : list of str
        The fiducials used, in the camera report's order.
    scan_px : (n, 2) float
        Where each was found in the scan (col, row).
    residuals_um : (n, 2) float
        Film-frame residuals of the fit (micrometres, x and y).
    missing : list of str
        Fiducials not found (or not consistent with the others).
    """

    affine: NDArray[np.float64]
    names: list[str]
    scan_px: NDArray[np.float64]
    residuals_um: NDArray[np.float64]
    missing: list[str]

    @property
    def rms_um(self) -> float:
        """Root mean square of the residuals over both axes (micrometres); NaN with only
        three fiducials (an exact fit)."""
        n = len(self.names)
        if n <= 3:
            return math.nan
        # 2n observations, 6 unknowns: the unbiased rms per axis.
        return float(math.sqrt(np.sum(self.residuals_um**2) / (2 * n - 6)))

    @property
    def pixel_um(self) -> tuple[float, float]:
        """Scan pixel size along the scan's columns and rows (micrometres)."""
        a = self.affine[:, :2]
        return (1000.0 * float(np.hypot(*a[:, 0])), 1000.0 * float(np.hypot(*a[:, 1])))

    @property
    def rotation_deg(self) -> float:
        """Angle of the scan's column axis from the film's x axis (degrees, counter-clockwise
        on the film)."""
        a = self.affine[:, :2]
        # A scan column step (+1 col) goes along film +x; the row axis along film -y.
        return math.degrees(math.atan2(a[1, 0], a[0, 0]))

    @property
    def shear_deg(self) -> float:
        """Departure of the scan's axes from perpendicular (degrees)."""
        a = self.affine[:, :2]
        c = float(np.dot(a[:, 0], -a[:, 1]) / (np.hypot(*a[:, 0]) * np.hypot(*a[:, 1])))
        return math.degrees(math.asin(max(-1.0, min(1.0, c))))

    def film_from_scan(self, px: NDArray[np.float64]) -> NDArray[np.float64]:
        """Film mm of scan pixels ``px`` ((n, 2) col, row)."""
        return np.asarray(px, float) @ self.affine[:, :2].T + self.affine[:, 2]

    def scan_from_film(self, mm: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scan pixels (col, row) of film points ``mm`` ((n, 2))."""
        inv = np.linalg.inv(self.affine[:, :2])
        return (np.asarray(mm, float) - self.affine[:, 2]) @ inv.T

    def to_dict(self) -> dict[str, Any]:
        """The RESULT.json block (``docs/formats.md``)."""
        return {
            "affine_mm_from_scan_px": np.round(self.affine, 12).tolist(),
            "rms_um": None if math.isnan(self.rms_um) else round(self.rms_um, 3),
            "scan_pixel_um": [round(v, 4) for v in self.pixel_um],
            "rotation_deg": round(self.rotation_deg, 5),
            "shear_deg": round(self.shear_deg, 5),
            "fiducials": {
                n: {
                    "scan_px": [round(float(v), 3) for v in self.scan_px[i]],
                    "residual_um": [round(float(v), 3) for v in self.residuals_um[i]],
                }
                for i, n in enumerate(self.names)
            },
            "missing": list(self.missing),
        }


@dataclass(frozen=True)
class RectifiedScan:
    """A scan resampled into its frame image.

    Attributes
    ----------
    image : (h, w) array
        The frame image (the scan's dtype; 0 outside the scan).
    camera : Camera
        Its pinhole camera.
    interior : InteriorOrientation
    frame_pixel_mm : float
    frame_origin_mm : (float, float)
        Film (x, y) of the frame image's pixel (0, 0).
    """

    image: NDArray[Any]
    camera: Camera
    interior: InteriorOrientation
    frame_pixel_mm: float
    frame_origin_mm: tuple[float, float]

    def write(self, path: str | Path) -> Path:
        """Write the frame image (a plain image, TIFF or PNG by the extension): 8 bit when its
        grey levels fit, else 16 bit, else float32; written to a temporary file first."""
        from ._atomic import atomic_path

        img = np.asarray(self.image)
        if img.dtype.kind == "f":
            top = float(np.nanmax(img)) if img.size else 0.0
            if top <= 255.0:
                img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
            elif top <= 65535.0:
                img = np.clip(np.rint(img), 0, 65535).astype(np.uint16)
        p = Path(path)
        with atomic_path(p) as tmp:
            if not cv2.imwrite(tmp, img):
                raise InputError(f"{p}: cannot write the frame image (use .tif or .png)")
        return p

    def to_dict(self) -> dict[str, Any]:
        """The RESULT.json ``interior_orientation`` block."""
        d = self.interior.to_dict()
        d["frame_pixel_mm"] = self.frame_pixel_mm
        d["frame_origin_mm"] = list(self.frame_origin_mm)
        return d


def _peaks(ncc: NDArray[np.float32], k: int, sep: int) -> list[tuple[float, float, float]]:
    """The ``k`` best local maxima of ``ncc`` at least ``sep`` apart: (col, row, score), the
    position refined by a parabola through the peak and its neighbours on each axis."""
    work = ncc.copy()
    out: list[tuple[float, float, float]] = []
    h, w = work.shape
    for _ in range(k):
        _, best, _, (c, r) = cv2.minMaxLoc(work)
        if not math.isfinite(best) or best < MIN_MARK_NCC:
            break
        dc = dr = 0.0
        if 0 < c < w - 1:
            a, b, d = ncc[r, c - 1], ncc[r, c], ncc[r, c + 1]
            den = a - 2 * b + d
            dc = 0.5 * (a - d) / den if den < 0 else 0.0
        if 0 < r < h - 1:
            a, b, d = ncc[r - 1, c], ncc[r, c], ncc[r + 1, c]
            den = a - 2 * b + d
            dr = 0.5 * (a - d) / den if den < 0 else 0.0
        out.append((c + dc, r + dr, float(best)))
        work[max(r - sep, 0) : r + sep + 1, max(c - sep, 0) : c + sep + 1] = -np.inf
    return out


def _similarity(src: NDArray[np.float64], dst: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 2 x 3 similarity (with reflection allowed) mapping two points ``src`` to ``dst``:
    film mm to scan pixels, whose y axis is flipped."""
    # Film y up, scan rows down: flip y first, then a proper similarity.
    s = src * np.array([1.0, -1.0])
    ds, dd = s[1] - s[0], dst[1] - dst[0]
    zs, zd = complex(*ds), complex(*dd)
    m = zd / zs
    a = np.array([[m.real, -m.imag], [m.imag, m.real]]) @ np.diag([1.0, -1.0])
    t = dst[0] - a @ src[0]
    return np.column_stack([a, t])


def _candidates(
    scan: NDArray[Any], film: FilmCamera
) -> tuple[list[str], NDArray[np.float64], list[list[tuple[float, float, float]]]]:
    """For each fiducial: its predicted scan pixel and its best correlation peaks there."""
    h, w = scan.shape
    names = list(film.fiducials_mm)
    mm = np.array([film.fiducials_mm[n] for n in names], float)
    centre = mm.mean(axis=0)
    s = film.scan_pixel_mm
    pred = np.column_stack(
        [(w - 1) / 2 + (mm[:, 0] - centre[0]) / s, (h - 1) / 2 - (mm[:, 1] - centre[1]) / s]
    )
    tpl = film.mark.image(s)
    half = tpl.shape[0] // 2
    rad = int(math.ceil(film.search_mm / s))
    found: list[list[tuple[float, float, float]]] = []
    for u, v in pred:
        c0, r0 = int(round(u)) - rad - half, int(round(v)) - rad - half
        c1, r1 = int(round(u)) + rad + half + 1, int(round(v)) + rad + half + 1
        cc0, rr0, cc1, rr1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
        if cc1 - cc0 <= tpl.shape[1] or rr1 - rr0 <= tpl.shape[0]:
            found.append([])
            continue
        win = np.asarray(scan[rr0:rr1, cc0:cc1], np.float32)
        ncc = np.asarray(cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED), np.float32)
        ncc[~np.isfinite(ncc)] = -1.0  # a flat window (outside the film) has no peak
        found.append(
            [
                (c + cc0 + half, r + rr0 + half, q)
                for c, r, q in _peaks(ncc, PEAKS_PER_MARK, 2 * half)
            ]
        )
    return names, pred, found


def detect_fiducials(
    scan: NDArray[Any], film: FilmCamera
) -> tuple[dict[str, tuple[float, float]], list[str]]:
    """Find the fiducial marks of ``film`` in ``scan``.

    Parameters
    ----------
    scan : (h, w) array
        The grey scan.
    film : FilmCamera

    Returns
    -------
    found : dict of str to (float, float)
        Scan pixel (col, row) of each mark found, in the report's order.
    missing : list of str
        Marks with no peak, or none consistent with the others.

    Raises
    ------
    InputError
        When fewer than three marks agree with one placement of the film.
    """
    names, _pred, cands = _candidates(scan, film)
    mm = np.array([film.fiducials_mm[n] for n in names], float)
    tol = max(3.0, 0.15 / film.scan_pixel_mm)  # 0.15 mm: far above any scan's error
    best: tuple[int, float, list[int | None]] = (0, -math.inf, [None] * len(names))
    for i, j in itertools.combinations(range(len(names)), 2):
        for a, b in itertools.product(cands[i], cands[j]):
            t = _similarity(mm[[i, j]], np.array([a[:2], b[:2]]))
            scale = math.hypot(t[0, 0], t[1, 0]) * film.scan_pixel_mm
            if not 0.9 < scale < 1.1:  # the scan pixel is known to better than 10 %
                continue
            p = mm @ t[:, :2].T + t[:, 2]
            pick: list[int | None] = []
            n_ok, score = 0, 0.0
            for k in range(len(names)):
                d = [math.hypot(c[0] - p[k, 0], c[1] - p[k, 1]) for c in cands[k]]
                m = int(np.argmin(d)) if d else -1
                if m >= 0 and d[m] <= tol:
                    pick.append(m)
                    n_ok += 1
                    score += cands[k][m][2]
                else:
                    pick.append(None)
            if (n_ok, score) > best[:2]:
                best = (n_ok, score, pick)
    n_ok, _, pick = best
    if n_ok < 3:
        seen = sum(bool(c) for c in cands)
        raise InputError(
            f"found {n_ok} consistent fiducial marks of {len(names)} (a peak near {seen} of "
            f"them): check scan_pixel_mm ({film.scan_pixel_mm} mm), fiducial_mark (a "
            f"{film.mark.polarity} {film.mark.shape} of {film.mark.size_mm} mm) and that the "
            f"scan is in the camera report's orientation; marks are sought within "
            f"search_mm = {film.search_mm} mm of where the report puts them"
        )
    found = {
        n: cands[k][m][:2]
        for k, (n, m) in enumerate(zip(names, pick, strict=True))
        if m is not None
    }
    return found, [n for n, m in zip(names, pick, strict=True) if m is None]


def fit_interior_orientation(
    found: dict[str, tuple[float, float]], film: FilmCamera, missing: list[str] | None = None
) -> InteriorOrientation:
    """Least-squares affine from scan pixels to the calibrated fiducial coordinates.

    Parameters
    ----------
    found : dict of str to (float, float)
        Scan pixel (col, row) of each mark (at least three).
    film : FilmCamera
    missing : list of str, optional
        Marks not found, recorded in the result.
    """
    names = [n for n in film.fiducials_mm if n in found]
    if len(names) < 3:
        raise InputError(f"the interior orientation needs 3 fiducials, got {len(names)}")
    px = np.array([found[n] for n in names], float)
    mm = np.array([film.fiducials_mm[n] for n in names], float)
    # Centred for conditioning: scan coordinates run to tens of thousands.
    pc = px.mean(axis=0)
    design = np.column_stack([px - pc, np.ones(len(names))])
    coef, *_ = np.linalg.lstsq(design, mm, rcond=None)
    a = coef[:2].T
    t = coef[2] - a @ pc
    affine = np.column_stack([a, t])
    res = mm - (px @ a.T + t)
    return InteriorOrientation(affine, names, px, 1000.0 * res, list(missing or []))


def _resample(
    scan: NDArray[Any],
    io: InteriorOrientation,
    origin: tuple[float, float],
    p: float,
    size: tuple[int, int],
) -> NDArray[Any]:
    """The frame image: each pixel's film point mapped into the scan, bilinear, in row bands.

    A frame pixel k >= 2 times the scan's first averages the scan over k x k blocks, so that
    bilinear sampling does not alias."""
    w, h = size
    src = np.asarray(scan)
    k = max(1, int(p / (min(io.pixel_um) / 1000.0) + 1e-6))
    if k >= 2:
        hh, ww = (src.shape[0] // k) * k, (src.shape[1] // k) * k
        src = cv2.resize(src[:hh, :ww], (ww // k, hh // k), interpolation=cv2.INTER_AREA)
    inv = np.linalg.inv(io.affine[:, :2])
    out = np.zeros((h, w), dtype=scan.dtype)
    cols = origin[0] + p * np.arange(w)
    for r0 in range(0, h, RESAMPLE_ROWS):
        rows = origin[1] - p * np.arange(r0, min(r0 + RESAMPLE_ROWS, h))
        x, y = np.meshgrid(cols, rows)
        dx, dy = x - io.affine[0, 2], y - io.affine[1, 2]
        # Scan pixel -> block of the reduced scan: block j holds pixels jk .. jk + k - 1.
        mc = ((inv[0, 0] * dx + inv[0, 1] * dy - (k - 1) / 2) / k).astype(np.float32)
        mr = ((inv[1, 0] * dx + inv[1, 1] * dy - (k - 1) / 2) / k).astype(np.float32)
        out[r0 : r0 + len(rows)] = cv2.remap(
            src, mc, mr, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
    return out


def rectify_scan(scan: NDArray[Any], film: FilmCamera) -> RectifiedScan:
    """Measure the interior orientation of ``scan`` and resample it into its frame image.

    Parameters
    ----------
    scan : (h, w) array
        The grey scan (any dtype OpenCV remaps: uint8, uint16, float32).
    film : FilmCamera

    Returns
    -------
    RectifiedScan
        The frame image, its pinhole :class:`~georeg.camera.Camera` (focal length and
        principal point from the report), and the interior orientation with its residuals.
    """
    if not isinstance(scan, np.ndarray):  # a path: "'str' object has no attribute 'ndim'"
        raise InputError(
            f"rectify_scan: scan must be a grey image array, got a {type(scan).__name__} (read "
            "a scan file first, e.g. georeg.photo.read_photo(path))"
        )
    if not isinstance(film, FilmCamera):
        raise InputError(
            f"rectify_scan: film must be a georeg.FilmCamera, got a {type(film).__name__} "
            "(read a film camera file with georeg.read_film_camera(path))"
        )
    if scan.ndim != 2:
        raise InputError(f"the scan must be a grey image, got shape {scan.shape}")
    found, missing = detect_fiducials(scan, film)
    io = fit_interior_orientation(found, film, missing)
    camera = film.frame_camera()
    p = film.frame_pixel_mm or film.scan_pixel_mm
    x0, _, _, y1 = film.frame_bounds_mm
    assert camera.size is not None
    img = _resample(scan, io, (x0, y1), p, camera.size)
    return RectifiedScan(img, camera, io, p, (x0, y1))
