"""Checks of scalar settings, and the limits the API and the command line share.

The options dataclasses check their fields on creation with these helpers, so that a bad value
is refused at once with an :class:`~georeg.errors.InputError` naming the field and the value,
not deep inside a stage with an internal exception. The limits are stated here once: the click
options of :mod:`georeg.cli` use the same constants.

Standard library only: the command line imports this module before numpy (numpy's integers and
floats are :class:`numbers.Integral` and :class:`numbers.Real`, so they are accepted too).
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

from .errors import InputError

__all__ = [
    "MIN_CONSENSUS",
    "TEMPLATE_PX_RANGE",
    "MIN_WORKERS",
    "check_int",
    "check_real",
    "check_seed",
]

#: The six-member rule: fewest landmarks of a consensus (and of a solve's landmark count).
MIN_CONSENSUS = 6
#: Smallest and largest correlation template side, pixels of the pyramid level matched
#: (``SolveOptions.template_px``, ``georeg solve --template-px``).
TEMPLATE_PX_RANGE = (8, 256)
#: Fewest worker processes of a flight (``georeg.flight(workers=)``, ``--workers``).
MIN_WORKERS = 1


def _kind(value: Any) -> str:
    return type(value).__name__


def check_int(
    name: str, value: Any, minimum: int | None = None, maximum: int | None = None, why: str = ""
) -> int:
    """``value`` as an int, refused unless it is an integer (bool excepted) in range.

    Parameters
    ----------
    name : str
        The field's name, for the message.
    value : any
        An int or numpy integer.
    minimum, maximum : int, optional
        Inclusive bounds.
    why : str, optional
        The reason of the bounds, appended to the message in parentheses.

    Returns
    -------
    int

    Raises
    ------
    InputError
        ``"<name> must be an integer >= <minimum>, got <value>"`` (and the type when it is not
        an integer).
    """
    lo = "" if minimum is None else f" >= {minimum}"
    hi = "" if maximum is None else f" <= {maximum}"
    want = f"{name} must be an integer{lo}{' and' if lo and hi else ''}{hi}"
    want += f" ({why})" if why else ""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise InputError(f"{want}, got {value!r} (a {_kind(value)})")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        raise InputError(f"{want}, got {v}")
    return v


def check_seed(name: str, value: Any) -> int | None:
    """A seed: None or an integer >= 0 (what ``numpy.random.default_rng`` takes).

    Raises
    ------
    InputError
        ``"<name> must be an integer >= 0 or None, got <value>"``.
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, Integral) or int(value) < 0:
        extra = (
            ""
            if isinstance(value, Integral) and not isinstance(value, bool)
            else (f" (a {_kind(value)})")
        )
        raise InputError(f"{name} must be an integer >= 0 or None, got {value!r}{extra}")
    return int(value)


def check_real(
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    min_open: bool = False,
    max_open: bool = False,
    optional: bool = False,
) -> float | None:
    """``value`` as a finite float within bounds (None passes when ``optional``).

    Parameters
    ----------
    name : str
        The field's name, for the message.
    value : any
        An int, float or numpy number (not a bool, not a string).
    minimum, maximum : float, optional
        Bounds, inclusive (exclusive when ``min_open``, ``max_open``).
    optional : bool
        None is accepted (and returned).

    Returns
    -------
    float or None

    Raises
    ------
    InputError
        ``"<name> must be a finite number ..., got <value>"``.
    """
    if value is None and optional:
        return None
    parts = []
    if minimum is not None:
        parts.append(f"{'>' if min_open else '>='} {minimum:g}")
    if maximum is not None:
        parts.append(f"{'<' if max_open else '<='} {maximum:g}")
    want = f"{name} must be a finite number" + (" " + " and ".join(parts) if parts else "")
    want += " or None" if optional else ""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise InputError(f"{want}, got {value!r} (a {_kind(value)})")
    v = float(value)
    if (
        not math.isfinite(v)
        or (minimum is not None and (v <= minimum if min_open else v < minimum))
        or (maximum is not None and (v >= maximum if max_open else v > maximum))
    ):
        raise InputError(f"{want}, got {v!r}")
    return v
