"""Approximate poses from a drone photo's own tags: position from DJI's XMP
(``drone-dji:GpsLatitude``, ``GpsLongtitude`` [sic], ``AbsoluteAltitude``) or else the EXIF GPS
block, attitude from DJI's gimbal angles (``GimbalRollDegree``, ``GimbalPitchDegree``,
``GimbalYawDegree``).

The tags are read with Pillow (EXIF, and the XMP packet it extracts) and the XMP with the
standard library's XML parser. Gimbal angles become Orthority's roll, pitch, yaw (pitch + 90:
DJI's -90 looks straight down, a nadir pitch of 0 here), the convention
:meth:`georeg.ApproxPose.from_dict` reads (yaw from true north), exactly as Orthority's own
EXIF reader does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

__all__ = ["approx_from_tags", "prior_from_tags", "read_blocks", "read_tags", "search_note"]

DJI = "{http://www.dji.com/drone-dji/1.0/}"
_GPS_IFD = 0x8825
# EXIF GPS tags (EXIF 2.3, GPS Attribute Information).
_LAT_REF, _LAT, _LON_REF, _LON, _ALT_REF, _ALT = 1, 2, 3, 4, 5, 6

#: Standard deviations given to a tag pose: consumer GNSS, a barometric / GNSS height, and a
#: gimbal's attitude (its yaw is the drone compass's).
SIGMA_XY_M = 10.0
SIGMA_Z_M = 30.0
SIGMA_ANGLE_DEG = 5.0


def _xmp_fields(xmp: bytes | str | None) -> dict[str, str]:
    """Every attribute and simple element of the XMP packet, by qualified name."""
    if not xmp:
        return {}
    text = xmp.decode("utf-8", "replace") if isinstance(xmp, bytes) else xmp
    start, end = text.find("<x:xmpmeta"), text.rfind("</x:xmpmeta>")
    if start < 0 or end < 0:
        return {}
    try:
        root = ET.fromstring(text[start : end + len("</x:xmpmeta>")])
    except ET.ParseError:
        return {}
    out: dict[str, str] = {}
    for el in root.iter():
        out.update(el.attrib)
        if el.text and el.text.strip() and len(el) == 0:
            out.setdefault(el.tag, el.text.strip())
    return out


def read_blocks(
    photo: str | Path, ifds: tuple[int, ...]
) -> tuple[dict[int, Any], list[dict[int, Any]], dict[str, str]] | None:
    """The photo's tag blocks, read with Pillow: its main EXIF block, the sub-IFDs ``ifds``
    (e.g. GPS 0x8825, Exif 0x8769) and the XMP packet's fields (:func:`_xmp_fields`); None
    when the file cannot be read."""
    from PIL import Image

    try:
        with Image.open(photo) as im:
            exif = im.getexif()
            subs = [dict(exif.get_ifd(i)) for i in ifds]
            xmp = _xmp_fields(im.info.get("xmp") or im.info.get("XML:com.adobe.xmp"))
            return dict(exif), subs, xmp
    except (OSError, ValueError, SyntaxError):
        return None


def _rational(v: Any) -> float:
    return float(v[0]) / float(v[1]) if isinstance(v, tuple) and len(v) == 2 else float(v)


def _dms(v: Any) -> float:
    d, m, s = (_rational(x) for x in v)
    return d + m / 60.0 + s / 3600.0


def read_tags(photo: str | Path) -> dict[str, Any]:
    """The position and gimbal tags of ``photo`` that are present.

    Parameters
    ----------
    photo : str or Path

    Returns
    -------
    dict
        Some of ``latitude, longitude, altitude`` (degrees, metres) with ``position_source``
        (``"xmp"`` or ``"exif"``), and ``roll, pitch, yaw`` (Orthority's convention, degrees).
        Empty when the file cannot be read or has no such tags.
    """
    blocks = read_blocks(photo, (_GPS_IFD,))
    if blocks is None:
        return {}
    _, (gps,), xmp = blocks
    out: dict[str, Any] = {}
    try:
        if all(DJI + k in xmp for k in ("GpsLatitude", "GpsLongtitude", "AbsoluteAltitude")):
            out.update(
                latitude=float(xmp[DJI + "GpsLatitude"]),
                longitude=float(xmp[DJI + "GpsLongtitude"]),
                altitude=float(xmp[DJI + "AbsoluteAltitude"]),
                position_source="xmp",
            )
        elif all(k in gps for k in (_LAT, _LON, _ALT)):
            lat, lon = _dms(gps[_LAT]), _dms(gps[_LON])
            alt = _rational(gps[_ALT])
            if str(gps.get(_LAT_REF, "N")).upper().startswith("S"):
                lat = -lat
            if str(gps.get(_LON_REF, "E")).upper().startswith("W"):
                lon = -lon
            if gps.get(_ALT_REF) in (1, b"\x01"):
                alt = -alt
            out.update(latitude=lat, longitude=lon, altitude=alt, position_source="exif")
    except (TypeError, ValueError, ZeroDivisionError):
        out = {}
    keys = ("GimbalRollDegree", "GimbalPitchDegree", "GimbalYawDegree")
    if all(DJI + k in xmp for k in keys):
        try:
            r, p, y = (float(xmp[DJI + k]) for k in keys)
        except ValueError:
            return out
        out.update(roll=r, pitch=p + 90.0, yaw=y)
    if not all(math.isfinite(v) for v in out.values() if isinstance(v, float)):
        return {}
    return out


def approx_from_tags(photo: str | Path) -> dict[str, Any] | None:
    """An APPROX.json record (:meth:`georeg.ApproxPose.from_dict`) from the photo's tags, or
    None when it lacks the position or the gimbal angles.

    Parameters
    ----------
    photo : str or Path

    Returns
    -------
    dict or None
        ``latitude, longitude, altitude, roll, pitch, yaw`` and the sigmas
        (:data:`SIGMA_XY_M`, :data:`SIGMA_Z_M`, :data:`SIGMA_ANGLE_DEG`).
    """
    return _approx_record(read_tags(photo))


def prior_from_tags(photo: str | Path) -> dict[str, Any] | None:
    """What the photo's tags give in place of an approximate pose, read once: the APPROX.json
    record of :func:`approx_from_tags`; else, for a photo whose tags give a GPS position but
    no attitude (no DJI gimbal tags: a fixed-wing mapping drone, a camera with a GPS unit),
    ``{"search": bounds}``, the global search's bounds (:mod:`georeg.search`, near-vertical
    photos) within 3 sigma of consumer GNSS of that position, horizontally
    (:data:`SIGMA_XY_M`) and vertically (:data:`SIGMA_Z_M`); else None.

    Parameters
    ----------
    photo : str or Path

    Returns
    -------
    dict or None
        The record, or ``{"search": {"search_area": lon/lat bounds, "search_crs":
        "EPSG:4326", "altitude_range": (min, max) metres}}`` (the :class:`georeg.SolveOptions`
        fields), or None.
    """
    t = read_tags(photo)
    record = _approx_record(t)
    if record is not None:
        return record
    if not all(k in t for k in ("latitude", "longitude", "altitude")):
        return None
    lat, lon, alt = float(t["latitude"]), float(t["longitude"]), float(t["altitude"])
    r = 3.0 * SIGMA_XY_M
    dlat = r / 111_320.0
    dlon = r / (111_320.0 * max(math.cos(math.radians(lat)), 1e-6))
    bounds = {
        "search_area": (lon - dlon, lat - dlat, lon + dlon, lat + dlat),
        "search_crs": "EPSG:4326",
        "altitude_range": (alt - 3.0 * SIGMA_Z_M, alt + 3.0 * SIGMA_Z_M),
    }
    return {"search": bounds}


def _approx_record(t: dict[str, Any]) -> dict[str, Any] | None:
    """The APPROX.json record of the tags ``t`` (:func:`read_tags`), or None."""
    need = ("latitude", "longitude", "altitude", "roll", "pitch", "yaw")
    if not all(k in t for k in need):
        return None
    return {
        **{k: t[k] for k in need},
        "sigma_xy_m": SIGMA_XY_M,
        "sigma_z_m": SIGMA_Z_M,
        "sigma_angle_deg": SIGMA_ANGLE_DEG,
    }


def search_note(photo: str | Path) -> str:
    """The warning of a solve searched for around the tags' position
    (:func:`prior_from_tags`)."""
    return (
        f"{photo}: no approximate pose given, and the photo's tags give a position but no "
        f"attitude: searched for it (the global search, for near-vertical photos) within "
        f"{3.0 * SIGMA_XY_M:g} m of its GPS position and {3.0 * SIGMA_Z_M:g} m of its altitude; "
        "give an approximate pose to override"
    )
