"""Prediction: the reference rendered into photo geometry at the current pose.

Every template pixel is a ray of the photo: it is cast into the DEM on the DEM's own grid
(first hit, so hidden ground is not drawn), and the orthophoto is sampled where the ray lands,
on the ortho's own grid, once. A template so rendered follows the relief inside the chip,
which a local plane cannot, and each pixel knows the ground point it shows: the ground point of
a match is the hit of the template-centre ray, not a landmark height taken from elsewhere.

Antialiasing: where the ortho is finer than the photo, the ortho crop under a chip is blurred
with a Gaussian of ``0.5 sqrt(s^2 - 1)`` ortho pixels (``s`` ortho pixels per photo pixel), so
the rendered pixel integrates about the ground a photo pixel sees.

Ray casting cost: a full march (:func:`georeg.geo.viewing.ray_dem_distance`) is made on a
coarse sub-grid of each chip; the other pixels start from the interpolated range and converge
by Newton's method on the same bilinear surface. Wherever the coarse ranges jump (an occlusion
edge) or Newton does not converge, the march starts a little before the nearest coarse range
around the pixel, and from the camera only where that finds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..camera import Camera, Pose
from ..geo.gridmap import GridMap
from ..geo.scene import Scene
from ..geo.viewing import HeightGrid, pixel_rays, ray_dem_distance

__all__ = ["Prediction", "render_templates", "cast_rays"]

_COARSE_STRIDE = 4
_NEWTON_TOL_M = 1e-4


@dataclass(frozen=True)
class Prediction:
    """Templates of the reference as the photo should show them at one pose.

    Attributes
    ----------
    templates : (n, th, tw) float32
        Rendered grey levels (0 where ``masks`` is False).
    masks : (n, th, tw) bool
        Pixels whose ray met the DEM and landed on valid ortho.
    origins : (n, 2) float
        Photo position (u, v) of template pixel (0, 0); template pixel (r, c) is photo
        position ``origins + (c, r)`` (fractional in general).
    ground : (n, 3) float
        Working-frame point seen at the template centre ``origins + ((tw-1)/2, (th-1)/2)``,
        NaN where that ray missed.
    ranges : (n, th, tw) float
        Distance (m) from the camera to each pixel's ground point (NaN where missed).
    scale : (n,) float
        Ortho pixels per photo pixel at the template centre.
    """

    templates: NDArray[np.float32]
    masks: NDArray[np.bool_]
    origins: NDArray[np.float64]
    ground: NDArray[np.float64]
    ranges: NDArray[np.float64]
    scale: NDArray[np.float64]


def _newton(
    dem: HeightGrid,
    origin: NDArray[np.float64],
    D: NDArray[np.float64],
    t0: NDArray[np.float64],
    iterations: int = 8,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Converge ``f(t) = O_z + t D_z - h(O + t D) = 0`` from ``t0`` (unit directions ``D``
    from the one ``origin``): a chord-Newton iteration per ray, one surface lookup a step
    (compiled, :func:`georeg.geo._kernels.newton_along_rays`)."""
    from ..geo._kernels import newton_along_rays

    g = dem.gridmap
    return newton_along_rays(
        dem.z, g.coef, g.x0, g.y0, g.scale, g.degree, origin, D, t0, iterations, _NEWTON_TOL_M
    )


def cast_rays(
    dem: HeightGrid,
    center: NDArray[np.float64],
    directions: NDArray[np.float64],
    shape: tuple[int, int, int],
    start: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Ranges (m) to the first DEM hit of chip-shaped ray bundles.

    Parameters
    ----------
    dem : HeightGrid
    center : (3,) array
        Camera centre (working frame).
    directions : (n * th * tw, 3) array
        Unit ray directions, chip by chip, row-major inside each chip.
    shape : (n, th, tw)
    start : (n, th, tw) array, optional
        Ranges of nearly the same rays (a render of the same chips a fraction of a pixel
        away): Newton starts there instead of from a coarse march.

    Returns
    -------
    t : (n, th, tw) array, NaN where the ray misses
    ok : (n, th, tw) bool
    """
    n, th, tw = shape
    D = directions.reshape(n, th, tw, 3)
    if start is not None:
        t0, smooth, nearest = _smooth_start(start)
        return _converge(dem, center, D, t0, smooth, nearest)
    s = _COARSE_STRIDE
    rr = np.unique(np.r_[np.arange(0, th, s), th - 1])
    cc = np.unique(np.r_[np.arange(0, tw, s), tw - 1])
    Dc = D[:, rr][:, :, cc].reshape(-1, 3)
    tc, okc = ray_dem_distance(dem, np.broadcast_to(center, Dc.shape), Dc)
    tc = tc.reshape(n, len(rr), len(cc))
    # Interpolate the coarse ranges to every pixel (separable linear in row and column).
    ri = np.interp(np.arange(th), rr, np.arange(len(rr)))
    ci = np.interp(np.arange(tw), cc, np.arange(len(cc)))
    r0 = np.clip(np.floor(ri).astype(int), 0, max(len(rr) - 2, 0))
    c0 = np.clip(np.floor(ci).astype(int), 0, max(len(cc) - 2, 0))
    r1 = np.minimum(r0 + 1, len(rr) - 1)
    c1 = np.minimum(c0 + 1, len(cc) - 1)
    fr = (ri - r0)[None, :, None]
    fc = (ci - c0)[None, None, :]
    a = tc[:, r0][:, :, c0]
    b = tc[:, r0][:, :, c1]
    c = tc[:, r1][:, :, c0]
    d = tc[:, r1][:, :, c1]
    t0 = (a * (1 - fc) + b * fc) * (1 - fr) + (c * (1 - fc) + d * fc) * fr
    # A jump between neighbouring coarse ranges is an occlusion edge (or a miss): there
    # the interpolated start may sit on hidden ground, so those pixels are marched.
    # fmax/fmin skip NaN like nanmax/nanmin, without their warning where all four miss.
    hi = np.fmax(np.fmax(a, b), np.fmax(c, d))
    lo = np.fmin(np.fmin(a, b), np.fmin(c, d))
    finite = np.isfinite(a) & np.isfinite(b) & np.isfinite(c) & np.isfinite(d)
    with np.errstate(invalid="ignore"):
        smooth = finite & (hi - lo < 0.02 * lo)
    # lo, the nearest of the four corner ranges (NaN corners skipped), starts the march.
    return _converge(dem, center, D, t0, smooth, lo)


def _window3(a: NDArray[np.float64], op: np.ufunc) -> NDArray[np.float64]:
    """``op`` (np.maximum or np.minimum) over each pixel's 3 x 3 window in every slice of
    ``a`` (n, h, w), edges repeated: scipy.ndimage's maximum/minimum_filter of size (1, 3, 3),
    whose "reflect" border gives the same, without importing scipy.ndimage (~0.1 s)."""
    p = np.pad(a, ((0, 0), (1, 1), (1, 1)), mode="edge")
    h, w = a.shape[1:]
    out = p[:, 1 : h + 1, 1 : w + 1].copy()
    for dr in range(3):
        for dc in range(3):
            op(out, p[:, dr : dr + h, dc : dc + w], out=out)
    return out


def _smooth_start(
    start: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Start ranges, where they are trustworthy (finite, and no jump, an occlusion edge, to
    any 8-neighbour) and the nearest finite range among each pixel and its 8 neighbours
    (inf where there is none)."""
    finite = np.isfinite(start)
    hi = _window3(np.where(finite, start, -np.inf), np.maximum)
    lo = _window3(np.where(finite, start, np.inf), np.minimum)
    with np.errstate(invalid="ignore"):
        smooth = np.isfinite(hi) & np.isfinite(lo) & (hi - lo < 0.02 * lo)
    return start, smooth, lo


def _converge(
    dem: HeightGrid,
    center: NDArray[np.float64],
    D: NDArray[np.float64],
    t0: NDArray[np.float64],
    smooth: NDArray[np.bool_],
    nearest: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Newton from ``t0`` where ``smooth``; where it fails, or at an occlusion edge, a march
    that starts a little before ``nearest`` (the nearest range of the pixel's neighbours in
    the start: a ray between neighbouring rays meets nothing nearer than they do, short of
    a feature narrower than their spacing, a pixel in a re-render and the coarse stride in a
    first render, where the Newton start assumes as much); a full march from the camera
    where there is no such range or that march finds nothing."""
    n, th, tw = t0.shape
    t = np.full((n, th, tw), np.nan)
    ok = np.zeros((n, th, tw), dtype=bool)
    Df = D.reshape(-1, 3)
    sm = smooth.reshape(-1)
    if sm.any():
        tn, okn = _newton(dem, np.asarray(center, dtype=float), Df[sm], t0.reshape(-1)[sm])
        t.reshape(-1)[sm] = np.where(okn, tn, np.nan)
        ok.reshape(-1)[sm] = okn
    near = ~ok.reshape(-1) & np.isfinite(nearest.reshape(-1))
    if near.any():
        # 5 % of the range is more than the 2 % neighbour spread a smooth start allows.
        back = 0.95 * nearest.reshape(-1)[near]
        Dn = Df[near]
        tn, okn = ray_dem_distance(dem, center + Dn * back[:, None], Dn)
        t.reshape(-1)[near] = np.where(okn, back + tn, np.nan)
        ok.reshape(-1)[near] = okn
    rest = ~ok.reshape(-1)
    if rest.any():
        Dr = Df[rest]
        tr, okr = ray_dem_distance(dem, np.broadcast_to(center, Dr.shape), Dr)
        t.reshape(-1)[rest] = tr
        ok.reshape(-1)[rest] = okr
    return t, ok


def render_templates(
    scene: Scene,
    pose: Pose,
    camera: Camera,
    origins: NDArray[np.float64],
    size: tuple[int, int],
    *,
    antialias: bool = True,
    ranges: NDArray[np.float64] | None = None,
) -> Prediction:
    """Render ``n`` templates of the reference at photo positions through ``pose``.

    Parameters
    ----------
    scene : Scene
    pose : Pose
        Working-frame pose.
    camera : Camera
    origins : (n, 2) array
        Photo position (u, v) of each template's pixel (0, 0) (fractional allowed).
    size : (th, tw)
        Template size (photo pixels).
    antialias : bool
        Blur the ortho where it is finer than the photo.
    ranges : (n, th, tw) array, optional
        Ranges of a render of the same chips less than a pixel away (speeds up the ray
        casting; see :func:`cast_rays`).

    Returns
    -------
    Prediction
    """
    th, tw = size
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    n = len(origins)
    cc, rr = np.meshgrid(np.arange(tw, dtype=float), np.arange(th, dtype=float))
    uv = origins[:, None, None, :] + np.stack([cc, rr], axis=-1)[None]
    dirs = pixel_rays(pose, camera, uv.reshape(-1, 2))
    t, hit = cast_rays(scene.dem, pose.center, dirs, (n, th, tw), start=ranges)
    P = pose.center + dirs.reshape(n, th, tw, 3) * t[..., None]
    px = np.where(hit, P[..., 0], np.nan)
    py = np.where(hit, P[..., 1], np.nan)
    templates = np.zeros((n, th, tw), np.float32)
    masks = np.zeros((n, th, tw), bool)
    scale = _local_scale(scene.ortho.gridmap, px, py)
    # Antialiasing blur per chip, quantised to quarter pixels; only the ortho crop under each
    # chip is blurred (whole-window copies per level cost GBs on a fine ortho).
    sig = 0.5 * np.sqrt(np.maximum(np.nan_to_num(scale) ** 2 - 1.0, 0.0))
    level = np.where(antialias & (sig > 0.3), np.round(sig * 4.0) / 4.0, 0.0)
    for lv in np.unique(level):
        sel = np.nonzero(level == lv)[0]
        vals, vok = scene.ortho.sample_blurred(float(lv), px[sel], py[sel])
        m = hit[sel] & np.isfinite(vals) & (np.nan_to_num(vok) > 0.999)
        templates[sel] = np.where(m, vals, 0.0).astype(np.float32)
        masks[sel] = m
    # The ground point of the template centre: its own ray, cast in full (it may fall
    # between pixels of an even-sized template).
    centre = origins + np.array([(tw - 1) / 2.0, (th - 1) / 2.0])
    dc = pixel_rays(pose, camera, centre)
    tcen, okc = ray_dem_distance(scene.dem, np.broadcast_to(pose.center, dc.shape), dc)
    ground = np.where(okc[:, None], pose.center + dc * tcen[:, None], np.nan)
    return Prediction(templates, masks, origins, ground, np.where(hit, t, np.nan), scale)


def _local_scale(
    gridmap: GridMap, px: NDArray[np.float64], py: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Ortho pixels per photo pixel at each template's centre (sqrt |det| of the local
    Jacobian, from the ground points of the centre pixel's neighbours); (n,)."""
    n, th, tw = px.shape
    ci, ri = (tw - 1) // 2, (th - 1) // 2
    j0, j1 = max(ci - 1, 0), min(ci + 1, tw - 1)
    k0, k1 = max(ri - 1, 0), min(ri + 1, th - 1)
    rows = np.array([ri, ri, k0, k1])
    cols = np.array([j0, j1, ci, ci])
    orow, ocol = gridmap(px[:, rows, cols], py[:, rows, cols])
    du_c = (ocol[:, 1] - ocol[:, 0]) / (j1 - j0)
    du_r = (orow[:, 1] - orow[:, 0]) / (j1 - j0)
    dv_c = (ocol[:, 3] - ocol[:, 2]) / (k1 - k0)
    dv_r = (orow[:, 3] - orow[:, 2]) / (k1 - k0)
    return np.asarray(np.sqrt(np.abs(du_c * dv_r - du_r * dv_c)), dtype=float)
