"""georeg: aerial-image georegistration by RANSAC location determination.

The public API is flat (as in scikit-image): everything a user needs is importable from
``georeg`` directly. Conventions are stated in :mod:`georeg.rotation`, :mod:`georeg.camera`
and ``docs/conventions.md``.

The names are loaded on first use (PEP 562): ``import georeg`` itself imports no numpy,
OpenCV, rasterio or numba, so that ``georeg --help`` and commands that need little start at
once. ``georeg.X`` and ``from georeg import X`` work as if everything were imported eagerly.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what type checkers and IDEs see: the eager imports
    from .camera import Camera, Distortion, Pose
    from .camera_formats import read_camera, read_film_camera
    from .errors import DegenerateInputError, GeoregError, InputError, ResectionError
    from .exif_camera import TagCamera, camera_from_tags
    from .features.landmarks import Landmark
    from .features.matching import Match
    from .flight import FlightOptions, flight
    from .geo.raster import Raster
    from .ortho import OrthoImage, OrthoOptions, orthorectify, write_orthophoto
    from .pipeline import ApproxPose, GeoregResult, SolveOptions, georegister
    from .pnp import (
        Alternative,
        RefineOptions,
        RefineResult,
        Resection,
        ResectOptions,
        dlt,
        p3p,
        p3p_batch,
        p4p_planar,
        pnp,
        refine,
        resect,
    )
    from .robust import (
        Circle2D,
        Line2D,
        RansacModel,
        RansacOptions,
        RansacResult,
        expected_trials,
        ransac,
        trials_for_confidence,
        trials_sd,
    )
    from .rotation import (
        hpr_from_opk,
        hpr_from_rotation,
        opk_from_hpr,
        opk_from_rotation,
        rotation_from_hpr,
        rotation_from_opk,
    )
    from .scan import FiducialMark, FilmCamera, InteriorOrientation, rectify_scan

__version__ = "0.1.0"

#: Public name -> the submodule (relative to ``georeg``) that defines it.
_SOURCES: dict[str, str] = {
    **dict.fromkeys(("Camera", "Distortion", "Pose"), ".camera"),
    **dict.fromkeys(("read_camera", "read_film_camera"), ".camera_formats"),
    **dict.fromkeys(("FiducialMark", "FilmCamera", "InteriorOrientation", "rectify_scan"), ".scan"),
    **dict.fromkeys(
        ("DegenerateInputError", "GeoregError", "InputError", "ResectionError"), ".errors"
    ),
    **dict.fromkeys(("TagCamera", "camera_from_tags"), ".exif_camera"),
    **dict.fromkeys(("FlightOptions", "flight"), ".flight"),
    **dict.fromkeys(("OrthoImage", "OrthoOptions", "orthorectify", "write_orthophoto"), ".ortho"),
    **dict.fromkeys(("ApproxPose", "GeoregResult", "SolveOptions", "georegister"), ".pipeline"),
    "Landmark": ".features.landmarks",
    "Match": ".features.matching",
    "Raster": ".geo.raster",
    **dict.fromkeys(
        (
            "Alternative",
            "RefineOptions",
            "RefineResult",
            "ResectOptions",
            "Resection",
            "dlt",
            "p3p",
            "p3p_batch",
            "p4p_planar",
            "pnp",
            "refine",
            "resect",
        ),
        ".pnp",
    ),
    **dict.fromkeys(
        (
            "Circle2D",
            "Line2D",
            "RansacModel",
            "RansacOptions",
            "RansacResult",
            "expected_trials",
            "ransac",
            "trials_for_confidence",
            "trials_sd",
        ),
        ".robust",
    ),
    **dict.fromkeys(
        (
            "hpr_from_opk",
            "hpr_from_rotation",
            "opk_from_hpr",
            "opk_from_rotation",
            "rotation_from_hpr",
            "rotation_from_opk",
        ),
        ".rotation",
    ),
}

__all__ = [
    "Camera",
    "Distortion",
    "Pose",
    "read_camera",
    "read_film_camera",
    "camera_from_tags",
    "TagCamera",
    "FilmCamera",
    "FiducialMark",
    "InteriorOrientation",
    "rectify_scan",
    "GeoregError",
    "InputError",
    "DegenerateInputError",
    "ResectionError",
    "ransac",
    "RansacModel",
    "RansacOptions",
    "RansacResult",
    "Line2D",
    "Circle2D",
    "expected_trials",
    "trials_sd",
    "trials_for_confidence",
    "p3p",
    "p3p_batch",
    "p4p_planar",
    "dlt",
    "pnp",
    "refine",
    "RefineOptions",
    "RefineResult",
    "resect",
    "Resection",
    "ResectOptions",
    "Alternative",
    "georegister",
    "SolveOptions",
    "flight",
    "FlightOptions",
    "ApproxPose",
    "GeoregResult",
    "Landmark",
    "Match",
    "Raster",
    "orthorectify",
    "OrthoOptions",
    "write_orthophoto",
    "OrthoImage",
    "rotation_from_hpr",
    "hpr_from_rotation",
    "rotation_from_opk",
    "opk_from_rotation",
    "hpr_from_opk",
    "opk_from_hpr",
]


#: Public submodules, reachable as ``georeg.<name>`` without an import (``georeg.data`` as
#: ``skimage.data``).
_SUBMODULES = ("data",)


def __getattr__(name: str) -> Any:
    """Import the submodule defining public ``name`` on first use and keep the value."""
    if name in _SUBMODULES:
        return importlib.import_module("." + name, __name__)
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(source, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    # The product only: not the loader's own names (importlib, sys, _SOURCES, ...) nor the
    # internal submodules that importing a product binds on the package.
    return sorted([*__all__, *_SUBMODULES, "__version__"])


class _Package(types.ModuleType):
    """``georeg`` itself. Two public functions share their name with a submodule (``pnp``,
    ``flight``); importing the submodule sets the package's attribute to the module, which
    would hide the function. Eagerly the function was bound last and won; here it always
    does."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            return  # ``georeg.<name>`` stays (or becomes, on first use) the function
        super().__setattr__(name, value)


_SHADOWED = frozenset(n for n, src in _SOURCES.items() if src == "." + n)
sys.modules[__name__].__class__ = _Package
