"""Reading JSON files with errors that name the file and say what is wrong."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["read_json"]


def read_json(path: str | Path, what: str = "file") -> Any:
    """Parse the JSON file ``path``; ``what`` names it in errors (e.g. "camera file").

    Raises
    ------
    InputError
        Unreadable, not UTF-8 text, or not valid JSON (with the line of the error).
    """
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(f"{p}: cannot read {what} ({e.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a UTF-8 JSON text file") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{p}: not valid JSON (line {e.lineno}: {e.msg})") from None
