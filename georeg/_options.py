"""Options structs: one helper that applies keyword shortcuts to a frozen dataclass of options.

Functions with many settings take ``options: XOptions | None = None, **shortcuts`` (PoseLib's
small option structs, with the keyword arguments a Python caller expects); this module is the one
place that checks and applies the shortcuts, so an unknown keyword fails the same way everywhere.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, TypeVar

T = TypeVar("T")


def merge_options(cls: type[T], options: T | None, shortcuts: dict[str, Any], caller: str) -> T:
    """``options`` (default: ``cls()``) with the keyword ``shortcuts`` applied.

    Parameters
    ----------
    cls : type
        A frozen dataclass whose fields are the settings.
    options : cls or None
        The caller's options struct, or None for the defaults.
    shortcuts : dict
        Keyword arguments naming fields of ``cls``.
    caller : str
        The function's name, for the error message of an unknown keyword.

    Raises
    ------
    TypeError
        For a keyword that is not a field of ``cls``, as Python raises for an unknown argument,
        and for ``options`` that are not a ``cls`` (a dict of settings, another options type).
    """
    if options is not None and not isinstance(options, cls):
        # A dict of settings was an AttributeError deep in the caller ("'dict' object has no
        # attribute 'search_area'").
        raise TypeError(_wrong_options(cls, options, caller))
    base = options if options is not None else cls()
    if not shortcuts:
        return base
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(shortcuts) - names)
    if unknown:
        import difflib

        close = difflib.get_close_matches(unknown[0], sorted(names), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}{hint}")
    return replace(base, **shortcuts)  # type: ignore[type-var]


def _wrong_options(cls: type, options: Any, caller: str) -> str:
    """The message for ``options`` of another type than ``cls``: how to give the settings."""
    name = cls.__name__
    how = (
        f"give the settings as keywords, {caller}(..., **d), or as {name}(**d)"
        if isinstance(options, dict)
        else f"give a georeg {name}"
    )
    return f"{caller}(): options must be a {name} or None, got a {type(options).__name__}: {how}"
