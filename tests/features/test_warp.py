"""Pose-warped ortho chips against photos rendered independently by a plane homography."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _feature_scenes import (
    CRS_UTM,
    RES,
    X0,
    Y0,
    Z0,
    make_rasters,
    render,
    truth_homography,
)
from affine import Affine

from georeg.camera import Camera, Pose
from georeg.features.warp import fit_local_plane, warp_template
from georeg.geo.raster import Raster


def look_at(heading: float, pitch: float, height: float, target=(500400.0, 4200400.0)) -> Pose:
    R = Pose.from_heading_pitch_roll([0, 0, 0], heading, pitch, 0.0).R
    axis = R[2]
    C = np.array([target[0], target[1], Z0]) - height / -axis[2] * axis
    return Pose(R, C)


def ground_point(camera: Camera, pose: Pose, uv) -> np.ndarray:
    d = pose.R.T @ np.append(camera.normalized(np.asarray(uv, float)[None])[0], 1.0)
    return pose.center + d * (Z0 - pose.center[2]) / d[2]


CAM = Camera(600.0, size=(480, 360))
# Template-centre pixels chosen so the 64 x 64 template sits on whole photo pixels.
UVS = [(240.5, 180.5), (60.5, 60.5), (420.5, 300.5), (400.5, 50.5), (70.5, 310.5)]


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    return float(cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0])


@pytest.mark.parametrize(("heading", "pitch"), [(0.0, 0.0), (130.0, 40.0), (250.0, 25.0)])
def test_template_at_true_pose_matches_photo(heading, pitch):
    ortho, dem = make_rasters()
    pose = look_at(heading, pitch, 400.0)
    photo = render(ortho, CAM, pose)
    for uv in UVS:
        X = ground_point(CAM, pose, uv)
        wt = warp_template(X, pose, CAM, ortho, dem, size=64)
        assert wt.mask.all()
        o = np.round(wt.origin).astype(int)
        assert np.allclose(wt.origin, o)
        patch = photo[o[1] : o[1] + 64, o[0] : o[0] + 64]
        assert ncc(patch, wt.template) > 0.95, (uv, heading, pitch)


def test_homography_equals_independent_truth():
    ortho, dem = make_rasters()
    pose = look_at(130.0, 40.0, 400.0)
    X = ground_point(CAM, pose, (300.0, 200.0))
    wt = warp_template(X, pose, CAM, ortho, dem, size=32)
    Ht = np.linalg.inv(truth_homography(ortho, CAM.K, pose))  # photo -> ortho pixel
    uv = np.array([[0, 0, 1], [479, 0, 1], [240, 180, 1], [17, 355, 1]], float)
    a = uv @ wt.H.T
    b = uv @ Ht.T
    assert np.allclose(a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:], atol=1e-6)
    # Nadir from 400 m with f = 600: 2/3 m per photo pixel over a 0.5 m ortho.
    wt0 = warp_template(X, look_at(0, 0, 400.0), CAM, ortho, dem, size=32)
    assert wt0.scale == pytest.approx((400.0 / 600.0) / RES, rel=1e-6)


def test_antialiasing_helps_when_ortho_is_much_finer():
    # Fine texture on a 0.125 m ortho seen at ~0.67 m / px: without the prefilter the template
    # aliases, the photo (box-averaged camera pixels) does not.
    ortho, dem = make_rasters(seed=1, res=0.125, size=3200, sigmas=(0.8, 2.5, 8.0))
    pose = look_at(30.0, 0.0, 400.0, target=(X0 + 200.0, Y0 - 200.0))
    photo = render(ortho, CAM, pose, ss=6)
    good, bad = [], []
    for uv in UVS[:3]:
        X = ground_point(CAM, pose, uv)
        wa = warp_template(X, pose, CAM, ortho, dem, size=64)
        wn = warp_template(X, pose, CAM, ortho, dem, size=64, antialias=False)
        o = np.round(wa.origin).astype(int)
        patch = photo[o[1] : o[1] + 64, o[0] : o[0] + 64]
        good.append(ncc(patch, wa.template))
        bad.append(ncc(patch, wn.template))
    assert min(good) > 0.95
    assert np.mean(good) > np.mean(bad) + 0.02


def test_nodata_is_masked_and_distortion_is_followed():
    ortho, dem = make_rasters()
    pose = look_at(0.0, 0.0, 400.0)
    X = ground_point(CAM, pose, (240.5, 180.5))
    r, c = ortho.map_to_pixel(X[0], X[1])
    ortho.valid[: int(r), :] = False  # everything north of the landmark is nodata
    wt = warp_template(X, pose, CAM, ortho, dem, size=64)
    # Nadir, heading 0: image-up is north, so the top half of the template is invalid.
    assert not wt.mask[:30].any()
    assert wt.mask[34:].all()
    assert np.all(wt.template[~wt.mask] == 0)

    ortho, dem = make_rasters()
    cam_d = Camera(600.0, size=(480, 360), distortion={"k1": -0.15, "k2": 0.05})
    # Photo with distortion: every distorted pixel looks along its undistorted ray.
    v, u = np.mgrid[0:360, 0:480].astype(float)
    ideal = cam_d.undistort_points(np.column_stack([u.ravel(), v.ravel()]))
    Hm = np.linalg.inv(truth_homography(ortho, cam_d.K, pose))
    p = np.column_stack([ideal, np.ones(len(ideal))]) @ Hm.T
    mx = (p[:, 0] / p[:, 2]).reshape(360, 480).astype(np.float32)
    my = (p[:, 1] / p[:, 2]).reshape(360, 480).astype(np.float32)
    photo = cv2.remap(ortho.data, mx, my, cv2.INTER_LINEAR)
    for uv in [(60.5, 60.5), (420.5, 300.5)]:  # corners, where distortion is largest
        X = ground_point(cam_d, pose, uv)
        wt = warp_template(X, pose, cam_d, ortho, dem, size=64)
        o = np.round(wt.origin).astype(int)
        patch = photo[o[1] : o[1] + 64, o[0] : o[0] + 64]
        assert ncc(patch, wt.template) > 0.98
        flat = warp_template(X, pose, cam_d.without_distortion(), ortho, dem, size=64)
        assert ncc(patch, wt.template) > ncc(patch, flat.template)


def test_local_plane_recovers_tilted_dem():
    n = 50
    rows, cols = np.mgrid[0:n, 0:n].astype(float)
    T = Affine(10.0, 0, X0, 0, -10.0, Y0)
    xs, ys = T.c + 10 * (cols + 0.5), T.f - 10 * (rows + 0.5)
    z = 200.0 + 0.05 * (xs - X0) - 0.02 * (ys - Y0)
    dem = Raster(z.astype(np.float32), np.ones((n, n), bool), T, CRS_UTM)
    x, y = X0 + 240.0, Y0 - 260.0
    pl = fit_local_plane(dem, x, y, 60.0)
    assert pl.ok
    assert pl.gx == pytest.approx(0.05, abs=1e-4)
    assert pl.gy == pytest.approx(-0.02, abs=1e-4)
    assert pl.z0 == pytest.approx(200.0 + 0.05 * 240 + 0.02 * 260, abs=0.05)
    assert pl.rms < 0.05
    dem.valid[:] = False
    assert not fit_local_plane(dem, x, y, 60.0).ok
