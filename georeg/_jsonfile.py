"""Reading JSON files with errors that name the file and say what is wrong."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ._textfile import read_text
from .errors import InputError

__all__ = ["read_json", "parse_json"]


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
        raise InputError(f"{source}: not valid JSON (line {e.lineno}: {e.msg})") from None
    except RecursionError:
        raise InputError(
            f"{source}: not usable JSON (lists or objects nested too deeply)"
        ) from None
    except ValueError as e:  # int_max_str_digits: a number of thousands of digits
        raise InputError(f"{source}: not usable JSON ({str(e).split(';')[0]})") from None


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
