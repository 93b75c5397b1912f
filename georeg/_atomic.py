"""Atomic file replacement: every file georeg writes goes through :func:`atomic_path`, so that a
failed or interrupted run never leaves a half-written file nor destroys the previous one.

The file is written under a temporary name beside the target and renamed over it
(``os.replace``) only once complete. The temporary name is hidden and recognisable,
``.<name>.georeg-tmp-<random><suffix>`` (:func:`is_temporary`), so that even a file left by a
crash that no handler can see (SIGKILL, a power cut) is never mistaken for a result.

Signals
-------
* An exception, including ``KeyboardInterrupt`` (Python's SIGINT), removes the temporary
  file and leaves the target as it was.
* The signals whose default action ends the process without unwinding the stack (SIGTERM,
  SIGHUP, SIGQUIT, ... :data:`CLEANED_SIGNALS`) are caught while a temporary file exists,
  provided they still have that default disposition (a handler the application installed
  itself is left alone): every live temporary file is removed, then the signal is raised
  again with its default action, so the process ends as the signal would have ended it
  (status 128 + signum in a shell). Handlers can only be installed from the main thread; the
  main thread's handler also cleans up the files of other threads, but a process whose main
  thread never writes (e.g. a Dask worker) keeps the default action, and a file it leaves is
  like one a SIGKILL leaves: hidden and marked.
"""

from __future__ import annotations

import errno
import os
import secrets
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from .errors import InputError

__all__ = ["atomic_path", "is_temporary", "check_creatable", "TEMP_MARK", "CLEANED_SIGNALS"]

#: Marks georeg's temporary files: ``.<name>.georeg-tmp-<random><suffix>``.
TEMP_MARK = ".georeg-tmp-"

#: Signals whose default action ends the process: at that default they are caught while a
#: temporary file exists, to remove it first (SIGINT normally raises KeyboardInterrupt, which
#: unwinds; it is caught only where its disposition is the bare default). SIGXFSZ comes while
#: writing past the file size limit.
CLEANED_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name)
    for name in (
        "SIGTERM", "SIGHUP", "SIGINT", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGXCPU",
        "SIGXFSZ",
    )
    if hasattr(signal, name)
)  # fmt: skip

_lock = threading.RLock()
_live: set[str] = set()  # temporary files that exist (or are about to)
_depth = 0  # atomic_path contexts open in the process
_installed = False  # whether _install ran (in the main thread) for the open contexts
_previous: dict[int, Any] = {}  # signal -> the disposition our handler replaced


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is named like one of georeg's temporary files (never a result).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    bool
    """
    name = Path(path).name
    return name.startswith(".") and TEMP_MARK in name


def _remove_live() -> None:
    """Remove every live temporary file (from a signal handler: no lock, no raising)."""
    for tmp in list(_live):
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _on_signal(signum: int, frame: FrameType | None) -> None:
    """Clean up, then end the process with the signal's default action."""
    _remove_live()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def _install() -> None:
    """Install :func:`_on_signal` for the signals still at their default disposition (only
    the main thread can: elsewhere this waits for the main thread's next write)."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in CLEANED_SIGNALS:
        try:
            if signal.getsignal(sig) == signal.SIG_DFL:
                _previous[sig] = signal.signal(sig, _on_signal)
        except (ValueError, OSError):  # not the main interpreter, or not allowed
            continue
    _installed = True


def _uninstall() -> None:
    """Restore what :func:`_install` replaced, unless someone replaced our handler since."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return
    for sig, old in list(_previous.items()):
        try:
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, old)
        except (ValueError, OSError):
            pass
        del _previous[sig]
    _installed = False


def _enter() -> None:
    global _depth
    with _lock:
        _depth += 1
        if not _installed:
            _install()


def _leave(names: list[str]) -> None:
    global _depth
    with _lock:
        _live.difference_update(names)
        _depth -= 1
        if _depth == 0 and _installed:
            _uninstall()


def _create(parent: Path, name: str, suffix: str, mine: list[str]) -> str:
    """Create a new empty temporary file beside the target. Its name is registered (in
    ``mine`` and for the signal handler) before the file exists, so that an interruption at
    any point leaves nothing behind."""
    while True:
        tmp = str(parent / f".{name}{TEMP_MARK}{secrets.token_hex(6)}{suffix}")
        full = os.path.abspath(tmp)  # the handler must find it after a chdir too
        mine.append(full)
        _live.add(full)
        try:
            fd = os.open(full, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another writer's: not ours to remove
            mine.remove(full)
            _live.discard(full)
            continue
        os.close(fd)
        return tmp


def _probe(directory: Path) -> None:
    """Create and remove a temporary file in ``directory`` (OSError when it cannot be)."""
    mine: list[str] = []
    _enter()
    try:
        tmp = _create(directory, "probe", ".tmp", mine)
        os.unlink(tmp)
    finally:
        _leave(mine)


def check_creatable(path: str | Path, *, directory: bool = False) -> None:
    """Check, before any work, that ``path`` can be written: a file (replaced atomically
    beside itself) or, with ``directory``, a folder to create or to write into. The check
    creates and removes a hidden temporary file where the output will go (permission bits
    alone do not tell: root may write anywhere, yet not into ``/proc`` or a read-only mount).

    Parameters
    ----------
    path : str or Path
        The output file or folder.
    directory : bool
        Whether ``path`` is a folder (created with its missing parents when it does not exist).

    Raises
    ------
    InputError
        Naming ``path``, the folder and why: it does not exist, it is not a folder, or a file
        cannot be created there (the system's reason).
    """
    p = Path(path)
    if directory:
        if p.exists() and not p.is_dir():
            raise InputError(f"{p}: exists and is not a folder")
        where = p
        while not where.exists():  # the folder's nearest existing ancestor is where it is made
            if where.parent == where:
                break
            where = where.parent
        if not where.is_dir():
            raise InputError(f"{p}: {where} is not a folder")
        what = "a file" if where == p else "the folder"
    else:
        if p.is_dir():
            raise InputError(f"{p}: is a directory")
        where = p.parent if str(p.parent) else Path(".")
        if not where.is_dir():
            raise InputError(_no_folder(p, where))
        what = "the file"
    try:
        _probe(where)
    except OSError as e:
        raise InputError(f"{p}: cannot create {what} in {where} ({e.strerror or e})") from None


def _no_folder(p: Path, parent: Path) -> str:
    """Why ``p`` cannot be written: its folder is missing, or is a file (``--out
    RESULT.json/x.json``, or a file of the folder's name): "does not exist" misled then."""
    if parent.exists() or parent.is_symlink():
        return f"{p}: {parent} is a file, not a folder"
    return f"{p}: directory {parent} does not exist"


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

    Yields
    ------
    str
        The temporary file (created empty, mode 0600 until it is renamed).

    Raises
    ------
    InputError
        When the directory of ``path`` does not exist, or the temporary file cannot be
        created there or renamed over ``path`` (naming ``path``, not the temporary file).
    OSError
        From the writer; one about the temporary file is raised again naming ``path``.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(_no_folder(p, parent))
    mine: list[str] = []
    _enter()
    try:
        try:
            tmp = _create(parent, p.name, p.suffix if suffix is None else suffix, mine)
        except OSError as e:
            raise InputError(
                f"{p}: cannot create the file in {parent} ({e.strerror or e})"
            ) from None
        yield tmp
        # The temporary file is mode 0600; give the file the mode a plain open() would.
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        try:
            os.replace(tmp, p)
        except OSError as e:
            raise InputError(f"{p}: cannot replace the file ({e.strerror or e})") from None
    except BaseException as e:
        for name in mine:
            try:
                os.unlink(name)
            except FileNotFoundError:
                pass
        if isinstance(e, OSError) and e.filename is not None and _names_one_of(e.filename, mine):
            # The writer's error about the temporary file is an error about the target.
            raise OSError(e.errno, e.strerror, str(p)) from None
        if isinstance(e, OSError) and e.filename is None and e.errno in _WRITE_ERRNOS:
            # A full disk or quota: the writer's write() names no file, and the command said
            # "No space left on device" alone. Only a write fails so: it is this file's.
            why = f"{e.strerror}: not written (an earlier file of this name is kept)"
            raise OSError(e.errno, why, str(p)) from None
        raise
    finally:
        _leave(mine)


#: Error numbers that only a write gives (a full disk, a quota, the file size limit), which
#: :func:`atomic_path` attributes to its file when the writer's error names none.
_WRITE_ERRNOS = frozenset(
    getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG") if hasattr(errno, n)
)


def _names_one_of(filename: Any, names: list[str]) -> bool:
    try:
        return os.path.abspath(os.fsdecode(filename)) in {os.path.abspath(n) for n in names}
    except (TypeError, ValueError):
        return False
