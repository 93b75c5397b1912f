"""Benchmark of the feature stage: landmark matching speed and sub-pixel accuracy.

Scene: a 2000 x 2000 photo (f = 2000 px, 1500 m above flat ground, slightly oblique) of a
procedural textured ortho (0.5 m, 4000 x 4000) rendered with ``georeg.synth.render_photo`` (or, with
``--renderer homography``, by the exact plane homography, supersampled 2 x 2). Landmarks come from
:func:`georeg.features.select_landmarks` over the photo footprint; the truth is their
projection through the true pose.

Prints, for 25 / 100 / 400 landmarks: time per photo and per landmark, the ratio to a naive
full-image ``matchTemplate`` per landmark (a few timed, extrapolated) and to the bare cost of
the correlations (64 x 64 template in a 256 x 256 window per landmark), and the sub-pixel error
against truth (median, 90 %) of the parabola and of least-squares matching.

Run: ``python bench/bench_features.py [--quick] [--renderer synth|homography]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
from affine import Affine
from pyproj import CRS

from georeg.camera import Camera, Pose
from georeg.features import match_landmarks, search_ellipses, select_landmarks
from georeg.geo.raster import Raster
from georeg.rotation import rotvec_to_matrix

Z0 = 250.0
RES = 0.5
X0, Y0 = 400000.0, 5600000.0


def texture(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.zeros((n, n), np.float32)
    for s, wgt in ((1.2, 0.6), (3.0, 1.0), (9.0, 1.0), (30.0, 0.8)):
        b = cv2.GaussianBlur(rng.standard_normal((n, n)).astype(np.float32), (0, 0), s)
        out += wgt * b / b.std()
    out = out / out.std() * 35 + 128
    return np.clip(out, 1, 254).astype(np.float32)


def scene(n_ortho: int = 4000):
    crs = CRS.from_epsg(32633)
    ortho = Raster(
        texture(n_ortho, 0),
        np.ones((n_ortho, n_ortho), bool),
        Affine(RES, 0, X0, 0, -RES, Y0),
        crs,
    )
    nd = int(n_ortho * RES / 20) + 3
    dem = Raster(
        np.full((nd, nd), Z0, np.float32),
        np.ones((nd, nd), bool),
        Affine(20.0, 0, X0 - 20, 0, -20.0, Y0 + 20),
        crs,
    )
    return ortho, dem


def render_homography(ortho: Raster, camera: Camera, pose: Pose, ss: int = 2) -> np.ndarray:
    t = ortho.transform
    ref = np.array([t.c, t.f, 0.0])
    A = np.array([[t.a, t.b, 0.5 * (t.a + t.b)], [t.d, t.e, 0.5 * (t.d + t.e)], [0, 0, 1.0]])
    K = camera.K.copy()
    K[:2, :2] *= ss
    K[:2, 2] = ss * K[:2, 2] + (ss - 1) / 2
    R, C = pose.R, pose.center - ref
    H = K @ np.column_stack([R[:, 0], R[:, 1], R[:, 2] * Z0 - R @ C]) @ A
    w, h = camera.size  # type: ignore[misc]
    big = cv2.warpPerspective(ortho.data, H, (w * ss, h * ss), flags=cv2.INTER_LINEAR)
    return cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)


def render(ortho, dem, camera, pose, renderer: str, noise: float, seed: int) -> tuple:
    if renderer == "synth":
        from georeg.synth import render_photo

        img, _ = render_photo(ortho, dem, camera, pose, noise_std=noise, seed=seed)
        return img.astype(np.float32), "georeg.synth.render_photo"
    # The exact plane homography: an independent renderer for flat ground.
    img = render_homography(ortho, camera, pose)
    img += np.random.default_rng(seed).normal(0, noise, img.shape).astype(np.float32)
    return img, "plane homography, 2x2 supersampled"


def footprint(camera: Camera, pose: Pose, margin: float = 80.0) -> np.ndarray:
    w, h = camera.size  # type: ignore[misc]
    uv = np.array([[margin, margin], [w - margin, margin], [w - margin, h - margin],
                   [margin, h - margin]])  # fmt: skip
    d = np.column_stack([camera.normalized(uv), np.ones(4)]) @ pose.R
    lam = (Z0 - pose.center[2]) / d[:, 2]
    return (pose.center + lam[:, None] * d)[:, :2]


def time_it(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="25 and 100 landmarks only")
    ap.add_argument("--renderer", default="synth", choices=["synth", "homography"])
    ap.add_argument("--noise", type=float, default=2.0, help="photo noise std (grey levels)")
    args = ap.parse_args()

    cv2.setNumThreads(cv2.getNumThreads())
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads")
    t0 = time.perf_counter()
    ortho, dem = scene()
    camera = Camera(2000.0, size=(2000, 2000))
    R = Pose.from_heading_pitch_roll([0, 0, 0], 35.0, 8.0, -3.0).R
    target = np.array([X0 + 1000.0, Y0 - 1000.0, Z0])
    pose = Pose(R, target - 1500.0 / -R[2, 2] * R[2])
    photo, how = render(ortho, dem, camera, pose, args.renderer, args.noise, 1)
    print(f"scene: ortho {ortho.shape} at {RES} m, photo {photo.shape} by {how}, "
          f"noise {args.noise} DN ({time.perf_counter() - t0:.1f} s)")  # fmt: skip

    # Approximate pose: 10 m and 0.5 deg off; search windows from sigma 12 m / 0.6 deg, i.e.
    # photo regions of about 250 px square, the 64-in-256 reference size. (OpenCV's
    # matchTemplate cost doubles between 256 and 264 px windows: block-wise DFT.)
    dR = rotvec_to_matrix(np.radians(0.5) * np.array([0.6, -0.8, 0.0]))
    approx = Pose(dR @ pose.R, pose.center + np.array([8.0, -6.0, 3.0]))
    sig = dict(sigma_xy_m=12.0, sigma_z_m=10.0, sigma_angle_deg=0.6)

    counts = (25, 100) if args.quick else (25, 100, 400)
    region = footprint(camera, pose)
    t0 = time.perf_counter()
    all_lms = select_landmarks(ortho, dem, max(counts), region=region, chip_px=48, seed=0)
    t_sel = time.perf_counter() - t0
    print(f"select_landmarks: {len(all_lms)} in {t_sel:.2f} s")
    xyz = np.array([lm.xyz for lm in all_lms])
    _, cov, _ = search_ellipses(camera, approx, xyz, **sig)
    side = 2 * 3.0 * np.sqrt(np.stack([cov[:, 0, 0], cov[:, 1, 1]], -1)) + 64
    print(f"search regions (photo px, median): {np.median(side[:, 0]):.0f} x "
          f"{np.median(side[:, 1]):.0f}")  # fmt: skip

    # Reference costs.
    tpl = photo[1000:1064, 1000:1064].copy()
    win = photo[900:1156, 900:1156].copy()
    t_bare = time_it(lambda: cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED), 50)
    t_full = time_it(lambda: cv2.matchTemplate(photo, tpl, cv2.TM_CCOEFF_NORMED), 3)
    print(f"bare correlation 64x64 in 256x256: {t_bare * 1e3:.3f} ms; "
          f"full-image 64x64 in 2000x2000: {t_full * 1e3:.1f} ms")  # fmt: skip

    rows = []
    for n in counts:
        lms = all_lms[:: max(len(all_lms) // n, 1)][:n]
        truth = pose.project(np.array([lm.xyz for lm in lms]), camera)
        # Best of 3 for the timing (the machine is shared).
        best = np.inf
        ms = []
        for _ in range(3):
            t0 = time.perf_counter()
            ms = match_landmarks(photo, camera, approx, lms, ortho, dem, **sig)
            best = min(best, time.perf_counter() - t0)
        ms_p = match_landmarks(photo, camera, approx, lms, ortho, dem, refine=False, **sig)
        ok = np.array([m.ok for m in ms])
        e_l = np.array([np.hypot(*(m.uv - t)) for m, t in zip(ms, truth, strict=True)])
        e_p = np.array([np.hypot(*(m.uv - t)) for m, t in zip(ms_p, truth, strict=True)])
        okp = np.array([m.ok for m in ms_p])
        sig_px = np.array([m.sigma_px for m in ms])[ok]
        rows.append(
            dict(
                n=len(lms),
                t=best,
                per=best / len(lms),
                naive=t_full / (best / len(lms)),
                bare=(best / len(lms)) / t_bare,
                ok=int(ok.sum()),
                lsm=int(sum(m.method == "lsm" for m in ms)),
                p_med=np.median(e_p[okp]),
                p_90=np.percentile(e_p[okp], 90),
                l_med=np.median(e_l[ok]),
                l_90=np.percentile(e_l[ok], 90),
                l_max=e_l[ok].max(),
                sig=np.median(sig_px),
                wrong=int((e_l[ok] > 1.0).sum()),
            )
        )

    print()
    hdr = (f"{'n':>4} {'photo s':>8} {'ms/lm':>7} {'naive/x':>8} {'x/bare':>7} {'ok':>5} "
           f"{'parab med':>9} {'parab 90%':>9} {'LSM med':>8} {'LSM 90%':>8} {'LSM max':>8} "
           f"{'sigma med':>9} {'>1px':>5}")  # fmt: skip
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['n']:>4} {r['t']:>8.3f} {r['per'] * 1e3:>7.3f} {r['naive']:>8.1f} "
              f"{r['bare']:>7.2f} {r['ok']:>5} {r['p_med']:>9.3f} {r['p_90']:>9.3f} "
              f"{r['l_med']:>8.3f} {r['l_90']:>8.3f} {r['l_max']:>8.3f} {r['sig']:>9.3f} "
              f"{r['wrong']:>5}")  # fmt: skip
    print()
    print("naive/x: full-image matchTemplate per landmark / our time per landmark (target >= 20)")
    print("x/bare:  our time per landmark / bare 64-in-256 matchTemplate (target <= 3)")
    print("errors in px against the true projection (median, 90th percentile, max)")

    # Large uncertainty (coarse-to-fine path): sigma 100 m / 5 deg, approx 60 m / 3 deg off.
    dR = rotvec_to_matrix(np.radians(3.0) * np.array([0.6, -0.8, 0.0]))
    far = Pose(dR @ pose.R, pose.center + np.array([48.0, -36.0, 10.0]))
    lms = all_lms[:: max(len(all_lms) // 100, 1)][:100]
    truth = pose.project(np.array([lm.xyz for lm in lms]), camera)
    t0 = time.perf_counter()
    ms = match_landmarks(photo, camera, far, lms, ortho, dem)
    t = time.perf_counter() - t0
    ms_p = match_landmarks(photo, camera, far, lms, ortho, dem, refine=False)
    ok = np.array([m.ok for m in ms])
    e = np.array([np.hypot(*(m.uv - tt)) for m, tt in zip(ms, truth, strict=True)])
    e_p = np.array([np.hypot(*(m.uv - tt)) for m, tt in zip(ms_p, truth, strict=True)])
    good = ok & (e < 1.0)
    okp = np.array([m.ok for m in ms_p]) & (e_p < 1.0)
    raw = np.array([np.sqrt(np.trace(m.cov) / 2) for m in ms if m.method == "lsm"])
    print(
        f"\nlarge uncertainty (defaults sigma 100 m / 5 deg; pose off 60 m / 3 deg), "
        f"{len(lms)} landmarks: {t:.2f} s ({t / len(lms) * 1e3:.1f} ms/lm, naive/x "
        f"{t_full / (t / len(lms)):.1f}); ok {ok.sum()}, within 1 px among ok {good.sum()}"
    )
    print(
        f"  error px: LSM median {np.median(e[good]):.3f} / 90% {np.percentile(e[good], 90):.3f}"
        f"; parabola median {np.median(e_p[okp]):.3f} / 90% "
        f"{np.percentile(e_p[okp], 90):.3f} (template warped with the approximate pose)"
    )
    print(f"  LSM sigma before the {0.05} px floor: median {np.median(raw):.4f} px")  # fmt: skip


if __name__ == "__main__":
    main()
