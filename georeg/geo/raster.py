"""Georeferenced rasters in memory.

Pixel convention: row/column (0, 0) is the *centre* of the top-left pixel, so the map position
of pixel centre (row, col) is ``transform * (col + 0.5, row + 0.5)`` with rasterio's
corner-based affine ``transform``.

File I/O (rasterio) lives at the edge: :func:`read_ortho`, :func:`read_dem` (optionally
reprojected bilinearly into another CRS with ``rasterio.warp``) and :func:`write_geotiff`
(atomic). Rays are cast in :mod:`georeg.geo.viewing`.
"""

from __future__ import annotations

import math
import os
import re
import warnings
import zipfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rasterio
import rasterio.coords
import rasterio.warp
import rasterio.windows
from affine import Affine
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS
from rasterio.enums import ColorInterp, MaskFlags, Resampling
from rasterio.errors import NotGeoreferencedWarning, RasterioError, RasterioIOError

from .._atomic import atomic_path
from .._filekind import not_an_image
from .._options import merge_options
from ..errors import InputError
from .crs import parse_crs, require_earth_crs
from .mosaic import is_tile_set, tile_files, tile_mosaic

__all__ = [
    "Raster",
    "read_ortho",
    "read_dem",
    "check_raster",
    "dataset_bounds",
    "window_from_bounds",
    "write_geotiff",
    "GeoTiffOptions",
    "geotiff_profile",
    "geotiff_writer",
    "remap_bilinear",
    "read_failure",
]


@dataclass
class Raster:
    """A single-band raster with a validity mask.

    Attributes
    ----------
    data : (h, w) float32 array
        Values (grey level for an orthophoto, height in metres for a DEM).
    valid : (h, w) bool array
        False on nodata / masked / fill cells.
    transform : affine.Affine
        rasterio's corner-based pixel -> map transform.
    crs : pyproj.CRS
        Coordinate reference system of the map coordinates.
    path : str, optional
        The file it came from (for error messages).
    bands : (b, h, w) float32 array, optional
        The colour bands (R, G, B) behind ``data`` when the source had them (orthophotos read
        by :func:`read_ortho`); same grid and mask as ``data``.
    """

    data: NDArray[np.float32]
    valid: NDArray[np.bool_]
    transform: Affine
    crs: CRS
    path: str | None = None
    bands: NDArray[np.float32] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    @property
    def resolution(self) -> tuple[float, float]:
        """(x, y) pixel size in map units (positive)."""
        return (abs(self.transform.a), abs(self.transform.e))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) of the raster's outer edges in map units."""
        h, w = self.shape
        t = self.transform
        corners = ((0, 0), (w, 0), (0, h), (w, h))
        xs = [t.a * c + t.b * r + t.c for c, r in corners]
        ys = [t.d * c + t.e * r + t.f for c, r in corners]
        return (min(xs), min(ys), max(xs), max(ys))

    def map_to_pixel(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Map coordinates -> fractional (row, col), pixel-centre convention."""
        inv = ~self.transform
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        col = inv.a * x + inv.b * y + inv.c - 0.5
        row = inv.d * x + inv.e * y + inv.f - 0.5
        return row, col

    def pixel_to_map(self, row: ArrayLike, col: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Fractional (row, col), pixel-centre convention -> map coordinates (x, y)."""
        t = self.transform
        c = np.asarray(col, dtype=float) + 0.5
        r = np.asarray(row, dtype=float) + 0.5
        return t.a * c + t.b * r + t.c, t.d * c + t.e * r + t.f

    def sample(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Bilinear interpolation at map coordinates.

        Returns
        -------
        values : array shaped like ``x``
            NaN where not valid.
        ok : bool array shaped like ``x``
            True where all four neighbours are inside the raster and valid.
        """
        row, col = self.map_to_pixel(x, y)
        h, w = self.shape
        r0 = np.floor(row).astype(np.int64)
        c0 = np.floor(col).astype(np.int64)
        fr = row - r0
        fc = col - c0
        inside = (r0 >= 0) & (c0 >= 0) & (r0 < h - 1) & (c0 < w - 1)
        # On the last row/column an exact hit still counts as inside.
        edge_r = (r0 == h - 1) & (fr == 0)
        edge_c = (c0 == w - 1) & (fc == 0)
        inside |= ((r0 >= 0) & (c0 >= 0)) & ((r0 < h - 1) | edge_r) & ((c0 < w - 1) | edge_c)
        r0c = np.clip(r0, 0, h - 1)
        c0c = np.clip(c0, 0, w - 1)
        r1c = np.clip(r0 + 1, 0, h - 1)
        c1c = np.clip(c0 + 1, 0, w - 1)
        d = self.data
        v = self.valid
        ok = inside & v[r0c, c0c] & v[r0c, c1c] & v[r1c, c0c] & v[r1c, c1c]
        val = (
            d[r0c, c0c] * (1 - fr) * (1 - fc)
            + d[r0c, c1c] * (1 - fr) * fc
            + d[r1c, c0c] * fr * (1 - fc)
            + d[r1c, c1c] * fr * fc
        )
        return np.where(ok, val, np.nan), ok


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------
#: Names, for the messages, of the GDAL drivers orthophotos and DEMs are most often delivered
#: in; any other driver GDAL reads a georeferenced raster with is read too, named by its GDAL
#: name. Each file must carry its georeferencing (a CRS and a geotransform, checked by
#: :func:`_open`).
RASTER_DRIVERS: dict[str, str] = {
    "GTiff": "GeoTIFF",
    "COG": "GeoTIFF",
    # A mosaic of any of these, e.g. the ``mosaic.vrt`` of ``georeg flight --ortho-dir``.
    "VRT": "VRT",
    "JP2OpenJPEG": "JPEG 2000 file",
    "JP2KAK": "JPEG 2000 file",
    "JP2ECW": "JPEG 2000 file",
    "JP2MrSID": "JPEG 2000 file",
    "JPEG2000": "JPEG 2000 file",
    "HFA": "ERDAS IMAGINE file",
    # QGIS's raster export; tiled, each tile a PNG or JPEG, so windows read only their tiles.
    "GPKG": "GeoPackage",
    # The DEM tiles of many LiDAR deliveries (.asc + .prj); GDAL indexes the lines once.
    "AAIGrid": "ESRI ASCII grid",
    # SRTM / NASADEM tiles as NASA and USGS deliver them (N34E019.hgt, also zipped): GDAL
    # reads their point grid (cell centres on whole arc-seconds) with the half-cell shift.
    "SRTMHGT": "SRTM HGT file",
    # USGS NED/GMTED and ArcGIS exports: binary grids with a .hdr (.bil, .flt, .bip, .bsq).
    "EHdr": "ESRI .hdr-labelled grid",
    "ENVI": "ENVI file",
    # LiDAR DEMs as national mapping agencies publish them (x y z lines on a regular grid).
    "XYZ": "ASCII XYZ grid",
    "netCDF": "netCDF file",
    "DTED": "DTED file",
    "USGSDEM": "USGS ASCII DEM",
    "SAGA": "SAGA grid",
    "GSAG": "Surfer grid",
    "GSBG": "Surfer grid",
    "GS7BG": "Surfer grid",
    "NITF": "NITF file",
    "PCIDSK": "PCIDSK file",
    "MBTiles": "MBTiles file",
    # Georeferenced by a world file (.jgw, .pgw, .wld) and a .prj or .aux.xml beside them,
    # as portals and Esri's "JPEG with world file" export hand orthos over. Not tiled: GDAL
    # decodes a window's rows from the top, which the few window reads of a solve afford.
    "JPEG": "JPEG file",
    "PNG": "PNG file",
    "WEBP": "WebP file",
    "GIF": "GIF file",
    "BMP": "BMP file",
}
#: Drivers of plain images, georeferenced only by a world file and a ``.prj`` beside them:
#: such a file without them is a picture (a photo given as the ortho, say).
_IMAGE_DRIVERS = ("JPEG", "PNG", "WEBP", "GIF", "BMP")
#: GDAL's name of one raster in a file of several (``NETCDF:"dem.nc":elevation``,
#: ``HDF5:"f.h5"://dem``, ``GPKG:ortho.gpkg:tiles``): a driver prefix, no file by that name.
_SUBDATASET = re.compile(r'^[A-Za-z][A-Za-z0-9_]+:(?:"([^"]+)"|([^:]+))(?::|$)')


#: Formats whose codecs GDAL builds only with a vendor SDK (most pip wheels lack them), by
#: extension: (name, GDAL driver).
_PROPRIETARY = {".ecw": ("ECW", "ECW"), ".sid": ("MrSID", "MrSID")}


def _gdal_drivers() -> set[str]:
    """Short names of the GDAL drivers this rasterio has."""
    with rasterio.Env() as env:
        return set(env.drivers())


def _subdataset_file(name: str) -> str | None:
    """The file of a GDAL subdataset name (``NETCDF:"dem.nc":z`` -> ``dem.nc``), or None when
    ``name`` is not one."""
    m = _SUBDATASET.match(name)
    return None if m is None else (m.group(1) or m.group(2))


Bounds = tuple[float, float, float, float]


def _tile_set_name(path: str) -> str:
    """GDAL's name of a folder or pattern of raster tiles: its one raster, or a VRT mosaic of
    them (:func:`georeg.geo.mosaic.tile_mosaic`); a folder of none is an error."""
    # A folder of zipped tiles too (NASA's N34E019.SRTMGL1.hgt.zip, one raster each).
    files = tile_files(path, (*_RASTER_SUFFIXES, ".zip"))
    if not files:
        raise InputError(_folder_of_rasters(path))
    if len(files) == 1:
        return gdal_name(files[0])
    return tile_mosaic(path, files, _open)


def _folder_of_rasters(path: str) -> str:
    """The error for a folder given as a raster that holds no raster file."""
    return (
        f"{path}: a folder with no raster file in it (by name: "
        f"{', '.join((*_RASTER_SUFFIXES, '.zip'))}); give a raster, or a folder or pattern "
        "of tiles"
    )


def _source_missing(path: str) -> bool:
    """Whether a VRT's source file is missing: a local path that does not exist, or a
    ``/vsizip/`` member whose archive or member does not; other GDAL virtual paths (network)
    are left to GDAL, which names them when it reads."""
    if not path.startswith("/vsi"):
        return not os.path.exists(path)
    if not path.startswith("/vsizip/"):
        return False
    inner = path[len("/vsizip/") :]
    cut = inner.lower().find(".zip")
    if cut < 0:
        return False
    archive, member = inner[: cut + 4], inner[cut + 4 :].lstrip("/")
    if not os.path.isfile(archive):
        return True
    try:
        with zipfile.ZipFile(archive) as z:
            return bool(member) and member not in z.namelist()
    except (zipfile.BadZipFile, OSError):
        return True


def _world_suffix(path: str) -> str:
    """The usual world file suffix of a raster: first and last letter of its extension and
    ``w`` (``.jgw``, ``.pgw``, ``.tfw``)."""
    ext = Path(path).suffix.lower()
    return f".{ext[1]}{ext[-1]}w" if len(ext) >= 3 else ".wld"


def _prj_sidecar(path: str) -> Path | None:
    """The ESRI ``.prj`` beside a raster (``NAME.prj``, else ``NAME.tif.prj``), if any."""
    p = Path(path)
    for side in (p.with_suffix(".prj"), p.with_name(p.name + ".prj")):
        if side.is_file():
            return side
    return None


#: Extensions of the rasters :func:`_zip_member` looks for in a ZIP archive.
_RASTER_SUFFIXES = (
    *(".tif", ".tiff", ".vrt", ".jp2", ".img", ".gpkg", ".asc", ".hgt", ".bil", ".flt", ".nc"),
    *(".xyz", ".dt0", ".dt1", ".dt2", ".sdat", ".ecw", ".sid"),
)


def _zip_member(path: str) -> str:
    """GDAL's name (``/vsizip/``) of the one raster in a ZIP archive (an ortho or DEM as a
    portal delivers it, read without unpacking); sidecars (.tfw, .prj, .aux.xml) beside it
    in the archive are read by GDAL as beside a file. An archive of several rasters (tiles)
    is their mosaic (:func:`georeg.geo.mosaic.tile_mosaic`).

    Raises
    ------
    InputError
        An archive with no raster, or tiles that do not share a grid.
    """
    try:
        with zipfile.ZipFile(path) as z:
            # Not macOS's AppleDouble copies (__MACOSX/._ortho.tif) of a zip made on a Mac.
            names = [
                n
                for n in z.namelist()
                if n.lower().endswith(_RASTER_SUFFIXES)
                and not n.startswith("__MACOSX/")
                and not Path(n).name.startswith(".")
            ]
    except (zipfile.BadZipFile, OSError) as e:
        raise InputError(f"{path}: a damaged ZIP archive ({e})") from None
    if len(names) == 1:
        return f"/vsizip/{os.path.abspath(path)}/{names[0]}"
    if not names:
        raise InputError(
            f"{path}: a ZIP archive with no raster ({', '.join(_RASTER_SUFFIXES)}) in it"
        )
    # Tiles zipped together (SRTM's, a map sheet's): their mosaic.
    members = [f"/vsizip/{os.path.abspath(path)}/{n}" for n in sorted(names)]
    return tile_mosaic(path, members, _open)


def gdal_name(path: str | Path) -> str:
    """The name to open a reference raster by in GDAL: its path, or for a raster whose CRS is
    only in an ESRI ``.prj`` beside it (a plain TIFF, JPEG or PNG + world file + ``.prj``, as
    ArcGIS and many portals hand orthos over; an XYZ grid + ``.prj``), a ``vrt://`` of it
    with that CRS assigned; for a ZIP archive, the raster in it (:func:`_zip_member`); for a
    folder or a glob pattern of tiles, a VRT mosaic of them (:mod:`georeg.geo.mosaic`).

    GDAL reads the world file of such a file (the geotransform) but, for most formats, not
    its ``.prj``; the file is not changed.

    Raises
    ------
    InputError
        A ``.prj`` that is not a CRS pyproj reads, naming it.
    """
    p = str(path)
    if is_tile_set(p):
        return _tile_set_name(p)
    if p.startswith("vrt://") or not os.path.isfile(p):
        return p
    # A ZIP by its first bytes: zipfile.is_zipfile looks for an end record anywhere in the
    # last 64 kB, which a compressed TIFF may hold by chance.
    try:
        with open(p, "rb") as f:
            head = f.read(4)
    except OSError:
        return p  # _open names it
    if head in (b"PK\x03\x04", b"PK\x05\x06"):
        return _zip_member(p)
    side = _prj_sidecar(p)  # a stat or two: most rasters have none, and are not opened here
    if side is None:
        return p
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(p) as ds:
                if ds.crs is not None or ds.transform.is_identity:
                    return p
    except RasterioIOError:
        return p  # _open names it
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(side.read_text(encoding="utf-8-sig", errors="replace").strip())
    except CRSError as e:
        raise InputError(f"{side}: not a CRS that can be read (a WKT .prj): {e}") from None
    # WKT1 has no free-text area or scope, so no "&" to end the vrt:// option early.
    wkt = crs.to_wkt("WKT1_GDAL") or crs.to_wkt()
    return p if "&" in wkt else f"vrt://{p}?a_srs={wkt}"


#: GDAL's words for pixel data cut short or damaged (a partial download or copy).
_CUT = ("got ", "read error", "tiffreadencoded", "ireadblock failed", "premature end",
        "corrupt", "decompress", "truncated")  # fmt: skip


def read_failure(e: BaseException) -> str:
    """What a failed read of a raster's pixels says, for a message that already names the
    file: GDAL's own reasons down the exception chain (rasterio's top message is only "Read
    failed. See previous exception for details."), and, when they say the data is cut or
    damaged, that the file is truncated or corrupt."""
    parts: list[str] = []
    c: BaseException | None = e
    while c is not None and len(parts) < 8:
        text = " ".join(str(c).split()).rstrip(".")
        if text and "see previous exception" not in text.lower() and text not in parts:
            parts.append(text)
        c = c.__cause__ or c.__context__
    why = "; ".join(parts[-2:]) or type(e).__name__
    if any(w in why.lower() for w in _CUT):
        why += "; the file is truncated or corrupt (a partial download or copy?): get it again"
    return why


def _open(path: str | Path) -> Any:
    p = str(path)
    # GDAL's in-memory and archive file systems (/vsimem/ of a rasterio MemoryFile, /vsizip/)
    # are read; network ones and URLs are not.
    network = p.split(":", 1)[0].lower() in ("http", "https", "s3", "gs") or (
        p.startswith("/vsi") and not p.startswith(("/vsimem/", "/vsizip/"))
    )
    if network:
        raise InputError(f"{p}: not a local file; georeg reads local files: download it")
    if is_tile_set(p):
        return _open(_tile_set_name(p))
    if not p.startswith("/vsi") and not os.path.exists(p):
        inner = _subdataset_file(p)
        if inner is None:
            raise InputError(f"{p}: file not found")
        if not inner.startswith("/vsi") and not os.path.exists(inner):
            raise InputError(f"{p}: file not found ({inner})")
    try:
        with warnings.catch_warnings():
            # A plain image opens with a warning; we report "not a GeoTIFF" ourselves.
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            ds = rasterio.open(gdal_name(p))
    except RasterioIOError as e:
        what = None if p.startswith("/vsi") else not_an_image(p)
        if what is not None:  # an empty file, a Git LFS pointer, a .gz, an HTML page
            raise InputError(f"{p}: not a raster but {what}") from None
        codec = _PROPRIETARY.get(Path(p).suffix.lower())
        if codec is not None and codec[1] not in _gdal_drivers():
            raise InputError(
                f"{p}: an {codec[0]} file, which this GDAL cannot decode (no {codec[1]} driver: "
                "it needs the vendor's SDK); convert it where GDAL has one, e.g. with QGIS or "
                "gdal_translate -of COG FILE out.tif"
            ) from None
        raise InputError(f"{p}: not a readable GeoTIFF or other raster ({e})") from None
    kind = RASTER_DRIVERS.get(ds.driver, f"{ds.driver} raster")
    if ds.count == 0:
        subs = list(ds.subdatasets)
        ds.close()
        if subs:
            listed = ", ".join(subs[:3]) + (f" and {len(subs) - 3} more" if len(subs) > 3 else "")
            raise InputError(
                f"{p}: the {kind} holds {len(subs)} rasters (subdatasets), not one; give one "
                f"by its GDAL name: {listed}"
            )
        raise InputError(f"{p}: the {kind} holds no raster band")
    if ds.driver == "VRT" and ds.name.startswith("vrt://"):
        kind = "raster"  # with its .prj's CRS (gdal_name)
    elif ds.driver == "VRT":
        missing = [f for f in ds.files[1:] if _source_missing(f)]
        if missing:
            ds.close()
            raise InputError(f"{p}: the VRT's source {missing[0]} does not exist")
    if ds.transform.is_identity and (ds.gcps[0] or ds.rpcs is not None):
        # GDAL gives such a file neither a CRS nor a geotransform: "no CRS" would mislead.
        parts = [f"{len(ds.gcps[0])} ground control points"] if ds.gcps[0] else []
        parts += ["RPCs"] if ds.rpcs is not None else []
        ds.close()
        raise InputError(
            f"{p}: the {kind} is georeferenced by {' and '.join(parts)} only, with no map grid "
            "(geotransform); warp it onto one first (gdalwarp -t_srs EPSG:... "
            f"{'-rpc ' if parts[-1] == 'RPCs' else ''}in.tif out.tif)"
        )
    if ds.driver in _IMAGE_DRIVERS and ds.transform.is_identity:
        ds.close()
        if Path(p).suffix.lower() in (".tif", ".tiff"):  # a photo renamed, say
            raise InputError(
                f"{p}: a {kind} named {Path(p).suffix}, not a GeoTIFF, and with no "
                "georeferencing; give the georeferenced ortho or DEM"
            )
        raise InputError(
            f"{p}: the {kind} has no georeferencing: give it a world file and a .prj beside "
            f"it (for {Path(p).name}: {Path(p).stem}{_world_suffix(p)} and {Path(p).stem}.prj), "
            "or make a GeoTIFF of it (gdal_translate -a_srs EPSG:... -a_ullr ...)"
        )
    if ds.crs is None:
        ds.close()
        prj = f"{Path(p).stem}.prj"
        if ds.driver in ("GTiff", "COG"):
            how = "gdal_edit -a_srs EPSG:... FILE"
            if not ds.transform.is_identity:
                how += f" (or a .prj with its WKT beside it, {prj}, as beside a world file)"
        else:  # formats GDAL cannot update in place
            how = f"a .prj with its WKT beside it ({prj}), or a GeoTIFF of it (gdal_translate "
            how += "-a_srs EPSG:... FILE out.tif)"
        raise InputError(f"{p}: the {kind} has no coordinate reference system; give it one: {how}")
    try:
        require_earth_crs(ds.crs, p)
    except InputError:
        ds.close()
        raise
    if ds.transform.is_identity:
        ds.close()
        raise InputError(f"{p}: the {kind} has no georeferencing (identity geotransform)")
    if ds.crs.is_geographic:
        # Degrees can only span the globe (a little more for pixel edges): larger numbers are
        # metres under a wrong CRS tag, which would otherwise surface as an infinite extent.
        b = rasterio.coords.BoundingBox(*dataset_bounds(ds))
        if not (-361.0 <= b.left <= b.right <= 361.0 and -91.0 <= b.bottom <= b.top <= 91.0):
            ds.close()
            raise InputError(
                f"{p}: the extent x {b.left:.6g}..{b.right:.6g}, y {b.bottom:.6g}..{b.top:.6g} "
                f"is not in degrees, yet the CRS ({ds.crs}) is geographic; is the CRS tag right?"
            )
    return ds


def raster_crs(path: str | Path) -> CRS:
    """The CRS of the raster file ``path``, from its header (as :func:`parse_crs` reads it)."""
    with _open(path) as ds:
        return parse_crs(ds.crs.to_wkt())


def dataset_bounds(ds: Any) -> Bounds:
    """(left, bottom, right, top) of an open rasterio dataset's outer edges, whatever way its
    rows run: rasterio's ``ds.bounds`` of a south-up raster (positive y pixel size) has
    ``bottom > top``, which GDAL's warper and ``transform_bounds`` take for an empty box."""
    t = ds.transform
    xs = [t.c, t.c + t.a * ds.width, t.c + t.b * ds.height, t.c + t.a * ds.width + t.b * ds.height]
    ys = [t.f, t.f + t.d * ds.width, t.f + t.e * ds.height, t.f + t.d * ds.width + t.e * ds.height]
    return (min(xs), min(ys), max(xs), max(ys))


def window_from_bounds(bounds: Bounds, transform: Affine) -> Any:
    """The fractional pixel window covering map ``bounds`` (left, bottom, right, top) under
    ``transform``: the box of the four corners' pixel positions, so that north-up, south-up
    (positive y pixel size, refused by ``rasterio.windows.from_bounds``) and mirrored grids
    all work."""
    left, bottom, right, top = (float(b) for b in bounds)
    inv = ~transform
    corners = [(x, y) for x in (left, right) for y in (bottom, top)]
    cols = [inv.a * x + inv.b * y + inv.c for x, y in corners]
    rows = [inv.d * x + inv.e * y + inv.f for x, y in corners]
    c0, r0 = min(cols), min(rows)
    return rasterio.windows.Window(c0, r0, max(cols) - c0, max(rows) - r0)


def check_raster(path: str | Path) -> None:
    """Check ``path`` as :func:`read_ortho` and :func:`read_dem` open it (a raster GDAL reads,
    its CRS placed on the Earth, georeferenced, a geographic extent in
    degrees), reading only its header: a batch checks its references once, before any photo.

    Raises
    ------
    InputError
        Naming the file and what is wrong with it.
    """
    _open(path).close()


def _target_grid(
    ds: Any,
    dst_crs: CRS,
    resolution: float | tuple[float, float] | None,
    bounds: Bounds | None,
) -> tuple[Affine, int, int]:
    """Destination (transform, width, height) for warping ``ds`` into ``dst_crs``."""
    rdst = rasterio.crs.CRS.from_wkt(dst_crs.to_wkt())
    res: tuple[float, float] | None = None
    if resolution is not None:
        r = np.atleast_1d(np.asarray(resolution, dtype=float)).ravel()
        if r.size == 1:
            r = np.repeat(r, 2)
        if r.size != 2 or not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise InputError(f"resolution must be one or two positive numbers, got {resolution!r}")
        res = (float(r[0]), float(r[1]))
    if bounds is None:
        kw: dict[str, Any] = {} if res is None else {"resolution": res}
        tr, w, h = rasterio.warp.calculate_default_transform(
            ds.crs, rdst, ds.width, ds.height, *dataset_bounds(ds), **kw
        )
        return tr, int(w), int(h)
    left, bottom, right, top = (float(b) for b in bounds)
    if not (right > left and top > bottom):
        raise InputError(f"bounds must be (left, bottom, right, top), got {bounds!r}")
    if res is None:
        tr0, _, _ = rasterio.warp.calculate_default_transform(
            ds.crs, rdst, ds.width, ds.height, *dataset_bounds(ds)
        )
        res = (abs(tr0.a), abs(tr0.e))
    w = max(1, math.ceil((right - left) / res[0] - 1e-9))
    h = max(1, math.ceil((top - bottom) / res[1] - 1e-9))
    return Affine(res[0], 0.0, left, 0.0, -res[1], top), w, h


def _source_window(ds: Any, dst_crs: CRS, tr: Affine, w: int, h: int) -> Any:
    """The part of ``ds`` needed to fill the destination grid (with a margin for the kernel)."""
    rdst = rasterio.crs.CRS.from_wkt(dst_crs.to_wkt())
    left, top = tr.c, tr.f
    right, bottom = tr.c + tr.a * w + tr.b * h, tr.f + tr.d * w + tr.e * h
    try:
        sb = rasterio.warp.transform_bounds(
            rdst,
            ds.crs,
            min(left, right),
            min(top, bottom),
            max(left, right),
            max(top, bottom),
            densify_pts=21,
        )
    except RasterioError as e:
        raise InputError(f"{ds.name}: cannot transform the requested bounds ({e})") from None
    win = window_from_bounds(sb, ds.transform)
    # Pad by a few source pixels so the bilinear (or downsampling) kernel sees its neighbours:
    # two destination cells, measured in source pixels (the window's pixels per cell, so the
    # two CRSs' units never mix: degrees against metres would pad by the whole raster).
    per_cell = max(abs(win.width) / max(w, 1), abs(win.height) / max(h, 1))
    pad = 3 + int(2.0 * per_cell) if math.isfinite(per_cell) else 3
    col0 = max(0, math.floor(win.col_off) - pad)
    row0 = max(0, math.floor(win.row_off) - pad)
    col1 = min(ds.width, math.ceil(win.col_off + win.width) + pad)
    row1 = min(ds.height, math.ceil(win.row_off + win.height) + pad)
    if col1 <= col0 or row1 <= row0:
        raise InputError(f"{ds.name}: the requested bounds do not overlap the raster")
    return rasterio.windows.Window(col0, row0, col1 - col0, row1 - row0)


def _read_bands(
    path: str | Path,
    band_sel: Any,
    dst_crs: Any,
    resolution: float | tuple[float, float] | None,
    bounds: Bounds | None,
    nodata: float | None,
    decimate: int = 1,
    palette: bool = False,
) -> tuple[NDArray[np.float32], Affine, CRS, int]:
    """Read bands as float32 (b, h, w) with NaN where invalid, optionally warped.

    ``band_sel(ds) -> (band indexes, alpha band index or None)``; ``palette``: a one-band
    palette raster gives the R, G, B of its colour table (:func:`palette_rgb`). ``decimate``
    > 1 (with no ``resolution``): the file's pixels averaged in whole ``decimate`` x
    ``decimate`` blocks (:func:`_read_decimated`, strip by strip), or, when warped, GDAL's
    default resolution times ``decimate``.
    """
    if decimate < 1 or int(decimate) != decimate:
        raise ValueError(f"decimate must be a whole number >= 1, got {decimate!r}")
    decimate = int(decimate) if resolution is None else 1
    with _open(path) as ds:
        bands, alpha = band_sel(ds)
        lut = palette_rgb(ds, bands) if palette else None
        src_crs = parse_crs(ds.crs.to_wkt())
        dcrs = src_crs if dst_crs is None else parse_crs(dst_crs)
        same = dcrs == src_crs
        north_up = ds.transform.b == 0 and ds.transform.d == 0
        try:
            if same and resolution is None and north_up:
                # No resampling: read the pixels (a window when bounds are given).
                if bounds is None:
                    win = rasterio.windows.Window(0, 0, ds.width, ds.height)
                else:
                    fw = window_from_bounds(bounds, ds.transform)
                    c0 = max(0, math.floor(fw.col_off + 1e-6))
                    r0 = max(0, math.floor(fw.row_off + 1e-6))
                    c1 = min(ds.width, math.ceil(fw.col_off + fw.width - 1e-6))
                    r1 = min(ds.height, math.ceil(fw.row_off + fw.height - 1e-6))
                    if c1 <= c0 or r1 <= r0:
                        raise InputError(f"{path}: the requested bounds do not overlap the raster")
                    win = rasterio.windows.Window(c0, r0, c1 - c0, r1 - r0)
                k = max(1, min(decimate, int(win.width), int(win.height)))
                if k > 1:
                    # Whole blocks: the window grows to a multiple of k where the file allows.
                    cw = min(-(-int(win.width) // k) * k, (ds.width - int(win.col_off)) // k * k)
                    rh = min(-(-int(win.height) // k) * k, (ds.height - int(win.row_off)) // k * k)
                    if cw >= k and rh >= k:
                        win = rasterio.windows.Window(win.col_off, win.row_off, cw, rh)
                        arr, tr = _read_decimated(ds, bands, alpha, win, nodata, k, lut)
                        return arr, tr, dcrs, ds.count
                arr, mask = _read_window(ds, bands, alpha, win, nodata, lut=lut)
                tr = ds.window_transform(win)
                arr[:, ~mask] = np.nan
                return arr, tr, dcrs, ds.count
            if decimate > 1:
                rdst = rasterio.crs.CRS.from_wkt(dcrs.to_wkt())
                tr0, _, _ = rasterio.warp.calculate_default_transform(
                    ds.crs, rdst, ds.width, ds.height, *dataset_bounds(ds)
                )
                resolution = (abs(tr0.a) * decimate, abs(tr0.e) * decimate)
            tr, w, h = _target_grid(ds, dcrs, resolution, bounds)
            win = _source_window(ds, dcrs, tr, w, h)
            k = _source_decimation(win, w, h)
            if k > 1:
                # A coarse grid over a large window (e.g. the lowest ground of a wide region
                # of a fine DEM): the source is read decimated, strip by strip.
                arr, src_tr = _read_decimated(ds, bands, alpha, win, nodata, k, lut)
            else:
                arr, mask = _read_window(ds, bands, alpha, win, nodata, lut=lut)
                arr[:, ~mask] = np.nan
                src_tr = ds.window_transform(win)
            out = np.full((arr.shape[0], h, w), np.nan, dtype=np.float32)
            rasterio.warp.reproject(
                arr,
                out,
                src_transform=src_tr,
                src_crs=ds.crs,
                src_nodata=np.nan,
                dst_transform=tr,
                dst_crs=rasterio.crs.CRS.from_wkt(dcrs.to_wkt()),
                dst_nodata=np.nan,
                resampling=Resampling.bilinear,
            )
            return out, tr, dcrs, ds.count
        except RasterioError as e:
            raise InputError(f"{path}: cannot read/reproject raster ({read_failure(e)})") from None


#: Largest source window (pixels) read at full resolution for a reprojection onto a coarser
#: grid; larger windows are read decimated (:func:`_read_decimated`), so that memory stays
#: bounded whatever the raster's size and resolution.
MAX_SOURCE_PX = 1 << 24
#: Full-resolution pixels per strip of a decimated read.
_STRIP_PX = 1 << 22
#: Bounds of GDAL's block cache during a strip-by-strip read (see :func:`block_cache_bytes`).
_CACHE_MIN = 64 << 20
_CACHE_MAX = 512 << 20


def block_cache_bytes(ds: Any, width_px: int, strip_rows: int) -> int:
    """GDAL block cache (bytes) for reading ``strip_rows`` rows of ``width_px`` pixels at a
    time, top to bottom: the block rows one strip touches plus the one the next strip starts
    in (every band and a mask), so each block is decoded once; at least 64 MB, at most 512 MB.
    GDAL's default (5 % of the RAM) would keep every decoded block of the window resident.
    """
    bh, bw = (int(v) for v in ds.block_shapes[0])
    pixel_bytes = int(ds.count) * np.dtype(ds.dtypes[0]).itemsize + 1  # bands and a mask
    block_row = (-(-int(width_px) // bw) + 1) * bw * bh * pixel_bytes
    cut = -(-(max(int(strip_rows), 1) - 1) // bh) + 1  # block rows one strip can touch
    return int(min(max(block_row * (cut + 1), _CACHE_MIN), _CACHE_MAX))


def _source_decimation(win: Any, w: int, h: int) -> int:
    """Whole factor by which to decimate the source window ``win`` before warping it onto a
    ``w`` x ``h`` grid: 1 up to :data:`MAX_SOURCE_PX` pixels, else the smallest factor that
    brings the window under it, never coarser than the destination grid (whose cells the
    window's pixels outnumber by the square of the factor at most)."""
    n = int(win.width) * int(win.height)
    if n <= MAX_SOURCE_PX:
        return 1
    k = math.ceil(math.sqrt(n / MAX_SOURCE_PX))
    return max(1, min(k, int(math.sqrt(n / max(w * h, 1)) + 1e-9)))


def _read_decimated(
    ds: Any,
    bands: Sequence[int],
    alpha: int | None,
    win: Any,
    nodata: float | None,
    k: int,
    lut: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.float32], Affine]:
    """Bands of ``win`` decimated by ``k`` (means of whole ``k`` x ``k`` blocks, NaN where any
    pixel of the block is invalid, the extra ``nodata`` included), read in strips of full
    resolution rows; and the decimated grid's transform. ``lut``: as :func:`_read_window`'s
    (the colours are averaged, not the indexes)."""
    win = rasterio.windows.Window(
        int(win.col_off), int(win.row_off), int(win.width) // k * k, int(win.height) // k * k
    )
    out_h, out_w = int(win.height) // k, int(win.width) // k
    nb = len(bands) if lut is None else 3
    out = np.empty((nb, out_h, out_w), dtype=np.float32)
    rows = max(1, _STRIP_PX // (int(win.width) * k))  # output rows per strip
    use_masks = gdal_masks_apply(ds, alpha)  # once, not per strip (it may read a probe)
    with rasterio.Env(GDAL_CACHEMAX=block_cache_bytes(ds, int(win.width), rows * k)):
        for s0 in range(0, out_h, rows):
            n = min(rows, out_h - s0)
            sw = rasterio.windows.Window(win.col_off, win.row_off + s0 * k, win.width, n * k)
            arr, mask = _read_window(ds, bands, alpha, sw, nodata, use_masks, lut)
            arr[:, ~mask] = np.nan
            out[:, s0 : s0 + n] = arr.reshape(nb, n, k, out_w, k).mean(axis=(2, 4))
    return out, ds.window_transform(win) * Affine.scale(k)


def white_is_zero(ds: Any) -> int | None:
    """The largest stored value of an integer TIFF whose photometric interpretation is
    MinIsWhite (0 is white: what a scanner or fax driver may write for grey and 1-bit
    images), None for any other raster. Viewers, Pillow and OpenCV show a stored ``v`` as
    ``max - v``; GDAL returns ``v`` as stored, the negative image, which correlates with the
    scene at -1."""
    if ds.tags(ns="IMAGE_STRUCTURE").get("MINISWHITE", "").upper() != "YES":
        return None
    dtype = np.dtype(ds.dtypes[0])
    if dtype.kind not in "ui":
        return None  # no "white" for float samples
    nbits = ds.tags(1, ns="IMAGE_STRUCTURE").get("NBITS")
    return (1 << int(nbits)) - 1 if nbits else int(np.iinfo(dtype).max)


def band_scaling(ds: Any, bands: Sequence[int]) -> tuple[NDArray[np.float32], ...] | None:
    """(scales, offsets) of ``bands``, one value each, from the file's scale/offset metadata
    (GDAL ``SetScale``/``SetOffset``, rasterio ``ds.scales``/``ds.offsets``: the value is
    ``stored * scale + offset``, e.g. heights kept as int16 decimetres), and for a MinIsWhite
    TIFF the inversion ``max - stored`` (:func:`white_is_zero`); None when every band has
    scale 1 and offset 0."""
    scales = [ds.scales[b - 1] if ds.scales[b - 1] is not None else 1.0 for b in bands]
    offsets = [ds.offsets[b - 1] if ds.offsets[b - 1] is not None else 0.0 for b in bands]
    white = white_is_zero(ds)
    if white is not None:  # (max - v) * scale + offset
        offsets = [o + white * s for s, o in zip(scales, offsets, strict=True)]
        scales = [-s for s in scales]
    if all(s == 1.0 for s in scales) and all(o == 0.0 for o in offsets):
        return None
    return np.asarray(scales, dtype=np.float32), np.asarray(offsets, dtype=np.float32)


def apply_scaling(ds: Any, bands: Sequence[int], arr: NDArray[np.float32]) -> None:
    """Turn ``arr`` ((len(bands), h, w) float32, as stored) into the values the file's
    scale/offset metadata gives (:func:`band_scaling`), in place; masks and nodata are
    decided on the stored values before."""
    sc = band_scaling(ds, bands)
    if sc is not None:
        arr *= sc[0][:, None, None]
        arr += sc[1][:, None, None]


def _read_window(
    ds: Any,
    bands: Sequence[int],
    alpha: int | None,
    win: Any,
    nodata: float | None,
    use_masks: bool | None = None,
    lut: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """``bands`` of ``win`` as float32 and their validity; ``use_masks``:
    :func:`gdal_masks_apply` when already known (None: found here); ``lut``: the colour table
    of a one-band palette raster (:func:`palette_rgb`), whose R, G, B are returned."""
    arr = ds.read(list(bands), window=win, out_dtype=np.float32)
    # GDAL's mask already merges the nodata value, an internal/external mask and a tagged alpha.
    mask = np.ones(arr.shape[1:], dtype=bool)
    if use_masks if use_masks is not None else gdal_masks_apply(ds, alpha):
        for b in bands:
            mask &= ds.read_masks(b, window=win) > 0
    if alpha is not None:
        mask &= ds.read(alpha, window=win) > 0
    if nodata is not None:
        mask &= ~(arr == np.float32(nodata)).any(axis=0)
    mask &= np.isfinite(arr).all(axis=0)
    if lut is not None:
        return expand_palette(arr[0], lut, mask)
    apply_scaling(ds, bands, arr)
    return arr, mask


def palette_rgb(ds: Any, bands: Sequence[int]) -> NDArray[np.float32] | None:
    """The colour table of a one-band palette raster (colour interpretation ``palette``) as a
    (256 or more, 4) float32 R, G, B, A table by index (indexes the table lacks: transparent);
    None for any other band selection."""
    if len(bands) != 1 or ds.colorinterp[bands[0] - 1] != ColorInterp.palette:
        return None
    try:
        cmap = ds.colormap(bands[0])
    except ValueError:  # tagged palette without a table
        return None
    lut = np.zeros((max(256, max(cmap) + 1), 4), dtype=np.float32)
    for i, rgba in cmap.items():
        lut[i] = rgba
    return lut


def expand_palette(
    index: NDArray[Any], lut: NDArray[np.float32], valid: NDArray[np.bool_]
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """(3, h, w) R, G, B of palette ``index`` (h, w) through ``lut`` (:func:`palette_rgb`), and
    ``valid`` without the pixels whose colour is transparent (alpha 0)."""
    i = np.clip(np.where(valid, index, 0), 0, lut.shape[0] - 1).astype(np.intp)
    rgba = lut[i]
    return np.ascontiguousarray(np.moveaxis(rgba[..., :3], -1, 0)), valid & (rgba[..., 3] > 0)


#: Side (pixels) of the central window whose values tell an alpha band from an image band.
_ALPHA_PROBE_PX = 512


#: Share of a mask's pixels at its two extremes (transparent and opaque) at least: the rest
#: are a feathered edge (a mosaic's blended seams, a soft cutline).
_ALPHA_EXTREMES_SHARE = 0.9


def _looks_like_alpha(ds: Any, band: int) -> bool:
    """Whether ``band`` holds a mask rather than an image, such as the near-infrared band of an
    RGBN ortho (NAIP, 4-band aerial and satellite orthos), which writers often tag as alpha:
    in a window at the file's centre, at most two distinct values (e.g. 0 and 255), or at
    least :data:`_ALPHA_EXTREMES_SHARE` of the pixels at its lowest or highest value (a mask
    with a feathered edge, whose few values between are the ramp)."""
    w, h = min(ds.width, _ALPHA_PROBE_PX), min(ds.height, _ALPHA_PROBE_PX)
    win = rasterio.windows.Window((ds.width - w) // 2, (ds.height - h) // 2, w, h)
    v = ds.read(band, window=win)
    if int(np.unique(v).size) <= 2:
        return True
    extremes = np.count_nonzero((v == v.min()) | (v == v.max()))
    return bool(extremes >= _ALPHA_EXTREMES_SHARE * v.size)


def gdal_masks_apply(ds: Any, alpha: int | None) -> bool:
    """Whether GDAL's band masks tell validity. Not when they come from an alpha-tagged band
    that holds image values (the near-infrared of an RGBN ortho, :func:`_looks_like_alpha`)
    and is not read as alpha (``alpha`` None): GDAL takes such a band as every band's mask."""
    if alpha is not None or not any(MaskFlags.alpha in f for f in ds.mask_flag_enums):
        return True
    tagged = [i + 1 for i, c in enumerate(ds.colorinterp) if c == ColorInterp.alpha]
    return not tagged or _looks_like_alpha(ds, tagged[-1])


def _ortho_bands(ds: Any) -> tuple[list[int], int | None]:
    ci = list(ds.colorinterp)
    alpha = None
    for i, c in enumerate(ci):
        if c == ColorInterp.alpha:
            alpha = i + 1
    if ds.count in (2, 4) and alpha is None:
        alpha = ds.count  # grey + alpha or RGBA without the alpha tag
    if alpha is not None and not _looks_like_alpha(ds, alpha):
        alpha = None  # an image band (NIR), tagged or not: the colour bands come first
    colour = [i + 1 for i in range(ds.count) if i + 1 != alpha]
    if len(colour) == 0:
        raise InputError(f"{ds.name}: no image band besides alpha")
    if len(colour) >= 3:
        return colour[:3], alpha
    return colour[:1], alpha


def read_ortho(
    path: str | Path,
    dst_crs: Any = None,
    resolution: float | tuple[float, float] | None = None,
    bounds: Bounds | None = None,
    nodata: float | None = None,
) -> Raster:
    """Read an orthophoto GeoTIFF as a grey float32 raster (optionally reprojected).

    Parameters
    ----------
    path : str or Path
        GeoTIFF with 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGB + alpha) bands, 8- or
        16-bit or float; one palette band is read as the colours of its colour table (the
        colours, not the indexes, averaged and resampled). Nodata values, internal masks and
        alpha are honoured (the last band
        of a 2- or 4-band file is alpha even without the alpha colour tag, when it holds a
        mask: at most two values at the file's centre, or 90 % of them at its lowest or
        highest, a feathered edge between; otherwise, as the near-infrared band
        of an RGBN ortho, tagged alpha or not, it is an image band and is not used).
    dst_crs : CRS-like, optional
        Reproject (bilinear, ``rasterio.warp``) into this CRS.
    resolution : float or (float, float), optional
        Output pixel size in ``dst_crs`` units (default: GDAL's suggestion).
    bounds : (left, bottom, right, top), optional
        Output extent in ``dst_crs`` (or the file's CRS); only the needed part is read.
    nodata : float, optional
        Treat this value as nodata in addition to the file's own nodata.

    Returns
    -------
    Raster
        ``data`` = mean of R, G, B (or the single band) in the file's digital numbers,
        ``valid`` = all bands valid, ``bands`` = the (3, h, w) colour bands when RGB.
    """
    arr, tr, crs, _ = _read_bands(
        path, _ortho_bands, dst_crs, resolution, bounds, nodata, palette=True
    )
    valid = np.asarray(np.isfinite(arr).all(axis=0), dtype=bool)
    if not valid.any():
        raise InputError(f"{path}: no valid pixels (all nodata/masked) in the requested area")
    grey = arr.mean(axis=0, dtype=np.float32) if arr.shape[0] > 1 else arr[0]
    grey = np.where(valid, grey, np.float32(0)).astype(np.float32)
    colour = None
    if arr.shape[0] == 3:
        colour = np.where(valid[None], arr, np.float32(0)).astype(np.float32)
    return Raster(grey, valid, tr, crs, str(path), colour)


def read_dem(
    path: str | Path,
    dst_crs: Any = None,
    resolution: float | tuple[float, float] | None = None,
    bounds: Bounds | None = None,
    nodata: float | None = None,
    decimate: int = 1,
) -> Raster:
    """Read a DEM GeoTIFF (band 1) as float32, optionally reprojected.

    Heights are returned as stored, in the file's unit: a DEM in feet stays in feet
    (:func:`georeg.geo.scene.dem_height_unit` reads the unit the file states and
    :func:`georeg.geo.scene.dem_in_metres` converts; :func:`georeg.ortho.read_photo_dem`
    does both for :func:`georeg.orthorectify`).

    Parameters are as in :func:`read_ortho`; ``nodata`` overrides/extends the file's nodata
    (e.g. ``nodata=0`` for SRTM tiles whose border fill of 0 carries no nodata tag). Nodata
    propagates into ``valid`` through the bilinear reprojection. ``decimate`` (a whole
    factor, ignored with ``resolution``) reads a DEM much finer than needed in memory that
    follows the output: on the file's grid, the means of whole ``decimate`` x ``decimate``
    blocks of cells (a block with any nodata cell is nodata), read strip by strip; when
    reprojected, at ``decimate`` times the file's resolution.

    Raises
    ------
    InputError
        Unreadable file, not a GeoTIFF, no CRS, or no valid height.
    """

    def sel(ds: Any) -> tuple[list[int], int | None]:
        return [1], None

    arr, tr, crs, _ = _read_bands(path, sel, dst_crs, resolution, bounds, nodata, decimate)
    z = arr[0]
    valid = np.isfinite(z)
    if not valid.any():
        raise InputError(f"{path}: the DEM has only nodata in the requested area")
    return Raster(z.astype(np.float32), valid, tr, crs, str(path))


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GeoTiffOptions:
    """Creation options of :func:`write_geotiff` and :func:`geotiff_profile`; every field is
    also accepted by them as a keyword shortcut (``write_geotiff(..., compress="lzw")``).

    Attributes
    ----------
    nodata : float, optional
        The file's nodata value (in the data's units); default none.
    compress : str
        "deflate" (default), "lzw", "zstd", "jpeg" or "none".
    predictor : int, optional
        Default 2 (horizontal differencing) for integers, 3 (floating point) for floats; used
        with deflate, lzw and zstd.
    tiled : bool
        Tiles of 256 x 256 pixels when both sides are at least 256 (else GDAL's strips).
    photometric : str, optional
        e.g. "YCBCR" with ``compress="jpeg"`` for compact RGB orthophotos.
    jpeg_quality : int, optional
        JPEG quality (1-100) with ``compress="jpeg"``; default GDAL's.
    """

    nodata: float | None = None
    compress: str = "deflate"
    predictor: int | None = None
    tiled: bool = True
    photometric: str | None = None
    jpeg_quality: int | None = None


def geotiff_profile(
    width: int,
    height: int,
    count: int,
    dtype: Any,
    transform: Affine,
    crs: Any,
    *,
    options: GeoTiffOptions | None = None,
    **shortcuts: Any,
) -> dict[str, Any]:
    """The rasterio creation profile :func:`write_geotiff` and :func:`geotiff_writer` use.

    Tiled 256 x 256 when ``tiled`` and both sides are at least 256 (else GDAL's strips);
    ``predictor`` defaults to 2 (horizontal differencing) for integers, 3 for floats.
    ``options`` (:class:`GeoTiffOptions`) or its fields as keywords set nodata, compression,
    predictor, tiling, photometric interpretation and JPEG quality.
    """
    opt = merge_options(GeoTiffOptions, options, shortcuts, "geotiff_profile")
    dt = np.dtype(dtype)
    profile: dict[str, Any] = {
        "driver": "GTiff",
        "width": int(width),
        "height": int(height),
        "count": int(count),
        "dtype": dt.name,
        "crs": rasterio.crs.CRS.from_wkt(parse_crs(crs).to_wkt()),
        "transform": transform,
    }
    if opt.nodata is not None:
        profile["nodata"] = opt.nodata
    comp = opt.compress.lower()
    if comp != "none":
        profile["compress"] = comp
        if comp in ("deflate", "lzw", "zstd"):
            profile["predictor"] = opt.predictor or (3 if dt.kind == "f" else 2)
        if comp == "jpeg" and opt.jpeg_quality is not None:
            profile["jpeg_quality"] = int(opt.jpeg_quality)
    if opt.photometric is not None:
        profile["photometric"] = opt.photometric
    if opt.tiled and height >= 256 and width >= 256:
        profile.update(tiled=True, blockxsize=256, blockysize=256)
    return profile


def write_geotiff(
    path: str | Path,
    data: ArrayLike,
    transform: Affine,
    crs: Any,
    *,
    options: GeoTiffOptions | None = None,
    colorinterp: Sequence[str] | None = None,
    **shortcuts: Any,
) -> Path:
    """Write a GeoTIFF atomically (a temporary file in the same directory, then ``os.replace``).

    Parameters
    ----------
    path : output file
    data : (h, w) or (bands, h, w) array
        Any numeric dtype rasterio supports (uint8, uint16, int16, float32, ...).
    transform : affine.Affine
        Corner-based pixel -> map transform.
    crs : CRS-like
    options : GeoTiffOptions, optional
        Nodata, compression ("deflate" by default), predictor, tiling, photometric
        interpretation, JPEG quality (:class:`GeoTiffOptions`).
    colorinterp : e.g. ("red", "green", "blue", "alpha").
    **shortcuts
        Any field of :class:`GeoTiffOptions` by name (``nodata=...``, ``compress="jpeg"``,
        ``photometric="YCBCR"``), applied over ``options``.
    """
    opt = merge_options(GeoTiffOptions, options, shortcuts, "write_geotiff")
    arr = np.asarray(data)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] < 1 or min(arr.shape[1:]) < 1:
        raise InputError(f"write_geotiff: data must be (h, w) or (bands, h, w), got {arr.shape}")
    profile = geotiff_profile(
        arr.shape[2], arr.shape[1], arr.shape[0], arr.dtype, transform, crs, options=opt
    )
    p = Path(path)
    with atomic_path(p, suffix=".tmp.tif") as tmp, rasterio.open(tmp, "w", **profile) as dst:
        dst.write(arr)
        if colorinterp is not None:
            dst.colorinterp = [ColorInterp[str(ci).lower()] for ci in colorinterp]
    return p


@contextmanager
def geotiff_writer(
    path: str | Path,
    profile: dict[str, Any],
    *,
    colorinterp: Sequence[str] | None = None,
) -> Iterator[Any]:
    """An open rasterio dataset to write a GeoTIFF window by window, atomically.

    The file is created under a temporary name (``atomic_path``) and renamed into place
    when the block ends without an error; ``colorinterp`` is set last, as by
    :func:`write_geotiff`. BigTIFF is chosen when the file might pass 4 GB.

    Parameters
    ----------
    path : output file
    profile : dict
        From :func:`geotiff_profile`.
    colorinterp : e.g. ("red", "green", "blue", "alpha").

    Yields
    ------
    rasterio dataset in write mode
    """
    prof = dict(profile)
    prof.setdefault("BIGTIFF", "IF_SAFER")
    with atomic_path(Path(path), suffix=".tmp.tif") as tmp, rasterio.open(tmp, "w", **prof) as dst:
        yield dst
        if colorinterp is not None:
            dst.colorinterp = [ColorInterp[str(ci).lower()] for ci in colorinterp]


# ---------------------------------------------------------------------------------------------
# Sampling and ray casting
# ---------------------------------------------------------------------------------------------
_CV_MAX = 32767  # cv2.remap needs source dimensions below SHRT_MAX


def remap_bilinear(
    image: NDArray[np.float32],
    rows: ArrayLike,
    cols: ArrayLike,
    border: float = np.nan,
    replicate: bool = False,
) -> NDArray[np.float32]:
    """Fast bilinear sampling of a (h, w) or (h, w, c) float32 image at fractional pixel
    centres (cv2.remap; positions are quantized to 1/32 pixel).

    Returns an array shaped ``rows.shape`` (+ (c,)); ``border`` outside the image (or the
    nearest edge value with ``replicate``). NaN cells propagate to every sample that touches
    them, even with zero weight, so a sample on the last row/column needs ``replicate``.
    """
    r = np.asarray(rows, dtype=np.float32)
    c = np.asarray(cols, dtype=np.float32)
    shape = r.shape
    n = r.size
    img = np.ascontiguousarray(image, dtype=np.float32)
    nch = 1 if img.ndim == 2 else img.shape[2]
    if n == 0:
        return np.zeros(shape + (() if img.ndim == 2 else (nch,)), dtype=np.float32)
    if max(img.shape[:2]) >= _CV_MAX:
        from scipy.ndimage import map_coordinates

        planes = [img] if img.ndim == 2 else [img[..., k] for k in range(nch)]
        outs = [
            map_coordinates(
                p,
                [r.ravel(), c.ravel()],
                order=1,
                mode="nearest" if replicate else "constant",
                cval=border,
            )
            for p in planes
        ]
        res = np.stack(outs, -1) if img.ndim == 3 else outs[0]
        return res.reshape(shape + (() if img.ndim == 2 else (nch,))).astype(np.float32)
    width = 1024
    rows_n = -(-n // width)
    pad = rows_n * width - n
    mr = np.concatenate([r.ravel(), np.full(pad, -10.0, np.float32)]).reshape(rows_n, width)
    mc = np.concatenate([c.ravel(), np.full(pad, -10.0, np.float32)]).reshape(rows_n, width)
    out = cv2.remap(
        img,
        mc,
        mr,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE if replicate else cv2.BORDER_CONSTANT,
        borderValue=(float(border),) * 4,
    )
    out = out.reshape(rows_n * width, *(() if img.ndim == 2 else (nch,)))[:n]
    return np.asarray(out.reshape(shape + (() if img.ndim == 2 else (nch,))), dtype=np.float32)


def _bilinear_exact(
    z: NDArray[np.float32], row: NDArray[np.float64], col: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Exact bilinear interpolation (NaN where a contributing cell is NaN or outside)."""
    h, w = z.shape
    # NaN positions (rays that missed) index cell 0 and come out NaN through ``outside``.
    row = np.where(np.isfinite(row), row, -1.0)
    col = np.where(np.isfinite(col), col, -1.0)
    r0 = np.clip(np.floor(row).astype(np.int64), 0, max(h - 2, 0))
    c0 = np.clip(np.floor(col).astype(np.int64), 0, max(w - 2, 0))
    fr = row - r0
    fc = col - c0
    zf = z.ravel()
    k = r0 * w + c0
    dk = 1 if w > 1 else 0
    dr = w if h > 1 else 0
    top = zf[k] + (zf[k + dk] - zf[k]) * fc
    bot = zf[k + dr] + (zf[k + dr + dk] - zf[k + dr]) * fc
    v = top + (bot - top) * fr
    outside = (row < -1e-9) | (col < -1e-9) | (row > h - 1 + 1e-9) | (col > w - 1 + 1e-9)
    return np.where(outside, np.nan, v)
