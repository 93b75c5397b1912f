"""Full-size frames and coarse references (issue 13): accuracy, time and memory of
``georeg solve`` on large photos and on references much coarser than the photo.

    python bench/bench_scale.py [--quick] [--keep DIR] [--seed N] [--rss-cap-gb G]

Cases (photo ground sample distance, GSD, 0.1 m at the image centre; near-nadir poses with a
few degrees of pitch and roll and some heading):

1. 1500x1000 and 11000x7000 (77 MP) photos solved against a reference ortho averaged to 1 m
   (GSD ratio 10). Targets: horizontal error of the solved camera centre <= 0.1 reference
   GSD; for 77 MP also a warm wall time <= 10 s and a max RSS of the solving process
   <= 1.5 GB.
2. A 26460x17004 (450 MP) JPEG against the 1 m reference: solved, or refused with a clear
   message (non-zero exit, no traceback), within a max RSS <= 2 GB.
3. The 1500x1000 photo against references at GSD ratios 1, 3, 10, 30 (0.1, 0.3, 1, 3 m):
   error in reference GSD (target <= 0.1), time, RSS; ratio 30 may refuse clearly.

``--quick`` skips the 77 MP and 450 MP cases. The 1500x1000 row of table 1 is the ratio-10 solve
of the sweep (one solve, shown twice).

Data (the truth is independent of georeg's camera and raster code): the procedural scene of
:func:`georeg.sample_scene.make_sample_scene` (4 km square, 1 m ortho, 5 m DEM, EPSG:32734); an
"equivalent fine procedural ortho" over the photo's footprint plus a margin for the prior's
uncertainty, at 0.1 m (0.2 m for the 450 MP photo): the 1 m ortho upsampled bicubically times
seeded fractal value noise at 0.25-2 m scales (a hash of the map position, so strips agree),
written in strips; references are exact block means of it (area averaging). Photos are
rendered with :mod:`georeg.testing.render` (imports no other georeg module) with mild
photometric changes (gain, gamma, blur, noise, vignetting) and a colour tint, written as JPEG
quality 90; the 450 MP photo is rendered at a quarter per axis (GSD 0.4 m) and upsampled
bicubically. Priors: the truth offset by 5 reference pixels horizontally (random direction),
2.5 reference pixels vertically and 0.7-1 degree per angle, sigmas twice that. Everything is
cached in ``--keep`` (default ``.cache/bench_scale``) keyed by the parameters, so a rerun only
solves.

Each solve is its own process (``georeg solve ... --quiet --verbose``), timed with
``os.wait4`` (wall time, ``ru_maxrss``); a watchdog kills it beyond ``--rss-cap-gb`` (default
8) or ``--timeout``. Inputs are generated in a child process (Linux carries a parent's peak RSS
into its children's ``ru_maxrss``), so the bench process that starts the solves stays small.
One untimed solve (ratio 3) first warms numba's cache. A failing solve is a row with its exit
status and the first line of its stderr. ``photo level`` is RESULT.json's ``photo_level`` (the
pyramid level matched). Progress goes to stderr, Markdown to stdout;
the load average is printed at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rasterio
from numpy.typing import NDArray
from rasterio.transform import Affine
from rasterio.windows import Window

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CACHE = ROOT / ".cache" / "bench_scale"
DATA_VERSION = "v1"  # bump when the generated inputs change

CRS = "EPSG:32734"
SCENE_EXTENT_M = 4000.0
SCENE_ORTHO_RES = 1.0
SCENE_DEM_RES = 5.0
PHOTO_GSD_M = 0.1
FOCAL_PER_WIDTH = 0.97
RATIOS = (1, 3, 10, 30)

TARGET_ERR_GSD = 0.1
TARGET_TIME_77_S = 10.0
TARGET_RSS_77_GB = 1.5
TARGET_RSS_450_GB = 2.0

NOTICE = "georeg: compiling numerical kernels"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- cases ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PhotoSpec:
    """A photo to generate: size, pose (degrees, aim offset from the scene centre in metres),
    the factor it is rendered smaller by, the pixel of the fine ortho it is rendered from and
    the GSD ratios of its references."""

    name: str
    width: int
    height: int
    heading: float
    pitch: float
    roll: float
    aim: tuple[float, float]
    render_factor: int
    fine_res: float
    ratios: tuple[int, ...]
    supersample: int

    @property
    def megapixels(self) -> float:
        return self.width * self.height / 1e6

    def key(self, seed: int) -> str:
        return (
            f"{self.name}_{self.width}x{self.height}_f{self.render_factor}_r{self.fine_res:g}"
            f"_ss{self.supersample}_s{seed}_{DATA_VERSION}"
        )


SMALL = PhotoSpec("p1500", 1500, 1000, 23.0, 2.5, -1.8, (350.0, -250.0), 1, 0.1, RATIOS, 2)
P77 = PhotoSpec("p77mp", 11000, 7000, 12.0, -2.0, 1.5, (-150.0, 100.0), 1, 0.1, (10,), 1)
P450 = PhotoSpec("p450mp", 26460, 17004, 4.0, 1.0, -0.8, (0.0, 0.0), 4, 0.2, (10,), 1)
SPECS = (SMALL, P77, P450)


@dataclass
class Inputs:
    spec: PhotoSpec
    photo: Path
    camera: Path
    dem: Path
    refs: dict[int, Path]  # ratio -> reference GeoTIFF
    approx: dict[int, Path]  # ratio -> APPROX.json
    truth: dict[str, Any]


# -- procedural fine texture --------------------------------------------------------------------


def _hash01(i: NDArray[np.int64], j: NDArray[np.int64], k: int) -> NDArray[np.float32]:
    """Uniform [-1, 1) from integer lattice coordinates (splitmix64 finaliser)."""
    with np.errstate(over="ignore"):
        h = i.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        h ^= j.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
        h ^= np.full_like(h, np.uint64(k)) * np.uint64(0x165667B19E3779F9)
        h ^= h >> np.uint64(33)
        h *= np.uint64(0xFF51AFD7ED558CCD)
        h ^= h >> np.uint64(33)
        h *= np.uint64(0xC4CEB9FE1A85EC53)
        h ^= h >> np.uint64(33)
    return ((h >> np.uint64(40)).astype(np.float64) / float(1 << 24) * 2.0 - 1.0).astype(np.float32)


def _value_noise(xs: NDArray[np.floating], ys: NDArray[np.floating], cell: float, k: int) -> Any:
    """Bicubic value noise (rows = ys, cols = xs) on a global lattice of ``cell`` metres."""
    i0 = int(math.floor(xs.min() / cell)) - 2
    i1 = int(math.floor(xs.max() / cell)) + 3
    j0 = int(math.floor(ys.min() / cell)) - 2
    j1 = int(math.floor(ys.max() / cell)) + 3
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1, dtype=np.int64), np.arange(j0, j1 + 1))
    lat = _hash01(ii, jj, k)
    mx = (xs / cell - i0).astype(np.float32)
    my = (ys / cell - j0).astype(np.float32)
    mxx, myy = np.meshgrid(mx, my)
    return cv2.remap(lat, mxx, myy, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _fine_noise(xs: NDArray[np.floating], ys: NDArray[np.floating], res: float, seed: int) -> Any:
    """Fractal value noise at 2, 1, 0.5, 0.25 m (octaves finer than two pixels dropped)."""
    out = np.zeros((ys.size, xs.size), np.float32)
    amp, total = 1.0, 0.0
    for o, cell in enumerate((2.0, 1.0, 0.5, 0.25)):
        if cell < 2.0 * res:
            break
        out += amp * _value_noise(xs, ys, cell, seed * 16 + o + 1)
        total += amp
        amp *= 0.8
    return out / max(total, 1e-9)


def _gtiff_profile(width: int, height: int, count: int, transform: Affine) -> dict[str, Any]:
    return {
        "driver": "GTiff",
        "width": width,
        "height": height,
        "count": count,
        "dtype": "uint8",
        "crs": CRS,
        "transform": transform,
        "tiled": True,
        "blockxsize": 512,
        "blockysize": 512,
        "compress": "deflate",
        "predictor": 2,
        "zlevel": 3,
        "BIGTIFF": "IF_SAFER",
    }


def make_fine_ortho(
    scene_ortho: Path,
    bounds: tuple[float, float, float, float],
    res: float,
    seed: int,
    out: Path,
    strip_rows: int = 1024,
) -> None:
    """The scene's ortho over ``bounds`` at ``res``: bicubic upsampling times fine fractal
    noise, written strip by strip (memory ~ a strip)."""
    x0, y0, x1, y1 = bounds
    w = int(round((x1 - x0) / res))
    h = int(round((y1 - y0) / res))
    tmp = out.with_suffix(".part.tif")
    xs = x0 + (np.arange(w) + 0.5) * res
    with (
        rasterio.open(scene_ortho) as src,
        rasterio.open(tmp, "w", **_gtiff_profile(w, h, 3, Affine(res, 0, x0, 0, -res, y1))) as dst,
    ):
        ct = src.transform
        cc = (xs - ct.c) / ct.a - 0.5  # coarse column, pixel centres at integers
        c0 = max(0, int(math.floor(cc.min())) - 3)
        c1 = min(src.width, int(math.ceil(cc.max())) + 4)
        for r0 in range(0, h, strip_rows):
            r1 = min(h, r0 + strip_rows)
            ys = y1 - (np.arange(r0, r1) + 0.5) * res
            cr = (ys - ct.f) / ct.e - 0.5
            q0 = max(0, int(math.floor(cr.min())) - 3)
            q1 = min(src.height, int(math.ceil(cr.max())) + 4)
            coarse = src.read(window=Window(c0, q0, c1 - c0, q1 - q0)).transpose(1, 2, 0)
            mx, my = np.meshgrid((cc - c0).astype(np.float32), (cr - q0).astype(np.float32))
            up = cv2.remap(
                np.ascontiguousarray(coarse).astype(np.float32),
                mx,
                my,
                cv2.INTER_CUBIC,
                borderMode=cv2.BORDER_REFLECT,
            )
            n = _fine_noise(xs, ys, res, seed)
            up *= (1.0 + 0.35 * n)[..., None]
            rgb = np.clip(np.rint(up), 0, 255).astype(np.uint8)
            dst.write(rgb.transpose(2, 0, 1), window=Window(0, r0, w, r1 - r0))
    tmp.replace(out)


def make_reference(fine: Path, k: int, out: Path, fine_rows: int = 1024) -> None:
    """Area-average ``fine`` by ``k x k`` blocks (its size is a multiple of ``k``)."""
    tmp = out.with_suffix(".part.tif")
    with rasterio.open(fine) as src:
        w, h = src.width // k, src.height // k
        prof = _gtiff_profile(w, h, src.count, src.transform * Affine.scale(k))
        strip = max(1, fine_rows // k)
        with rasterio.open(tmp, "w", **prof) as dst:
            for r0 in range(0, h, strip):
                r1 = min(h, r0 + strip)
                a = src.read(window=Window(0, r0 * k, w * k, (r1 - r0) * k)).astype(np.float32)
                m = a.reshape(src.count, r1 - r0, k, w, k).mean(axis=(2, 4))
                dst.write(
                    np.clip(np.rint(m), 0, 255).astype(np.uint8), window=Window(0, r0, w, r1 - r0)
                )
    tmp.replace(out)


# -- photo generation ---------------------------------------------------------------------------


def _ray_dirs(R: NDArray[np.float64], f: float, cx: float, cy: float, u: Any, v: Any) -> Any:
    d = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], axis=-1) @ R
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _border_pixels(w: int, h: int, n: int = 24) -> tuple[Any, Any]:
    t = np.linspace(0.0, 1.0, n)
    u = np.concatenate([t * (w - 1), np.full(n, w - 1.0), t * (w - 1), np.zeros(n)])
    v = np.concatenate([np.zeros(n), t * (h - 1), np.full(n, h - 1.0), t * (h - 1)])
    return u, v


def _scene_dir(cache: Path, seed: int) -> Path:
    return cache / f"scene_e{SCENE_EXTENT_M:g}_o{SCENE_ORTHO_RES:g}_d{SCENE_DEM_RES:g}_s{seed}"


def _paths(
    spec: PhotoSpec, cache: Path, seed: int
) -> tuple[Path, Path, Path, Path, Path, dict[int, Path], dict[int, Path]]:
    d = cache / spec.key(seed)
    refs = {k: d / f"ref_{PHOTO_GSD_M * k:g}m.tif" for k in spec.ratios}
    approx = {k: d / f"approx_ratio{k}.json" for k in spec.ratios}
    dem = _scene_dir(cache, seed) / "dem.tif"
    return d, dem, d / "photo.jpg", d / "camera.json", d / "truth.json", refs, approx


def load_inputs(spec: PhotoSpec, cache: Path, seed: int) -> Inputs | None:
    """The cached inputs of ``spec``, or None when some are missing."""
    _, dem, photo, cam, truth, refs, approx = _paths(spec, cache, seed)
    files = [dem, photo, cam, truth, *refs.values(), *approx.values()]
    if not all(p.is_file() for p in files):
        return None
    return Inputs(spec, photo, cam, dem, refs, approx, json.loads(truth.read_text()))


def make_scene(cache: Path, seed: int, times: dict[str, float]) -> Path:
    from georeg.sample_scene import make_sample_scene

    d = _scene_dir(cache, seed)
    if not (d / "done").is_file():
        log(f"scene: generating {d} ...")
        t0 = time.perf_counter()
        make_sample_scene(
            d,
            seed,
            extent_m=SCENE_EXTENT_M,
            ortho_res=SCENE_ORTHO_RES,
            dem_res=SCENE_DEM_RES,
        )
        (d / "done").write_text("ok\n")
        times["scene (4 km, 1 m ortho, 5 m DEM)"] = time.perf_counter() - t0
    return d


def make_inputs(
    spec: PhotoSpec, scene: Path, cache: Path, seed: int, times: dict[str, float]
) -> Inputs:
    """Generate (or reuse) the photo, camera, fine ortho, references and priors of ``spec``."""
    from georeg.testing import render as rd

    d, dem_path, photo, cam_path, truth_path, refs, approx = _paths(spec, cache, seed)
    d.mkdir(parents=True, exist_ok=True)
    done = load_inputs(spec, cache, seed)
    if done is not None:
        return done

    W, H = spec.width, spec.height
    F = FOCAL_PER_WIDTH * W
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    rng = np.random.default_rng([seed, W, H])
    heading = (spec.heading + float(rng.uniform(-5.0, 5.0))) % 360.0
    pitch = spec.pitch + float(rng.uniform(-0.5, 0.5))
    roll = spec.roll + float(rng.uniform(-0.5, 0.5))
    R = rd.world_to_camera_hpr(heading, pitch, roll)
    dem = rd.Dem(dem_path)
    with rasterio.open(scene / "ortho.tif") as src:
        b = src.bounds
    ax = 0.5 * (b.left + b.right) + spec.aim[0]
    ay = 0.5 * (b.bottom + b.top) + spec.aim[1]
    terrain = rd.Terrain(dem, CRS)
    cam_full = rd.PinholeCamera(F, F, cx, cy, W, H)
    zg = float(dem.sample_native(np.array([ax]), np.array([ay]))[0])
    agl = PHOTO_GSD_M * F
    C = np.array([ax, ay, zg + agl])
    for _ in range(3):  # flying height so that the GSD at the image centre is PHOTO_GSD_M
        g = rd.gsd_at_centre(cam_full, R, C, terrain)
        C[2] = zg + (C[2] - zg) * PHOTO_GSD_M / g
    gsd = rd.gsd_at_centre(cam_full, R, C, terrain)

    # Footprint on the DEM, plus a margin for the prior's uncertainty (3 sigma at the coarsest
    # reference) and for the solver's look-around.
    u, v = _border_pixels(W, H)
    t, hit = rd.intersect_rays(C, _ray_dirs(R, F, cx, cy, u, v), terrain)
    if not hit.all():
        raise RuntimeError(f"{spec.name}: the photo footprint leaves the DEM")
    P = C + t[:, None] * _ray_dirs(R, F, cx, cy, u, v)
    sig_max = 10.0 * PHOTO_GSD_M * max(spec.ratios)
    margin = 60.0 + 3.0 * sig_max
    snap = math.lcm(*(int(round(PHOTO_GSD_M * k / spec.fine_res)) for k in spec.ratios))
    step = snap * spec.fine_res
    bx0 = math.floor((P[:, 0].min() - margin) / step) * step
    by0 = math.floor((P[:, 1].min() - margin) / step) * step
    bx1 = math.ceil((P[:, 0].max() + margin) / step) * step
    by1 = math.ceil((P[:, 1].max() + margin) / step) * step
    bx0, by0 = max(bx0, b.left), max(by0, b.bottom)
    bx1, by1 = min(bx1, b.right), min(by1, b.top)
    bounds = (bx0, by0, bx1, by1)

    fine = d / f"fine_{spec.fine_res:g}m.tif"
    if not fine.is_file():
        wpx, hpx = round((bx1 - bx0) / spec.fine_res), round((by1 - by0) / spec.fine_res)
        log(f"{spec.name}: fine ortho {wpx}x{hpx} at {spec.fine_res:g} m ...")
        t0 = time.perf_counter()
        make_fine_ortho(scene / "ortho.tif", bounds, spec.fine_res, seed, fine)
        times[f"{spec.name}: fine ortho {wpx}x{hpx} @ {spec.fine_res:g} m"] = (
            time.perf_counter() - t0
        )
    for k, ref in refs.items():
        if ref.is_file():
            continue
        block = int(round(PHOTO_GSD_M * k / spec.fine_res))
        t0 = time.perf_counter()
        if block == 1:
            shutil.copyfile(fine, ref)
        else:
            log(f"{spec.name}: reference {PHOTO_GSD_M * k:g} m (block mean {block}) ...")
            make_reference(fine, block, ref)
        times[f"{spec.name}: reference {PHOTO_GSD_M * k:g} m"] = time.perf_counter() - t0

    # The photo (rendered smaller by render_factor and upsampled when asked).
    fct = spec.render_factor
    if W % fct or H % fct:
        raise ValueError(f"{spec.name}: size not a multiple of {fct}")
    w, h = W // fct, H // fct
    cam_r = rd.PinholeCamera(F / fct, F / fct, (w - 1) / 2.0, (h - 1) / 2.0, w, h)
    phot = rd.Photometric(
        gain=1.05, offset=-3.0, gamma=0.92, blur_sigma_px=0.6, noise_sigma=2.0, vignetting=0.2
    )
    log(f"{spec.name}: rendering {w}x{h} (supersample {spec.supersample}) ...")
    t0 = time.perf_counter()
    ortho = rd.Ortho(fine)
    res = rd.render(
        ortho,
        dem,
        CRS,
        cam_r,
        R,
        C,
        supersample=spec.supersample,
        photometric=phot,
        seed=seed * 7 + 3,
        dtype="uint8",
        chunk_rows=max(8, 400_000 // (w * spec.supersample**2)),
    )
    del ortho
    grey = res.image
    valid_fraction = float(res.valid.mean())
    del res
    times[f"{spec.name}: render {w}x{h}"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if fct != 1:
        grey = cv2.resize(grey, (W, H), interpolation=cv2.INTER_CUBIC)
    bgr = np.empty((H, W, 3), np.uint8)
    tint = (0.90, 1.0, 1.06)  # B, G, R gains: a colour photo of a grey render
    for r0 in range(0, H, 2048):
        gs = grey[r0 : r0 + 2048].astype(np.float32)
        for c, gain in enumerate(tint):
            bgr[r0 : r0 + 2048, :, c] = np.clip(gs * gain + 0.5, 0, 255).astype(np.uint8)
    del grey
    tmp = d / "photo.part.jpg"
    if not cv2.imwrite(str(tmp), bgr, [cv2.IMWRITE_JPEG_QUALITY, 90]):
        raise RuntimeError(f"cv2.imwrite failed for {tmp}")
    del bgr
    tmp.replace(photo)
    times[f"{spec.name}: upsample + JPEG {W}x{H}"] = time.perf_counter() - t0

    cam_path.write_text(
        json.dumps({"focal_px": F, "principal_point": [cx, cy], "size": [W, H]}, indent=2) + "\n"
    )
    for k, ap in approx.items():
        ref_gsd = PHOTO_GSD_M * k
        arng = np.random.default_rng([seed, W, H, k, 7])
        dxy = 5.0 * ref_gsd
        th = float(arng.uniform(0, 2 * np.pi))
        dz = 2.5 * ref_gsd * float(arng.choice([-1.0, 1.0]))
        dang = arng.uniform(0.7, 1.0, 3) * arng.choice([-1.0, 1.0], 3)
        a = {
            "crs": CRS,
            "x": round(float(C[0] + dxy * math.cos(th)), 3),
            "y": round(float(C[1] + dxy * math.sin(th)), 3),
            "z": round(float(C[2] + dz), 3),
            "heading": round(float((heading + dang[0]) % 360.0), 4),
            "pitch": round(float(pitch + dang[1]), 4),
            "roll": round(float(roll + dang[2]), 4),
            "sigma_xy_m": round(2.0 * dxy, 3),
            "sigma_z_m": round(2.0 * abs(dz), 3),
            "sigma_angle_deg": 2.0,
        }
        ap.write_text(json.dumps(a, indent=2) + "\n")
    truth = {
        "center": [float(c) for c in C],
        "R": R.tolist(),
        "heading": heading,
        "pitch": pitch,
        "roll": roll,
        "gsd_m": gsd,
        "render_size": [w, h],
        "valid_fraction": valid_fraction,
        "bounds": list(bounds),
    }
    truth_path.write_text(json.dumps(truth, indent=2) + "\n")
    return Inputs(spec, photo, cam_path, dem_path, refs, approx, truth)


# -- solving ------------------------------------------------------------------------------------


@dataclass
class Solve:
    code: int
    seconds: float
    rss_kb: int
    stderr: list[str] = field(default_factory=list)
    result: dict[str, Any] | None = None
    killed: str = ""
    hwm_kb: int = 0  # VmHWM polled every 0.2 s (misses a peak in the last 0.2 s)
    cpu_s: float = math.nan  # user + system time of the process

    @property
    def rss_gb(self) -> float:
        return self.rss_kb / 2**20

    @property
    def outcome(self) -> str:
        if self.killed:
            return f"killed ({self.killed})"
        if self.code == 0 and self.result is not None:
            return "solved"
        if self.code < 0:
            return f"crashed (signal {-self.code})"
        if any(line.startswith("Traceback") for line in self.stderr):
            return f"crashed (exit {self.code}, traceback)"
        return f"refused (exit {self.code})"

    @property
    def message(self) -> str:
        """First line of stderr that is not the compile notice or a stage timing."""
        for line in self.stderr:
            s = line.strip()
            if not s or s.startswith(NOTICE) or s.startswith("time per stage"):
                continue
            if line.startswith((" ", "\t")):  # a stage timing of --verbose
                continue
            return re.sub(r"(?<![\w.])/(?:[^\s/:]+/)+", "", s)  # paths -> file names
        return ""

    @property
    def stages(self) -> list[str]:
        out: list[str] = []
        on = False
        for line in self.stderr:
            if line.startswith("time per stage"):
                on = True
            if on:
                out.append(line.rstrip())
        return out


def _command() -> list[str]:
    script = Path(sys.executable).with_name("georeg")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "georeg.cli"]


def _rss_kb(pid: int, key: str = "VmRSS:") -> int:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def run_solve(
    photo: Path,
    ortho: Path,
    dem: Path,
    camera: Path,
    approx: Path,
    out: Path,
    rss_cap_gb: float,
    timeout_s: float,
) -> Solve:
    out.unlink(missing_ok=True)
    err_path = out.with_suffix(".stderr.txt")
    cmd = [
        *_command(),
        "solve",
        str(photo),
        "--ortho",
        str(ortho),
        "--dem",
        str(dem),
        "--camera",
        str(camera),
        "--approx",
        str(approx),
        "--out",
        str(out),
        "--quiet",
        "--verbose",
    ]
    killed: list[str] = []
    hwm = [0]  # the child's VmHWM as last seen (a cross-check of ru_maxrss)
    with open(err_path, "w") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT)
        done = threading.Event()

        def watchdog() -> None:
            cap_kb = rss_cap_gb * 2**20
            while not done.wait(0.2):
                hwm[0] = max(hwm[0], _rss_kb(p.pid, "VmHWM:"))
                if _rss_kb(p.pid) > cap_kb:
                    killed.append(f"RSS > {rss_cap_gb:g} GB")
                elif time.perf_counter() - t0 > timeout_s:
                    killed.append(f"> {timeout_s:g} s")
                else:
                    continue
                try:
                    os.kill(p.pid, 9)
                except ProcessLookupError:
                    pass
                return

        th = threading.Thread(target=watchdog, daemon=True)
        th.start()
        _, status, ru = os.wait4(p.pid, 0)
        seconds = time.perf_counter() - t0
        done.set()
        th.join()
    code = os.waitstatus_to_exitcode(status)
    p.returncode = code  # reaped by wait4; keep Popen from waiting again
    result = None
    if code == 0 and out.is_file():
        try:
            result = json.loads(out.read_text())
        except (OSError, ValueError):
            result = None
    lines = err_path.read_text(errors="replace").splitlines()
    return Solve(
        code,
        seconds,
        int(ru.ru_maxrss),
        lines,
        result,
        killed[0] if killed else "",
        hwm[0],
        ru.ru_utime + ru.ru_stime,
    )


def horiz_error_m(s: Solve, truth: dict[str, Any]) -> float | None:
    if s.result is None or not isinstance(s.result.get("center"), dict):
        return None
    c = s.result["center"]
    t = truth["center"]
    return math.hypot(float(c["x"]) - t[0], float(c["y"]) - t[1])


def ref_gsd(metres: float | None, ratio: int) -> float | None:
    """Metres in pixels of the reference at GSD ratio ``ratio``."""
    return None if metres is None else metres / (PHOTO_GSD_M * ratio)


def crb_horiz_m(s: Solve) -> float | None:
    """Horizontal Cramer-Rao std of the solve's own matches (RESULT.json ``crb_std``), m: the
    error a perfect estimator would still make on them, to read the error against."""
    crb = (s.result or {}).get("crb_std") or {}
    try:
        return math.hypot(float(crb["x"]), float(crb["y"]))
    except (KeyError, TypeError, ValueError):
        return None


def other_errors(s: Solve, truth: dict[str, Any]) -> str:
    """Vertical error (m) and attitude error (deg, angle of the relative rotation)."""
    if s.result is None:
        return "- | -"
    try:
        dz = abs(float(s.result["center"]["z"]) - truth["center"][2])
        rr = np.asarray(s.result["rotation_world_to_camera"], dtype=float)
        c = (np.trace(rr @ np.asarray(truth["R"]).T) - 1.0) / 2.0
        att = math.degrees(math.acos(float(np.clip(c, -1.0, 1.0))))
    except (KeyError, TypeError, ValueError):
        return "- | -"
    return f"{fmt(dz)} | {fmt(att, 4)}"


def photo_level(s: Solve) -> str:
    if s.result is None:
        return "-"
    return str(s.result.get("photo_level", "-"))


# -- formatting ---------------------------------------------------------------------------------


def fmt(v: float | None, nd: int = 3) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("PASS" if ok else "FAIL")


def cell(text: str, n: int = 160) -> str:
    t = text.replace("|", "/").replace("`", "'")
    return t if len(t) <= n else t[: n - 3] + "..."


def loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


# -- main ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="skip the 77 MP and 450 MP cases")
    ap.add_argument(
        "--keep", type=Path, default=DEFAULT_CACHE, help="cache directory for generated inputs"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rss-cap-gb", type=float, default=8.0, help="kill a solve beyond this RSS")
    ap.add_argument("--timeout", type=float, default=1800.0, help="kill a solve after this (s)")
    ap.add_argument("--no-warm", action="store_true", help="skip the untimed warm-up solve")
    ap.add_argument("--generate", choices=[s.name for s in SPECS], help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    cache: Path = args.keep.resolve()
    cache.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    if args.generate:
        # Child mode: generate one case's inputs, print the step times as JSON.
        spec = {s.name: s for s in SPECS}[args.generate]
        scene = make_scene(cache, args.seed, times)
        make_inputs(spec, scene, cache, args.seed, times)
        print(json.dumps(times))
        return 0

    load0 = loadavg()
    runs = cache / f"runs_s{args.seed}"
    runs.mkdir(exist_ok=True)
    specs = [SMALL] if args.quick else list(SPECS)
    inputs: dict[str, Inputs] = {}
    for sp in specs:
        # Generated in a child process: a solve's ru_maxrss includes this process's peak RSS
        # (Linux carries the parent's high-water mark over fork/vfork + exec), so this one
        # must stay small.
        inp = load_inputs(sp, cache, args.seed)
        if inp is None:
            cmd = [sys.executable, str(Path(__file__).resolve()), "--generate", sp.name]
            cmd += ["--keep", str(cache), "--seed", str(args.seed)]
            out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True).stdout
            times.update(json.loads(out.strip().splitlines()[-1]))
            inp = load_inputs(sp, cache, args.seed)
            if inp is None:
                raise RuntimeError(f"{sp.name}: inputs missing after generation")
        inputs[sp.name] = inp

    def solve(inp: Inputs, k: int, tag: str = "") -> Solve:
        log(f"solve {inp.spec.name} ratio {k}{tag} ...")
        s = run_solve(
            inp.photo,
            inp.refs[k],
            inp.dem,
            inp.camera,
            inp.approx[k],
            runs / f"{inp.spec.name}_ratio{k}{tag}.result.json",
            args.rss_cap_gb,
            args.timeout,
        )
        e = horiz_error_m(s, inp.truth)
        log(
            f"  {s.outcome}, {s.seconds:.1f} s, {s.rss_gb:.2f} GB (polled VmHWM "
            f"{s.hwm_kb / 2**20:.2f}), err "
            f"{fmt(e)} m {('- ' + s.message) if s.result is None else ''}"
        )
        return s

    small = inputs[SMALL.name]
    if not args.no_warm:
        solve(small, 3, "_warmup")
    sweep = {k: solve(small, k) for k in RATIOS}
    big: dict[str, Solve] = {}
    if not args.quick:
        big[P77.name] = solve(inputs[P77.name], 10)
        big[P450.name] = solve(inputs[P450.name], 10)
    load1 = loadavg()

    print("# bench_scale: full-size frames and coarse references (issue 13)\n")
    print(f"Load average at start: {load0}; at end: {load1}. Seed {args.seed}. Cache `{cache}`.")
    print(f"Photo GSD {PHOTO_GSD_M:g} m at the image centre; scene {SCENE_EXTENT_M:g} m square.\n")

    print("## 1. Full-size frames against a 1 m reference (GSD ratio 10)\n")
    print(
        "| photo | MP | outcome | horiz err (m) | err (ref GSD) | <= 0.1 | CRB (ref GSD) "
        "| vert err (m) | att err (deg) | time (s) | <= 10 s | cpu (s) "
        "| max RSS (GB) | <= 1.5 GB | photo level | message |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows1: list[tuple[Inputs, Solve, bool]] = [(small, sweep[10], False)]
    if P77.name in big:
        rows1.append((inputs[P77.name], big[P77.name], True))
    for inp, s, targets in rows1:
        e = horiz_error_m(s, inp.truth)
        eg = None if e is None else e / (PHOTO_GSD_M * 10)
        print(
            f"| {inp.spec.width}x{inp.spec.height} | {inp.spec.megapixels:.1f} | {s.outcome} "
            f"| {fmt(e)} | {fmt(eg)} | {verdict(eg is not None and eg <= TARGET_ERR_GSD)} "
            f"| {fmt(ref_gsd(crb_horiz_m(s), 10))} "
            f"| {other_errors(s, inp.truth)} | {fmt(s.seconds, 2)} "
            f"| {verdict(s.seconds <= TARGET_TIME_77_S) if targets else '-'} | {fmt(s.cpu_s, 2)} "
            f"| {fmt(s.rss_gb, 2)} | {verdict(s.rss_gb <= TARGET_RSS_77_GB) if targets else '-'} "
            f"| {photo_level(s)} | {cell(s.message) if s.result is None else ''} |"
        )
    print(
        "\nThe 1500x1000 row is the ratio-10 solve of table 3. CRB: the horizontal Cramer-Rao "
        "std of the solve's own matches (RESULT.json `crb_std`); an error near it is at the "
        "noise floor of what the photo's footprint on the reference holds."
    )
    if P77.name in big and big[P77.name].stages:
        print("\n77 MP solve, time per stage (`--verbose`):\n\n```")
        print("\n".join(big[P77.name].stages))
        print("```")

    if P450.name in big:
        s = big[P450.name]
        inp = inputs[P450.name]
        e = horiz_error_m(s, inp.truth)
        solved = s.result is not None
        clear = solved or s.outcome.startswith("refused")
        print("\n## 2. 450 MP JPEG (26460x17004) against the 1 m reference\n")
        print(
            "| outcome | message (first line) | horiz err (ref GSD) | vert err (m) | att err (deg) "
            "| time (s) | cpu (s) | max RSS (GB) | <= 2 GB | solved or clearly refused "
            "| photo level |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        print(
            f"| {s.outcome} | {cell(s.message) if not solved else ''} "
            f"| {fmt(None if e is None else e / (PHOTO_GSD_M * 10))} "
            f"| {other_errors(s, inp.truth)} | {fmt(s.seconds, 2)} | {fmt(s.cpu_s, 2)} "
            f"| {fmt(s.rss_gb, 2)} | {verdict(s.rss_gb <= TARGET_RSS_450_GB)} "
            f"| {verdict(clear)} | {photo_level(s)} |"
        )
        if s.stages:
            print("\n450 MP solve, time per stage (`--verbose`):\n\n```")
            print("\n".join(s.stages))
            print("```")

    print("\n## 3. 1500x1000 photo (0.1 m) against references at GSD ratios 1, 3, 10, 30\n")
    print(
        "| ratio | ref GSD (m) | ref size (px) | outcome | horiz err (m) | err (ref GSD) | <= 0.1 "
        "| CRB (ref GSD) | vert err (m) | att err (deg) | time (s) | cpu (s) | max RSS (GB) "
        "| photo level | message |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k, s in sweep.items():
        with rasterio.open(small.refs[k]) as ds:
            size = f"{ds.width}x{ds.height}"
        e = horiz_error_m(s, small.truth)
        eg = None if e is None else e / (PHOTO_GSD_M * k)
        if eg is not None:
            v = verdict(eg <= TARGET_ERR_GSD)
        elif k == 30 and s.outcome.startswith("refused"):
            v = "PASS (refused)"
        else:
            v = "FAIL"
        print(
            f"| {k} | {PHOTO_GSD_M * k:g} | {size} | {s.outcome} | {fmt(e)} | {fmt(eg)} | {v} "
            f"| {fmt(ref_gsd(crb_horiz_m(s), k))} | {other_errors(s, small.truth)} "
            f"| {fmt(s.seconds, 2)} | {fmt(s.cpu_s, 2)} "
            f"| {fmt(s.rss_gb, 2)} "
            f"| {photo_level(s)} | {cell(s.message) if s.result is None else ''} |"
        )

    print("\n## Inputs\n")
    print("| photo | truth GSD (m) | render valid fraction | fine ortho bounds (m) |")
    print("|---|---|---|---|")
    for inp in inputs.values():
        t = inp.truth
        bx = t["bounds"]
        print(
            f"| {inp.spec.name} {inp.spec.width}x{inp.spec.height} | {t['gsd_m']:.4f} "
            f"| {t['valid_fraction']:.4f} | {bx[2] - bx[0]:.0f} x {bx[3] - bx[1]:.0f} |"
        )
    if times:
        print("\nGenerated in this run (cached for the next):\n")
        print("| step | seconds |")
        print("|---|---|")
        for name, sec in times.items():
            print(f"| {name} | {sec:.1f} |")
    else:
        print("\nAll inputs came from the cache.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
