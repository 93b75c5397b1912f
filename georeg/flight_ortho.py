"""Orthophotos of a flight (``georeg flight --ortho-dir DIR``): each solved photo orthorectified
as ``georeg ortho`` does it (same grid, same cells), written as a Cloud Optimized GeoTIFF
(GDAL's COG driver: 256 x 256 tiles, DEFLATE, internal overviews, nodata 0), and
``mosaic.vrt``, a GDAL virtual mosaic of them on the finest of their grids.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

from .camera import Camera, Pose
from .errors import InputError

__all__ = ["write_photo_cog", "write_mosaic_vrt", "ORTHO_SUFFIX", "MOSAIC"]

ORTHO_SUFFIX = ".ortho.tif"
MOSAIC = "mosaic.vrt"
#: Creation options of the COG driver (GDAL >= 3.1).
COG_OPTIONS = {"COMPRESS": "DEFLATE", "BLOCKSIZE": "256", "OVERVIEWS": "AUTO",
               "OVERVIEW_RESAMPLING": "AVERAGE", "BIGTIFF": "IF_SAFER"}  # fmt: skip


def write_photo_cog(
    path: str | Path,
    photo: str | Path,
    camera: Camera,
    pose: Pose,
    crs: Any,
    dem: str | Path,
    resolution: float | None = None,
    working: Any = None,
) -> Path:
    """Orthorectify ``photo`` at ``pose`` (in ``crs``) onto ``georeg ortho``'s grid and write
    it as a COG in ``crs``, atomically.

    Parameters
    ----------
    path : output file
    photo : path of the photo
    camera : Camera
    pose : Pose
        In ``crs``.
    crs : CRS-like
        The pose's CRS (projected or geographic) and the orthophoto's.
    dem : path of the DEM
    resolution : float, optional
        Cell size in ``crs`` units (default: the photo's GSD, as ``georeg ortho``).
    working : CRS-like, optional
        The metric frame the pose was solved in (RESULT.json's ``working_crs``): the photo is
        rectified in it (:func:`georeg.ortho.pose_in_frame`; default the working frame at the
        camera).

    Returns
    -------
    Path
    """
    import rasterio
    import rasterio.shutil

    from ._atomic import TEMP_MARK, atomic_path
    from .geo.crs import horizontal_crs, is_metric_projected
    from .ortho import ortho_grid, orthorectify_to_file, pose_in_frame, read_photo_dem
    from .photo import read_colour_photo

    img = read_colour_photo(photo, camera)
    pose_w, frame = pose_in_frame(pose, crs, working)
    out_crs = horizontal_crs(crs)
    res_m = resolution if is_metric_projected(out_crs) else None
    dem_r = read_photo_dem(dem, camera, pose_w, frame, resolution_m=res_m)
    grid = ortho_grid(camera, pose_w, dem_r, resolution=resolution, crs=out_crs)
    out = Path(path)
    # The plain GeoTIFF is an intermediate under a temporary name (hidden and marked, so that
    # one a kill leaves is removed like any temporary), copied into the COG.
    plain = out.parent / f".{out.name}{TEMP_MARK}plain.tif"
    try:
        orthorectify_to_file(plain, img, camera, pose_w, dem_r, grid=grid)
        with atomic_path(out, suffix=".tif") as tmp:
            rasterio.shutil.copy(plain, tmp, driver="COG", **COG_OPTIONS)
            with rasterio.open(tmp) as ds:  # what GDAL wrote is a COG, or nothing is kept
                if ds.tags(ns="IMAGE_STRUCTURE").get("LAYOUT") != "COG":
                    raise InputError(f"{out}: GDAL did not write a COG layout")
    finally:
        plain.unlink(missing_ok=True)
    return out


def write_mosaic_vrt(path: str | Path, orthos: list[Path]) -> Path | None:
    """``mosaic.vrt``: a GDAL VRT of ``orthos`` (same CRS, band count and type) on one grid
    over their union, at the finest of their cells; later orthos over earlier ones, each
    one's nodata transparent. None (and no file) without an ortho. Written atomically, with
    the paths relative to the VRT's folder.

    Raises
    ------
    InputError
        The orthos differ in CRS, bands or data type.
    """
    import rasterio

    from .formats import atomic_write

    infos = []
    for f in orthos:
        with rasterio.open(f) as ds:
            infos.append((f, ds.crs, ds.count, ds.dtypes[0], ds.nodata, ds.bounds, ds.res,
                          ds.width, ds.height, list(ds.colorinterp)))  # fmt: skip
    out = Path(path)
    if not infos:
        out.unlink(missing_ok=True)
        return None
    crs, count, dtype = infos[0][1], infos[0][2], infos[0][3]
    for f, c, n, dt, *_ in infos[1:]:
        if c != crs or n != count or dt != dtype:
            raise InputError(f"{f}: not in the CRS, band count and type of {infos[0][0]}")
    res = min(min(i[6]) for i in infos)
    left = min(i[5].left for i in infos)
    top = max(i[5].top for i in infos)
    right = max(i[5].right for i in infos)
    bottom = min(i[5].bottom for i in infos)
    width, height = math.ceil((right - left) / res - 1e-9), math.ceil((top - bottom) / res - 1e-9)
    gdal_type = {"uint8": "Byte", "uint16": "UInt16", "int16": "Int16", "float32": "Float32",
                 "uint32": "UInt32", "int32": "Int32", "float64": "Float64"}[dtype]  # fmt: skip
    lines = [
        f'<VRTDataset rasterXSize="{width}" rasterYSize="{height}">',
        f"  <SRS>{html.escape(crs.to_wkt())}</SRS>",
        f"  <GeoTransform>{left!r}, {res!r}, 0.0, {top!r}, 0.0, {-res!r}</GeoTransform>",
    ]
    for b in range(1, count + 1):
        nd = infos[0][4]
        ci = infos[0][9][b - 1].name.capitalize() if infos[0][9] else "Undefined"
        lines.append(f'  <VRTRasterBand dataType="{gdal_type}" band="{b}">')
        if nd is not None:
            lines.append(f"    <NoDataValue>{nd!r}</NoDataValue>")
        lines.append(f"    <ColorInterp>{ci}</ColorInterp>")
        for f, _, _, _, fnd, bd, (rx, ry), w, h, _ in infos:
            rel = html.escape(str(Path(f).resolve().relative_to(out.parent.resolve())))
            x_off, y_off = (bd.left - left) / res, (top - bd.top) / res
            lines += [
                "    <ComplexSource>",
                f'      <SourceFilename relativeToVRT="1">{rel}</SourceFilename>',
                f"      <SourceBand>{b}</SourceBand>",
                f'      <SrcRect xOff="0" yOff="0" xSize="{w}" ySize="{h}"/>',
                f'      <DstRect xOff="{x_off!r}" yOff="{y_off!r}" xSize="{w * rx / res!r}" '
                f'ySize="{h * ry / res!r}"/>',
                *([f"      <NODATA>{fnd!r}</NODATA>"] if fnd is not None else []),
                "    </ComplexSource>",
            ]
        lines.append("  </VRTRasterBand>")
    lines.append("</VRTDataset>")
    with atomic_write(out, "wb") as fh:
        fh.write(("\n".join(lines) + "\n").encode("utf-8"))
    return out
