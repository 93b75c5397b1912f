"""Accuracy cases on real geodata, shared by ``tests/test_accuracy_real.py`` and
``bench/bench_accuracy.py``.

Every case carries a photo, a ``georeg.Camera``, reference ortho and DEM paths, an approximate
pose (the truth perturbed by a seeded offset), the true pose and the photo's GSD. Truth never
comes from georeg:

* **renders** (Swellendam NGI orthos + SRTM; Zion Landsat green band + SRTM): the photo is
  rendered by :mod:`independent_render` from the truth, so the reference *is* the truth
  (``ortho_sigma_m = dem_sigma_m = 0``);
* **leave-one-out** (Orthority's NGI frames and ODM drone frames): the truth is the
  aerotriangulated / SfM exterior orientation, and the reference ortho is a mosaic of the
  *other* frames made by :func:`independent_render.orthorectify` with their EO. The mosaic
  inherits the EO and DEM errors of those frames, so the reference accuracy is not zero: it
  is measured against the truth by :func:`reference_error` (see :data:`REFERENCE_PATCH_PX`).

The data (``../shared/data``) are test-only by licence: everything derived from them is written
to temporary directories and never committed.
"""

from __future__ import annotations

import csv
import dataclasses
import inspect
import json
import math
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import independent_render as ir
import numpy as np
import rasterio
from numpy.typing import NDArray
from pyproj import CRS, Transformer

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SWELLENDAM = DATA / "swellendam_ngi_ortho_srtm"
ZION = DATA / "zion_landsat8_srtm"
ORTHORITY = DATA / "orthority_aerial_frames_eo"

# Reference accuracy (1 sigma) of the leave-one-out mosaics: measured, not assumed. A match
# pairs a photo pixel with the DEM point on its ray (at the true pose, a point of the true
# ray whatever the DEM's error), so against this truth the reference errs only by where the
# mosaic's texture lies: the displacement, on the ground, between the held-out frame's own
# ortho (its truth EO, the same DEM and grid) and the mosaic of the others. It holds the other
# frames' EO errors and every DEM error as seen from the two views; the DEM enters no other
# way, so dem_sigma_m is 0 (as for the renders). :func:`reference_error` measures the field by
# phase correlation (OpenCV) of the two orthos' patches: its rms per axis is ortho_sigma_m and
# the share of its variance in the per-frame mean shift is frame_correlation.
#: Side of the patches (reference cells) of the displacement measurement.
REFERENCE_PATCH_PX = 48


def have(*paths: Path) -> bool:
    """True when every path exists."""
    return all(p.exists() for p in paths)


def swellendam_available() -> bool:
    return have(SWELLENDAM / "3420B_2010_328_RGB_LATLNG.tif", SWELLENDAM / "srtm_41_19.tif")


def zion_available() -> bool:
    return have(ZION / "landsat_b3.tif", ZION / "landsat_b4.tif", ZION / "srtm.tif")


def ngi_available() -> bool:
    return have(ORTHORITY / "io" / "ngi_xyz_opk.csv", ORTHORITY / "ngi" / "dem.tif")


def odm_available() -> bool:
    return have(ORTHORITY / "io" / "odm_xyz_opk.csv", ORTHORITY / "odm" / "odm_dem" / "dsm.tif")


# -- cases ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TruePose:
    """Camera centre (m) and attitude (deg, grid north of ``crs``)."""

    crs: CRS
    x: float
    y: float
    z: float
    heading: float
    pitch: float
    roll: float


@dataclass
class AccuracyCase:
    """One photo to solve, with its truth.

    Attributes
    ----------
    suite, name : str
    photo : (h, w) float32
        Grey photo.
    camera : georeg.Camera
    ortho_path, dem_path : Path
    dem_nodata : float or None
        Extra DEM nodata value to pass to georegister.
    approx : georeg.pipeline.ApproxPose
    truth : TruePose
    gsd_m : float
        Ground sample distance at the image centre (range / focal length), metres.
    ortho_sigma_m, dem_sigma_m : float
        Reference accuracy (1 sigma, m): 0 for renders.
    seed : int
    frame_correlation : float
        Share of the reference's error variance common to the photo's footprint.
    info : dict
        Free-form details (GSD, pitch, photometric parameters...).
    """

    suite: str
    name: str
    photo: NDArray[np.float32]
    camera: Any
    ortho_path: Path
    dem_path: Path
    dem_nodata: float | None
    approx: Any
    truth: TruePose
    gsd_m: float
    ortho_sigma_m: float
    dem_sigma_m: float
    seed: int
    info: dict[str, Any] = field(default_factory=dict)
    frame_correlation: float = 0.5


def _perturb(
    truth: TruePose,
    rng: np.random.Generator,
    xy_m: tuple[float, float] = (30.0, 60.0),
    z_m: tuple[float, float] = (10.0, 20.0),
    ang_deg: tuple[float, float] = (2.0, 3.0),
    sigmas: tuple[float, float, float] = (30.0, 10.0, 1.5),
) -> Any:
    """The approximate pose: the truth moved by a seeded offset (sizes drawn uniformly in
    the ranges, random direction and signs); ``sigmas`` (xy m, z m, deg) put the offsets
    within about 2 sigma."""
    from georeg.pipeline import ApproxPose

    az = rng.uniform(0, 2 * math.pi)
    r = rng.uniform(*xy_m)
    dz = rng.uniform(*z_m) * rng.choice([-1.0, 1.0])
    dh, dp, dr = (rng.uniform(*ang_deg) * rng.choice([-1.0, 1.0]) for _ in range(3))
    return ApproxPose(
        truth.crs,
        truth.x + r * math.cos(az),
        truth.y + r * math.sin(az),
        truth.z + dz,
        truth.heading + dh,
        truth.pitch + dp,
        truth.roll + dr,
        sigma_xy_m=sigmas[0],
        sigma_z_m=sigmas[1],
        sigma_angle_deg=sigmas[2],
    )


def _photometric(variant: str, rng: np.random.Generator) -> ir.Photometric:
    """Seeded photometric changes: "mild" or "strong"."""
    if variant == "mild":
        return ir.Photometric(
            gain=rng.uniform(0.9, 1.1),
            offset=rng.uniform(-5, 5),
            gamma=rng.uniform(0.9, 1.1),
            blur_sigma_px=rng.uniform(0.3, 0.6),
            noise_sigma=rng.uniform(1.0, 2.0),
        )
    return ir.Photometric(
        gain=rng.uniform(0.7, 1.3),
        offset=rng.uniform(-15, 15),
        gamma=rng.uniform(0.7, 1.4),
        blur_sigma_px=rng.uniform(0.5, 1.0),
        noise_sigma=rng.uniform(3.0, 5.0),
        vignetting=rng.uniform(0.2, 0.35),
    )


def _scaled(p: ir.Photometric, dn_scale: float) -> ir.Photometric:
    """The same changes for an image whose DN range is ``dn_scale`` times an 8-bit one."""
    return ir.Photometric(
        gain=p.gain,
        offset=p.offset * dn_scale,
        gamma=p.gamma,
        blur_sigma_px=p.blur_sigma_px,
        noise_sigma=p.noise_sigma * dn_scale,
        vignetting=p.vignetting,
    )


def _fill_invalid(img: NDArray[np.float32], valid: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Pixels the reference does not cover get the mean of the others (a flat area)."""
    out = img.copy()
    out[~valid] = float(img[valid].mean())
    return out


# Lazily loaded rasters (reading a 3039 x 1098 RGBA ortho takes ~0.5 s).
_CACHE: dict[tuple[Any, ...], Any] = {}


def _ortho(path: Path, band: Any = "rgb") -> ir.Ortho:
    key = ("ortho", str(path), str(band))
    if key not in _CACHE:
        _CACHE[key] = ir.Ortho(path, band)
    return _CACHE[key]


def _dem(path: Path, extra_nodata: float | None = None) -> ir.Dem:
    key = ("dem", str(path), extra_nodata)
    if key not in _CACHE:
        _CACHE[key] = ir.Dem(path, extra_nodata)
    return _CACHE[key]


def _render_case(
    suite: str,
    name: str,
    ortho: ir.Ortho,
    dem: ir.Dem,
    dem_path: Path,
    dem_nodata: float | None,
    ref_path: Path,
    world: CRS,
    camera: Any,
    ground_xy: tuple[float, float],
    hpr: tuple[float, float, float],
    gsd: float,
    photometric: ir.Photometric,
    seed: int,
    rng: np.random.Generator,
    min_valid: float,
    info: dict[str, Any],
) -> AccuracyCase:
    """Place the camera so that its central ray meets the ground at ``ground_xy`` at a
    range of ``gsd * f``, render, and wrap the result as a case."""
    pc = ir.PinholeCamera.from_camera(camera)
    R = ir.world_to_camera_hpr(*hpr)
    terrain = ir.Terrain(dem, world)
    gz = float(terrain.height(np.array([ground_xy[0]]), np.array([ground_xy[1]]))[0])
    if not math.isfinite(gz):
        raise ValueError(f"{name}: no DEM height at the target point")
    C = np.array([ground_xy[0], ground_xy[1], gz]) - gsd * pc.f * R[2]
    r = ir.render(ortho, dem, world, pc, R, C, photometric=photometric, seed=seed)
    frac = float(r.valid.mean())
    if frac < min_valid:
        raise ValueError(f"{name}: only {frac:.0%} of the photo sees the reference")
    gsd_true = ir.gsd_at_centre(pc, R, C, terrain)
    truth = TruePose(world, float(C[0]), float(C[1]), float(C[2]), *hpr)
    info = dict(
        info,
        valid_fraction=round(frac, 3),
        fallback_rays=r.n_fallback,
        lattice_error=r.lattice_error_m,
    )
    return AccuracyCase(
        suite,
        name,
        _fill_invalid(r.image.astype(np.float32), r.valid),
        camera,
        ref_path,
        dem_path,
        dem_nodata,
        _perturb(truth, rng),
        truth,
        gsd_true,
        0.0,
        0.0,
        seed,
        info,
    )


SWELLENDAM_TILES = ("3420B_2010_328_RGB_LATLNG.tif", "3320D_2010_315_RGB_LATLNG.tif")


def swellendam_case(
    tile: str, oblique: bool, variant: str, seed: int, distortion: bool = False
) -> AccuracyCase:
    """An 800 x 800 render of a Swellendam NGI ortho tile over SRTM (``srtm_41_19.tif``,
    UTM 33S int16 with 0 = fill), solved in UTM 34S.

    Nadir: pitch and roll within 2 degrees, GSD 1.5-2.4 m; oblique: pitch 25-30 degrees,
    GSD 1.5-1.9 m (the tiles are 2.5 km wide; a steeper or coarser oblique would look past
    them). Random heading; camera f = 1000 px.
    """
    import georeg

    rng = np.random.default_rng(seed)
    world = CRS.from_epsg(32734)
    ortho = _ortho(SWELLENDAM / tile)
    dem_path = SWELLENDAM / "srtm_41_19.tif"
    dem = _dem(dem_path, 0.0)
    dist = {"k1": -0.04, "k2": 0.01, "p1": 2e-4, "p2": -1e-4} if distortion else None
    camera = georeg.Camera(focal_px=1000.0, size=(800, 800), distortion=dist)
    heading = rng.uniform(0, 360)
    if oblique:
        pitch, roll, gsd = rng.uniform(25, 30), rng.uniform(-2, 2), rng.uniform(1.5, 1.9)
    else:
        pitch, roll, gsd = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(1.5, 2.4)
    # Aim at a point well inside the tile (its centre, moved along the long axis).
    to_w = Transformer.from_crs(ortho.crs, world, always_xy=True)
    l, b, r_, t = ortho.bounds
    lat = rng.uniform(b + 0.3 * (t - b), t - 0.3 * (t - b)) if t - b > 0.05 else 0.5 * (b + t)
    gx, gy = to_w.transform(0.5 * (l + r_), lat)
    if oblique:
        # The footprint extends beyond the aim point in the viewing direction: aim back.
        back = 0.35 * gsd * 800
        gx -= back * math.sin(math.radians(heading))
        gy -= back * math.cos(math.radians(heading))
    name = (
        f"{tile[:5]} {'obl' if oblique else 'nad'} {variant}{' dist' if distortion else ''} s{seed}"
    )
    return _render_case(
        "swellendam",
        name,
        ortho,
        dem,
        dem_path,
        0.0,
        SWELLENDAM / tile,
        world,
        camera,
        (float(gx), float(gy)),
        (heading, pitch, roll),
        gsd,
        _photometric(variant, rng),
        seed,
        rng,
        0.75,
        {"pitch": pitch, "variant": variant},
    )


def zion_case(seed: int, variant: str = "mild") -> AccuracyCase:
    """Landsat 8 band 3 (green) rendered as an 800 x 800 photo at ~20 m GSD over the Zion
    SRTM (1.9 km of relief), solved against band 4 (red, 16-bit DN) as the reference ortho.
    Pitch and roll within 8 degrees, random heading; f = 1000 px; output in UTM 12N."""
    import georeg

    rng = np.random.default_rng(seed)
    world = CRS.from_epsg(32612)
    ortho = _ortho(ZION / "landsat_b3.tif", 1)
    dem_path = ZION / "srtm.tif"
    dem = _dem(dem_path)
    camera = georeg.Camera(focal_px=1000.0, size=(800, 800))
    heading, pitch, roll = rng.uniform(0, 360), rng.uniform(-8, 8), rng.uniform(-8, 8)
    gsd = rng.uniform(18.0, 22.0)
    l, b, r_, t = ortho.bounds
    # Footprint ~16-19 km in a 34 x 43 km scene: aim within the central part.
    gx = rng.uniform(l + 0.45 * (r_ - l), r_ - 0.45 * (r_ - l))
    gy = rng.uniform(b + 0.35 * (t - b), t - 0.35 * (t - b))
    dn = float(np.percentile(ortho.grey[ortho.valid], 99)) / 255.0
    return _render_case(
        "zion",
        f"landsat b3->b4 {variant} s{seed}",
        ortho,
        dem,
        dem_path,
        None,
        ZION / "landsat_b4.tif",
        world,
        camera,
        (float(gx), float(gy)),
        (heading, pitch, roll),
        gsd,
        _scaled(_photometric(variant, rng), dn),
        seed,
        rng,
        0.9,
        {"pitch": pitch, "variant": variant},
    )


def zion_same_band(case: AccuracyCase) -> AccuracyCase:
    """A Zion case solved against the band its photo was rendered from (band 3), not band 4: a
    control that takes away what differs between the two bands (the spectral content, and
    any band-to-band displacement of the Level-1 product) and keeps everything else (photo,
    DEM, poses, noise). Its error is then the pipeline's own on this terrain."""
    return dataclasses.replace(
        case,
        name=case.name.replace("b3->b4", "b3->b3"),
        ortho_path=ZION / "landsat_b3.tif",
    )


# -- leave-one-out frames ---------------------------------------------------------------------


def _read_rgb(path: Path) -> NDArray[np.float32]:
    """(h, w, 3) float32 of a plain (not georeferenced) TIFF."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path) as ds:
            a = ds.read([1, 2, 3]).astype(np.float32)
    return np.moveaxis(a, 0, -1)


def _footprint(
    cam: ir.PinholeCamera, R: NDArray[np.float64], C: NDArray[np.float64], terrain: ir.Terrain
) -> NDArray[np.float64]:
    """Ground (x, y) seen by a 21 x 21 grid of pixels (border included) that meet the DEM."""
    u, v = np.meshgrid(
        np.linspace(-0.5, cam.width - 0.5, 21), np.linspace(-0.5, cam.height - 0.5, 21)
    )
    d = ir._camera_rays_world(cam, R, u.ravel(), v.ravel())
    t, ok = ir.intersect_rays(C, d, terrain, tol=1e-2)
    return (C + t[ok, None] * d[ok])[:, :2]


def _reference_cover(
    cam: ir.PinholeCamera,
    R: NDArray[np.float64],
    C: NDArray[np.float64],
    terrain: ir.Terrain,
    ref: Path,
) -> float:
    """Share of the photo (a 40 x 30 grid of pixels, at the true pose) whose ground the
    reference mosaic holds: a leave-one-out reference covers only the overlap with the
    other frames, often one corner, which weakens the geometry the matches give."""
    u, v = np.meshgrid(np.linspace(0, cam.width - 1, 40), np.linspace(0, cam.height - 1, 30))
    d = ir._camera_rays_world(cam, R, u.ravel(), v.ravel())
    t, ok = ir.intersect_rays(C, d, terrain, tol=1e-2)
    g = C + np.where(ok, t, 0.0)[:, None] * d
    with rasterio.open(ref) as ds:
        band = ds.read(1)
        rows, cols = rasterio.transform.rowcol(ds.transform, g[:, 0], g[:, 1])
    rows, cols = np.asarray(rows), np.asarray(cols)
    inside = ok & (rows >= 0) & (rows < band.shape[0]) & (cols >= 0) & (cols < band.shape[1])
    held = np.zeros_like(inside)
    held[inside] = np.isfinite(band[rows[inside], cols[inside]])
    return float(held.mean())


def _mosaic(
    frames: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]],
    keys: list[str],
    photos: dict[str, Path],
    cam: ir.PinholeCamera,
    world: CRS,
    dem: ir.Dem,
    res: float,
    out: Path,
    dem_wkt: str,
) -> Path:
    """Orthorectify ``keys`` with their EO on one grid over their footprints (clipped to the
    DEM), first valid wins, written as a float32 RGB GeoTIFF (NaN nodata)."""
    terrain = ir.Terrain(dem, world)
    fp = np.concatenate([_footprint(cam, *frames[k], terrain) for k in keys])
    to_w = Transformer.from_crs(dem.crs, world, always_xy=True)
    dl, db = to_w.transform(dem.bounds[0], dem.bounds[1])
    dr, dt = to_w.transform(dem.bounds[2], dem.bounds[3])
    b = (
        max(math.floor(fp[:, 0].min() / res) * res, math.ceil(dl / res) * res),
        max(math.floor(fp[:, 1].min() / res) * res, math.ceil(db / res) * res),
        min(math.ceil(fp[:, 0].max() / res) * res, math.floor(dr / res) * res),
        min(math.ceil(fp[:, 1].max() / res) * res, math.floor(dt / res) * res),
    )
    mosaic: NDArray[np.float32] | None = None
    tr = None
    for k in keys:
        R, C = frames[k]
        o, tr = ir.orthorectify(
            _read_rgb(photos[k]), cam, R, C, world, dem, bounds=b, resolution=res
        )
        if mosaic is None:
            mosaic = o
        else:
            m = np.isnan(mosaic[0]) & ~np.isnan(o[0])
            mosaic[:, m] = o[:, m]
    assert mosaic is not None and tr is not None
    return ir.write_geotiff(out, mosaic, tr, dem_wkt)


def _ngi_frames() -> tuple[Any, dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    import georeg

    # io/ngi_int_param.yaml: 640 x 1152 px, focal 120 mm, sensor 92.16 x 165.888 mm, principal
    # point at the image centre.
    camera = georeg.Camera.from_metric(120.0, (92.16 / 640, 165.888 / 1152), (640, 1152))
    frames = {}
    with open(ORTHORITY / "io" / "ngi_xyz_opk.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            key = row["filename"].removeprefix("3324c_2015_1004_").removesuffix("_RGB")
            C = np.array([float(row[k]) for k in ("x", "y", "z")])
            R = ir.world_to_camera_opk(float(row["omega"]), float(row["phi"]), float(row["kappa"]))
            frames[key] = (R, C)
    return camera, frames


NGI_KEYS = ("05_0182", "05_0184", "06_0251", "06_0253")


@dataclass(frozen=True)
class _LeaveOneOut:
    """A set of frames with their EO, from which each frame's reference is the mosaic of the
    others."""

    name: str
    keys: tuple[str, ...]
    camera: Any
    frames: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    photos: dict[str, Path]
    dem_path: Path
    world: CRS
    dem_wkt: str
    res: float

    @property
    def cam(self) -> ir.PinholeCamera:
        return ir.PinholeCamera.from_camera(self.camera)

    def reference(self, target: str, tmpdir: Path) -> Path:
        """The mosaic of every frame but ``target`` (written once per ``tmpdir``)."""
        others = [k for k in self.keys if k != target]
        ref = tmpdir / f"{self.name}_ref_{target}_{self.res:g}.tif"
        if not ref.exists():
            dem = _dem(self.dem_path)
            _mosaic(
                self.frames, others, self.photos, self.cam, self.world, dem, self.res, ref,
                self.dem_wkt,
            )  # fmt: skip
        return ref


def _ngi_set(res: float) -> _LeaveOneOut:
    camera, frames = _ngi_frames()
    dem_path = ORTHORITY / "ngi" / "dem.tif"
    with rasterio.open(dem_path) as ds:
        dem_wkt = ds.crs.to_wkt()
    photos = {k: ORTHORITY / "ngi" / f"3324c_2015_1004_{k}_RGB.tif" for k in frames}
    world = ir.horizontal_crs(dem_wkt)
    return _LeaveOneOut("ngi", NGI_KEYS, camera, frames, photos, dem_path, world, dem_wkt, res)


def _patch_shifts(loo: _LeaveOneOut, tmpdir: Path) -> list[NDArray[np.float64]]:
    """Per frame, the (n, 2) ground displacements (m, east and north) of the mosaic of the
    others against the frame's own ortho (truth EO), one per textured patch pair.

    Both orthos on one grid are cut into half-overlapping patches of
    :data:`REFERENCE_PATCH_PX` cells where both hold texture; ``cv2.phaseCorrelate`` gives each
    patch's shift (peaks under 0.2 or beyond a quarter patch are dropped as failed
    measurements). A frame with no such patch (a coarse mosaic) gives none."""
    import cv2

    key = ("patch_shifts", loo.name, loo.res, str(tmpdir))
    if key in _CACHE:
        return _CACHE[key]
    n = REFERENCE_PATCH_PX
    window = cv2.createHanningWindow((n, n), cv2.CV_64F)
    dem = _dem(loo.dem_path)
    out = []
    for k in loo.keys:
        ref = loo.reference(k, tmpdir)
        with rasterio.open(ref) as ds:
            mosaic = ds.read().astype(np.float32)
            b = ds.bounds
        R, C = loo.frames[k]
        own, _ = ir.orthorectify(
            _read_rgb(loo.photos[k]), loo.cam, R, C, loo.world, dem,
            bounds=(b.left, b.bottom, b.right, b.top), resolution=loo.res,
        )  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # cells off both: all-NaN means
            a, m = np.nanmean(own, axis=0), np.nanmean(mosaic, axis=0)
        both = np.isfinite(a) & np.isfinite(m)
        shifts = []
        for r0 in range(0, a.shape[0] - n, n // 2):
            for c0 in range(0, a.shape[1] - n, n // 2):
                win = (slice(r0, r0 + n), slice(c0, c0 + n))
                p, q = a[win].astype(np.float64), m[win].astype(np.float64)
                if not both[win].all() or p.std() < 2.0 or q.std() < 2.0:
                    continue
                (dx, dy), peak = cv2.phaseCorrelate(q, p, window)
                if peak >= 0.2 and max(abs(dx), abs(dy)) <= n / 4:
                    shifts.append((dx, -dy))  # columns east, rows south
        if shifts:
            out.append(np.asarray(shifts) * loo.res)
    if not out:
        raise ValueError(f"{loo.name} at {loo.res} m: no textured patch pair to measure")
    _CACHE[key] = out
    return out


def reference_error(loo: _LeaveOneOut, tmpdir: Path) -> tuple[float, float]:
    """The leave-one-out references' error against the truth, measured: (sigma per axis, m;
    share of its variance common to a frame), pooled over the frames from
    :func:`_patch_shifts` (see the comment at :data:`REFERENCE_PATCH_PX`)."""
    shifts = _patch_shifts(loo, tmpdir)
    means = [d.mean(axis=0) for d in shifts]
    var_about = float(np.mean(np.concatenate([d - d.mean(axis=0) for d in shifts]) ** 2))
    var_common = float(np.mean(np.square(means)))
    return math.sqrt(var_about + var_common), var_common / (var_about + var_common)


def reference_error_tail(loo: _LeaveOneOut, tmpdir: Path) -> tuple[float, float]:
    """How heavy-tailed the displacements about each frame's mean are: (the core's sigma per
    axis, m, 1.4826 times their median absolute deviation; the share of patches beyond three
    of it on either axis). A Gaussian gives the rms of :func:`reference_error` and 0.3 %."""
    about = np.concatenate([d - np.median(d, axis=0) for d in _patch_shifts(loo, tmpdir)])
    mad = 1.4826 * np.median(np.abs(about), axis=0)
    return float(np.sqrt(np.mean(mad**2))), float(np.mean(np.any(np.abs(about) > 3 * mad, 1)))


def ngi_case(target: str, seed: int, tmpdir: Path, res: float = 6.0) -> AccuracyCase:
    """An NGI frame against a 6 m mosaic of the other three frames (their AT EO, the DEM)."""
    rng = np.random.default_rng(seed)
    loo = _ngi_set(res)
    camera, frames, cam, dem_path, world = loo.camera, loo.frames, loo.cam, loo.dem_path, loo.world
    dem = _dem(dem_path)
    others = [k for k in NGI_KEYS if k != target]
    ref = loo.reference(target, tmpdir)
    sigma, common = reference_error(loo, tmpdir)
    R, C = frames[target]
    truth = TruePose(world, *(float(c) for c in C), *ir.hpr_from_matrix(R))
    terrain = ir.Terrain(dem, world)
    gsd = ir.gsd_at_centre(cam, R, C, terrain)
    photo = _read_rgb(loo.photos[target]).mean(axis=2).astype(np.float32)
    return AccuracyCase(
        "ngi",
        f"ngi {target} s{seed}",
        photo,
        camera,
        ref,
        dem_path,
        None,
        _perturb(truth, rng),
        truth,
        gsd,
        sigma,
        0.0,
        seed,
        {
            "reference": "+".join(others),
            "reference_cover": _reference_cover(cam, R, C, terrain, ref),
            "reference_tail": reference_error_tail(loo, tmpdir),
        },
        common,
    )


def _odm_frames() -> tuple[Any, dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    import georeg

    odm = ORTHORITY / "odm"
    rec = json.loads((odm / "opensfm" / "reconstruction.json").read_text())[0]
    (c,) = rec["cameras"].values()
    w, h = int(c["width"]), int(c["height"])
    s = max(w, h)
    # OpenSfM's brown model (see tests/test_real_drone.py): normalised by max(w, h) on both
    # axes, origin at the image centre.
    pp = ((w - 1) / 2.0 + c["c_x"] * s, (h - 1) / 2.0 + c["c_y"] * s)
    dist = {k: float(c[k]) for k in ("k1", "k2", "k3", "p1", "p2")}
    camera = georeg.Camera((c["focal_x"] * s, c["focal_y"] * s), pp, (w, h), dist)
    frames = {}
    with open(ORTHORITY / "io" / "odm_xyz_opk.csv", newline="") as fh:
        rows = list(csv.reader(fh, delimiter=" ", quotechar="'"))
    for row in rows[1:]:
        r = dict(zip(rows[0], row, strict=True))
        C = np.array([float(r[k]) for k in ("x", "y", "z")])
        R = ir.world_to_camera_opk(float(r["omega"]), float(r["phi"]), float(r["kappa"]))
        frames[r["filename"]] = (R, C)
    return camera, frames


ODM_KEYS = ("100_0005_0018", "100_0005_0136", "100_0005_0140", "100_0005_0142")


def _odm_set(res: float) -> _LeaveOneOut:
    camera, frames = _odm_frames()
    dem_path = ORTHORITY / "odm" / "odm_dem" / "dsm.tif"
    photos = {k: ORTHORITY / "odm" / "images" / f"{k}.tif" for k in frames}
    world = CRS.from_epsg(32651)
    return _LeaveOneOut("odm", ODM_KEYS, camera, frames, photos, dem_path, world, "EPSG:32651", res)


def odm_case(
    target: str, seed: int, tmpdir: Path, res: float = 0.2, error_res: float | None = None
) -> AccuracyCase:
    """An ODM drone frame against a ``res`` (0.2 m) mosaic of the other three (their SfM EO,
    the DSM); prior 5-9 m, 2-4 m and 3-5 degrees off (drone GNSS/IMU scale). The mosaic's
    error is measured on the mosaics at ``error_res`` (default ``res``): the same EO and DSM
    place a coarser mosaic's cells as they place a fine one's, and phase correlation of a
    coarse mosaic's few textured patches measures mostly its own noise."""
    rng = np.random.default_rng(seed)
    loo = _odm_set(res)
    camera, frames, cam, dem_path, world = loo.camera, loo.frames, loo.cam, loo.dem_path, loo.world
    dem = _dem(dem_path)
    others = [k for k in ODM_KEYS if k != target]
    ref = loo.reference(target, tmpdir)
    measured = loo if error_res is None else _odm_set(error_res)
    sigma, common = reference_error(measured, tmpdir)
    R, C = frames[target]
    truth = TruePose(world, *(float(c) for c in C), *ir.hpr_from_matrix(R))
    terrain = ir.Terrain(dem, world)
    gsd = ir.gsd_at_centre(cam, R, C, terrain)
    photo = _read_rgb(loo.photos[target]).mean(axis=2).astype(np.float32)
    approx = _perturb(
        truth, rng, xy_m=(5.0, 9.0), z_m=(2.0, 4.0), ang_deg=(3.0, 5.0), sigmas=(10.0, 5.0, 5.0)
    )
    return AccuracyCase(
        "odm",
        f"odm {target[-4:]} s{seed}",
        photo,
        camera,
        ref,
        dem_path,
        None,
        approx,
        truth,
        gsd,
        sigma,
        0.0,
        seed,
        {
            "reference": "+".join(k[-4:] for k in others),
            "reference_cover": _reference_cover(cam, R, C, terrain, ref),
            "reference_tail": reference_error_tail(measured, tmpdir),
        },
        common,
    )


# -- solving and scoring ----------------------------------------------------------------------

AXES = ("x", "y", "z", "heading", "pitch", "roll")


def georegister_kwargs(
    case: AccuracyCase, prediction: str | None
) -> tuple[dict[str, Any], list[str]]:
    """Keyword arguments for ``georeg.georegister`` that today's signature accepts, and the
    names of those it does not (so callers can print "-" instead of faking numbers)."""
    import georeg

    params = set(inspect.signature(georeg.georegister).parameters)
    options = getattr(georeg, "SolveOptions", None)  # keyword shortcuts for its fields
    if options is not None:
        params |= {f.name for f in dataclasses.fields(options)}
    want: dict[str, Any] = {
        "crs": case.truth.crs,
        "seed": case.seed,
        "dem_nodata": case.dem_nodata,
        "ortho_sigma_m": case.ortho_sigma_m,
        "dem_sigma_m": case.dem_sigma_m,
        "frame_correlation": case.frame_correlation,
    }
    if prediction is not None:
        want["prediction"] = prediction
    ok = {k: v for k, v in want.items() if k in params}
    missing = [k for k in want if k not in params]
    return ok, missing


@dataclass
class Outcome:
    """What one solve gave, against the truth (``None`` numbers when not available)."""

    case: AccuracyCase
    prediction: str | None
    ok: bool
    seconds: float
    error: str = ""
    err: dict[str, float] = field(default_factory=dict)  # x, y, z m; angles deg (wrapped)
    std: dict[str, float] = field(default_factory=dict)
    crb_std: dict[str, float] | None = None
    std_terms: Any = None
    unsupported: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # the result's own warnings

    @property
    def horizontal_m(self) -> float:
        return math.hypot(self.err["x"], self.err["y"])

    @property
    def attitude_deg(self) -> float:
        return max(abs(self.err[a]) for a in ("heading", "pitch", "roll"))

    def z_scores(self) -> dict[str, float]:
        """error / reported std per axis."""
        return {a: self.err[a] / self.std[a] if self.std.get(a) else math.inf for a in AXES}

    def crb_ratio(self) -> float | None:
        """RMS over the six axes of error / crb_std (None without crb_std)."""
        if not self.crb_std:
            return None
        r = [self.err[a] / self.crb_std[a] for a in AXES if self.crb_std.get(a)]
        return math.sqrt(float(np.mean(np.square(r)))) if r else None


def wrap180(a: float) -> float:
    """Angle difference in [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


def pose_errors(res: Any, truth: TruePose) -> dict[str, float]:
    """Error of a result's pose against the truth: x, y, z (m), heading, pitch, roll (deg,
    wrapped)."""
    c = np.asarray(res.center, dtype=float)
    return {
        "x": float(c[0] - truth.x),
        "y": float(c[1] - truth.y),
        "z": float(c[2] - truth.z),
        "heading": wrap180(float(res.heading_deg) - truth.heading),
        "pitch": float(res.pitch_deg) - truth.pitch,
        "roll": wrap180(float(res.roll_deg) - truth.roll),
    }


def solve(
    case: AccuracyCase,
    prediction: str | None = "render",
    *,
    photo: Any = None,
    with_approx: bool = True,
    **extra: Any,
) -> Outcome:
    """Run ``georeg.georegister`` on a case and compare with the truth.

    ``photo`` replaces the case's image (a control), ``with_approx=False`` solves without
    the approximate pose (the global search; its area and heights in ``extra``), ``extra``
    are further georegister keywords."""
    import georeg

    kwargs, missing = georegister_kwargs(case, prediction)
    kwargs.update(extra)
    t0 = time.perf_counter()
    try:
        res = georeg.georegister(
            case.photo if photo is None else photo,
            case.ortho_path,
            case.dem_path,
            case.camera,
            case.approx if with_approx else None,
            **kwargs,
        )
    except Exception as e:  # a failure is a result: counted and shown, never dropped
        return Outcome(
            case,
            prediction,
            False,
            time.perf_counter() - t0,
            f"{type(e).__name__}: {e}",
            unsupported=missing,
        )
    dt = time.perf_counter() - t0
    crb = getattr(res, "crb_std", None)
    return Outcome(
        case,
        prediction,
        True,
        dt,
        err=pose_errors(res, case.truth),
        std={k: float(v) for k, v in dict(res.std).items()},
        crb_std=None if crb is None else {k: float(v) for k, v in dict(crb).items()},
        std_terms=getattr(res, "std_terms", None),
        unsupported=missing,
        warnings=[str(w) for w in getattr(res, "warnings", [])],
    )


def quick_cases(tmpdir: Path) -> Iterator[AccuracyCase]:
    """The few cases CI runs (each skipped when its data are absent)."""
    if swellendam_available():
        yield swellendam_case(SWELLENDAM_TILES[0], False, "mild", 11)
        yield swellendam_case(SWELLENDAM_TILES[1], True, "strong", 12)
    if zion_available():
        yield zion_case(21)
    if ngi_available():
        yield ngi_case("05_0184", 31, tmpdir)
