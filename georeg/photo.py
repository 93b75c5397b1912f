"""Reading photos: TIFF through rasterio (GDAL), every other format through OpenCV.

A photo is a plain image: georeferencing tags in the file are ignored. TIFFs are read with
rasterio because OpenCV's libtiff writes a ``TIFF_Warning ... Unknown field with tag`` line to
the process's stderr for every GeoTIFF tag (33550, 33922, 34264, 34735, ...) it does not know,
and GDAL knows them all.

The rules are those of ``cv2.imread(path, IMREAD_UNCHANGED | IMREAD_ANYDEPTH)``, which read
every photo before:

* the sample values are kept (8-bit stays 0-255, 16-bit 0-65535, float as stored; nothing is
  rescaled);
* an alpha channel is dropped; a photo with three or more colour bands uses the first three
  (R, G, B), one with one or two uses the first;
* a palette TIFF (including 1-bit) is expanded through its colour table, as OpenCV's libtiff
  path does;
* only the first image of a multi-page TIFF is read;
* a MinIsWhite TIFF (photometric 0 = white, from some scanners) is read as shown, ``max -
  stored`` (GDAL returns the stored negative; OpenCV and Pillow invert it too).

The grey image of :func:`read_photo` is the mean of the colour bands, in float32.

A camera raw file (``.NEF``, ``.CR2``, ``.DNG``, ... by extension: TIFF inside, whose first
image is a small preview over an undeveloped sensor mosaic) and a HEIF/AVIF image (by its
``ftyp`` brand) are refused as such, saying how to get a photo georeg reads.

A photo whose header reads but whose data ends early or is damaged (a partial download or
copy) is refused as "truncated or corrupt", with the decoder's message: libjpeg only warns
("Premature end of JPEG file", on the process's stderr) and fills the missing rows with grey,
so its messages are captured during the decode (file descriptor 2) and read here.

The size of a photo is read from its header alone, before anything is decoded
(:func:`photo_size`: rasterio for TIFF, Pillow's lazy ``Image.open`` for JPEG, PNG and the
other formats it knows), so that a photo that does not fit the camera (:func:`check_photo_size`,
or ``read_photo(path, camera)``) is refused at once rather than after a decode that may take
seconds and gigabytes.

Uncompressed, deflate, LZW and other lossless TIFFs give OpenCV's pixels exactly
(``tests/test_photo.py``). Two kinds differ: a JPEG-compressed YCbCr TIFF (what many aerial
cameras and ODM write) is decoded by libjpeg through GDAL, with libjpeg's chroma upsampling,
where OpenCV went through libtiff's RGBA conversion (on the NGI and ODM frames of
``../shared/data`` 0.3-0.4 DN apart on average, up to ~25 DN at colour edges); and a 16-bit
multi-band TIFF without an RGB photometric tag, which OpenCV misread, now gives its bands.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

if TYPE_CHECKING:
    from .camera import Camera

__all__ = [
    "read_photo",
    "read_photo_level",
    "decimate",
    "read_colour_photo",
    "is_tiff",
    "photo_size",
    "check_photo_size",
    "check_readable",
]

#: First four bytes of a TIFF (little/big endian) and of a BigTIFF.
_TIFF_MAGIC = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


def is_tiff(path: str | Path) -> bool:
    """Whether the file starts like a TIFF or BigTIFF (by content, not by name).

    Parameters
    ----------
    path : str or Path
        An existing file.

    Returns
    -------
    bool
    """
    with open(path, "rb") as f:
        return f.read(4) in _TIFF_MAGIC


def _unreadable(p: Path, e: Exception | None = None) -> InputError:
    """ "not a readable image", saying what the file is instead when it is no image at all
    (:func:`georeg._filekind.not_an_image`), else GDAL's reason for a TIFF it did not open
    (``e``: a codec GDAL lacks, such as JPEG XL, a damaged directory)."""
    from ._filekind import not_an_image

    what = not_an_image(p)  # an empty file, a Git LFS pointer, a .gz, an HTML page
    if what is not None:
        return InputError(f"{p}: not a readable image (TIFF, JPEG or PNG) but {what}")
    if e is not None:
        msg = " ".join(str(e).split()).removeprefix(f"{p}: ").removeprefix(f"{p.name}: ")
        return InputError(f"{p}: not a readable image (a TIFF GDAL cannot open: {msg})")
    return InputError(f"{p}: not a readable image (TIFF, JPEG or PNG)")


def _colour_bands(ds: Any, p: Path) -> tuple[list[int], bool]:
    """The bands a photo's grey comes from (1-based: R, G, B, or the first; alpha dropped), and
    whether that band is a palette index."""
    from rasterio.enums import ColorInterp

    interp = list(ds.colorinterp)
    colour = [i + 1 for i, c in enumerate(interp) if c != ColorInterp.alpha]
    if not colour:
        raise _unreadable(p)
    palette = len(colour) < 3 and interp[colour[0] - 1] == ColorInterp.palette
    return (colour[:3] if len(colour) >= 3 else colour[:1]), palette


def _read_tiff(p: Path) -> NDArray[Any]:
    """(h, w) or (h, w, 3) R, G, B of a TIFF, dtype kept (rasterio, no stderr output)."""
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning, RasterioError

    from .geo.raster import white_is_zero

    try:
        with warnings.catch_warnings():
            # A plain camera TIFF has no georeferencing; that is what a photo is.
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            ds = rasterio.open(p)
    except RasterioError as e:
        raise _unreadable(p, e) from None
    try:
        with ds:
            bands, palette = _colour_bands(ds, p)
            if palette:
                index = ds.read(bands[0])
                table = ds.colormap(bands[0])
                lut = np.zeros((max(max(table, default=0), int(index.max())) + 1, 3), np.uint8)
                for k, rgba in table.items():
                    lut[k] = rgba[:3]
                return np.ascontiguousarray(lut[index])
            data = ds.read(bands)
            white = white_is_zero(ds)
    except RasterioError as e:  # the header was read: the image data is cut or damaged
        raise _corrupt(p, e) from None
    if white is not None:  # a MinIsWhite scan: GDAL gives the stored negative
        data = (white - data).astype(data.dtype, copy=False)
    if data.shape[0] == 1:
        return np.ascontiguousarray(data[0])
    return np.ascontiguousarray(np.moveaxis(data, 0, -1))


@contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Capture what C libraries write to file descriptor 2 (libjpeg's warnings, which bypass
    Python and OpenCV's logging) while the block runs; the list gets the text at the end."""
    out: list[str] = []
    # One redirection at a time: two threads (a flight's photos decoded in a thread pool)
    # that each saved and restored descriptor 2 could leave it pointing at a closed capture.
    with _STDERR_LOCK:
        sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no stderr to capture
            yield out
            return
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield out
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                out.append(tmp.read().decode("utf-8", "replace"))


_STDERR_LOCK = threading.Lock()


#: libjpeg warnings that mean the data ends or breaks before the last row (libjpeg then fills
#: the rest with grey and OpenCV returns the image as if it were whole). "N extraneous bytes
#: before marker" is not one: such files decode whole.
_JPEG_BROKEN = ("premature end", "corrupt jpeg data")
_JPEG_HARMLESS = ("extraneous bytes",)


def _imread(p: Path, flags: int) -> NDArray[Any] | None:
    """``cv2.imread`` with the codecs' messages kept off stderr; a JPEG that libjpeg finds
    truncated or corrupt is refused (other C-level messages are passed on to stderr)."""
    import cv2

    # Image codecs may log warnings on stderr; decoding problems surface as None.
    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        with _stderr_captured() as captured:
            img = cv2.imread(str(p), flags)
    finally:
        log.setLogLevel(level)
    text = "".join(captured)
    broken = [
        line.strip()
        for line in text.splitlines()
        if any(k in line.lower() for k in _JPEG_BROKEN)
        and not any(k in line.lower() for k in _JPEG_HARMLESS)
    ]
    if broken:
        raise InputError(f"{p}: truncated or corrupt image (libjpeg: {broken[0]})")
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if img is None and lines:  # the codec knew the format, then failed (libpng's "Read Error")
        raise InputError(f"{p}: truncated or corrupt image ({lines[0]})")
    if text:
        sys.stderr.write(text)
    return None if img is None else np.asarray(img)


def _corrupt(p: Path, e: Exception) -> InputError:
    """A TIFF whose header GDAL read but whose data it could not: GDAL's own message (the
    cause rasterio's "Read failed" wraps), without the path it repeats."""
    msg = " ".join(str(e.__cause__ or e).split()).removeprefix(f"{p}, ")
    return InputError(f"{p}: truncated or corrupt image (GDAL: {msg})")


def _read_opencv(p: Path) -> NDArray[Any]:
    """(h, w) or (h, w, 3) R, G, B of a JPEG, PNG, ... through OpenCV, dtype kept."""
    import cv2

    img = _imread(p, cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
    if img is None:
        try:
            header = photo_size(p) is not None
        except InputError:
            header = False
        if header:  # a JPEG or PNG whose header reads and whose data does not decode
            raise InputError(f"{p}: truncated or corrupt image (the header reads, the data not)")
        raise _unreadable(p)
    img = np.asarray(img)
    if img.ndim == 3:
        img = img[..., 2::-1] if img.shape[2] >= 3 else img[..., 0]  # BGR(A) -> RGB
    return np.ascontiguousarray(img)


#: First bytes of a JPEG and of a PNG.
_JPEG_MAGIC = b"\xff\xd8\xff"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


#: Camera raw formats, by extension. Many are TIFF inside, whose first image is a small
#: preview (read, it is "the camera's image scaled by 0.1"); the sensor data is a colour
#: filter mosaic that needs developing.
_RAW_SUFFIXES = frozenset(
    ".dng .nef .nrw .cr2 .cr3 .crw .arw .srf .sr2 .orf .rw2 .raf .pef .srw .iiq .3fr .fff "
    ".erf .kdc .mos .mrw .x3f .rwl".split()
)
#: Brands of the HEIF/AVIF containers (phones, recent drones) at bytes 8-12 after ``ftyp``,
#: which neither OpenCV nor Pillow decode without plugins.
_HEIF_BRANDS = frozenset({b"heic", b"heix", b"hevc", b"heim", b"heis", b"mif1", b"msf1", b"avif"})


def undecodable_kind(path: str | Path) -> str | None:
    """``"camera raw"`` or ``"HEIF"`` for a file named as a photo georeg does not decode
    (:data:`_RAW_SUFFIXES`; .heic, .heif, .avif), else None; by its name only."""
    suffix = Path(path).suffix.lower()
    if suffix in _RAW_SUFFIXES:
        return "camera raw"
    return "HEIF" if suffix in (".heic", ".heif", ".hif", ".avif") else None


def _existing(path: str | Path) -> tuple[Path, bytes]:
    """The photo's path and first bytes; errors as :func:`read_colour_photo`'s."""
    p = Path(path)
    if not p.is_file():
        if p.is_dir() or any(c in str(p) for c in "*?["):
            raise InputError(
                f"{p}: a {'folder' if p.is_dir() else 'pattern'}, not a photo: solve takes one "
                "photo; georeg flight takes a folder or a pattern of them"
            )
        raise InputError(f"{p}: photo not found")
    suffix = p.suffix.lower()
    if suffix in _RAW_SUFFIXES:
        raise InputError(
            f"{p}: a camera raw file ({p.suffix}), which georeg does not develop; give the "
            "developed photo as TIFF or JPEG, without lens correction, crop or resize so that "
            "the camera calibration still holds (e.g. dcraw -T, rawtherapee-cli -t)"
        )
    try:
        with open(p, "rb") as f:
            head = f.read(12)
    except OSError:
        raise _unreadable(p) from None
    if head[4:8] == b"ftyp" and head[8:12] in _HEIF_BRANDS:
        raise InputError(
            f"{p}: a HEIF/AVIF image, which georeg cannot decode; convert it to JPEG or TIFF "
            "at full size first (e.g. heif-convert)"
        )
    return p, head


def _tiff_size(p: Path) -> tuple[int, int]:
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning, RasterioError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(p) as ds:  # reads the directory of the first image only
                return int(ds.width), int(ds.height)
    except RasterioError as e:
        raise _unreadable(p, e) from None


def _pillow_size(p: Path, head: bytes) -> tuple[int, int] | None:
    """Size from the header through Pillow (nothing is decoded), None when Pillow does not
    know the format (OpenCV may still read it)."""
    from PIL import Image, JpegImagePlugin, PngImagePlugin, UnidentifiedImageError

    # The JPEG and PNG parsers directly: Image.open refuses (DecompressionBombError) the very
    # large photos whose size is worth knowing before decoding them.
    plugin: Any = None
    if head.startswith(_JPEG_MAGIC):
        plugin = JpegImagePlugin.JpegImageFile
    elif head.startswith(_PNG_MAGIC):
        plugin = PngImagePlugin.PngImageFile
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with plugin(str(p)) if plugin is not None else Image.open(p) as im:
                w, h = im.size
    except UnidentifiedImageError:
        return None
    except Image.DecompressionBombError:
        return None
    except (OSError, SyntaxError, ValueError, TypeError, IndexError, EOFError):
        if plugin is not None:  # a JPEG or PNG by its first bytes, with a broken header
            raise _unreadable(p) from None
        return None
    return int(w), int(h)


def photo_size(path: str | Path) -> tuple[int, int] | None:
    """The (width, height) in pixels of a photo, from its header only (nothing is decoded).

    Parameters
    ----------
    path : str or Path
        The photo (TIFF, JPEG, PNG, or another format Pillow knows).

    Returns
    -------
    (int, int) or None
        Width and height as :func:`read_colour_photo` will return them (EXIF orientation is
        not applied, as it is not when decoding); None when the format is one only OpenCV
        reads, whose size is then known after decoding.

    Raises
    ------
    InputError
        ``"<path>: photo not found"``, or ``"<path>: not a readable image (TIFF, JPEG or
        PNG)"`` for a TIFF, JPEG or PNG whose header is broken.
    """
    p, head = _existing(path)
    if head[:4] in _TIFF_MAGIC:
        return _tiff_size(p)
    return _pillow_size(p, head)


def check_readable(path: str | Path) -> None:
    """Refuse, from its first bytes and header only, a file no photo reader opens (an empty
    file, text or HTML named .jpg, a broken header).

    Raises
    ------
    InputError
        As :func:`photo_size`, and ``"<path>: not a readable image (TIFF, JPEG or PNG)"``
        for a file whose format neither Pillow nor OpenCV recognises.
    """
    if photo_size(path) is not None:
        return
    import cv2

    if not cv2.haveImageReader(str(path)):
        raise _unreadable(Path(path))


#: EXIF Orientation values that turn the image by 90 degrees, as viewers apply them.
_TURNED = {
    5: "transposed",
    6: "90 degrees clockwise",
    7: "transversed",
    8: "90 degrees anticlockwise",
}


def _exif_orientation(p: Path) -> int | None:
    """The EXIF Orientation tag (1-8) of a photo from its header (Pillow), None when it has
    none or it cannot be read. georeg uses the stored pixels whatever the tag says."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(p) as im:
                value = im.getexif().get(0x0112)
    except Exception:  # noqa: BLE001 - only a hint for a message
        return None
    return int(value) if isinstance(value, int) else None


def _tiff_page_of_size(p: Path, size: tuple[int, int]) -> tuple[int, int] | None:
    """(page, pages) of the first later page (1-based) of a multi-page TIFF that has ``size``,
    None when it is not a TIFF or none has (for a message only: any failure is None)."""
    import rasterio

    try:
        if not is_tiff(p):
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with rasterio.open(p) as ds:
                pages = list(ds.subdatasets)
            for n, name in enumerate(pages[1:], start=2):
                with rasterio.open(name) as page:
                    if (int(page.width), int(page.height)) == tuple(size):
                        return n, len(pages)
    except Exception:  # noqa: BLE001 - only a hint for a message
        return None
    return None


def _georeferenced(p: Path) -> str:
    """For a photo of the wrong size: that it is a georeferenced raster (a CRS and a
    geotransform: an ortho or a DEM given as the photo?), else "" (for a message only)."""
    import rasterio

    try:
        if not is_tiff(p):
            return ""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with rasterio.open(p) as ds:
                if ds.crs is None or ds.transform.is_identity:
                    return ""
                name = ds.crs.to_string()
                unit = "degree" if ds.crs.is_geographic else ds.crs.linear_units
                cell = f"{abs(ds.transform.a):g} {unit}"
                kind = f"{ds.count} band(s) of {ds.dtypes[0]}"
    except Exception:  # noqa: BLE001 - only a hint for a message
        return ""
    return (
        f"it is a georeferenced raster ({name}, cells of {cell}, {kind}): the "
        "orthophoto or the DEM given as the photo?"
    )


def _refuse_rpc_image(p: Path) -> None:
    """Refuse a TIFF that carries RPC coefficients (GDAL's RPC metadata domain, or the
    RPCCoefficientTag): a satellite pushbroom image (e.g. QuickBird Basic 1B), whose geometry
    no frame camera and pose describe. Solved as a frame photo it gives a pose that means
    nothing, or a size mismatch that blames the camera file."""
    import rasterio

    try:
        if not is_tiff(p):
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with rasterio.open(p) as ds:
                rpc = bool(ds.tags(ns="RPC"))
    except Exception:  # noqa: BLE001 - unreadable files are reported by the readers
        return
    if rpc:
        raise InputError(
            f"{p}: the image carries RPC coefficients (a satellite pushbroom image, e.g. "
            "QuickBird/WorldView Basic 1B), not a frame photo: georeg solves frame-camera "
            "poses only; orthorectify it with its RPCs (gdalwarp -rpc, Orthority's oty rpc)"
        )


def check_photo_size(path: str | Path, camera: Camera) -> tuple[int, int] | None:
    """Check, from the header only, that the photo has the camera's size.

    Parameters
    ----------
    path : str or Path
        The photo.
    camera : Camera
        Its camera; nothing is checked when ``camera.size`` is None.

    Returns
    -------
    (int, int) or None
        The photo's (width, height) from :func:`photo_size` (None when its format gives no
        size before decoding).

    Raises
    ------
    InputError
        ``"<path>: size WxH does not match the camera size WxH ..."``, naming the likely
        cause, and the errors of :func:`photo_size`.
    """
    size = photo_size(path)
    _refuse_rpc_image(Path(path))
    if size is None or camera.size is None or tuple(camera.size) == size:
        return size
    raise _size_error(path, size, camera.size, "found from the file's header, before decoding")


def _size_error(
    path: str | Path, size: tuple[int, int], camera_size: tuple[int, int], found: str
) -> InputError:
    """The error of a photo whose ``size`` is not the camera's, with its likely cause;
    ``found`` says how the size was read (from the header, or decoded)."""
    from .diagnose import photo_size_mismatch

    (w, h), (cw, ch) = size, camera_size
    why = photo_size_mismatch((w, h), (cw, ch))
    page = _tiff_page_of_size(Path(path), (cw, ch))
    if page is not None:
        n, pages = page
        why = (
            f"page {n} of {pages} of the TIFF is {cw}x{ch}, the camera's size, but georeg reads "
            f"the first ({w}x{h}, a preview?): extract page {n} first (gdal_translate "
            f"GTIFF_DIR:{n}:{path} photo.tif, or tiffsplit)"
        )
    ref = _georeferenced(Path(path))
    if ref:
        why += f"; {ref}"
    turn = _exif_orientation(Path(path))
    if (w, h) == (ch, cw) and turn in _TURNED:
        why += (
            f"; its EXIF Orientation {turn} tells viewers to show it turned ({_TURNED[turn]}), "
            "which georeg does not do: apply it to the pixels (exiftran -a, jpegtran) if the "
            f"camera was calibrated on the turned image, else give the camera of the {w}x{h} "
            "stored pixels"
        )
    return InputError(
        f"{path}: size {w}x{h} does not match the camera size {cw}x{ch} ({found}): {why}"
    )


def read_colour_photo(path: str | Path, camera: Camera | None = None) -> NDArray[Any]:
    """Read a photo (TIFF, JPEG, PNG; 8/16-bit or float; grey or colour) as it is stored.

    Parameters
    ----------
    path : str or Path
        The photo. Georeferencing tags are ignored: a photo is a plain image.
    camera : Camera, optional
        When given (with a ``size``), the photo's size is checked against it from the header,
        before decoding (:func:`check_photo_size`).

    Returns
    -------
    (h, w) or (h, w, 3) array
        Grey, or R, G, B in that order; the file's dtype (no rescaling); alpha dropped.

    Raises
    ------
    InputError
        ``"<path>: photo not found"``, ``"<path>: not a readable image (TIFF, JPEG or PNG)"``,
        ``"<path>: truncated or corrupt image (...)"`` (the decoder's message: a JPEG that
        ends early, a damaged PNG or TIFF) or, with ``camera``, a size that does not match it.
    """
    p, head = _existing(path)
    size = check_photo_size(p, camera) if camera is not None else None
    img = _read_tiff(p) if head[:4] in _TIFF_MAGIC else _read_opencv(p)
    if camera is not None and camera.size is not None and size is None:
        # A format only OpenCV reads (PFM, Radiance HDR) has no header size: checked after
        # decoding, with the same causes (the commands' own later check named none).
        h, w = img.shape[:2]
        if (w, h) != tuple(camera.size):
            raise _size_error(
                p,
                (w, h),
                camera.size,
                "decoded: georeg reads no size from this format before decoding",
            )
    return img


def read_photo(path: str | Path, camera: Camera | None = None) -> NDArray[np.float32]:
    """Read a photo (TIFF, JPEG, PNG; 8/16-bit, grey or colour) as grey float32 (h, w).

    Parameters
    ----------
    path : str or Path
        The photo. Georeferencing tags in the file are ignored: a photo is a plain image.
    camera : Camera, optional
        When given (with a ``size``), the photo's size is checked against it from the header,
        before decoding (:func:`check_photo_size`).

    Returns
    -------
    (h, w) float32 array
        The mean of the colour bands (alpha dropped), in the file's units (an 8-bit photo gives
        0-255, a 16-bit one 0-65535).

    Raises
    ------
    InputError
        As :func:`read_colour_photo`.
    """
    img = read_colour_photo(path, camera)
    if img.ndim == 3:
        # Summed in the order OpenCV's B, G, R had (bit-identical for float photos too).
        return np.ascontiguousarray(img[..., ::-1].astype(np.float32).mean(axis=2))
    return np.ascontiguousarray(img, dtype=np.float32)


# -- pyramid levels ----------------------------------------------------------------------------
#
# Level ``k`` of a photo is its image decimated by ``s = 2**k``: pixel (i, j) of the level is
# the mean of the s x s block of full-resolution pixels whose top-left one is (s i, s j), and
# the level is ``w // s`` by ``h // s`` (a partial block at the right or bottom edge is dropped).
# With the pixel-centre convention a level-k position u maps to ``s (u + 0.5) - 0.5`` at full
# resolution (``Camera.at_level`` scales the camera the same way).


def decimate(img: NDArray[Any], level: int) -> NDArray[np.float32]:
    """Level ``level`` of a grey image: means of ``2**level``-pixel square blocks.

    Parameters
    ----------
    img : (h, w) array
        Grey image (any real dtype).
    level : int
        Pyramid level, >= 0 (0 returns the image as float32).

    Returns
    -------
    (h // 2**level, w // 2**level) float32 array
    """
    s = 1 << int(level)
    h, w = img.shape[0] // s, img.shape[1] // s
    if s == 1:
        return np.ascontiguousarray(img, dtype=np.float32)
    out = np.empty((h, w), np.float32)
    # Row bands keep the float copy to a band's size, whatever the photo's.
    band = max(1, (1 << 22) // max(w * s * s, 1))
    for r0 in range(0, h, band):
        r1 = min(h, r0 + band)
        block = np.asarray(img[r0 * s : r1 * s, : w * s], dtype=np.float32)
        out[r0:r1] = block.reshape(r1 - r0, s, w, s).mean(axis=(1, 3))
    return out


def _grey(img: NDArray[Any]) -> NDArray[np.float32]:
    if img.ndim == 3:
        return np.ascontiguousarray(img.astype(np.float32).mean(axis=2))
    return np.ascontiguousarray(img, dtype=np.float32)


def _jpeg_level(p: Path, level: int) -> NDArray[np.float32] | None:
    """A JPEG decoded at up to 1/8 scale by libjpeg's DCT scaling (each output pixel is the
    mean of its block, so memory follows the level, not the photo), then block means."""
    import cv2

    k = min(level, 3)
    reduced = (cv2.IMREAD_REDUCED_COLOR_2, cv2.IMREAD_REDUCED_COLOR_4, cv2.IMREAD_REDUCED_COLOR_8)
    # As at full resolution, the stored orientation: EXIF rotation is not applied.
    flags = reduced[k - 1] | cv2.IMREAD_IGNORE_ORIENTATION
    img = _imread(p, flags)
    if img is None:
        return None
    return decimate(_grey(np.asarray(img)), level - k)


def _tiff_level(p: Path, level: int) -> NDArray[np.float32] | None:
    """A TIFF's block means, read in bands of rows (GDAL's decimated reads would use the
    file's overviews, whose pixels are not whole blocks when the size is not a multiple of
    their factor, and round to the file's integer type); None for a palette TIFF."""
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning, RasterioError
    from rasterio.windows import Window

    from .geo.raster import white_is_zero

    s = 1 << level
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            ds = rasterio.open(p)
    except RasterioError as e:
        raise _unreadable(p, e) from None
    try:
        with ds:
            bands, palette = _colour_bands(ds, p)
            if palette:
                return None
            w, h = ds.width // s, ds.height // s
            out = np.empty((h, w), np.float32)
            # About 16 MB of full-resolution samples per read, whole level rows.
            rows = max(1, (1 << 24) // max(ds.width * s * len(bands), 1))
            for r0 in range(0, h, rows):
                r1 = min(h, r0 + rows)
                win = Window(0, r0 * s, w * s, (r1 - r0) * s)
                data = ds.read(bands, window=win)
                out[r0:r1] = decimate(data.mean(axis=0, dtype=np.float32), level)
            white = white_is_zero(ds)
            if white is not None:  # a MinIsWhite scan, as _read_tiff reads it
                np.subtract(np.float32(white), out, out=out)
    except RasterioError as e:  # the header was read: the image data is cut or damaged
        raise _corrupt(p, e) from None
    return out


def read_photo_level(
    path: str | Path, level: int, camera: Camera | None = None
) -> NDArray[np.float32]:
    """Read level ``level`` of a photo's pyramid as grey float32, without decoding it whole
    at full resolution where the format allows.

    JPEGs are decoded at 1/2, 1/4 or 1/8 scale by libjpeg (DCT scaling) and averaged further
    for higher levels; TIFFs are read in bands of rows and averaged, so that memory follows
    the level, not the photo; other formats are decoded whole and then averaged. The grey value
    is the mean of the colour bands, as :func:`read_photo`'s.

    Parameters
    ----------
    path : str or Path
        The photo.
    level : int
        Pyramid level (>= 0): the photo decimated by ``2**level`` (block means; see
        :func:`decimate` for the pixel mapping).
    camera : Camera, optional
        The full-resolution camera; its size is checked against the header first.

    Returns
    -------
    (h // 2**level, w // 2**level) float32 array

    Raises
    ------
    InputError
        As :func:`read_photo`.
    """
    level = int(level)
    if level < 0:
        raise ValueError(f"level must be >= 0, got {level}")
    if level == 0:
        return read_photo(path, camera)
    p, head = _existing(path)
    size = check_photo_size(p, camera) if camera is not None else photo_size(p)
    out: NDArray[np.float32] | None = None
    if head[:4] in _TIFF_MAGIC:
        out = _tiff_level(p, level)
    elif head.startswith(_JPEG_MAGIC):
        out = _jpeg_level(p, level)
        if out is not None and size is not None:
            # libjpeg's scaled size rounds up: drop the partial edge block.
            s = 1 << level
            out = np.ascontiguousarray(out[: size[1] // s, : size[0] // s])
    if out is None:
        out = decimate(_grey(read_colour_photo(p)), level)
    return out


# -- sharpness -----------------------------------------------------------------------------------

#: Gaussian scale (pixels) of the derivative filter :func:`blur_sigma_px` measures edges with.
_EDGE_SCALE_PX = 1.0

#: An edge point's gradient must exceed the noise's gradient std by this factor: its log
#: curvature is then biased by the noise by under 1 % (the bias is ~ (noise / gradient)^2).
_EDGE_SNR = 10.0

#: Fewer edge points than this give no estimate (a texture-poor or flat photo).
_MIN_EDGE_POINTS = 200

#: A decimated level whose edges read narrower than this (its pixels) does not resolve the
#: blur: the finer level's reading stands.
_MIN_LEVEL_BLUR_PX = 1.0

#: Levels are measured down to this short side (pixels).
_MIN_BLUR_SIDE_PX = 128

#: Longest side (pixels) measured; a larger image is measured on a grid of tiles of this side.
_BLUR_TILE_PX = 512


def _noise_response(img: NDArray[Any]) -> NDArray[np.float32]:
    """The response of the interior pixels of ``img`` (h - 2, w - 2) to Immerkaer's 3x3 mask
    ``[1 -2 1; -2 4 -2; 1 -2 1]`` (J. Immerkaer, "Fast noise variance estimation", CVIU 64(2),
    1996): it cancels locally linear structure, and on white noise of sigma ``s`` it is a
    zero-mean normal of std ``6 s``."""
    import cv2

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(np.asarray(img, dtype=np.float32), cv2.CV_32F, k)
    return np.asarray(r[1:-1, 1:-1])


def noise_sigma(img: NDArray[Any]) -> float:
    """White-noise sigma of a grey image (its grey levels), by Immerkaer's estimate: the mean
    absolute response to his mask (:func:`_noise_response`) times ``sqrt(pi / 2) / 6``.
    Texture raises it a little: it bounds the noise from above. 0 for an image smaller than
    3 x 3."""
    a = np.asarray(img)
    if a.ndim != 2 or min(a.shape) < 3:
        return 0.0
    r = _noise_response(a)
    return float(math.sqrt(math.pi / 2.0) / 6.0 * np.mean(np.abs(r), dtype=np.float64))


def _derivative_kernels(s: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Sampled Gaussian of scale ``s`` (sum 1) and its derivative (unit response to a ramp)."""
    r = int(np.ceil(4 * s))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / s) ** 2)
    g /= g.sum()
    d = -x * g
    d /= -np.sum(d * x)  # correlating a unit ramp gives slope 1
    return g.astype(np.float32), d.astype(np.float32)


def _edge_widths(img: NDArray[np.float32], bad: NDArray[np.bool_] | None) -> NDArray[np.float64]:
    """Squared widths (pixels^2) of the gradient-magnitude profiles across the strong edges
    of ``img``, each corrected to the edge's normal (see :func:`blur_sigma_px`); none within
    the filters' reach of a ``bad`` pixel (filled, not the photo's)."""
    import cv2

    s = _EDGE_SCALE_PX
    g, d = _derivative_kernels(s)
    gx = cv2.sepFilter2D(img, cv2.CV_32F, d, g, borderType=cv2.BORDER_REFLECT)
    gy = cv2.sepFilter2D(img, cv2.CV_32F, g, d, borderType=cv2.BORDER_REFLECT)
    mag = np.hypot(gx, gy).astype(np.float64)
    # Noise (Immerkaer 1996): the 3x3 kernel below cancels planes and is 6 in L2 norm; the
    # median of its absolute response, / 0.6745, is its std on noise; textured photos read
    # high, which only raises the threshold. The noise's gradient std is its std times the
    # derivative filter's L2 norm (the Gaussian's norm times the derivative's).
    noise = float(np.median(np.abs(_noise_response(img)))) / 0.6745 / 6.0
    noise_grad = noise * float(np.linalg.norm(g) * np.linalg.norm(d))
    m = int(np.ceil(4 * s)) + 1  # the filters' reach: the border's values are reflections
    c = mag[m:-m, m:-m]
    along_x = np.abs(gx[m:-m, m:-m]) >= np.abs(gy[m:-m, m:-m])
    left, right = mag[m:-m, m - 1 : -m - 1], mag[m:-m, m + 1 : -m + 1]
    up, down = mag[m - 1 : -m - 1, m:-m], mag[m + 1 : -m + 1, m:-m]
    a = np.where(along_x, left, up)
    b = np.where(along_x, right, down)
    # A maximum across the edge (the axis nearer its normal), well above the noise.
    keep = (c > a) & (c >= b) & (c > _EDGE_SNR * noise_grad) & (a > 0) & (b > 0)
    if bad is not None:
        k = 2 * m + 1
        near = cv2.dilate(bad.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
        keep &= ~near[m:-m, m:-m]
    if not keep.any():
        return np.empty(0)
    lc = np.log(a[keep]) + np.log(b[keep]) - 2.0 * np.log(c[keep])
    # Along the axis the profile is wider by 1 / cos(angle to the normal); cos = |g_axis|/|g|.
    g_axis = np.where(along_x, np.abs(gx[m:-m, m:-m]), np.abs(gy[m:-m, m:-m]))[keep]
    cos2 = (g_axis / c[keep]) ** 2
    convex = lc < 0  # a log-concave peak; others are junctions, corners or noise
    return -cos2[convex] / lc[convex]


def _tiles(img: NDArray[Any], side: int) -> list[NDArray[Any]]:
    """``img`` itself when no side exceeds ``2 side``, else up to 3 x 3 tiles of ``side``
    spread over it (a large photo's edges are many more than a median needs)."""
    h, w = img.shape
    if max(h, w) <= 2 * side:
        return [img]
    rows = np.linspace(0, max(h - side, 0), 3).astype(int)
    cols = np.linspace(0, max(w - side, 0), 3).astype(int)
    return [np.ascontiguousarray(img[r : r + side, c : c + side]) for r in rows for c in cols]


def blur_sigma_px(img: NDArray[Any]) -> float:
    """The photo's blur: the standard deviation of a Gaussian point spread function that
    would give its edges their width, in pixels of ``img``.

    Method: a step edge blurred by a Gaussian of ``sigma`` and differentiated at scale ``s``
    has a gradient-magnitude profile across it that is a Gaussian of width
    ``t = sqrt(sigma^2 + s^2)``, whatever its contrast. At each maximum of the gradient
    magnitude (the derivative of Gaussian at ``s`` = 1 px) along the image axis nearer the
    edge's normal, the second difference of the log magnitude over the three pixels is
    ``-1 / t_axis^2`` exactly, for any sub-pixel position of the edge; the axis' width is
    ``t / cos`` of the angle to the normal, which the gradient's components give. Only maxima
    whose gradient is ten times the noise's are kept (the noise from the median absolute
    Laplacian, Immerkaer 1996), so that flat or texture-poor areas give no points rather than
    noise. The median of ``t^2`` over the points, less ``s^2``, is ``sigma^2``: the median
    is robust to the points that are not isolated steps (lines, corners, close edge pairs),
    which read narrower or wider. The image is then measured again decimated by 2 (block
    means, whose box variance is taken out), down to 128 pixels, while its edges there still
    read at least :data:`_MIN_LEVEL_BLUR_PX` wide: a wide blur reads best where its edges are
    a few pixels across, and the coarsest level that resolves it gives the estimate.

    Parameters
    ----------
    img : (h, w) array
        Grey image (any real dtype; non-finite pixels are set to the median and the edges
        near them dropped). An image larger than 1024 pixels is measured on nine 512-pixel
        tiles spread over it.

    Returns
    -------
    float
        Gaussian sigma of the blur, pixels of ``img``: about 0.3-0.8 for a sharp digital
        photo (pixel aperture, optics, demosaicking), ``hypot(s0, s)`` for one blurred by a
        Gaussian of ``s`` pixels. NaN when fewer than 200 edge points stand out of the noise.
    """
    a = np.asarray(img, dtype=np.float32)
    if a.ndim != 2:
        raise ValueError(f"img must be a grey (h, w) image, got shape {a.shape}")
    bad: NDArray[np.bool_] | None = ~np.isfinite(a)
    if bad is not None and bad.all():
        return float("nan")
    if bad is not None and bad.any():
        a = np.where(bad, np.float32(np.median(a[~bad])), a)
    else:
        bad = None
    best = float("nan")
    scale = 1.0  # pixels of ``img`` per pixel of the level measured
    extra = 0.0  # variance (pixels of ``img``^2) the decimations' block means added
    while min(a.shape) >= _MIN_BLUR_SIDE_PX:
        tiles = _tiles(a, _BLUR_TILE_PX)
        masks = [None] * len(tiles) if bad is None else _tiles(bad, _BLUR_TILE_PX)
        w2 = np.concatenate([_edge_widths(t, b) for t, b in zip(tiles, masks, strict=True)])
        if w2.size < _MIN_EDGE_POINTS:
            break
        sigma2 = max(float(np.median(w2)) - _EDGE_SCALE_PX**2, 0.0)
        if scale > 1.0 and sigma2 < _MIN_LEVEL_BLUR_PX**2:
            break  # not resolved at this level: the finer level's reading stands
        best = float(np.sqrt(max(scale**2 * sigma2 - extra, 0.0)))
        a = decimate(a, 1)
        if bad is not None:  # a block with a filled pixel is not the photo's
            bad = decimate(bad.astype(np.float32), 1) > 0
        # A block mean of n = 2 pixels is a uniform over n positions: variance (n^2 - 1)/12
        # of the level's pixels, here in ``img``'s.
        extra += scale**2 * (4 - 1) / 12.0
        scale *= 2.0
    return best
