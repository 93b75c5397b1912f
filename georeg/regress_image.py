"""Image-level suites of :mod:`georeg.regress`: photos rendered from the bundled sample scene
(``sample_imagery/``: ortho 1 m, DEM 5 m, UTM 34S) by the independent renderer
(:mod:`georeg.testing.render`, which shares no code with georeg's camera, rotation or raster
modules), solved by :func:`georeg.georegister` from a perturbed approximate pose, and scored
against the pose they were rendered from.

One factor at a time is moved away from a base case (1500 m above the ground, nadir, 0.5 px
blur, 2 DN noise, no illumination change, approximate pose off by 30-60 m / 10-20 m / 2-3
degrees, 60 landmarks): altitude, obliquity, error of the approximate pose, blur, noise,
illumination (gain, gamma, offset, vignetting) and landmark count. A default run renders the
base and the hardest level of each factor; ``--full`` every level, with more trials.

When ``../shared/data`` is present (beside the current directory or beside the checkout this
module runs from), its Swellendam scene (an NGI 2010 orthophoto tile, EPSG:4326, over the SRTM
tile in UTM 33S; solved in UTM 34S) is rendered the same way, the photos solved against the
tile and the DEM in their own CRSs (:data:`SHARED_SCENES`): its base case in a default run,
with ``--full`` also every level of the factors that keep the footprint on the 2.5 km wide
tile (not altitude or obliquity). Those data are test-only by licence: the photos exist only
in memory, and only their scores reach the report.

Truth: the pose given to the renderer; the reference *is* the truth (``ortho_sigma_m =
dem_sigma_m = 0``), so the reported sigmas are those of the matching and the model error, and
their coverage (error over sigma per axis, and the 6-dof 95 % region of the covariance) is the
figure of merit beside success.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._options import merge_options

__all__ = [
    "LEVELS",
    "BASE",
    "ImageOptions",
    "SHARED_SCENES",
    "run_image",
    "section_image",
    "scene_dir",
    "shared_data_dir",
]

Record = dict[str, Any]

#: The base case (every factor at its first level).
BASE: dict[str, Any] = {
    "agl_m": 1500.0,
    "pitch_deg": 0.0,
    "approx": (30.0, 60.0, 10.0, 20.0, 2.0, 3.0, 30.0, 10.0, 1.5),
    "blur_px": 0.5,
    "noise_dn": 2.0,
    "light": (1.0, 1.0, 0.0, 0.0),  # gain, gamma, offset DN, vignetting
    "n_landmarks": 60,
}

#: Per factor: (label, overrides of BASE); the first level is the base, the last the hardest.
LEVELS: dict[str, list[tuple[str, dict[str, Any]]]] = {
    "altitude": [("1500 m", {}), ("900 m", {"agl_m": 900.0}), ("2300 m", {"agl_m": 2300.0})],
    "obliquity": [
        ("nadir", {}),
        ("pitch 20", {"pitch_deg": 20.0}),
        ("pitch 35", {"pitch_deg": 35.0}),
    ],
    "approx": [
        ("30-60 m, 2-3 deg", {}),
        ("5-10 m, 0.5-1 deg", {"approx": (5.0, 10.0, 2.0, 5.0, 0.5, 1.0, 10.0, 5.0, 0.5)}),
        ("80-120 m, 4-6 deg", {"approx": (80.0, 120.0, 20.0, 40.0, 4.0, 6.0, 100.0, 50.0, 5.0)}),
    ],
    "blur": [("0.5 px", {}), ("1.5 px", {"blur_px": 1.5}), ("3 px", {"blur_px": 3.0})],
    "noise": [("2 DN", {}), ("8 DN", {"noise_dn": 8.0}), ("16 DN", {"noise_dn": 16.0})],
    "illumination": [
        ("none", {}),
        ("bright", {"light": (1.3, 0.75, 10.0, 0.3)}),
        ("dark", {"light": (0.6, 1.4, -5.0, 0.4)}),
    ],
    "landmarks": [("60", {}), ("150", {"n_landmarks": 150}), ("25", {"n_landmarks": 25})],
}

_AXES = ("x", "y", "z", "heading", "pitch", "roll")
_SCENE_FILES = ("camera.json", "ortho.tif", "dem.tif")

#: Scenes of ``../shared/data`` (used when present): reference ortho and DEM (paths inside the
#: data folder), the DEM's fill value and the EPSG code of the metric world CRS.
SHARED_SCENES: dict[str, dict[str, Any]] = {
    "swellendam": {
        "ortho": "swellendam_ngi_ortho_srtm/3420B_2010_328_RGB_LATLNG.tif",
        "dem": "swellendam_ngi_ortho_srtm/srtm_41_19.tif",
        "dem_nodata": 0.0,  # the SRTM tile's rotated border (no nodata tag)
        "world_epsg": 32734,
    },
}
#: Factors that move the footprint (left out on the shared scenes: their tiles are narrow).
_GEOMETRIC = ("altitude", "obliquity")


def scene_dir() -> Path:
    """The bundled sample scene: ./sample_imagery or the checkout's copy, else one generated
    (seed 0, ~20-50 s) into a cache folder."""
    import tempfile

    here = Path(__file__).resolve().parents[1] / "sample_imagery"
    for c in (Path.cwd() / "sample_imagery", here):
        if all((c / f).is_file() for f in _SCENE_FILES):
            return c
    cache = Path(tempfile.gettempdir()) / "georeg-regress-sample-scene"
    if not all((cache / f).is_file() for f in _SCENE_FILES):
        import shutil

        from .sample_scene import make_sample_scene

        # Written aside and renamed into place, so that a concurrent run never reads half a
        # scene; the loser of a race drops its copy.
        tmp = Path(tempfile.mkdtemp(prefix="georeg-regress-scene-", dir=cache.parent))
        make_sample_scene(tmp, seed=0)
        if cache.exists() and not all((cache / f).is_file() for f in _SCENE_FILES):
            shutil.rmtree(cache, ignore_errors=True)  # a broken earlier copy
        try:
            tmp.rename(cache)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
    return cache


def shared_data_dir() -> Path | None:
    """``../shared/data`` beside the current directory or beside this checkout, when it holds
    a scene of :data:`SHARED_SCENES`; else None."""
    here = Path(__file__).resolve().parents[2] / "shared" / "data"
    for c in (Path.cwd().parent / "shared" / "data", here):
        if any(_shared_available(c, name) for name in SHARED_SCENES):
            return c
    return None


def _shared_available(folder: Path, name: str) -> bool:
    spec = SHARED_SCENES[name]
    return (folder / spec["ortho"]).is_file() and (folder / spec["dem"]).is_file()


def _settings(levels: str, geometric: bool = True) -> list[tuple[str, str, dict[str, Any]]]:
    """(factor, label, parameters) of the run: the base once, then the other levels (without
    the factors that move the footprint unless ``geometric``)."""
    out = [("base", "base", dict(BASE))]
    if levels == "base":
        return out
    for factor, lv in LEVELS.items():
        if not geometric and factor in _GEOMETRIC:
            continue
        chosen = lv[1:] if levels == "all" else lv[-1:]
        for label, over in chosen:
            out.append((factor, label, {**BASE, **over}))
    return out


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class _Scene:
    """The reference scene as the renderer reads it, and the camera of the photos."""

    name: str
    ortho_path: Path
    dem_path: Path
    dem_nodata: float | None
    camera: Any  # georeg.Camera
    pc: Any  # georeg.testing.render.PinholeCamera
    world: Any  # pyproj.CRS
    ortho: Any
    dem: Any
    terrain: Any
    bounds: tuple[float, float, float, float]


def _load_scene(size_px: tuple[int, int], name: str = "sample") -> _Scene:
    """The bundled scene (:func:`scene_dir`) or a scene of :data:`SHARED_SCENES`, with the
    bundled camera scaled to ``size_px``; ``bounds``: the reference's extent in the world CRS
    (the largest axis-aligned box inside it)."""
    import json

    from pyproj import CRS, Transformer

    import georeg

    from .testing import render as ir

    scene = scene_dir()
    cam_doc = json.loads((scene / "camera.json").read_text())
    scale = size_px[0] / float(cam_doc["size"][0])
    camera = georeg.Camera(
        focal_px=float(cam_doc["focal_px"]) * scale,
        size=(int(size_px[0]), int(size_px[1])),
        distortion=cam_doc.get("distortion"),
    )
    if name == "sample":
        ortho_path, dem_path, nodata, world = (
            scene / "ortho.tif", scene / "dem.tif", None, CRS.from_epsg(32734)
        )  # fmt: skip
    else:
        spec, data = SHARED_SCENES[name], shared_data_dir()
        assert data is not None and _shared_available(data, name), name
        ortho_path, dem_path = data / spec["ortho"], data / spec["dem"]
        nodata, world = spec["dem_nodata"], CRS.from_epsg(spec["world_epsg"])
    ortho = ir.Ortho(ortho_path)
    dem = ir.Dem(dem_path, nodata)
    left, bottom, right, top = ortho.bounds
    to_w = Transformer.from_crs(ortho.crs, world, always_xy=True)
    xs, ys = to_w.transform([left, left, right, right], [bottom, top, bottom, top])
    bounds = (
        float(max(xs[0], xs[1])),
        float(max(ys[0], ys[2])),
        float(min(xs[2], xs[3])),
        float(min(ys[1], ys[3])),
    )
    return _Scene(
        name,
        ortho_path,
        dem_path,
        nodata,
        camera,
        ir.PinholeCamera.from_camera(camera),
        world,
        ortho,
        dem,
        ir.Terrain(dem, world),
        bounds,
    )


def _true_pose(
    rng: np.random.Generator, prm: dict[str, Any], sc: _Scene
) -> tuple[tuple[float, float, float], Any, Any]:
    """The pose a photo is rendered from: (heading, pitch, roll), world->camera rotation and
    centre, ``agl_m`` above the ground near the scene's middle (first draws of ``rng``)."""
    from .testing import render as ir

    x0, y0, x1, y1 = sc.bounds
    heading = float(rng.uniform(0, 360))
    hpr = (heading, float(prm["pitch_deg"]), float(rng.uniform(-1.5, 1.5)))
    R = ir.world_to_camera_hpr(*hpr)
    gx = 0.5 * (x0 + x1) + rng.uniform(-200, 200)
    gy = 0.5 * (y0 + y1) + rng.uniform(-200, 200)
    if prm["pitch_deg"] > 5:
        # The footprint reaches beyond the aim point in the viewing direction.
        back = 0.2 * prm["agl_m"] * math.tan(math.radians(prm["pitch_deg"]))
        gx -= back * math.sin(math.radians(heading))
        gy -= back * math.cos(math.radians(heading))
    gz = float(sc.terrain.height(np.array([gx]), np.array([gy]))[0])
    C = np.array([gx, gy, gz]) - (prm["agl_m"] / -R[2, 2]) * R[2]
    return hpr, R, C


def _approx_pose(
    rng: np.random.Generator,
    prm: dict[str, Any],
    hpr: tuple[float, float, float],
    C: Any,
    world: Any,
) -> Any:
    """The approximate pose given to georegister: the truth off by the setting's ranges, with
    its sigmas (the next draws of ``rng``, after :func:`_true_pose`'s)."""
    from georeg.approx import ApproxPose

    a = prm["approx"]
    az = rng.uniform(0, 2 * math.pi)
    dxy = rng.uniform(a[0], a[1])
    dz = rng.uniform(a[2], a[3]) * rng.choice([-1.0, 1.0])
    dh, dp, dr = (rng.uniform(a[4], a[5]) * rng.choice([-1.0, 1.0]) for _ in range(3))
    return ApproxPose(
        world,
        float(C[0] + dxy * math.cos(az)),
        float(C[1] + dxy * math.sin(az)),
        float(C[2] + dz),
        hpr[0] + dh,
        hpr[1] + dp,
        hpr[2] + dr,
        sigma_xy_m=a[6],
        sigma_z_m=a[7],
        sigma_angle_deg=a[8],
    )


def _image_record(
    scene: str, factor: str, label: str, i: int, s: int, prm: dict[str, Any], gsd: float
) -> Record:
    """A photo's record before it is solved: its setting, and a failure until scored."""
    return {
        "suite": "image",
        "group": f"{factor}: {label}" if scene == "sample" else f"{scene} {factor}: {label}",
        "scene": scene,
        "factor": factor,
        "method": "georegister",
        "trial": i,
        "seed": s,
        "agl_m": prm["agl_m"],
        "pitch_deg": prm["pitch_deg"],
        "gsd_m": gsd,
        "n_landmarks": prm["n_landmarks"],
        "returned": False,
        "success": False,
        "wrong": False,
        "center_err_m": math.nan,
        "rot_err_deg": math.nan,
        "error": "",
    }


def _render(
    rec: Record, sc: _Scene, pose: tuple[Any, Any], prm: dict[str, Any], s: int, supersample: int
) -> Any:
    """The photo of the setting ``prm`` from ``pose`` = (R, C), float32 with its invalid
    pixels (outside the ortho) at the mean of the valid ones; render time in ``rec``."""
    from .testing import render as ir

    R, C = pose
    gain, gamma, offset, vig = prm["light"]
    phot = ir.Photometric(
        gain=gain,
        gamma=gamma,
        offset=offset,
        vignetting=vig,
        blur_sigma_px=prm["blur_px"],
        noise_sigma=prm["noise_dn"],
    )
    t0 = time.perf_counter()
    r = ir.render(sc.ortho, sc.dem, sc.world, sc.pc, R, C, photometric=phot, seed=s,
                  supersample=supersample)  # fmt: skip
    rec["render_s"] = time.perf_counter() - t0
    rec["valid_fraction"] = float(r.valid.mean())
    img = r.image.astype(np.float32)
    img[~r.valid] = float(img[r.valid].mean()) if r.valid.any() else 0.0
    return img


def _score(rec: Record, res: Any, hpr: tuple[float, float, float], C: Any) -> None:
    """Score georegister's result against the rendered pose into ``rec``: errors, success,
    per-axis z and, in the working CRS, the 6-dof 95 % region of the covariance."""
    from .regress import pose_coverage
    from .testing import render as ir

    c = np.asarray(res.center, dtype=float)
    d = np.array(
        [
            *(c - C),
            _wrap(float(res.heading_deg) - hpr[0]),
            float(res.pitch_deg) - hpr[1],
            _wrap(float(res.roll_deg) - hpr[2]),
        ]
    )
    Rt = np.asarray(ir.world_to_camera_hpr(*hpr))
    Re = np.asarray(res.pose.R)
    rot = math.degrees(math.acos(float(np.clip((np.trace(Re @ Rt.T) - 1) / 2, -1.0, 1.0))))
    ce = float(np.linalg.norm(d[:3]))
    rec.update(returned=True, center_err_m=ce, rot_err_deg=rot)
    rec["success"] = bool(ce < 5.0 and rot < 0.5)
    rec["wrong"] = not rec["success"]
    rec["inliers"] = int(res.resection.n_inliers)
    rec["matches"] = len(res.matches)
    for j, ax in enumerate(_AXES):
        sd = float(res.std[ax])
        rec[f"std_{ax}"] = sd
        rec[f"err_{ax}"] = float(d[j])
        rec[f"z_{ax}"] = float(d[j] / sd) if sd > 0 else math.inf
    if res.adjustment is not None and res.working_crs == res.crs:
        rec.update(pose_coverage(d, np.asarray(res.adjustment.covariance)))


def _solve_photo(rec: Record, sc: _Scene, img: Any, approx: Any, n_landmarks: int, s: int) -> Any:
    """georegister the photo against the scene (its reference taken as the truth); None, with
    the error in ``rec``, when it fails; solve time in ``rec``."""
    import georeg

    t0 = time.perf_counter()
    try:
        res = georeg.georegister(
            img,
            sc.ortho_path,
            sc.dem_path,
            sc.camera,
            approx,
            crs=sc.world,
            dem_nodata=sc.dem_nodata,
            n_landmarks=n_landmarks,
            seed=s,
            ortho_sigma_m=0.0,
            dem_sigma_m=0.0,
        )
    except Exception as e:  # a failure is a result: counted and shown
        rec["error"] = f"{type(e).__name__}: {e}"[:160]
        res = None
    rec["runtime_s"] = time.perf_counter() - t0
    return res


@dataclass(frozen=True)
class ImageOptions:
    """Settings of :func:`run_image`; the defaults are the suite's parameters
    (:data:`georeg.regression_suites.SUITES`).

    Attributes
    ----------
    levels : {"base", "hardest", "all"}
        Settings on the bundled scene: the base case only, also the hardest level of each
        factor, or every level.
    size_px : (int, int)
        Photo size (width, height); the bundled camera is scaled to it.
    supersample : int
        Renderer samples per pixel side.
    shared : bool
        Also the scenes of ``../shared/data`` when present.
    shared_levels : {"base", "hardest", "all"}
        Settings on those scenes (the factors that move the footprint left out).
    """

    levels: str = "hardest"
    size_px: tuple[int, int] = (600, 400)
    supersample: int = 2
    shared: bool = True
    shared_levels: str = "base"


def run_image(
    trials: int,
    seed: int,
    options: ImageOptions | None = None,
    *,
    progress: Any = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """Render, solve and score ``trials`` photos per setting, trials ``start`` to
    ``start + trials - 1`` (see the module docstring): on the bundled scene at ``levels``,
    then, when ``shared`` and ``../shared/data`` is present, on its scenes at
    ``shared_levels``. Settings: :class:`ImageOptions` (or its fields as keywords)."""
    opt = merge_options(ImageOptions, options, shortcuts, "run_image")
    data = shared_data_dir() if opt.shared else None
    names = [n for n in SHARED_SCENES if data is not None and _shared_available(data, n)]
    plan = [("sample", _settings(opt.levels))]
    plan += [(n, _settings(opt.shared_levels, geometric=False)) for n in names]
    total = trials * sum(len(st) for _, st in plan)
    out: list[Record] = []
    done = 0
    for j, (name, settings) in enumerate(plan):
        sc = _load_scene(opt.size_px, name)
        for k, (factor, label, prm) in enumerate(settings):
            for i in range(start, start + trials):
                s = seed + 100_000 * j + 1000 * k + i
                out.append(_photo_trial(sc, (factor, label, prm), i, s, opt.supersample))
                done += 1
                if progress:
                    progress("image", done, total)
    return out


def _photo_trial(
    sc: _Scene, setting: tuple[str, str, dict[str, Any]], i: int, s: int, supersample: int
) -> Record:
    """One photo of ``setting`` = (factor, label, parameters): true pose, render, approximate
    pose, solve, score."""
    factor, label, prm = setting
    rng = np.random.default_rng([s, 21])
    hpr, R, C = _true_pose(rng, prm, sc)
    rec = _image_record(sc.name, factor, label, i, s, prm, prm["agl_m"] / sc.pc.f)
    img = _render(rec, sc, (R, C), prm, s, supersample)
    approx = _approx_pose(rng, prm, hpr, C, sc.world)
    res = _solve_photo(rec, sc, img, approx, int(prm["n_landmarks"]), s)
    if res is not None:
        _score(rec, res, hpr, C)
    return rec


def _returned(gr: list[Record]) -> list[Record]:
    """The photos of ``gr`` that georegister solved."""
    return [r for r in gr if r["returned"]]


def _z_within(gr: list[Record]) -> str:
    """Share of the per-axis |error / sigma| of the returned poses within 1.96."""
    from .regress import _fmt

    z = np.array([abs(r[f"z_{a}"]) for r in _returned(gr) for a in _AXES])
    return _fmt(float(np.mean(z <= 1.96)) if z.size else math.nan, 2)


def _setting_table(rs: list[Record], groups: list[str]) -> Any:
    """Per setting: success, errors, reported sigma and its coverage, failures."""
    from .regress import Column, _column_table, _fmt, _median, _rate, _select

    columns: list[Column] = [
        ("setting", lambda gr: gr[0]["group"]),
        ("photos", lambda gr: str(len(gr))),
        ("GSD (m)", lambda gr: _fmt(_median(r["gsd_m"] for r in gr), 2)),
        ("success", lambda gr: _rate(gr, "success")),
        ("median centre err (m)", lambda gr: _fmt(_median(r["center_err_m"] for r in gr), 3)),
        (
            "median horizontal std (m)",
            lambda gr: _fmt(_median(math.hypot(r["std_x"], r["std_y"]) for r in _returned(gr)), 3),
        ),
        ("median rot err (deg)", lambda gr: _fmt(_median(r["rot_err_deg"] for r in gr), 4)),
        ("|z| <= 1.96 (axes)", _z_within),
        ("95 % region holds truth", lambda gr: _rate(_returned(gr), "covered95")),
        ("median inliers", lambda gr: _fmt(_median(r.get("inliers", math.nan) for r in gr), 0)),
        ("median solve (s)", lambda gr: _fmt(_median(r["runtime_s"] for r in gr), 1)),
        (
            "failures",
            lambda gr: "; ".join(sorted({r["error"][:60] for r in gr if r["error"]})) or "",
        ),
    ]
    return _column_table(
        "Per setting: success, errors, reported sigma and its coverage",
        columns,
        [_select(rs, group=g) for g in groups],
    )


def section_image(records: list[Record]) -> Any:
    """The report section of the image-level suite."""
    from .regress import Section, _plt, _png, _select, _wilson

    rs = _select(records, suite="image")
    groups = list(dict.fromkeys(r["group"] for r in rs))
    shared = list(dict.fromkeys(r["scene"] for r in rs if r.get("scene", "sample") != "sample"))
    table = _setting_table(rs, groups)
    ok = [r for r in rs if r["returned"]]
    z_all = np.array([r[f"z_{a}"] for r in ok for a in _AXES], dtype=float)
    n_cov = [r for r in ok if "covered95" in r]
    k = sum(1 for r in n_cov if r["covered95"])
    lo, hi = _wilson(k, len(n_cov))
    kz = int(np.sum(np.abs(z_all) <= 1.96))
    lo_z, hi_z = _wilson(kz, z_all.size)
    text = [
        "Photos rendered from the bundled sample scene by georeg.testing.render (an "
        "independent pinhole with its own rotations, DEM sampling and ray casting, cv2.remap "
        "for the ortho), solved by georeg.georegister from a perturbed approximate pose, scored "
        "against the pose they were rendered from. One factor at a time is moved from the base "
        "case (1500 m above ground, nadir, blur 0.5 px, noise 2 DN, approximate pose 30-60 m "
        "and 2-3 degrees off, 60 landmarks); the default run has the hardest level of each, "
        "--full every level and more trials. Success: within 5 m and 0.5 degrees.",
        *(
            [
                "Photos of "
                + ", ".join(shared)
                + " (../shared/data, rendered and solved the same way against the real "
                "orthophoto tile and SRTM in their own CRSs; the same camera, base case in a "
                "default run, with --full every level of the factors that keep the footprint "
                "on the tile) are the rows named after their scene."
            ]
            if shared
            else []
        ),
        f"Sigma coverage over all returned poses: |error / sigma| <= 1.96 for {kz}/{z_all.size} "
        f"axis values ({(kz / z_all.size if z_all.size else math.nan):.2f}, Wilson 95 % "
        f"{lo_z:.2f}-{hi_z:.2f}; nominal 0.95); the 6-dof 95 % region of the covariance holds "
        f"{k}/{len(n_cov)} truths (Wilson {lo:.2f}-{hi:.2f}). A default run has few photos, so "
        "these intervals are wide; --full narrows them.",
    ]
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    ys = np.arange(len(groups))
    for j, g in enumerate(groups):
        gr = [r for r in _select(rs, group=g) if r["returned"]]
        axes[0].plot([r["center_err_m"] for r in gr], [j] * len(gr), "o", color="C0", ms=4)
        axes[0].plot([math.sqrt(r["std_x"] ** 2 + r["std_y"] ** 2 + r["std_z"] ** 2)
                      for r in gr], [j] * len(gr), "|", color="C3", ms=10)  # fmt: skip
        for r in _select(rs, group=g):
            if not r["returned"]:
                axes[0].plot([1e-3], [j], "x", color="k")
    axes[0].set_xscale("log")
    axes[0].set_yticks(ys, groups, fontsize=7)
    axes[0].set_xlabel("centre error (o) and reported centre sigma (|), m; x = failed")
    if z_all.size:
        from scipy.stats import norm

        zs = np.sort(np.clip(z_all, -6, 6))
        axes[1].plot(norm.ppf((np.arange(zs.size) + 0.5) / zs.size), zs, ".", ms=4)
    axes[1].plot([-3, 3], [-3, 3], "k--", lw=1)
    axes[1].set_xlabel("N(0, 1) quantile")
    axes[1].set_ylabel("error / reported sigma (all axes)")
    fig.tight_layout()
    return Section(
        "Beyond the paper: image-level suites on rendered photos of the sample scene",
        text,
        [table],
        [("image.png", "Image-level suites: errors against reported sigmas, and z quantiles",
          _png(fig))],
    )  # fmt: skip
