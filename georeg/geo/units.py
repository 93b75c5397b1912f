"""Cell sizes in the units of their CRS, for messages.

A raster's cell size is in its CRS's axis unit: metres for UTM, degrees for EPSG:4326, feet for
some state planes. :func:`format_cell_size` writes it with that unit (both axes when the cell is
not square) and, when the unit is not the metre, the size on the ground in metres next to it,
e.g. ``6.36e-05° x 5.2e-05° (~5.9 x 5.8 m)``.
"""

from __future__ import annotations

import math
from typing import Any

from .crs import horizontal_crs

__all__ = ["axis_unit", "axis_symbol", "unit_symbol", "format_cell_size"]

#: Short symbols of the axis units pyproj names (lower case); others are written out.
_SYMBOLS = {
    "metre": " m",
    "meter": " m",
    "degree": "°",
    "arc-second": '"',
    "foot": " ft",
    "us survey foot": " ftUS",
    "grad": " gon",
    "radian": " rad",
}


def axis_unit(crs: Any) -> str:
    """Name of the horizontal axis unit of ``crs`` as pyproj gives it.

    Parameters
    ----------
    crs : anything :func:`georeg.geo.crs.parse_crs` accepts
        A projected or geographic CRS (or a compound one with such a part).

    Returns
    -------
    str
        E.g. ``"metre"``, ``"degree"``, ``"US survey foot"``.
    """
    h = horizontal_crs(crs)
    return str(h.axis_info[0].unit_name) if h.axis_info else "unknown"


def axis_symbol(crs: Any) -> str:
    """The short symbol of :func:`axis_unit` as messages write it after a number: ``" m"``,
    ``"°"``, ``" ftUS"``, ``" ft"``; a unit without one is written out (``" chain"``)."""
    return unit_symbol(axis_unit(crs))


def unit_symbol(name: str) -> str:
    """The short symbol of a unit pyproj names (``"US survey foot"`` -> ``" ftUS"``), as
    :func:`axis_symbol` writes it."""
    return _SYMBOLS.get(name.lower(), f" {name}")


def _g(v: float) -> str:
    return f"{v:.3g}"


def _pair(a: float, b: float, unit: str) -> str:
    """``"a<unit>"`` when a and b agree to the printed digits, else ``"a<unit> x b<unit>"``
    (a unit that starts with a space is written once, after the pair)."""
    if _g(a) == _g(b):
        return _g(a) + unit
    if unit.startswith(" "):
        return f"{_g(a)} x {_g(b)}{unit}"
    return f"{_g(a)}{unit} x {_g(b)}{unit}"


def format_cell_size(
    resolution: tuple[float, float],
    crs: Any,
    at: tuple[float, float] | None = None,
) -> str:
    """A cell size for a message, in its CRS's unit, with the metric size when not metres.

    Parameters
    ----------
    resolution : (float, float)
        (x, y) cell size in ``crs`` axis units (positive; e.g. ``OrthoImage.resolution``).
    crs : anything :func:`georeg.geo.crs.parse_crs` accepts
        The raster's CRS.
    at : (float, float), optional
        (x, y) in ``crs`` (longitude, latitude for a geographic CRS) where the ground size of a
        geographic cell is measured (on the CRS's ellipsoid); without it a geographic cell size
        is given in degrees only.

    Returns
    -------
    str
        ``"0.5 m"``, ``"0.5 x 0.25 m"``, ``"6.36e-05° x 5.2e-05° (~5.9 x 5.8 m)"``,
        ``"2 ftUS (~0.61 m)"``.
    """
    rx, ry = (abs(float(v)) for v in resolution)
    h = horizontal_crs(crs)
    name = axis_unit(h)
    unit = _SYMBOLS.get(name.lower(), f" {name}")
    text = _pair(rx, ry, unit)
    if unit == " m":
        return text
    metres: tuple[float, float] | None = None
    if h.is_geographic:
        if at is not None and all(math.isfinite(v) for v in at):
            to_deg = float(h.axis_info[0].unit_conversion_factor) / (math.pi / 180.0)
            lon, lat = float(at[0]), float(at[1])
            dlon, dlat = rx * to_deg, ry * to_deg
            geod = h.get_geod()
            if geod is not None:
                _, _, mx = geod.inv(lon - dlon / 2, lat, lon + dlon / 2, lat)
                _, _, my = geod.inv(lon, lat - dlat / 2, lon, lat + dlat / 2)
                metres = (float(mx), float(my))
    else:
        f = h.axis_info[0].unit_conversion_factor if h.axis_info else None
        if f:
            metres = (rx * float(f), ry * float(f))
    if metres is None:
        return text
    return f"{text} (~{_pair(metres[0], metres[1], ' m')})"
