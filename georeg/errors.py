"""Exception hierarchy of georeg.

Every error a user can cause by the data they pass derives from :class:`GeoregError`, so the CLI
can turn them into one-line messages with a non-zero exit status instead of tracebacks.
"""

from __future__ import annotations

__all__ = [
    "GeoregError",
    "InputError",
    "DegenerateInputError",
    "ResectionError",
]


class GeoregError(Exception):
    """Base class of every error georeg raises on purpose."""


class InputError(GeoregError, ValueError):
    """Input that cannot be used: wrong shape, NaN/inf, unreadable file, bad field."""


class DegenerateInputError(InputError):
    """Geometrically degenerate input: duplicates, collinear points, too few points,
    points behind the camera."""


class ResectionError(GeoregError, RuntimeError):
    """The location determination found no significant consensus (the reason says why)."""
