"""Saying that numba is compiling georeg's kernels, instead of a silent first run.

The kernels (``georeg/*/_kernels.py``) are compiled by numba on first use, about 20 s in all,
and cached on disk (``cache=True``). numba picks the cache directory itself, in this order:
``NUMBA_CACHE_DIR`` when set (one sub-directory per source directory); else ``__pycache__``
beside each kernel module when that is writable (a source checkout, a user's site-packages);
else its user-wide cache (``~/.cache/numba`` on Linux), which is what a read-only system
site-packages gets. An entry is used only when the source file, numba version, Python version
and CPU are those it was compiled for.

:func:`cache_state` asks numba's own cache objects whether every kernel has a usable entry, and
:func:`announce_compiles` prints one line on stderr before the compile starts: at once when the
cache lacks a kernel the command uses (so a cold run says so within its first seconds), else
at the first compile that happens anyway (a new argument type, a CPU the cache was not built
for). A warm run prints nothing.

Importing numba and the kernel modules takes seconds of CPU before :func:`cache_state` can
ask numba anything, so :func:`announce_cold_cache` first looks for numba's index files
(``_kernels.*.nbi``) where numba would read them, without importing numba: a kernel module
with none at all is certainly cold and is announced at once; otherwise the precise check
decides, as above. A command calls it once its own input checks have passed (an input error
is then the only line on stderr) and before importing the modules that use the kernels.

The cache is inspected through numba internals (``Dispatcher._cache``); when they change, the
state is "unknown" and only the compile event (numba's public event API) is used.
"""

from __future__ import annotations

import glob
import hashlib
import importlib
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, TextIO

__all__ = [
    "KERNEL_MODULES",
    "RESECTION_KERNELS",
    "CacheState",
    "CompileWatch",
    "kernels",
    "cache_state",
    "announce_compiles",
    "announce_cold_cache",
    "surely_cold",
]

#: Every module with numba kernels (all use ``cache=True``).
KERNEL_MODULES: tuple[str, ...] = (
    "georeg.pnp._kernels",
    "georeg.robust._kernels",
    "georeg.features._kernels",
    "georeg.geo._kernels",
)

#: The kernels of a resection (RANSAC/LD): ``georeg resect`` and the regression suites.
RESECTION_KERNELS: tuple[str, ...] = ("georeg.pnp._kernels", "georeg.robust._kernels")

#: The line printed before the first compile; ``{where}`` is the cache location.
NOTICE = "georeg: compiling numerical kernels on first use (once, ~20 s; cached in {where})"


def kernels(modules: Iterable[str] = KERNEL_MODULES) -> list[Any]:
    """The numba dispatchers defined in ``modules`` (imported if needed), in definition order.

    Parameters
    ----------
    modules : iterable of str
        Module names, e.g. :data:`KERNEL_MODULES`.

    Returns
    -------
    list of numba.core.dispatcher.Dispatcher
    """
    from numba.core.dispatcher import Dispatcher

    out: list[Any] = []
    for name in modules:
        # import_module, not ``import a.b``: ``georeg.pnp`` is also a function's name.
        mod = importlib.import_module(name)
        for v in vars(mod).values():
            if isinstance(v, Dispatcher) and getattr(v.py_func, "__module__", None) == name:
                out.append(v)
    return out


def _is_cached(disp: Any) -> bool:
    """Whether numba's disk cache holds an entry ``disp`` can load (this source, numba,
    Python and CPU), for any argument types."""
    cache = disp._cache
    overloads = cache._cache_file._load_index()  # {} when missing or stale
    codegen = disp.targetctx.codegen()
    for key, data_name in overloads.items():
        if key == cache._index_key(key[0], codegen) and os.path.isfile(
            os.path.join(cache.cache_path, data_name)
        ):
            return True
    return False


def _cache_dirs(ks: list[Any]) -> list[str]:
    """The distinct cache directories numba chose for the kernels ``ks``, in order."""
    dirs: list[str] = []
    for k in ks:
        d = str(k._cache.cache_path)
        if d not in dirs:
            dirs.append(d)
    return dirs


def _describe(dirs: list[str]) -> str:
    """One path for the messages: the directory, or ``<common>/*/__pycache__``."""
    if not dirs:
        return "numba's cache"
    if len(dirs) == 1:
        return dirs[0]
    if all(os.path.basename(d) == "__pycache__" for d in dirs):
        common = os.path.commonpath([os.path.dirname(d) for d in dirs])
        return os.path.join(common, "*", "__pycache__")
    return os.path.commonpath(dirs)


@dataclass(frozen=True)
class CacheState:
    """What numba's disk cache holds for a set of kernels.

    Attributes
    ----------
    total : int
        Kernels (numba dispatchers) in the modules.
    missing : tuple of str
        ``module.function`` of those without a usable cache entry.
    dirs : tuple of str
        The cache directories numba uses for them.
    known : bool
        False when numba's cache could not be inspected (then ``missing`` is empty).
    """

    total: int
    missing: tuple[str, ...]
    dirs: tuple[str, ...]
    known: bool = True

    @property
    def cold(self) -> bool:
        """Some kernel will be compiled (known to be missing from the cache)."""
        return self.known and bool(self.missing)

    @property
    def where(self) -> str:
        """The cache location, for messages."""
        return _describe(list(self.dirs))


def cache_state(modules: Iterable[str] = KERNEL_MODULES) -> CacheState:
    """Inspect numba's disk cache for the kernels of ``modules``.

    Parameters
    ----------
    modules : iterable of str
        Kernel modules (default: all of georeg's).

    Returns
    -------
    CacheState
    """
    ks = kernels(modules)
    try:
        dirs = _cache_dirs(ks)
        missing = [
            f"{k.py_func.__module__}.{k.py_func.__qualname__}" for k in ks if not _is_cached(k)
        ]
    except Exception:  # numba internals changed: say nothing rather than something wrong
        return CacheState(len(ks), (), (), known=False)
    return CacheState(len(ks), tuple(missing), tuple(dirs))


class CompileWatch:
    """Counts numba compiles of georeg's kernels (numba's ``"numba:compile"`` event) and
    prints :data:`NOTICE` once, before the first of them.

    One instance per process (:func:`announce_compiles`); the listener stays registered.

    Attributes
    ----------
    compiles : int
        Kernel compiles so far (nested ones included).
    seconds : float
        Wall time spent in them (outermost compiles only).
    announced : bool
        Whether the notice was printed.
    quiet : bool
        Print nothing (the ``--quiet`` of the command being run).
    """

    def __init__(self) -> None:
        self.compiles = 0
        self.seconds = 0.0
        self.announced = False
        self.quiet = False
        self._depth = 0
        self._t0 = 0.0
        self._where = "numba's cache"
        self._listener: Any = None

    def install(self) -> None:
        """Register the compile listener (once)."""
        if self._listener is not None:
            return
        from numba.core import event

        watch = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                if _is_georeg(ev):
                    watch._start()

            def on_end(self, ev: Any) -> None:
                if _is_georeg(ev):
                    watch._end()

        self._listener = _Listener()
        event.register("numba:compile", self._listener)

    def announce(self, where: str | None = None, stream: TextIO | None = None) -> None:
        """Print :data:`NOTICE` now, unless printed before or quiet."""
        if where is not None:
            self._where = where
        if self.announced or self.quiet:
            return
        self.announced = True
        s = stream if stream is not None else sys.stderr
        s.write(NOTICE.format(where=self._where) + "\n")
        s.flush()

    def _start(self) -> None:
        if self._depth == 0:
            self._t0 = time.perf_counter()
            if not self.announced:
                # Only modules already imported: no imports inside numba's compile.
                loaded = [m for m in KERNEL_MODULES if m in sys.modules]
                try:
                    self._where = _describe(_cache_dirs(kernels(loaded)))
                except Exception:  # numba internals changed: keep the generic name
                    pass
                self.announce()
        self._depth += 1
        self.compiles += 1

    def _end(self) -> None:
        self._depth = max(self._depth - 1, 0)
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0


def _is_georeg(ev: Any) -> bool:
    data = ev.data if isinstance(ev.data, dict) else {}
    func = getattr(data.get("dispatcher"), "py_func", None)
    return str(getattr(func, "__module__", "")).startswith("georeg.")


_WATCH = CompileWatch()


def announce_compiles(
    modules: Iterable[str] = KERNEL_MODULES,
    *,
    check: bool = True,
    quiet: bool = False,
    stream: TextIO | None = None,
) -> CompileWatch:
    """Make the first kernel compile of this process say so on stderr.

    Parameters
    ----------
    modules : iterable of str
        The kernel modules the caller is about to use.
    check : bool
        Inspect the cache now and print the notice at once when a kernel of ``modules`` is
        missing (the compile may be seconds away); else only when numba starts compiling.
    quiet : bool
        Print nothing (compiles are still counted).
    stream : text stream, optional
        Where to print (default: ``sys.stderr`` at the time of printing).

    Returns
    -------
    CompileWatch
        The process's watch (compile count and time).
    """
    _WATCH.quiet = quiet
    _WATCH.install()
    if check:
        state = cache_state(modules)
        if state.cold:
            _WATCH.announce(state.where, stream)
    return _WATCH


def _kernel_source(name: str) -> str | None:
    """The source file of kernel module ``name`` (``georeg.pnp._kernels``), found from the
    imported top-level package without importing the module (or its parents)."""
    top, *rest = name.split(".")
    base = getattr(sys.modules.get(top), "__file__", None)
    if base is None or not rest:
        return None
    return os.path.join(os.path.dirname(os.path.abspath(base)), *rest) + ".py"


def _cache_subpath(py_file: str) -> str:
    """numba's sub-directory for ``py_file`` in NUMBA_CACHE_DIR or its user-wide cache
    (``numba.core.caching._CacheLocator.get_suitable_cache_subpath``)."""
    d = os.path.dirname(os.path.abspath(py_file))
    return "_".join([os.path.basename(d), hashlib.sha1(d.encode()).hexdigest()])


def _user_wide_cache() -> str | None:
    """numba's user-wide cache directory (appdirs' user cache dir of "numba"), where known."""
    if sys.platform.startswith("linux"):
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
        return os.path.join(xdg, "numba")
    if sys.platform == "darwin":
        return os.path.expanduser("~/Library/Caches/numba")
    return None


def surely_cold(modules: Iterable[str] = KERNEL_MODULES) -> str | None:
    """Whether some kernel of ``modules`` will certainly be compiled, decided without
    importing numba or the modules: one of them has no numba index file (``<stem>.*.nbi``)
    in any directory numba reads its cache from (NUMBA_CACHE_DIR when set; else the
    ``__pycache__`` beside it and the user-wide cache).

    Parameters
    ----------
    modules : iterable of str
        Kernel modules (default: all of georeg's).

    Returns
    -------
    str or None
        Where numba will cache them (for the notice) when certainly cold; None when every
        module has an index somewhere (maybe stale: :func:`cache_state` decides) or numba is
        configured in a way this check does not follow (NUMBA_DISABLE_JIT, a locator
        override, a ``.numba_config.yaml``, an unknown platform).
    """
    env = os.environ
    if (
        env.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0")
        or env.get("NUMBA_CACHE_LOCATOR_CLASSES")
        or os.path.exists(".numba_config.yaml")
    ):
        return None
    user_dir = env.get("NUMBA_CACHE_DIR") or None
    wide = _user_wide_cache()
    cold = False
    chosen: list[str] = []
    for name in modules:
        py = _kernel_source(name)
        if py is None or not os.path.isfile(py):
            return None
        if user_dir is not None:
            places = [os.path.join(user_dir, _cache_subpath(py))]
        elif wide is None:
            return None
        else:
            places = [os.path.join(os.path.dirname(py), "__pycache__")]
            places.append(os.path.join(wide, _cache_subpath(py)))
        stem = os.path.splitext(os.path.basename(py))[0]
        if not any(glob.glob(os.path.join(glob.escape(d), f"{stem}.*.nbi")) for d in places):
            cold = True
        # numba writes beside the source when it can, else in the user-wide cache.
        writable = user_dir is not None or os.access(os.path.dirname(py), os.W_OK)
        d = places[0] if writable else places[-1]
        if d not in chosen:
            chosen.append(d)
    return _describe(chosen) if cold else None


def announce_cold_cache(
    modules: Iterable[str] = KERNEL_MODULES, *, check: bool = True, quiet: bool = False
) -> CompileWatch:
    """Say on stderr that ``modules``' kernels are about to be compiled, as early as that is
    known: at once when :func:`surely_cold` says so (numba not imported yet), else as
    :func:`announce_compiles` does (the precise check, then the first compile).

    Call it in a command once its own input checks have passed, and before it imports the
    modules that use the kernels (seconds of CPU on a first run): a bad input is then
    reported alone, and a cold first run says so within its first second.

    Parameters
    ----------
    modules : iterable of str
        The kernel modules the command uses (default: all of georeg's).
    check : bool
        As in :func:`announce_compiles`; False for a command whose first compile comes at
        once (its own notice then), whose library checks may still refuse the input.
    quiet : bool
        Print nothing (the command's ``--quiet``).

    Returns
    -------
    CompileWatch
        The process's watch (compile count and time).
    """
    mods = tuple(modules)
    if check and not quiet and not _WATCH.announced:
        where = surely_cold(mods)
        if where is not None:
            _WATCH.announce(where)
    return announce_compiles(mods, check=check, quiet=quiet)
