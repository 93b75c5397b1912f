"""Benchmark georeg.resect against poselib, pycolmap and OpenCV on synthetic aerial LDPs.

Run::

    python bench/bench_resect.py            # full grid, 50 trials per setting (~7 min)
    python bench/bench_resect.py --quick    # a short run
    python bench/bench_resect.py --trials 10 --json out.json

Every method sees the same seeded problems (``georeg.problems.aerial_problem``) with raw,
UTM-sized map coordinates, as users pass them; how a method copes with them is part of what is
measured. Problems and their least-squares floors are generated before any timing; each call is
timed alone with ``time.perf_counter`` after one warm-up call per method.

A run is a *success* when the returned pose is within 5 m (centre) and 0.5 degrees (attitude) of
the truth; a returned pose that is not a success is *wrong*; a method that signals failure (an
exception such as georeg.ResectionError, ``None``, ``retval`` False) has *refused*. Refusing is
the correct answer when the true inliers are too few to determine a pose (m = 30, w = 0.1 has
three).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import georeg
from georeg import Pose
from georeg.problems import LDProblem, aerial_problem, ls_floor

MAX_ERROR_PX = 4.0  # peers' inlier threshold (about 4 sigma at sigma = 1 px)
CONFIDENCE = 0.99
MAX_ITERATIONS = 10000  # peers' iteration cap, high enough for w = 0.1 at 99 % confidence
CENTER_TOL_M = 5.0
ROT_TOL_DEG = 0.5

# A method takes (problem, seed) and returns a Pose, or None when it refuses. It must do nothing
# but call the library and convert its answer (the conversion is cheap and timed with it).
Method = Callable[[LDProblem, int], Pose | None]


class Refused(Exception):
    """Raised by a wrapper when its library signals failure."""


# -- methods ---------------------------------------------------------------------------------


def _resect_fn() -> Callable[..., Any] | None:
    fn: Callable[..., Any] | None = getattr(georeg, "resect", None)
    if fn is None:
        try:
            mod = importlib.import_module("georeg.pnp.resect")
        except ImportError:
            return None
        fn = getattr(mod, "resect", None)
    return fn


def make_resect() -> tuple[Method, dict[str, Any]] | None:
    resect = _resect_fn()
    if resect is None:
        return None
    refusal = getattr(georeg, "ResectionError", georeg.errors.ResectionError)
    extra: dict[str, Any] = {"trials": []}

    def run(p: LDProblem, seed: int) -> Pose | None:
        try:
            res = resect(p.world, p.image, p.camera, sigma_px=p.sigma_px, seed=seed)
        except refusal:
            return None
        extra["trials"].append(getattr(res, "trials", np.nan))
        return res.pose

    return run, extra


def make_poselib() -> Method | None:
    try:
        import poselib
    except ImportError:
        return None

    def run(p: LDProblem, seed: int) -> Pose | None:
        cam = p.camera
        cam_dict = {
            "model": "PINHOLE",
            "width": cam.size[0],  # type: ignore[index]
            "height": cam.size[1],  # type: ignore[index]
            "params": [cam.fx, cam.fy, cam.pp[0], cam.pp[1]],
        }
        ransac = {
            "max_reproj_error": MAX_ERROR_PX,
            "success_prob": CONFIDENCE,
            "max_iterations": MAX_ITERATIONS,
            "seed": seed,
        }
        pose, info = poselib.estimate_absolute_pose(p.image, p.world, cam_dict, ransac, {})
        if info.get("num_inliers", 0) < 3:
            return None
        return Pose.from_Rt(pose.R, pose.t)

    return run


def make_pycolmap() -> Method | None:
    try:
        import pycolmap
    except ImportError:
        return None

    def run(p: LDProblem, seed: int) -> Pose | None:
        cam = p.camera
        pc = pycolmap.Camera(
            model="PINHOLE",
            width=cam.size[0],  # type: ignore[index]
            height=cam.size[1],  # type: ignore[index]
            params=[cam.fx, cam.fy, cam.pp[0], cam.pp[1]],
        )
        opts = pycolmap.AbsolutePoseEstimationOptions()
        opts.ransac.max_error = MAX_ERROR_PX
        opts.ransac.random_seed = seed
        res = pycolmap.estimate_and_refine_absolute_pose(p.image, p.world, pc, opts)
        if res is None:
            return None
        T = np.asarray(res["cam_from_world"].matrix())
        return Pose.from_Rt(T[:, :3], T[:, 3])

    return run


def _cv2_pose(rvec: Any, tvec: Any) -> Pose:
    import cv2

    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
    return Pose.from_Rt(R, np.asarray(tvec, dtype=float).ravel())


def make_cv2_sqpnp() -> Method | None:
    try:
        import cv2
    except ImportError:
        return None

    def run(p: LDProblem, seed: int) -> Pose | None:
        cv2.setRNGSeed(seed)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            p.world,
            p.image,
            p.camera.K,
            None,
            iterationsCount=MAX_ITERATIONS,
            reprojectionError=MAX_ERROR_PX,
            confidence=CONFIDENCE,
            flags=cv2.SOLVEPNP_SQPNP,
        )
        if not ok:
            return None
        return _cv2_pose(rvec, tvec)

    return run


def make_cv2_magsac() -> Method | None:
    try:
        import cv2
    except ImportError:
        return None

    def run(p: LDProblem, seed: int) -> Pose | None:
        # The UsacParams overload, configured as OpenCV's USAC_MAGSAC preset.
        prm = cv2.UsacParams()
        prm.threshold = MAX_ERROR_PX
        prm.confidence = CONFIDENCE
        prm.maxIterations = MAX_ITERATIONS
        prm.score = cv2.SCORE_METHOD_MAGSAC
        prm.loMethod = cv2.LOCAL_OPTIM_SIGMA
        prm.sampler = cv2.SAMPLING_UNIFORM
        prm.final_polisher = cv2.MAGSAC
        prm.randomGeneratorState = seed
        ok, _, rvec, tvec, inl = cv2.solvePnPRansac(p.world, p.image, p.camera.K, None, params=prm)
        if not ok:
            return None
        return _cv2_pose(rvec, tvec)

    return run


# -- running ---------------------------------------------------------------------------------


@dataclass
class Stats:
    success: list[bool] = field(default_factory=list)
    wrong: list[bool] = field(default_factory=list)
    refused: list[bool] = field(default_factory=list)
    errored: list[str] = field(default_factory=list)
    center_err: list[float] = field(default_factory=list)  # NaN unless returned
    rot_err: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)


def setting_seed(m: int, w: float, view: str) -> int:
    return zlib.crc32(f"bench_resect/{m}/{w:.3f}/{view}".encode()) % (2**31 - 20000)


def run_setting(
    methods: dict[str, Method], m: int, w: float, view: str, trials: int
) -> dict[str, Any]:
    base = setting_seed(m, w, view)
    problems = [aerial_problem(m, w, view=view, seed=base + i) for i in range(trials)]  # type: ignore[arg-type]
    floors: list[float] = []
    floor_rot: list[float] = []
    for p in problems:
        if p.n_inliers >= 6:
            dc, dr = p.pose_error(ls_floor(p))
        else:
            dc = dr = math.nan  # the pose is not determined by the good points alone
        floors.append(dc)
        floor_rot.append(dr)
    stats = {name: Stats() for name in methods}
    for i, p in enumerate(problems):
        for name, fn in methods.items():
            st = stats[name]
            t0 = time.perf_counter()
            try:
                pose = fn(p, 1000 + i)
                err = None
            except Exception as e:  # a crash counts as a refusal, and is reported
                pose, err = None, f"{type(e).__name__}: {e}"
            st.seconds.append(time.perf_counter() - t0)
            if err is not None:
                st.errored.append(err)
            if pose is None:
                st.refused.append(True)
                st.success.append(False)
                st.wrong.append(False)
                st.center_err.append(math.nan)
                st.rot_err.append(math.nan)
                continue
            dc, dr = p.pose_error(pose)
            ok = dc < CENTER_TOL_M and dr < ROT_TOL_DEG
            st.refused.append(False)
            st.success.append(ok)
            st.wrong.append(not ok)
            st.center_err.append(dc)
            st.rot_err.append(dr)
    return {
        "m": m,
        "w": w,
        "view": view,
        "trials": trials,
        "n_inliers": int(problems[0].n_inliers),
        "floor": floors,
        "floor_rot": floor_rot,
        "stats": stats,
    }


def _median(x: list[float] | np.ndarray) -> float:
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else math.nan


def summarize(res: dict[str, Any], has_resect: bool) -> dict[str, Any]:
    stats: dict[str, Stats] = res["stats"]
    floor = np.asarray(res["floor"])
    out: dict[str, Any] = {k: res[k] for k in ("m", "w", "view", "trials", "n_inliers")}
    out["floor_median_m"] = _median(floor)
    # How often the least-squares pose on the true inliers is itself a "success": the best
    # success count any estimator can expect (few good points leave metres of error).
    with np.errstate(invalid="ignore"):
        fs = (floor < CENTER_TOL_M) & (np.asarray(res["floor_rot"]) < ROT_TOL_DEG)
    out["floor_success"] = int(fs.sum())
    out["methods"] = {}
    for name, st in stats.items():
        succ = np.asarray(st.success)
        ce = np.asarray(st.center_err)
        row: dict[str, Any] = {
            "success": int(succ.sum()),
            "wrong": int(np.sum(st.wrong)),
            "refused": int(np.sum(st.refused)),
            "errors": sorted(set(st.errored))[:3],
            "median_center_err_m": _median(ce[succ]),
            "median_rot_err_deg": _median(np.asarray(st.rot_err)[succ]),
            "floor_on_successes_m": _median(floor[succ]),
            "median_ms": 1000.0 * _median(st.seconds),
        }
        if has_resect and name != "resect":
            ratio = np.asarray(stats["resect"].seconds) / np.asarray(st.seconds)
            row["median_ratio_resect_over_peer"] = _median(ratio)
        out["methods"][name] = row
    return out


def print_setting(s: dict[str, Any]) -> None:
    print(
        f"\n== m={s['m']:<5d} w={s['w']:.2f} {s['view']:<8s} trials={s['trials']}  "
        f"true inliers={s['n_inliers']}  LS-on-true-inliers floor: median centre err "
        f"{s['floor_median_m']:.3f} m, success {s['floor_success']}/{s['trials']}"
    )
    print(
        f"   {'method':<14s}{'success':>9s}{'med err m':>11s}{'floor m':>9s}{'med rot°':>10s}"
        f"{'wrong':>7s}{'refused':>9s}{'med ms':>9s}{'resect/peer':>13s}"
    )
    for name, r in s["methods"].items():
        ratio = r.get("median_ratio_resect_over_peer")
        rs = f"{ratio:13.2f}" if ratio is not None else f"{'-':>13s}"
        print(
            f"   {name:<14s}{r['success']:>5d}/{s['trials']:<3d}{r['median_center_err_m']:11.3f}"
            f"{r['floor_on_successes_m']:9.3f}{r['median_rot_err_deg']:10.4f}{r['wrong']:7d}"
            f"{r['refused']:9d}{r['median_ms']:9.2f}{rs}"
        )
        for e in r["errors"]:
            print(f"      ! {name} raised {e[:100]}")
    sys.stdout.flush()


def geomean(x: list[float]) -> float:
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a) & (a > 0)]
    return float(np.exp(np.mean(np.log(a)))) if a.size else math.nan


def verdict(summary: list[dict[str, Any]], has_resect: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    peers = [n for n in summary[0]["methods"] if n != "resect"] if summary else []
    if not has_resect:
        print("\ngeoreg.resect is not available: peers only, no targets checked.")
        return out
    for peer in ("pycolmap", "poselib"):
        if peer in peers:
            out[f"geomean_ratio_{peer}"] = geomean(
                [s["methods"][peer].get("median_ratio_resect_over_peer", math.nan) for s in summary]
            )
    succ_ok, err_ok, refuse_ok = True, True, True
    notes: list[str] = []
    for s in summary:
        r = s["methods"]["resect"]
        tag = f"m={s['m']} w={s['w']:.2f} {s['view']}"
        best = max((s["methods"][p]["success"] for p in peers), default=0)
        if r["success"] < best:
            succ_ok = False
            notes.append(f"success {r['success']} < best peer {best} at {tag}")
        e, f = r["median_center_err_m"], r["floor_on_successes_m"]
        if math.isfinite(e) and math.isfinite(f) and e > 1.05 * f:
            err_ok = False
            notes.append(f"median err {e:.3f} m > 1.05 x floor {f:.3f} m at {tag}")
        if s["m"] == 30 and abs(s["w"] - 0.1) < 1e-9 and r["wrong"] > 0:
            refuse_ok = False
            notes.append(f"{r['wrong']} wrong pose(s) instead of refusal at {tag}")
    g = out.get("geomean_ratio_pycolmap", math.nan)
    out.update(
        success_ge_best_peer=succ_ok,
        error_within_5pct_of_floor=err_ok,
        geomean_ratio_pycolmap_le_1_5=bool(math.isfinite(g) and g <= 1.5),
        refuses_at_m30_w01=refuse_ok,
        notes=notes,
    )
    print("\n== Targets")
    for peer in ("pycolmap", "poselib"):
        k = f"geomean_ratio_{peer}"
        if k in out:
            print(f"   geometric-mean time ratio resect/{peer}: {out[k]:.2f}")
    for k in (
        "success_ge_best_peer",
        "error_within_5pct_of_floor",
        "geomean_ratio_pycolmap_le_1_5",
        "refuses_at_m30_w01",
    ):
        print(f"   {k:<34s} {'HOLDS' if out[k] else 'FAILS'}")
    for n in notes:
        print(f"     - {n}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=None, help="trials per setting (default 50)")
    ap.add_argument("--quick", action="store_true", help="short run: 3 trials, fewer settings")
    ap.add_argument("--m", type=int, nargs="+", default=None, help="numbers of correspondences")
    ap.add_argument("--w", type=float, nargs="+", default=None, help="good fractions")
    ap.add_argument("--views", nargs="+", default=None, choices=["nadir", "oblique"])
    ap.add_argument("--methods", nargs="+", default=None, help="subset of methods to run")
    ap.add_argument("--json", type=Path, default=None, help="write the table to this JSON file")
    a = ap.parse_args(argv)

    ms = a.m or ([30, 200] if a.quick else [30, 200, 1000])
    ws = a.w or ([0.8, 0.4, 0.1] if a.quick else [0.8, 0.4, 0.2, 0.1])
    views = a.views or ["nadir", "oblique"]
    trials = a.trials or (3 if a.quick else 50)

    methods: dict[str, Method] = {}
    resect_extra: dict[str, Any] | None = None
    r = make_resect()
    if r is not None:
        methods["resect"], resect_extra = r
    else:
        print("note: georeg.resect not found, skipping it")
    for name, make in (
        ("poselib", make_poselib),
        ("pycolmap", make_pycolmap),
        ("cv2_sqpnp", make_cv2_sqpnp),
        ("cv2_magsac", make_cv2_magsac),
    ):
        fn = make()
        if fn is None:
            print(f"note: {name} is not installed, skipping it")
        else:
            methods[name] = fn
    if a.methods:
        methods = {k: v for k, v in methods.items() if k in a.methods}
    has_resect = "resect" in methods

    # Warm-up: import-time and first-call costs stay out of the timings.
    warm = aerial_problem(100, 0.5, view="nadir", seed=12345)
    for fn in methods.values():
        try:
            fn(warm, 0)
        except Exception:
            pass
    if resect_extra is not None:
        resect_extra["trials"].clear()

    print(
        f"bench_resect: georeg {georeg.__version__}; peers at max error {MAX_ERROR_PX} px, "
        f"confidence {CONFIDENCE}, iteration cap {MAX_ITERATIONS}; success = centre < "
        f"{CENTER_TOL_M} m and attitude < {ROT_TOL_DEG} deg"
    )
    summary: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    for m in ms:
        for w in ws:
            for view in views:
                s = summarize(run_setting(methods, m, w, view, trials), has_resect)
                print_setting(s)
                summary.append(s)
    print(f"\n(total bench time {time.perf_counter() - t_start:.1f} s)")
    if resect_extra is not None and resect_extra["trials"]:
        print(f"resect median RANSAC trials: {_median(resect_extra['trials']):.0f}")
    targets = verdict(summary, has_resect)
    if a.json is not None:
        a.json.write_text(json.dumps({"settings": summary, "targets": targets}, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
