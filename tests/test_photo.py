"""Photo reading (georeg/photo.py): TIFFs through rasterio with nothing on stderr, other formats
through OpenCV, and the same pixels either way (but for JPEG-compressed YCbCr TIFFs, whose
decoders differ by a fraction of a DN).

The expected values are read independently in each test, with rasterio (band by band) or with
``cv2.imread(IMREAD_UNCHANGED | IMREAD_ANYDEPTH)``, which is what georeg read photos with before
(grey = the float32 mean of the colour channels, alpha dropped, values not rescaled).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine
from rasterio.errors import NotGeoreferencedWarning

from georeg.errors import InputError
from georeg.photo import is_tiff, read_colour_photo, read_photo

RNG = np.random.default_rng(7)
H, W = 48, 64


def _rgb(dtype: Any = np.uint8, top: int = 255) -> np.ndarray:
    return RNG.integers(0, top + 1, size=(3, H, W)).astype(dtype)


def _write(path: Path, bands: np.ndarray, **kw: Any) -> Path:
    prof: dict[str, Any] = dict(
        driver="GTiff", width=W, height=H, count=bands.shape[0], dtype=bands.dtype.name
    )
    prof.update(kw)
    with warnings.catch_warnings():  # some test photos are not georeferenced, on purpose
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(path, "w", **prof) as ds:
            ds.write(bands)
    return path


def _cv2(path: Path) -> np.ndarray:
    """The previous reader: OpenCV, unchanged depth and channels (B, G, R[, A])."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
    assert img is not None
    return np.asarray(img)


def _cv2_grey(path: Path) -> np.ndarray:
    img = _cv2(path)
    if img.ndim == 3:
        img = img[..., :3] if img.shape[2] >= 3 else img[..., :1]
        return img.astype(np.float32).mean(axis=2)
    return img.astype(np.float32)


# A north-up GeoTIFF (ModelPixelScale, ModelTiepoint, GeoKeys) and a rotated one
# (ModelTransformation, tag 34264): OpenCV's libtiff warns about each of those tags.
GEO = {
    "north-up": Affine(0.5, 0.0, 330000.0, 0.0, -0.5, 6230000.0),
    "rotated": Affine(0.45, 0.2, 330000.0, 0.2, -0.45, 6230000.0),
}


@pytest.mark.parametrize("kind", list(GEO))
def test_geotiff_photo_prints_nothing_and_equals_independent_reads(
    kind: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    bands = _rgb()
    p = _write(tmp_path / "photo.tif", bands, crs="EPSG:32734", transform=GEO[kind])
    capfd.readouterr()
    grey = read_photo(p)
    colour = read_colour_photo(p)
    cap = capfd.readouterr()
    assert cap.err == "" and cap.out == ""
    assert grey.dtype == np.float32 and grey.shape == (H, W)
    np.testing.assert_array_equal(grey, bands.astype(np.float32).mean(axis=0))
    np.testing.assert_array_equal(colour, np.moveaxis(bands, 0, -1))
    # The same as OpenCV gives (which is what prints the TIFF warnings).
    np.testing.assert_array_equal(grey, _cv2_grey(p))
    np.testing.assert_array_equal(colour, _cv2(p)[..., ::-1])


def test_opencv_really_warns_on_these_tags(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """The noise the rasterio path avoids (if OpenCV stops warning, this test says so)."""
    p = _write(tmp_path / "photo.tif", _rgb(), crs="EPSG:32734", transform=GEO["rotated"])
    capfd.readouterr()
    cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    err = capfd.readouterr().err
    if "34264" not in err:
        pytest.skip("this OpenCV build does not warn about GeoTIFF tags")
    assert "TIFF" in err


def test_plain_tiff_without_georeferencing_is_quiet(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """No NotGeoreferencedWarning: a camera TIFF has no georeferencing, as a photo should."""
    bands = _rgb(np.uint16, 4095)  # a 12-bit camera in a 16-bit TIFF
    p = _write(tmp_path / "photo.tif", bands, photometric="RGB")
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        grey = read_photo(p)
    assert [str(w.message) for w in caught] == []
    assert capfd.readouterr().err == ""
    np.testing.assert_array_equal(grey, _cv2_grey(p))


def test_16_bit_values_are_kept_and_alpha_dropped(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    rgb = _rgb(np.uint16, 65535)
    alpha = np.full((1, H, W), 65535, np.uint16)
    alpha[0, :5] = 0
    p = _write(
        tmp_path / "rgba16.tif", np.concatenate([rgb, alpha]), photometric="RGB", alpha="YES"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(p) as ds:
            assert ds.colorinterp[3] == rasterio.enums.ColorInterp.alpha
    capfd.readouterr()
    grey = read_photo(p)
    colour = read_colour_photo(p)
    assert capfd.readouterr().err == ""
    assert colour.dtype == np.uint16 and colour.shape == (H, W, 3)
    np.testing.assert_array_equal(colour, np.moveaxis(rgb, 0, -1))
    # Not rescaled to 8 bits, alpha not averaged in.
    np.testing.assert_array_equal(grey, rgb.astype(np.float32).mean(axis=0))
    assert grey.max() > 255
    cv = _cv2(p)
    assert cv.shape == (H, W, 4)
    np.testing.assert_array_equal(grey, _cv2_grey(p))
    np.testing.assert_array_equal(colour, cv[..., 2::-1])


def test_grey_and_grey_alpha_tiffs(tmp_path: Path) -> None:
    g = RNG.integers(0, 256, size=(1, H, W)).astype(np.uint8)
    p1 = _write(tmp_path / "grey.tif", g)
    a = np.full((1, H, W), 255, np.uint8)
    p2 = _write(tmp_path / "ga.tif", np.concatenate([g, a]), alpha="YES")
    for p in (p1, p2):
        colour = read_colour_photo(p)
        assert colour.shape == (H, W) and colour.dtype == np.uint8
        np.testing.assert_array_equal(colour, g[0])
        np.testing.assert_array_equal(read_photo(p), g[0].astype(np.float32))
    np.testing.assert_array_equal(read_photo(p1), _cv2_grey(p1))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_min_is_white_tiff_reads_as_shown(dtype: Any, tmp_path: Path) -> None:
    """A grey scan stored MinIsWhite (0 is white) reads as viewers show it, max - stored, at
    full resolution and at a pyramid level (8-bit: as OpenCV and Pillow read it). GDAL gives
    the stored negative, which the photo stage matched before (correlation -1)."""
    from georeg.photo import read_photo_level

    top = int(np.iinfo(dtype).max)
    g = RNG.integers(0, top + 1, size=(1, H, W)).astype(dtype)
    p = _write(tmp_path / "white.tif", (top - g).astype(dtype), photometric="MINISWHITE")
    colour = read_colour_photo(p)
    assert colour.dtype == dtype
    np.testing.assert_array_equal(colour, g[0])
    if dtype == np.uint8:
        np.testing.assert_array_equal(read_photo(p), _cv2_grey(p))
    black = _write(tmp_path / "black.tif", g)
    np.testing.assert_allclose(read_photo_level(p, 1), read_photo_level(black, 1), atol=1e-2)


def test_palette_tiff_is_expanded_as_opencv_does(tmp_path: Path) -> None:
    idx = RNG.integers(0, 4, size=(1, H, W)).astype(np.uint8)
    table = {0: (10, 20, 30, 255), 1: (200, 0, 0, 255), 2: (0, 200, 0, 255), 3: (5, 5, 250, 255)}
    p = tmp_path / "pal.tif"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(
            p, "w", driver="GTiff", width=W, height=H, count=1, dtype="uint8", photometric="palette"
        ) as ds:
            ds.write(idx)
            ds.write_colormap(1, table)
    lut = np.array([table[k][:3] for k in range(4)], np.uint8)
    expected = lut[idx[0]]
    np.testing.assert_array_equal(read_colour_photo(p), expected)
    np.testing.assert_array_equal(read_photo(p), expected.astype(np.float32).mean(axis=2))
    np.testing.assert_array_equal(read_photo(p), _cv2_grey(p))


def test_ycbcr_jpeg_tiff_is_libjpegs_decoding(tmp_path: Path) -> None:
    """JPEG-in-TIFF, YCbCr (as aerial cameras write): GDAL's decoding, exactly; OpenCV's went
    through libtiff's RGBA path, which upsamples the chroma differently: close, not equal."""
    # A smooth picture with a few colour edges (JPEG of pure noise says nothing).
    yy, xx = np.mgrid[0:H, 0:W]
    bands = np.stack([xx * 4, yy * 5, (xx + yy) * 2]).astype(np.uint8)
    bands[:, 10:30, 20:40] = np.array([200, 30, 60], np.uint8)[:, None, None]
    p = _write(
        tmp_path / "ycbcr.tif",
        bands,
        compress="JPEG",
        photometric="YCBCR",
        crs="EPSG:32734",
        transform=GEO["north-up"],
    )
    with rasterio.open(p) as ds:
        assert ds.profile["photometric"].lower() == "ycbcr"
        independent = np.moveaxis(ds.read(), 0, -1)
    colour = read_colour_photo(p)
    np.testing.assert_array_equal(colour, independent)
    # Both decodings are a few DN from what was written (JPEG at GDAL's default quality 75) and
    # about one DN from each other.
    written = np.moveaxis(bands, 0, -1).astype(int)
    cv = _cv2(p)[..., ::-1].astype(int)
    assert np.abs(colour.astype(int) - written).mean() < 6
    assert np.abs(cv - written).mean() < 6
    assert np.abs(colour.astype(int) - cv).mean() < 2


@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_other_formats_go_through_opencv(ext: str, tmp_path: Path) -> None:
    bgr = np.moveaxis(_rgb(), 0, -1)[..., ::-1].copy()
    p = tmp_path / f"photo{ext}"
    assert cv2.imwrite(str(p), bgr)
    assert not is_tiff(p)
    np.testing.assert_array_equal(read_colour_photo(p), _cv2(p)[..., ::-1])
    np.testing.assert_array_equal(read_photo(p), _cv2_grey(p))
    if ext == ".png":  # lossless: the written pixels
        np.testing.assert_array_equal(read_colour_photo(p), bgr[..., ::-1])


def test_16_bit_png(tmp_path: Path) -> None:
    g = RNG.integers(0, 65536, size=(H, W)).astype(np.uint16)
    p = tmp_path / "g16.png"
    assert cv2.imwrite(str(p), g)
    got = read_colour_photo(p)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, g)
    np.testing.assert_array_equal(read_photo(p), g.astype(np.float32))


def test_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nope\.jpg: photo not found"):
        read_photo(tmp_path / "nope.jpg")
    with pytest.raises(InputError, match="a folder, not a photo: solve takes one photo"):
        read_colour_photo(tmp_path)
    with pytest.raises(InputError, match=r"\*\.jpg: a pattern, not a photo"):
        read_colour_photo(tmp_path / "*.jpg")
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"not an image at all")
    with pytest.raises(InputError, match=r"junk\.jpg: not a readable image \(TIFF, JPEG or PNG\)"):
        read_photo(junk)
    broken = tmp_path / "broken.tif"
    broken.write_bytes(b"II*\x00" + b"\xff" * 64)  # a TIFF header and garbage
    assert is_tiff(broken)
    with pytest.raises(InputError, match=r"broken\.tif: not a readable image"):
        read_photo(broken)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="not a readable image"):
        read_colour_photo(empty)


def test_camera_raw_and_heif_are_named_as_such(tmp_path: Path) -> None:
    """A camera raw file (TIFF inside, its first image a small preview) is refused as raw
    before its preview is read as 'the camera's image scaled by 0.1'; a HEIF photo (by its
    ftyp brand, whatever its name) as HEIF, not 'not a readable image'."""
    from georeg.camera import Camera
    from georeg.photo import photo_size, read_photo_level

    camera = Camera(focal_px=1000.0, size=(10 * W, 10 * H))
    for name in ("DSC_0001.NEF", "IMG_0001.dng", "x.CR2"):
        raw = _write(tmp_path / name, _rgb(), photometric="RGB")  # the preview
        for read in (lambda q: read_photo(q, camera), photo_size, lambda q: read_photo_level(q, 1)):
            with pytest.raises(InputError, match=rf"{name}: a camera raw file .*dcraw -T"):
                read(raw)
    heif = tmp_path / "DJI_0001.jpg"
    heif.write_bytes(b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic" + b"\x00" * 64)
    with pytest.raises(InputError, match=r"DJI_0001\.jpg: a HEIF/AVIF image.*heif-convert"):
        read_colour_photo(heif)


def test_multipage_tiff_with_a_preview_first_names_the_page_of_the_camera(tmp_path: Path) -> None:
    """A TIFF whose first page is a small preview and whose second is the photo: georeg reads
    the first page, so the size error names the page of the camera's size and how to extract
    it (it said 'the camera's image scaled by 0.5 (a preview or resized export?)')."""
    from PIL import Image

    from georeg.camera import Camera

    full = Image.fromarray(np.moveaxis(_rgb(), 0, -1))
    p = tmp_path / "scan.tif"
    full.resize((W // 2, H // 2)).save(p, save_all=True, append_images=[full])
    camera = Camera(focal_px=1000.0, size=(W, H))
    with pytest.raises(InputError) as e:
        read_photo(p, camera)
    msg = str(e.value)
    assert f"page 2 of 2 of the TIFF is {W}x{H}, the camera's size" in msg
    assert f"GTIFF_DIR:2:{p}" in msg


def test_tiff_detected_by_content_not_name(tmp_path: Path) -> None:
    bands = _rgb()
    p = _write(tmp_path / "photo.jpg", bands)  # a TIFF named .jpg
    assert is_tiff(p)
    np.testing.assert_array_equal(read_colour_photo(p), np.moveaxis(bands, 0, -1))


def test_old_import_paths_still_work() -> None:
    import georeg.photo
    from georeg.cli.ortho import read_colour_photo as ortho_reader
    from georeg.pipeline import read_photo as pipeline_reader

    assert pipeline_reader is georeg.photo.read_photo
    assert ortho_reader is georeg.photo.read_colour_photo


# ---------------------------------------------------------------------------------------------
# Truncated and corrupt photos: refused at read time, naming the file, nothing on stderr


def _truncated(src: Path, dst: Path, keep: int) -> Path:
    dst.write_bytes(src.read_bytes()[:keep])
    return dst


def test_truncated_jpeg_is_refused_and_libjpeg_stays_quiet(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """libjpeg only warns ("Premature end of JPEG file", on fd 2) and OpenCV returns the
    photo with grey rows: the reader must say the file is cut, at every pyramid level."""
    from georeg.photo import read_photo_level

    sample = Path(__file__).resolve().parents[1] / "sample_imagery" / "nadir.jpg"
    p = _truncated(sample, tmp_path / "cut.jpg", 5000)
    capfd.readouterr()
    for read in (read_photo, read_colour_photo, lambda q: read_photo_level(q, 2)):
        with pytest.raises(InputError) as e:
            read(p)
        assert str(e.value) == (
            f"{p}: truncated or corrupt image (libjpeg: Premature end of JPEG file)"
        )
    assert capfd.readouterr().err == ""
    # The whole file still reads, quietly.
    assert read_photo(sample).shape == (1000, 1500)
    assert capfd.readouterr().err == ""


def test_truncated_png_and_tiff_are_refused(tmp_path: Path) -> None:
    from georeg.photo import read_photo_level

    img = _rgb()
    png = tmp_path / "full.png"
    cv2.imwrite(str(png), np.moveaxis(img, 0, -1))
    cut_png = _truncated(png, tmp_path / "cut.png", png.stat().st_size // 2)
    with pytest.raises(InputError, match=r"cut\.png: truncated or corrupt image \("):
        read_photo(cut_png)
    tif = _write(tmp_path / "full.tif", img)  # GDAL writes the directory first
    cut_tif = _truncated(tif, tmp_path / "cut.tif", tif.stat().st_size // 2)
    for read in (read_photo, lambda q: read_photo_level(q, 1)):
        with pytest.raises(InputError, match=r"cut\.tif: truncated or corrupt image \(GDAL: "):
            read(cut_tif)


def test_photos_decoded_in_threads_leave_stderr_working() -> None:
    # The decode captures file descriptor 2 (libjpeg's warnings); threads that captured it at
    # the same time restored each other's captures, and the process's stderr went nowhere.
    import subprocess
    import sys

    code = (
        "import os, threading\n"
        "from georeg.photo import read_photo\n"
        f"p = {str(Path(__file__).resolve().parents[1] / 'sample_imagery' / 'nadir.jpg')!r}\n"
        "ts = [threading.Thread(target=lambda: [read_photo(p) for _ in range(10)])"
        " for _ in range(4)]\n"
        "[t.start() for t in ts]; [t.join() for t in ts]\n"
        "os.write(2, b'stderr still works')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "stderr still works" in r.stderr


@pytest.mark.parametrize("orientation", [6, 8])
def test_exif_orientation_is_not_applied_and_named_when_the_sides_swap(
    orientation: int, tmp_path: Path
) -> None:
    """A JPEG with EXIF Orientation 6 or 8 (shown turned 90 degrees by viewers) is read as its
    stored pixels, at every pyramid level, as libjpeg stores them (OpenCV with the tag
    ignored). A camera of the turned size is refused naming the tag and what to do, where
    before the error said only 'rotated (portrait vs landscape)'."""
    from PIL import Image

    from georeg.camera import Camera
    from georeg.photo import read_photo_level

    rng = np.random.default_rng(0)
    img = (rng.random((64, 96)) * 255).astype(np.uint8)
    p = tmp_path / "turned.jpg"
    im = Image.fromarray(img)
    exif = im.getexif()
    exif[0x0112] = orientation
    im.save(p, exif=exif, quality=95)
    stored = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)
    assert stored.shape == (64, 96)
    got = read_photo(p, Camera(100.0, size=(96, 64)))
    assert got.shape == (64, 96) and np.array_equal(got, stored.astype(np.float32))
    assert read_photo_level(p, 1).shape == (32, 48)
    with pytest.raises(InputError) as e:
        read_photo(p, Camera(100.0, size=(64, 96)))
    msg = str(e.value)
    assert "turned.jpg: size 96x64 does not match the camera size 64x96" in msg
    assert f"EXIF Orientation {orientation} tells viewers to show it turned" in msg
    assert "exiftran -a" in msg and "the camera of the 96x64 stored pixels" in msg
