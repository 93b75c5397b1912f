"""georeg: aerial-image georegistration by RANSAC location determination.

The public API is flat (as in scikit-image): everything a user needs is importable from
``georeg`` directly. Conventions are stated in :mod:`georeg.rotation`, :mod:`georeg.camera`
and ``docs/conventions.md``.
"""

from .camera import Camera, Distortion, Pose
from .errors import DegenerateInputError, GeoregError, InputError, ResectionError
from .rotation import (
    hpr_from_opk,
    hpr_from_rotation,
    opk_from_hpr,
    opk_from_rotation,
    rotation_from_hpr,
    rotation_from_opk,
)

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "Distortion",
    "Pose",
    "GeoregError",
    "InputError",
    "DegenerateInputError",
    "ResectionError",
    "rotation_from_hpr",
    "hpr_from_rotation",
    "rotation_from_opk",
    "opk_from_rotation",
    "hpr_from_opk",
    "opk_from_hpr",
]
