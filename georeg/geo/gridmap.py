"""Working-frame coordinates to the fractional pixels of a raster in its own CRS and grid.

georeg samples every raster where it is (no reprojection onto a working grid, so no second
resampling). A point of the working frame (metric, where the pose lives) is taken to the
raster's CRS by pyproj and then to its pixels by the file's affine transform. Doing that per
sample would cost a pyproj call for every ray step of every rendered pixel; over the few
kilometres a photo covers the composite map is so smooth that a low-degree polynomial fitted
to pyproj at control points reproduces it to a small fraction of a pixel, and the fit is
*checked* against pyproj at points between the control points before it is used.

Pixel convention (``docs/conventions.md``): row/column (0, 0) is the centre of the top-left
pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from affine import Affine
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS

from ..errors import InputError
from .crs import lon_near, transform_points

__all__ = ["GridMap"]

Bounds = tuple[float, float, float, float]

#: Largest admitted error of the polynomial against pyproj, in pixels of the target raster.
FIT_TOLERANCE_PX = 1e-3


def _exponents(degree: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]


def _terms(u: NDArray[np.float64], v: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    return np.stack([u**i * v**j for i, j in _exponents(degree)], axis=-1)


@dataclass(frozen=True)
class GridMap:
    """Map (x, y) of a working frame to fractional (row, col) of a raster grid.

    Attributes
    ----------
    coef : (k, 2) array
        Polynomial coefficients of (col, row) in the normalised working coordinates
        ``((x - x0) / scale, (y - y0) / scale)``.
    x0, y0, scale : float
        Normalisation (metres).
    degree : int
        Total degree of the polynomial (1 and exact for an affine relation).
    max_error_px : float
        Largest error against pyproj found at the check points (0 for an exact map).
    """

    coef: NDArray[np.float64]
    x0: float
    y0: float
    scale: float
    degree: int
    max_error_px: float = 0.0

    @classmethod
    def affine(cls, transform: Affine) -> GridMap:
        """The exact map of a raster already in the working frame (its inverse transform)."""
        inv = ~transform
        # col = a x + b y + c - 0.5, row = d x + e y + f - 0.5; terms are (1, v, u) for degree 1.
        coef = np.array([[inv.c - 0.5, inv.f - 0.5], [inv.b, inv.e], [inv.a, inv.d]])
        return cls(coef, 0.0, 0.0, 1.0, 1, 0.0)

    @classmethod
    def fit(
        cls,
        src: CRS,
        dst: CRS,
        transform: Affine,
        bounds: Bounds,
        *,
        tolerance_px: float = FIT_TOLERANCE_PX,
        name: str = "raster",
        lon_ref: float | None = None,
    ) -> GridMap:
        """Fit the map from ``src`` (working frame) to the pixels of a raster in ``dst``.

        Parameters
        ----------
        src, dst : pyproj.CRS
            Working frame and the raster's CRS.
        transform : affine.Affine
            The raster's corner-based pixel -> map transform (rasterio's).
        bounds : (left, bottom, right, top)
            Region of the working frame the map must hold over (metres).
        tolerance_px : float
            Largest admitted error against pyproj (pixels).
        name : str
            For the error message.
        lon_ref : float, optional
            The centre longitude of a raster in a geographic ``dst``: longitudes are taken
            within 180 degrees of it (:func:`~georeg.geo.crs.lon_near`), so that a raster
            over the antimeridian is reached.

        Raises
        ------
        InputError
            When no polynomial up to degree 7 meets the tolerance (a region far too large
            for its projection) or the region does not map into ``dst``.
        """
        if src.equals(dst):
            return cls.affine(transform)
        left, bottom, right, top = (float(b) for b in bounds)
        x0, y0 = 0.5 * (left + right), 0.5 * (bottom + top)
        scale = max(0.5 * (right - left), 0.5 * (top - bottom), 1.0)
        inv = ~transform

        def exact(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
            X, Y = transform_points(src, dst, x, y)
            X = np.asarray(X, dtype=float) if lon_ref is None else lon_near(X, lon_ref)
            Y = np.asarray(Y, dtype=float)
            col = inv.a * X + inv.b * Y + inv.c - 0.5
            row = inv.d * X + inv.e * Y + inv.f - 0.5
            return np.stack([col, row], axis=-1)

        def grid(n: int, half_step: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            t = np.linspace(-1.0, 1.0, n)
            if half_step:
                t = 0.5 * (t[1:] + t[:-1])
            uu, vv = np.meshgrid(t, t)
            return uu.ravel(), vv.ravel()

        uc, vc = grid(17, False)
        uk, vk = grid(17, True)
        with np.errstate(all="ignore"):
            pc = exact(x0 + scale * uc, y0 + scale * vc)
            pk = exact(x0 + scale * uk, y0 + scale * vk)
        if not (np.all(np.isfinite(pc)) and np.all(np.isfinite(pk))):
            raise InputError(
                f"{name}: the working region cannot be transformed into the raster's CRS "
                f"({dst.name}); is the raster on the same part of the Earth?"
            )
        err = np.inf
        for degree in (3, 5, 7):
            A = _terms(uc, vc, degree)
            coef, *_ = np.linalg.lstsq(A, pc, rcond=None)
            err = float(np.abs(_terms(uk, vk, degree) @ coef - pk).max())
            if err <= tolerance_px:
                return cls(np.asarray(coef, dtype=float), x0, y0, scale, degree, err)
        why = "the region is too large for its projection"
        if dst.is_geographic:
            # Longitude/latitude cells near a pole bend too fast over even a small region
            # (longitude spans tens of degrees within a few km of it).
            _, lat = transform_points(src, dst, [x0], [y0])
            pole = "EPSG:3031" if float(lat[0]) < 0 else "EPSG:3413"
            why = (
                f"longitude/latitude cells at latitude {float(lat[0]):.2f} bend too fast over "
                "it: warp the raster to a projected CRS (near a pole, polar stereographic: "
                f"gdalwarp -t_srs {pole} in.tif out.tif)"
            )
        raise InputError(
            f"{name}: the map from the working frame ({src.name}) to the raster's CRS "
            f"({dst.name}) is not smooth over the region (error {err:.2g} px); {why}"
        )

    def __call__(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(row, col) at working-frame (x, y); arrays broadcast."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        u = (x - self.x0) / self.scale
        v = (y - self.y0) / self.scale
        if self.degree == 1:
            c = self.coef
            return (c[0, 1] + c[1, 1] * v + c[2, 1] * u, c[0, 0] + c[1, 0] * v + c[2, 0] * u)
        # Horner in v inside Horner in u: a few multiply-adds per point, no (n, k) temporaries.
        d = self.degree
        col = np.zeros_like(u)
        row = np.zeros_like(u)
        idx = {(i, j): k for k, (i, j) in enumerate(_exponents(d))}
        for i in range(d, -1, -1):
            pc = np.zeros_like(u)
            pr = np.zeros_like(u)
            for j in range(d - i, -1, -1):
                k = idx[(i, j)]
                pc = pc * v + self.coef[k, 0]
                pr = pr * v + self.coef[k, 1]
            col = col * u + pc
            row = row * u + pr
        return row, col

    def sample(self, z: NDArray[np.floating], x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Bilinear values of the grid ``z`` (cell-centre values, NaN = none) at working-frame
        (x, y): NaN outside the cell centres or next to a NaN cell (compiled; equal to
        ``_bilinear_exact(z, *self(x, y))``)."""
        from ._kernels import sample_mapped

        xa = np.asarray(x, dtype=float)
        return sample_mapped(
            np.asarray(z, dtype=np.float32),
            self.coef,
            self.x0,
            self.y0,
            self.scale,
            self.degree,
            xa,
            np.broadcast_to(np.asarray(y, dtype=float), xa.shape),
        )

    def jacobian(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """d(col, row) / d(x, y) at the points, shape (..., 2, 2) (pixels per metre)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        u = (x - self.x0) / self.scale
        v = (y - self.y0) / self.scale
        d = self.degree
        du = [i * u ** max(i - 1, 0) * v**j for i in range(d + 1) for j in range(d + 1 - i)]
        dv = [j * u**i * v ** max(j - 1, 0) for i in range(d + 1) for j in range(d + 1 - i)]
        Du = np.stack(np.broadcast_arrays(*du), -1) @ self.coef / self.scale  # (..., 2)
        Dv = np.stack(np.broadcast_arrays(*dv), -1) @ self.coef / self.scale
        return np.stack([Du, Dv], axis=-1)
