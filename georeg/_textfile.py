"""Reading the small text files users write by hand (camera, APPROX.json, pose tables).

Windows editors save such files with a UTF-8 byte-order mark (Notepad's "UTF-8 with BOM") or
as UTF-16 ("Unicode"), and a name with an accent in a Windows-1252 file is not UTF-8: one
decoder for all of them, so that every reader accepts the first two and names the third.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputError

__all__ = ["read_text", "decode_text"]

# Share of ASCII characters above which UTF-16 text (with its BOM) is taken as text: camera
# and pose files are numbers and field names, and a binary file that starts with the bytes of
# a BOM decodes to mostly CJK code points.
_UTF16_MIN_ASCII = 0.9


def decode_text(raw: bytes, source: str | Path, what: str = "file") -> str:
    """``raw`` as text: UTF-8 with or without its BOM, or UTF-16 with its BOM.

    Raises
    ------
    InputError
        Binary content, or text in another encoding (naming the first byte that is not
        UTF-8 and its line, and how to fix it).
    """
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            text = raw.decode("utf-16")
        except UnicodeDecodeError:
            text = ""
        if text and sum(c.isascii() for c in text) >= _UTF16_MIN_ASCII * len(text):
            return text
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        if b"\x00" in raw[:4096]:
            raise InputError(
                f"{source}: a binary file, not UTF-8 text (expected a {what})"
            ) from None
        line = raw[: e.start].count(b"\n") + 1
        raise InputError(
            f"{source}: not UTF-8 text (byte 0x{raw[e.start]:02x} on line {line}: a "
            f"Windows-1252 or Latin-1 character?): save the {what} as UTF-8"
        ) from None


def read_text(path: str | Path, what: str = "file") -> str:
    """The text of ``path`` (:func:`decode_text`); ``what`` names it in errors.

    Raises
    ------
    InputError
        Unreadable, binary, or not UTF-8 / UTF-16 text.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read {what} ({e.strerror or e})") from None
    return decode_text(raw, p, what)
