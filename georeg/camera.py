"""Camera intrinsics and exterior orientation.

Conventions (see ``docs/conventions.md``): pixel (0, 0) is the *centre* of the top-left pixel,
u grows to the right and v downward; the camera frame has x right, y down and z along the
optical axis; a :class:`Pose` maps map coordinates to camera coordinates with
``x_cam = R @ (X - center)``. Lens distortion follows Brown-Conrady in OpenCV's form on
normalized coordinates (k1, k2, k3 radial; p1, p2 tangential).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .rotation import (
    hpr_from_rotation,
    opk_from_rotation,
    rotation_from_hpr,
    rotation_from_opk,
)

__all__ = [
    "Camera",
    "Distortion",
    "Pose",
    "require_camera",
    "require_pose",
    "FieldOfViewWarning",
    "FOV_WARN_DEG",
    "FOV_ERROR_DEG",
    "PrincipalPointWarning",
    "PP_OFFSET_WARN_FRACTION",
    "DistortionWarning",
    "RADIAL_WARN_FRACTION",
    "RADIAL_ERROR_FRACTION",
    "TANGENTIAL_WARN_FRACTION",
    "TANGENTIAL_ERROR_FRACTION",
    "POINTS_EXTENT_QUANTILE",
]

_DIST_KEYS = ("k1", "k2", "k3", "p1", "p2")

# Plausibility of the focal length (see Camera.field_of_view_deg), diagonal angles in degrees.
# Rectilinear lenses stop at about 120-135 deg diagonal (e.g. 12 mm on a full-frame sensor is
# 122 deg) and even fisheyes fitted with Brown-Conrady stay under about 130 deg on the ideal
# pinhole, so beyond FOV_ERROR_DEG the focal length is almost surely not in pixels (a focal
# length in mm typed as focal_px: 120 "px" on a 640 x 1152 image is 159 deg).
FOV_WARN_DEG = 120.0
FOV_ERROR_DEG = 150.0
#: Field of view (image diagonal, degrees) below which a focal length is refused: the
#: longest zoom payloads of aerial platforms see about half a degree; a thousand times too
#: long a focal length (a pixel pitch in metres, a focal length in micrometres) sees 0.05.
FOV_NARROW_ERROR_DEG = 0.2


class FieldOfViewWarning(UserWarning):
    """A camera's field of view is very wide for a frame camera (``focal_px`` may be wrong)."""


# Plausibility of the principal point: inside the image always (else an error); beyond this
# fraction of the image width (height) from the centre it is unusual (a warning): frame
# cameras have it within a few percent of the centre, a shifted-lens (tilt-shift, oblique
# rig) camera within about 20 %. Far off, the value is often in another convention (offset
# from the centre, millimetres, normalised) or another camera's.
PP_OFFSET_WARN_FRACTION = 0.25
# fx / fy (the pixel's aspect ratio) beyond which the two focal lengths are a mistake, most
# often a sensor size or pixel pitch given as [height, width]: frame cameras have square
# pixels, digitised video 0.9-1.1; 1.25 leaves room for any of them.
FOCAL_ASPECT_ERROR = 1.25
# A principal point this close (fraction of the width and of the height) to the top-left
# corner is an offset from the centre (Agisoft's cx, cy in pixels; mm; a normalised one)
# given as georeg's: no camera's axis meets its image in the corner pixel, and the solve
# would fail on the approximate pose instead.
PP_CORNER_FRACTION = 0.01

# Plausibility of the Brown-Conrady distortion over the image (Camera._check_distortion): the
# radial displacement of the image corner as a fraction of its ideal radius (rectilinear
# lenses stay within about 10 %, the widest drone lenses fitted with Brown-Conrady about
# 25-30 %: the real ODM camera of ../shared/data is -25 %), and the tangential displacement
# there as a fraction of the corner radius (decentring of real lenses is well under 1 %).
RADIAL_WARN_FRACTION = 0.3
RADIAL_ERROR_FRACTION = 0.5
TANGENTIAL_WARN_FRACTION = 0.05
TANGENTIAL_ERROR_FRACTION = 0.2

# A camera without a size is checked over the image its observed points imply
# (Camera.check_over_points): the box holding this quantile of them per axis (the rest may be
# gross errors placed anywhere).
POINTS_EXTENT_QUANTILE = 0.98


class PrincipalPointWarning(UserWarning):
    """A camera's principal point is far from the image centre (it may be in another
    convention, or another camera's)."""


class DistortionWarning(UserWarning):
    """A camera's lens distortion is unusually strong over its image (the coefficients may
    be in other units, or another camera's)."""


@dataclass(frozen=True)
class Distortion:
    """Brown-Conrady distortion coefficients (dimensionless, on normalized coordinates)."""

    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    @property
    def is_zero(self) -> bool:
        return not any((self.k1, self.k2, self.k3, self.p1, self.p2))

    def apply(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Distort ideal normalized coordinates (n, 2) -> distorted normalized (n, 2)."""
        xy = np.asarray(xy, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def _jacobian(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)  # d radial / d r2
        dxx = radial + x * dradial * 2 * x + 2 * self.p1 * y + self.p2 * 6 * x
        dxy = x * dradial * 2 * y + 2 * self.p1 * x + self.p2 * 2 * y
        dyx = y * dradial * 2 * x + self.p1 * 2 * x + 2 * self.p2 * y
        dyy = radial + y * dradial * 2 * y + self.p1 * 6 * y + 2 * self.p2 * x
        return np.stack([np.stack([dxx, dxy], -1), np.stack([dyx, dyy], -1)], -2)

    def remove(self, xy_d: ArrayLike, iterations: int = 20) -> NDArray[np.float64]:
        """Undistort normalized coordinates (n, 2) by Newton's method on :meth:`apply`.

        Each point iterates until its step is below 1e-14 (normalised units: 1e-11 px at a
        1000 px focal length) or ``iterations`` steps; only the points still moving are
        computed, and the 2 x 2 Jacobian and its solve are written out (a stacked Jacobian
        and a batched LAPACK call per iteration cost far more)."""
        xy_d = np.asarray(xy_d, dtype=float)
        if self.is_zero:
            return xy_d.copy()
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        xd = np.ascontiguousarray(xy_d[..., 0]).reshape(-1)
        yd = np.ascontiguousarray(xy_d[..., 1]).reshape(-1)
        x, y = xd.copy(), yd.copy()
        idx = np.arange(x.size)
        for _ in range(iterations):
            xa, ya = x[idx], y[idx]
            xx, yy, xy = xa * xa, ya * ya, xa * ya
            r2 = xx + yy
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            rx = xa * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx) - xd[idx]
            ry = ya * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy - yd[idx]
            a = radial + 2.0 * xx * dradial + 2.0 * p1 * ya + 6.0 * p2 * xa
            b = 2.0 * xy * dradial + 2.0 * p1 * xa + 2.0 * p2 * ya  # both off-diagonals
            d = radial + 2.0 * yy * dradial + 6.0 * p1 * ya + 2.0 * p2 * xa
            det = a * d - b * b
            sx = (d * rx - b * ry) / det
            sy = (a * ry - b * rx) / det
            x[idx] = xa - sx
            y[idx] = ya - sy
            # NaN steps (a NaN input, a singular Jacobian) stop too: the point stays NaN.
            moving = (np.abs(sx) > 1e-14) | (np.abs(sy) > 1e-14)
            idx = idx[moving]
            if idx.size == 0:
                break
        return np.stack([x, y], axis=-1).reshape(xy_d.shape)


def _shown(v: Any, limit: int = 80) -> str:
    """``repr(v)`` cut to ``limit`` characters, for error messages (any value)."""
    try:
        text = repr(v)
    except ValueError:  # an int beyond Python's digit limit for str()
        return f"<{type(v).__name__} too large to show>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _floats(v: Any, what: str, want: str) -> NDArray[np.float64]:
    """``v`` as a flat float array; anything that is not numbers (a string, a nested list, a
    number beyond float range) is an InputError naming ``what``."""
    try:
        with np.errstate(all="ignore"):
            a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{what} must be {want}, got {_shown(v)}") from None
    return a


def _metric_numbers(v: Any, what: str, want: str) -> NDArray[np.float64]:
    """``v`` (a number or a sequence of them) as a flat float array; a string, a bool or
    anything else that is not a number is an InputError naming ``what`` (as the camera JSON
    refuses ``"100.5"``)."""
    items = np.atleast_1d(np.asarray(v, dtype=object)).ravel()
    if not items.size or not all(_is_number(x) or isinstance(x, np.number) for x in items):
        raise InputError(f"{what} must be {want}, got {_shown(v)}")
    return _floats(items.tolist(), what, want)


def _angles(v: tuple[Any, Any, Any], what: str) -> tuple[float, float, float]:
    """Three finite angles (degrees) as floats; anything else is an InputError naming them."""
    a = _floats(list(v), what, "three numbers (degrees)")
    if a.size != 3 or not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be three finite numbers (degrees), got {_shown(v)}")
    return float(a[0]), float(a[1]), float(a[2])


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


# JSON field -> allowed lengths of a list of numbers (0: a single number is allowed too).
_NUMBER_FIELDS: dict[str, tuple[int, ...]] = {
    "focal_px": (0, 2),
    "focal_mm": (0,),
    "pixel_mm": (0, 2),
    "principal_point": (2,),
    "size": (2,),
}


def _check_json_types(d: Mapping[str, Any], source: str) -> None:
    """Numbers must be JSON numbers: a string "1000" or ``true`` is a mistake in the file
    (Python would quietly read them as 1000.0 and 1.0)."""
    for key, lengths in _NUMBER_FIELDS.items():
        v = d.get(key)
        if v is None:
            continue
        if _is_number(v) and 0 in lengths:
            continue
        if isinstance(v, list | tuple) and len(v) in lengths and all(_is_number(x) for x in v):
            continue
        want = " or ".join("a number" if n == 0 else f"a list of {n} numbers" for n in lengths)
        raise InputError(f"{source}: field '{key}' must be {want}, got {v!r}")
    dist = d.get("distortion")
    if dist is None:
        return
    if isinstance(dist, Mapping):
        for k, v in dist.items():
            if not _is_number(v):
                raise InputError(f"{source}: field 'distortion.{k}' must be a number, got {v!r}")
    elif not (isinstance(dist, list | tuple) and all(_is_number(x) for x in dist)):
        raise InputError(
            f"{source}: field 'distortion' must be an object {{k1, k2, k3, p1, p2}}, got {dist!r}"
        )


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with optional Brown-Conrady distortion.

    Parameters
    ----------
    focal_px : float or (float, float)
        Focal length in pixels, one value or (fx, fy).
    principal_point : (float, float), optional
        (cx, cy) in pixels, pixel-centre convention. Defaults to the image centre
        ((w - 1) / 2, (h - 1) / 2) when ``size`` is given.
    size : (int, int), optional
        Image (width, height) in pixels.
    distortion : Distortion or mapping or sequence (k1, k2, k3, p1, p2), optional
        A sequence is in this order, not OpenCV's ``distCoeffs`` order (k1, k2, p1, p2, k3):
        give OpenCV's coefficients by name (a mapping or :class:`Distortion`); an OpenCV
        (1, n) or (n, 1) array is refused.
    """

    focal_px: float | tuple[float, float]
    principal_point: tuple[float, float] | None = None
    size: tuple[int, int] | None = None
    distortion: Distortion | Mapping[str, float] | Sequence[float] | None = field(default=None)

    def __post_init__(self) -> None:
        f = _floats(self.focal_px, "focal_px", "one or two positive numbers")
        if f.size == 1:
            f = np.repeat(f, 2)
        if f.size != 2 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise InputError(
                f"focal_px must be one or two positive numbers, got {_shown(self.focal_px)}"
            )
        object.__setattr__(self, "focal_px", (float(f[0]), float(f[1])))
        aspect = max(f) / min(f)
        if aspect > FOCAL_ASPECT_ERROR:
            form = "taller than wide" if f[0] > f[1] else "wider than tall"
            raise InputError(
                f"focal_px ({f[0]:g}, {f[1]:g}) makes the pixels {aspect:.3g} times {form}, "
                "which no frame camera's are: is a [width, height] pair (sensor_size_mm, "
                "pixel_size_mm, focal_px) given as [height, width]?"
            )
        if self.size is not None:
            sf = _floats(self.size, "size", "(width, height) in pixels").tolist()
            # int() would quietly truncate 1500.7: only whole pixel counts.
            if len(sf) != 2 or not all(math.isfinite(v) and v > 0 and v == int(v) for v in sf):
                raise InputError(
                    f"size must be two whole numbers (width, height) > 0, got {_shown(self.size)}"
                )
            object.__setattr__(self, "size", (int(sf[0]), int(sf[1])))
        pp = self.principal_point
        if pp is None:
            if self.size is None:
                raise InputError(
                    "the camera gives neither size nor principal_point: give 'size' [width, "
                    "height] in pixels (the principal point is then the image centre) or "
                    "'principal_point' [cx, cy]"
                )
            pp = ((self.size[0] - 1) / 2.0, (self.size[1] - 1) / 2.0)
        ppa = _floats(pp, "principal_point", "(cx, cy)")
        if ppa.size != 2 or not np.all(np.isfinite(ppa)):
            raise InputError(f"principal_point must be (cx, cy), got {_shown(pp)}")
        object.__setattr__(self, "principal_point", (float(ppa[0]), float(ppa[1])))
        d = self.distortion
        if d is None:
            d = Distortion()
        elif isinstance(d, Mapping):
            unknown = set(d) - set(_DIST_KEYS)
            if unknown:
                raise InputError(f"unknown distortion coefficient(s) {sorted(map(str, unknown))}")
            coefs: dict[str, float] = {}
            for k, v in d.items():
                a = _floats(v, f"distortion.{k}", "a number")
                if a.size != 1:
                    raise InputError(f"distortion.{k} must be a number, got {_shown(v)}")
                coefs[str(k)] = float(a[0])
            d = Distortion(**coefs)
        elif not isinstance(d, Distortion):
            if isinstance(d, str | bytes):
                raise InputError(f"distortion must be (k1, k2, k3, p1, p2), got {_shown(d)}")
            opencv = (
                "; OpenCV's distCoeffs are in another order, (k1, k2, p1, p2[, k3[, k4, k5, "
                "k6]]): give them by name, Distortion(k1=..., k2=..., p1=..., p2=..., k3=...) "
                "or a mapping"
            )
            shape = np.shape(d)
            if len(shape) == 2 and 1 in shape:  # OpenCV's (1, n) or (n, 1) array
                raise InputError(
                    f"distortion of shape {shape} looks like OpenCV's distCoeffs; a sequence "
                    f"is georeg's (k1, k2, k3, p1, p2){opencv}"
                )
            vals = _floats(d, "distortion", "(k1, k2, k3, p1, p2)")
            if vals.shape != (5,):
                raise InputError(
                    f"distortion must be (k1, k2, k3, p1, p2), got {_shown(d)}"
                    f"{opencv if vals.ndim == 1 and vals.size in (4, 8, 12, 14) else ''}"
                )
            d = Distortion(*vals.tolist())
        coef = [getattr(d, k) for k in _DIST_KEYS]
        if not all(math.isfinite(c) for c in coef):
            bad = {k: c for k, c in zip(_DIST_KEYS, coef, strict=True) if not math.isfinite(c)}
            raise InputError(f"distortion coefficients must be finite, got {bad}")
        object.__setattr__(self, "distortion", d)
        self._check_principal_point()
        self._check_field_of_view()
        self._check_distortion()

    def _check_principal_point(self) -> None:
        """Refuse a principal point outside the image (u in [-0.5, w - 0.5], v in
        [-0.5, h - 0.5]) or in its top-left corner (:data:`PP_CORNER_FRACTION`); warn
        (:class:`PrincipalPointWarning`) when it is more than :data:`PP_OFFSET_WARN_FRACTION`
        of the width (height) from the centre. No check without ``size``."""
        if self.size is None:
            return
        w, h = self.size
        cx, cy = self.pp
        inside = -0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5
        corner = cx + 0.5 <= PP_CORNER_FRACTION * w and cy + 0.5 <= PP_CORNER_FRACTION * h
        if not inside or corner:
            where = "outside" if not inside else "in the top-left corner of"
            raise InputError(
                f"principal_point ({cx:g}, {cy:g}) is {where} the {w} x {h} image: it is in "
                "pixels from the centre of the top-left pixel (the image centre is "
                f"({(w - 1) / 2:g}, {(h - 1) / 2:g})); is it an offset from the centre, in mm, "
                "or another camera's?"
            )
        dx, dy = abs(cx - (w - 1) / 2) / w, abs(cy - (h - 1) / 2) / h
        if max(dx, dy) > PP_OFFSET_WARN_FRACTION:
            warnings.warn(
                f"principal_point ({cx:g}, {cy:g}) is {100 * dx:.0f} % of the width and "
                f"{100 * dy:.0f} % of the height from the centre of the {w} x {h} image: "
                "unusual for a frame camera; check its convention (pixels from the centre of "
                "the top-left pixel)",
                PrincipalPointWarning,
                stacklevel=4,
            )

    def _check_distortion(self) -> None:
        """Refuse a Brown-Conrady distortion that folds inside the image or displaces its
        corner implausibly far, warn (:class:`DistortionWarning`) when it is unusually strong.

        With ``r`` the ideal (undistorted) normalised radius, the radial model maps it to
        ``rho(r) = r (1 + k1 r^2 + k2 r^4 + k3 r^6)``. The image corner farthest from the
        principal point is at distorted radius ``r_c``; the ray that lands there has ideal
        radius ``R``, the smallest with ``rho(R) = r_c``. The model must be one-to-one over
        the image: ``rho'(r) = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6 > 0`` on ``[0, R]`` and the
        Jacobian of the full model (radial and tangential) positive on the disc of radius
        ``R``; otherwise rays outside the image would land inside it and the image could not
        be undistorted (an error). Beyond that, ``|r_c / R - 1|`` (the radial displacement of
        the corner) above :data:`RADIAL_ERROR_FRACTION` is an error and above
        :data:`RADIAL_WARN_FRACTION` a warning; the tangential displacement at the corner,
        ``3 sqrt(p1^2 + p2^2) R^2``, as a fraction of ``R``, likewise with
        :data:`TANGENTIAL_ERROR_FRACTION` and :data:`TANGENTIAL_WARN_FRACTION`. No check
        without ``size``.
        """
        d = self.dist
        if self.size is None or d.is_zero:
            return
        w, h = self.size
        cx, cy = self.pp
        xs = ((-0.5 - cx) / self.fx, (w - 0.5 - cx) / self.fx)
        ys = ((-0.5 - cy) / self.fy, (h - 0.5 - cy) / self.fy)
        r_c = max(math.hypot(x, y) for x in xs for y in ys)
        coef = f"k1={d.k1:g}, k2={d.k2:g}, k3={d.k3:g}"
        cause = (
            "the coefficients are dimensionless, on normalised coordinates (x / z), in "
            "OpenCV's order; are they in other units, or another camera's?"
        )
        # rho on a fine grid far enough out for any plausible lens (a corner ray beyond
        # 4 r_c is a radial displacement of -75 %, an error anyway).
        r = np.linspace(0.0, max(4.0 * r_c, 2.0), 4097)
        r2 = r * r
        rho = r * (1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3)))
        drho = 1.0 + r2 * (3.0 * d.k1 + r2 * (5.0 * d.k2 + r2 * 7.0 * d.k3))
        bad = np.flatnonzero((drho <= 0.0) | (np.r_[1.0, np.diff(rho)] <= 0.0))
        reach = np.flatnonzero(rho >= r_c)
        end = int(reach[0]) if reach.size else r.size
        if bad.size and bad[0] < end:
            r_f = float(r[bad[0]])
            raise InputError(
                f"distortion {coef} folds back at normalised radius {r_f:.3g} (distorted "
                f"radius at most {float(rho[: bad[0] + 1].max()):.3g}), inside the {w} x {h} "
                f"image whose corner is at {r_c:.3g}: rays outside the image would land in it; "
                + cause
            )
        if not reach.size:
            raise InputError(
                f"distortion {coef} maps no ray within normalised radius {float(r[-1]):.3g} to "
                f"the corner of the {w} x {h} image (at {r_c:.3g}): far more barrel distortion "
                "than any frame lens; " + cause
            )
        big_r = float(r[end])
        radial = r_c / big_r - 1.0 if big_r > 0 else 0.0
        tangential = 3.0 * math.hypot(d.p1, d.p2) * big_r
        # The full model (with the tangential terms) must stay one-to-one over the disc.
        rr, th = np.meshgrid(np.linspace(0.0, big_r, 33), np.linspace(0.0, 2 * math.pi, 37))
        pts = np.stack([rr * np.cos(th), rr * np.sin(th)], axis=-1).reshape(-1, 2)
        jac = d._jacobian(pts)
        det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        if not np.all(det > 0.0):
            raise InputError(
                f"distortion {coef}, p1={d.p1:g}, p2={d.p2:g} folds inside the {w} x {h} image "
                "(its Jacobian changes sign within the corner radius): " + cause
            )
        corner = f"the corner of the {w} x {h} image"
        if abs(radial) > RADIAL_ERROR_FRACTION:
            raise InputError(
                f"distortion {coef} moves {corner} by {100 * radial:+.0f} % of its radius, "
                f"more than any frame lens (at most \N{PLUS-MINUS SIGN}"
                f"{100 * RADIAL_ERROR_FRACTION:.0f} %); " + cause
            )
        if tangential > TANGENTIAL_ERROR_FRACTION:
            raise InputError(
                f"tangential distortion p1={d.p1:g}, p2={d.p2:g} moves {corner} by "
                f"{100 * tangential:.0f} % of its radius (real lenses: well under 1 %); " + cause
            )
        if abs(radial) > RADIAL_WARN_FRACTION or tangential > TANGENTIAL_WARN_FRACTION:
            warnings.warn(
                f"distortion {coef}, p1={d.p1:g}, p2={d.p2:g} moves {corner} by "
                f"{100 * radial:+.0f} % (radial) and {100 * tangential:.0f} % (tangential) of "
                "its radius: unusually strong for a frame lens; check the coefficients",
                DistortionWarning,
                stacklevel=4,
            )

    def _check_field_of_view(self) -> None:
        """Refuse a focal length that gives a field of view no frame camera has (above
        :data:`FOV_ERROR_DEG`), warn above :data:`FOV_WARN_DEG` (a :class:`FieldOfViewWarning`):
        the usual cause is a focal length in mm given as ``focal_px``."""
        fov = self.field_of_view_deg
        if fov is None or FOV_NARROW_ERROR_DEG <= fov <= FOV_WARN_DEG:
            return
        w, h = self.size if self.size is not None else (0, 0)
        f = f"{self.fx:g}" if self.fx == self.fy else f"[{self.fx:g}, {self.fy:g}]"
        deg = f"{fov:.0f}" if fov >= 1.0 else f"{fov:.2g}"
        what = f"focal_px {f} gives a {deg}\N{DEGREE SIGN} field of view ({w} x {h} image diagonal)"
        if fov < FOV_NARROW_ERROR_DEG:
            raise InputError(
                f"{what}, narrower than any aerial camera: is it a thousand times too long "
                "(focal_px from a focal length in micrometres, or a pixel pitch in metres)?"
            )
        if fov > FOV_ERROR_DEG:
            raise InputError(
                f"{what}, more than any frame camera: is it in mm? "
                "give focal_mm and pixel_size_mm (focal_px = focal_mm / pixel_size_mm)"
            )
        warnings.warn(
            f"{what}, very wide for a frame camera: check that focal_px is in pixels "
            "(focal_px = focal_mm / pixel_size_mm)",
            FieldOfViewWarning,
            stacklevel=4,
        )

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_metric(
        cls,
        focal_mm: float,
        pixel_mm: float | tuple[float, float],
        size: tuple[int, int],
        principal_point: tuple[float, float] | None = None,
        distortion: Distortion | Mapping[str, float] | Sequence[float] | None = None,
    ) -> Camera:
        """Camera from a metric focal length (mm), pixel pitch (mm, one or (x, y)) and size.

        The numbers must be numbers, as in the camera JSON (:func:`georeg.read_camera`): a
        string such as ``"100.5"`` is refused with an InputError naming the field.
        """
        p = _metric_numbers(pixel_mm, "pixel_mm", "a positive number or (px, py), mm")
        if p.size == 1:
            p = np.repeat(p, 2)
        if p.size != 2 or np.any(p <= 0) or not np.all(np.isfinite(p)):
            raise InputError(f"pixel_mm must be positive, got {_shown(pixel_mm)}")
        f = _metric_numbers(focal_mm, "focal_mm", "a positive number, mm")
        if f.size != 1 or not (math.isfinite(f[0]) and f[0] > 0):
            raise InputError(f"focal_mm must be positive, got {_shown(focal_mm)}")
        focal_mm = float(f[0])
        return cls(
            (focal_mm / p[0], focal_mm / p[1]),
            principal_point=principal_point,
            size=size,
            distortion=distortion,
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "camera") -> Camera:
        """Camera from georeg's camera JSON schema (``docs/formats.md``, "georeg camera
        JSON"): ``focal_px``, or ``focal_mm`` with ``pixel_size_mm`` (alias ``pixel_mm``) or
        ``sensor_size_mm``; ``principal_point``, ``size``, ``distortion``.

        The same implementation as :func:`georeg.read_camera`'s for such a file
        (:func:`georeg.camera_formats.camera_from_dict`), so the two accept and refuse the
        same objects; ``source`` names the object in the errors.

        Raises
        ------
        InputError
            A missing, invalid or inconsistent field (fields stating the same quantity twice
            must agree to 0.5 %).
        """
        from .camera_formats import camera_from_dict

        return camera_from_dict(d, source)

    @classmethod
    def from_json(cls, path: str | Path) -> Camera:
        """Read a camera file: georeg's camera JSON or any other format
        :func:`georeg.read_camera` accepts, detected by content (see ``docs/formats.md``)."""
        from .camera_formats import read_camera

        return read_camera(path)

    def to_dict(self) -> dict[str, Any]:
        fx, fy = self.fx, self.fy
        out: dict[str, Any] = {
            "focal_px": fx if fx == fy else [fx, fy],
            "principal_point": list(self.pp),
        }
        if self.size is not None:
            out["size"] = list(self.size)
        if not self.dist.is_zero:
            out["distortion"] = {k: getattr(self.dist, k) for k in _DIST_KEYS}
        return out

    # -- accessors ------------------------------------------------------------------------
    @property
    def fx(self) -> float:
        return self.focal_px[0]  # type: ignore[index]

    @property
    def fy(self) -> float:
        return self.focal_px[1]  # type: ignore[index]

    @property
    def f(self) -> float:
        """Geometric-mean focal length in pixels (converts pixel errors to angles)."""
        return math.sqrt(self.fx * self.fy)

    @property
    def pp(self) -> tuple[float, float]:
        return self.principal_point  # type: ignore[return-value]

    @property
    def dist(self) -> Distortion:
        return self.distortion  # type: ignore[return-value]

    @property
    def field_of_view_deg(self) -> float | None:
        """Diagonal field of view in degrees, ``None`` when ``size`` is unknown.

        The angle between the rays through opposite corners of the image (u in
        [-0.5, w - 0.5], v in [-0.5, h - 0.5]), the larger of the two diagonals, for the ideal
        pinhole (distortion ignored).
        """
        if self.size is None:
            return None
        w, h = self.size
        cx, cy = self.pp
        x0, x1 = (-0.5 - cx) / self.fx, (w - 0.5 - cx) / self.fx
        y0, y1 = (-0.5 - cy) / self.fy, (h - 0.5 - cy) / self.fy

        def angle(a: tuple[float, float], b: tuple[float, float]) -> float:
            va, vb = np.array([a[0], a[1], 1.0]), np.array([b[0], b[1], 1.0])
            return math.degrees(math.atan2(float(np.linalg.norm(np.cross(va, vb))), va @ vb))

        return max(angle((x0, y0), (x1, y1)), angle((x1, y0), (x0, y1)))

    @property
    def K(self) -> NDArray[np.float64]:
        """Calibration matrix (3, 3)."""
        cx, cy = self.pp
        return np.array([[self.fx, 0.0, cx], [0.0, self.fy, cy], [0.0, 0.0, 1.0]])

    # -- pixel <-> ray --------------------------------------------------------------------
    def normalized(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Pixels (n, 2) -> ideal (undistorted) normalized coordinates x/z, y/z (n, 2)."""
        uv = np.asarray(uv, dtype=float)
        cx, cy = self.pp
        xy_d = np.stack([(uv[..., 0] - cx) / self.fx, (uv[..., 1] - cy) / self.fy], axis=-1)
        return self.dist.remove(xy_d)

    def pixels(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Ideal normalized coordinates (n, 2) -> pixels (n, 2), applying distortion."""
        xy = np.asarray(xy, dtype=float)
        xy_d = xy if self.dist.is_zero else self.dist.apply(xy)
        cx, cy = self.pp
        return np.stack([xy_d[..., 0] * self.fx + cx, xy_d[..., 1] * self.fy + cy], axis=-1)

    def bearings(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Pixels (n, 2) -> unit ray directions in the camera frame (n, 3)."""
        xy = self.normalized(uv)
        b = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        return b / np.linalg.norm(b, axis=-1, keepdims=True)

    def undistort_points(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Pixels (n, 2) -> pixels of the same camera without distortion (n, 2)."""
        xy = self.normalized(uv)
        cx, cy = self.pp
        return np.stack([xy[..., 0] * self.fx + cx, xy[..., 1] * self.fy + cy], axis=-1)

    def without_distortion(self) -> Camera:
        return Camera(self.focal_px, self.principal_point, self.size)

    def at_level(self, level: int) -> Camera:
        """The camera of pyramid level ``level`` of its photo (decimated by ``s = 2**level``,
        :func:`georeg.photo.decimate`): focal length / s, principal point
        ``(c + 0.5) / s - 0.5`` (pixel centres), size ``w // s`` by ``h // s``; the same
        distortion (it acts on normalised coordinates). Level 0 is the camera itself."""
        if level == 0:
            return self
        s = float(1 << int(level))
        cx, cy = self.pp
        size = None if self.size is None else (self.size[0] // int(s), self.size[1] // int(s))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the full-resolution camera already warned
            return Camera(
                (self.fx / s, self.fy / s),
                ((cx + 0.5) / s - 0.5, (cy + 0.5) / s - 0.5),
                size,
                self.distortion,
            )

    def contains(self, uv: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """True for pixels (n, 2) inside the image (needs ``size``), pixel-centre convention."""
        if self.size is None:
            raise InputError("camera size is unknown")
        uv = np.asarray(uv, dtype=float)
        w, h = self.size
        return (
            (uv[..., 0] >= -0.5 + margin)
            & (uv[..., 0] <= w - 0.5 - margin)
            & (uv[..., 1] >= -0.5 + margin)
            & (uv[..., 1] <= h - 0.5 - margin)
        )

    def check_over_points(self, uv: ArrayLike) -> None:
        """Check a camera without ``size`` for plausibility over the image its observed points
        imply (a camera with ``size`` was checked when it was made).

        The principal point must not be left of or above the image (u or v < -0.5: outside
        any image). Every image that holds the principal point and the points holds the box
        from (-0.5, -0.5) to the principal point and the :data:`POINTS_EXTENT_QUANTILE`
        quantile of the points (one of the points, not interpolated: those beyond it may be
        gross errors anywhere), so the field of view and the distortion are checked as for a
        camera of that box's size: a model that folds, or moves that box's corner
        implausibly far, does so in the real image too. Warnings are not given (the box is
        not the image). A principal point beyond the right or bottom edge cannot be told.

        Parameters
        ----------
        uv : (n, 2) array_like
            Observed image points (pixels); non-finite rows are ignored.

        Raises
        ------
        InputError
            Naming the principal point or the distortion, and the box it was checked over.
        """
        if self.size is not None:
            return
        cx, cy = self.pp
        if cx < -0.5 or cy < -0.5:
            raise InputError(
                f"principal_point ({cx:g}, {cy:g}) is outside any image: pixel (0, 0) is the "
                "centre of the top-left pixel, so the image starts at -0.5; is it an offset "
                "from the centre, in mm, or another camera's?"
            )
        pts = np.asarray(uv, dtype=float).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.size == 0:
            return
        qu, qv = np.quantile(pts, POINTS_EXTENT_QUANTILE, axis=0, method="lower")
        w = max(1, math.ceil(max(float(qu), cx) + 0.5))
        h = max(1, math.ceil(max(float(qv), cy) + 0.5))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                Camera(self.focal_px, self.principal_point, (w, h), self.distortion)
        except InputError as e:
            raise InputError(
                f"{e} (the camera gives no size: checked over the {w} x {h} pixels that hold "
                f"its principal point and {100 * POINTS_EXTENT_QUANTILE:g} % of the image "
                "points)"
            ) from None


@dataclass(frozen=True)
class Pose:
    """Exterior orientation: ``x_cam = R @ (X - center)``.

    Parameters
    ----------
    R : (3, 3) array
        Rotation from the map frame to the camera frame (proper, orthonormal).
    center : (3,) array
        Centre of perspective in map coordinates (metres).
    """

    R: NDArray[np.float64]
    center: NDArray[np.float64]

    def __post_init__(self) -> None:
        try:
            R = np.array(self.R, dtype=float)
            C = np.array(self.center, dtype=float).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            raise InputError(
                f"Pose needs R (3, 3) and center (3,) of numbers, got R={_shown(self.R)}, "
                f"center={_shown(self.center)}"
            ) from None
        if R.shape != (3, 3) or C.shape != (3,):
            raise InputError(f"Pose needs R (3, 3) and center (3,), got {R.shape}, {C.shape}")
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(C))):
            raise InputError("Pose has non-finite values")
        with np.errstate(all="ignore"):
            proper = np.abs(R @ R.T - np.eye(3)).max() <= 1e-6 and np.linalg.det(R) >= 0
        if not proper:
            raise InputError("Pose.R is not a proper rotation matrix")
        R.setflags(write=False)
        C.setflags(write=False)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "center", C)

    def __repr__(self) -> str:
        # numpy's repr put the centre in e-notation to 7 digits (3.315000e+05: metres lost)
        # and R over three lines; the angles say more than R to a reader.
        x, y, z = (f"{float(v):.3f}" for v in self.center)
        h, p, r = (f"{v:.5f}" for v in self.heading_pitch_roll())
        return f"Pose(center=({x}, {y}, {z}), heading={h}, pitch={p}, roll={r})"

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_heading_pitch_roll(
        cls, center: ArrayLike, heading: float, pitch: float, roll: float
    ) -> Pose:
        """Pose from a centre (3,) in metres and heading, pitch, roll in degrees."""
        h, p, r = _angles((heading, pitch, roll), "heading, pitch, roll")
        return cls(rotation_from_hpr(h, p, r), center)  # type: ignore[arg-type]

    @classmethod
    def from_omega_phi_kappa(
        cls, center: ArrayLike, omega: float, phi: float, kappa: float
    ) -> Pose:
        """Pose from a centre (3,) in metres and omega, phi, kappa in degrees."""
        o, p, k = _angles((omega, phi, kappa), "omega, phi, kappa")
        return cls(rotation_from_opk(o, p, k), center)  # type: ignore[arg-type]

    @classmethod
    def from_Rt(cls, R: ArrayLike, t: ArrayLike) -> Pose:
        """Pose from ``x_cam = R @ X + t``."""
        R = np.asarray(R, dtype=float)
        return cls(R, -R.T @ np.asarray(t, dtype=float).reshape(3))

    # -- accessors ------------------------------------------------------------------------
    @property
    def t(self) -> NDArray[np.float64]:
        """Translation (3,) of ``x_cam = R @ X + t``."""
        return -self.R @ self.center

    @property
    def optical_axis(self) -> NDArray[np.float64]:
        """Unit viewing direction (3,) in the map frame."""
        return self.R[2].copy()

    def heading_pitch_roll(self) -> tuple[float, float, float]:
        """(heading, pitch, roll) in degrees, see :mod:`georeg.rotation`."""
        return hpr_from_rotation(self.R)

    def omega_phi_kappa(self) -> tuple[float, float, float]:
        """(omega, phi, kappa) in degrees, see :mod:`georeg.rotation`."""
        return opk_from_rotation(self.R)

    def to_camera(self, X: ArrayLike) -> NDArray[np.float64]:
        """Map points (n, 3) -> camera-frame points (n, 3)."""
        X = np.asarray(X, dtype=float)
        return (X - self.center) @ self.R.T

    def project(self, X: ArrayLike, camera: Camera) -> NDArray[np.float64]:
        """Map points (n, 3) -> pixels (n, 2). Points behind the camera give NaN."""
        Xc = self.to_camera(X)
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = Xc[..., :2] / np.where(z > 0, z, np.nan)[..., None]
        return camera.pixels(xy)

    def shifted(self, offset: ArrayLike) -> Pose:
        """The same pose with the centre expressed in a frame whose origin is ``offset``."""
        return Pose(self.R, self.center - np.asarray(offset, dtype=float))


def require_camera(camera: Any, caller: str) -> Camera:
    """``camera``, refused unless it is a :class:`Camera`: a camera file's path or a JSON
    mapping given to the pose solvers was an AttributeError deep in them ("'str' object has
    no attribute 'normalized'"). The message names ``caller`` and how to make one."""
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, str | Path):
        how = f" (a camera file: read it with georeg.read_camera({str(camera)!r}))"
    elif isinstance(camera, Mapping):
        how = " (a camera JSON mapping: georeg.Camera.from_dict(d))"
    else:
        how = ""
    raise InputError(
        f"{caller}: camera must be a georeg.Camera, got a {type(camera).__name__}{how}"
    )


def require_pose(pose: Any, caller: str) -> Pose:
    """``pose``, refused unless it is a :class:`Pose` (a mapping or a result was an
    AttributeError: "'dict' object has no attribute 'R'")."""
    if isinstance(pose, Pose):
        return pose
    if hasattr(pose, "pose") and isinstance(pose.pose, Pose):
        how = " (a result's pose is result.pose)"
    else:
        how = " (georeg.Pose(R, center) or georeg.Pose.from_heading_pitch_roll(center, h, p, r))"
    raise InputError(f"{caller}: pose must be a georeg.Pose, got a {type(pose).__name__}{how}")
