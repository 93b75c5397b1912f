"""Why a solve fails: pure checks on the inputs' numbers and metadata.

Each check takes arrays or metadata (never a file) and returns the cause -- one line naming
the file or value, the likely mistake and the option that fixes it -- or None when the input
looks right. The pipeline stages (:mod:`georeg.pipeline`, :mod:`georeg.geo.scene`) read the
files, call these checks and raise the cause as an InputError or a ResectionError.
``docs/conventions.md`` ("When a solve fails") lists them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FOOT_M",
    "US_SURVEY_FOOT_M",
    "HeightUnit",
    "METRES",
    "FEET",
    "DECIMETRES",
    "Attempt",
    "count",
    "length_unit_m",
    "height_unit",
    "height_unit_conflict",
    "ortho_looks_like_dem",
    "dem_looks_like_ortho",
    "camera_below_terrain",
    "undeclared_dem_nodata",
    "feet_could_explain",
    "unit_could_explain",
    "dem_in_untagged_unit",
    "dem_in_untagged_feet",
    "dem_heights_in_feet",
    "approx_z_in_feet",
    "nothing_matched",
    "footprint_uncovered",
    "photo_size_mismatch",
    "size_of_centre",
    "position_mix_up",
    "angles_in_radians",
    "attitude_near_horizon",
    "approx_angles_in_radians",
    "height_in_feet",
    "points_outside_image",
    "looking_up_from_below",
    "reference_too_coarse",
    "dem_too_coarse",
    "scale_off",
    "photo_mirrored",
    "photo_undistorted",
    "unit_word",
    "FEW_LANDMARKS",
    "SCALE_TOLERANCE",
]

FOOT_M = 0.3048  #: metres per international foot
US_SURVEY_FOOT_M = 1200.0 / 3937.0  #: metres per US survey foot

#: Lowest and highest heights (m) of terrain on Earth, with a margin for geoid and ellipsoid
#: heights: a band of values outside them is not heights in metres.
_LOWEST_M, _HIGHEST_M = -500.0, 9000.0

#: Good matches in one attempt from which "some of the photo matched" (half the six-member
#: rule): fewer are what a photo of another place also produces by chance.
PARTIAL_MATCHES = 3

_FEET_NAMES = {"ft", "foot", "feet", "international foot", "foot (international)", "ft (intl)"}
_US_FEET_NAMES = {
    "us survey foot",
    "us-ft",
    "us_ft",
    "ftus",
    "us ft",
    "us survey feet",
    "foot_us",
    "us_survey_foot",
}
_METRE_NAMES = {"m", "metre", "meter", "metres", "meters"}
#: Decimal multiples of the metre a DEM's band unit may state (an int32 DEM in centimetres or
#: millimetres keeps a LiDAR height's precision), by prefix.
_METRE_MULTIPLES = {"milli": 0.001, "centi": 0.01, "deci": 0.1, "kilo": 1000.0}
_METRE_SYMBOLS = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "km": 1000.0}


@dataclass(frozen=True)
class HeightUnit:
    """The unit of a DEM's heights.

    Attributes
    ----------
    metres : float
        Metres per unit (heights are multiplied by it on reading).
    name : str
        The unit as the file states it (e.g. ``"ft"``, ``"US survey foot"``), ``"m"`` when it
        states none.
    source : str
        Where it is stated: ``"band unit"``, ``"vertical CRS"``, ``"assumed"`` (a diagnosis
        tries it), ``"unstated"`` (taken as metres) or ``"unknown band unit"`` (a band unit
        that names no length georeg knows, ``name``; taken as metres, as unstated).
    """

    metres: float = 1.0
    name: str = "m"
    source: str = "unstated"

    @property
    def stated(self) -> bool:
        """Whether the file says what unit its heights are in."""
        return self.source in ("band unit", "vertical CRS")


METRES = HeightUnit()
FEET = HeightUnit(FOOT_M, "ft", "assumed")
DECIMETRES = HeightUnit(0.1, "dm", "assumed")


def count(n: int, noun: str) -> str:
    """``"1 landmark"``, ``"2 landmarks"``: ``n`` and ``noun`` in the right number."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def length_unit_m(name: str | None) -> float | None:
    """Metres per unit of a length unit's name (a GDAL band unit such as ``"ft"`` or
    ``"cm"``, or a pyproj axis unit such as ``"US survey foot"``); None for no name or one that
    is not a length georeg knows (metre and its decimal multiples mm, cm, dm, km, foot, US
    survey foot).

    Besides the exact names, the unit is read from the words of the name, as writers spell it
    (:func:`_unit_from_words`): ``"U.S. Feet"``, ``"Feet (US)"``, ``"ft_us"``, ``"US survey
    ft"`` are the US survey foot, ``"foot_intl"``, ``"intl ft"`` the foot, ``"m asl"``,
    ``"metres (EGM2008)"`` the metre."""
    if name is None:
        return None
    key = " ".join(str(name).strip().lower().split())
    metric = _metric_unit(key)
    if metric is not None:
        return metric
    if key in _FEET_NAMES:
        return FOOT_M
    if key in _US_FEET_NAMES:
        return US_SURVEY_FOOT_M
    return _unit_from_words(key)


#: Words of a unit name that make a foot the US survey foot, or say it is the international one.
_US_WORDS = {"us", "survey", "usa"}
_INTL_WORDS = {"intl", "international", "int", "iso"}
#: Words that name a foot other than these two (Clarke's, British, Indian, Gold Coast, ...):
#: such a name is not read as either.
_OTHER_FOOT_WORDS = {"clarke", "clarkes", "british", "indian", "sears", "benoit", "gold", "coast"}
_OTHER_FOOT_WORDS |= {"modified", "american", "chain", "link", "yard", "yd", "inch"}
#: Compact spellings of the US survey foot.
_US_FOOT_WORDS = {"ftus", "usft", "usfeet", "usfoot", "sft"}


def _unit_from_words(key: str) -> float | None:
    """The unit of a name (lower case) that is not one of the exact names, from its words
    (dots dropped, so "u.s." is "us"; any other non-alphanumeric character separates words):
    a foot word with a US or survey word is the US survey foot, without one the foot; a name
    whose first word is a metre (or mm, cm, dm, km) and that has no foot word is that unit,
    whatever follows (a datum, "asl"); None otherwise."""
    words = re.sub(r"[^a-z0-9]+", " ", key.replace(".", "")).split()
    if not words or _OTHER_FOOT_WORDS & set(words):
        return None
    if _US_FOOT_WORDS & set(words):
        return US_SURVEY_FOOT_M
    if {"ft", "foot", "feet"} & set(words):
        if _US_WORDS & set(words):
            return None if _INTL_WORDS & set(words) else US_SURVEY_FOOT_M
        return FOOT_M
    return _metric_unit(words[0])


def _metric_unit(word: str) -> float | None:
    """Metres per ``word`` (lower case) when it names the metre or a multiple of it
    ("metre", "m", "cm", "millimeters"); None otherwise."""
    if word in _METRE_NAMES:
        return 1.0
    if word in _METRE_SYMBOLS:
        return _METRE_SYMBOLS[word]
    for prefix, factor in _METRE_MULTIPLES.items():
        if word.startswith(prefix) and word[len(prefix) :] in _METRE_NAMES:
            return factor
    return None


def height_unit(band_unit: str | None, vertical: tuple[str, float] | None) -> HeightUnit:
    """The DEM's height unit from its band unit tag and its vertical CRS.

    Parameters
    ----------
    band_unit : str, optional
        The band's unit tag (GDAL ``GetUnitType``, rasterio ``units``), e.g. ``"ft"``.
    vertical : (name, metres per unit), optional
        The axis unit of the vertical part of a compound CRS (pyproj ``unit_name`` and
        ``unit_conversion_factor``).

    Returns
    -------
    HeightUnit
        The band unit when it names a known length, else the vertical CRS's unit, else metres
        (unstated; ``"unknown band unit"`` when the band unit names no length georeg knows,
        which the solve's warnings then name). :func:`height_unit_conflict` tells when the two
        disagree.
    """
    m = length_unit_m(band_unit)
    if m is not None and band_unit is not None:
        return HeightUnit(m, band_unit.strip(), "band unit")
    if vertical is not None and math.isfinite(vertical[1]) and vertical[1] > 0:
        return HeightUnit(float(vertical[1]), vertical[0], "vertical CRS")
    if band_unit is not None and band_unit.strip():
        return HeightUnit(1.0, band_unit.strip(), "unknown band unit")
    return METRES


def height_unit_conflict(
    dem: str, band_unit: str | None, vertical: tuple[str, float] | None
) -> str | None:
    """Cause when the band unit tag and the vertical CRS state different height units."""
    m = length_unit_m(band_unit)
    if m is None or vertical is None or abs(m - vertical[1]) <= 1e-6 * m:
        return None
    return (
        f"{dem}: the band unit {band_unit!r} and the vertical CRS's unit {vertical[0]!r} "
        "disagree; fix the one that is wrong (gdal_edit -units, or -a_srs)"
    )


def _value_range(values: NDArray[np.floating], valid: NDArray[np.bool_]) -> tuple[float, float]:
    v = values[valid]
    return (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)


def _surface_smoothness(values: NDArray[np.floating], valid: NDArray[np.bool_]) -> float:
    """Median |discrete Laplacian| over median |first difference| of a grid (NaN when too
    small or flat). Terrain is a smooth surface: its curvature is a fraction of its slope
    (about 0.6-0.8 on DEMs). Image texture is rough, nearly independent from pixel to pixel:
    about 1.6-3 on orthophotos and photos (about 3.2 for white noise)."""
    if min(values.shape) < 5:
        return math.nan
    z = np.asarray(values, dtype=np.float64)
    c = z[1:-1, 1:-1]
    ok = valid[1:-1, 1:-1] & valid[:-2, 1:-1] & valid[2:, 1:-1] & valid[1:-1, :-2] & valid[1:-1, 2:]
    lap = np.abs(4.0 * c - z[:-2, 1:-1] - z[2:, 1:-1] - z[1:-1, :-2] - z[1:-1, 2:])[ok]
    grad = np.abs(c - z[1:-1, 2:])[ok & valid[1:-1, 2:]]
    if lap.size < 16 or grad.size < 16:
        return math.nan
    g = float(np.median(grad))
    return float(np.median(lap)) / g if g > 0 else math.nan


def ortho_looks_like_dem(
    ortho: str,
    count_: int,
    dtype: str,
    values: NDArray[np.floating],
    valid: NDArray[np.bool_],
    unit: str = "m",
) -> str | None:
    """Cause when the file given as the orthophoto holds heights: one band of a float or
    signed integer type (what DEMs are stored as; orthophotos are uint8/uint16 DN), values
    in the range of heights on Earth, and a smooth surface instead of image texture.

    Parameters
    ----------
    ortho : str
        The file, for the message.
    count_ : int
        Its number of bands.
    dtype : str
        Its data type (``"float32"``, ``"int16"``, ...).
    values, valid : (h, w) arrays
        The window the solve reads (grey level) and where it is valid.
    unit : str
        The band's unit, for the message (heights are quoted in it).
    """
    kind = np.dtype(dtype).kind
    if count_ != 1 or kind not in "fi":
        return None
    lo, hi = _value_range(values, valid)
    if not (_LOWEST_M <= lo < hi <= _HIGHEST_M / FOOT_M):
        return None
    if not _surface_smoothness(values, valid) < 1.2:
        return None
    return (
        f"{ortho} looks like a DEM (one {dtype} band of heights {lo:.0f}-{hi:.0f} {unit}); "
        "--ortho and --dem swapped?"
    )


def dem_looks_like_ortho(
    dem: str,
    count_: int,
    dtype: str,
    colours: Sequence[str],
    values: NDArray[np.floating],
    valid: NDArray[np.bool_],
) -> str | None:
    """Cause when the file given as the DEM holds an image: three or more uint8/uint16 bands
    or colour bands (red, green, blue, palette; an alpha band alone is a DEM's mask), or one
    8-bit band of image texture.

    Parameters
    ----------
    dem : str
        The file, for the message.
    count_ : int
        Its number of bands.
    dtype : str
        Its data type.
    colours : sequence of str
        Each band's colour interpretation (GDAL names, lower case: ``"red"``, ``"gray"``, ...).
    values, valid : (h, w) arrays
        Band 1 over the window the solve reads, and where it is valid.
    """
    kind = np.dtype(dtype).name
    lo, hi = _value_range(values, valid)
    what = None
    if (count_ >= 3 and kind in ("uint8", "uint16")) or any(
        c in ("red", "green", "blue", "palette") for c in colours
    ):
        what = f"{count_} {kind} bands"
    elif (
        count_ == 1
        and kind == "uint8"
        and hi - lo > 64
        and _surface_smoothness(values, valid) > 1.5
    ):
        what = "one uint8 band of image texture"
    if what is None:
        return None
    return (
        f"{dem} looks like an orthophoto ({what}, values {lo:.0f}-{hi:.0f}); "
        "--ortho and --dem swapped?"
    )


#: A DEM's lowest value is a nodata value the file does not declare when it is at most this
#: (in the DEM's unit: -9999, -32768, -3.4e38 are the usual ones) and at least
#: :data:`NODATA_GAP` below every other value of the window: heights are continuous.
NODATA_AT_MOST = -999.0
#: Likewise its highest value when it is :data:`NODATA_GAP` above every other and one of the
#: fill values some DEMs' voids hold (9999, 32767, 65535, ...) or at least
#: :data:`NODATA_AT_LEAST` (1e20, 1e30, float32's largest 3.4e38): not any value that high,
#: since a DSM in centimetres may hold a flat roof that far above the rest.
NODATA_HIGH_FILLS = frozenset({9999.0, 32767.0, 65535.0, 99999.0, 999999.0, 2147483647.0})
NODATA_AT_LEAST = 1e15
NODATA_GAP = 1000.0


def _fill_value(v: NDArray[np.floating]) -> tuple[float, NDArray[np.floating], str] | None:
    """The lowest or highest value of ``v`` when it stands apart from the others as a fill
    value does (:data:`NODATA_AT_MOST`, :data:`NODATA_HIGH_FILLS`, :data:`NODATA_AT_LEAST`,
    :data:`NODATA_GAP`): (the
    value, the other values, ``"below"`` or ``"above"``); None when neither does."""
    low = float(v.min())
    rest = v[v != low]
    if low <= NODATA_AT_MOST and rest.size and float(rest.min()) - low >= NODATA_GAP:
        return low, rest, "below"
    high = float(v.max())
    rest = v[v != high]
    fill = high in NODATA_HIGH_FILLS or high >= NODATA_AT_LEAST
    if fill and rest.size and high - float(rest.max()) >= NODATA_GAP:
        return high, rest, "above"
    return None


def undeclared_dem_nodata(
    dem: str, values: NDArray[np.floating], valid: NDArray[np.bool_], nodata_given: bool
) -> str | None:
    """Cause when a DEM window's lowest value, held by some cells, is far below all its other
    values (:data:`NODATA_AT_MOST`, :data:`NODATA_GAP`): a nodata value (SRTM's -32768, -9999,
    float32's lowest) the file does not declare, which would be read as heights and put the
    ground kilometres down under part of the photo (a footprint "outside the raster"); or its
    highest value far above all others and a usual fill value (:data:`NODATA_HIGH_FILLS`:
    32767, 65535, ...; :data:`NODATA_AT_LEAST`: float32's largest), which would put the ground
    above the camera ("below the terrain").

    Parameters
    ----------
    dem : str
        The DEM file, for the message.
    values, valid : arrays
        Its cells in the photo's region as stored, and their validity (declared nodata and
        ``--dem-nodata`` already out).
    nodata_given : bool
        Whether ``--dem-nodata`` was given (then only declaring it in the file helps).
    """
    v = values[valid]
    if v.size < 2:
        return None
    found = _fill_value(v)
    if found is None:
        return None
    fill, rest, side = found
    n = int(v.size - rest.size)
    # Exactly, so that the value given back matches the stored one (float32's lowest).
    text = f"{fill:g}" if float(f"{fill:g}") == fill else repr(fill)
    fix = f"declare it (gdal_edit -a_nodata {text} {dem})"
    if not nodata_given:
        fix += f" or give --dem-nodata {text}"
    other = (
        f"the lowest {float(rest.min()):g}"
        if side == "below"
        else f"the highest {float(rest.max()):g}"
    )
    return (
        f"{dem}: {n} cell(s) in the photo's region hold {text}, far {side} every other "
        f"height ({other}): a nodata value the file does not declare? {fix}"
    )


def camera_below_terrain(
    z: float,
    terrain: float,
    dem: str,
    under_camera: bool = True,
    *,
    what: str = "the approximate camera height",
    where_z: str = "APPROX.json 'z', --approx-xyzhpr",
) -> str | None:
    """Cause when the (approximate) camera height is at or below the terrain.

    Parameters
    ----------
    z : float
        Camera height (m, the pose's vertical datum).
    terrain : float
        DEM height (m) under the camera, or the lowest in the photo's region when the camera
        is off the DEM (``under_camera`` False).
    dem : str
        The DEM, for the message.
    what : str
        What ``z`` is, for the message (``"the camera height"`` for a known pose).
    where_z : str
        Where the user gives ``z`` (the option or field), for the message.
    """
    if not (math.isfinite(z) and math.isfinite(terrain)) or z - terrain >= 1.0:
        return None
    where = "under the camera" if under_camera else "lowest in the photo's region"
    if terrain > _HIGHEST_M:  # no terrain is that high: the DEM's unit, not the camera's z
        return (
            f"{what} z={z:.1f} m is below the terrain ({terrain:.1f} m {where} in {dem}), "
            f"higher than any terrain on Earth: are the DEM's heights in centimetres or "
            "another unit? georeg reads metres, or the unit the file states (a band unit "
            "tag such as cm or ft: gdal_edit -units cm; or a vertical CRS)"
        )
    return (
        f"{what} z={z:.1f} m is below the terrain ({terrain:.1f} m "
        f"{where} in {dem}): is z height above ground? give it in the DEM's vertical datum "
        f"({where_z})"
    )


def unit_could_explain(
    z: float, terrain: float, stated: HeightUnit, sigma_z_m: float, unit: HeightUnit = FEET
) -> bool:
    """Whether a DEM in ``unit`` (feet by default) read as metres could explain a camera
    below the terrain: the file states no unit (``stated``), the camera is above the terrain
    read in ``unit``, and the two readings differ by more than three ``sigma_z_m`` there
    (else a diagnosis could not tell them apart)."""
    return (
        not stated.stated
        and z - unit.metres * terrain >= 1.0
        and abs(1.0 - unit.metres) * terrain > 3.0 * sigma_z_m
    )


def feet_could_explain(z: float, terrain: float, unit: HeightUnit, sigma_z_m: float) -> bool:
    """:func:`unit_could_explain` for feet."""
    return unit_could_explain(z, terrain, unit, sigma_z_m, FEET)


#: Words for the units the camera-below-terrain diagnosis tries.
_UNIT_WORDS = {"ft": "feet", "dm": "decimetres"}


def unit_word(unit: HeightUnit) -> str:
    """The plural word of a height unit in messages (``"feet"``), else its name."""
    return _UNIT_WORDS.get(unit.name, unit.name)


def dem_in_untagged_unit(
    dem: str, unit: HeightUnit, z: float, terrain: float, good: int, n: int
) -> str:
    """The cause when heights read in ``unit`` put the camera above the terrain and the
    photo then matches (``good`` of ``n`` landmarks)."""
    word = unit_word(unit)
    return (
        f"{dem}: the heights look like {word}, not metres: the camera (z={z:.1f} m) is below "
        f"the terrain under it ({terrain:.1f}), {z - unit.metres * terrain:.0f} m above it "
        f"with the heights read as {word}, and then {good} of {count(n, 'landmark')} match; "
        f"tag the band unit (gdal_edit -units {unit.name} {dem}) or convert the DEM to metres"
    )


def dem_in_untagged_feet(dem: str, z: float, terrain: float, good: int, n: int) -> str:
    """:func:`dem_in_untagged_unit` for feet."""
    return dem_in_untagged_unit(dem, FEET, z, terrain, good, n)


def dem_heights_in_feet(
    dem: str,
    unit: str,
    good: int,
    n: int,
    *,
    crs_feet: bool = True,
    band_unit: str | None = None,
) -> str:
    """The cause when nothing matched with a DEM's untagged heights read as metres and the
    photo matches (``good`` of ``n`` landmarks) with them read in ``unit``: the foot of its
    horizontal CRS (``crs_feet``), or the international foot. ``band_unit``: the band unit the
    file states when it names no length georeg knows."""
    tag = "ftUS" if length_unit_m(unit) == US_SURVEY_FOOT_M else "ft"
    feet = unit.replace("foot", "feet")
    why = ", the unit of its CRS's axes" if crs_feet else ""
    stated = (
        f"its band unit {band_unit!r} names no length georeg knows"
        if band_unit
        else "the file states no unit"
    )
    return (
        f"{dem}: the heights look like {feet}{why}: nothing matched with them read as metres "
        f"({stated}), {good} of {count(n, 'landmark')} with them read as {feet}; tag the "
        f"band unit (gdal_edit -units {tag} {dem}) or convert the DEM to metres"
    )


def approx_z_in_feet(
    crs: str, unit: str, z: float, z_feet: float, terrain: float, good: int, n: int
) -> str:
    """The cause when nothing matched with the approximate ``z`` read in metres, and the
    photo matches (``good`` of ``n`` landmarks) with it read in ``unit``, the foot of the
    approximate pose's CRS ``crs``."""
    feet = unit.replace("foot", "feet")
    named = f" ({crs})" if crs and crs.lower() != "unknown" else ""
    return (
        f"the approximate z (APPROX.json 'z', --approx-xyzhpr) looks like {feet}, the unit "
        f"of its CRS's axes{named}: read as metres "
        f"(z={z:.1f}, {z - terrain:.0f} m above the terrain) nothing matched, read as {feet} "
        f"(z={z_feet:.1f} m, {z_feet - terrain:.0f} m above it) {good} of "
        f"{count(n, 'landmark')} match; z is in metres unless the CRS has a vertical axis in "
        "feet: give z in metres, or the CRS as a compound one with its vertical CRS in feet "
        "(e.g. EPSG:2230+6360)"
    )


#: Landmarks asked for below which a failed solve blames their number: with so few, the
#: handful that do not match (occluded, changed, ambiguous) leave fewer than the six-member
#: rule needs, however good the prior.
FEW_LANDMARKS = 20

#: Relative error of the approximate height above the ground (the photo's scale, which the
#: predicted chips are rendered at) that matching follows: the sample nadir photo solves from
#: a height 16 % low and fails from 27 % low.
SCALE_TOLERANCE = 0.2


def photo_size_mismatch(size: tuple[int, int], camera_size: tuple[int, int]) -> str:
    """The likely cause of a photo whose (width, height) ``size`` is not the camera's.

    A difference of a few pixels on a side is a crop or an off-by-one in the camera file,
    not a resize (which changes both sides in proportion): it is said first.
    """
    (w, h), (cw, ch) = size, camera_size
    sx, sy = w / cw, h / ch
    few = max(8, round(0.01 * max(cw, ch)))
    if (w, h) == (ch, cw):
        return (
            "the photo is rotated (portrait vs landscape), or the camera's size is given as "
            "[height, width] (it is [width, height])"
        )
    if abs(w - cw) <= few and abs(h - ch) <= few:
        words = ((w - cw, ("narrower", "wider")), (h - ch, ("shorter", "taller")))
        sides = [f"{abs(d)} px {word[d > 0]}" for d, word in words if d]
        return (
            f"the photo is {' and '.join(sides)} than the camera's image: cropped, or the "
            "camera's size is off by that much (a resized image would differ in proportion)"
        )
    if abs(sx - sy) <= 0.01 * max(sx, sy):
        # Say the remedy: the pose of a resized photo needs the camera resized alike (for
        # the formats whose focal length and principal point are not in pixels, the size).
        return (
            f"the photo is the camera's image scaled by {sx:.3g} (a preview or resized export?):"
            f" give the full-size photo, or a camera for {w}x{h} (focal_px and principal_point"
            f" scaled by {sx:.3g}; in an Orthority or OpenSfM file only im_size or width, height)"
        )
    if w * h * 100 < cw * ch:
        return "the photo is far too small for this camera (a thumbnail or preview?)"
    return "the photo was resized or cropped, or the camera file is another camera's"


def size_of_centre(
    principal_point: tuple[float, float], size: tuple[int, int]
) -> tuple[int, int] | None:
    """The (width, height) whose image centre is exactly ``principal_point`` (pixel-centre
    ``((w - 1) / 2, (h - 1) / 2)``, or corner ``(w / 2, h / 2)``) when it is the photo's
    ``size`` turned (portrait vs landscape) or scaled by a factor at most 0.9 or at least
    1 / 0.9 on both sides alike; None otherwise. For a camera without a size: its principal
    point, the nominal centre of the image it was made for, tells that image's size (a
    calibrated one, a few pixels off the centre, is not exactly a half-integer centre)."""
    cx, cy = (float(v) for v in principal_point)
    w, h = size
    for cw, ch in ((2 * cx + 1, 2 * cy + 1), (2 * cx, 2 * cy)):
        if cw < 1 or ch < 1 or cw != round(cw) or ch != round(ch):
            continue
        c = (int(cw), int(ch))
        if c == (w, h):
            return None
        sx, sy = w / c[0], h / c[1]
        scaled = abs(sx - sy) <= 0.01 * max(sx, sy) and not 0.9 < sx < 1 / 0.9
        if (w, h) == (c[1], c[0]) or scaled:
            return c
    return None


@dataclass(frozen=True)
class Attempt:
    """One first matching round that found no pose.

    Attributes
    ----------
    prior : str
        What was tried (``"as given"``, ``"sigma_xy_m widened to 500"``, ...).
    landmarks : int
        Landmarks matched.
    matched : int
        Of them, matched with sufficient quality.
    reasons : str
        The most common reasons of the failed matches, with counts.
    """

    prior: str
    landmarks: int
    matched: int
    reasons: str


#: A DEM with fewer cells than this across the short side of the photo's footprint holds
#: little more than a plane under the photo: the buildings, trees and slopes between its cells
#: are not in it, and their relief displacement moves the photo's details from where the
#: rendering puts them. Measured on the real drone frames (0.11 m GSD, a 150 x 100 m
#: footprint over 50 m of relief, their own DSM block-averaged): all four solved with 4 m and
#: 10 m cells (about 25 and 10 across), two of four found nothing with 30 m cells (about 3).
COARSE_DEM_CELLS = 6.0


def dem_too_coarse(cells_across: float, cell_m: float, dem: str) -> str:
    """A hint for a photo that matched nowhere, or "": the footprint's short side spans only
    ``cells_across`` cells (of ``cell_m`` metres) of the DEM ``dem``, fewer than
    :data:`COARSE_DEM_CELLS`. Flat ground needs no finer DEM, so this is never an error of
    its own."""
    if not (math.isfinite(cells_across) and cells_across < COARSE_DEM_CELLS):
        return ""
    return (
        f"; or the DEM may be too coarse for this photo: {dem} has {cell_m:.3g} m cells, about "
        f"{cells_across:.0f} across the photo's footprint, which cannot hold the relief between "
        "them (buildings, trees, slopes) that moves the photo's details from where the DEM puts "
        "them: give a finer DEM (a DSM of the area)"
    )


#: Share of the photo's footprint below which the reference rasters' holes, not the pose,
#: are the likely cause of a failed solve: most landmarks then fall on nodata.
MIN_COVER = 0.5


def footprint_uncovered(dem_share: float, ortho_share: float, dem: str, ortho: str) -> str | None:
    """The cause when the DEM or the ortho has data under less than :data:`MIN_COVER` of the
    photo's footprint (at the approximate pose), else None.

    Parameters
    ----------
    dem_share, ortho_share : float
        The shares (0-1) of the footprint where the DEM has a height, the ortho a valid pixel.
    dem, ortho : str
        The files, for the message.
    """
    parts = []
    if dem_share < MIN_COVER:
        parts.append(f"{dem} has heights under only {100 * dem_share:.0f} % of it")
    if ortho_share < MIN_COVER:
        parts.append(f"{ortho} has valid pixels under only {100 * ortho_share:.0f} %")
    if not parts:
        return None
    return (
        f"the reference covers too little of the photo's footprint at the approximate pose: "
        f"{'; '.join(parts)} (nodata holes, or a raster that ends there); fill the DEM's voids "
        "(gdal_fillnodata) or give rasters that cover the photo"
    )


#: A footprint fewer reference pixels than this across its short side leaves matching little
#: to tell landmarks apart by (twice the fewest it is tried with, ``MIN_REFERENCE_SIDE_PX``
#: in :mod:`georeg.pipeline`): when nothing matched there, the reference's coarseness is named
#: first. The real drone frames of the tests solved with 63 reference pixels across (a 1 m
#: mosaic) and failed with 46-49 (2 m).
COARSE_REFERENCE_SIDE_PX = 96


def reference_too_coarse(
    size: tuple[int, int], photo_gsd_m: float, reference_gsd_m: float
) -> str | None:
    """The cause when nothing matched and the photo (``size`` pixels at ``photo_gsd_m`` at
    its centre) covers fewer than :data:`COARSE_REFERENCE_SIDE_PX` pixels of the reference
    (``reference_gsd_m``) across its short side, else None."""
    if not (photo_gsd_m > 0 and reference_gsd_m > 0):
        return None
    ratio = reference_gsd_m / photo_gsd_m
    if min(size) / ratio >= COARSE_REFERENCE_SIDE_PX:
        return None
    finer = min(size) * photo_gsd_m / COARSE_REFERENCE_SIDE_PX
    return (
        f"the photo covers only about {size[0] / ratio:.0f}x{size[1] / ratio:.0f} pixels of the "
        f"reference ortho (photo GSD {photo_gsd_m:.3g} m, reference {reference_gsd_m:.3g} m, "
        f"{ratio:.0f}x coarser): too few to tell landmarks apart, the likely cause; give a "
        f"reference of at most about {finer:.2g} m pixels, or a photo that covers more ground"
    )


def nothing_matched(
    attempts: Sequence[Attempt],
    widest_sigma_xy_m: float,
    *,
    above_ground_m: float | None = None,
    sigma_z_m: float | None = None,
    requested: int | None = None,
    uncovered: str | None = None,
    coarse: str | None = None,
    sigma_angle_deg: float | None = None,
) -> str:
    """The cause when every first round failed, with the best attempt's match statistics.

    In this order:

    * ``uncovered`` (:func:`footprint_uncovered`): the DEM or ortho has no data under most
      of the footprint, so most landmarks fall on nodata whatever the pose.
    * ``coarse`` (:func:`reference_too_coarse`): the photo spans too few reference pixels.
    * Fewer than :data:`FEW_LANDMARKS` landmarks in the attempts: their number (asked for
      with ``requested``, given by the user when ``requested`` is None, or all the footprint
      offered) leaves nothing to spare for the six-member rule.
    * Some good matches in one attempt (at least :data:`PARTIAL_MATCHES`) but no pose mean the
      photo shows the reference, only not where the prior says: the position is off by more
      than the widest search (3 sigma) -- or the height by more than the retries covered
      (3 ``sigma_z_m``, or the :data:`SCALE_TOLERANCE` matching follows when that is more),
      which the message names with the height ``above_ground_m`` when it is known.
    * Fewer in every attempt is what a photo of another place gives -- and also a position
      off by far more than the search, which matching alone cannot tell apart, so that
      message names both.
    """
    best = max(attempts, key=lambda a: a.matched)
    tried = ", ".join(a.prior for a in attempts)
    stats = (
        f"tried the prior {tried}; best {best.prior}: {best.matched} of "
        f"{count(best.landmarks, 'landmark')} matched; most common reasons: {best.reasons}"
    )
    if uncovered is not None:
        return f"{uncovered} ({stats})"
    if coarse is not None:
        return f"{coarse} ({stats})"
    n = max(a.landmarks for a in attempts)
    if 0 < n < FEW_LANDMARKS:
        if requested is not None and requested < FEW_LANDMARKS:
            few = f"only {count(requested, 'landmark')} were asked for (--landmark-count)"
        elif requested is None:
            few = f"only {count(n, 'landmark')} were given (--landmarks)"
        else:
            few = f"only {count(n, 'landmark')} could be chosen in the footprint (little texture?)"
        return (
            f"{few}: too few for a pose once some fail to match (a pose needs 6 in its "
            f"consensus); use at least {FEW_LANDMARKS} ({stats})"
        )
    h = above_ground_m
    if h is not None and not (math.isfinite(h) and h > 0):
        h = None
    off = f"more than 3 sigma_xy_m ({3.0 * widest_sigma_xy_m:g} m)"
    z_too = ""
    if h is not None:
        # The height retries cover 3 sigma_z_m; matching itself a scale this far off.
        reach = max(SCALE_TOLERANCE * h, 3.0 * sigma_z_m if sigma_z_m is not None else 0.0)
        z_too = (
            f"; or z may be off by more than about {100 * reach / h:.0f} % of its "
            f"{h:.0f} m above the terrain"
        )
    if sigma_angle_deg is not None and math.isfinite(sigma_angle_deg):
        # The retries turn the heading only within 3 sigma_angle_deg (and by 180 degrees): a
        # crab angle of 20 degrees on a heading taken from the track is beyond the default.
        z_too += (
            f"; or the heading may be off by more than 3 sigma_angle_deg "
            f"({3.0 * sigma_angle_deg:g} deg; raise sigma_angle_deg)"
        )
    if best.matched >= PARTIAL_MATCHES:
        return (
            f"the approximate position may be off by {off}; raise sigma_xy_m{z_too} (some "
            f"landmarks matched, too few for a pose: {stats})"
        )
    return (
        "no part of the photo matched the reference: is it the right photo / area? (if it "
        f"is, the approximate position may be off by {off}; raise sigma_xy_m{z_too}) ({stats})"
    )


def position_mix_up(
    x: float,
    y: float,
    projected: bool,
    extent: tuple[float, float, float, float],
    what: str = "the approximate pose",
) -> str:
    """The likely mistake behind an approximate position ``x, y`` off a raster whose
    ``extent`` (left, bottom, right, top) is in the position's CRS, or "" for none seen:
    longitude and latitude given in a ``projected`` CRS, x and y swapped (northing first,
    the axis order of many national grids' own definitions) when ``y, x`` is on it, or in a
    geographic CRS a latitude or longitude of the wrong sign (a hemisphere lost).
    ``what`` names the pose in the advice that ends the hint.
    """
    left, bottom, right, top = extent
    if projected and abs(x) <= 180.0 and abs(y) <= 90.0:
        return (
            f"x={x:g}, y={y:g} look like longitude and latitude in degrees, but the CRS is "
            "projected (metres): give the CRS as EPSG:4326, or the fields longitude and "
            f"latitude; check {what} and its CRS"
        )
    if left <= y <= right and bottom <= x <= top:
        return (
            "x and y look swapped (northing or latitude given first?): x is the easting or "
            "longitude, y the northing or latitude, whatever the CRS's axis order, and "
            f"x={y:.10g}, y={x:.10g} is on the raster; "
            f"check {what} and its CRS"
        )
    if not projected:
        for sx, sy, which in ((1, -1, "latitude's"), (-1, 1, "longitude's"), (-1, -1, "both")):
            if left <= sx * x <= right and bottom <= sy * y <= top:
                signs = "the signs of both look" if which == "both" else f"the {which} sign looks"
                return (
                    f"{signs} wrong: x={sx * x:.10g}, y={sy * y:.10g} is on the raster "
                    "(southern latitudes and western longitudes are negative: a hemisphere's "
                    f"N/S or E/W reference lost or misread?); check {what}"
                )
    return ""


#: Least height above the terrain (m) of a camera height read as feet, for the hint that
#: it may be feet (lower, and the hint would put the camera on the ground).
_FEET_HINT_MIN_ABOVE_M = 50.0


def height_in_feet(z: float, terrain: float, what: str = "APPROX.json 'z'") -> str:
    """A hint for a prior that found no pose, or "": the camera height ``z`` read as feet,
    still at least :data:`_FEET_HINT_MIN_ABOVE_M` above the ``terrain`` under it. A z in feet
    (a drone's or an aircraft's altimeter) puts the camera 3.28 times as high, the photo's
    footprint as many times too large: the failure then read as "the reference covers too
    little of the photo's footprint" or "nothing matched", never naming the unit."""
    metres = z * FOOT_M
    if not (math.isfinite(metres) and metres - terrain >= _FEET_HINT_MIN_ABOVE_M):
        return ""
    return (
        f"; z={z:g} m is {z - terrain:.0f} m above the terrain: if it is in feet it is "
        f"{metres:.1f} m ({metres - terrain:.0f} m above): give {what} in metres"
    )


def angles_in_radians(angles: Sequence[float], sigma_angle_deg: float) -> str:
    """A hint for a prior that found no pose, or "": ``angles`` (heading, pitch, roll,
    degrees) all within +-2 pi, so that they may be radians, and read as radians they would
    move the attitude by more than ``sigma_angle_deg``. Degrees that small are a legitimate
    nadir photo flown near grid north too, so this is never an error of its own."""
    a = [float(v) for v in angles]
    if not all(abs(v) <= 2.0 * math.pi for v in a):
        return ""
    if max(abs(math.degrees(v) - v) for v in a) <= sigma_angle_deg:
        return ""
    given = ", ".join(f"{v:g}" for v in a)
    meant = ", ".join(f"{math.degrees(v):.1f}" for v in a)
    return (
        f"; heading, pitch, roll {given} are all within +-2 pi: if they are radians, give "
        f"them in degrees ({meant})"
    )


def approx_angles_in_radians(angles: Sequence[float], good: int, n: int) -> str:
    """The cause when nothing matched with the approximate ``angles`` (heading, pitch, roll)
    read as degrees, and the photo matches (``good`` of ``n`` landmarks) with them read as
    radians: a heading from an INS or a script's ``math.atan2`` written unconverted (with
    pitch and roll 0, a nadir photo's, as often as not)."""
    given = ", ".join(f"{float(v):g}" for v in angles)
    meant = ", ".join(f"{math.degrees(float(v)):.1f}" for v in angles)
    return (
        f"the approximate heading, pitch, roll (APPROX.json, --approx-xyzhpr) {given} look "
        f"like radians: read as degrees nothing matched, read as radians ({meant} degrees) "
        f"{good} of {count(n, 'landmark')} match; give them in degrees"
    )


def scale_off(
    factor: float, above_ground_m: float, z: float, focal_px: float, good: int, n: int
) -> str:
    """The cause when nothing matched at the prior and ``good`` of ``n`` landmarks match with
    the camera ``factor`` times as high above the ground (``above_ground_m`` at the prior's
    ``z``): the photo's scale is not the prior's, from its height or from the camera's focal
    length (``focal_px``), which matching cannot tell apart."""
    return (
        f"the photo's scale is off: nothing matched at the prior, but {good} of "
        f"{count(n, 'landmark')} match with the camera {factor:.3g} times as high above the "
        f"ground ({factor * above_ground_m:.0f} m, not {above_ground_m:.0f} m: z "
        f"{z + (factor - 1.0) * above_ground_m:.6g}, not {z:.6g}). Either z is off by that "
        f"much (heights in another datum or unit?), or the camera's focal length is: focal_px "
        f"{focal_px:.6g} would be {focal_px / factor:.6g} (another lens, a 35 mm equivalent "
        "focal length, a wrong pixel pitch?); fix the one that is wrong"
    )


def photo_undistorted(reach_px: float, with_dist: int | None, without: int, n: int) -> str:
    """The cause when the photo fits its camera without the lens distortion (which moves the
    image's border by ``reach_px``) far better than with it: ``without`` of ``n`` matches
    (landmarks, when nothing matched with it: ``with_dist`` None) in one pose, against
    ``with_dist``."""
    if with_dist is None:
        held = f"nothing matched, without it {without} of {count(n, 'landmark')} match"
    else:
        held = f"{with_dist} of {n} matches fit one pose, without it {without}"
    return (
        f"the photo looks already undistorted: with the camera's lens distortion (it moves the "
        f"image's border by up to {reach_px:.0f} px) {held} (an SfM tool's undistorted export "
        "given with the original calibration, or another camera's distortion?); give the "
        "camera without distortion for this photo, or the original photo"
    )


def photo_mirrored(how: str, good: int, n: int) -> str:
    """The cause when nothing matched with the photo as it is and ``good`` of ``n`` landmarks
    match with it mirrored ``how`` ("left to right" or "top to bottom"): film scanned from
    its wrong side (emulsion down), or an image flipped on export."""
    tool = "-flop" if how.startswith("left") else "-flip"
    return (
        f"the photo is a mirror image: as it is nothing matched, mirrored {how} {good} of "
        f"{count(n, 'landmark')} match (film scanned from its wrong side?); mirror it {how} "
        f"and solve that (ImageMagick: magick PHOTO {tool} OUT)"
    )


#: An optical axis less than this far below the horizon (degrees) is named as the cause of a
#: footprint that misses the rasters: its ground is tens of kilometres away.
NEAR_HORIZON_DEG = 10.0


def attitude_near_horizon(axis_z: float, pitch: float, roll: float, what: str) -> str:
    """The cause of a footprint that misses the DEM, or "": the optical axis (its map ``z``
    component, -1 straight down) less than :data:`NEAR_HORIZON_DEG` below the horizon, what
    a drone gimbal's pitch gives (-90 looking down, georeg's 0). ``what`` names the attitude
    (``"the approximate attitude"``, ``"the pose's attitude"``)."""
    if axis_z <= -math.sin(math.radians(NEAR_HORIZON_DEG)):
        return ""
    return (
        f"{what} (pitch {pitch:g}, roll {roll:g}) looks at or near the horizon; georeg's "
        "pitch and roll are 0 for a nadir photo (a drone gimbal's pitch -90 is georeg's 0: "
        "add 90 to it)"
    )


def points_outside_image(
    uv: NDArray[np.floating], ids: Sequence[str], size: tuple[int, int]
) -> tuple[int, str]:
    """How many image points ``uv`` (n, 2) lie outside an image of ``size`` (w, h) (u in
    [-0.5, w - 0.5], v in [-0.5, h - 0.5]), and the first few of them by id, e.g.
    ``"L003 at (-520.1, 310.0)"``; (0, "") when none do."""
    w, h = size
    u, v = uv[:, 0], uv[:, 1]
    out = ~((u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5))
    idx = np.flatnonzero(out)
    shown = ", ".join(f"{ids[i]} at ({u[i]:.1f}, {v[i]:.1f})" for i in idx[:3])
    return int(idx.size), shown + (", ..." if idx.size > 3 else "")


def looking_up_from_below(
    R: NDArray[np.floating], center: NDArray[np.floating], z: NDArray[np.floating]
) -> str:
    """A warning for a pose (``R`` world -> camera, ``center``) below every landmark height
    ``z`` with its optical axis pointing up, or "": what a mirrored frame gives an aerial
    photo's resection (X and Y swapped, x and y swapped, or y counted up), since a mirror
    image of the landmarks is seen from under the ground."""
    if z.size == 0 or not (float(center[2]) < float(np.min(z)) and float(R[2, 2]) > 0.0):
        return ""
    return (
        f"the camera is below all {count(int(z.size), 'landmark')} of its consensus (z = "
        f"{float(center[2]):.1f} m, lowest landmark {float(np.min(z)):.1f} m) and looks up at "
        "them: for an aerial photo a frame is mirrored: X and Y swapped (northing first), x "
        "and y swapped, or y counted up from the bottom (georeg's y grows down)"
    )
