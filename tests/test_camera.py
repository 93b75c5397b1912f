"""Camera intrinsics, distortion and JSON format."""

import json

import numpy as np
import pytest

from georeg import Camera, InputError, Pose


def test_principal_point_default_is_pixel_centre_of_image_centre():
    cam = Camera(1000.0, size=(2000, 1000))
    assert cam.pp == (999.5, 499.5)


def test_from_metric():
    cam = Camera.from_metric(120.0, 0.012, (640, 1152))
    assert cam.fx == pytest.approx(10000.0) and cam.fy == pytest.approx(10000.0)
    cam = Camera.from_metric(120.0, (0.144, 0.144), (640, 1152))
    assert cam.f == pytest.approx(120 / 0.144)


def test_distortion_round_trip_and_known_value():
    cam = Camera(1000.0, (500.0, 400.0), distortion={"k1": 0.1, "p1": 0.01})
    # Analytic: a point on the x axis at x = 0.2 -> r2 = .04, radial = 1.004; p1 adds p1*r2 to y.
    uv = cam.pixels(np.array([[0.2, 0.0]]))[0]
    np.testing.assert_allclose(uv, [500 + 1000 * 0.2 * 1.004, 400 + 1000 * 0.01 * 0.04])
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 900, size=(200, 2))
    np.testing.assert_allclose(cam.pixels(cam.normalized(pts)), pts, atol=1e-9)


def test_bearings_are_unit_and_point_along_axis_at_pp():
    cam = Camera(800.0, (320.0, 240.0))
    b = cam.bearings([[320.0, 240.0], [1120.0, 240.0]])
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.0)
    np.testing.assert_allclose(b[0], [0, 0, 1])
    np.testing.assert_allclose(b[1], [np.sqrt(0.5), 0, np.sqrt(0.5)])


def test_json_round_trip(tmp_path):
    cam = Camera((1000.0, 1001.0), (10.0, 20.0), (640, 480), distortion=(0.1, 0, 0, 0, 0.001))
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(cam.to_dict()))
    assert Camera.from_json(p) == cam
    p.write_text(json.dumps({"focal_mm": 120, "pixel_mm": 0.012, "size": [640, 1152]}))
    assert Camera.from_json(p).fx == pytest.approx(10000)


@pytest.mark.parametrize(
    "content, needle",
    [
        ("{", "not valid JSON"),
        ('{"principal_point": [1, 2]}', "focal_px"),
        ('{"focal_px": -3, "size": [10, 10]}', "focal_px"),
        ('{"focal_px": 100, "size": [10, 10], "distortion": {"k9": 1}}', "k9"),
    ],
)
def test_bad_camera_files_name_the_problem(tmp_path, content, needle):
    p = tmp_path / "cam.json"
    p.write_text(content)
    with pytest.raises(InputError, match=needle) as e:
        Camera.from_json(p)
    assert str(p) in str(e.value)


def test_pose_validates_and_reports_behind_camera_as_nan():
    with pytest.raises(InputError):
        Pose(np.eye(3) * 2, np.zeros(3))
    pose = Pose(np.eye(3), np.zeros(3))
    uv = pose.project([[0, 0, -1.0], [0, 0, 1.0]], Camera(100.0, (0.0, 0.0)))
    assert np.all(np.isnan(uv[0])) and np.allclose(uv[1], 0)


def test_opencv_distcoeffs_array_is_refused_not_misread() -> None:
    """OpenCV's (1, 5) distCoeffs (k1, k2, p1, p2, k3) were flattened and read as georeg's
    order (k1, k2, k3, p1, p2): p1 became k3 and k3 became p2, silently."""
    dist = np.array([[-0.1, 0.02, 1e-3, -5e-4, 0.001]])
    for d in (dist, dist.T):
        with pytest.raises(InputError, match=r"looks like OpenCV's distCoeffs.*\(k1, k2, p1, p2"):
            Camera(1000.0, size=(1000, 800), distortion=d)
    with pytest.raises(InputError, match=r"OpenCV's distCoeffs are in another order"):
        Camera(1000.0, size=(1000, 800), distortion=dist.ravel()[:4])
    by_name = Camera(
        1000.0,
        size=(1000, 800),
        distortion=dict(zip(("k1", "k2", "p1", "p2", "k3"), dist.ravel(), strict=True)),
    )
    assert (by_name.dist.p1, by_name.dist.k3) == (1e-3, 0.001)


def test_a_camera_without_size_or_principal_point_asks_for_the_size() -> None:
    """{"focal_px": 1451} alone: the message asked for the principal point, which defaults to
    the centre; what is missing is the size that centre is taken from."""
    with pytest.raises(InputError, match=r"neither size nor principal_point: give 'size'"):
        Camera(focal_px=1451.0)
    assert Camera(focal_px=1451.0, size=(1500, 1000)).pp == (749.5, 499.5)
