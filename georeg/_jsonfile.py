"""Reading JSON files with errors that name the file and say what is wrong."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ._textfile import read_text
from .errors import InputError

__all__ = ["read_json", "parse_json", "json_kind", "json_error"]


def parse_json(text: str, source: str | Path) -> Any:
    """Parse JSON ``text`` read from ``source`` (named in errors).

    Raises
    ------
    InputError
        Empty, not valid JSON (with the line of the error), nested too deeply for the parser,
        or an integer longer than Python converts (4300 digits).
    """
    if not text.strip():  # a zero-byte file (a failed copy or download): say so
        raise InputError(f"{source}: empty file (no JSON in it)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        from ._filekind import what_bytes_are

        what = what_bytes_are(text[:512].encode("utf-8", "replace"))
        if what is not None:  # a Git LFS pointer, an HTML page
            raise InputError(f"{source}: not JSON but {what}") from None
        raise InputError(f"{source}: {json_error(e, text)}") from None
    except RecursionError:
        raise InputError(
            f"{source}: not usable JSON (lists or objects nested too deeply)"
        ) from None
    except ValueError as e:  # int_max_str_digits: a number of thousands of digits
        raise InputError(f"{source}: not usable JSON ({str(e).split(';')[0]})") from None


def json_error(e: json.JSONDecodeError, text: str) -> str:
    """``not valid JSON (line N: ...)``, with the likely cause when the line is a comment
    (editors' JSONC, a calibration report's notes): JSON has none, and "Expecting property
    name" does not say so."""
    lines = text.splitlines()
    line = lines[e.lineno - 1].lstrip() if 0 < e.lineno <= len(lines) else ""
    hint = "; JSON has no comments: remove the line" if line.startswith(("//", "/*")) else ""
    return f"not valid JSON (line {e.lineno}: {e.msg}{hint})"


def read_json(path: str | Path, what: str = "file") -> Any:
    """Parse the JSON file ``path``; ``what`` names it in errors (e.g. "camera file").

    Raises
    ------
    InputError
        Unreadable, not UTF-8 text (a UTF-8 BOM and UTF-16 are read), or not valid JSON
        (with the line of the error).
    """
    p = Path(path)
    return parse_json(read_text(p, what), p)


def json_kind(d: Any) -> str | None:
    """Which of georeg's JSON files ``d`` (a parsed file) is, by its fields: ``"result"``
    (a RESULT.json), ``"truth"`` (a truth file of ``georeg synth``), ``"approx"`` (an
    APPROX.json), ``"camera"`` (a camera file), or None. For the errors of a file given to
    the wrong option, which would otherwise name a missing field."""
    if not isinstance(d, dict):
        return None
    keys = set(d)
    if str(d.get("schema", "")).startswith("georeg-result") or {"center", "heading_deg"} <= keys:
        return "result"
    if {"pose", "camera"} <= keys:
        return "truth"
    if {"x", "y", "z"} <= keys or {"latitude", "longitude"} <= keys:
        return "approx"
    if keys & {"focal_px", "focal_mm", "fiducials_mm"}:
        return "camera"
    return None
