"""Coordinate reference systems (pyproj).

Axis order: **always x/y = easting/northing or longitude/latitude**, whatever the CRS's
authority axis order says (pyproj ``always_xy=True`` everywhere). Angles are degrees, linear
units metres.

Meridian convergence
--------------------
``gamma = meridian_convergence(crs, x, y)`` is the angle, in degrees clockwise, from *true*
north (the meridian through the point) to *grid* north (+y of ``crs``). Hence an azimuth
measured from grid north converts to true north as ``true = grid + gamma``
(:func:`true_heading`). For transverse Mercator, ``tan(gamma) = tan(lon - lon0) * sin(lat)``
on the sphere: positive east of the central meridian in the northern hemisphere, where the
meridians lean toward the central meridian (true north is left of grid north).

Vertical datum: heights are never transformed between datums; ``z`` is passed through as given
(:func:`transfer_pose` converts its unit between the CRSs' vertical axes, :func:`vertical_unit`)
and :func:`vertical_datum_name` reports the datum of a compound CRS so it can be written out.
"""

from __future__ import annotations

import math
import re
import threading
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Geod, Transformer
from pyproj.exceptions import CRSError

from ..errors import InputError

__all__ = [
    "parse_crs",
    "horizontal_crs",
    "require_earth_crs",
    "is_metric_projected",
    "working_crs",
    "frame_distortion",
    "utm_crs",
    "meridian_convergence",
    "true_heading",
    "grid_heading",
    "transfer_pose",
    "transform_points",
    "lon_near",
    "geocentric_hint",
    "vertical_datum_name",
    "vertical_unit",
    "crs_to_dict",
    "crs_label",
]

_WGS84 = CRS.from_epsg(4326)


def parse_crs(value: Any) -> CRS:
    """A :class:`pyproj.CRS` from an EPSG code (int or digits), ``"EPSG:xxxx"``, WKT, a PROJ
    string, PROJJSON, an existing CRS, or the ``crs`` member of a GeoJSON 2008 file
    (``{"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32734"}}``, or
    ``{"type": "EPSG", "properties": {"code": 32734}}``), as older GDAL and QGIS write it.

    Raises
    ------
    InputError
        Naming the value when it is not a CRS pyproj understands.
    """
    if isinstance(value, CRS):
        return value
    if value is None or isinstance(value, bool):
        raise InputError(f"crs: not a coordinate reference system: {value!r}")
    named = _geojson_crs_name(value)
    if named is not None:
        try:
            return parse_crs(named)
        except InputError:
            raise InputError(f"crs: cannot parse {value!r} (its name {named!r})") from None
    v: Any = value
    if isinstance(value, str):
        v = value.strip()
        code = _EPSG_SPELLING.fullmatch(v)
        if v.isdigit():
            v = int(v)
        elif code:  # "EPSG 32734", "EPSG::32734", "epsg_32734": one code however spelt
            v = int(code.group(1))
    elif hasattr(value, "to_wkt"):  # rasterio.crs.CRS and friends
        v = value.to_wkt()
    try:
        return CRS.from_user_input(v)
    except (CRSError, TypeError, ValueError) as e:
        shown = value if len(str(value)) < 120 else str(value)[:117] + "..."
        hint = _utm_hint(str(value))
        raise InputError(f"crs: cannot parse {shown!r} ({hint or e})") from None


def _geojson_crs_name(value: Any) -> str | int | None:
    """The CRS a GeoJSON 2008 ``crs`` member names (``"type": "name"`` with
    ``properties.name``, or ``"type": "EPSG"`` with ``properties.code``), None for any other
    value (PROJJSON, whose ``type`` is a CRS kind, included)."""
    if not isinstance(value, dict) or not isinstance(value.get("properties"), dict):
        return None
    kind = str(value.get("type", "")).lower()
    props = value["properties"]
    if kind == "name" and isinstance(props.get("name"), str):
        return str(props["name"])
    if kind == "epsg" and isinstance(props.get("code"), (int, str)):
        return f"EPSG:{props['code']}"
    return None


# An EPSG code with another separator than PROJ's "EPSG:" (or none).
_EPSG_SPELLING = re.compile(r"(?i)epsg\s*[:_ ]*\s*(\d{4,6})")
# A UTM zone by its number and hemisphere ("UTM 34S", "utm34s", "UTM zone 34 south"), which
# PROJ does not read as a CRS name: the datum is not said, so it is named, not guessed.
_UTM_SPELLING = re.compile(
    r"(?i)\s*(?:wgs\s*-?\s*84\s*[/,]?\s*)?utm\s*(?:zone)?\s*(\d{1,2})\s*([NS]|north|south)\s*"
)


def _utm_hint(text: str) -> str:
    """For a UTM zone given as "UTM 34S": the EPSG code of that zone on WGS 84, as a hint."""
    m = _UTM_SPELLING.fullmatch(text)
    if m is None or not 1 <= int(m.group(1)) <= 60:
        return ""
    zone, south = int(m.group(1)), m.group(2)[0].upper() == "S"
    code = (32700 if south else 32600) + zone
    return (
        f"a UTM zone is given by its EPSG code: WGS 84 / UTM zone {zone}{'S' if south else 'N'} "
        f"is EPSG:{code} (another datum's zone has another code)"
    )


def horizontal_crs(crs: Any) -> CRS:
    """The horizontal part of a (possibly compound or 3-D) CRS."""
    crs = parse_crs(crs)
    if crs.is_compound:
        for sub in crs.sub_crs_list:
            if sub.is_projected or sub.is_geographic:
                return sub
    if crs.is_geographic and len(crs.axis_info) == 3:
        return crs.geodetic_crs.to_2d() if crs.geodetic_crs is not None else crs.to_2d()
    return crs


def require_earth_crs(crs: Any, where: str) -> CRS:
    """``crs`` as a :class:`pyproj.CRS` when it can be placed on the Earth, else an error.

    A map (an orthophoto, a DEM) can be used only in a CRS whose horizontal part is projected
    or geographic: an engineering CRS (WKT ``LOCAL_CS`` / ``ENGCRS``, e.g. a site grid or a
    photogrammetry project's local frame) has no datum tying it to the Earth, so no
    transformation to or from any other CRS exists; a vertical or geocentric CRS has no
    horizontal grid.

    Parameters
    ----------
    crs : anything :func:`parse_crs` accepts
        The CRS (e.g. a raster's ``ds.crs``).
    where : str
        Names the file (or field) the CRS comes from in the error message.

    Returns
    -------
    pyproj.CRS

    Raises
    ------
    InputError
        ``"<where>: its CRS ... cannot be placed on the Earth ..."``, one line.
    """
    try:
        c = parse_crs(crs)
    except InputError as e:
        raise InputError(f"{where}: {str(e).removeprefix('crs: ')}") from None
    h = horizontal_crs(c)
    if h.is_bound and h.source_crs is not None:
        h = h.source_crs
    if h.is_projected or h.is_geographic:
        return c
    if h.is_engineering:
        kind = "an engineering (local) CRS with no geodetic datum"
    else:
        kind = f"a {h.type_name} with no projected or geographic horizontal part"
    raise InputError(
        f"{where}: its CRS {c.name!r} is {kind}, so it cannot be placed on the Earth; "
        "georeference the file in a projected or geographic CRS (e.g. its UTM zone, "
        "gdalwarp -t_srs EPSG:326zz) or assign the right one (gdal_edit.py -a_srs)"
    )


def is_metric_projected(crs: Any) -> bool:
    """True when the horizontal CRS is projected with metre axes."""
    h = horizontal_crs(crs)
    if not h.is_projected:
        return False
    units = {(a.unit_name or "").lower() for a in h.axis_info[:2]}
    return units <= {"metre", "meter", "m"}


def utm_crs(lon: float, lat: float) -> CRS:
    """The WGS 84 / UTM zone CRS (EPSG 326zz north, 327zz south) containing (lon, lat)."""
    if not (math.isfinite(lon) and math.isfinite(lat) and -90 <= lat <= 90):
        raise InputError(f"cannot pick a UTM zone for lon={lon!r}, lat={lat!r}")
    zone = int(math.floor(((lon + 180.0) % 360.0) / 6.0)) + 1
    zone = min(max(zone, 1), 60)
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)


#: Largest scale error |k - 1| (along the meridian or the parallel) a projected CRS may have
#: at the photo to serve as the working frame. Poses are solved with map coordinates and
#: heights as one Cartesian frame, so a scale factor k scales the solved flying height by k
#: (heights are not scaled). UTM within its zone (k = 0.9996 ... 1.001), state plane and
#: national grids stay the frame, as their users' exterior orientations expect; Web Mercator
#: (k = 1 / cos(latitude): 1.21 at 34 degrees) or a UTM zone used far outside it do not.
MAX_FRAME_SCALE_ERROR = 1.5e-3
#: Largest angular distortion (degrees) of a working frame: conformal projections have none;
#: equal-area or equidistant ones (Albers, plate carree in metres) skew the attitude.
MAX_FRAME_ANGULAR_DISTORTION_DEG = 0.01

_GEOD = Geod(ellps="WGS84")


def frame_distortion(crs: Any, lon: float, lat: float) -> tuple[float, float]:
    """Scale error and angular distortion of a projected ``crs`` at (``lon``, ``lat``) (WGS 84
    degrees): (largest |k - 1| over all directions, largest change of an angle in degrees).

    From the scales h (meridian) and k (parallel) of ~10 m geodesic steps north and east of
    the point mapped into ``crs``, and the angle theta between their images, through Tissot's
    indicatrix (Snyder 1987, eqs. 4-12 to 4-14): a + b = sqrt(h^2 + k^2 + 2 h k sin theta),
    a - b = sqrt(h^2 + k^2 - 2 h k sin theta), omega = 2 asin((a - b) / (a + b)). Numerical
    (as :func:`meridian_convergence`), so it holds for any projection.
    """
    h_crs = horizontal_crs(crs)
    d = 1e-4  # degrees, ~11 m
    lons = np.array([lon, lon, lon + d])
    lats = np.array([lat, min(lat + d, 90.0), lat])
    x, y = transform_points(_WGS84, h_crs, lons, lats)
    _, _, s_north = _GEOD.inv(lons[0], lats[0], lons[1], lats[1])
    _, _, s_east = _GEOD.inv(lons[0], lats[0], lons[2], lats[2])
    vn = np.array([x[1] - x[0], y[1] - y[0]]) / s_north
    ve = np.array([x[2] - x[0], y[2] - y[0]]) / s_east
    h, k = float(np.hypot(*vn)), float(np.hypot(*ve))
    sin_t = abs(float(vn[0] * ve[1] - vn[1] * ve[0])) / max(h * k, 1e-300)
    ap = math.sqrt(h * h + k * k + 2.0 * h * k * sin_t)
    bp = math.sqrt(max(h * h + k * k - 2.0 * h * k * sin_t, 0.0))
    a, b = 0.5 * (ap + bp), 0.5 * (ap - bp)
    omega = math.degrees(2.0 * math.asin(min(bp / ap, 1.0))) if ap > 0 else 180.0
    return max(abs(a - 1.0), abs(b - 1.0)), omega


def working_crs(crs: Any, x: float, y: float) -> CRS:
    """The metric CRS to work in around (x, y), given in ``crs``.

    ``crs`` itself when it is projected in metres and, at the point, true to scale within
    :data:`MAX_FRAME_SCALE_ERROR` and conformal within
    :data:`MAX_FRAME_ANGULAR_DISTORTION_DEG`; otherwise the UTM zone containing the point.
    A frame's heights are metres: of a compound CRS whose heights are in another unit
    (``EPSG:32734+6360``, feet) the frame is the horizontal part.
    """
    crs = parse_crs(crs)
    lon, lat = transform_points(crs, _WGS84, [x], [y])
    lo, la = float(lon[0]), float(lat[0])
    if is_metric_projected(crs):
        scale, skew = frame_distortion(crs, lo, la)
        if scale <= MAX_FRAME_SCALE_ERROR and skew <= MAX_FRAME_ANGULAR_DISTORTION_DEG:
            return crs if vertical_unit(crs)[1] == 1.0 else horizontal_crs(crs)
    return utm_crs(lo, la)


# Transformers by (source, destination) definition: building one costs about a millisecond,
# transforming a point microseconds, and readers transform a point per row (pyproj >= 3.1
# Transformers are thread-safe). Bounded: cleared when full.
_TRANSFORMERS: dict[tuple[str, str], Transformer] = {}
_TRANSFORMERS_MAX = 64
_TRANSFORMERS_LOCK = threading.Lock()


def _transformer(src: CRS, dst: CRS) -> Transformer:
    key = (src.srs, dst.srs)
    with _TRANSFORMERS_LOCK:
        t = _TRANSFORMERS.get(key)
    if t is None:
        t = Transformer.from_crs(src, dst, always_xy=True)
        with _TRANSFORMERS_LOCK:
            if len(_TRANSFORMERS) >= _TRANSFORMERS_MAX:
                _TRANSFORMERS.clear()
            _TRANSFORMERS[key] = t
    return t


def transform_points(
    src: Any, dst: Any, x: ArrayLike, y: ArrayLike, z: ArrayLike | None = None
) -> tuple[NDArray[np.float64], ...]:
    """Transform horizontal positions from ``src`` to ``dst`` (x/y order, see module doc).

    Parameters
    ----------
    src, dst : anything :func:`parse_crs` accepts
    x, y : arrays of the same shape
        Easting/longitude and northing/latitude in ``src``.
    z : array, optional
        Heights; returned unchanged (no vertical datum transformation).

    Returns
    -------
    (x, y) or (x, y, z) float arrays in ``dst``.
    """
    s = horizontal_crs(src)
    d = horizontal_crs(dst)
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    if s == d:
        xo, yo = xa.copy(), ya.copy()
    else:
        xo, yo = _transformer(s, d).transform(xa, ya)
        xo = np.asarray(xo, dtype=float)
        yo = np.asarray(yo, dtype=float)
    if z is None:
        return xo, yo
    return xo, yo, np.array(z, dtype=float)


def geocentric_hint(crs: CRS) -> str:
    """For the refusal of a CRS with no horizontal part: "; ..." saying what to give instead
    when it is geocentric (ECEF X, Y, Z, as GNSS and some trajectories give positions; the
    bare name, "WGS 84", reads like the geographic CRS), else ""."""
    if not crs.is_geocentric:
        return ""
    return (
        "; it is geocentric (Earth-centred X, Y, Z): give the position as longitude, latitude "
        "and ellipsoidal height in EPSG:4979 (pyproj: Transformer.from_crs(4978, 4979))"
    )


def lon_near(lon: ArrayLike, ref: float) -> NDArray[np.float64]:
    """Longitudes (degrees) moved by whole turns to within 180 degrees of ``ref``.

    pyproj gives longitudes in -180..180, but a geographic raster over the antimeridian holds
    e.g. 179.9..180.1 (or -180.1..-179.9): east of 180 a position must keep counting up, to
    the raster's columns, not jump 360 degrees (a whole raster's width away). ``ref`` is the
    raster's centre longitude."""
    a = np.asarray(lon, dtype=float)
    return np.asarray(a - 360.0 * np.round((a - ref) / 360.0), dtype=float)


def meridian_convergence(crs: Any, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64] | float:
    """Angle (degrees, clockwise) from true north to grid north at (x, y) in ``crs``.

    Computed numerically from the grid direction of a short northward geodetic step, so it is
    valid for any projection. Zero for a geographic CRS.
    """
    h = horizontal_crs(crs)
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    scalar = xa.ndim == 0 and ya.ndim == 0
    if h.is_geographic:
        out = np.zeros(np.broadcast(xa, ya).shape)
    else:
        geo = h.geodetic_crs or _WGS84
        lon, lat = _transformer(h, geo).transform(xa, ya)
        lon = np.asarray(lon, dtype=float)
        lat = np.asarray(lat, dtype=float)
        # A symmetric northward step of ~1 m; near the pole, step south/north around it.
        dlat = 1e-5
        inv = _transformer(geo, h)
        xn, yn = inv.transform(lon, np.minimum(lat + dlat, 90.0))
        xs, ys = inv.transform(lon, np.maximum(lat - dlat, -90.0))
        # Grid azimuth of true north; convergence is its negative.
        az = np.degrees(np.arctan2(np.asarray(xn) - xs, np.asarray(yn) - ys))
        out = -az
    return float(out) if scalar else out


def true_heading(grid_heading: ArrayLike, crs: Any, x: ArrayLike, y: ArrayLike) -> Any:
    """Azimuth from true north (degrees, [0, 360)) of an azimuth from grid north at (x, y)."""
    g = np.asarray(grid_heading, dtype=float) + meridian_convergence(crs, x, y)
    g = np.mod(g, 360.0)
    return float(g) if np.ndim(g) == 0 else g


def grid_heading(true_heading_deg: ArrayLike, crs: Any, x: ArrayLike, y: ArrayLike) -> Any:
    """Inverse of :func:`true_heading`: azimuth from grid north (degrees, [0, 360))."""
    g = np.asarray(true_heading_deg, dtype=float) - meridian_convergence(crs, x, y)
    g = np.mod(g, 360.0)
    return float(g) if np.ndim(g) == 0 else g


def transfer_pose(
    center: ArrayLike, hpr: tuple[float, float, float], src: Any, dst: Any
) -> tuple[NDArray[np.float64], tuple[float, float, float]]:
    """Express a camera centre and attitude given in ``src`` in ``dst``.

    The centre is transformed by pyproj; heights keep their datum (no vertical datum
    transformation) and are converted between the units of the two CRSs' vertical axes
    (:func:`vertical_unit`: metres unless a compound CRS says otherwise, e.g.
    ``EPSG:32734+6360``, NAVD88 height in US survey feet). The local level frame
    is built on each CRS's grid north, so only the heading changes: by the difference of the
    two meridian convergences at the point (:func:`meridian_convergence`; zero for a
    geographic CRS, whose grid north is true north). Exact between conformal frames; poses
    are solved in one (:func:`working_crs`).

    Parameters
    ----------
    center : (3,) array
        x, y, z in ``src``.
    hpr : (heading, pitch, roll)
        Degrees, heading relative to the grid north of ``src``.
    src, dst : anything :func:`parse_crs` accepts

    Returns
    -------
    (center (3,) in ``dst``, (heading, pitch, roll) relative to the grid north of ``dst``)
    """
    c = np.asarray(center, dtype=float)
    s, d = parse_crs(src), parse_crs(dst)
    if s.equals(d):
        return c.copy(), hpr
    x, y, z = transform_points(s, d, [c[0]], [c[1]], [c[2]])
    # The datum is kept; the unit is that of each CRS's vertical axis (metres without one).
    z = z * (vertical_unit(s)[1] / vertical_unit(d)[1])
    t = true_heading(hpr[0], s, c[0], c[1])
    h = grid_heading(t, d, float(x[0]), float(y[0]))
    return np.array([x[0], y[0], z[0]], dtype=float), (float(h), hpr[1], hpr[2])


def vertical_datum_name(crs: Any) -> str | None:
    """Name of the vertical datum of a compound (or vertical) CRS, else None."""
    if crs is None:
        return None
    c = parse_crs(crs)
    subs = c.sub_crs_list if c.is_compound else [c]
    for sub in subs:
        if sub.is_vertical:
            return sub.datum.name if sub.datum is not None else sub.name
    return None


def vertical_unit(crs: Any) -> tuple[str, float]:
    """(name, metres per unit) of the heights of ``crs``: its vertical axis's unit (the
    vertical part of a compound CRS, a vertical CRS, the height of a 3-D geographic CRS),
    else ("metre", 1.0), the unit of heights wherever a CRS states none."""
    c = parse_crs(crs)
    subs = c.sub_crs_list if c.is_compound else [c]
    for sub in subs:
        if sub.is_vertical and sub.axis_info:
            ax = sub.axis_info[0]
        elif sub.is_geographic and len(sub.axis_info) == 3:
            ax = sub.axis_info[2]
        else:
            continue
        f = float(ax.unit_conversion_factor)
        if math.isfinite(f) and f > 0:
            return str(ax.unit_name), f
    return "metre", 1.0


def crs_label(crs: Any) -> str:
    """A one-line name of ``crs`` for a ``repr``: ``"EPSG:32734"``, else its name (pyproj's
    own repr is a dozen lines of axes and area of use)."""
    c = parse_crs(crs)
    code = c.to_epsg(min_confidence=100)
    return f"EPSG:{code}" if code is not None else c.name


def crs_to_dict(crs: Any) -> dict[str, Any]:
    """JSON-ready description: ``{"wkt": ..., "epsg": int or None, "vertical_datum": ...}``."""
    c = parse_crs(crs)
    return {
        "wkt": c.to_wkt(),
        "epsg": c.to_epsg(),
        "name": c.name,
        "vertical_datum": vertical_datum_name(c),
    }
