"""Landmark matching on synthetic flat-terrain scenes with a known pose."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _feature_scenes import X0, Y0, Z0, make_rasters, render, texture

from georeg.camera import Camera, Pose
from georeg.features.landmarks import Landmark
from georeg.features.matching import match_landmarks, search_ellipses, second_peak
from georeg.features.warp import warp_template

CAM = Camera(600.0, size=(480, 360))


def look_at(heading: float, pitch: float, height: float) -> Pose:
    R = Pose.from_heading_pitch_roll([0, 0, 0], heading, pitch, 0.0).R
    C = np.array([X0 + 400.0, Y0 - 400.0, Z0]) - height / -R[2, 2] * R[2]
    return Pose(R, C)


def ground_point(pose: Pose, uv) -> np.ndarray:
    d = pose.R.T @ np.append(CAM.normalized(np.asarray(uv, float)[None])[0], 1.0)
    return pose.center + d * (Z0 - pose.center[2]) / d[2]


def perturbed(pose: Pose, dxy=(42.4, -42.4), dz=5.0) -> Pose:
    """Approximate pose: 60 m horizontal offset and a 3 deg rotation about a tilted axis."""
    axis = np.array([1.0, -2.0, 0.5])
    axis /= np.linalg.norm(axis)
    from georeg.rotation import rotvec_to_matrix

    dR = rotvec_to_matrix(np.radians(3.0) * axis)
    return Pose(dR @ pose.R, pose.center + np.array([dxy[0], dxy[1], dz]))


GRID = [(u, v) for u in (60.0, 170.0, 300.0, 420.0) for v in (55.0, 180.0, 305.0)]


@pytest.mark.parametrize(("heading", "pitch"), [(0.0, 0.0), (130.0, 40.0)])
def test_all_textured_landmarks_matched_subpixel(heading, pitch):
    ortho, dem = make_rasters()
    pose = look_at(heading, pitch, 400.0)
    photo = render(ortho, CAM, pose)
    photo += np.random.default_rng(1).normal(0, 2.0, photo.shape).astype(np.float32)
    lms = [Landmark(f"L{i}", *ground_point(pose, uv)) for i, uv in enumerate(GRID)]
    approx = perturbed(pose)
    from georeg.rotation import rotation_angle_deg

    assert rotation_angle_deg(approx.R, pose.R) == pytest.approx(3.0)
    calls = []
    ms = match_landmarks(
        photo,
        CAM,
        approx,
        lms,
        ortho,
        dem,
        sigma_xy_m=60.0,
        sigma_z_m=10.0,
        sigma_angle_deg=3.0,
        progress=lambda i, n: calls.append((i, n)),
    )
    assert calls[-1] == (len(lms), len(lms)) and len(calls) == len(lms)
    truth = pose.project(np.array([lm.xyz for lm in lms]), CAM)
    err = np.array([np.hypot(*(m.uv - t)) for m, t in zip(ms, truth, strict=True)])
    assert all(m.ok for m in ms), [(m.landmark_id, m.reason) for m in ms if not m.ok]
    assert np.median(err) < 0.2
    assert err.max() < 0.5
    # The prediction was far off: the search really did the work.
    pred_err = np.array([np.hypot(*(m.uv_pred - t)) for m, t in zip(ms, truth, strict=True)])
    assert np.median(pred_err) > 30
    assert all(m.method == "lsm" and 0 < m.sigma_px < 0.5 for m in ms)
    assert all(m.score > 0.9 and m.ratio < 0.85 for m in ms)


def test_bad_landmarks_are_flagged():
    ortho, dem = make_rasters(seed=2)
    pose = look_at(0.0, 0.0, 400.0)
    uv_flat, uv_changed, uv_rep, uv_nodata = (
        (120.0, 90.0),
        (360.0, 90.0),
        (120.0, 270.0),
        (
            360.0,
            270.0,
        ),
    )
    named = dict(flat=uv_flat, changed=uv_changed, rep=uv_rep, nodata=uv_nodata)
    pts = {k: ground_point(pose, uv) for k, uv in named.items()}
    d = ortho.data
    half = 40  # ortho pixels = 20 m, wider than the 64 px (43 m) template footprint's half
    rc = {k: tuple(int(round(v)) for v in ortho.map_to_pixel(p[0], p[1])) for k, p in pts.items()}
    r, c = rc["flat"]
    d[r - 2 * half : r + 2 * half, c - 2 * half : c + 2 * half] = 128.0
    r, c = rc["rep"]
    yy, xx = np.mgrid[r - 2 * half : r + 2 * half, c - 2 * half : c + 2 * half]
    d[yy, xx] = 128 + 40 * np.sin(2 * np.pi * xx / 9.0) * np.sin(2 * np.pi * yy / 9.0)
    photo = render(ortho, CAM, pose)
    # After the photo was taken: the ground changed at one landmark, the ortho lost another.
    r, c = rc["changed"]
    d[r - 2 * half : r + 2 * half, c - 2 * half : c + 2 * half] = texture(4 * half, 4 * half, 99)
    r, c = rc["nodata"]
    ortho.valid[r - 2 * half : r + 2 * half, c - 2 * half : c + 2 * half] = False
    good = ground_point(pose, (240.0, 180.0))
    lms = [Landmark(k, *p) for k, p in pts.items()] + [
        Landmark("good", *good),
        Landmark("far", good[0] + 2000.0, good[1], Z0),
        Landmark("no_height", X0 - 5000.0, Y0, float("nan")),
    ]
    ms = {m.landmark_id: m for m in match_landmarks(
        photo, CAM, perturbed(pose), lms, ortho, dem, sigma_xy_m=60.0, sigma_angle_deg=3.0
    )}  # fmt: skip
    assert ms["good"].ok
    assert not ms["flat"].ok and "texture" in ms["flat"].reason
    assert not ms["changed"].ok and ms["changed"].reason.startswith("peak ")
    assert ms["changed"].score < 0.5
    assert not ms["nodata"].ok and ms["nodata"].reason.startswith("on nodata")
    assert not ms["far"].ok and ms["far"].reason == "outside photo"
    assert not ms["no_height"].ok and "no DEM height" in ms["no_height"].reason
    # Repetitive texture: either flagged as ambiguous or (by luck) right.
    t_rep = pose.project(pts["rep"][None], CAM)[0]
    m = ms["rep"]
    assert (not m.ok and "ambiguous" in m.reason) or np.hypot(*(m.uv - t_rep)) < 0.5


def test_small_window_override_misses_and_says_so():
    ortho, dem = make_rasters()
    pose = look_at(0.0, 0.0, 400.0)
    photo = render(ortho, CAM, pose)
    lm = Landmark("a", *ground_point(pose, (240.0, 180.0)))
    approx = Pose(pose.R, pose.center + [30.0, 0.0, 0.0])  # 45 px off
    (m,) = match_landmarks(photo, CAM, approx, [lm], ortho, dem, window_px=21)
    assert not m.ok
    (m,) = match_landmarks(photo, CAM, approx, [lm], ortho, dem, window_px=121)
    assert m.ok and np.hypot(*(m.uv - [240.0, 180.0])) < 0.2


def test_search_ellipse_nadir_analytic():
    pose = look_at(0.0, 0.0, 400.0)
    X = ground_point(pose, (239.5, 179.5))[None]
    uv, cov, front = search_ellipses(
        CAM, pose, X, sigma_xy_m=10.0, sigma_z_m=0.0, sigma_angle_deg=0.0
    )
    assert front[0]
    # Nadir, principal point: a 10 m shift of the camera moves the image by f * 10 / 400 px.
    assert np.sqrt(cov[0, 0, 0]) == pytest.approx(600 * 10 / 400, rel=1e-9)
    assert np.sqrt(cov[0, 1, 1]) == pytest.approx(600 * 10 / 400, rel=1e-9)
    _, cov, _ = search_ellipses(CAM, pose, X, sigma_xy_m=0.0, sigma_z_m=0.0, sigma_angle_deg=1.0)
    # A small rotation about the camera x/y axis moves the principal point by f * angle.
    assert np.sqrt(cov[0, 0, 0]) == pytest.approx(600 * np.radians(1.0), rel=1e-6)


def test_second_peak_outside_main_lobe():
    r, c = np.mgrid[0:60, 0:60].astype(float)
    ncc = 0.9 * np.exp(-((r - 20) ** 2 + (c - 20) ** 2) / 8.0) + 0.6 * np.exp(
        -((r - 40) ** 2 + (c - 45) ** 2) / 8.0
    )
    assert second_peak(ncc.astype(np.float32), 20, 20) == pytest.approx(0.6, abs=1e-3)
    one = 0.9 * np.exp(-((r - 20) ** 2 + (c - 20) ** 2) / 8.0)
    # Only the flanks of the main lobe remain: below half the peak.
    assert second_peak(one.astype(np.float32), 20, 20) < 0.45


def test_partially_masked_template_and_distortion():
    ortho, dem = make_rasters(seed=3)
    pose = look_at(0.0, 0.0, 400.0)
    cam = Camera(600.0, size=(480, 360), distortion={"k1": -0.12, "k2": 0.03})
    # Distorted photo, rendered independently: each pixel looks along its undistorted ray.
    t = ortho.transform
    ref = np.array([t.c, t.f, 0.0])
    A = np.array([[t.a, t.b, 0.5 * (t.a + t.b)], [t.d, t.e, 0.5 * (t.d + t.e)], [0, 0, 1.0]])
    R, C = pose.R, pose.center - ref
    Hm = np.linalg.inv(cam.K @ np.column_stack([R[:, 0], R[:, 1], R[:, 2] * Z0 - R @ C]) @ A)
    v, u = np.mgrid[0:360, 0:480].astype(float)
    ideal = cam.undistort_points(np.column_stack([u.ravel(), v.ravel()]))
    p = np.column_stack([ideal, np.ones(len(ideal))]) @ Hm.T
    mx = (p[:, 0] / p[:, 2]).reshape(360, 480).astype(np.float32)
    my = (p[:, 1] / p[:, 2]).reshape(360, 480).astype(np.float32)
    photo = cv2.remap(ortho.data, mx, my, cv2.INTER_LINEAR)

    def ground(uv):
        d = pose.R.T @ np.append(cam.normalized(np.asarray(uv, float)[None])[0], 1.0)
        return pose.center + d * (Z0 - pose.center[2]) / d[2]

    uvs = [(70.0, 60.0), (410.0, 300.0), (240.0, 180.0)]
    lms = [Landmark(f"d{i}", *ground(uv)) for i, uv in enumerate(uvs)]
    # Ortho nodata over the west quarter of the last landmark's template (nadir, north up).
    r, c = ortho.map_to_pixel(lms[2].x, lms[2].y)
    r, c = int(r), int(c)
    ortho.valid[r - 80 : r + 80, c - 150 : c - 21] = False  # template: 85 ortho px across
    approx = Pose(pose.R, pose.center + [6.0, -4.0, 2.0])
    frac = warp_template(lms[2].xyz, approx, cam, ortho, dem, size=64).mask.mean()
    assert 0.65 < frac < 0.85
    ms = match_landmarks(photo, cam, approx, lms, ortho, dem, sigma_xy_m=10.0, sigma_angle_deg=1.0)
    truth = pose.project(np.array([lm.xyz for lm in lms]), cam)
    for m, tr in zip(ms, truth, strict=True):
        assert m.ok, m.reason
        assert np.hypot(*(m.uv - tr)) < 0.2, (m.landmark_id, m.uv - tr)
