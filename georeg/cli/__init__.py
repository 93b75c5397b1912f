"""The ``georeg`` command line: thin click commands over the library API (rasterio's ``rio``
is the model). Every user error is a one-line message on stderr and exit status 2."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import click

from ..errors import GeoregError

__all__ = ["main", "cli", "fail", "handle_errors"]

EXIT_USAGE = 2


def fail(message: str, code: int = EXIT_USAGE) -> None:
    """Print ``georeg: error: message`` on stderr and exit with ``code``."""
    click.echo(f"georeg: error: {message}", err=True)
    raise SystemExit(code)


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn georeg's own errors (bad input, no consensus) into one-line messages."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except GeoregError as e:
            fail(str(e))
        except OSError as e:
            fail(f"{e.filename or ''}: {e.strerror or e}".lstrip(": "))

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="georeg")
def cli() -> None:
    """georeg: find where an aerial photo was taken from (RANSAC location determination)."""


def _register() -> None:
    # Commands live in their own modules and use the helpers above, so they are imported
    # only once those exist.
    from .resect import resect_command
    from .solve import demo_command, solve_command
    from .synth import synth_command

    for cmd in (resect_command, solve_command, demo_command, synth_command):
        cli.add_command(cmd)


_register()


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point."""
    try:
        cli.main(args=argv, prog_name="georeg", standalone_mode=True)
    except SystemExit as e:
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_USAGE
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
