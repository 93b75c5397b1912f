"""SolveOptions: georegister's options as one validated struct, with keyword shortcuts."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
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


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"max_iterations": 0}, "max_iterations must be an integer >= 1, got 0"),
        ({"max_iterations": -1}, "max_iterations must be an integer >= 1, got -1"),
        ({"max_iterations": 2.5}, "max_iterations must be an integer >= 1, got 2.5 (a float)"),
        ({"n_landmarks": 0}, "n_landmarks must be an integer >= 6 (the six-member rule), got 0"),
        ({"template_px": 4}, "template_px must be an integer >= 8 and <= 256, got 4"),
        ({"template_px": 300}, "template_px must be an integer >= 8 and <= 256, got 300"),
        ({"template_px": "32"}, "template_px must be an integer >= 8 and <= 256, got '32'"),
        ({"max_sigma_px": 0.0}, "max_sigma_px must be a finite number > 0, got 0.0"),
        ({"min_sigma_px": -1.0}, "min_sigma_px must be a finite number > 0, got -1.0"),
        (
            {"min_sigma_px": 2.0, "max_sigma_px": 1.0},
            "min_sigma_px must be <= max_sigma_px, got min_sigma_px=2.0 > max_sigma_px=1.0",
        ),
        ({"dem_nodata": float("nan")}, "dem_nodata must be a finite number or None, got nan"),
        ({"seed": "a"}, "seed must be an integer >= 0 or None, got 'a' (a str)"),
        ({"seed": -1}, "seed must be an integer >= 0 or None, got -1"),
        ({"seed": 1.5}, "seed must be an integer >= 0 or None, got 1.5 (a float)"),
        ({"ortho_sigma_m": -1.0}, "ortho_sigma_m must be a finite number >= 0 or None, got -1.0"),
        (
            {"dem_sigma_m": float("inf")},
            "dem_sigma_m must be a finite number >= 0 or None, got inf",
        ),
        ({"frame_correlation": 1.5}, "frame_correlation must be a finite number >= 0 and <= 1"),
        ({"confidence": 1.0}, "confidence must be a finite number > 0 and < 1, got 1.0"),
        ({"max_sigma0": 0}, "max_sigma0 must be a finite number > 0, got 0.0"),
        ({"refine_template_scale": 0.5}, "refine_template_scale must be a finite number >= 1"),
        ({"height_range": (300.0,)}, "height_range must be 2 finite numbers or None"),
        ({"height_range": (600.0, 300.0)}, "height_range must be (min, max) metres with 0 < min"),
        ({"search_area": (0, 0, float("nan"), 1)}, "search_area must be 4 finite numbers"),
        ({"progress": 3}, "progress must be a callable(stage, i, n) or None, got 3"),
    ],
)
def test_invalid_numbers_are_refused_naming_field_and_value(
    kw: dict[str, object], message: str
) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        SolveOptions(**kw)  # type: ignore[arg-type]


def test_valid_numbers_are_kept() -> None:
    opt = SolveOptions(
        seed=np.int64(3),
        template_px=np.int32(8),
        n_landmarks=6,
        max_iterations=1,
        dem_nodata=0,
        ortho_sigma_m=0,
        dem_sigma_m=0.0,
        frame_correlation=0,
        refine_template_scale=None,
        min_sigma_px=1.0,
        search_area=(0, 0, 1, 1),
        height_range=(300, 300),
    )
    assert (opt.seed, opt.template_px, opt.max_iterations) == (3, 8, 1)
    assert SolveOptions(template_px=256, seed=None).template_px == 256


def test_georegister_refuses_zero_rounds_before_reading_anything() -> None:
    cam = georeg.Camera(focal_px=1000.0, size=(1500, 1000))
    for n in (0, -1):
        with pytest.raises(InputError, match=f"max_iterations must be an integer >= 1, got {n}"):
            georeg.georegister("missing.jpg", "o.tif", "d.tif", cam, None, max_iterations=n)


def test_georegister_refuses_a_search_area_beside_an_approximate_pose() -> None:
    """The guided solve ignored search_area and height_range: the prior alone decided."""
    files = (SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    for kw in ({"search_area": (331000, 6228000, 332000, 6229000)}, {"height_range": (1, 9)}):
        with pytest.raises(InputError, match="give them or approx, not both"):
            georeg.georegister(*files, SAMPLE / "camera.json", SAMPLE / "nadir.approx.json", **kw)


def test_cli_template_limits_are_the_options_limits() -> None:
    from georeg._checks import TEMPLATE_PX_RANGE
    from georeg.cli.solve import solve_command

    (opt,) = [p for p in solve_command.params if p.name == "template_px"]
    assert (opt.type.min, opt.type.max) == TEMPLATE_PX_RANGE  # type: ignore[attr-defined]
    SolveOptions(template_px=TEMPLATE_PX_RANGE[0])
    SolveOptions(template_px=TEMPLATE_PX_RANGE[1])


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
    with pytest.raises(
        TypeError,
        match=r"unexpected keyword argument 'landmark_count' \(did you mean 'n_landmarks'\?\)$",
    ):
        georeg.georegister(*files, cam, approx, landmark_count=40)
