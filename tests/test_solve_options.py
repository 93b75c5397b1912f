"""SolveOptions: georegister's options as one validated struct, with keyword shortcuts."""

from __future__ import annotations

from pathlib import Path

import pytest

import georeg
from georeg.errors import InputError
from georeg.pipeline import SolveOptions

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def test_defaults_and_shortcuts_merge() -> None:
    base = SolveOptions(n_landmarks=80, seed=3)
    merged = SolveOptions.merged(base, {"seed": 7, "prediction": "plane"})
    assert (merged.n_landmarks, merged.seed, merged.prediction) == (80, 7, "plane")
    assert base.seed == 3  # frozen: the given options are not changed
    assert SolveOptions.merged(None, {}) == SolveOptions()
    assert SolveOptions.merged(base, {}) is base


def test_unknown_shortcut_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_landmark'"):
        SolveOptions.merged(None, {"n_landmark": 10})


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("prediction", "warp", "prediction must be 'render' or 'plane', got 'warp'"),
        ("photo_level", -1, "photo_level must be 'auto' or a level >= 0, got -1"),
        ("photo_level", "high", "photo_level must be 'auto' or a level >= 0, got 'high'"),
        ("photo_level", True, "photo_level must be 'auto' or a level >= 0, got True"),
    ],
)
def test_invalid_options_are_refused(field: str, value: object, message: str) -> None:
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        SolveOptions(**{field: value})  # type: ignore[arg-type]


def test_georegister_takes_options_and_shortcuts_alike() -> None:
    from georeg.approx import read_approx
    from georeg.camera_formats import read_camera

    cam = read_camera(SAMPLE / "camera.json")
    approx = read_approx(SAMPLE / "nadir.approx.json", SAMPLE / "nadir.jpg")
    files = (SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    a = georeg.georegister(*files, cam, approx, options=SolveOptions(n_landmarks=40, seed=2))
    b = georeg.georegister(*files, cam, approx, n_landmarks=40, seed=2)
    assert len(a.landmarks) == len(b.landmarks) <= 40
    assert (a.center == b.center).all() and a.heading_deg == b.heading_deg
    with pytest.raises(TypeError, match="unexpected keyword argument 'landmark_count'"):
        georeg.georegister(*files, cam, approx, landmark_count=40)
