"""Georeferenced rasters in memory.

Pixel convention: row/column (0, 0) is the *centre* of the top-left pixel, so the map position
of pixel centre (row, col) is ``transform * (col + 0.5, row + 0.5)`` with rasterio's
corner-based affine ``transform``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from affine import Affine
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS

__all__ = ["Raster"]


@dataclass
class Raster:
    """A single-band raster with a validity mask.

    Attributes
    ----------
    data : (h, w) float32 array
        Values (grey level for an orthophoto, height in metres for a DEM).
    valid : (h, w) bool array
        False on nodata / masked / fill cells.
    transform : affine.Affine
        rasterio's corner-based pixel -> map transform.
    crs : pyproj.CRS
        Coordinate reference system of the map coordinates.
    path : str, optional
        The file it came from (for error messages).
    """

    data: NDArray[np.float32]
    valid: NDArray[np.bool_]
    transform: Affine
    crs: CRS
    path: str | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    @property
    def resolution(self) -> tuple[float, float]:
        """(x, y) pixel size in map units (positive)."""
        return (abs(self.transform.a), abs(self.transform.e))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) of the raster's outer edges in map units."""
        h, w = self.shape
        xs, ys = zip(*(self.transform * (c, r) for c, r in ((0, 0), (w, 0), (0, h), (w, h))))
        return (min(xs), min(ys), max(xs), max(ys))

    def map_to_pixel(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Map coordinates -> fractional (row, col), pixel-centre convention."""
        inv = ~self.transform
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        col = inv.a * x + inv.b * y + inv.c - 0.5
        row = inv.d * x + inv.e * y + inv.f - 0.5
        return row, col

    def pixel_to_map(self, row: ArrayLike, col: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Fractional (row, col), pixel-centre convention -> map coordinates (x, y)."""
        t = self.transform
        c = np.asarray(col, dtype=float) + 0.5
        r = np.asarray(row, dtype=float) + 0.5
        return t.a * c + t.b * r + t.c, t.d * c + t.e * r + t.f

    def sample(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Bilinear interpolation at map coordinates.

        Returns
        -------
        values : array shaped like ``x``
            NaN where not valid.
        ok : bool array shaped like ``x``
            True where all four neighbours are inside the raster and valid.
        """
        row, col = self.map_to_pixel(x, y)
        h, w = self.shape
        r0 = np.floor(row).astype(np.int64)
        c0 = np.floor(col).astype(np.int64)
        fr = row - r0
        fc = col - c0
        inside = (r0 >= 0) & (c0 >= 0) & (r0 < h - 1) & (c0 < w - 1)
        # On the last row/column an exact hit still counts as inside.
        edge_r = (r0 == h - 1) & (fr == 0)
        edge_c = (c0 == w - 1) & (fc == 0)
        inside |= ((r0 >= 0) & (c0 >= 0)) & ((r0 < h - 1) | edge_r) & ((c0 < w - 1) | edge_c)
        r0c = np.clip(r0, 0, h - 1)
        c0c = np.clip(c0, 0, w - 1)
        r1c = np.clip(r0 + 1, 0, h - 1)
        c1c = np.clip(c0 + 1, 0, w - 1)
        d = self.data
        v = self.valid
        ok = inside & v[r0c, c0c] & v[r0c, c1c] & v[r1c, c0c] & v[r1c, c1c]
        val = (
            d[r0c, c0c] * (1 - fr) * (1 - fc)
            + d[r0c, c1c] * (1 - fr) * fc
            + d[r1c, c0c] * fr * (1 - fc)
            + d[r1c, c1c] * fr * fc
        )
        return np.where(ok, val, np.nan), ok
