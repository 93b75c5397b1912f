"""Reading the small text files users write by hand (camera, APPROX.json, pose tables).

Windows editors save such files with a UTF-8 byte-order mark (Notepad's "UTF-8 with BOM") or
as UTF-16 ("Unicode"), and a name with an accent in a Windows-1252 file is not UTF-8: one
decoder for all of them, so that every reader accepts the first two and names the third.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .errors import InputError

__all__ = ["read_text", "decode_text", "check_last_row_whole"]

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


#: Data rows besides the last that must share its last field's decimals for the last row to
#: be taken as cut off: two or more make a fixed format, not a coincidence.
_CUT_MIN_ROWS = 2


def _decimals(v: str) -> int | None:
    """Digits after the decimal point of a number field (0 for an integer), or None when
    the field is not a plain decimal number (an exponent, text)."""
    t = v.strip().lstrip("+-")
    whole, dot, frac = t.partition(".")
    if not (whole.isdigit() or (dot and (whole == "" or whole.isdigit()))):
        return None
    if frac and not frac.isdigit():
        return None
    return len(frac)


def check_last_row_whole(
    source: str | Path, text: str, data: Sequence[tuple[int, Sequence[str]]]
) -> None:
    """Refuse a table whose last row was cut off inside its last field (a copy or download
    that stopped; a file written while it was read), which keeps the field count and reads
    as a valid number (``331600.25`` cut to ``3316``): the file does not end with a line
    break and the other data rows give that field one number of decimals, the last fewer.
    A file saved without its final line break whose last row is whole passes: its field has
    the others' decimals.

    ``data``: (line number, fields) of the data rows (no header), in the file's order.

    Raises
    ------
    InputError
        Naming the file, the line and the field as read.
    """
    if text.endswith(("\n", "\r")) or len(data) <= _CUT_MIN_ROWS:
        return
    line, last = data[-1]
    j = len(last) - 1
    if j < 0 or not last[j].strip():
        return
    cut = _decimals(last[j])
    others = {_decimals(rec[j]) if len(rec) > j else None for _, rec in data[:-1]}
    if cut is None or len(others) != 1:
        return
    d = others.pop()
    if d is None or cut >= d:
        return
    raise InputError(
        f"{source}, line {line}: the last row looks cut off (the file ends inside it, without "
        f"a line break, and its last field {last[j].strip()!r} has {cut} decimals where every "
        f"other row has {d}): the file was truncated (an interrupted copy or download?); "
        "give the whole file"
    )
