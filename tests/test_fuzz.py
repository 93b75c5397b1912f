"""Fuzzing georeg's readers and validators: every outcome is a parsed value or an InputError.

Each reader of user files gets arbitrary bytes and structure-aware mutations of a valid file
(a JSON field deleted, retyped, set to NaN / inf / a huge, negative, string or nested value;
a CSV cell replaced by a hostile value, a column dropped, a row cut short or doubled): it must
return what it parses or raise :class:`georeg.errors.InputError`, never another exception (a
traceback for the user, exit status 1). The camera and pose validators (``Camera``,
``Camera.from_dict``, ``Pose``, ``ApproxPose.from_dict``) get arbitrary values the same way.

Hypothesis runs derandomized (the same examples on every run) with a bounded number of
examples per test, so that the file takes well under a minute; ``GEOREG_FUZZ_EXAMPLES=N``
runs N examples per test (to hunt for new crashes, then keep each as a regression case below).
Crashes the fuzzer found are fixed in the readers and kept in ``REGRESSIONS``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from georeg.approx import ApproxPose, read_approx, read_approx_csv
from georeg.camera import Camera, Pose
from georeg.camera_formats import read_camera
from georeg.cli.ortho import pose_from_result_json
from georeg.errors import InputError
from georeg.features.landmarks import read_landmarks
from georeg.formats import read_correspondences

EXAMPLES = int(os.environ.get("GEOREG_FUZZ_EXAMPLES", "60"))
FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# -- valid files (templates for the mutations) ------------------------------------------------

CORRESPONDENCES = (
    "id,X,Y,Z,x,y,sigma_px\n"
    "L0,331600.0,6229000.0,120.5,100.25,200.5,1.0\n"
    "L1,331650.0,6229050.0,121.0,300.0,220.0,1.0\n"
    "L2,331700.0,6229010.0,119.0,500.5,260.0,0.5\n"
    "L3,331620.0,6229080.0,125.0,150.0,600.0,2.0\n"
)
APPROX_CSV = (
    "filename,x,y,z,heading,pitch,roll,crs,sigma_xy_m\n"
    "a.jpg,331650.84,6229319.57,998.08,203.5,48.8,4.8,EPSG:32734,100\n"
    "b.jpg,331700.00,6229400.00,1000.0,10.0,0.0,0.0,EPSG:32734,50\n"
)
APPROX_LLA = (
    "filename latitude longitude altitude roll pitch yaw\n"
    "a.tif 24.68027804 120.9517016 186.57 0.0 30.0 92.9\n"
    "b.tif 24.68014678 120.95166508 186.65 0.0 30.0 -175.8\n"
)
APPROX_JSON: dict[str, Any] = {
    "crs": "EPSG:32734",
    "x": 331650.84,
    "y": 6229319.57,
    "z": 998.08,
    "heading": 203.577,
    "pitch": 48.888,
    "roll": 4.865,
    "sigma_xy_m": 100.0,
    "sigma_z_m": 50.0,
    "sigma_angle_deg": 5.0,
}
LANDMARK_CSV = "id,x,y,z\nA,331600,6229000,100\nB,331700,6229100,\nC,331650,6229050,101.5\n"
LANDMARK_GEOJSON: dict[str, Any] = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "id": "A",
            "geometry": {"type": "Point", "coordinates": [331600.0, 6229000.0, 100.0]},
            "properties": {},
        },
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [331700.0, 6229100.0]},
            "properties": {"id": "B", "z": 99.0},
        },
    ],
}
CAMERA_JSON: dict[str, Any] = {
    "focal_px": 1451.0,
    "principal_point": [749.5, 499.5],
    "size": [1500, 1000],
    "distortion": {"k1": -0.005, "k2": 0.001, "k3": 0.0, "p1": 0.0, "p2": 0.0},
}
CAMERA_METRIC: dict[str, Any] = {
    "focal_mm": 120.0,
    "pixel_size_mm": 0.144,
    "sensor_size_mm": [92.16, 165.888],
    "size": [640, 1152],
}
ORTHORITY: dict[str, Any] = {
    "Integraph DMC": {
        "type": "brown",
        "im_size": [640, 1152],
        "focal_len": 120.0,
        "sensor_size": [92.16, 165.888],
        "cx": 0.0,
        "cy": 0.0,
        "k1": -0.01,
        "k2": 0.001,
        "p1": 0.0,
        "p2": 0.0,
        "k3": 0.0,
    }
}
OPENSFM: dict[str, Any] = {
    "v2 dji fc6310r 5472 3648 brown 0.6666": {
        "projection_type": "brown",
        "width": 5472,
        "height": 3648,
        "focal_x": 0.666,
        "focal_y": 0.666,
        "c_x": 0.001,
        "c_y": -0.002,
        "k1": -0.01,
        "k2": 0.002,
        "k3": 0.0,
        "p1": 0.0001,
        "p2": 0.0,
    }
}
RECONSTRUCTION: list[Any] = [{"cameras": OPENSFM, "shots": {}, "points": {}}]
COLMAP = (
    "# Camera list with one line of data per camera:\n"
    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
    "1 OPENCV 1500 1000 1451.0 1452.0 750.0 500.0 -0.005 0.001 0.0 0.0\n"
)
RESULT_JSON: dict[str, Any] = {
    "schema": "georeg-result/2",
    "status": "ok",
    "crs": {"wkt": None, "epsg": 32734, "name": "WGS 84 / UTM zone 34S"},
    "center": {"x": 331623.6, "y": 6229401.7, "z": 1029.7},
    "heading_deg": 203.5,
    "pitch_deg": 48.9,
    "roll_deg": 4.9,
}
TRUTH_JSON: dict[str, Any] = {
    "crs": "EPSG:32734",
    "pose": {
        "center": [331623.6, 6229401.7, 1029.7],
        "R": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    },
}


# -- the readers under test ----------------------------------------------------------------


def _approx_csv(p: Path) -> Any:
    return read_approx_csv(p, crs="EPSG:32734")


def _approx_any(p: Path) -> Any:
    return read_approx(p, "a.jpg", crs="EPSG:32734")


def _camera(p: Path) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # plausibility warnings are a valid outcome
        return read_camera(p)


def _result(p: Path) -> Any:
    return pose_from_result_json(p)


Reader = Callable[[Path], Any]
#: (name, reader, file name, valid template: CSV/COLMAP text or a JSON document)
TARGETS: list[tuple[str, Reader, str, Any]] = [
    ("correspondences", read_correspondences, "corr.csv", CORRESPONDENCES),
    ("approx-csv", _approx_csv, "approx.csv", APPROX_CSV),
    ("approx-lla", _approx_csv, "approx.txt", APPROX_LLA),
    ("approx-json", _approx_any, "approx.json", APPROX_JSON),
    ("landmarks-csv", read_landmarks, "lm.csv", LANDMARK_CSV),
    ("landmarks-geojson", read_landmarks, "lm.geojson", LANDMARK_GEOJSON),
    ("camera-json", _camera, "camera.json", CAMERA_JSON),
    ("camera-metric", _camera, "camera.json", CAMERA_METRIC),
    ("camera-orthority", _camera, "int_param.json", ORTHORITY),
    ("camera-opensfm", _camera, "cameras.json", OPENSFM),
    ("camera-reconstruction", _camera, "reconstruction.json", RECONSTRUCTION),
    ("camera-colmap", _camera, "cameras.txt", COLMAP),
    ("result-json", _result, "RESULT.json", RESULT_JSON),
    ("truth-json", _result, "truth.json", TRUTH_JSON),
]
IDS = [t[0] for t in TARGETS]


def _outcome(reader: Reader, path: Path) -> str:
    """Run ``reader``: "ok" or "InputError"; any other exception fails the test, naming the
    file's content."""
    try:
        reader(path)
    except InputError as e:
        msg = str(e)
        assert msg and "\n" not in msg, f"not a one-line message: {msg!r}"
        return "InputError"
    except Exception as e:  # the failure the suite exists to find
        data = path.read_bytes()
        shown = data[:300] + (b"..." if len(data) > 300 else b"")
        pytest.fail(f"{type(e).__name__}: {e} on {path.name} = {shown!r}")
    return "ok"


def test_the_templates_are_valid(tmp_path: Path) -> None:
    """The mutations start from files that parse (else they would test nothing)."""
    for name, reader, fname, template in TARGETS:
        p = tmp_path / fname
        p.write_bytes(_serialise(template))
        assert _outcome(reader, p) == "ok", name


# -- mutations -------------------------------------------------------------------------------

_HUGE_INT = "9" * 5000  # beyond Python's 4300-digit int/str conversion limit
_DEEP = "[" * 5000 + "]" * 5000  # beyond the JSON parser's recursion limit

#: Values a mutated JSON field takes (Python objects; "raw:" strings go into the text as is).
HOSTILE_JSON: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    -1e308,
    1e308,
    10**400,
    float("nan"),
    float("inf"),
    float("-inf"),
    "",
    "abc",
    "12.5",
    "EPSG:32734",
    "nan",
    "\x00",
    "\u2028",
    "x" * 10_000,
    [],
    [1.0],
    [1.0, 2.0, 3.0, 4.0],
    [[1.0, 2.0], [3.0]],
    ["a", "b"],
    {},
    {"a": 1},
    {"wkt": 5},
    [[[[[]]]]],
    "raw:" + _HUGE_INT,
    "raw:" + _DEEP,
    "raw:-0",
    "raw:1e400",
]

#: Values a mutated CSV cell takes.
HOSTILE_CELLS: list[str] = [
    "",
    " ",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e999",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "abc",
    "1_000",
    "0x10",
    "\u0661\u0662",
    "True",
    '"',
    'a"b',
    '"1,2"',
    "1;2",
    "\x00",
    "\u2028",
    "\r",
    "x" * 200_000,
    _HUGE_INT,
    "EPSG:999999",
    "EPSG:4326",
    'LOCAL_CS["x",UNIT["metre",1]]',
    "#",
]


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside a JSON document (keys and list indexes)."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, prefix + (i,))
    return out


def _mutate_json(doc: Any, path: tuple[Any, ...], op: str, value: Any) -> str:
    """``doc`` as JSON text with the value at ``path`` deleted or replaced."""
    doc = json.loads(json.dumps(doc))
    marker = "\u0000MARK\u0000"
    raw = isinstance(value, str) and value.startswith("raw:")
    new = marker if raw else value
    if not path:
        doc = None if op == "delete" else new
    else:
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            parent[f"{key}_"] = parent.pop(key)
        else:
            parent[key] = new
    text = (
        json.dumps(doc, allow_nan=True)
        if not (isinstance(doc, int) and doc > 10**300)
        else str(doc)
    )
    if raw:
        text = text.replace(json.dumps(marker), value.removeprefix("raw:"))
    return text


def _csv_rows(text: str) -> list[list[str]]:
    sep = " " if "," not in text.splitlines()[0] else ","
    return [line.split(sep) for line in text.splitlines()]


def _mutate_csv(text: str, op: str, row: int, col: int, value: str) -> str:
    sep = " " if "," not in text.splitlines()[0] else ","
    rows = _csv_rows(text)
    r = row % len(rows)
    if not rows[r] or not rows[0]:  # a row emptied by an earlier edit: refill it
        rows[r].append(value)
        rows[0] = rows[0] or [value]
    c = col % len(rows[r])
    if op == "cell":
        rows[r][c] = value
    elif op == "drop-column":
        rows = [x[:c] + x[c + 1 :] for x in rows]
    elif op == "short-row":
        rows[r] = rows[r][:c]
    elif op == "extra-cell":
        rows[r].append(value)
    elif op == "double-row":
        rows.insert(r, list(rows[r]))
    elif op == "drop-row":
        del rows[r]
    elif op == "header-cell":
        rows[0][col % len(rows[0])] = value
    elif op == "swap-columns":
        d = (c + 1) % len(rows[0])
        rows = [_swap(x, c, d) for x in rows]
    return "\n".join(sep.join(x) for x in rows) + "\n"


def _swap(x: list[str], a: int, b: int) -> list[str]:
    y = list(x)
    if a < len(y) and b < len(y):
        y[a], y[b] = y[b], y[a]
    return y


def _serialise(template: Any) -> bytes:
    if isinstance(template, str):
        return template.encode()
    return json.dumps(template).encode()


_CSV_OPS = [
    "cell",
    "cell",
    "cell",
    "header-cell",
    "drop-column",
    "short-row",
    "extra-cell",
    "double-row",
    "drop-row",
    "swap-columns",
]


@st.composite
def mutated(draw: st.DrawFn, template: Any) -> bytes:
    """A structure-aware mutation (one to three edits) of a valid file."""
    if isinstance(template, str):
        text = template
        for _ in range(draw(st.integers(1, 3))):
            if not text.strip():
                break
            text = _mutate_csv(
                text,
                draw(st.sampled_from(_CSV_OPS)),
                draw(st.integers(0, 50)),
                draw(st.integers(0, 50)),
                draw(st.sampled_from(HOSTILE_CELLS) | st.text(max_size=12)),
            )
        return text.encode("utf-8", "surrogatepass")
    doc_text = json.dumps(template)
    for _ in range(draw(st.integers(1, 3))):
        try:
            doc = json.loads(doc_text)
        except (ValueError, RecursionError):  # a raw huge or deep value: mutate no further
            break
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["delete", "replace", "replace", "replace", "rename"]))
        value = draw(st.sampled_from(HOSTILE_JSON) | json_values)
        if op == "delete" and not path:
            op = "replace"
        doc_text = _mutate_json(doc, path, op, value)
    return doc_text.encode("utf-8", "surrogatepass")


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=8,
)


# -- the fuzz tests ----------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "reader", "fname", "template"), TARGETS, ids=IDS)
@FUZZ
@given(data=st.data())
def test_mutated_files_parse_or_raise_input_error(
    tmp_path_factory: pytest.TempPathFactory,
    name: str,
    reader: Reader,
    fname: str,
    template: Any,
    data: st.DataObject,
) -> None:
    content = data.draw(mutated(template), label="file")
    p = tmp_path_factory.mktemp(name) / fname
    p.write_bytes(content)
    _outcome(reader, p)


@pytest.mark.parametrize(("name", "reader", "fname", "template"), TARGETS, ids=IDS)
@FUZZ
@given(data=st.data())
def test_arbitrary_bytes_parse_or_raise_input_error(
    tmp_path_factory: pytest.TempPathFactory,
    name: str,
    reader: Reader,
    fname: str,
    template: Any,
    data: st.DataObject,
) -> None:
    valid = _serialise(template)
    content = data.draw(
        st.binary(max_size=400)
        # a valid file cut short, or with bytes spliced in: the parser's hardest cases
        | st.integers(0, len(valid)).map(lambda n: valid[:n])
        | st.tuples(st.integers(0, len(valid)), st.binary(min_size=1, max_size=8)).map(
            lambda t: valid[: t[0]] + t[1] + valid[t[0] :]
        ),
        label="bytes",
    )
    p = tmp_path_factory.mktemp(name) / fname
    p.write_bytes(content)
    _outcome(reader, p)


numbers = (
    st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(-(10**30), 10**30)
    | st.sampled_from([0.0, -0.0, 1e-300, 1e300, 10**400])
)
anything = numbers | st.none() | st.booleans() | st.text(max_size=6) | json_values


@FUZZ
@given(
    focal=st.one_of(numbers, st.lists(numbers, max_size=3), anything),
    pp=st.one_of(st.none(), st.lists(numbers, max_size=3), anything),
    size=st.one_of(
        st.none(),
        st.lists(numbers, max_size=3),
        st.lists(st.integers(1, 20000), min_size=2, max_size=2),
        anything,
    ),
    dist=st.one_of(
        st.none(),
        st.lists(numbers, min_size=5, max_size=5),
        st.dictionaries(st.sampled_from(["k1", "k2", "k3", "p1", "p2", "k4"]), numbers, max_size=5),
        anything,
    ),
)
def test_camera_validator(focal: Any, pp: Any, size: Any, dist: Any) -> None:
    """``Camera.from_dict`` on any values: a camera whose numbers are all finite, or an
    InputError."""
    d = {"focal_px": focal, "principal_point": pp, "size": size, "distortion": dist}
    d = {k: v for k, v in d.items() if v is not None}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cam = Camera.from_dict(d, source="fuzz")
        except InputError:
            return
    assert all(math.isfinite(v) for v in (cam.fx, cam.fy, *cam.pp))
    assert cam.fx > 0 and cam.fy > 0


finite = st.floats(allow_nan=False, allow_infinity=False) | st.sampled_from([-0.5, 1e-300, 1e300])


@FUZZ
@given(
    focal=st.floats(1e-3, 1e9),
    pp=st.tuples(finite, finite),
    dist=st.lists(finite | st.floats(-1.0, 1.0), min_size=5, max_size=5),
    uv=st.lists(st.tuples(st.floats(), st.floats()) | st.tuples(finite, finite), max_size=20),
)
def test_sizeless_camera_check_over_points(
    focal: float, pp: tuple[float, float], dist: list[float], uv: list[tuple[float, float]]
) -> None:
    """``Camera.check_over_points`` (a camera without size, checked over its image points) on
    any finite camera and any points: it returns or raises an InputError."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cam = Camera(focal, principal_point=pp, distortion=dist)
        except InputError:
            return
        pts = np.array(uv, dtype=float).reshape(-1, 2)
        try:
            cam.check_over_points(pts)
        except InputError as e:
            assert str(e) and "\n" not in str(e)


@FUZZ
@given(
    R=st.one_of(
        st.lists(st.lists(numbers, min_size=3, max_size=3), min_size=3, max_size=3),
        st.lists(numbers, max_size=9),
        anything,
    ),
    center=st.one_of(st.lists(numbers, min_size=3, max_size=3), anything),
    hpr=st.tuples(numbers, numbers, numbers),
)
def test_pose_validator(R: Any, center: Any, hpr: tuple[Any, Any, Any]) -> None:
    """``Pose`` and ``Pose.from_heading_pitch_roll`` on any values: a proper rotation and a
    finite centre, or an InputError."""
    for make in (lambda: Pose(R, center), lambda: Pose.from_heading_pitch_roll(center, *hpr)):
        try:
            pose = make()
        except InputError:
            continue
        assert np.all(np.isfinite(pose.R)) and np.all(np.isfinite(pose.center))
        assert np.allclose(pose.R @ pose.R.T, np.eye(3), atol=1e-6)


@FUZZ
@given(
    d=st.dictionaries(
        st.sampled_from(
            [
                "crs",
                "x",
                "y",
                "z",
                "latitude",
                "longitude",
                "altitude",
                "heading",
                "pitch",
                "roll",
                "omega",
                "phi",
                "kappa",
                "yaw",
                "sigma_xy_m",
                "sigma_z_m",
                "sigma_angle_deg",
            ]
        ),
        st.one_of(numbers, st.sampled_from(["EPSG:32734", "EPSG:4326", "12.5", ""]), anything),
        max_size=10,
    ),
    json_numbers=st.booleans(),
)
def test_approx_pose_validator(d: dict[str, Any], json_numbers: bool) -> None:
    """``ApproxPose.from_dict`` on any record: a pose with finite numbers, or an InputError."""
    try:
        a = ApproxPose.from_dict(d, source="fuzz", json_numbers=json_numbers, crs="EPSG:32734")
    except InputError:
        return
    vals = (a.x, a.y, a.z, a.heading, a.pitch, a.roll, a.sigma_xy_m, a.sigma_z_m)
    assert all(math.isfinite(v) for v in vals)


# -- regression cases: crashes the fuzzer found (each one was an exception other than
# InputError before its reader was fixed) -------------------------------------------------------


def _with(doc: Any, path: tuple[Any, ...], raw: str) -> bytes:
    """``doc`` as JSON with the value at ``path`` replaced by the raw JSON text ``raw``."""
    return _mutate_json(doc, path, "replace", "raw:" + raw).encode()


_BIG = str(10**400)  # a JSON integer beyond float range (float() raises OverflowError)
_CAMERA_ID = next(iter(OPENSFM))

#: (reader, file name, content): each one raised something other than InputError.
REGRESSIONS: list[tuple[str, str, bytes]] = [
    # RecursionError from the JSON parser, in every JSON reader
    ("approx-json", "approx.json", _DEEP.encode()),
    ("landmarks-geojson", "lm.geojson", _DEEP.encode()),
    ("camera-json", "camera.json", _DEEP.encode()),
    ("result-json", "RESULT.json", _DEEP.encode()),
    ("result-json", "RESULT.json", _with(RESULT_JSON, ("center",), _DEEP)),
    # ValueError: an integer of more than 4300 digits (int/str conversion limit)
    ("approx-json", "approx.json", _HUGE_INT.encode()),
    ("approx-json", "approx.json", _with(APPROX_JSON, ("x",), _HUGE_INT)),
    ("landmarks-geojson", "lm.geojson", _with(LANDMARK_GEOJSON, ("features",), _HUGE_INT)),
    ("camera-json", "camera.json", _with(CAMERA_JSON, ("focal_px",), _HUGE_INT)),
    (
        "camera-orthority",
        "int_param.yaml",
        b"c:\n  type: pinhole\n  im_size: [" + _HUGE_INT.encode() + b", 9]\n  focal_len: 1\n",
    ),
    ("camera-orthority", "int_param.yaml", b"c:\n  type: " + b"[" * 500 + b"]" * 500 + b"\n"),
    # OverflowError: an integer beyond float range where a number is expected
    ("result-json", "RESULT.json", _with(RESULT_JSON, ("center", "x"), _BIG)),
    ("result-json", "RESULT.json", _with(RESULT_JSON, ("heading_deg",), _BIG)),
    ("truth-json", "truth.json", _with(TRUTH_JSON, ("pose", "center", 0), _BIG)),
    ("camera-json", "camera.json", _with(CAMERA_JSON, ("focal_px",), _BIG)),
    ("camera-json", "camera.json", _with(CAMERA_JSON, ("size", 0), _BIG)),
    ("camera-json", "camera.json", _with(CAMERA_JSON, ("principal_point", 1), _BIG)),
    ("camera-json", "camera.json", _with(CAMERA_JSON, ("distortion", "k1"), _BIG)),
    ("camera-metric", "camera.json", _with(CAMERA_METRIC, ("focal_mm",), _BIG)),
    ("camera-metric", "camera.json", _with(CAMERA_METRIC, ("pixel_size_mm",), _BIG)),
    ("camera-orthority", "int_param.json", _with(ORTHORITY, ("Integraph DMC", "im_size", 0), _BIG)),
    ("camera-orthority", "int_param.json", _with(ORTHORITY, ("Integraph DMC", "cx"), _BIG)),
    ("camera-opensfm", "cameras.json", _with(OPENSFM, (_CAMERA_ID, "focal_x"), _BIG)),
    (
        "camera-reconstruction",
        "reconstruction.json",
        _with(RECONSTRUCTION, (0, "cameras", _CAMERA_ID, "width"), _BIG),
    ),
    (
        "landmarks-geojson",
        "lm.geojson",
        _with(LANDMARK_GEOJSON, ("features", 0, "geometry", "coordinates", 0), _BIG),
    ),
    ("approx-json", "approx.json", _with(APPROX_JSON, ("heading",), _BIG)),
    # csv.Error: a field beyond the csv module's 128 KiB limit
    ("landmarks-csv", "lm.csv", b"id,x,y,z\n" + b"x" * 200_000 + b",1,2,3\n"),
    (
        "correspondences",
        "corr.csv",
        CORRESPONDENCES.encode() + b"L9," + b"1" * 200_000 + b",2,3,4,5,1\n",
    ),
]


@pytest.mark.parametrize(
    ("target", "fname", "content"),
    REGRESSIONS,
    ids=[f"{t}-{i}" for i, (t, _, _) in enumerate(REGRESSIONS)],
)
def test_regressions_raise_input_error(
    tmp_path: Path, target: str, fname: str, content: bytes
) -> None:
    reader = {t[0]: t[1] for t in TARGETS}[target]
    p = tmp_path / fname
    p.write_bytes(content)
    assert _outcome(reader, p) == "InputError"


@pytest.mark.parametrize(
    "make",
    [
        lambda: Pose({}, [0.0, 0.0, 0.0]),
        lambda: Pose(np.eye(3), ""),
        lambda: Pose("abc", [0.0, 0.0, 0.0]),
        lambda: Pose([[1.0, 0.0], [0.0, 1.0, 0.0]], [0.0, 0.0, 0.0]),
        lambda: Pose.from_heading_pitch_roll([0.0, 0.0, 0.0], 10**400, 0.0, 0.0),
        lambda: Pose.from_heading_pitch_roll({}, 0.0, 0.0, 0.0),
        lambda: Camera(10**400, size=(10, 10)),
        lambda: Camera("abc", size=(10, 10)),
        lambda: Camera(100.0, size=(10, 10), distortion="none"),
        lambda: Camera(100.0, size=(10, 10), distortion={"k1": [1.0, 2.0]}),
        lambda: Camera(100.0, size=({}, 10)),
    ],
    ids=[
        "pose-R-dict",
        "pose-center-str",
        "pose-R-str",
        "pose-R-ragged",
        "hpr-huge-int",
        "hpr-center-dict",
        "camera-focal-huge-int",
        "camera-focal-str",
        "camera-distortion-str",
        "camera-distortion-list",
        "camera-size-dict",
    ],
)
def test_validator_regressions_raise_input_error(make: Callable[[], Any]) -> None:
    """Values the validator fuzzing found: TypeError, ValueError or OverflowError before."""
    with pytest.raises(InputError):
        make()
