"""A folder or a glob pattern of raster tiles read as one raster.

National orthophotos and DEMs are delivered as tiles (SRTM and Copernicus DEM in 1-degree
tiles, orthos in map sheets), and a photo's footprint often falls across two or four of
them. :func:`tile_mosaic` makes the tiles one raster for GDAL: a VRT mosaic written in GDAL's
memory file system (``/vsimem/``, nothing on disk), which the windowed reads take as they take
a file. What ``gdalbuildvrt`` does, without needing GDAL's command-line tools (which pip's
rasterio does not install).

The tiles must share one grid: the same CRS, pixel size and orientation (no rotation), band
count, data type, colour interpretation, nodata value, scale, offset and unit, with origins on
the grid within a thousandth of a pixel (tiles of another grid would be resampled, by nearest
neighbour, which moves them by up to half a pixel). Tiles may overlap (SRTM's share their edge
rows); where they do, a later tile (in name order) covers an earlier one, except on its
nodata. Pixels no tile covers are invalid: nodata when the tiles have a nodata value, else
through a mask band that is each tile's own mask (GDAL's mask of a file without nodata is
all-valid) and empty elsewhere.
"""

from __future__ import annotations

import glob
import hashlib
import math
import os
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from ..errors import InputError

__all__ = ["is_tile_set", "source_size_px", "tile_files", "tile_mosaic"]

#: Largest misfit (pixels) of a tile's origin to the mosaic's grid.
GRID_TOLERANCE_PX = 1e-3

# The mosaics of this process, by the tiles' names, sizes and times: (rasterio's MemoryFile,
# which must stay open for GDAL to read its /vsimem/ file; that file's name; its VRT).
_MOSAICS: dict[str, tuple[Any, str, str]] = {}

# Files beside rasters that a pattern such as 'tiles/*' also matches: not tiles.
_SIDECARS = (".aux.xml", ".ovr", ".prj", ".tfw", ".tifw", ".jgw", ".pgw", ".wld", ".xml", ".txt")


def is_tile_set(path: str | Path) -> bool:
    """Whether ``path`` names a set of tiles: a folder, or a glob pattern (``*``, ``?``,
    ``[``) that is not itself an existing file."""
    p = str(path)
    if p.startswith(("/vsi", "vrt://")) or ":" in p.split("/", 1)[0][2:]:
        return False  # GDAL names (/vsizip/..., NETCDF:"f.nc":z, GPKG:f.gpkg:t)
    return os.path.isdir(p) or (any(c in p for c in "*?[") and not os.path.exists(p))


def tile_files(path: str | Path, suffixes: tuple[str, ...]) -> list[str]:
    """The raster files of a tile set, in name order: a folder's files (not its subfolders')
    whose suffix is one of ``suffixes``, or the files a glob pattern matches but for the
    sidecars beside rasters (world files, ``.prj``, ``.aux.xml``, overviews).

    Raises
    ------
    InputError
        A pattern that matches no file.
    """
    p = str(path)
    if os.path.isdir(p):
        names = sorted(
            f for f in os.listdir(p) if Path(f).suffix.lower() in suffixes and not f.startswith(".")
        )
        return [os.path.join(p, f) for f in names if os.path.isfile(os.path.join(p, f))]
    found = sorted(
        f for f in glob.glob(p) if os.path.isfile(f) and not f.lower().endswith(_SIDECARS)
    )
    if not found:
        raise InputError(f"{p}: no file matches this pattern")
    return found


def _key(path: str | Path, files: list[str]) -> str:
    """The tiles' names, sizes and times, hashed; for members of an archive (``/vsizip/``
    names) the archive's, which is ``path``."""
    h = hashlib.sha256()
    for f in files:
        st = os.stat(path if f.startswith("/vsi") else f)
        h.update(f"{os.path.abspath(f)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def tile_mosaic(path: str | Path, files: list[str], open_tile: Any) -> str:
    """GDAL's name of a VRT mosaic of the tiles ``files`` of the tile set ``path`` (for the
    messages), built once per process for the same files (names, sizes and times).

    Parameters
    ----------
    path : str or Path
        The folder or pattern, as given, or the ZIP archive whose members ``files`` are.
    files : list of str
        Its raster files (:func:`tile_files`), two or more.
    open_tile : callable
        Opens one tile as a rasterio dataset, with the reader's own checks and messages
        (:func:`georeg.geo.raster._open`).

    Returns
    -------
    str
        A ``/vsimem/`` path of the VRT.

    Raises
    ------
    InputError
        A tile that is not on the first tile's grid, or differs from it in bands, type,
        nodata, scale or unit, naming both and what differs.
    """
    key = _key(path, files)
    if key in _MOSAICS:
        return _MOSAICS[key][1]
    tiles = []
    for f in files:
        with open_tile(f) as ds:
            tiles.append(_describe(ds, f))
    first = tiles[0]
    for t in tiles[1:]:
        _check_same(path, first, t)
    _check_apart(path, tiles)
    xml = _vrt_xml(tiles)
    from rasterio.io import MemoryFile

    mem = MemoryFile(xml.encode("utf-8"), filename=f"georeg-mosaic-{key}.vrt")
    _MOSAICS[key] = (mem, str(mem.name), xml)
    return str(mem.name)


def source_size_px(name: str) -> tuple[float, float] | None:
    """The median (width, height), in the mosaic's pixels, of the sources of a VRT mosaic:
    one of this process's tile sets (its ``/vsimem/`` name) or a ``.vrt`` file. None for any
    other raster, a VRT of one source, or a VRT that cannot be parsed (GDAL still reads it).
    """
    xml = next((vrt for _, n, vrt in _MOSAICS.values() if n == name), None)
    if xml is None and name.lower().endswith(".vrt") and os.path.isfile(name):
        try:
            with open(name, encoding="utf-8") as fh:
                xml = fh.read()
        except (OSError, UnicodeDecodeError):
            return None
    if xml is None:
        return None
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml)
        rects = {
            tuple(float(r.attrib[k]) for k in ("xOff", "yOff", "xSize", "ySize"))
            for r in root.iter("DstRect")
        }
    except (ET.ParseError, KeyError, ValueError):
        return None
    if len(rects) < 2:
        return None
    sizes = sorted((w, h) for _, _, w, h in rects)
    return sizes[len(sizes) // 2]


def _describe(ds: Any, path: str) -> dict[str, Any]:
    t = ds.transform
    return {
        # The name GDAL opened: a zipped tile's /vsizip/ member, a .prj's vrt://.
        "path": ds.name if str(ds.name).startswith(("/vsi", "vrt://")) else os.path.abspath(path),
        "name": os.path.basename(path),
        "crs": ds.crs,
        "a": t.a,
        "b": t.b,
        "c": t.c,
        "d": t.d,
        "e": t.e,
        "f": t.f,
        "width": ds.width,
        "height": ds.height,
        "count": ds.count,
        "dtypes": tuple(ds.dtypes),
        "colorinterp": tuple(c.name for c in ds.colorinterp),
        "nodata": ds.nodata,
        "scales": tuple(ds.scales),
        "offsets": tuple(ds.offsets),
        "units": tuple(u or "" for u in ds.units),
        "block": ds.block_shapes[0],
        "wkt": ds.crs.to_wkt(),
        # A palette band's colours (scanned maps, some orthos): the VRT band needs them too.
        "colormap": ds.colormap(1) if ds.colorinterp[0].name == "palette" else None,
    }


_GDAL_TYPES = {
    "uint8": "Byte",
    "int8": "Int8",
    "uint16": "UInt16",
    "int16": "Int16",
    "uint32": "UInt32",
    "int32": "Int32",
    "uint64": "UInt64",
    "int64": "Int64",
    "float32": "Float32",
    "float64": "Float64",
}


def _same_nodata(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return a == b or (math.isnan(a) and math.isnan(b))


def _check_apart(path: str | Path, tiles: list[dict[str, Any]]) -> None:
    """Refuse two tiles on the same ground: a later tile covers an earlier one, so of files
    with one extent only the last would be seen. Such files are the bands of one image
    (Landsat and Sentinel-2 deliver a file per band) or copies, never tiles."""
    seen: dict[tuple[float, float, int, int], str] = {}
    for t in tiles:
        key = (t["c"], t["f"], t["width"], t["height"])
        if key in seen:
            raise InputError(
                f"{path}: {seen[key]} and {t['name']} cover the same ground (the bands of one "
                "image, or copies of a tile?); a tile set is tiles side by side, where a later "
                "one would hide an earlier: give the one file (or band) to match"
            )
        seen[key] = t["name"]


def _check_same(path: str | Path, first: dict[str, Any], t: dict[str, Any]) -> None:
    """Refuse tile ``t`` unless it is on ``first``'s grid with the same kind of pixels."""
    here = f"{path}: tile {t['name']}"
    if t["b"] != 0.0 or t["d"] != 0.0 or first["b"] != 0.0 or first["d"] != 0.0:
        raise InputError(
            f"{here}: a rotated geotransform; tiles are mosaicked only on a north-up grid "
            "(warp them onto one: rio warp, gdalwarp)"
        )
    if not t["crs"] == first["crs"]:
        raise InputError(
            f"{here} is in {t['crs'].to_string()}, tile {first['name']} in "
            f"{first['crs'].to_string()}: tiles of one mosaic share a CRS (warp them to one)"
        )
    for k, what in (("count", "bands"), ("dtypes", "data types"), ("colorinterp", "bands")):
        if t[k] != first[k]:
            raise InputError(
                f"{here} has {what} {t[k]}, tile {first['name']} {first[k]}: tiles of one "
                "mosaic have the same bands"
            )
    for k, what in (
        ("scales", "scale"),
        ("offsets", "offset"),
        ("units", "unit"),
        ("colormap", "colour table"),
    ):
        if t[k] != first[k]:
            raise InputError(
                f"{here} has the {what} {t[k]}, tile {first['name']} {first[k]}: tiles of "
                "one mosaic store their values alike"
            )
    if not _same_nodata(t["nodata"], first["nodata"]):
        raise InputError(
            f"{here} has nodata {t['nodata']}, tile {first['name']} {first['nodata']}: tiles "
            "of one mosaic share a nodata value"
        )
    for k in ("a", "e"):
        if abs(t[k] - first[k]) > 1e-9 * abs(first[k]):
            raise InputError(
                f"{here} has {abs(t['a']):g} x {abs(t['e']):g} pixels, tile {first['name']} "
                f"{abs(first['a']):g} x {abs(first['e']):g}: tiles of one mosaic share a pixel "
                "size (resample them to one: rio warp --res, gdalwarp -tr)"
            )
    for k, size in (("c", "a"), ("f", "e")):
        off = (t[k] - first[k]) / first[size]
        if abs(off - round(off)) > GRID_TOLERANCE_PX:
            raise InputError(
                f"{here} is {abs(off - round(off)):.3g} pixels off the grid of tile "
                f"{first['name']}: tiles of one mosaic share a grid (warp them onto one: "
                "gdalwarp -tap)"
            )


def _vrt_xml(tiles: list[dict[str, Any]]) -> str:
    """The VRT of ``tiles`` (checked to share a grid), on the grid of the first."""
    first = tiles[0]
    a, e = first["a"], first["e"]
    # Columns and rows of each tile's origin on the first tile's grid.
    cols = [round((t["c"] - first["c"]) / a) for t in tiles]
    rows = [round((t["f"] - first["f"]) / e) for t in tiles]
    c0, r0 = min(cols), min(rows)
    width = max(cl + t["width"] for cl, t in zip(cols, tiles, strict=True)) - c0
    height = max(rw + t["height"] for rw, t in zip(rows, tiles, strict=True)) - r0
    x0, y0 = first["c"] + c0 * a, first["f"] + r0 * e
    nodata = first["nodata"]
    out = [
        f'<VRTDataset rasterXSize="{width}" rasterYSize="{height}">',
        f"  <SRS>{escape(first['wkt'])}</SRS>",
        f"  <GeoTransform>{x0!r}, {a!r}, 0.0, {y0!r}, 0.0, {e!r}</GeoTransform>",
    ]
    placed = [(t, cl - c0, rw - r0) for t, cl, rw in zip(tiles, cols, rows, strict=True)]
    for band in range(1, first["count"] + 1):
        dtype = first["dtypes"][band - 1]
        vtype = _GDAL_TYPES.get(dtype, dtype)
        out.append(f'  <VRTRasterBand dataType="{vtype}" band="{band}">')
        if nodata is not None:
            out.append(f"    <NoDataValue>{_number(nodata)}</NoDataValue>")
        out.append(f"    <ColorInterp>{first['colorinterp'][band - 1].capitalize()}</ColorInterp>")
        if band == 1 and first["colormap"] is not None:
            out.append("    <ColorTable>")
            for i in range(max(first["colormap"]) + 1):
                c = first["colormap"].get(i, (0, 0, 0, 0))
                out.append(f'      <Entry c1="{c[0]}" c2="{c[1]}" c3="{c[2]}" c4="{c[3]}"/>')
            out.append("    </ColorTable>")
        if first["units"][band - 1]:
            out.append(f"    <UnitType>{escape(first['units'][band - 1])}</UnitType>")
        if first["offsets"][band - 1] != 0.0:
            out.append(f"    <Offset>{first['offsets'][band - 1]!r}</Offset>")
        if first["scales"][band - 1] != 1.0:
            out.append(f"    <Scale>{first['scales'][band - 1]!r}</Scale>")
        kind = "ComplexSource" if nodata is not None else "SimpleSource"
        for t, col, row in placed:
            out += _source(kind, t, str(band), col, row, vtype, nodata)
        out.append("  </VRTRasterBand>")
    if nodata is None:
        # Each tile's own mask where it is, none elsewhere: without it a pixel no tile covers
        # would read as a valid 0 (a black ortho pixel, a DEM height of 0).
        out += ["  <MaskBand>", '    <VRTRasterBand dataType="Byte">']
        for t, col, row in placed:
            out += ["  " + s for s in _source("SimpleSource", t, "mask,1", col, row, "Byte", None)]
        out += ["    </VRTRasterBand>", "  </MaskBand>"]
    out.append("</VRTDataset>")
    return "\n".join(out) + "\n"


def _source(
    kind: str, t: dict[str, Any], band: str, col: int, row: int, vtype: str, nodata: float | None
) -> list[str]:
    bh, bw = t["block"]
    w, h = t["width"], t["height"]
    lines = [
        f"    <{kind}>",
        f'      <SourceFilename relativeToVRT="0">{escape(t["path"])}</SourceFilename>',
        f"      <SourceBand>{band}</SourceBand>",
        f'      <SourceProperties RasterXSize="{w}" RasterYSize="{h}" DataType="{vtype}" '
        f'BlockXSize="{bw}" BlockYSize="{bh}"/>',
        f'      <SrcRect xOff="0" yOff="0" xSize="{w}" ySize="{h}"/>',
        f'      <DstRect xOff="{col}" yOff="{row}" xSize="{w}" ySize="{h}"/>',
    ]
    if kind == "ComplexSource" and nodata is not None:
        lines.append(f"      <NODATA>{_number(nodata)}</NODATA>")
    lines.append(f"    </{kind}>")
    return lines


def _number(v: float) -> str:
    if math.isnan(v):
        return "nan"
    return repr(int(v)) if float(v).is_integer() else repr(float(v))
