"""Example RANSAC models (the paper's line and circle), re-exported from :mod:`georeg.robust`."""

from .robust.models import Circle2D, Line2D

__all__ = ["Line2D", "Circle2D"]
