"""A deterministic procedural sample scene: DEM, orthophoto, camera, three photos with truth.

Nothing comes from real data. The scene is a meandering river valley between ridged hills in
WGS 84 / UTM 34S (EPSG:32734) around x = 330000..333000, y = 6227000..6230000: fields with
different crop textures on the valley floor, roads, a river with riparian trees, a village,
tree clumps and scrub on the slopes, all modulated by fractal noise and hill shading so that
normalized cross-correlation has texture everywhere and nothing repeats.

Run ``python -m georeg.sample_scene OUT_DIR`` to (re)generate; the output is byte-for-byte
deterministic for a given seed and library versions (numpy, OpenCV, GDAL).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from affine import Affine
from numpy.typing import NDArray

from .camera import Camera, Pose
from .formats import write_json
from .geo.crs import crs_to_dict, parse_crs
from .geo.raster import read_dem, read_ortho, write_geotiff
from .synth import pose_to_dict, render_photo, write_image

__all__ = ["make_sample_scene", "SCENE_CRS"]

SCENE_CRS = "EPSG:32734"
_X0 = 330000.0  # west edge
_Y1 = 6230000.0  # north edge

# (name, heading, pitch, roll, height above the aim point (m, full scale), offset of the aim
# point from the scene centre (fraction of the extent), radiometry)
_PHOTOS: list[tuple[str, float, float, float, float, tuple[float, float], dict[str, Any]]] = [
    (
        "nadir",
        15.0,
        0.0,
        1.0,
        1800.0,
        (0.0, 0.0),
        {"noise_std": 2.0, "blur_sigma": 0.5, "gain": 1.0, "gamma": 1.0, "vignetting": 0.3},
    ),
    (
        "oblique30",
        60.0,
        30.0,
        -2.0,
        1000.0,
        (0.05, -0.05),
        {"noise_std": 2.5, "blur_sigma": 0.6, "gain": 1.1, "gamma": 0.9, "vignetting": 0.4},
    ),
    (
        "oblique45",
        200.0,
        45.0,
        1.5,
        800.0,
        (-0.05, 0.05),
        {"noise_std": 2.5, "blur_sigma": 0.7, "gain": 0.95, "gamma": 1.1, "vignetting": 0.4},
    ),
]


# ---------------------------------------------------------------------------------------------
# Noise
# ---------------------------------------------------------------------------------------------
def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cells: float) -> NDArray:
    """Band-limited noise (zero mean, unit-ish std) with features ``cells`` pixels across."""
    h, w = shape
    gh = max(2, int(math.ceil(h / cells)) + 3)
    gw = max(2, int(math.ceil(w / cells)) + 3)
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    # Upsample the coarse lattice by bicubic interpolation at an exact scale (no edge stretch).
    sx = (gw - 3) / w
    sy = (gh - 3) / h
    xs = (np.arange(w, dtype=np.float32) + 0.5) * sx + 1.0
    ys = (np.arange(h, dtype=np.float32) + 0.5) * sy + 1.0
    mx, my = np.meshgrid(xs, ys)
    return cv2.remap(g, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _fbm(
    rng: np.random.Generator, shape: tuple[int, int], cells: float, octaves: int, gain: float = 0.5
) -> NDArray:
    out = np.zeros(shape, np.float32)
    amp, c, total = 1.0, cells, 0.0
    for _ in range(octaves):
        if c < 1.5:
            break
        out += amp * _smooth_noise(rng, shape, c)
        total += amp
        amp *= gain
        c /= 2.0
    return out / total


def _ridged(
    rng: np.random.Generator, shape: tuple[int, int], cells: float, octaves: int
) -> NDArray:
    out = np.zeros(shape, np.float32)
    amp, c = 1.0, cells
    for _ in range(octaves):
        if c < 1.5:
            break
        n = 1.0 - np.abs(_smooth_noise(rng, shape, c))
        out += amp * n * n
        amp *= 0.5
        c /= 2.0
    return out


# ---------------------------------------------------------------------------------------------
# Terrain and land cover (all in map metres relative to the north-west corner)
# ---------------------------------------------------------------------------------------------
class _Layout:
    """Scene-wide geometry shared by the DEM and the ortho (valley line, roads, village)."""

    def __init__(self, rng: np.random.Generator, extent: float) -> None:
        self.extent = extent
        self.s = extent / 3000.0
        e = extent
        self.valley_y0 = e * rng.uniform(0.45, 0.55)  # distance south of the north edge
        self.mean_amp = e * rng.uniform(0.06, 0.09)
        self.mean_len = e * rng.uniform(0.45, 0.6)
        self.mean_phase = rng.uniform(0, 2 * np.pi)
        self.mean_amp2 = e * rng.uniform(0.02, 0.04)
        self.mean_phase2 = rng.uniform(0, 2 * np.pi)
        self.field_angle = rng.uniform(10, 35)
        self.village = (e * rng.uniform(0.3, 0.7), 0.0)  # x; y set on the road

    def valley_center(self, x: NDArray) -> NDArray:
        """Southing (m below the north edge) of the valley/river line at easting offset x."""
        return (
            self.valley_y0
            + self.mean_amp * np.sin(2 * np.pi * x / self.mean_len + self.mean_phase)
            + self.mean_amp2 * np.sin(2 * np.pi * x / (0.37 * self.extent) + self.mean_phase2)
        )


def _dem(rng: np.random.Generator, lay: _Layout, res: float) -> NDArray[np.float32]:
    n = int(round(lay.extent / res))
    s = lay.s
    x = (np.arange(n) + 0.5) * res
    yy = (np.arange(n)[:, None] + 0.5) * res
    d = np.abs(yy - lay.valley_center(x)[None, :])
    valley = 1.0 - np.exp(-((d / (lay.extent * 0.2)) ** 2))
    shape = (n, n)
    ridged = _ridged(rng, shape, n / 3.0, 6)
    broad = _fbm(rng, shape, n / 2.0, 5)
    fine = _fbm(rng, shape, n / 12.0, 4)
    floor = np.exp(-((d / (lay.extent * 0.06)) ** 2))  # flat valley floor for fields
    z = (
        180.0
        + s
        * (
            150.0 * valley
            + 70.0 * ridged * (0.3 + valley)
            + 40.0 * broad
            + 6.0 * fine * (1.0 - 0.8 * floor)
        )
        # Gentle down-valley gradient so the river has a direction.
        + s * 20.0 * (x[None, :] / lay.extent)
    )
    # Normalize the relief (noise octaves vary by seed) to 250-380 m at full size.
    relief = s * float(rng.uniform(250.0, 380.0))
    z = 180.0 + (z - z.min()) * (relief / float(np.ptp(z)))
    return np.round(z.astype(np.float64), 2).astype(np.float32)


def _hillshade(z: NDArray[np.float32], res: float, az: float = 315.0, alt: float = 45.0) -> NDArray:
    gy, gx = np.gradient(z.astype(np.float64), res)
    # Rows grow southward: dz/dnorth = -gy.
    slope = np.arctan(np.hypot(gx, gy))
    aspect = np.arctan2(-gx, gy)  # direction of steepest descent, from north, clockwise
    a = np.radians(az)
    e = np.radians(alt)
    hs = np.sin(e) * np.cos(slope) + np.cos(e) * np.sin(slope) * np.cos(a - aspect - np.pi)
    return np.clip(hs, 0.0, 1.0)


@dataclass(frozen=True)
class _Grid:
    """The ortho's pixel grid, in map metres from the north-west corner."""

    e: float  # scene extent (m)
    s: float  # scene scale (extent / 3000 m)
    n: int  # pixels a side
    res: float  # pixel size (m)
    x: NDArray  # (n,) float32 pixel-centre offsets east
    y: NDArray  # (n, 1) float32 pixel-centre offsets south

    @property
    def shape(self) -> tuple[int, int]:
        """(n, n)."""
        return (self.n, self.n)

    @property
    def px(self) -> float:
        """Pixels per metre."""
        return 1.0 / self.res

    def pts(self, xy: Any) -> NDArray:
        """Map metres -> cv2 fixed-point pixel coordinates (shift :data:`_SHIFT`), (k, 1, 2)."""
        k = float(1 << _SHIFT) * self.px
        return np.round(np.asarray(xy) * k).astype(np.int32).reshape(-1, 1, 2)


#: Sub-pixel bits of the cv2 drawing calls (antialiased vector features).
_SHIFT = 4
#: Main road's offset south of the river (m at full scale); the village lines it.
_ROAD_OFF = 160.0


def _field_parcels(
    rng: np.random.Generator, g: _Grid, field_angle: float
) -> tuple[NDArray[np.int32], NDArray[np.float32], int]:
    """Field parcels in a rotated frame: strips of random width, cut into random lengths.

    Returns each pixel's parcel id, its distance to the parcel's edge (m) and the id count.
    """
    s, x, y, shape = g.s, g.x, g.y, g.shape
    ang = np.radians(field_angle)
    p = x * np.cos(ang) + y * np.sin(ang)
    q = -x * np.sin(ang) + y * np.cos(ang)
    pmin, pmax = float(p.min()), float(p.max())
    qmin, qmax = float(q.min()), float(q.max())
    pb = [pmin - 1.0]
    while pb[-1] < pmax:
        pb.append(pb[-1] + rng.uniform(50, 180) * s)
    strip = np.clip(np.searchsorted(np.asarray(pb), p) - 1, 0, len(pb) - 2)
    nstrip = len(pb) - 1
    maxf = int((qmax - qmin) / (60 * s)) + 3
    qbs = np.full((nstrip, maxf + 1), np.inf)
    for i in range(nstrip):
        b = [qmin - 1.0 - rng.uniform(0, 200) * s]
        while b[-1] < qmax and len(b) <= maxf:
            b.append(b[-1] + rng.uniform(70, 260) * s)
        qbs[i, : len(b)] = b
    field = np.zeros(shape, np.int32)
    dist_edge = np.full(shape, 1e9, np.float32)
    for i in range(nstrip):
        m = strip == i
        if not m.any():
            continue
        qb = qbs[i][np.isfinite(qbs[i])]
        j = np.clip(np.searchsorted(qb, q[m]) - 1, 0, len(qb) - 2)
        field[m] = i * (maxf + 1) + j
        de = np.minimum(q[m] - qb[j], qb[j + 1] - q[m])
        de = np.minimum(de, np.minimum(p[m] - pb[i], pb[i + 1] - p[m]))
        dist_edge[m] = de
    return field, dist_edge, nstrip * (maxf + 1)


def _field_colour(
    rng: np.random.Generator,
    g: _Grid,
    field: NDArray[np.int32],
    dist_edge: NDArray[np.float32],
    nf: int,
) -> NDArray:
    """RGB of the fields: each parcel a crop (rows, pasture, ploughed, orchard), hue and
    brightness of its own, darkened by hedges along the parcel edges."""
    s, x, y, shape, px = g.s, g.x, g.y, g.shape, g.px
    ftype = rng.integers(0, 4, nf)  # 0 rows, 1 pasture, 2 ploughed, 3 orchard
    fang = rng.uniform(0, np.pi, nf)
    fper = rng.uniform(2.5, 9.0, nf) * max(s, 0.35)
    fbright = rng.uniform(0.35, 0.85, nf)
    fhue = rng.integers(0, 4, nf)
    fa = fang[field]
    u = (x * np.cos(fa) + y * np.sin(fa)).astype(np.float32)
    v = (-x * np.sin(fa) + y * np.cos(fa)).astype(np.float32)
    per = fper[field].astype(np.float32)
    ft = ftype[field]
    rows = 0.5 + 0.5 * np.sin(2 * np.pi * u / per)
    ploughed = 0.5 + 0.5 * np.sin(2 * np.pi * u / (0.45 * per)) * (0.6 + 0.4 * rows)
    orchard = (np.sin(np.pi * u / per) ** 2) * (np.sin(np.pi * v / per) ** 2)
    blotch = 0.5 + 0.5 * _fbm(rng, shape, 60 * px * s, 5)
    field_tex = np.select(
        [ft == 0, ft == 1, ft == 2, ft == 3],
        [0.55 + 0.45 * rows, blotch, ploughed, 1.0 - 0.8 * orchard],
    ).astype(np.float32)
    grain = _fbm(rng, shape, 5 * px * s + 2, 3)
    field_tex = 0.55 * field_tex + 0.3 * blotch + 0.15 * (0.5 + 0.5 * grain)
    hedge = np.clip(1.0 - dist_edge / (2.0 * max(s, 0.5)), 0.0, 1.0)

    palette_field = np.array(
        [[150, 160, 80], [190, 170, 110], [120, 140, 70], [160, 120, 80]], np.float32
    )
    base_field = palette_field[fhue[field]] * (0.6 + 0.6 * fbright[field])[..., None]
    tex_field = base_field * (0.7 + 0.5 * field_tex)[..., None]
    return tex_field * (1.0 - 0.55 * hedge)[..., None]


def _slope_colours(rng: np.random.Generator, g: _Grid) -> tuple[NDArray, NDArray]:
    """RGB of scrub / fynbos (multi-scale noise, olive to grey-green) and of rock (grey,
    crisp fine noise), sharing their noise."""
    s, shape, px = g.s, g.shape, g.px
    fine = _fbm(rng, shape, 6 * px * s + 2, 3)
    mid = _fbm(rng, shape, 40 * px * s, 4)
    scrub_l = np.clip(0.62 + 0.28 * mid + 0.22 * fine, 0.05, 1.3)
    tex_scrub = np.stack([125 * scrub_l, 130 * scrub_l, 95 * scrub_l], -1)
    rock_l = np.clip(0.75 + 0.2 * mid + 0.25 * fine, 0.05, 1.3)
    tex_rock = np.stack([165 * rock_l, 160 * rock_l, 150 * rock_l], -1)
    return tex_scrub, tex_rock


def _draw_roads(
    rng: np.random.Generator, canvas: NDArray[np.uint8], lay: _Layout, g: _Grid
) -> None:
    """The river, the main road along it, and crossing roads and farm tracks."""
    e, s, px, pts, sh = g.e, g.s, g.px, g.pts, _SHIFT
    xs = np.linspace(-50 * s, e + 50 * s, 400)
    river = np.stack([xs, lay.valley_center(xs)], -1)
    cv2.polylines(
        canvas, [pts(river)], False, (60, 85, 80), max(2, int(14 * s * px)), cv2.LINE_AA, sh
    )
    cv2.polylines(
        canvas, [pts(river)], False, (40, 60, 70), max(1, int(8 * s * px)), cv2.LINE_AA, sh
    )
    road_off = _ROAD_OFF * s
    road = np.stack([xs, lay.valley_center(xs) + road_off + 30 * s * np.sin(xs / (210 * s))], -1)
    cv2.polylines(
        canvas, [pts(road)], False, (190, 185, 175), max(2, int(7 * s * px)), cv2.LINE_AA, sh
    )
    # Crossing roads and farm tracks (straight with a bend).
    for _ in range(4):
        x0 = rng.uniform(0.1, 0.9) * e
        bend = rng.uniform(-0.15, 0.15) * e
        track = np.array([[x0, -20 * s], [x0 + bend, 0.5 * e], [x0 + 0.4 * bend, e + 20 * s]])
        width = rng.choice([3.0, 4.0, 6.0]) * s
        colour = (170, 160, 140) if width < 5 * s else (185, 180, 170)
        cv2.polylines(canvas, [pts(track)], False, colour, max(1, int(width * px)), cv2.LINE_AA, sh)


def _draw_trees(
    rng: np.random.Generator, canvas: NDArray[np.uint8], lay: _Layout, g: _Grid
) -> None:
    """Clumps of trees on the slopes and along the river, each tree a shadow then a crown."""
    e, s, pts, sh = g.e, g.s, g.pts, _SHIFT
    k = float(1 << sh) * g.px
    sun = np.array([0.6, 0.4]) * s  # shadow offset direction (m per m of radius)
    centres = []
    for _ in range(160):
        centres.append((rng.uniform(0, e), rng.uniform(0, e), rng.integers(8, 50)))
    for _ in range(60):
        xr = rng.uniform(0, e)
        centres.append(
            (
                xr,
                float(lay.valley_center(np.array([xr]))[0]) + rng.normal(0, 15 * s),
                rng.integers(5, 20),
            )
        )
    for cx, cy, cnt in centres:
        spread = rng.uniform(10, 45) * s
        tx = cx + rng.normal(0, spread, cnt)
        ty = cy + rng.normal(0, spread, cnt)
        rad = rng.uniform(1.8, 5.0, cnt) * max(s, 0.5)
        tone = rng.uniform(0.6, 1.1, cnt)
        for a, b, r, t in zip(tx, ty, rad, tone, strict=True):
            c = pts([[a + sun[0] * r, b + sun[1] * r]])[0, 0]
            cv2.circle(
                canvas, (int(c[0]), int(c[1])), int(r * k), (35, 40, 30), -1, cv2.LINE_AA, sh
            )
            c = pts([[a, b]])[0, 0]
            cv2.circle(
                canvas,
                (int(c[0]), int(c[1])),
                int(r * k),
                (int(45 * t), int(75 * t), int(40 * t)),
                -1,
                cv2.LINE_AA,
                sh,
            )


def _draw_village(
    rng: np.random.Generator, canvas: NDArray[np.uint8], lay: _Layout, g: _Grid
) -> None:
    """Blocks of houses along the main road, each a shadow, a roof and a shaded roof half."""
    s, pts, sh = g.s, g.pts, _SHIFT
    vx = lay.village[0]
    vy = float(lay.valley_center(np.array([vx]))[0]) + _ROAD_OFF * s
    for _ in range(70):
        bx = vx + rng.normal(0, 90 * s)
        by = vy + rng.choice([-1, 1]) * rng.uniform(12, 60) * s + rng.normal(0, 10 * s)
        bw, bl = rng.uniform(8, 16) * s, rng.uniform(10, 26) * s
        ba = np.radians(lay.field_angle + rng.choice([0.0, 90.0]) + rng.normal(0, 4))
        ca, sa = math.cos(ba), math.sin(ba)
        corners = np.array([[-bl, -bw], [bl, -bw], [bl, bw], [-bl, bw]]) / 2
        rc = corners @ np.array([[ca, sa], [-sa, ca]]) + [bx, by]
        cv2.fillPoly(canvas, [pts(rc + [3.0 * s, 2.5 * s])], (50, 50, 50), cv2.LINE_AA, sh)
        roof = [(150, 70, 55), (200, 200, 195), (120, 120, 125), (170, 100, 70)]
        col = roof[int(rng.integers(0, len(roof)))]
        cv2.fillPoly(canvas, [pts(rc)], col, cv2.LINE_AA, sh)
        # Ridge line: a roof has two shaded halves.
        half = np.array([[-bl, -bw], [bl, -bw], [bl, 0], [-bl, 0]]) / 2
        hc = half @ np.array([[ca, sa], [-sa, ca]]) + [bx, by]
        cv2.fillPoly(canvas, [pts(hc)], tuple(int(0.8 * cc) for cc in col), cv2.LINE_AA, sh)


def _ortho(
    rng: np.random.Generator, lay: _Layout, z: NDArray[np.float32], dem_res: float, res: float
) -> NDArray[np.uint8]:
    e = lay.extent
    s = lay.s
    n = int(round(e / res))
    x = (np.arange(n, dtype=np.float32) + 0.5) * res
    y = (np.arange(n, dtype=np.float32)[:, None] + 0.5) * res
    g = _Grid(e, s, n, res, x, y)
    shape, px = g.shape, g.px
    vc = lay.valley_center(x)[None, :]
    d = np.abs(y - vc)  # distance from the river line (m, along northing)

    # Hill shading and slope from the DEM, resampled to the ortho grid.
    zi = cv2.resize(z, shape[::-1], interpolation=cv2.INTER_LINEAR)
    shade = cv2.resize(
        _hillshade(z, dem_res).astype(np.float32), shape[::-1], interpolation=cv2.INTER_LINEAR
    )

    # Land-cover weights: fields on the valley floor, scrub on slopes, rock on high ground.
    wobble = 120.0 * s * _fbm(rng, shape, 300 * px * s, 3)
    floor_w = np.clip(1.0 - (d + wobble - 380.0 * s) / (120.0 * s), 0.0, 1.0)
    high = np.clip((zi - np.percentile(zi, 80)) / (40.0 * s), 0.0, 1.0)

    field, dist_edge, nf = _field_parcels(rng, g, lay.field_angle)
    tex_field = _field_colour(rng, g, field, dist_edge, nf)
    tex_scrub, tex_rock = _slope_colours(rng, g)

    img = tex_scrub * (1 - floor_w)[..., None] + tex_field * floor_w[..., None]
    img = img * (1 - high)[..., None] + tex_rock * high[..., None]
    img = img.astype(np.float32)

    # Vector features drawn with sub-pixel antialiasing.
    canvas = np.clip(img, 0, 255).astype(np.uint8)
    _draw_roads(rng, canvas, lay, g)
    _draw_trees(rng, canvas, lay, g)
    _draw_village(rng, canvas, lay, g)

    out = canvas.astype(np.float32)
    out *= (0.55 + 0.55 * shade)[..., None]
    out += rng.normal(0.0, 3.0, out.shape).astype(np.float32)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Scene
# ---------------------------------------------------------------------------------------------
def make_sample_scene(
    out_dir: str | Path,
    seed: int = 0,
    *,
    extent_m: float = 3000.0,
    ortho_res: float = 1.0,
    dem_res: float = 5.0,
    photo_size: tuple[int, int] = (1500, 1000),
) -> dict[str, Any]:
    """Write the sample scene into ``out_dir``.

    Files: ``ortho.tif`` (RGB uint8, JPEG-in-TIFF), ``dem.tif`` (float32, deflate),
    ``camera.json``, and for each of ``nadir``, ``oblique30``, ``oblique45``: ``NAME.jpg``,
    ``NAME.truth.json`` and ``NAME.approx.json`` (a prior off by 50-100 m and 3-5 degrees).

    Parameters
    ----------
    out_dir : directory (created)
    seed : int
        Everything random derives from it.
    extent_m, ortho_res, dem_res : scene size (square, metres) and pixel sizes (metres)
    photo_size : (width, height) of the photos; the field of view stays that of the default
        camera (an UltraCam-like 1500 x 1000 px, f = 1451 px: 54.6 x 38.0 degrees).

    Returns
    -------
    dict
        Paths of everything written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    lay = _Layout(rng, float(extent_m))
    crs = parse_crs(SCENE_CRS)
    y_top = _Y1 - 3000.0 + extent_m  # keep the south edge fixed when the scene is scaled

    z = _dem(rng, lay, dem_res)
    dem_path = out / "dem.tif"
    write_geotiff(dem_path, z, Affine(dem_res, 0, _X0, 0, -dem_res, y_top), crs)
    rgb = _ortho(rng, lay, z, dem_res, ortho_res)
    ortho_path = out / "ortho.tif"
    write_geotiff(
        ortho_path,
        rgb.transpose(2, 0, 1),
        Affine(ortho_res, 0, _X0, 0, -ortho_res, y_top),
        crs,
        compress="jpeg",
        photometric="YCBCR",
        jpeg_quality=88,
    )

    w, h = int(photo_size[0]), int(photo_size[1])
    f = 1451.0 * w / 1500.0
    camera = Camera(f, size=(w, h), distortion={"k1": -0.005, "k2": 0.001})
    cam_path = out / "camera.json"
    write_json(cam_path, camera.to_dict())

    # Render from the files as written (the JPEG-compressed ortho), so truth matches the disk.
    dem = read_dem(dem_path)
    ortho = read_ortho(ortho_path)
    written: dict[str, Any] = {"dem": dem_path, "ortho": ortho_path, "camera": cam_path}
    s = lay.s
    for k, (name, head, pitch, roll, agl, off, radio) in enumerate(_PHOTOS):
        ax = _X0 + extent_m * (0.5 + off[0])
        ay = y_top - extent_m * (0.5 - off[1])
        az, _ = dem.sample(ax, ay)
        dist = agl * s * math.tan(math.radians(pitch))
        hr = math.radians(head)
        center = np.array([ax - dist * math.sin(hr), ay - dist * math.cos(hr), float(az) + agl * s])
        pose = Pose.from_heading_pitch_roll(center, head, pitch, roll)
        photo_seed = seed * 1000 + k
        image, valid = render_photo(ortho, dem, camera, pose, seed=photo_seed, colour=True, **radio)
        photo = out / f"{name}.jpg"
        write_image(photo, image, jpeg_quality=92)
        truth = {
            "photo": photo.name,
            "camera": camera.to_dict(),
            "pose": pose_to_dict(pose),
            "crs": crs_to_dict(crs),
            "ortho": ortho_path.name,
            "dem": dem_path.name,
            "options": {**radio, "colour": True},
            "seed": photo_seed,
            "valid_fraction": round(float(valid.mean()), 6),
        }
        tpath = out / f"{name}.truth.json"
        write_json(tpath, truth)
        # The prior: 50-100 m horizontally in a random direction, 20-40 m vertically,
        # 3-5 degrees on each angle with random signs.
        arng = np.random.default_rng([seed, k, 7])
        dxy = arng.uniform(50, 100)
        th = arng.uniform(0, 2 * np.pi)
        dz = arng.uniform(20, 40) * arng.choice([-1, 1])
        dang = arng.uniform(3, 5, 3) * arng.choice([-1, 1], 3)
        approx = {
            "crs": SCENE_CRS,
            "x": round(float(center[0] + dxy * math.cos(th)), 2),
            "y": round(float(center[1] + dxy * math.sin(th)), 2),
            "z": round(float(center[2] + dz), 2),
            "heading": round(float((head + dang[0]) % 360.0), 3),
            "pitch": round(float(pitch + dang[1]), 3),
            "roll": round(float(roll + dang[2]), 3),
            "sigma_xy_m": 100.0,
            "sigma_z_m": 50.0,
            "sigma_angle_deg": 5.0,
        }
        apath = out / f"{name}.approx.json"
        write_json(apath, approx)
        written[name] = {"photo": photo, "truth": tpath, "approx": apath}
    return written


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (1, 2):
        print("usage: python -m georeg.sample_scene OUT_DIR [SEED]", file=sys.stderr)
        return 2
    seed = int(args[1]) if len(args) == 2 else 0
    written = make_sample_scene(args[0], seed=seed)
    print(
        json.dumps(
            {
                k: str(v) if isinstance(v, Path) else {kk: str(vv) for kk, vv in v.items()}
                for k, v in written.items()
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
