"""Raster I/O through real GeoTIFF files, pixel-centre convention, reprojection, masks,
and ray/DEM intersection against analytic surfaces."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import CRS

from georeg.errors import InputError
from georeg.geo.crs import transform_points
from georeg.geo.raster import (
    Raster,
    read_dem,
    read_ortho,
    write_geotiff,
)
from georeg.geo.viewing import pixel_rays, ray_dem_distance, ray_dem_intersection

UTM34S = CRS.from_epsg(32734)
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _grid(h: int, w: int, tr: Affine) -> tuple[np.ndarray, np.ndarray]:
    """Map coordinates of pixel centres, computed by hand from the affine coefficients."""
    r, c = np.mgrid[0:h, 0:w].astype(float)
    x = tr.c + tr.a * (c + 0.5) + tr.b * (r + 0.5)
    y = tr.f + tr.d * (c + 0.5) + tr.e * (r + 0.5)
    return x, y


# ---------------------------------------------------------------------------------------------
# Round trips and the pixel-centre convention
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.int16])
def test_roundtrip_single_band(tmp_path: Path, dtype: type) -> None:
    rng = np.random.default_rng(0)
    data = (rng.random((37, 53)) * 200).astype(dtype)
    tr = Affine(0.5, 0, 300000.0, 0, -0.5, 6200000.0)
    p = write_geotiff(tmp_path / "a.tif", data, tr, UTM34S)
    assert not [f for f in tmp_path.iterdir() if f.name != "a.tif"]  # no temp file left
    o = read_ortho(p)
    d = read_dem(p)
    assert o.data.dtype == np.float32 and o.valid.all()
    assert np.array_equal(o.data, data.astype(np.float32))
    assert np.array_equal(d.data, data.astype(np.float32))
    assert o.transform == tr and o.crs == UTM34S and o.bands is None
    with rasterio.open(p) as ds:
        assert ds.profile["compress"] == "deflate"


def test_write_is_atomic_and_overwrites(tmp_path: Path) -> None:
    tr = Affine(1.0, 0, 300000.0, 0, -1.0, 6200000.0)
    p = tmp_path / "o.tif"
    write_geotiff(p, np.zeros((4, 4), np.uint8), tr, UTM34S)
    write_geotiff(p, np.full((3, 4, 4), 7, np.uint8), tr, UTM34S)
    assert read_ortho(p).bands is not None and read_ortho(p).data[0, 0] == 7
    with pytest.raises(TypeError):  # rasterio cannot write bool: the target stays intact
        write_geotiff(p, np.zeros((4, 4), bool), tr, UTM34S)
    assert [f.name for f in tmp_path.iterdir()] == ["o.tif"]
    assert read_ortho(p).data[0, 0] == 7
    with pytest.raises(InputError, match="bands, h, w"):
        write_geotiff(p, np.zeros(5), tr, UTM34S)


def test_pixel_centre_convention(tmp_path: Path) -> None:
    h, w = 20, 30
    data = np.arange(h * w, dtype=np.float32).reshape(h, w) * 3.0
    tr = Affine(2.0, 0, 500000.0, 0, -2.0, 6100000.0)
    r = read_dem(write_geotiff(tmp_path / "c.tif", data, tr, UTM34S))
    x, y = _grid(h, w, tr)
    vals, ok = r.sample(x, y)
    assert ok.all() and np.array_equal(vals, data)
    # Top-left pixel centre is one half pixel in from the corner.
    assert r.pixel_to_map(0, 0) == (500001.0, 6099999.0)
    rr, cc = r.map_to_pixel(500001.0, 6099999.0)
    assert rr == 0.0 and cc == 0.0
    # Half way between two centres: the mean of the two.
    v, _ = r.sample(500002.0, 6099999.0)
    assert v == pytest.approx(0.5 * (data[0, 0] + data[0, 1]))


def test_rgb_and_alpha(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (3, 16, 24)).astype(np.uint8)
    alpha = np.full((16, 24), 255, np.uint8)
    alpha[:, :5] = 0
    tr = Affine(1.0, 0, 300000.0, 0, -1.0, 6200000.0)
    p = write_geotiff(
        tmp_path / "rgba.tif",
        np.concatenate([rgb, alpha[None]]),
        tr,
        UTM34S,
        colorinterp=("red", "green", "blue", "alpha"),
    )
    o = read_ortho(p)
    assert np.array_equal(o.valid, alpha > 0)
    exp = rgb.astype(np.float32).mean(axis=0)
    assert np.allclose(o.data[o.valid], exp[alpha > 0], atol=1e-4)
    assert o.bands is not None and np.array_equal(o.bands[:, o.valid], rgb[:, alpha > 0])
    # Grey + alpha.
    p3 = write_geotiff(tmp_path / "ga.tif", np.stack([rgb[0], alpha]), tr, UTM34S)
    g = read_ortho(p3)
    assert np.array_equal(g.valid, alpha > 0) and g.bands is None
    assert np.array_equal(g.data[g.valid], rgb[0][alpha > 0].astype(np.float32))
    # 4 bands without the alpha tag: band 4 is still taken as alpha.
    p2 = write_geotiff(tmp_path / "rgbx.tif", np.concatenate([rgb, alpha[None]]), tr, UTM34S)
    assert np.array_equal(read_ortho(p2).valid, alpha > 0)


@pytest.mark.parametrize("tag", ["alpha", "undefined"])
def test_rgbn_near_infrared_is_not_alpha(tmp_path: Path, tag: str) -> None:
    # An RGBN ortho (NAIP and most 4-band aerial orthos): band 4 holds near-infrared values,
    # tagged alpha by some writers. It is not a mask: every pixel is ground, grey from RGB.
    from georeg.geo.scene import _read

    rng = np.random.default_rng(2)
    rgbn = rng.integers(1, 256, (4, 64, 96)).astype(np.uint8)
    tr = Affine(1.0, 0, 300000.0, 0, -1.0, 6200000.0)
    p = write_geotiff(
        tmp_path / f"rgbn_{tag}.tif", rgbn, tr, UTM34S, colorinterp=("red", "green", "blue", tag)
    )
    grey = rgbn[:3].astype(np.float32).mean(axis=0)
    o = read_ortho(p)
    assert o.valid.all()
    assert np.allclose(o.data, grey, atol=1e-4)
    # The solve's windowed reader, decimated by 2: GDAL's block average of each band, which it
    # rounds to the band's integers (hence 0.5).
    r, k = _read(
        p,
        (300010.0, 6199950.0, 300080.0, 6199990.0),
        UTM34S,
        kind="ortho",
        nodata=None,
        max_resolution_m=2.0,
    )
    assert k == 2 and r.valid.all()
    col0, row0 = (int(round(v)) for v in ~tr * (r.transform.c, r.transform.f))
    h, w = r.shape
    blocks = grey[row0 : row0 + 2 * h, col0 : col0 + 2 * w].reshape(h, 2, w, 2).mean(axis=(1, 3))
    assert np.allclose(r.data, blocks, atol=0.5)


def test_nodata_and_internal_mask(tmp_path: Path) -> None:
    data = np.full((10, 12), 1000, np.uint16)
    data[2:4, 3:6] = 65535
    tr = Affine(1.0, 0, 300000.0, 0, -1.0, 6200000.0)
    o = read_ortho(write_geotiff(tmp_path / "n.tif", data, tr, UTM34S, nodata=65535))
    assert not o.valid[2:4, 3:6].any() and o.valid.sum() == 120 - 6
    # A GDAL per-dataset internal mask (no nodata value).
    p = tmp_path / "m.tif"
    with rasterio.Env(GDAL_TIFF_INTERNAL_MASK=True):
        with rasterio.open(
            p,
            "w",
            driver="GTiff",
            width=12,
            height=10,
            count=1,
            dtype="uint8",
            crs="EPSG:32734",
            transform=tr,
        ) as ds:
            ds.write(np.full((10, 12), 77, np.uint8), 1)
            m = np.full((10, 12), 255, np.uint8)
            m[5:, 8:] = 0
            ds.write_mask(m)
    o = read_ortho(p)
    assert np.array_equal(o.valid, m > 0)


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_ortho(tmp_path / "missing.tif")
    png = tmp_path / "x.png"
    cv2.imwrite(str(png), np.zeros((8, 8), np.uint8))
    with pytest.raises(InputError, match=r"x.png: the PNG file has no georeferencing.*x\.pgw"):
        read_ortho(png)
    txt = tmp_path / "t.tif"
    txt.write_text("hello")
    with pytest.raises(InputError, match="t.tif"):
        read_dem(txt)
    nocrs = tmp_path / "nocrs.tif"
    with rasterio.open(
        nocrs,
        "w",
        driver="GTiff",
        width=4,
        height=4,
        count=1,
        dtype="uint8",
        transform=Affine(1, 0, 10, 0, -1, 10),
    ) as ds:
        ds.write(np.zeros((1, 4, 4), np.uint8))
    with pytest.raises(InputError, match="nocrs.tif.*coordinate reference system"):
        read_ortho(nocrs)
    # Georeferenced by GCPs or RPCs only: GDAL gives neither a CRS nor a geotransform.
    from rasterio.control import GroundControlPoint
    from rasterio.rpc import RPC

    gcps = [GroundControlPoint(r, c, 330000.0 + c, 6230000.0 - r) for r in (0, 4) for c in (0, 4)]
    rpc = RPC(
        height_off=0, height_scale=1, lat_off=-34, lat_scale=0.01, long_off=21,
        long_scale=0.01, line_off=2, line_scale=2, samp_off=2, samp_scale=2,
        line_num_coeff=[0, 0, 1] + [0] * 17, line_den_coeff=[1] + [0] * 19,
        samp_num_coeff=[0, 1] + [0] * 18, samp_den_coeff=[1] + [0] * 19,
    )  # fmt: skip
    for name, georef, words in [
        ("gcp.tif", "gcps", "georeferenced by 4 ground control points only.*gdalwarp"),
        ("rpc.tif", "rpcs", "georeferenced by RPCs only.*gdalwarp .*-rpc"),
        ("both.tif", "both", "georeferenced by 4 ground control points and RPCs only.*-rpc"),
    ]:
        with rasterio.open(
            tmp_path / name, "w", driver="GTiff", width=4, height=4, count=1, dtype="uint8"
        ) as ds:
            ds.write(np.zeros((1, 4, 4), np.uint8))
            if georef in ("gcps", "both"):
                ds.gcps = (gcps, rasterio.crs.CRS.from_epsg(32734))
            if georef in ("rpcs", "both"):
                ds.rpcs = rpc
        for read in (read_ortho, read_dem):
            with pytest.raises(InputError, match=f"{name}: the GeoTIFF is {words}"):
                read(tmp_path / name)
    allnd = write_geotiff(
        tmp_path / "nd.tif", np.zeros((5, 5), np.int16), Affine(1, 0, 0, 0, -1, 0), UTM34S
    )
    with pytest.raises(InputError, match="nd.tif.*only nodata"):
        read_dem(allnd, nodata=0)


# ---------------------------------------------------------------------------------------------
# Formats other than GeoTIFF: VRT mosaics, JPEG 2000, ERDAS IMAGINE
# ---------------------------------------------------------------------------------------------
def _tiles(
    tmp_path: Path, data: np.ndarray, tr: Affine, colorinterp: tuple[str, ...] | None = None
) -> list[Path]:
    """``data`` ([bands,] rows, cols) cut into 2 x 2 GeoTIFF tiles (uneven halves)."""
    h, w = data.shape[-2:]
    tiles = []
    for i, (r0, r1, c0, c1) in enumerate(
        [
            (0, h // 2, 0, w // 3),
            (0, h // 2, w // 3, w),
            (h // 2, h, 0, w // 3),
            (h // 2, h, w // 3, w),
        ]
    ):
        t = tr @ Affine.translation(c0, r0)
        part = data[..., r0:r1, c0:c1]
        tiles.append(
            write_geotiff(tmp_path / f"tile{i}.tif", part, t, UTM34S, colorinterp=colorinterp)
        )
    return tiles


def _handwritten_vrt(path: Path, tiles: list[Path], shape: tuple[int, int], tr: Affine) -> Path:
    """A VRT as a user writes it by hand: SimpleSources, absolute tile paths, no nodata."""
    h, w = shape
    srcs = []
    for t in tiles:
        with rasterio.open(t) as ds:
            x_off = round((ds.transform.c - tr.c) / tr.a)
            y_off = round((ds.transform.f - tr.f) / tr.e)
            srcs.append(
                f"<SimpleSource><SourceFilename>{t}</SourceFilename><SourceBand>1</SourceBand>"
                f'<SrcRect xOff="0" yOff="0" xSize="{ds.width}" ySize="{ds.height}"/>'
                f'<DstRect xOff="{x_off}" yOff="{y_off}" xSize="{ds.width}" ySize="{ds.height}"/>'
                "</SimpleSource>"
            )
    path.write_text(
        f'<VRTDataset rasterXSize="{w}" rasterYSize="{h}">\n'
        f"  <SRS>EPSG:32734</SRS>\n"
        f"  <GeoTransform>{tr.c}, {tr.a}, 0, {tr.f}, 0, {tr.e}</GeoTransform>\n"
        f'  <VRTRasterBand dataType="Float32" band="1">{"".join(srcs)}</VRTRasterBand>\n'
        "</VRTDataset>\n"
    )
    return path


def test_vrt_mosaic_reads_like_the_raster_it_tiles(tmp_path: Path) -> None:
    from georeg.flight_ortho import write_mosaic_vrt

    rng = np.random.default_rng(3)
    data = (rng.random((41, 67)) * 250).astype(np.float32)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    whole = write_geotiff(tmp_path / "whole.tif", data, tr, UTM34S)
    tiles = _tiles(tmp_path, data, tr)
    mosaic = write_mosaic_vrt(tmp_path / "mosaic.vrt", tiles)  # as georeg flight writes it
    assert mosaic is not None
    hand = _handwritten_vrt(tmp_path / "hand.vrt", tiles, data.shape, tr)
    b = (330000.0 + 20.0, 6230000.0 - 60.0, 330000.0 + 100.0, 6230000.0 - 10.0)
    for vrt in (mosaic, hand):
        for read in (read_ortho, read_dem):
            ref, got = read(whole), read(vrt)
            assert np.array_equal(got.data, ref.data) and got.valid.all()
            assert got.transform == ref.transform and got.crs == ref.crs
            assert np.array_equal(read(vrt, bounds=b).data, read(whole, bounds=b).data)
        r = read_dem(vrt, dst_crs=3857)
        assert np.allclose(r.data[r.valid], read_dem(whole, dst_crs=3857).data[r.valid])


def test_vrt_with_a_missing_tile_names_it(tmp_path: Path) -> None:
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    data = np.ones((20, 30), np.float32)
    tiles = _tiles(tmp_path, data, tr)
    vrt = _handwritten_vrt(tmp_path / "hand.vrt", tiles, data.shape, tr)
    tiles[2].unlink()
    with pytest.raises(InputError, match=r"hand.vrt: the VRT's source .*tile2.tif does not exist"):
        read_ortho(vrt)


def test_vrt_over_zipped_tiles_reads_and_names_a_missing_one(tmp_path: Path) -> None:
    """A VRT whose sources are members of a ZIP (/vsizip/, gdalbuildvrt over zipped tiles)
    reads as the raster it tiles; it was refused as 'the VRT's source ... does not exist'
    (os.path knows no /vsizip/). A member that is not in the archive is still named."""
    import zipfile

    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    data = (np.arange(20 * 30).reshape(20, 30) % 97).astype(np.float32)
    whole = write_geotiff(tmp_path / "whole.tif", data, tr, UTM34S)
    tiles = _tiles(tmp_path, data, tr)
    archive = tmp_path / "tiles.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for t in tiles:
            zf.write(t, t.name)
    text = _handwritten_vrt(tmp_path / "plain.vrt", tiles, data.shape, tr).read_text()
    for t in tiles:
        text = text.replace(f">{t}<", f">/vsizip/{archive}/{t.name}<")
        t.unlink()
    vrt = tmp_path / "zip.vrt"
    vrt.write_text(text)
    assert np.array_equal(read_ortho(vrt).data, read_ortho(whole).data)
    bad = tmp_path / "bad.vrt"
    bad.write_text(text.replace(f"/{tiles[3].name}<", "/x.tif<"))
    with pytest.raises(InputError, match=r"bad.vrt: the VRT's source /vsizip/.*x.tif does not"):
        read_ortho(bad)


@pytest.mark.parametrize(
    "driver, ext, kind, creation",
    [
        ("JP2OpenJPEG", "jp2", "JPEG 2000 file", {"QUALITY": "100", "REVERSIBLE": "YES"}),
        ("HFA", "img", "ERDAS IMAGINE file", {}),
    ],
)
def test_jpeg2000_and_erdas_imagine_need_their_georeferencing(
    tmp_path: Path, driver: str, ext: str, kind: str, creation: dict[str, str]
) -> None:
    data = (np.arange(48 * 64).reshape(48, 64) % 251).astype(np.uint8)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    prof = dict(driver=driver, width=64, height=48, count=1, dtype="uint8", **creation)
    good = tmp_path / f"good.{ext}"
    with rasterio.open(good, "w", crs="EPSG:32734", transform=tr, **prof) as ds:
        ds.write(data, 1)
    o = read_ortho(good)
    assert o.transform == tr and o.crs == UTM34S and np.array_equal(o.data, data)
    assert np.array_equal(read_dem(good).data, data)
    nocrs = tmp_path / f"nocrs.{ext}"
    with pytest.warns(rasterio.errors.NotGeoreferencedWarning):
        with rasterio.open(nocrs, "w", **prof) as ds:
            ds.write(data, 1)
    with pytest.raises(InputError, match=f"nocrs.{ext}: the {kind} has no coordinate reference"):
        read_ortho(nocrs)
    ident = tmp_path / f"ident.{ext}"
    with pytest.warns(rasterio.errors.NotGeoreferencedWarning):
        with rasterio.open(ident, "w", crs="EPSG:32734", **prof) as ds:
            ds.write(data, 1)
    with pytest.raises(InputError, match=f"ident.{ext}: the {kind} has no georeferencing"):
        read_dem(ident)


def test_a_folder_or_pattern_of_tiles_reads_as_their_mosaic(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Tiles as delivered (a folder, a quoted glob pattern, a ZIP of them, a folder of ZIPs)
    read as the raster
    they were cut from, cell for cell, also in the solve's window; the sample photo solves on
    its ortho and DEM cut into tiles to the same pose as on the files. A folder used to be
    refused with the gdalbuildvrt that pip's GDAL does not install."""
    import zipfile

    from georeg.cli import main
    from georeg.geo.scene import _read

    rng = np.random.default_rng(3)
    z = (100.0 + 50.0 * rng.random((20, 30))).astype(np.float32)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    whole = write_geotiff(tmp_path / "whole.tif", z, tr, UTM34S)
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    cut = _tiles(tiles, z, tr)
    (tiles / "readme.txt").write_text("licence")  # not a raster: left out
    (tiles / "tile0.prj").write_text(UTM34S.to_wkt())  # a sidecar, which 'tiles/*' matches
    archive = tmp_path / "tiles.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for t in cut:
            zf.write(t, t.name)
    zipped = tmp_path / "zipped"  # a tile a ZIP, as NASA delivers SRTM's
    zipped.mkdir()
    for t in cut:
        with zipfile.ZipFile(zipped / f"{t.stem}.zip", "w") as zf:
            zf.write(t, t.name)
    bounds = (330010.0, 6230000.0 - 30.0, 330050.0, 6229990.0)
    ref = read_dem(whole)
    want, _ = _read(whole, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=2.0)
    for given in (tiles, str(tiles / "tile*.tif"), str(tiles / "*"), archive, zipped):
        got = read_dem(given)
        assert got.transform == ref.transform and np.array_equal(got.data, ref.data), given
        assert got.valid.all()
        win, _ = _read(given, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=2.0)
        assert win.transform == want.transform and np.array_equal(win.data, want.data)

    sample = Path(__file__).resolve().parents[2] / "sample_imagery"
    for name in ("ortho", "dem"):
        (tmp_path / name).mkdir()
        with rasterio.open(sample / f"{name}.tif") as ds:
            data = ds.read()
            colours = ("red", "green", "blue") if ds.count == 3 else None
            _tiles(tmp_path / name, data, ds.transform, colours)
    outs = []
    for ortho, dem, out in (
        (tmp_path / "ortho", str(tmp_path / "dem" / "*.tif"), tmp_path / "tiles.json"),
        (sample / "ortho.tif", sample / "dem.tif", tmp_path / "whole.json"),
    ):
        args = ["solve", str(sample / "nadir.jpg"), "--ortho", str(ortho), "--dem", str(dem)]
        args += ["--camera", str(sample / "camera.json"), "--approx"]
        args += [str(sample / "nadir.approx.json"), "--landmark-count", "40", "--quiet"]
        assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
        outs.append(json.loads(out.read_text()))
    a, b = (np.array([r["center"][k] for k in "xyz"]) for r in outs)
    # The tiles hold the files' pixels (the JPEG ortho decoded, then stored losslessly).
    assert np.abs(a - b).max() < 1e-3, (a, b)
    assert outs[0]["inputs"]["files"]["ortho"]["path"] == str(tmp_path / "ortho")
    # A flight takes them too (it checked that --ortho and --dem were files or folders).
    import shutil

    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("nadir.jpg", "nadir.approx.json"):
        shutil.copyfile(sample / name, photos / name)
    args = ["flight", str(photos), "--ortho", str(tmp_path / "ortho"), "--dem"]
    args += [str(tmp_path / "dem" / "*.tif"), "--camera", str(sample / "camera.json")]
    assert main([*args, "--out", str(tmp_path / "flight")]) == 0, capsys.readouterr().err
    assert "1 of 1 photos georegistered" in capsys.readouterr().out


def test_tiles_leave_what_none_covers_invalid_and_keep_data_under_nodata(tmp_path: Path) -> None:
    """A tile missing from the set: its cells are invalid, not heights of 0 (tiles without
    nodata: through the mosaic's mask). Tiles that overlap by a row (SRTM's) with nodata in
    the later one: the earlier one's heights stay under it."""
    z = np.arange(20 * 30, dtype=np.float32).reshape(20, 30) + 100.0
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    gap = tmp_path / "gap"
    gap.mkdir()
    cut = _tiles(gap, z, tr)
    cut[3].unlink()  # rows 10-19, columns 10-29
    got = read_dem(gap)
    assert got.data.shape == z.shape
    assert not got.valid[10:, 10:].any() and got.valid[:10].all() and got.valid[10:, :10].all()
    assert np.array_equal(got.data[:10], z[:10])

    srtm = tmp_path / "srtm"
    srtm.mkdir()
    a = z[:11].astype(np.int16)  # rows 0-10
    b = z[10:].astype(np.int16)  # rows 10-19: row 10 shared
    b[0, :5] = -32768  # a void in the shared row of the later tile
    write_geotiff(srtm / "a.tif", a, tr, UTM34S, nodata=-32768)
    write_geotiff(srtm / "b.tif", b, tr @ Affine.translation(0, 10), UTM34S, nodata=-32768)
    got = read_dem(srtm)
    assert got.valid.all() and np.array_equal(got.data, z.astype(np.int16).astype(np.float32))


def test_palette_tiles_read_as_their_colours(tmp_path: Path) -> None:
    """Palette tiles (scanned map sheets): the mosaic keeps the colour table, so the tiles
    read as the colours of their indexes, as the whole file does."""
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 4, (40, 60)).astype(np.uint8)
    cmap = {0: (0, 0, 0, 255), 1: (255, 0, 0, 255), 2: (0, 255, 0, 255), 3: (30, 60, 90, 255)}
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    prof = {"driver": "GTiff", "dtype": "uint8", "count": 1, "height": 40, "crs": "EPSG:32734"}
    prof["photometric"] = "palette"
    with rasterio.open(tmp_path / "whole.tif", "w", width=60, transform=tr, **prof) as ds:
        ds.write(idx, 1)
        ds.write_colormap(1, cmap)
    (tmp_path / "t").mkdir()
    for i, (c0, c1) in enumerate([(0, 25), (25, 60)]):
        t = tr @ Affine.translation(c0, 0)
        with rasterio.open(
            tmp_path / "t" / f"{i}.tif", "w", width=c1 - c0, transform=t, **prof
        ) as ds:
            ds.write(idx[:, c0:c1], 1)
            ds.write_colormap(1, cmap)
    a, b = read_ortho(tmp_path / "whole.tif"), read_ortho(tmp_path / "t")
    assert a.transform == b.transform and np.array_equal(a.data, b.data) and b.valid.all()


def test_tiles_off_one_grid_are_refused_naming_the_tile(tmp_path: Path) -> None:
    z = np.ones((10, 10), np.float32)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    cases = {
        "crs": (tr @ Affine.translation(10, 0), CRS.from_epsg(32733), {}, "is in EPSG:32733"),
        "pixel": (Affine(1.0, 0, 330020.0, 0, -1.0, 6230000.0), UTM34S, {}, "share a pixel size"),
        "grid": (tr @ Affine.translation(10.5, 0), UTM34S, {}, "0.5 pixels off the grid"),
        "nodata": (tr @ Affine.translation(10, 0), UTM34S, {"nodata": -9999}, "share a nodata"),
    }
    for name, (t2, crs, kw, words) in cases.items():
        d = tmp_path / name
        d.mkdir()
        write_geotiff(d / "a.tif", z, tr, UTM34S)
        write_geotiff(d / "b.tif", z, t2, crs, **kw)
        with pytest.raises(InputError, match=f"{name}: tile b.tif.*{words}"):
            read_dem(d)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="empty: a folder with no raster file in it"):
        read_dem(tmp_path / "empty")
    with pytest.raises(InputError, match=r"nomatch\*.tif: no file matches this pattern"):
        read_dem(tmp_path / "nomatch*.tif")


def test_files_on_the_same_ground_are_refused_as_bands_not_tiles(tmp_path: Path) -> None:
    """A folder of per-band files (Landsat's B2.TIF ... B5.TIF) is not a tile set: mosaicked,
    the last band would hide the others and be matched alone, silently."""
    rng = np.random.default_rng(3)
    tr = Affine(30.0, 0, 320000.0, 0, -30.0, 4140000.0)
    d = tmp_path / "bands"
    d.mkdir()
    for b in ("B2", "B3", "B4"):
        write_geotiff(
            d / f"scene_{b}.tif", rng.integers(0, 4000, (12, 12)).astype(np.uint16), tr, UTM34S
        )
    with pytest.raises(
        InputError,
        match=r"bands: scene_B2.tif and scene_B3.tif cover the same ground.*bands of one image",
    ):
        read_ortho(d)
    # Tiles side by side (sharing an edge) are still a mosaic.
    t = tmp_path / "tiles"
    t.mkdir()
    z = np.ones((12, 12), np.float32)
    write_geotiff(t / "a.tif", z, tr, UTM34S)
    write_geotiff(t / "b.tif", z, tr @ Affine.translation(12, 0), UTM34S)
    assert read_dem(t).data.shape == (12, 24)


def test_a_bmp_with_world_file_and_prj_reads_like_the_geotiff(tmp_path: Path) -> None:
    """Any raster GDAL reads with its georeferencing is a reference: a BMP with a world file
    (.bpw) and a .prj reads on the GeoTIFF's grid and CRS. It was refused as 'not a GeoTIFF
    or other supported raster (GDAL driver BMP)'. Without the .prj the error says how to
    give one; without the world file, that it is a picture with no georeferencing."""
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (8, 8)).astype(np.uint8)
    tr = Affine(1.0, 0, 330000.0, 0, -1.0, 6230000.0)
    tif = write_geotiff(tmp_path / "x.tif", img, tr, UTM34S)
    bmp = tmp_path / "x.bmp"
    cv2.imwrite(str(bmp), img)
    (tmp_path / "x.bpw").write_text("1\n0\n0\n-1\n330000.5\n6229999.5\n")  # a world file
    with pytest.raises(InputError, match=r"x.bmp: the BMP file has no coordinate.*x.prj.*gdal_tr"):
        read_ortho(bmp)
    (tmp_path / "x.prj").write_text(UTM34S.to_wkt("WKT1_ESRI"))
    a, b = read_ortho(bmp), read_ortho(tif)
    assert a.crs.equals(UTM34S) and a.transform == b.transform and np.array_equal(a.data, b.data)
    (tmp_path / "x.bpw").unlink()
    with pytest.raises(InputError, match="x.bmp: the BMP file has no georeferencing.*x.bpw"):
        read_ortho(bmp)


@pytest.mark.parametrize(
    ("driver", "name", "options"),
    [
        ("EHdr", "dem.bil", {}),  # USGS NED / GMTED, ArcGIS's 'BIL' export
        ("EHdr", "dem.flt", {}),
        ("XYZ", "dem.xyz", {}),  # LiDAR DEMs of national mapping agencies
        ("netCDF", "dem.nc", {}),
        ("SAGA", "dem.sdat", {}),
        ("GS7BG", "dem.grd", {}),
    ],
)
def test_dem_formats_gdal_reads_are_read_like_the_geotiff(
    tmp_path: Path, driver: str, name: str, options: dict[str, str]
) -> None:
    """DEMs as they are delivered in formats besides GeoTIFF (each written by GDAL from the
    GeoTIFF, its CRS beside it in the .prj or header the format keeps it in, or in a .prj
    alone for XYZ) read on the GeoTIFF's grid and heights, in the solve's window too. They
    were refused as 'not a GeoTIFF or other supported raster'."""
    from rasterio.shutil import copy as copy_raster

    from georeg.geo.scene import _read

    rng = np.random.default_rng(4)
    z = np.round(100.0 + rng.random((48, 64)) * 50.0).astype(np.float32)  # whole metres
    tr = Affine(30.0, 0, 330000.0, 0, -30.0, 6230010.0)
    tif = write_geotiff(tmp_path / "src.tif", z, tr, UTM34S)
    out = tmp_path / name
    copy_raster(tif, out, driver=driver, **options)
    for aux in tmp_path.glob("*.aux.xml"):  # only what the format itself keeps
        aux.unlink()
    stem = out.with_suffix(".prj")
    with rasterio.open(out) as ds:
        has_crs = ds.crs is not None
    if not has_crs:  # XYZ keeps no CRS: a .prj beside it gives it
        stem.write_text(UTM34S.to_wkt("WKT1_ESRI"))
    a, b = read_dem(out), read_dem(tif)
    assert a.crs.equals(UTM34S)
    assert np.allclose(a.transform, b.transform, atol=1e-6)
    assert np.array_equal(a.valid, b.valid) and np.allclose(a.data, b.data, atol=1e-3)
    bounds = (330000.0 + 60.0, 6230010.0 - 900.0, 330000.0 + 1200.0, 6230010.0 - 60.0)
    (d, _), (e, _) = (
        _read(f, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=30.0) for f in (out, tif)
    )
    assert d.data.shape == e.data.shape and np.allclose(d.data, e.data, atol=1e-3)


def test_a_file_of_several_rasters_names_them_and_one_is_read_by_its_gdal_name(
    tmp_path: Path,
) -> None:
    """A GeoPackage of two raster tables (a netCDF or HDF5 file of several grids is alike)
    opens as no raster: the error names its subdatasets, and one given by its GDAL name
    (GPKG:file:table) reads as the GeoTIFF it was made from. A GDAL name whose file does not
    exist is 'file not found', naming the file."""
    from rasterio.shutil import copy as copy_raster

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (1, 32, 40)).astype(np.uint8)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    tif = write_geotiff(tmp_path / "o.tif", img[0], tr, UTM34S)
    two = tmp_path / "two.gpkg"
    copy_raster(tif, two, driver="GPKG", RASTER_TABLE="y2010")
    copy_raster(tif, two, driver="GPKG", APPEND_SUBDATASET="YES", RASTER_TABLE="y2020")
    with pytest.raises(InputError) as e:
        read_ortho(two)
    msg = str(e.value)
    assert msg.startswith(f"{two}: the GeoPackage holds 2 rasters (subdatasets)")
    assert f"GPKG:{two}:" in msg and "Y2020" in msg.upper()
    name = next(n for n in msg.split(": ", 2)[2].split(", ") if n.upper().endswith("Y2020"))
    a, b = read_ortho(name), read_ortho(tif)
    assert a.transform == b.transform and a.crs.equals(UTM34S) and np.array_equal(a.data, b.data)
    gone = tmp_path / "gone.gpkg"
    with pytest.raises(InputError, match=f"GPKG:{gone}:t: file not found \\({gone}\\)"):
        read_ortho(f"GPKG:{gone}:t")


@pytest.mark.parametrize("ext", ["jpg", "png"])
def test_jpeg_or_png_with_world_file_and_prj_reads_like_the_geotiff(
    tmp_path: Path, ext: str
) -> None:
    """An ortho as a JPEG or PNG with a world file and a .prj (a portal's, Esri's 'JPEG with
    world file') reads on the grid and in the CRS of the GeoTIFF it was made from, and in
    the solve's window. Both were refused as 'not a GeoTIFF or other supported raster'."""
    from georeg.geo.scene import _read

    rng = np.random.default_rng(9)
    img = (rng.random((48, 64)) * 255).astype(np.uint8)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    tif = write_geotiff(tmp_path / "ortho.tif", img, tr, UTM34S)
    pic = tmp_path / f"ortho.{ext}"
    cv2.imwrite(str(pic), img, [cv2.IMWRITE_JPEG_QUALITY, 100] if ext == "jpg" else [])
    world = f"{ext[0]}{ext[-1]}w"
    (tmp_path / f"ortho.{world}").write_text("2.0\n0.0\n0.0\n-2.0\n330001.0\n6229999.0\n")
    with pytest.raises(InputError, match=f"ortho.{ext}: the .* file has no coordinate.*prj"):
        read_ortho(pic)
    (tmp_path / "ortho.prj").write_text(UTM34S.to_wkt("WKT1_ESRI"))
    a, b = read_ortho(pic), read_ortho(tif)
    assert a.transform == b.transform and a.crs.equals(UTM34S)
    assert np.allclose(a.data, b.data, atol=3.0 if ext == "jpg" else 0.0)
    bounds = (330000.0, 6230000.0 - 96.0, 330128.0, 6230000.0)
    d, _ = _read(pic, bounds, UTM34S, kind="ortho", nodata=None, max_resolution_m=4.0)
    e, _ = _read(tif, bounds, UTM34S, kind="ortho", nodata=None, max_resolution_m=4.0)
    assert d.data.shape == e.data.shape and np.allclose(d.data, e.data, atol=3.0)


def test_a_zip_of_one_raster_reads_as_that_raster(tmp_path: Path) -> None:
    """An ortho or DEM delivered as a ZIP archive (a portal's download) is read from inside
    it, on its grid, in the solve's window and the global search's grid; it was 'not
    recognized as being in a supported file format'. A ZIP of several rasters is their
    mosaic; one of none is refused; a URL is named as not a local file."""
    import zipfile

    from georeg.find_pose import _read_warped
    from georeg.geo.scene import _read

    rng = np.random.default_rng(8)
    z = (100.0 + rng.random((40, 60)) * 50.0).astype(np.float32)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    tif = write_geotiff(tmp_path / "dem.tif", z, tr, UTM34S)
    one = tmp_path / "one.zip"
    with zipfile.ZipFile(one, "w") as zf:
        zf.write(tif, "folder/dem.tif")
        zf.writestr("folder/readme.txt", "licence")
        zf.writestr("__MACOSX/folder/._dem.tif", "AppleDouble")  # zipped on a Mac
    a, b = read_dem(one), read_dem(tif)
    assert a.transform == b.transform and np.array_equal(a.data, b.data)
    bounds = (330000.0, 6230000.0 - 80.0, 330120.0, 6230000.0)
    (d, _), (e, _) = (
        _read(f, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=2.0) for f in (one, tif)
    )
    assert np.array_equal(d.data, e.data)
    assert np.array_equal(
        _read_warped(one, UTM34S, bounds, 4.0, 1), _read_warped(tif, UTM34S, bounds, 4.0, 1)
    )
    east = write_geotiff(tmp_path / "east.tif", z + 1.0, tr @ Affine.translation(60, 0), UTM34S)
    two = tmp_path / "two.zip"
    with zipfile.ZipFile(two, "w") as zf:
        zf.write(tif, "a.tif")
        zf.write(east, "b.TIF")
    # Two rasters: tiles, read as their mosaic (side by side).
    m = read_dem(two)
    assert m.transform == b.transform and m.data.shape == (40, 120)
    assert np.array_equal(m.data[:, :60], b.data) and np.array_equal(m.data[:, 60:], z + 1.0)
    same = tmp_path / "same.zip"
    with zipfile.ZipFile(same, "w") as zf:
        zf.write(tif, "a.tif")
        zf.write(tif, "b.TIF")
    with pytest.raises(InputError, match="same.zip: a.tif and b.TIF cover the same ground"):
        read_dem(same)
    none = tmp_path / "none.zip"
    with zipfile.ZipFile(none, "w") as zf:
        zf.writestr("readme.txt", "licence")
    with pytest.raises(InputError, match="none.zip: a ZIP archive with no raster"):
        read_ortho(none)
    with pytest.raises(InputError, match="https://example.com/o.tif: not a local file"):
        read_ortho("https://example.com/o.tif")


def test_geopackage_ortho_and_ascii_grid_dem_read_like_the_geotiff(tmp_path: Path) -> None:
    """QGIS's GeoPackage raster (PNG tiles) as the ortho, an ESRI ASCII grid with its .prj and
    a NODATA_value (LiDAR DEM tiles) as the DEM: each reads as the GeoTIFF it was made from,
    on its grid and in the solve's window. Both were refused as 'not a GeoTIFF or other
    supported raster'. An ASCII grid without its .prj has no CRS, which the error says."""
    from rasterio.shutil import copy as copy_raster

    from georeg.geo.scene import _read

    rng = np.random.default_rng(7)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    img = rng.integers(0, 256, (3, 48, 64)).astype(np.uint8)
    tif = tmp_path / "ortho.tif"
    prof = dict(driver="GTiff", width=64, height=48, crs="EPSG:32734", transform=tr)
    with rasterio.open(tif, "w", count=3, dtype="uint8", photometric="rgb", **prof) as ds:
        ds.write(img)
    gpkg = tmp_path / "ortho.gpkg"
    copy_raster(tif, gpkg, driver="GPKG", TILE_FORMAT="PNG")
    a, b = read_ortho(gpkg), read_ortho(tif)
    assert a.transform == b.transform and a.crs == b.crs and np.array_equal(a.data, b.data)
    z = (100.0 + rng.random((48, 64)) * 50.0).astype(np.float32)
    z[:2, :2] = -9999.0
    dem_tif = write_geotiff(tmp_path / "dem.tif", z, tr, UTM34S, nodata=-9999.0)
    asc = tmp_path / "dem.asc"
    copy_raster(dem_tif, asc, driver="AAIGrid")
    assert (tmp_path / "dem.prj").is_file()
    a, b = read_dem(asc), read_dem(dem_tif)
    assert a.transform == b.transform and a.crs.equals(b.crs)
    assert np.array_equal(a.valid, b.valid) and np.allclose(a.data[a.valid], b.data[b.valid])
    bounds = (330000.0, 6230000.0 - 96.0, 330128.0, 6230000.0)
    (d, _), (e, _) = (
        _read(f, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=2.0)
        for f in (asc, dem_tif)
    )
    assert np.array_equal(d.valid, e.valid) and np.allclose(d.data[d.valid], e.data[e.valid])
    (tmp_path / "dem.prj").unlink()
    (tmp_path / "dem.asc.aux.xml").unlink(missing_ok=True)
    with pytest.raises(InputError, match="dem.asc: the ESRI ASCII grid has no coordinate.*.prj"):
        read_dem(asc)


def test_tiff_with_world_file_and_prj_reads_like_the_geotiff(tmp_path: Path) -> None:
    """A plain TIFF + .tfw world file + ESRI .prj (ArcGIS's hand-over) reads as the GeoTIFF of
    the same grid, CRS and nodata does: on its grid, in the solve's window and the global
    search's grid and frame. GDAL reads the .tfw but not the .prj: it was refused as 'has no
    coordinate reference system'. Without the .prj, the error says how to give one; a .prj
    that is not a CRS is named."""
    from georeg.find_pose import _read_warped, search_frame
    from georeg.geo.scene import _read

    rng = np.random.default_rng(6)
    img = rng.integers(1, 65535, (1, 40, 60)).astype(np.uint16)
    img[0, :3, :3] = 0  # nodata
    tr = Affine(1.0, 0, 330000.0, 0, -1.0, 6230000.0)
    prof = dict(driver="GTiff", width=60, height=40, count=1, dtype="uint16", nodata=0)
    geo = tmp_path / "geo.tif"
    with rasterio.open(geo, "w", crs="EPSG:32734", transform=tr, **prof) as ds:
        ds.write(img)
    plain = tmp_path / "plain.tif"
    with pytest.warns(rasterio.errors.NotGeoreferencedWarning):
        with rasterio.open(plain, "w", **prof) as ds:
            ds.write(img)
    # The world file's origin is the centre of the top-left pixel.
    (tmp_path / "plain.tfw").write_text("1.0\n0.0\n0.0\n-1.0\n330000.5\n6229999.5\n")
    with pytest.raises(InputError, match="plain.tif: the GeoTIFF has no coordinate.*gdal_edit"):
        read_ortho(plain)
    (tmp_path / "plain.prj").write_text("not a crs")
    with pytest.raises(InputError, match="plain.prj: not a CRS"):
        read_ortho(plain)
    # As a Windows tool may write it: with a byte-order mark.
    (tmp_path / "plain.prj").write_text(UTM34S.to_wkt("WKT1_ESRI"), encoding="utf-8-sig")
    a, b = read_ortho(plain), read_ortho(geo)
    assert a.crs.equals(UTM34S) and a.transform == b.transform
    assert np.array_equal(a.valid, b.valid) and np.array_equal(a.data, b.data)
    assert not a.valid[0, 0]
    bounds = (330000.0, 6230000.0 - 40.0, 330060.0, 6230000.0)
    (d, k), (e, _) = (
        _read(f, bounds, UTM34S, kind="ortho", nodata=None, max_resolution_m=2.0)
        for f in (plain, geo)
    )
    assert k == 2 and np.array_equal(d.valid, e.valid) and np.array_equal(d.data, e.data)
    assert search_frame(plain)[1] == search_frame(geo)[1]
    gp, gg = (_read_warped(f, UTM34S, bounds, 4.0, 1) for f in (plain, geo))
    assert np.array_equal(gp, gg, equal_nan=True)


# ---------------------------------------------------------------------------------------------
# South-up rasters (positive y pixel size)
# ---------------------------------------------------------------------------------------------
def test_south_up_dem_reads_like_north_up(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    z = (1000.0 + rng.random((30, 40)) * 50).astype(np.float32)
    tr = Affine(5.0, 0, 330000.0, 0, -5.0, 6230000.0)
    north = write_geotiff(tmp_path / "north.tif", z, tr, UTM34S)
    south_tr = Affine(5.0, 0, 330000.0, 0, 5.0, 6230000.0 - 5.0 * 30)
    south = write_geotiff(tmp_path / "south.tif", z[::-1], south_tr, UTM34S)
    n, s = read_dem(north), read_dem(south)
    assert s.transform == south_tr and s.bounds == n.bounds
    x = 330000.0 + rng.random(200) * 200.0
    y = 6230000.0 - rng.random(200) * 150.0
    assert np.allclose(s.sample(x, y)[0], n.sample(x, y)[0], equal_nan=True)
    # A window (bounds) on the file's own grid, and a reprojection into another CRS.
    b = (330000.0 + 20.0, 6230000.0 - 60.0, 330000.0 + 100.0, 6230000.0 - 10.0)
    sb, nb = read_dem(south, bounds=b), read_dem(north, bounds=b)
    assert sb.bounds == nb.bounds == b and np.array_equal(sb.data[::-1], nb.data)
    sr, nr = read_dem(south, dst_crs=3857), read_dem(north, dst_crs=3857)
    assert sr.transform == nr.transform and np.array_equal(sr.valid, nr.valid)
    assert np.allclose(sr.data[sr.valid], nr.data[nr.valid], atol=1e-3)
    sd = read_dem(south, dst_crs=32733, resolution=10.0, decimate=2)
    nd = read_dem(north, dst_crs=32733, resolution=10.0, decimate=2)
    assert np.allclose(sd.data[sd.valid], nd.data[sd.valid], atol=1e-3)
    assert read_dem(south, decimate=2).bounds == read_dem(north, decimate=2).bounds


def test_palette_ortho_reads_as_its_colours(tmp_path: Path) -> None:
    """A one-band palette (colour-table) ortho reads as the colours of its table, by hand here
    and as the same image written as RGB reads: on its grid, reprojected, in the solve's
    window (decimated: colours averaged, not indexes) and the global search's grid. The
    nodata index is not valid. Before, the indexes were read as grey levels."""
    from georeg.find_pose import _read_warped
    from georeg.geo.scene import _read

    rng = np.random.default_rng(4)
    table = rng.integers(0, 256, (256, 3))
    index = rng.integers(0, 256, (40, 60)).astype(np.uint8)
    index[index == 7] = 8
    index[:2, :2] = 7  # nodata
    tr = Affine(1.0, 0, 330000.0, 0, -1.0, 6230000.0)
    prof = dict(driver="GTiff", width=60, height=40, crs="EPSG:32734", transform=tr)
    pal = tmp_path / "pal.tif"
    with rasterio.open(pal, "w", count=1, dtype="uint8", nodata=7, **prof) as ds:
        ds.write(index, 1)
        ds.write_colormap(1, {i: (*map(int, table[i]), 255) for i in range(256)})
    rgb_arr = np.moveaxis(table[index], -1, 0).astype(np.uint8)
    rgb = tmp_path / "rgb.tif"
    with rasterio.open(rgb, "w", count=3, dtype="uint8", photometric="rgb", **prof) as ds:
        ds.write(rgb_arr)
    grey = rgb_arr.astype(np.float32).mean(axis=0)
    ok = index != 7
    r = read_ortho(pal)
    assert r.bands is not None and np.array_equal(r.bands[:, ok], rgb_arr[:, ok])
    assert np.array_equal(r.valid, ok) and np.allclose(r.data[ok], grey[ok], atol=1e-4)
    a, b = read_ortho(pal, dst_crs=3857), read_ortho(rgb, dst_crs=3857)
    both = a.valid & b.valid
    both[:5, :5] = False  # next to the nodata corner the RGB file lacks
    assert both.sum() > 0.9 * b.valid.sum() and np.allclose(a.data[both], b.data[both], atol=1e-3)
    bounds = (330000.0, 6230000.0 - 40.0, 330060.0, 6230000.0)
    d, k = _read(pal, bounds, UTM34S, kind="ortho", nodata=None, max_resolution_m=2.0)
    assert k == 2
    blocks = grey.reshape(20, 2, 30, 2).mean(axis=(1, 3))
    assert not d.valid[0, 0] and np.allclose(d.data[d.valid], blocks[d.valid], atol=1e-3)
    box = (330000.0, 6230000.0 - 40.0, 330060.0, 6230000.0)
    gp, gr = _read_warped(pal, UTM34S, box, 4.0, 3), _read_warped(rgb, UTM34S, box, 4.0, 3)
    assert gp.shape == gr.shape == (3, 10, 15)
    assert np.allclose(gp[:, 1:, 1:], gr[:, 1:, 1:], atol=0.5)


def test_min_is_white_ortho_reads_as_shown(tmp_path: Path) -> None:
    """A grey ortho whose TIFF says MinIsWhite (0 is white) reads as viewers show it, 255 -
    stored, in every reader, as the same image stored MinIsBlack does: on its grid,
    reprojected, the solve's window (decimated) and the global search's grid. Before, GDAL's
    stored negative was matched (correlation -1: 'no part of the photo matched')."""
    from georeg.find_pose import _read_warped
    from georeg.geo.scene import _read

    rng = np.random.default_rng(5)
    grey = rng.integers(0, 256, (40, 60)).astype(np.uint8)
    tr = Affine(1.0, 0, 330000.0, 0, -1.0, 6230000.0)
    prof = dict(driver="GTiff", width=60, height=40, count=1, dtype="uint8", crs="EPSG:32734")
    white, black = tmp_path / "white.tif", tmp_path / "black.tif"
    with rasterio.open(white, "w", transform=tr, photometric="miniswhite", **prof) as ds:
        ds.write(255 - grey, 1)
    with rasterio.open(black, "w", transform=tr, **prof) as ds:
        ds.write(grey, 1)
    a, b = read_ortho(white), read_ortho(black)
    assert np.array_equal(a.data, grey.astype(np.float32)) and np.array_equal(a.valid, b.valid)
    a, b = read_ortho(white, dst_crs=3857), read_ortho(black, dst_crs=3857)
    assert np.array_equal(a.valid, b.valid) and np.allclose(a.data, b.data, atol=1e-3)
    bounds = (330000.0, 6230000.0 - 40.0, 330060.0, 6230000.0)
    (d, k), (e, _) = (
        _read(f, bounds, UTM34S, kind="ortho", nodata=None, max_resolution_m=2.0)
        for f in (white, black)
    )
    assert k == 2 and np.allclose(d.data, e.data, atol=1e-3)
    gw, gb = (_read_warped(f, UTM34S, bounds, 4.0, 1) for f in (white, black))
    # GDAL averages the stored bytes to a byte: the negative's mean rounds the other way.
    assert np.allclose(gw, gb, atol=1.0, equal_nan=True)


def test_dem_scale_and_offset_tags_give_heights(tmp_path: Path) -> None:
    """A DEM stored as int16 quarter metres above 500 m (scale 0.25, offset 500: GDAL's
    ``stored * scale + offset``) reads as its heights in every reader: on its grid, decimated,
    reprojected, the solve's window (decimated too) and the global search's warped grid.
    Before, the stored numbers were taken as metres (-1300 m for 175 m)."""
    from georeg.find_pose import _read_warped
    from georeg.geo.scene import _read, open_heights

    rng = np.random.default_rng(3)
    z = (100.0 + 0.25 * np.round(rng.random((40, 60)) * 800)).astype(np.float32)  # 100-300 m
    stored = np.round((z - 500.0) / 0.25).astype(np.int16)
    stored[:4, :4] = -32768  # nodata, in stored units
    z[:4, :4] = np.nan
    tr = Affine(5.0, 0, 330000.0, 0, -5.0, 6230000.0)
    p = write_geotiff(tmp_path / "dem.tif", stored, tr, UTM34S, nodata=-32768)
    with rasterio.open(p, "r+") as ds:
        ds.scales, ds.offsets = (0.25,), (500.0,)
    full = read_dem(p)
    assert np.array_equal(full.valid, np.isfinite(z))
    assert np.array_equal(full.data[full.valid], z[np.isfinite(z)])
    blocks = z.reshape(20, 2, 30, 2).mean(axis=(1, 3))
    dec = read_dem(p, decimate=2)
    assert np.allclose(dec.data[dec.valid], blocks[np.isfinite(blocks)], atol=1e-3)
    warped = read_dem(p, dst_crs=3857)
    assert 99.0 < warped.data[warped.valid].min() and warped.data[warped.valid].max() < 301.0
    bounds = (330000.0, 6230000.0 - 200.0, 330300.0, 6230000.0)
    r, k = _read(p, bounds, UTM34S, kind="dem", nodata=None, max_resolution_m=10.0)
    # GDAL's average of int16 cells is rounded to a stored unit (a quarter metre here).
    assert k == 2 and np.allclose(r.data[r.valid], blocks[np.isfinite(blocks)], atol=0.126)
    x, y = _grid(40, 60, tr)
    ok = np.isfinite(z)
    h, hv = open_heights(p, UTM34S, bounds).sample(x[ok], y[ok])
    assert hv.all() and np.allclose(h, z[ok], atol=1e-3)
    g = _read_warped(p, UTM34S, (330020.0, 6229800.0, 330300.0, 6229980.0), 10.0, 1)[0]
    assert 99.0 < np.nanmin(g) and np.nanmax(g) < 301.0


# ---------------------------------------------------------------------------------------------
# Reprojection
# ---------------------------------------------------------------------------------------------
def test_reprojection_4326_to_utm_preserves_positions(tmp_path: Path) -> None:
    # A geographic raster (2.5e-5 deg pixels, like the NGI orthos) whose value is a linear
    # function of lon/lat: bilinear resampling reproduces it exactly, so any error is position.
    lon0, lat0, d = 20.50, -33.97, 2.5e-5
    h, w = 240, 200
    tr = Affine(d, 0, lon0, 0, -d, lat0)
    lon, lat = _grid(h, w, tr)
    a, b = 4.0e5, 3.0e5  # value units per degree (~0.1 per 2.5e-5 deg pixel... per metre ~3.6)
    val = (a * (lon - lon0) + b * (lat - lat0 + h * d)).astype(np.float32)
    p = write_geotiff(tmp_path / "geo.tif", val, tr, 4326)
    r = read_dem(p, dst_crs=32734, resolution=1.0)
    assert r.crs.to_epsg() == 32734 and r.resolution == (1.0, 1.0)
    rows, cols = np.mgrid[5 : r.shape[0] - 5 : 7, 5 : r.shape[1] - 5 : 7]
    rows, cols = rows.ravel(), cols.ravel()
    keep = r.valid[rows, cols]
    rows, cols = rows[keep], cols[keep]
    assert rows.size > 200
    x, y = r.pixel_to_map(rows, cols)
    lo, la = transform_points(32734, 4326, x, y)
    expected = a * (lo - lon0) + b * (la - lat0 + h * d)
    # One metre is ~1.1e-5 deg of longitude here; the value changes ~4.3/m east, ~2.7/m north.
    err_m = np.abs(r.data[rows, cols] - expected) / np.hypot(a * 1.08e-5, b * 9.0e-6)
    assert np.median(err_m) < 0.05 and err_m.max() < 0.2
    # Known points: a lon/lat maps to the UTM position where the sample equals its value.
    for plon, plat in [(20.5012, -33.9712), (20.5031, -33.9745)]:
        px, py = transform_points(4326, 32734, [plon], [plat])
        v, ok = r.sample(px, py)
        assert ok[0]
        assert v[0] == pytest.approx(a * (plon - lon0) + b * (plat - lat0 + h * d), abs=0.5)


def test_reprojection_with_bounds_and_nodata_propagation(tmp_path: Path) -> None:
    # SRTM-like int16 DEM with a 0 border fill and no nodata tag, in UTM 33S.
    z = np.full((60, 80), 300, np.int16)
    z[:, :10] = 0
    tr = Affine(90.0, 0, 969000.0, 0, -90.0, 6250000.0)
    p = write_geotiff(tmp_path / "srtm.tif", z, tr, 32733)
    raw = read_dem(p)
    assert raw.valid.all()  # without the override, 0 is a height
    dem = read_dem(p, nodata=0)
    assert not dem.valid[:, :10].any() and dem.valid[:, 10:].all()
    # Reprojected into UTM 34S: cells fed by fill are invalid, the rest read 300.
    r = read_dem(p, dst_crs=32734, resolution=30.0, nodata=0)
    assert r.valid.any() and (~r.valid).any()
    assert np.allclose(r.data[r.valid], 300.0, atol=1e-3)
    # Bounds crop (same CRS, no resampling): exactly the covering cells.
    b = (969000.0 + 900.0, 6250000.0 - 1800.0, 969000.0 + 1800.0, 6250000.0 - 900.0)
    c = read_dem(p, bounds=b, nodata=0)
    assert c.shape == (10, 10) and c.bounds == b and c.valid.all()


# ---------------------------------------------------------------------------------------------
# Ray / DEM intersection
# ---------------------------------------------------------------------------------------------
def _plane_dem(a: float, b: float, c: float, res: float = 5.0, n: int = 200) -> Raster:
    tr = Affine(res, 0, 1000.0, 0, -res, 2000.0)
    x, y = _grid(n, n, tr)
    z = (c + a * (x - 1000.0) + b * (y - 1000.0)).astype(np.float32)
    return Raster(z, np.ones_like(z, bool), tr, UTM34S)


@pytest.mark.parametrize("a, b", [(0.0, 0.0), (0.3, -0.2), (-0.8, 0.5)])
def test_ray_plane_analytic(a: float, b: float) -> None:
    c = 100.0
    dem = _plane_dem(a, b, c)
    rng = np.random.default_rng(2)
    n = 4000
    O = np.column_stack(
        [rng.uniform(1300, 1700, n), rng.uniform(1300, 1700, n), rng.uniform(900, 1500, n)]
    )
    D = np.column_stack([rng.normal(0, 0.4, n), rng.normal(0, 0.4, n), -np.ones(n)])
    P, ok = ray_dem_intersection(dem, O, D)
    # Analytic: O + t D on z = c + a (x - 1000) + b (y - 1000).
    num = c + a * (O[:, 0] - 1000) + b * (O[:, 1] - 1000) - O[:, 2]
    t = num / (D[:, 2] - a * D[:, 0] - b * D[:, 1])
    Pe = O + t[:, None] * D
    inside = (Pe[:, 0] > 1002.5) & (Pe[:, 0] < 1997.5) & (Pe[:, 1] > 1002.5) & (Pe[:, 1] < 1997.5)
    assert np.array_equal(ok, inside)
    assert np.abs(P[ok] - Pe[ok]).max() < 1e-3
    assert np.isnan(P[~ok]).all()


def test_ray_first_hit_on_ridge_and_misses() -> None:
    # Tent ridge z = max(0, 100 - |x - 1500|), apex on a cell centre: bilinear is exact.
    res = 5.0
    tr = Affine(res, 0, 1000.0 - 2.5, 0, -res, 2000.0 + 2.5)
    x, y = _grid(201, 201, tr)
    z = np.maximum(0.0, 100.0 - np.abs(x - 1500.0)).astype(np.float32)
    dem = Raster(z, np.ones_like(z, bool), tr, UTM34S)
    # A ray descending gently toward +x from x = 1100, z = 80: hits the ridge's west flank
    # where 80 - 0.05 s = 100 - (1500 - (1100 + s))  =>  s = 380 / 1.05.
    O = np.array([[1100.0, 1500.0, 80.0]])
    D = np.array([[1.0, 0.0, -0.05]])
    P, ok = ray_dem_intersection(dem, O, D)
    s = 380.0 / 1.05
    assert ok[0] and np.allclose(P[0], [1100.0 + s, 1500.0, 80.0 - 0.05 * s], atol=1e-4)
    # Misses: pointing up, leaving the DEM, starting under ground, zero direction.
    O = np.array(
        [
            [1500.0, 1500.0, 500.0],
            [1100.0, 1500.0, 500.0],
            [1500.0, 1500.0, 50.0],
            [1500.0, 1500.0, 500.0],
        ]
    )
    D = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, -0.01], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    _, ok = ray_dem_intersection(dem, O, D)
    assert not ok.any()
    # Distance form agrees with the point form.
    t, ok = ray_dem_distance(dem, [[1500.0, 1500.0, 500.0]], [[0.0, 0.0, -2.0]])
    assert ok[0] and t[0] == pytest.approx(400.0, abs=1e-5)


def test_ray_nodata() -> None:
    dem = _plane_dem(0.0, 0.0, 100.0)
    dem.valid[90:110, 90:110] = False
    O = np.array([[1500.0, 1500.0, 1000.0], [1200.0, 1200.0, 1000.0]])
    D = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    P, ok = ray_dem_intersection(dem, O, D)
    assert not ok[0] and ok[1] and P[1, 2] == pytest.approx(100.0)


@pytest.mark.shared_data
@pytest.mark.skipif(not SHARED.exists(), reason="shared data absent")
def test_shared_ngi_ortho_and_srtm_into_utm() -> None:
    base = SHARED / "swellendam_ngi_ortho_srtm"
    o = read_ortho(base / "3320D_2010_315_RGB_LATLNG.tif", dst_crs=32734)
    assert o.crs.to_epsg() == 32734 and o.bands is not None and o.valid.mean() > 0.9
    # ~2.3-2.8 m pixels on the ground; GDAL picks a square size in between.
    assert 1.5 < o.resolution[0] < 3.0
    dem = read_dem(base / "srtm_41_19.tif", dst_crs=32734, nodata=0, bounds=o.bounds)
    assert dem.valid.all()
    # SOURCE.md: SRTM heights inside the 3320D footprint are 189..1074 m.
    assert 150 < float(dem.data.min()) and float(dem.data.max()) < 1100


def test_ray_first_hit_on_rough_terrain_matches_dense_stepping() -> None:
    # Rough random relief (hills that hide each other) under grazing and steep rays: the
    # march's range is checked against the first crossing found by stepping every ray at
    # 1 cm against the exact bilinear surface (numpy, no march).
    res = 5.0
    tr = Affine(res, 0, 1000.0, 0, -res, 2000.0)
    rng = np.random.default_rng(7)
    z = np.cumsum(np.cumsum(rng.normal(0, 1.0, (200, 200)), 0), 1)
    z = (60.0 * (z - z.min()) / (z.max() - z.min())).astype(np.float32)
    dem = Raster(z, np.ones_like(z, bool), tr, UTM34S)
    n = 300
    O = np.column_stack(
        [rng.uniform(1200, 1800, n), rng.uniform(1200, 1800, n), rng.uniform(70, 400, n)]
    )
    az = rng.uniform(0, 2 * np.pi, n)
    dip = rng.uniform(0.02, 1.5, n)  # 1 to 86 degrees below the horizon
    D = np.column_stack([np.cos(az) * np.cos(dip), np.sin(az) * np.cos(dip), -np.sin(dip)])
    t, ok = ray_dem_distance(dem, O, D)

    zz64 = z.astype(np.float64)
    steps = np.arange(0.0, 3000.0, 0.01)
    expected = np.full(n, np.nan)
    for i in range(n):
        P = O[i] + steps[:, None] * D[i]
        col = (P[:, 0] - 1000.0) / res - 0.5
        row = (2000.0 - P[:, 1]) / res - 0.5
        inside = (col >= 0) & (row >= 0) & (col <= 199) & (row <= 199)
        c0 = np.clip(np.floor(col).astype(int), 0, 198)
        r0 = np.clip(np.floor(row).astype(int), 0, 198)
        fc, fr = col - c0, row - r0
        top = zz64[r0, c0] * (1 - fc) + zz64[r0, c0 + 1] * fc
        bot = zz64[r0 + 1, c0] * (1 - fc) + zz64[r0 + 1, c0 + 1] * fc
        f = np.where(inside, P[:, 2] - (top * (1 - fr) + bot * fr), np.nan)
        # The first step at or under the surface, reached from above without leaving the DEM.
        under = np.flatnonzero(inside & (f <= 0))
        if under.size == 0:
            continue
        k = under[0]
        entered = np.flatnonzero(inside[:k])
        if k > 0 and entered.size and np.all(inside[entered[0] : k]) and f[k - 1] > 0:
            expected[i] = steps[k - 1]
    hit = np.isfinite(expected)
    assert hit.sum() > 150 and (~hit).sum() > 20  # hits, and rays that leave the DEM
    assert np.array_equal(ok, hit)
    # The dense search brackets the root within its 1 cm step.
    assert np.all((t[hit] >= expected[hit] - 1e-6) & (t[hit] <= expected[hit] + 0.01 + 1e-6))


@pytest.mark.parametrize(
    "dist",
    [
        None,
        {"k1": -0.26, "k2": 0.11, "k3": -0.02, "p1": 0.0012, "p2": -0.0009},  # wide drone lens
        {"k1": 0.05, "k2": -0.01, "k3": 0.0, "p1": 0.0, "p2": 0.0},
    ],
)
def test_compiled_pixel_rays_agree_with_camera_bearings(dist: dict[str, float] | None) -> None:
    # The compiled path (many pixels: rendering's chips) and Camera.bearings (few pixels) are
    # two transcriptions of one Newton undistortion: they agree to rounding over the frame.
    from georeg.camera import Camera, Pose

    cam = Camera((1180.0, 1178.0), (690.2, 452.7), (1368, 912), dist)
    pose = Pose.from_heading_pitch_roll([0.0, 0.0, 100.0], 37.0, 28.0, -3.0)
    u, v = np.meshgrid(np.linspace(-0.5, 1367.5, 120), np.linspace(-0.5, 911.5, 80))
    uv = np.column_stack([u.ravel(), v.ravel()])
    assert len(uv) >= 4096  # the compiled path
    d = pixel_rays(pose, cam, uv)
    ref = cam.bearings(uv) @ pose.R
    assert np.abs(d - ref).max() < 1e-13
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-14)
    # Re-projected through the camera, the rays give back their pixels.
    back = cam.pixels(d @ pose.R.T[:, :2] / (d @ pose.R.T[:, 2:3]))
    assert np.abs(back - uv).max() < 1e-8


@pytest.mark.parametrize(("ext", "name"), [("ecw", "ECW"), ("sid", "MrSID")])
def test_an_ecw_or_mrsid_ortho_without_its_driver_says_so(
    tmp_path: Path, ext: str, name: str
) -> None:
    """ECW and MrSID orthos (common national deliveries) need a vendor SDK that pip's GDAL
    lacks: the error names the format and how to convert it, not 'not recognized as being in
    a supported file format'."""
    from georeg.geo.raster import _gdal_drivers

    if name in _gdal_drivers():
        pytest.skip(f"this GDAL has the {name} driver")
    p = tmp_path / f"ortho.{ext}"
    p.write_bytes(bytes(range(256)) * 8)  # not a format GDAL has
    with pytest.raises(InputError, match=f"ortho.{ext}: an {name} file, .*no {name} driver.*COG"):
        read_ortho(p)


def test_a_mosaic_is_georeferenced_tile_by_tile(tmp_path: Path) -> None:
    """The reference error's common rotation and scale are sized over the region georeferenced
    as a whole (``ReferenceAccuracy.extent_radius_m``): a single raster's whole extent, but
    one tile of a mosaic (a folder of tiles, a hand-written .vrt), whose tiles may have been
    georeferenced apart."""
    from georeg.geo.mosaic import source_size_px
    from georeg.geo.scene import extent_radius_m

    data = np.zeros((40, 60), np.float32)
    tr = Affine(2.0, 0, 330000.0, 0, -2.0, 6230000.0)
    whole = write_geotiff(tmp_path / "whole.tif", data, tr, UTM34S)
    folder = tmp_path / "tiles"
    folder.mkdir()
    tiles = _tiles(folder, data, tr)  # two 20 x 20 and two 40 x 20 px (width x height)
    hand = _handwritten_vrt(tmp_path / "hand.vrt", tiles, data.shape, tr)
    assert source_size_px(str(whole)) is None
    assert source_size_px(str(hand)) == (40.0, 20.0)  # the median of the four, by width
    r = extent_radius_m(whole, 2.0)
    assert r == pytest.approx(2.0 * np.sqrt((60**2 + 40**2) / 12.0))
    for mosaic in (folder, hand):
        assert extent_radius_m(mosaic, 2.0) == pytest.approx(2.0 * np.sqrt((40**2 + 20**2) / 12))
