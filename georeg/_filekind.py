"""What a file that should be an image or raster is instead, from its first bytes.

A file a decoder does not recognise is most often not an image at all: a zero-byte file (an
interrupted copy or download), a Git LFS pointer (a clone without ``git lfs pull``: a few lines
of text standing for the file), a compressed file (``.gz``, ``.bz2``, ``.xz``) or an HTML page
(a download that got a login or error page). GDAL and OpenCV say only "not recognized as
being in a supported file format"; :func:`not_an_image` names these.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["not_an_image", "what_bytes_are"]

_LFS_POINTER = b"version https://git-lfs.github.com/spec/"
_COMPRESSED = (
    (b"\x1f\x8b", "gzip", "gunzip"),
    (b"BZh", "bzip2", "bunzip2"),
    (b"\xfd7zXZ\x00", "xz", "unxz"),
)


def not_an_image(path: str | Path) -> str | None:
    """What the file is when it is one of the non-images above, as the end of an error
    message (``"an empty file (0 bytes): an interrupted copy or download?"``); None when it
    is none of them or cannot be read."""
    try:
        p = Path(path)
        size = p.stat().st_size
        with open(p, "rb") as f:
            head = f.read(512)
    except OSError:
        return None
    if size == 0:
        return "an empty file (0 bytes): an interrupted copy or download?"
    return what_bytes_are(head)


def what_bytes_are(head: bytes) -> str | None:
    """As :func:`not_an_image`, from the first bytes of a file that is not empty (a Git LFS
    pointer, a compressed file, an HTML page); None for anything else."""
    if head.startswith(_LFS_POINTER):
        return (
            "a Git LFS pointer (the few lines of text a clone without Git LFS has in place of "
            "the file): fetch the file (git lfs pull)"
        )
    for magic, name, tool in _COMPRESSED:
        if head.startswith(magic):
            return f"{name}-compressed: decompress it first ({tool})"
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n").lower()
    if text.startswith((b"<!doctype html", b"<html")):
        return "an HTML page (a download that got a login or error page?); download the file itself"
    return None
