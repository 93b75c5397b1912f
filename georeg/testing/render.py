"""An aerial-photo renderer and orthorectifier that shares no code with georeg.

Purpose: image-level accuracy tests whose truth does not depend on georeg's camera, rotation
or raster code, so that an error there cannot cancel out between the photo that is rendered
and the pose that is solved. Everything here is written from the conventions stated in
``docs/conventions.md``, not from georeg's implementation:

* pixel (0, 0) is the centre of the top-left pixel, u right, v down; a raster's affine
  transform is corner based, so the centre of cell (row, col) is ``T * (col + 0.5, row + 0.5)``;
* camera frame x right, y down, z along the optical axis; ``x_cam = R (X - C)``;
* heading/pitch/roll: body frame (forward = image up, right, down = optical axis) relative to
  north-east-down on the map grid, aerospace z-y-x; omega/phi/kappa: the camera-to-world
  rotation of an (x right, y up, z back) camera is ``Rx(omega) Ry(phi) Rz(kappa)`` (active);
* Brown-Conrady distortion in OpenCV's form on normalised coordinates.

Rotations are built by turning axis vectors with Rodrigues' formula (not by multiplying
elementary matrices, as georeg does), rays are intersected with the DEM in the DEM's own CRS
and grid by a fixed-step march plus bracketed refinement, and the ortho is sampled in its own
CRS and grid. No other georeg module is imported here (``tests/test_independent_render.py``
checks it: importing this module loads neither ``georeg.camera`` nor ``georeg.geo``);
:meth:`PinholeCamera.from_camera` only reads plain numbers off a ``georeg.Camera``. It lives in
the package so that ``georeg regress`` can render its image-level suites with it;
``tests/independent_render.py`` re-exports it for the tests.

The map frame of a pose ("world CRS") must be metric and projected; rays are straight lines
in it (the model georeg uses too). Coordinate transforms between CRSs go through pyproj
(``always_xy=True``). Because pyproj costs ~0.5-1 us per point and a supersampled render has
millions of ray points per march step, :class:`XYMap` evaluates pyproj exactly on a 17 x 17
lattice over the region of interest and fits a low-degree bivariate polynomial to it (the
lowest degree, up to 5, that is good to 1e-6 of a raster pixel); map projections are so
smooth over a few tens of km that the fit error is ~1e-8-1e-6 px (``XYMap.max_error``
measures it against direct pyproj at random points, renders report it and the tests check
it). Points outside the lattice are transformed directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
import rasterio
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer
from rasterio.transform import Affine

__all__ = [
    "Dem",
    "Ortho",
    "OrthoOptions",
    "Photometric",
    "PinholeCamera",
    "RenderOptions",
    "RenderResult",
    "XYMap",
    "apply_photometric",
    "gsd_at_centre",
    "hpr_from_matrix",
    "horizontal_crs",
    "intersect_rays",
    "orthorectify",
    "render",
    "write_geotiff",
    "world_to_camera_hpr",
    "world_to_camera_opk",
]

F64 = NDArray[np.float64]

# -- rotations -----------------------------------------------------------------------------


def _rodrigues(axis: ArrayLike, angle_deg: float) -> F64:
    """Active rotation (3, 3) by ``angle_deg`` (right-handed) about the unit vector ``axis``."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    a = math.radians(angle_deg)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(a) * kx + (1.0 - math.cos(a)) * (kx @ kx)


# Map frame unit vectors (east, north, up) -> local level north, east, down.
_E = np.array([1.0, 0.0, 0.0])
_N = np.array([0.0, 1.0, 0.0])
_U = np.array([0.0, 0.0, 1.0])


def world_to_camera_hpr(heading: float, pitch: float, roll: float) -> F64:
    """World->camera rotation (3, 3) from heading, pitch, roll in degrees.

    The body axes (forward, right, down) start as north, east, down and are turned about the
    *current* down axis by heading (clockwise seen from above), then about the current right
    axis by pitch (forward rises), then about the current forward axis by roll (right axis
    goes down, so the optical axis tilts toward image-left). The camera axes are right,
    -forward (image down), down; they are the rows of the world->camera rotation.
    """
    fwd, right, down = _N.copy(), _E.copy(), -_U
    r = _rodrigues(down, heading)
    fwd, right = r @ fwd, r @ right
    r = _rodrigues(right, pitch)
    fwd, down = r @ fwd, r @ down
    r = _rodrigues(fwd, roll)
    right, down = r @ right, r @ down
    return np.stack([right, -fwd, down])


def world_to_camera_opk(omega: float, phi: float, kappa: float) -> F64:
    """World->camera rotation (3, 3) from photogrammetric omega, phi, kappa in degrees.

    ``Rx(omega) Ry(phi) Rz(kappa)`` (active) is the same as turning the axes of an (x right,
    y up, z back) camera, initially aligned with the map's (east, north, up), about their own
    x, then new y, then newest z axis. The OpenCV camera axes are (x, -y, -z) of that camera.
    """
    ax = [_E.copy(), _N.copy(), _U.copy()]
    for i, ang in ((0, omega), (1, phi), (2, kappa)):
        r = _rodrigues(ax[i], ang)
        ax = [r @ a for a in ax]
    return np.stack([ax[0], -ax[1], -ax[2]])


def hpr_from_matrix(R: ArrayLike) -> tuple[float, float, float]:
    """Heading [0, 360), pitch, roll in degrees of a world->camera rotation (3, 3).

    Rows of ``R`` are the camera axes in the map frame: right, -forward, down. In
    north-east-down components, heading is the azimuth of forward, pitch its elevation and
    roll the angle of the right axis below the horizontal (about forward).
    """
    R = np.asarray(R, dtype=float)

    def ned(v: F64) -> F64:
        return np.array([v[1], v[0], -v[2]])

    fwd, right, down = ned(-R[1]), ned(R[0]), ned(R[2])
    heading = math.degrees(math.atan2(fwd[1], fwd[0])) % 360.0
    pitch = math.degrees(math.asin(float(np.clip(-fwd[2], -1.0, 1.0))))
    roll = math.degrees(math.atan2(right[2], down[2]))
    return heading, pitch, roll


# -- camera ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole camera with Brown-Conrady distortion (OpenCV form, normalised coordinates).

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (pixel-centre convention).
    width, height : int
        Image size in pixels.
    k1, k2, k3, p1, p2 : float
        Radial and tangential distortion coefficients (dimensionless).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    @classmethod
    def from_camera(cls, camera: Any) -> PinholeCamera:
        """Copy the plain numbers of a ``georeg.Camera`` (fx, fy, pp, size, dist.k1...)."""
        d = camera.dist
        w, h = camera.size
        cx, cy = camera.pp
        return cls(
            float(camera.fx),
            float(camera.fy),
            float(cx),
            float(cy),
            int(w),
            int(h),
            float(d.k1),
            float(d.k2),
            float(d.k3),
            float(d.p1),
            float(d.p2),
        )

    @property
    def has_distortion(self) -> bool:
        return any(c != 0.0 for c in (self.k1, self.k2, self.k3, self.p1, self.p2))

    @property
    def f(self) -> float:
        """Geometric-mean focal length in pixels."""
        return math.sqrt(self.fx * self.fy)

    def distort(self, x: F64, y: F64) -> tuple[F64, F64]:
        """Ideal normalised (x, y) -> distorted normalised coordinates."""
        r2 = x * x + y * y
        rad = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * rad + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * rad + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def undistort(
        self, xd: F64, yd: F64, iterations: int = 30, tol: float = 1e-14
    ) -> tuple[F64, F64]:
        """Distorted normalised -> ideal normalised coordinates, Newton's method on
        :meth:`distort` with its analytic 2x2 Jacobian (solved by Cramer's rule)."""
        xd = np.asarray(xd, dtype=float)
        yd = np.asarray(yd, dtype=float)
        if not self.has_distortion:
            return xd.copy(), yd.copy()
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        # Start from the radial inverse to first order: Newton then needs 2-4 steps.
        r2d = xd * xd + yd * yd
        g = 1.0 / (1.0 + r2d * (k1 + r2d * (k2 + r2d * k3)))
        x, y = xd * g, yd * g
        for _ in range(iterations):
            fx_, fy_ = self.distort(x, y)
            ex, ey = fx_ - xd, fy_ - yd
            if float(np.max(np.abs(ex), initial=0.0) + np.max(np.abs(ey), initial=0.0)) < tol:
                break
            r2 = x * x + y * y
            rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d rad / d r2
            a = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
            b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            c = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            d = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
            det = a * d - b * c
            x = x - (d * ex - b * ey) / det
            y = y - (a * ey - c * ex) / det
        return x, y

    def project_camera(self, Xc: F64) -> tuple[F64, F64]:
        """Camera-frame points (..., 3) -> pixels (u, v); NaN behind the camera."""
        z = np.where(Xc[..., 2] > 0, Xc[..., 2], np.nan)
        x, y = Xc[..., 0] / z, Xc[..., 1] / z
        if self.has_distortion:
            x, y = self.distort(x, y)
        return x * self.fx + self.cx, y * self.fy + self.cy

    def project(self, R: F64, C: F64, X: ArrayLike) -> tuple[F64, F64]:
        """Map points (..., 3) -> pixels (u, v) for the pose ``x_cam = R (X - C)``."""
        Xc = (np.asarray(X, dtype=float) - C) @ np.asarray(R).T
        return self.project_camera(Xc)

    def rays(self, u: F64, v: F64) -> F64:
        """Pixels -> camera-frame ray directions (..., 3), z = 1 (not unit length)."""
        x, y = self.undistort(
            (np.asarray(u) - self.cx) / self.fx, (np.asarray(v) - self.cy) / self.fy
        )
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def normalised_extent(self) -> float:
        """Largest |x|, |y| (ideal normalised) of the image border: beyond ~1.5x of it the
        distortion polynomial is not the lens any more and may fold back into the image."""
        u = np.array([-0.5, self.width - 0.5, -0.5, self.width - 0.5, self.cx, -0.5])
        v = np.array([-0.5, -0.5, self.height - 0.5, self.height - 0.5, -0.5, self.cy])
        x, y = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy)
        return float(max(np.abs(x).max(), np.abs(y).max()))


# -- CRS -------------------------------------------------------------------------------------


def horizontal_crs(crs: Any) -> CRS:
    """The horizontal part of a (possibly compound) CRS."""
    c = CRS.from_user_input(crs)
    if c.is_compound:
        for sub in c.sub_crs_list:
            if sub.is_projected or sub.is_geographic:
                return sub
    return c


class XYMap:
    """Horizontal coordinate transform ``src -> dst`` by pyproj (``always_xy``), optionally
    followed by an affine map (e.g. to a raster's fractional pixel coordinates).

    With ``bbox`` (in ``src``), pyproj is evaluated exactly at a ``nodes x nodes`` lattice over
    it and a bivariate polynomial of total degree ``degree`` is fitted to those values (see
    the module docstring for why): map projections are so smooth over a few tens of km that
    the fit is good to ~1e-6 m, which :meth:`max_error` measures against direct pyproj at
    random points. Points outside the bbox are transformed directly.

    Parameters
    ----------
    src, dst : CRS-like
        Source and destination CRS (their horizontal parts are used).
    bbox : (xmin, ymin, xmax, ymax), optional
        Region (``src`` units) of the fit.
    post : (a, b, c, d, e, f), optional
        Affine applied after the transform: ``(a x + b y + c, d x + e y + f)``.
    degree, nodes : int
        Largest polynomial degree and lattice size.
    fit_tol : float
        The lowest degree whose error (:meth:`max_error`, destination units after ``post``)
        is below this is used.
    """

    def __init__(
        self,
        src: Any,
        dst: Any,
        bbox: tuple[float, float, float, float] | None = None,
        post: tuple[float, float, float, float, float, float] | None = None,
        degree: int = 5,
        nodes: int = 17,
        fit_tol: float = 1e-6,
    ) -> None:
        self.src, self.dst = horizontal_crs(src), horizontal_crs(dst)
        self.identity = self.src.equals(self.dst)
        self.post = post
        self._tr = Transformer.from_crs(self.src, self.dst, always_xy=True)
        self.bbox = bbox
        self.degree = degree
        self._coef: tuple[F64, F64] | None = None
        if bbox is not None and not self.identity:
            x0, y0, x1, y1 = bbox
            gx, gy = np.meshgrid(np.linspace(x0, x1, nodes), np.linspace(y0, y1, nodes))
            tx, ty = self.exact(gx.ravel(), gy.ravel())
            # The lowest degree that fits: each degree costs a pass over millions of points.
            for deg in range(2, max(degree, 2) + 1):
                self.degree = deg
                A = self._design(gx.ravel(), gy.ravel())
                cx = np.linalg.lstsq(A, tx, rcond=None)[0]
                cy = np.linalg.lstsq(A, ty, rcond=None)[0]
                self._coef = (np.asarray(cx, dtype=np.float64), np.asarray(cy, dtype=np.float64))
                if self.max_error(200) < fit_tol:
                    break

    def _norm(self, x: F64, y: F64) -> tuple[F64, F64]:
        assert self.bbox is not None
        x0, y0, x1, y1 = self.bbox
        return (x - 0.5 * (x0 + x1)) / (0.5 * (x1 - x0)), (y - 0.5 * (y0 + y1)) / (0.5 * (y1 - y0))

    def _terms(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(self.degree + 1) for j in range(self.degree + 1 - i)]

    def _design(self, x: F64, y: F64) -> F64:
        s, t = self._norm(x, y)
        return np.stack([s**i * t**j for i, j in self._terms()], axis=1)

    def _poly(self, coef: F64, s: F64, t: F64) -> F64:
        # Horner in s of polynomials in t, in place (this runs for millions of ray points).
        terms = self._terms()
        out = np.zeros_like(s)
        q = np.empty_like(s)
        for i in range(self.degree, -1, -1):
            q.fill(coef[terms.index((i, self.degree - i))])
            for j in range(self.degree - i - 1, -1, -1):
                q *= t
                q += coef[terms.index((i, j))]
            out *= s
            out += q
        return out

    def _affine(self, x: F64, y: F64) -> tuple[F64, F64]:
        if self.post is None:
            return x, y
        a, b, c, d, e, f = self.post
        return a * x + b * y + c, d * x + e * y + f

    def exact(self, x: ArrayLike, y: ArrayLike) -> tuple[F64, F64]:
        """Direct pyproj transform (then ``post``)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if not self.identity:
            tx, ty = self._tr.transform(x, y)
            x, y = np.asarray(tx), np.asarray(ty)
        return self._affine(x, y)

    def __call__(self, x: ArrayLike, y: ArrayLike) -> tuple[F64, F64]:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self._coef is None:
            return self.exact(x, y)
        x0, y0, x1, y1 = self.bbox  # type: ignore[misc]
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        s, t = self._norm(x, y)
        # The fit already includes ``post``.
        ox, oy = self._poly(self._coef[0], s, t), self._poly(self._coef[1], s, t)
        if not inside.all():
            ex, ey = self.exact(x[~inside], y[~inside])
            ox[~inside], oy[~inside] = ex, ey
        return ox, oy

    def max_error(self, n: int = 2000, seed: int = 0) -> float:
        """Largest difference (destination units, after ``post``) between the fit and direct
        pyproj at ``n`` seeded random points of the bbox (0 without a fit)."""
        if self._coef is None or self.bbox is None:
            return 0.0
        x0, y0, x1, y1 = self.bbox
        rng = np.random.default_rng(seed)
        x, y = rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)
        ax, ay = self(x, y)
        ex, ey = self.exact(x, y)
        return float(max(np.abs(ax - ex).max(), np.abs(ay - ey).max()))


def _pixel_affine(t: Affine) -> tuple[float, float, float, float, float, float]:
    """Coefficients of CRS (x, y) -> fractional (col, row) with pixel *centres* at whole
    numbers: the inverse of the corner-based transform, shifted by half a pixel."""
    inv = ~t
    return inv.a, inv.b, inv.c - 0.5, inv.d, inv.e, inv.f - 0.5


def _metres_per_unit(crs: CRS, lat: float) -> tuple[float, float]:
    """Approximate ground metres per CRS unit in x and y (for step sizes only)."""
    if crs.is_geographic:
        return 111_320.0 * math.cos(math.radians(lat)), 110_574.0
    return 1.0, 1.0


# -- rasters ---------------------------------------------------------------------------------


def _bilinear(data: NDArray[Any], col: F64, row: F64) -> F64:
    """Bilinear between cell centres of ``data`` at fractional (col, row) (centre = integer);
    NaN outside the centres' hull or next to a NaN cell."""
    h, w = data.shape
    inside = (col >= 0) & (col <= w - 1) & (row >= 0) & (row <= h - 1)
    # Flat indices: one gather per tap is much cheaper than 2-D fancy indexing.
    c0 = np.floor(np.where(inside, col, 0.0))
    r0 = np.floor(np.where(inside, row, 0.0))
    np.minimum(c0, max(w - 2, 0), out=c0)
    np.minimum(r0, max(h - 2, 0), out=r0)
    a = col - c0
    b = row - r0
    k = r0.astype(np.intp) * w + c0.astype(np.intp)
    flat = data.reshape(-1)
    z00, z01 = flat.take(k), flat.take(k + 1)
    z10, z11 = flat.take(k + w), flat.take(k + w + 1)
    top = z00 + a * (z01 - z00)
    z = top + b * (z10 + a * (z11 - z10) - top)
    z[~inside] = np.nan
    return z


class Dem:
    """A DEM in its native CRS and grid (rasterio only reads the file).

    Parameters
    ----------
    path : path
        GeoTIFF, heights in metres in band ``band``.
    extra_nodata : float, optional
        Another nodata value (e.g. 0 for the untagged fill of ``srtm_41_19.tif``).
    """

    def __init__(self, path: str | Path, extra_nodata: float | None = None, band: int = 1):
        with rasterio.open(path) as ds:
            z = ds.read(band).astype(np.float64)
            bad = ~np.isfinite(z)
            if ds.nodata is not None:
                bad |= z == ds.nodata
            if extra_nodata is not None:
                bad |= z == extra_nodata
            z[bad] = np.nan
            self.transform: Affine = ds.transform
            self.crs = horizontal_crs(ds.crs.to_wkt())
            self.bounds = tuple(ds.bounds)
        self.path = Path(path)
        self.data = z
        self.zmin = float(np.nanmin(z))
        self.zmax = float(np.nanmax(z))
        lat = 0.5 * (self.bounds[1] + self.bounds[3])
        mx, my = _metres_per_unit(self.crs, lat)
        self.cell_m = float(
            min(
                math.hypot(self.transform.a, self.transform.d) * mx,
                math.hypot(self.transform.b, self.transform.e) * my,
            )
        )

    @property
    def pixel_affine(self) -> tuple[float, float, float, float, float, float]:
        """CRS (x, y) -> fractional (col, row) with cell centres at whole numbers."""
        return _pixel_affine(self.transform)

    def sample_native(self, x: F64, y: F64) -> F64:
        """Heights at (x, y) in the DEM's CRS; bilinear between cell centres, NaN off it."""
        a, b, c, d, e, f = self.pixel_affine
        return _bilinear(self.data, a * x + b * y + c, d * x + e * y + f)

    def sample_pixels(self, col: F64, row: F64) -> F64:
        """Heights at fractional (col, row) (cell centres at whole numbers)."""
        return _bilinear(self.data, col, row)

    def local_range(self, col: F64, row: F64, pad: int = 2) -> tuple[float, float]:
        """(zmin, zmax) of the valid cells in the pixel box spanned by (col, row)."""
        h, w = self.data.shape
        c0 = int(np.clip(np.floor(np.nanmin(col)) - pad, 0, w - 1))
        c1 = int(np.clip(np.ceil(np.nanmax(col)) + pad, 0, w - 1))
        r0 = int(np.clip(np.floor(np.nanmin(row)) - pad, 0, h - 1))
        r1 = int(np.clip(np.ceil(np.nanmax(row)) + pad, 0, h - 1))
        win = self.data[r0 : r1 + 1, c0 : c1 + 1]
        if not np.isfinite(win).any():
            return self.zmin, self.zmax
        return float(np.nanmin(win)), float(np.nanmax(win))


class Terrain:
    """Heights as a function of world (metric) coordinates: world -> DEM CRS (pyproj) ->
    the DEM's own grid (its affine transform) -> bilinear between cell centres.

    With ``bbox`` (world), the transform is fitted over it (:class:`XYMap`) and the height
    range used to start and end ray marches is that of the DEM cells under it.
    """

    def __init__(
        self, dem: Dem, world_crs: Any, bbox: tuple[float, float, float, float] | None = None
    ):
        self.dem = dem
        self.world_crs = horizontal_crs(world_crs)
        self.map = XYMap(self.world_crs, dem.crs, bbox, post=dem.pixel_affine)
        self.step_m = 0.25 * dem.cell_m
        self.zmin, self.zmax = dem.zmin, dem.zmax
        if bbox is not None:
            x0, y0, x1, y1 = bbox
            gx, gy = np.meshgrid(np.linspace(x0, x1, 9), np.linspace(y0, y1, 9))
            col, row = self.map.exact(gx.ravel(), gy.ravel())
            self.zmin, self.zmax = dem.local_range(col, row)

    def with_bbox(self, bbox: tuple[float, float, float, float]) -> Terrain:
        return Terrain(self.dem, self.world_crs, bbox)

    def height(self, x: F64, y: F64) -> F64:
        col, row = self.map(x, y)
        return self.dem.sample_pixels(col, row)


class Ortho:
    """A reference orthophoto in its native CRS and grid, reduced to one grey band.

    Parameters
    ----------
    path : path
        GeoTIFF.
    band : "rgb", int or sequence of int
        "rgb": mean of bands 1-3 (or band 1 of a one/two-band file); an int: that band
        (1-based); a sequence: the mean of those bands.
    """

    def __init__(self, path: str | Path, band: str | int | Sequence[int] = "rgb"):
        with rasterio.open(path) as ds:
            if band == "rgb":
                bands: list[int] = [1, 2, 3] if ds.count >= 3 else [1]
            elif isinstance(band, int):
                bands = [band]
            else:
                bands = [int(b) for b in band]
            arr = ds.read(bands).astype(np.float64)
            # dataset_mask() folds nodata, alpha and internal masks together.
            valid = ds.dataset_mask() > 0
            valid &= np.isfinite(arr).all(axis=0)
            if ds.nodata is not None:
                valid &= (arr != ds.nodata).all(axis=0)
            self.transform: Affine = ds.transform
            self.crs = horizontal_crs(ds.crs.to_wkt())
            self.bounds = tuple(ds.bounds)
            self.dtype = ds.dtypes[bands[0] - 1]
        self.path = Path(path)
        self.grey = np.where(valid, arr.mean(axis=0), 0.0).astype(np.float32)
        self.valid = valid

    @property
    def pixel_affine(self) -> tuple[float, float, float, float, float, float]:
        """CRS (x, y) -> fractional (col, row) with pixel centres at whole numbers."""
        return _pixel_affine(self.transform)

    def sample_native(self, x: F64, y: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Grey values at (x, y) in the ortho's CRS (bilinear) and their validity."""
        a, b, c, d, e, f = self.pixel_affine
        return self.sample_pixels(a * x + b * y + c, d * x + e * y + f)

    def sample_pixels(self, col: F64, row: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Grey values at fractional (col, row) (pixel centres at whole numbers)."""
        return remap_bilinear(self.grey, self.valid, col, row)


def remap_bilinear(
    img: NDArray[Any], valid: NDArray[np.bool_] | None, col: F64, row: F64
) -> tuple[F64, NDArray[np.bool_]]:
    """Exact bilinear sampling of ``img`` (h, w) at fractional (col, row), centre = integer.

    The four taps are fetched with ``cv2.remap`` at whole-pixel positions (``INTER_NEAREST``)
    and blended here in float64: cv2's own ``INTER_LINEAR`` quantises the fractional position
    to 1/32 pixel, a few hundredths of a pixel of error a truth renderer should not carry.
    ``col``/``row`` must be 2-D (cv2 maps) with fewer than 32767 columns.
    """
    shape = col.shape
    c2 = col.reshape(shape[0], -1) if col.ndim == 2 else col.reshape(1, -1)
    r2 = row.reshape(c2.shape)
    h, w = img.shape
    ok = np.isfinite(c2) & np.isfinite(r2) & (c2 >= 0) & (c2 <= w - 1) & (r2 >= 0) & (r2 <= h - 1)
    c0 = np.clip(np.floor(np.where(ok, c2, 0)), 0, max(w - 2, 0))
    r0 = np.clip(np.floor(np.where(ok, r2, 0)), 0, max(h - 2, 0))
    a, b = np.where(ok, c2 - c0, 0), np.where(ok, r2 - r0, 0)
    src = np.ascontiguousarray(img, dtype=np.float32)
    vm = None if valid is None else np.ascontiguousarray(valid, dtype=np.uint8)
    out = np.zeros(c2.shape)
    for dc, dr, wgt in (
        (0, 0, (1 - a) * (1 - b)),
        (1, 0, a * (1 - b)),
        (0, 1, (1 - a) * b),
        (1, 1, a * b),
    ):
        mx = (c0 + dc).astype(np.float32)
        my = (r0 + dr).astype(np.float32)
        out += wgt * cv2.remap(src, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        if vm is not None:
            tap = cv2.remap(
                vm, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            # A tap of zero weight (on the last row/column) does not need to be valid.
            ok &= (tap > 0) | (wgt == 0)
    return out.reshape(shape), ok.reshape(shape)


# -- ray / DEM intersection --------------------------------------------------------------------


def _t_range(C: F64, D: F64, zmin: float, zmax: float) -> tuple[F64, F64]:
    """Ray parameters where the ray (C + t D) is between heights zmax and zmin (padded by
    1 m, so that a march starts strictly above the terrain, flat terrain included)."""
    zmin, zmax = zmin - 1.0, zmax + 1.0
    dz = D[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = np.where(dz < 0, (zmax - C[2]) / dz, np.where(C[2] <= zmax, 0.0, np.inf))
        t_bot = np.where(dz < 0, (zmin - C[2]) / dz, np.inf)
    t_top = np.maximum(t_top, 0.0)
    return t_top, t_bot


def _refine(
    f: Callable[[NDArray[np.intp], F64], F64],
    a: F64,
    b: F64,
    fa: F64,
    fb: F64,
    tol: float,
    ftol: float = 1e-5,
) -> F64:
    """Root of f in brackets [a, b] with f(a) > 0 >= f(b) (vectorised).

    Illinois false position: keeps the bracket like bisection (so it converges to the root of
    this bracket, which the march made the first one) but converges superlinearly; every
    20th step is a plain bisection as a safeguard. Stops when the bracket is narrower than
    ``tol`` or the ray point is within ``ftol`` (m) of the terrain height.
    """
    out = 0.5 * (a + b)
    idx = np.arange(a.size)
    a, b, fa, fb = a.copy(), b.copy(), fa.copy(), fb.copy()
    side = np.zeros(a.size, dtype=np.int8)
    for it in range(200):
        if idx.size == 0:
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            c = b - fb * (b - a) / (fb - fa)
        bad = ~np.isfinite(c) | (c <= a) | (c >= b)
        if it % 20 == 19:
            bad[:] = True
        c[bad] = 0.5 * (a[bad] + b[bad])
        fc = f(idx, c)
        fc[~np.isfinite(fc)] = -1.0  # off the DEM inside the bracket: shrink toward a
        up = fc > 0
        # Illinois: halve the function value of the end point that stayed twice in a row.
        fb[up & (side == 1)] *= 0.5
        fa[~up & (side == -1)] *= 0.5
        a[up], fa[up] = c[up], fc[up]
        b[~up], fb[~up] = c[~up], fc[~up]
        side = np.where(up, 1, -1).astype(np.int8)
        close = np.abs(fc) < ftol
        done = close | (b - a < tol)
        out[idx] = np.where(close, c, 0.5 * (a + b))
        keep = ~done
        idx, a, b, fa, fb, side = idx[keep], a[keep], b[keep], fa[keep], fb[keep], side[keep]
    return out


def _march(
    f: Callable[[NDArray[np.intp], F64], F64], t0: F64, t1: F64, step: float
) -> tuple[F64, F64, F64, F64, NDArray[np.bool_]]:
    """March t0 -> t1 in fixed steps: the first bracket [a, b] where f changes from > 0 to
    <= 0 (first hit, so nearer terrain occludes farther). Returns a, b, f(a), f(b), found."""
    n = t0.size
    a = np.full(n, np.nan)
    b = np.full(n, np.nan)
    fa = np.full(n, np.nan)
    fb = np.full(n, np.nan)
    found = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(np.isfinite(t0) & np.isfinite(t1) & (t1 >= t0))
    t_prev = t0[idx].copy()
    f_prev = f(idx, t_prev)
    # Starting inside or under the terrain: that ray's first hit is before t0; no bracket.
    keep = ~(f_prev <= 0)
    idx, t_prev, f_prev = idx[keep], t_prev[keep], f_prev[keep]
    while idx.size:
        t = np.minimum(t_prev + step, t1[idx])
        ft = f(idx, t)
        hit = ft <= 0
        hi = idx[hit]
        a[hi], b[hi], fa[hi], fb[hi] = t_prev[hit], t[hit], f_prev[hit], ft[hit]
        found[hi] = True
        cont = ~hit & (t < t1[idx])
        idx, t_prev, f_prev = idx[cont], t[cont], ft[cont]
    return a, b, fa, fb, found


def intersect_rays(
    C: ArrayLike,
    D: ArrayLike,
    terrain: Terrain,
    *,
    t_lo: F64 | None = None,
    t_hi: F64 | None = None,
    tol: float = 1e-4,
    stats: dict[str, int] | None = None,
) -> tuple[F64, NDArray[np.bool_]]:
    """First intersection of rays ``C + t D`` (world frame) with the terrain.

    Fixed-step march (a quarter DEM cell of ray length) from where the ray descends below
    the DEM's highest point, then bracketed refinement to ``tol`` (m of ray length for unit
    ``D``). With a window ``[t_lo, t_hi]`` (from neighbouring rays) the march covers only it,
    and rays that are already under the terrain at ``t_lo`` (an occluder before the window)
    or do not cross it in the window fall back to the full march.

    ``stats``, when given, gets ``fallback``: the number of rays that needed the full march.

    Returns
    -------
    t : (n,) array
        Ray parameter of the hit (NaN when the ray misses the DEM).
    ok : (n,) bool array
    """
    C = np.asarray(C, dtype=float)
    D = np.asarray(D, dtype=float)
    cx, cy, cz = (float(v) for v in C)
    dx, dy, dz = (np.ascontiguousarray(D[:, k]) for k in range(3))

    def f(idx: NDArray[np.intp], t: F64) -> F64:
        """Height of the ray point above the terrain (m)."""
        if idx.size == dx.size:
            ddx, ddy, ddz = dx, dy, dz
        else:
            ddx, ddy, ddz = dx.take(idx), dy.take(idx), dz.take(idx)
        return cz + t * ddz - terrain.height(cx + t * ddx, cy + t * ddy)

    step = terrain.step_m / max(float(np.linalg.norm(D, axis=1).max()), 1e-12)
    top, bot = _t_range(C, D, terrain.zmin, terrain.zmax)
    n = D.shape[0]
    t = np.full(n, np.nan)
    todo = np.ones(n, dtype=bool)
    if t_lo is not None and t_hi is not None:
        lo = np.maximum(t_lo, top)
        hi = np.minimum(t_hi, bot)
        a, b, fa, fb, found = _march(f, lo, hi, step)
        if found.any():
            fi = np.flatnonzero(found)
            t[fi] = _refine(lambda i, tt: f(fi[i], tt), a[fi], b[fi], fa[fi], fb[fi], tol)
        todo = ~found
    if stats is not None:
        stats["fallback"] = stats.get("fallback", 0) + int(todo.sum())
    if todo.any():
        ti = np.flatnonzero(todo)
        a, b, fa, fb, found = _march(lambda i, tt: f(ti[i], tt), top[ti], bot[ti], step)
        if found.any():
            sel = ti[found]
            t[sel] = _refine(
                lambda i, tt: f(sel[i], tt), a[found], b[found], fa[found], fb[found], tol
            )
    return t, np.isfinite(t)


def _camera_rays_world(cam: PinholeCamera, R: F64, u: F64, v: F64) -> F64:
    """Unit world-frame directions (n, 3) of the rays through pixels (u, v)."""
    x, y = cam.undistort((np.asarray(u) - cam.cx) / cam.fx, (np.asarray(v) - cam.cy) / cam.fy)
    # R.T @ (x, y, 1): the camera axes (rows of R) weighted by the ray's components.
    d = np.empty((x.size, 3))
    inv = 1.0 / np.sqrt(x * x + y * y + 1.0)
    for k in range(3):
        d[:, k] = (x * R[0, k] + y * R[1, k] + R[2, k]) * inv
    return d


def gsd_at_centre(cam: PinholeCamera, R: F64, C: F64, terrain: Terrain) -> float:
    """Ground sample distance (m/px) at the image centre: range to the ground seen at the
    centre pixel divided by the focal length in pixels."""
    u = np.array([(cam.width - 1) / 2.0])
    v = np.array([(cam.height - 1) / 2.0])
    d = _camera_rays_world(cam, R, u, v)
    t, ok = intersect_rays(C, d, terrain)
    if not ok[0]:
        raise ValueError("the central ray misses the DEM")
    return float(t[0]) / cam.f


# -- photometry ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Photometric:
    """Photometric changes between reference and photo.

    Parameters
    ----------
    gain, offset : float
        Linear response ``gain * x + offset`` (offset in DN).
    gamma : float
        Exponent applied to the radiance normalised by ``scale``.
    blur_sigma_px : float
        Gaussian blur (optics, pixels), before the noise.
    noise_sigma : float
        Additive Gaussian noise, DN.
    vignetting : float
        Relative fall-off at the image corners: factor ``1 - vignetting * (r / r_corner)^2``.
    scale : float, optional
        Full scale of the radiance for the gamma (default: 99.9th percentile of the render).
    """

    gain: float = 1.0
    offset: float = 0.0
    gamma: float = 1.0
    blur_sigma_px: float = 0.0
    noise_sigma: float = 0.0
    vignetting: float = 0.0
    scale: float | None = None


def apply_photometric(
    img: F64, valid: NDArray[np.bool_], p: Photometric, rng: np.random.Generator
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Apply ``p`` to a rendered radiance image; returns the photo and its validity (pixels
    within 3 blur sigmas of invalid ones are invalid too)."""
    x = np.where(valid, img, float(img[valid].mean()) if valid.any() else 0.0)
    if p.blur_sigma_px > 0:
        x = cv2.GaussianBlur(x, (0, 0), p.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
        k = int(math.ceil(3 * p.blur_sigma_px))
        valid = cv2.erode(valid.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) > 0
    if p.vignetting:
        h, w = x.shape
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (
            ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
        )
        x = x * (1.0 - p.vignetting * r2)
    scale = (
        p.scale
        if p.scale is not None
        else float(np.percentile(x[valid], 99.9))
        if valid.any()
        else 1.0
    )
    x = p.gain * scale * np.power(np.clip(x / scale, 0.0, None), p.gamma) + p.offset
    if p.noise_sigma > 0:
        x = x + rng.normal(0.0, p.noise_sigma, x.shape)
    return x.astype(np.float32), valid


# -- rendering -------------------------------------------------------------------------------


@dataclass
class RenderResult:
    """A rendered photo.

    Attributes
    ----------
    image : (h, w) float32 or uint8
        Grey photo (DN of the ortho band, after the photometric changes).
    valid : (h, w) bool
        Every sub-pixel ray met the DEM and a valid ortho cell.
    n_fallback : int
        Sub-pixel rays that needed the full march (occlusion or missing neighbours).
    lattice_error_m : float
        Largest measured error of the fitted world->DEM/ortho pixel maps (raster pixels).
    """

    image: NDArray[Any]
    valid: NDArray[np.bool_]
    n_fallback: int
    lattice_error_m: float


def _bbox(x: F64, y: F64, pad: float) -> tuple[float, float, float, float]:
    return (
        float(np.nanmin(x)) - pad,
        float(np.nanmin(y)) - pad,
        float(np.nanmax(x)) + pad,
        float(np.nanmax(y)) + pad,
    )


@dataclass(frozen=True)
class RenderOptions:
    """Settings of :func:`render`.

    Attributes
    ----------
    supersample : int
        Sub-pixel rays per pixel along each axis.
    photometric : Photometric, optional
        Photometric changes (default none).
    seed : int
        Seed of the noise.
    dtype : "float32" or "uint8"
        Type of the image returned.
    coarse_px : int
        Spacing (photo pixels) of the exactly marched rays that bracket the others.
    chunk_rows : int
        Photo rows per batch (memory).
    """

    supersample: int = 3
    photometric: Photometric | None = None
    seed: int = 0
    dtype: str = "float32"
    coarse_px: int = 8
    chunk_rows: int = 50


_T = TypeVar("_T")


def _merged(cls: type[_T], options: _T | None, shortcuts: dict[str, Any]) -> _T:
    """``options`` (default ``cls()``) with the keyword ``shortcuts`` applied; an unknown
    keyword is a TypeError. (georeg has a helper for this; this module imports none.)"""
    return replace(options if options is not None else cls(), **shortcuts)  # type: ignore[type-var]


def render(
    ortho: Ortho,
    dem: Dem,
    world_crs: Any,
    camera: PinholeCamera,
    R: ArrayLike,
    C: ArrayLike,
    options: RenderOptions | None = None,
    **shortcuts: Any,
) -> RenderResult:
    """Render the grey photo a camera at pose (R, C) in ``world_crs`` would take.

    Each photo pixel averages ``supersample x supersample`` rays through the centres of its
    sub-pixels (so it integrates its footprint on the ortho). Rays are intersected with the
    DEM (first hit) and the ortho is sampled bilinearly where they land.

    Parameters
    ----------
    ortho, dem : Ortho, Dem
        Reference rasters (any CRS each).
    world_crs : CRS-like
        Metric projected CRS of the pose (map frame, z = height in the DEM's datum).
    camera : PinholeCamera
    R, C : arrays (3, 3), (3,)
        Pose: ``x_cam = R (X - C)``.
    options : RenderOptions, optional
        Supersampling, photometry, noise seed, output type and batching.
    **shortcuts
        Fields of :class:`RenderOptions` by keyword (``supersample``, ``photometric``,
        ``seed``, ``dtype``, ``coarse_px``, ``chunk_rows``), applied over ``options``.
    """
    opt = _merged(RenderOptions, options, shortcuts)
    seed, coarse_px, chunk_rows = opt.seed, opt.coarse_px, opt.chunk_rows
    R = np.asarray(R, dtype=float)
    C = np.asarray(C, dtype=float)
    w, h = camera.width, camera.height
    terrain0 = Terrain(dem, world_crs)
    # Coarse rays: a lattice over the whole image (border included), marched in full.
    gu = np.unique(np.append(np.arange(-0.5, w - 0.5, coarse_px), w - 0.5))
    gv = np.unique(np.append(np.arange(-0.5, h - 0.5, coarse_px), h - 0.5))
    cu, cv_ = np.meshgrid(gu, gv)
    dirs = _camera_rays_world(camera, R, cu.ravel(), cv_.ravel())
    # A very coarse pass (9 x 9 rays, border included) with direct pyproj bounds the region
    # over which the transforms are fitted.
    vu, vv = np.meshgrid(np.linspace(-0.5, w - 0.5, 9), np.linspace(-0.5, h - 0.5, 9))
    d0 = _camera_rays_world(camera, R, vu.ravel(), vv.ravel())
    t0, ok0 = intersect_rays(C, d0, terrain0, tol=1e-2)
    if not ok0.any():
        raise ValueError("no ray of the photo meets the DEM")
    p0 = C + t0[ok0, None] * d0[ok0]
    xs = np.append(p0[:, 0], C[0])
    ys = np.append(p0[:, 1], C[1])
    span = max(np.ptp(xs), np.ptp(ys))
    bbox = _bbox(xs, ys, 0.2 * span + 4 * dem.cell_m)
    terrain = terrain0.with_bbox(bbox)
    tc, _ = intersect_rays(C, dirs, terrain)
    tc = tc.reshape(cu.shape)
    ok_c = np.isfinite(tc)
    pc = C + tc[ok_c][:, None] * dirs.reshape(cu.shape + (3,))[ok_c]
    obox = _bbox(pc[:, 0], pc[:, 1], 4 * dem.cell_m)
    omap = XYMap(world_crs, ortho.crs, obox, post=ortho.pixel_affine)
    lattice_err = max(terrain.map.max_error(seed=seed), omap.max_error(seed=seed))

    n = opt.supersample
    offs = (np.arange(n) + 0.5) / n - 0.5
    out = np.zeros((h, w))
    valid = np.zeros((h, w), dtype=bool)
    n_fallback = 0
    step = terrain.step_m
    for r0 in range(0, h, chunk_rows):
        r1 = min(h, r0 + chunk_rows)
        su = (np.arange(w)[:, None] + offs[None, :]).ravel()
        sv = (np.arange(r0, r1)[:, None] + offs[None, :]).ravel()
        uu, vv = np.meshgrid(su, sv)
        d = _camera_rays_world(camera, R, uu.ravel(), vv.ravel())
        # Window from the 4 coarse rays around each sub-ray.
        iu = np.clip(np.searchsorted(gu, uu.ravel(), side="right") - 1, 0, len(gu) - 2)
        iv = np.clip(np.searchsorted(gv, vv.ravel(), side="right") - 1, 0, len(gv) - 2)
        corners = np.stack([tc[iv, iu], tc[iv, iu + 1], tc[iv + 1, iu], tc[iv + 1, iu + 1]])
        with np.errstate(invalid="ignore"):
            # Half a march step of margin: sub-rays land close to their neighbours' range;
            # those that do not are caught and marched in full by intersect_rays.
            lo = corners.min(axis=0) - 0.5 * step
            hi = corners.max(axis=0) + 0.5 * step
        lo = np.where(np.isfinite(lo), lo, np.nan)
        st: dict[str, int] = {}
        t, ok = intersect_rays(C, d, terrain, t_lo=lo, t_hi=hi, stats=st)
        n_fallback += st["fallback"]
        P = C + np.where(ok, t, 0.0)[:, None] * d
        ox, oy = omap(P[:, 0], P[:, 1])
        shape2 = uu.shape
        val, vok = ortho.sample_pixels(ox.reshape(shape2), oy.reshape(shape2))
        vok &= ok.reshape(shape2)
        rows = r1 - r0
        val = val.reshape(rows, n, w, n)
        vok = vok.reshape(rows, n, w, n)
        out[r0:r1] = val.mean(axis=(1, 3))
        valid[r0:r1] = vok.all(axis=(1, 3))
    p = opt.photometric or Photometric()
    img, valid = apply_photometric(out, valid, p, np.random.default_rng(seed))
    if opt.dtype == "uint8":
        img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return RenderResult(img8, valid, n_fallback, lattice_err)
    return RenderResult(img, valid, n_fallback, lattice_err)


# -- orthorectification --------------------------------------------------------------------


@dataclass(frozen=True)
class OrthoOptions:
    """The output grid and batching of :func:`orthorectify`; ``bounds`` and ``resolution``
    are required.

    Attributes
    ----------
    bounds : (left, bottom, right, top)
        Output extent in ``grid_crs`` units; cells of ``resolution`` from the top-left corner.
    resolution : float
        Cell size in ``grid_crs`` units.
    grid_crs : CRS-like, optional
        CRS of the output grid (default ``world_crs``).
    chunk_rows : int
        Output rows per batch (memory).
    """

    bounds: tuple[float, float, float, float] | None = None
    resolution: float | None = None
    grid_crs: Any = None
    chunk_rows: int = 256


def orthorectify(
    photo: NDArray[Any],
    camera: PinholeCamera,
    R: ArrayLike,
    C: ArrayLike,
    world_crs: Any,
    dem: Dem,
    options: OrthoOptions | None = None,
    **shortcuts: Any,
) -> tuple[NDArray[np.float32], Affine]:
    """Project a photo with a known pose onto a north-up grid (no occlusion test).

    Each cell centre gets its height from the DEM (native grid, bilinear), is projected into
    the photo with the camera model and samples the photo bilinearly.

    Parameters
    ----------
    photo : (h, w) or (h, w, c) array
    camera : PinholeCamera
    R, C : pose in ``world_crs`` (``x_cam = R (X - C)``)
    world_crs : CRS-like
        Metric CRS of the pose.
    dem : Dem
    options : OrthoOptions
        The output grid (``bounds``, ``resolution``, ``grid_crs``) and ``chunk_rows``.
    **shortcuts
        Fields of :class:`OrthoOptions` by keyword, applied over ``options``.

    Returns
    -------
    data : (c, rows, cols) float32
        NaN where the photo does not see the cell or the DEM has no height.
    transform : Affine
    """
    opt = _merged(OrthoOptions, options, shortcuts)
    for name in ("bounds", "resolution"):
        if getattr(opt, name) is None:
            raise TypeError(f"orthorectify() missing 1 required keyword-only argument: {name!r}")
    assert opt.bounds is not None and opt.resolution is not None
    bounds, resolution, chunk_rows = opt.bounds, opt.resolution, opt.chunk_rows
    grid_crs = opt.grid_crs
    R = np.asarray(R, dtype=float)
    C = np.asarray(C, dtype=float)
    gcrs = horizontal_crs(world_crs if grid_crs is None else grid_crs)
    left, bottom, right, top = bounds
    ncols = int(round((right - left) / resolution))
    nrows = int(round((top - bottom) / resolution))
    tr = Affine(resolution, 0.0, left, 0.0, -resolution, top)
    img = photo if photo.ndim == 3 else photo[..., None]
    nb = img.shape[2]
    out = np.full((nb, nrows, ncols), np.nan, dtype=np.float32)
    to_dem = XYMap(gcrs, dem.crs, bounds, post=dem.pixel_affine)
    to_world = XYMap(gcrs, world_crs, bounds)
    lim = 1.5 * camera.normalised_extent()
    cols = np.arange(ncols) + 0.5
    for r0 in range(0, nrows, chunk_rows):
        r1 = min(nrows, r0 + chunk_rows)
        cc, rr = np.meshgrid(cols, np.arange(r0, r1) + 0.5)
        gx = tr.c + tr.a * cc
        gy = tr.f + tr.e * rr
        z = dem.sample_pixels(*to_dem(gx.ravel(), gy.ravel()))
        wx, wy = to_world(gx.ravel(), gy.ravel())
        Xc = (np.stack([wx, wy, z], axis=1) - C) @ R.T
        with np.errstate(invalid="ignore", divide="ignore"):
            x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
        # Only where the distortion polynomial still describes the lens (see normalised_extent).
        ok = np.isfinite(z) & (Xc[:, 2] > 0) & (np.abs(x) < lim) & (np.abs(y) < lim)
        x, y = np.where(ok, x, 0.0), np.where(ok, y, 0.0)
        if camera.has_distortion:
            x, y = camera.distort(x, y)
        u = np.where(ok, x * camera.fx + camera.cx, np.nan).reshape(cc.shape)
        v = np.where(ok, y * camera.fy + camera.cy, np.nan).reshape(cc.shape)
        for k in range(nb):
            val, vok = remap_bilinear(img[..., k], None, u, v)
            out[k, r0:r1] = np.where(vok, val, np.nan)
    return out, tr


def write_geotiff(path: str | Path, data: NDArray[Any], transform: Affine, crs: Any) -> Path:
    """Write (c, rows, cols) float32 with NaN nodata as a deflate GeoTIFF."""
    p = Path(path)
    c = CRS.from_user_input(crs)
    with rasterio.open(
        p,
        "w",
        driver="GTiff",
        width=data.shape[2],
        height=data.shape[1],
        count=data.shape[0],
        dtype="float32",
        crs=rasterio.crs.CRS.from_wkt(c.to_wkt()),
        transform=transform,
        nodata=float("nan"),
        compress="deflate",
        tiled=True,
    ) as ds:
        ds.write(data.astype(np.float32))
    return p
