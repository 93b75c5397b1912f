"""read_camera: every accepted camera format, detected by content, against the other tools'
documented definitions (formulas written out here independently of georeg/camera_formats.py),
OpenCV's and pycolmap's own projections, and the real Orthority / ODM files."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

import georeg
from georeg import Camera, InputError, read_camera
from georeg.camera import FieldOfViewWarning
from georeg.cli import main
from georeg.problems import aerial_problem

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "orthority_aerial_frames_eo"
NGI_YAML = DATA / "io" / "ngi_int_param.yaml"
ODM_RECONSTRUCTION = DATA / "odm" / "opensfm" / "reconstruction.json"
SAMPLE = ROOT / "sample_imagery"

needs_ngi = pytest.mark.skipif(not NGI_YAML.is_file(), reason=f"{NGI_YAML} absent")
needs_odm = pytest.mark.skipif(
    not ODM_RECONSTRUCTION.is_file(), reason=f"{ODM_RECONSTRUCTION} absent"
)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _camera_points(n: int = 25, seed: int = 0, spread: float = 0.35) -> np.ndarray:
    """Camera-frame points (n, 3) in front of the camera, within +-spread of the axis."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(2.0, 50.0, n)
    xy = rng.uniform(-spread, spread, (n, 2)) * z[:, None]
    return np.column_stack([xy, z])


def _project(cam: Camera, X: np.ndarray) -> np.ndarray:
    return cam.pixels(X[:, :2] / X[:, 2:3])


# ---------------------------------------------------------------------------------------------
# 1. georeg camera JSON


def test_georeg_json_reads_as_before(tmp_path: Path) -> None:
    raw = json.loads((SAMPLE / "camera.json").read_text())
    cam = read_camera(SAMPLE / "camera.json")
    assert cam.f == raw["focal_px"]
    assert tuple(cam.size) == tuple(raw["size"])
    assert Camera.from_json(SAMPLE / "camera.json") == cam
    # The same content under a YAML name is still georeg's JSON: detection is by content.
    p = _write(tmp_path, "camera.yaml", (SAMPLE / "camera.json").read_text())
    assert read_camera(p) == cam


@pytest.mark.parametrize(
    "fields",
    [
        {"focal_mm": 120.0, "pixel_size_mm": 0.144},
        {"focal_mm": 120.0, "pixel_mm": 0.144},
        {"focal_mm": 120.0, "pixel_size_mm": [0.144, 0.144]},
        {"focal_mm": 120.0, "sensor_size_mm": [92.16, 165.888]},
        {"focal_mm": 120.0, "sensor_size_mm": [92.16, 165.888], "pixel_size_mm": 0.144},
        {"focal_mm": 120.0, "pixel_size_mm": 0.144, "focal_px": 833.3},
    ],
    ids=["pixel_size_mm", "pixel_mm", "pixel-pair", "sensor", "sensor+pixel", "with-focal_px"],
)
def test_georeg_json_metric_focal(tmp_path: Path, fields: dict) -> None:
    p = _write(tmp_path, "cam.json", json.dumps({**fields, "size": [640, 1152]}))
    cam = read_camera(p)
    # 92.16 mm / 640 px = 165.888 mm / 1152 px = 0.144 mm per pixel; 120 / 0.144 = 833.33 px.
    assert cam.fx == pytest.approx(120 / 0.144, rel=1e-12)
    assert cam.fy == pytest.approx(120 / 0.144, rel=1e-12)
    assert cam.pp == (319.5, 575.5)


@pytest.mark.parametrize(
    "fields, words",
    [
        ({"focal_mm": 120.0, "size": [640, 1152]}, ["focal_mm", "pixel_size_mm"]),
        ({"focal_mm": 120.0, "sensor_size_mm": [92.16, 165.888]}, ["size is required"]),
        (
            {
                "focal_mm": 120.0,
                "pixel_size_mm": 0.012,
                "sensor_size_mm": [92.16, 165.888],
                "size": [640, 1152],
            },
            ["pixel_size_mm", "sensor_size_mm", "disagree"],
        ),
        (
            {"focal_mm": 120.0, "pixel_size_mm": 0.144, "focal_px": 120, "size": [640, 1152]},
            ["focal_px", "disagree", "in mm"],
        ),
        (
            {"focal_mm": 120.0, "pixel_size_mm": -1.0, "size": [640, 1152]},
            ["pixel_size_mm", "positive"],
        ),
        (
            {"focal_mm": 120.0, "sensor_size_mm": 92.16, "size": [640, 1152]},
            ["sensor_size_mm", "[w, h]"],
        ),
        (
            {"focal_mm": 120.0, "pixel_size_mm": "0.144", "size": [640, 1152]},
            ["pixel_size_mm", "number"],
        ),
    ],
    ids=[
        "no-pitch",
        "sensor-no-size",
        "pitch-disagree",
        "focal-disagree",
        "negative",
        "sensor-1",
        "str",
    ],
)
def test_georeg_json_metric_errors(tmp_path: Path, fields: dict, words: list[str]) -> None:
    p = _write(tmp_path, "cam.json", json.dumps(fields))
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert str(p) in msg and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


_SAME_SCHEMA = [
    {"focal_mm": 100.5, "pixel_size_mm": 0.06927, "size": [1500, 1000]},
    {"focal_mm": 100.5, "pixel_mm": 0.06927, "size": [1500, 1000]},
    {"focal_mm": 100.5, "sensor_size_mm": [103.9, 69.27], "size": [1500, 1000]},
    {"focal_px": 1000, "focal_mm": 100.5, "pixel_mm": 0.06927, "size": [1500, 1000]},
    {"focal_px": 1000, "focal_mm": 100.5, "size": [1500, 1000]},  # focal_mm: information
    {"focal_px": [1000, 1001], "principal_point": [750, 499.5], "size": [1500, 1000]},
    {"focal_px": 1000, "size": [1500, 1000], "distortion": {"k1": -0.01}},
    {"focal_px": "1000", "size": [1500, 1000]},
    {"focal_mm": "100.5", "pixel_size_mm": 0.06927, "size": [1500, 1000]},
    {"focal_mm": 100.5, "pixel_size_mm": 0.06927},
    {"focal_mm": 100.5, "size": [1500, 1000]},
    {"focal_px": 1000, "fiducials_mm": [[0, 0]]},
]


@pytest.mark.parametrize("d", _SAME_SCHEMA, ids=[str(i) for i in range(len(_SAME_SCHEMA))])
def test_from_dict_and_read_camera_share_the_schema(tmp_path: Path, d: dict) -> None:
    """Camera.from_dict and read_camera of the same georeg camera JSON give the same camera,
    or the same error (Camera.from_dict did not know pixel_size_mm nor sensor_size_mm, and
    took focal_px where read_camera found it disagree with focal_mm / pixel_mm)."""
    p = _write(tmp_path, "cam.json", json.dumps(d))
    try:
        from_file: Camera | str = read_camera(p)
    except InputError as e:
        from_file = str(e).replace(str(p), "SOURCE")
    try:
        from_dict: Camera | str = Camera.from_dict(d, source="SOURCE")
    except InputError as e:
        from_dict = str(e)
    assert from_dict == from_file


def test_from_dict_metric_schema_and_disagreement() -> None:
    cam = Camera.from_dict({"focal_mm": 100.5, "pixel_size_mm": 0.06927, "size": [1500, 1000]})
    assert cam.fx == pytest.approx(100.5 / 0.06927, rel=1e-12) and cam.size == (1500, 1000)
    cam = Camera.from_dict(
        {"focal_mm": 100.5, "sensor_size_mm": [103.9, 69.27], "size": (1500, 1000)}
    )
    assert cam.fy == pytest.approx(100.5 / (69.27 / 1000), rel=1e-12)
    with pytest.raises(InputError, match=r"^camera: focal_px 1000 and focal_mm / pixel_mm = "):
        Camera.from_dict(
            {"focal_px": 1000, "focal_mm": 100.5, "pixel_mm": 0.06927, "size": [1500, 1000]}
        )


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ({"principle_point": [10.0, 20.0]}, ["'principle_point'", "did you mean principal_point"]),
        ({"Distortion": {"k1": -0.2}}, ["'Distortion'", "did you mean distortion"]),
        ({"focal_length": 8.8}, ["'focal_length'", "focal_px (pixels) or focal_mm"]),
        ({"cx": 3.0, "cy": -2.0}, ["'cx'", "did you mean principal_point"]),
        ({"k1": -0.2}, ["'k1'", "did you mean distortion"]),
    ],
    ids=["misspelled-pp", "capitalised", "other-schema-focal", "cx-cy", "k1-top-level"],
)
def test_georeg_json_misspelled_field_is_refused(
    tmp_path: Path, extra: dict[str, object], words: list[str]
) -> None:
    """A misspelled field was ignored: the principal point (or distortion) stayed at its
    default, and the pose was solved with another camera than the file meant."""
    d = {**json.loads((SAMPLE / "camera.json").read_text()), **extra}
    p = _write(tmp_path, "cam.json", json.dumps(d))
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: unknown field ") and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    with pytest.raises(InputError, match="^camera: unknown field "):
        Camera.from_dict(d)


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        (
            {"focal_mm": 14.51, "pixel_size_mm": 10.0},
            [
                "focal_mm 14.51 / pixel_size_mm [10.0, 10.0] mm = focal_px 1.451 gives a 180",
                "is pixel_size_mm in micrometres",
            ],
        ),
        (
            {"focal_mm": 14.51, "sensor_size_mm": [1500, 1000]},
            ["sensor_size_mm / size [1.0, 1.0] mm", "is sensor_size_mm in pixels"],
        ),
    ],
    ids=["pixel-size-in-um", "sensor-size-in-px"],
)
def test_metric_fields_in_the_wrong_unit_are_named(
    tmp_path: Path, fields: dict[str, object], words: list[str]
) -> None:
    """The error advised 'is it in mm? give focal_mm and pixel_size_mm', which it had."""
    p = _write(tmp_path, "cam.json", json.dumps({**fields, "size": [1500, 1000]}))
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and "give focal_mm" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_georeg_json_other_field_is_a_warning(tmp_path: Path) -> None:
    raw = json.loads((SAMPLE / "camera.json").read_text())
    p = _write(tmp_path, "cam.json", json.dumps({**raw, "name": "DJI FC6310", "notes": "lab"}))
    with pytest.warns(
        UserWarning, match=r"field '(name|notes)' is not a georeg camera field"
    ) as rec:
        cam = read_camera(p)
    assert cam == read_camera(SAMPLE / "camera.json")
    assert [str(w.message).startswith(str(p)) for w in rec] == [True, True]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("100.5", 0.06927), "focal_mm must be a positive number, mm, got '100.5'"),
        ((100.5, "0.06927"), "pixel_mm must be a positive number or (px, py), mm, got '0.06927'"),
        ((True, 0.06927), "focal_mm must be a positive number, mm, got True"),
        ((100.5, None), "pixel_mm must be a positive number or (px, py), mm, got None"),
        ((-1.0, 0.06927), "focal_mm must be positive, got -1.0"),
    ],
)
def test_from_metric_refuses_what_the_json_reader_refuses(args: tuple, message: str) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        Camera.from_metric(*args, (1500, 1000))
    # numpy numbers and pairs are numbers
    cam = Camera.from_metric(np.float32(100.5), np.array([0.06927, 0.06927]), (1500, 1000))
    assert cam.fx == pytest.approx(100.5 / 0.06927, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# 2. Orthority interior parameters

# The example of Orthority's "Orthority interior parameters" page, verbatim.
ORTHORITY_EXAMPLE = """\
Pinhole camera:
    type: pinhole
    im_size: [150, 200]
    focal_len: 120.                 # focal length in mm
    sensor_size: [75., 100.]        # sensor size in mm
    cx: -0.01
    cy: 0.02
Brown camera:
    type: brown
    im_size: [400, 300]
    focal_len: 0.8333               # normalised & unitless focal length
    cx: -0.01
    cy: 0.02
    k1: -0.25
    k2: 0.2
    p1: 0.01
    p2: 0.01
    k3: -0.1
"""


def test_orthority_example_needs_a_name(tmp_path: Path) -> None:
    p = _write(tmp_path, "int_param.yaml", ORTHORITY_EXAMPLE)
    with pytest.raises(InputError, match="2 cameras") as e:
        read_camera(p)
    assert "'Pinhole camera'" in str(e.value) and "'Brown camera'" in str(e.value)
    with pytest.raises(InputError, match="no camera named 'Fisheye'"):
        read_camera(p, name="Fisheye")


def test_orthority_example_pinhole(tmp_path: Path) -> None:
    # Detection is by content: YAML in a file called .json.
    p = _write(tmp_path, "int_param.json", ORTHORITY_EXAMPLE)
    cam = read_camera(p, name="Pinhole camera")
    # f_px = focal_len * im_size / sensor_size = 120 * 150 / 75 = 120 * 200 / 100 = 240.
    assert cam.fx == pytest.approx(240.0) and cam.fy == pytest.approx(240.0)
    # pp = (im_size - 1) / 2 + max(im_size) * (cx, cy) = (74.5 - 2, 99.5 + 4).
    assert cam.pp == pytest.approx((72.5, 103.5))
    assert cam.size == (150, 200) and cam.dist.is_zero


def test_orthority_example_brown_matches_opencv(tmp_path: Path) -> None:
    p = _write(tmp_path, "int_param.yaml", ORTHORITY_EXAMPLE)
    cam = read_camera(p, name="Brown camera")
    # No sensor_size: focal_len is normalised by max(400, 300) = 400.
    f = 0.8333 * 400
    ppx, ppy = 199.5 - 0.01 * 400, 149.5 + 0.02 * 400
    assert cam.fx == pytest.approx(f) and cam.fy == pytest.approx(f)
    assert cam.pp == pytest.approx((ppx, ppy))
    # Orthority's brown camera is OpenCV's 5-coefficient model (k1, k2, p1, p2, k3) with this
    # K, in pixel-centre coordinates: cv2.projectPoints is the independent truth.
    K = np.array([[f, 0, ppx], [0, f, ppy], [0, 0, 1.0]])
    X = _camera_points(spread=0.45)
    dist = np.array([-0.25, 0.2, 0.01, 0.01, -0.1])
    uv_cv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, dist)
    np.testing.assert_allclose(_project(cam, X), uv_cv[:, 0, :], atol=1e-9)


@needs_ngi
def test_real_orthority_ngi_file() -> None:
    cam = read_camera(NGI_YAML)
    # Integraph DMC: 120 mm on a 92.16 x 165.888 mm sensor of 640 x 1152 px: 0.144 mm pixels.
    assert cam.fx == pytest.approx(120 / 0.144, rel=1e-12)
    assert cam.fy == pytest.approx(120 / 0.144, rel=1e-12)
    assert cam.fx == cam.fy  # square pixels stay one focal length
    assert cam.size == (640, 1152)
    assert cam.pp == (319.5, 575.5)  # cx = cy = 0: the image centre
    assert cam.dist.is_zero
    assert read_camera(NGI_YAML, name="Integraph DMC") == cam


def test_orthority_json_and_legacy_layouts(tmp_path: Path) -> None:
    params = {"type": "pinhole", "im_size": [640, 1152], "focal_len": 120.0}
    params["sensor_size"] = [92.16, 165.888]
    expected = Camera.from_metric(120.0, 0.144, (640, 1152))
    as_json = _write(tmp_path, "a.json", json.dumps({"DMC": params}))
    flat = _write(
        tmp_path, "b.yaml", "name: DMC\n" + "".join(f"{k}: {v}\n" for k, v in params.items())
    )
    legacy = _write(
        tmp_path, "c.yaml", "camera:\n" + "".join(f"  {k}: {v}\n" for k, v in params.items())
    )
    for p in (as_json, flat, legacy):
        cam = read_camera(p)
        assert cam.fx == pytest.approx(expected.fx) and cam.pp == expected.pp, p


@pytest.mark.parametrize(
    "extra, words",
    [
        ({"type": "fisheye", "k1": 0.1}, ["fisheye", "cannot be represented"]),
        ({"type": "opencv", "k4": 0.01}, ["k4", "cannot be represented"]),
        ({"type": "pinhole", "k1": 0.1}, ["unsupported parameter", "k1"]),
        ({"type": "rpc"}, ["Orthority RPC parameters", "not a frame camera"]),
        ({"im_size": [640.5, 1152]}, ["im_size", "whole pixels"]),
        ({"focal_len": "120"}, ["focal_len"]),
        ({"sensor_size": [0, 165.888]}, ["sensor_size", "positive"]),
    ],
    ids=["fisheye", "opencv-k4", "pinhole-k1", "rpc", "size", "focal-str", "sensor-0"],
)
def test_orthority_errors(tmp_path: Path, extra: dict, words: list[str]) -> None:
    params = {"type": "brown", "im_size": [640, 1152], "focal_len": 120.0}
    params["sensor_size"] = [92.16, 165.888]
    p = _write(tmp_path, "int.json", json.dumps({"DMC": {**params, **extra}}))
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert str(p) in msg and "'DMC'" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_orthority_opencv_with_brown_terms_only(tmp_path: Path) -> None:
    d = {"type": "opencv", "im_size": [400, 300], "focal_len": 0.8, "k1": -0.1, "p2": 0.001}
    d.update({"k4": 0.0, "s1": 0.0})  # zero higher terms are fine
    cam = read_camera(_write(tmp_path, "o.json", json.dumps({"c": d})))
    assert (cam.dist.k1, cam.dist.p2, cam.dist.k2) == (-0.1, 0.001, 0.0)


def test_orthority_warns_on_ambiguous_focal(tmp_path: Path) -> None:
    # A focal length in mm without sensor_size reads as normalised: 120 x 1152 px.
    p = _write(
        tmp_path, "int.yaml", "DMC:\n  type: pinhole\n  im_size: [640, 1152]\n  focal_len: 120\n"
    )
    with pytest.warns(UserWarning, match="if it is in mm give sensor_size") as rec:
        cam = read_camera(p)
    assert str(p) in str(rec[0].message)
    assert cam.fx == pytest.approx(120 * 1152)
    # Portrait image, normalised focal: documented max(w, h), with a warning on the ambiguity.
    p = _write(
        tmp_path, "int2.yaml", "c:\n  type: pinhole\n  im_size: [300, 400]\n  focal_len: 0.8\n"
    )
    with pytest.warns(UserWarning, match="portrait"):
        cam = read_camera(p)
    assert cam.fx == pytest.approx(0.8 * 400)


# ---------------------------------------------------------------------------------------------
# 3. OpenSfM / OpenDroneMap


def _opensfm_pixels(c: dict, X: np.ndarray) -> np.ndarray:
    """OpenSfM's documented camera models ("Geometric Models", opensfm.org/docs/geometry.html)
    to normalized image coordinates, then its H matrix to pixel coordinates (origin at the
    centre of the top-left pixel). The tangential terms are p2 (r^2 + 2 x^2) and
    p1 (r^2 + 2 y^2) as in OpenSfM's DistoBrown::TangentialDistortion."""
    w, h = c["width"], c["height"]
    s = max(w, h)
    fx = c.get("focal", c.get("focal_x"))
    fy = c.get("focal", c.get("focal_y"))
    k1, k2, k3 = (c.get(k, 0.0) for k in ("k1", "k2", "k3"))
    p1, p2 = c.get("p1", 0.0), c.get("p2", 0.0)
    xn, yn = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2]
    r2 = xn * xn + yn * yn
    dr = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    dtx = 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    dty = 2 * p2 * xn * yn + p1 * (r2 + 2 * yn * yn)
    u = fx * (dr * xn + dtx) + c.get("c_x", 0.0)
    v = fy * (dr * yn + dty) + c.get("c_y", 0.0)
    return np.column_stack([s * u + (w - 1) / 2, s * v + (h - 1) / 2])


@needs_odm
def test_real_odm_reconstruction_and_cameras_json(tmp_path: Path) -> None:
    recs = json.loads(ODM_RECONSTRUCTION.read_text())
    cameras = recs[0]["cameras"]
    (cam_id,) = cameras
    c = cameras[cam_id]
    cameras_json = _write(tmp_path, "cameras.json", json.dumps(cameras, indent=2))
    from_rec = read_camera(ODM_RECONSTRUCTION)
    assert read_camera(cameras_json) == from_rec
    assert read_camera(cameras_json, name=cam_id) == from_rec
    assert read_camera(cameras_json, name=cam_id.removeprefix("v2 ")) == from_rec
    s = max(c["width"], c["height"])
    assert from_rec.fx == pytest.approx(c["focal_x"] * s)
    assert from_rec.pp == pytest.approx(
        ((1368 - 1) / 2 + c["c_x"] * s, (912 - 1) / 2 + c["c_y"] * s)
    )
    X = _camera_points(spread=0.4)
    np.testing.assert_allclose(_project(from_rec, X), _opensfm_pixels(c, X), atol=1e-9)


@pytest.mark.parametrize(
    "c",
    [
        {
            "projection_type": "perspective",
            "width": 3000,
            "height": 4000,
            "focal": 0.8,
            "k1": -0.05,
            "k2": 0.01,
        },
        {
            "projection_type": "brown",
            "width": 4000,
            "height": 3000,
            "focal_x": 0.7,
            "focal_y": 0.71,
            "c_x": 0.01,
            "c_y": -0.02,
            "k1": -0.1,
            "k2": 0.02,
            "k3": -0.003,
            "p1": 0.001,
            "p2": -0.002,
        },
        {
            "projection_type": "simple_radial",
            "width": 2000,
            "height": 1500,
            "focal_x": 0.9,
            "focal_y": 0.9,
            "c_x": 0.003,
            "c_y": 0.001,
            "k1": -0.07,
        },
        {
            "projection_type": "radial",
            "width": 1500,
            "height": 2000,
            "focal_x": 0.9,
            "focal_y": 0.91,
            "k1": -0.07,
            "k2": 0.01,
            "k1_prior": -0.05,
        },
    ],
    ids=["perspective-portrait", "brown", "simple_radial", "radial-portrait"],
)
def test_opensfm_models_match_documented_formulas(tmp_path: Path, c: dict) -> None:
    p = _write(tmp_path, "cameras.json", json.dumps({"v2 test camera": c}))
    cam = read_camera(p)
    s = max(c["width"], c["height"])  # normalised by the largest dimension, also for portrait
    assert cam.fx == pytest.approx(c.get("focal", c.get("focal_x")) * s)
    X = _camera_points(spread=0.3)
    np.testing.assert_allclose(_project(cam, X), _opensfm_pixels(c, X), atol=1e-9)


@pytest.mark.parametrize("ptype", ["fisheye", "fisheye_opencv", "fisheye62", "spherical", "dual"])
def test_opensfm_refuses_what_georeg_cannot_represent(tmp_path: Path, ptype: str) -> None:
    c = {"projection_type": ptype, "width": 1000, "height": 800, "focal": 0.5, "k1": 0.01}
    p = _write(tmp_path, "cameras.json", json.dumps({"cam": c}))
    with pytest.raises(InputError, match="cannot be represented") as e:
        read_camera(p)
    assert str(p) in str(e.value) and ptype in str(e.value)


# ---------------------------------------------------------------------------------------------
# 4. COLMAP cameras.txt

# The example of COLMAP's "Output Format" page (cameras.txt), verbatim.
COLMAP_EXAMPLE = """\
# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
# Number of cameras: 3
1 SIMPLE_PINHOLE 3072 2304 2559.81 1536 1152
2 PINHOLE 3072 2304 2560.56 2560.56 1536 1152
3 SIMPLE_RADIAL 3072 2304 2559.69 1536 1152 -0.0218531
"""


def test_colmap_example(tmp_path: Path) -> None:
    p = _write(tmp_path, "cameras.txt", COLMAP_EXAMPLE)
    with pytest.raises(InputError, match="3 cameras") as e:
        read_camera(p)
    assert "'1', '2', '3'" in str(e.value)
    cam1 = read_camera(p, name=1)
    # COLMAP's principal point (1536, 1152) is measured from the image corner: the centre of
    # georeg's pixel (0, 0) is COLMAP's (0.5, 0.5), so it is (1535.5, 1151.5) here, which is
    # also georeg's image centre ((w - 1) / 2, (h - 1) / 2).
    assert cam1.pp == (1535.5, 1151.5) == ((3072 - 1) / 2, (2304 - 1) / 2)
    assert cam1.fx == cam1.fy == 2559.81 and cam1.size == (3072, 2304) and cam1.dist.is_zero
    cam3 = read_camera(p, name="3")
    assert cam3.dist.k1 == -0.0218531 and cam3.fx == 2559.69
    # Content, not name, decides: the same text in a ".json" file.
    assert read_camera(_write(tmp_path, "cams.json", COLMAP_EXAMPLE), name="2").fx == 2560.56


COLMAP_CASES = [
    ("SIMPLE_PINHOLE", [1200.0, 640.3, 479.8]),
    ("PINHOLE", [1200.0, 1210.0, 640.3, 479.8]),
    ("SIMPLE_RADIAL", [1200.0, 640.3, 479.8, -0.08]),
    ("RADIAL", [1200.0, 640.3, 479.8, -0.08, 0.015]),
    ("OPENCV", [1200.0, 1210.0, 640.3, 479.8, -0.08, 0.015, 0.001, -0.0015]),
    ("FULL_OPENCV", [1200.0, 1210.0, 640.3, 479.8, -0.08, 0.015, 0.001, -0.0015, -0.002, 0, 0, 0]),
]


@pytest.mark.parametrize("model, params", COLMAP_CASES, ids=[m for m, _ in COLMAP_CASES])
def test_colmap_matches_pycolmap(tmp_path: Path, model: str, params: list[float]) -> None:
    pycolmap = pytest.importorskip("pycolmap")
    line = f"7 {model} 1280 960 " + " ".join(repr(float(v)) for v in params)
    cam = read_camera(_write(tmp_path, "cameras.txt", line + "\n"))
    ref = pycolmap.Camera(model=model, width=1280, height=960, params=params)
    X = _camera_points(spread=0.45)
    # pycolmap's pixels have (0, 0) at the image corner: georeg's are 0.5 less.
    expected = np.asarray(ref.img_from_cam(X)) - 0.5
    np.testing.assert_allclose(_project(cam, X), expected, atol=1e-8)


@pytest.mark.parametrize(
    "line, words",
    [
        ("1 FULL_OPENCV 640 480 500 500 320 240 0.1 0 0 0 0 0.05 0 0", ["k4", "rational"]),
        (
            "1 OPENCV_FISHEYE 640 480 500 500 320 240 0.1 0 0 0",
            ["OPENCV_FISHEYE", "cannot be represented"],
        ),
        ("1 THIN_PRISM_FISHEYE 640 480 500 500 320 240 0 0 0 0 0 0 0 0", ["THIN_PRISM_FISHEYE"]),
        ("1 OPENCV 640 480 500 500 320 240", ["8 parameters", "got 4"]),
        ("1 PINHOLE 640 480 500 500 320 x", ["numbers"]),
    ],
    ids=["full-opencv-k4", "fisheye", "thin-prism", "too-few", "not-number"],
)
def test_colmap_errors(tmp_path: Path, line: str, words: list[str]) -> None:
    p = _write(tmp_path, "cameras.txt", "# Camera list\n" + line + "\n")
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert str(p) in msg and "line 2" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_colmap_images_txt_is_named(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        "images.txt",
        "# Image list with two lines of data per image:\n1 0.85 0 0 0 0 0 0 1 a.jpg\n\n",
    )
    with pytest.raises(InputError, match="images.txt.*cameras.txt"):
        read_camera(p)


# ---------------------------------------------------------------------------------------------
# Plausibility of the focal length (field of view), the same for every format


def _diagonal_fov_deg(f: float, w: int, h: int) -> float:
    return math.degrees(2 * math.atan(math.hypot(w, h) / 2 / f))


def test_focal_length_in_mm_typed_as_pixels_is_refused(tmp_path: Path) -> None:
    fov = _diagonal_fov_deg(120.0, 640, 1152)  # 159.4 deg
    words = ["focal_px 120", f"{fov:.0f}\N{DEGREE SIGN} field of view", "in mm", "pixel_size_mm"]
    p = _write(tmp_path, "cam.json", json.dumps({"focal_px": 120, "size": [640, 1152]}))
    with pytest.raises(InputError) as e:
        read_camera(p)
    assert str(p) in str(e.value)
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    # The same check whatever the format (it lives in Camera).
    colmap = _write(tmp_path, "cameras.txt", "1 SIMPLE_PINHOLE 640 1152 120 320 576\n")
    with pytest.raises(InputError, match="field of view") as e:
        read_camera(colmap)
    assert str(colmap) in str(e.value)
    with pytest.raises(InputError, match="field of view"):
        Camera(120.0, size=(640, 1152))


def test_wide_but_possible_field_of_view_warns(tmp_path: Path) -> None:
    assert 120 < _diagonal_fov_deg(200.0, 640, 480) < 150  # 126.9 deg
    p = _write(tmp_path, "cam.json", json.dumps({"focal_px": 200, "size": [640, 480]}))
    with pytest.warns(FieldOfViewWarning, match="127\N{DEGREE SIGN}") as rec:
        cam = read_camera(p)
    assert str(p) in str(rec[0].message)
    assert cam.field_of_view_deg == pytest.approx(_diagonal_fov_deg(200.0, 640, 480))


def test_ordinary_cameras_do_not_warn(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cam = read_camera(SAMPLE / "camera.json")
        p = _write(tmp_path, "cameras.txt", COLMAP_EXAMPLE)
        read_camera(p, name=1)
    assert cam.field_of_view_deg == pytest.approx(_diagonal_fov_deg(cam.f, *cam.size))


# ---------------------------------------------------------------------------------------------
# Unknown or unreadable content


@pytest.mark.parametrize(
    "content, words",
    [
        ("hello world\n", ["not a camera file", "Orthority", "COLMAP cameras.txt"]),
        ("a: [1, 2\n", ["not valid JSON, YAML", "accepted"]),
        ('{"model": "X"}', ["not a recognised camera file", "accepted"]),
        ("", ["empty", "not valid JSON"]),
        ("[1, 2]", ["expected a JSON object"]),
    ],
    ids=["text", "bad-yaml", "unknown-keys", "empty", "list"],
)
def test_unknown_content_lists_the_accepted_formats(
    tmp_path: Path, content: str, words: list[str]
) -> None:
    p = _write(tmp_path, "cam.dat", content)
    with pytest.raises(InputError) as e:
        read_camera(p)
    msg = str(e.value)
    assert str(p) in msg and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_binary_and_missing_files(tmp_path: Path) -> None:
    p = tmp_path / "cameras.bin"
    p.write_bytes(b"\x01\x00\x00\x00\xff\xfe\x00\x80")
    with pytest.raises(InputError, match="UTF-8.*cameras.bin"):
        read_camera(p)
    with pytest.raises(InputError, match="cannot read"):
        read_camera(tmp_path / "nope.yaml")


# ---------------------------------------------------------------------------------------------
# Wiring: the CLI reads the other formats and reports their errors on one line


def test_cli_resect_reads_orthority_and_colmap_cameras(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    prob = aerial_problem(30, 0.5, seed=4)
    cam = prob.camera
    w, h = cam.size
    s = max(w, h)
    rows = ["id,X,Y,Z,x,y"] + [
        f"L{i},{X[0]:.4f},{X[1]:.4f},{X[2]:.4f},{uv[0]:.4f},{uv[1]:.4f}"
        for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True))
    ]
    corr = _write(tmp_path, "corr.csv", "\n".join(rows) + "\n")
    orthority = _write(
        tmp_path,
        "int_param.yaml",
        f"cam:\n  type: pinhole\n  im_size: [{w}, {h}]\n  focal_len: {cam.fx / s!r}\n"
        f"  cx: {(cam.pp[0] - (w - 1) / 2) / s!r}\n  cy: {(cam.pp[1] - (h - 1) / 2) / s!r}\n",
    )
    colmap = _write(
        tmp_path,
        "cameras.txt",
        f"1 PINHOLE {w} {h} {cam.fx!r} {cam.fy!r} {cam.pp[0] + 0.5!r} {cam.pp[1] + 0.5!r}\n",
    )
    centres = []
    for camera_file in (orthority, colmap):
        out = tmp_path / f"{camera_file.stem}.json"
        code = main(
            ["resect", str(corr), "--camera", str(camera_file), "--seed", "1", "--out", str(out)]
        )
        assert code == 0, capsys.readouterr().err
        res = json.loads(out.read_text())
        centres.append([res["center"][k] for k in "xyz"])
    np.testing.assert_allclose(centres[0], centres[1], atol=1e-6)
    assert np.linalg.norm(np.array(centres[0]) - prob.pose.center) < 5.0

    bad = _write(tmp_path, "mm.json", json.dumps({"focal_px": 120, "size": [640, 1152]}))
    capsys.readouterr()
    assert main(["resect", str(corr), "--camera", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mm.json" in err[0] and "field of view" in err[0], err


def test_read_camera_is_exported() -> None:
    assert georeg.read_camera is read_camera and "read_camera" in georeg.__all__


def test_camera_files_saved_by_windows_editors(tmp_path: Path) -> None:
    """UTF-16 ("Unicode" in Notepad) is read; a Windows-1252 accent was 'not a UTF-8 text file
    (COLMAP's binary cameras.bin is not read ...)', which sent the user the wrong way."""
    d = json.loads((SAMPLE / "camera.json").read_text())
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(d), encoding="utf-16")
    assert read_camera(p).focal_px == (d["focal_px"], d["focal_px"])
    p.write_text("1 PINHOLE 1500 1000 1451 1451 750 500\r\n", encoding="utf-16")
    assert read_camera(p).size == (1500, 1000)
    p.write_bytes(b'{"focal_px": 1451, "size": [1500, 1000], "name": "Kamera \xe4"}')
    with pytest.raises(InputError) as e:
        read_camera(p)
    assert "not UTF-8 text (byte 0xe4 on line 1" in str(e.value)
    assert "cameras.bin" not in str(e.value)


@pytest.mark.parametrize("pp", [[0.012, -0.034], [3.2, 5.1], [-0.5, -0.5]])
def test_principal_point_given_as_an_offset_from_the_centre(
    pp: list[float], tmp_path: Path
) -> None:
    """Agisoft's cx, cy (pixels from the centre) or millimetres copied into principal_point:
    inside the image, it was a warning, and the solve then failed blaming the approximate
    position ('raise sigma_xy_m')."""
    d = json.loads((SAMPLE / "camera.json").read_text())
    d["principal_point"] = pp
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(d))
    with pytest.raises(
        InputError,
        match=r"in the top-left corner of the 1500 x 1000 image.*"
        r"image centre is \(749.5, 499.5\)\); is it an offset from the centre",
    ):
        read_camera(p)
    with pytest.raises(InputError, match="top-left corner"):
        Camera(1451.0, tuple(pp), (1500, 1000))  # type: ignore[arg-type]
    with warnings.catch_warnings():  # off-centre beyond the corner: still a warning only
        warnings.simplefilter("ignore")
        Camera(1451.0, (20.0, 15.0), (1500, 1000))


def test_distortion_list_in_a_camera_json(tmp_path: Path) -> None:
    """OpenCV's dist array (k1, k2, p1, p2, k3) copied into the file was read in georeg's
    order (k1, k2, k3, p1, p2): p1 became k3 silently."""
    p = tmp_path / "camera.json"
    base = {"focal_px": 1451.0, "size": [1500, 1000]}
    p.write_text(json.dumps({**base, "distortion": [-0.05, 0.01, 0.001, -0.0005, 0.002]}))
    with pytest.raises(InputError, match=r"'distortion' is a list .* two different lenses; give"):
        read_camera(p)
    p.write_text(json.dumps({**base, "distortion": [-0.05, 0.01, 0, 0, 0]}))  # the same in both
    assert read_camera(p).distortion == georeg.Distortion(k1=-0.05, k2=0.01)


def test_several_cameras_give_the_one_of_the_photos_size(tmp_path: Path) -> None:
    """A project's cameras.txt with two cameras: 'choose one with read_camera(path, name=...)'
    even where only one has the photo's size; georeg solve had no way to choose."""
    p = tmp_path / "cameras.txt"
    p.write_text(
        "# Camera list\n1 PINHOLE 4000 3000 3000 3000 2000 1500\n"
        "2 SIMPLE_RADIAL 1500 1000 1451 750 500 -0.005\n"
    )
    assert read_camera(p, size=(1500, 1000)).focal_px == (1451.0, 1451.0)
    with pytest.raises(InputError, match=r"2 cameras \('1', '2'\): keep only"):
        read_camera(p)
    with pytest.raises(InputError, match="none of them has the photo's size 640 x 480"):
        read_camera(p, size=(640, 480))
    out = tmp_path / "R.json"
    args = ["solve", str(SAMPLE / "nadir.jpg"), "--ortho", str(SAMPLE / "ortho.tif"), "--dem"]
    args += [str(SAMPLE / "dem.tif"), "--camera", str(p), "--approx"]
    args += [str(SAMPLE / "nadir.approx.json"), "--landmark-count", "40", "--out", str(out)]
    assert main(args) == 0 and json.loads(out.read_text())["n_inliers"] >= 6


def test_a_sensor_size_given_as_height_width_is_named(tmp_path: Path) -> None:
    """sensor_size_mm [23.5, 15.6] given as [15.6, 23.5] for a 6000 x 4000 image: focal
    lengths 13462 and 5957 px (pixels 2.26 times taller than wide) were taken silently."""
    p = tmp_path / "camera.json"
    p.write_text(json.dumps({"focal_mm": 35, "sensor_size_mm": [15.6, 23.5], "size": [6000, 4000]}))
    with pytest.raises(
        InputError, match=r"2\.26 times taller than wide.*given as \[height, width\]"
    ):
        read_camera(p)
    p.write_text(json.dumps({"focal_mm": 35, "sensor_size_mm": [23.5, 15.6], "size": [6000, 4000]}))
    fx, fy = read_camera(p).focal_px
    assert abs(fx / fy - 1) < 0.01
    with pytest.raises(InputError, match="2 times wider than tall"):
        Camera((1000.0, 2000.0), size=(1500, 1000))


def test_a_json_comment_is_named(tmp_path: Path) -> None:
    """'// from the report' in a camera JSON: 'Expecting property name enclosed in double
    quotes' did not say that JSON has no comments."""
    p = tmp_path / "camera.json"
    p.write_text(
        '{\n  // from the calibration report\n  "focal_px": 1451, "size": [1500, 1000]\n}\n'
    )
    with pytest.raises(InputError, match=r"line 2: .*; JSON has no comments: remove the line\)$"):
        read_camera(p)
