"""Atomic file replacement: every file georeg writes goes through :func:`atomic_path`, so that a
failed run never leaves a half-written file nor destroys the previous one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_path"]


@contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[str]:
    """Yield a temporary file name beside ``path``; rename it over ``path`` on success.

    Parameters
    ----------
    path : str or Path
        The final file.
    suffix : str, optional
        Suffix of the temporary name (writers that pick a format by extension need it);
        default ``path``'s own suffix.

    Raises
    ------
    InputError
        When the directory of ``path`` does not exist.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{p}: directory {parent} does not exist")
    fd, tmp = tempfile.mkstemp(
        prefix=f".{p.name}.", suffix=p.suffix if suffix is None else suffix, dir=parent
    )
    os.close(fd)
    try:
        yield tmp
        # mkstemp creates mode 0600; give the file the mode a plain open() would.
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
