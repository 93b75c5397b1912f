"""The paper's example models for the RANSAC engine: a line and a circle in the plane.

Both take data as an ``(m, 2)`` float array of points and implement the engine's
:class:`~georeg.robust.engine.RansacModel` protocol, batched over hypotheses.

- :class:`Line2D`: params ``(a, b, c)`` with ``a**2 + b**2 == 1`` for the line
  ``a x + b y + c = 0``; residual = perpendicular (orthogonal) distance; least squares = total
  least squares (minimises the sum of squared perpendicular distances).
- :class:`Circle2D`: params ``(cx, cy, r)``; residual = ``| |p - c| - r |`` (geometric distance
  to the circle); least squares = algebraic (Kasa) fit refined by Gauss-Newton on the geometric
  distances.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["Line2D", "Circle2D"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _points(data: ArrayLike) -> FloatArray:
    p = np.asarray(data, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"points must be an (m, 2) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError("points contain NaN or inf")
    return p


def _scale(p: FloatArray) -> float:
    """A length scale of a point set (for relative degeneracy tolerances)."""
    if p.shape[0] == 0:
        return 1.0
    s = float(np.max(np.abs(p - p.mean(axis=0))))
    return s if s > 0 else 1.0


class Line2D:
    """A straight line in the plane, fitted to ``(m, 2)`` points.

    Attributes
    ----------
    sample_size : int
        2 (two points define a line).
    """

    sample_size = 2

    def validate_data(self, data: ArrayLike) -> FloatArray:
        """Return ``data`` as a finite ``(m, 2)`` float array or raise :class:`InputError`."""
        return _points(data)

    def is_degenerate_sample(self, data: FloatArray, samples: IntArray) -> NDArray[np.bool_]:
        """Coincident pairs, ``(k,)`` bool."""
        p = data[samples]
        d = np.linalg.norm(p[:, 1] - p[:, 0], axis=1)
        return d <= 1e-12 * _scale(data)

    def fit_minimal(self, data: FloatArray, samples: IntArray) -> tuple[FloatArray, IntArray]:
        """Lines through point pairs.

        Parameters
        ----------
        data : (m, 2) array
        samples : (k, 2) int array

        Returns
        -------
        params : (h, 3) array
            ``(a, b, c)`` with unit normal ``(a, b)``; coincident pairs give no line.
        owner : (h,) int array
        """
        p = data[samples]
        d = p[:, 1] - p[:, 0]
        length = np.linalg.norm(d, axis=1)
        ok = length > 1e-12 * _scale(data)
        normal = np.stack([-d[ok, 1], d[ok, 0]], axis=1) / length[ok, None]
        c = -np.einsum("ij,ij->i", normal, p[ok, 0])
        return np.column_stack([normal, c]), np.flatnonzero(ok).astype(np.intp)

    def residuals(
        self, params: FloatArray, data: FloatArray, index: IntArray | None = None
    ) -> FloatArray:
        """Perpendicular distances, ``(h, m')``, in the units of the points."""
        p = data if index is None else data[index]
        params = np.asarray(params, dtype=np.float64).reshape(-1, 3)
        return np.abs(params[:, :2] @ p.T + params[:, 2:3])

    def fit(
        self, data: FloatArray, inliers: NDArray[np.bool_], init: FloatArray | None = None
    ) -> FloatArray | None:
        """Total least squares line through ``data[inliers]``; None if fewer than 2 distinct points.

        The normal is the right singular vector of the centred points with the smallest singular
        value; the line passes through their centroid.
        """
        p = data[inliers]
        if p.shape[0] < 2:
            return None
        centroid = p.mean(axis=0)
        q = p - centroid
        _, s, vt = np.linalg.svd(q, full_matrices=False)
        if s[0] <= 1e-12 * _scale(data):
            return None  # all points coincide
        normal = vt[-1]
        if init is not None and normal @ np.asarray(init)[:2] < 0:
            normal = -normal  # keep the sign of the current hypothesis (cosmetic, stable output)
        return np.array([normal[0], normal[1], -normal @ centroid])

    @staticmethod
    def slope_intercept(params: ArrayLike) -> tuple[float, float]:
        """``(intercept, slope)`` of ``y = intercept + slope * x`` for a non-vertical line."""
        a, b, c = np.asarray(params, dtype=np.float64)
        if abs(b) < 1e-15:
            raise InputError("line is vertical; it has no slope-intercept form")
        return float(-c / b), float(-a / b)


class Circle2D:
    """A circle in the plane, fitted to ``(m, 2)`` points.

    Parameters
    ----------
    gn_iterations : int, optional
        Maximum Gauss-Newton iterations of the geometric refinement in :meth:`fit` (default 20).

    Attributes
    ----------
    sample_size : int
        3 (three non-collinear points define a circle).
    """

    sample_size = 3

    def __init__(self, gn_iterations: int = 20):
        self.gn_iterations = int(gn_iterations)

    def validate_data(self, data: ArrayLike) -> FloatArray:
        """Return ``data`` as a finite ``(m, 2)`` float array or raise :class:`InputError`."""
        return _points(data)

    @staticmethod
    def _twice_area(p: FloatArray) -> FloatArray:
        u = p[:, 1] - p[:, 0]
        v = p[:, 2] - p[:, 0]
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    def _collinear(self, p: FloatArray) -> NDArray[np.bool_]:
        # Relative to the squared longest side: the sine of the smallest angle, roughly.
        sides = np.stack(
            [
                np.sum((p[:, 1] - p[:, 0]) ** 2, axis=1),
                np.sum((p[:, 2] - p[:, 1]) ** 2, axis=1),
                np.sum((p[:, 0] - p[:, 2]) ** 2, axis=1),
            ],
            axis=1,
        ).max(axis=1)
        return np.abs(self._twice_area(p)) <= 1e-9 * np.maximum(sides, 1e-300)

    def is_degenerate_sample(self, data: FloatArray, samples: IntArray) -> NDArray[np.bool_]:
        """Collinear (or coincident) triples, ``(k,)`` bool."""
        return self._collinear(data[samples])

    def fit_minimal(self, data: FloatArray, samples: IntArray) -> tuple[FloatArray, IntArray]:
        """Circumcircles of point triples.

        Parameters
        ----------
        data : (m, 2) array
        samples : (k, 3) int array

        Returns
        -------
        params : (h, 3) array
            ``(cx, cy, r)``; collinear triples give no circle.
        owner : (h,) int array
        """
        p = data[samples]
        ok = ~self._collinear(p)
        p = p[ok]
        a = p[:, 0]
        u = p[:, 1] - a
        v = p[:, 2] - a
        d = 2.0 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        uu = np.sum(u**2, axis=1)
        vv = np.sum(v**2, axis=1)
        # Centre relative to the first point (better conditioned than absolute coordinates).
        cx = (v[:, 1] * uu - u[:, 1] * vv) / d
        cy = (u[:, 0] * vv - v[:, 0] * uu) / d
        r = np.hypot(cx, cy)
        params = np.column_stack([a[:, 0] + cx, a[:, 1] + cy, r])
        return params, np.flatnonzero(ok).astype(np.intp)

    def residuals(
        self, params: FloatArray, data: FloatArray, index: IntArray | None = None
    ) -> FloatArray:
        """Distances to the circles, ``| |p - c| - r |``, ``(h, m')``, units of the points."""
        p = data if index is None else data[index]
        params = np.asarray(params, dtype=np.float64).reshape(-1, 3)
        dx = p[None, :, 0] - params[:, 0:1]
        dy = p[None, :, 1] - params[:, 1:2]
        return np.abs(np.hypot(dx, dy) - params[:, 2:3])

    def fit(
        self, data: FloatArray, inliers: NDArray[np.bool_], init: FloatArray | None = None
    ) -> FloatArray | None:
        """Least-squares circle through ``data[inliers]``; None if degenerate.

        Algebraic (Kasa) fit ``x^2 + y^2 = 2 cx x + 2 cy y + k`` in centred coordinates, then
        Gauss-Newton on the geometric residuals ``|p - c| - r``. ``init`` is not needed (the
        algebraic fit is a good start) but is used as fallback start if the algebraic fit is
        degenerate.
        """
        p = data[inliers]
        if p.shape[0] < 3:
            return None
        mu = p.mean(axis=0)
        s = _scale(p)
        q = (p - mu) / s
        a = np.column_stack([2.0 * q, np.ones(len(q))])
        rhs = np.sum(q**2, axis=1)
        sol, _, rank, _ = np.linalg.lstsq(a, rhs, rcond=None)
        if rank == 3:
            c = sol[:2]
            r2 = sol[2] + c @ c
            if not r2 > 0:
                return None
            x = np.array([c[0], c[1], np.sqrt(r2)])
        elif init is not None:
            i = np.asarray(init, dtype=np.float64)
            x = np.array([(i[0] - mu[0]) / s, (i[1] - mu[1]) / s, i[2] / s])
        else:
            return None
        for _ in range(self.gn_iterations):
            diff = q - x[:2]
            dist = np.hypot(diff[:, 0], diff[:, 1])
            if np.any(dist == 0):
                break
            res = dist - x[2]
            jac = np.column_stack([-diff / dist[:, None], -np.ones(len(q))])
            step, _, rank, _ = np.linalg.lstsq(jac, -res, rcond=None)
            if rank < 3 or not np.all(np.isfinite(step)):
                break
            x = x + step
            if np.max(np.abs(step)) < 1e-12 * max(1.0, abs(x[2])):
                break
        if not np.all(np.isfinite(x)) or x[2] <= 0 or x[2] > 1e8:
            return None  # nearly collinear points: the circle degenerates to a line
        return np.array([x[0] * s + mu[0], x[1] * s + mu[1], abs(x[2]) * s])
