"""``georeg solve`` on the bundled sample through the CLI's ``main``, and its one error line:
shared by the tests of failure causes and of input variants."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from georeg.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
FAST = ["--landmark-count", "40"]


def run_solve(
    capsys: pytest.CaptureFixture[str],
    photo: Path = SAMPLE / "nadir.jpg",
    approx: Path = SAMPLE / "nadir.approx.json",
    *,
    ortho: Path = SAMPLE / "ortho.tif",
    dem: Path = SAMPLE / "dem.tif",
    out: Path | None = None,
    extra: tuple[str, ...] = (),
) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of a solve with the sample camera and 40 landmarks."""
    args = ["solve", photo, "--ortho", ortho, "--dem", dem, "--camera", SAMPLE / "camera.json"]
    args += ["--approx", approx, *FAST, *extra] + (["--out", out] if out is not None else [])
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def solve_error(code: int, err: str) -> str:
    """The one ``georeg: error:`` line of a failed solve (exit status 2)."""
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("georeg: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def run_main(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``georeg ARGS`` (any command) through ``main``."""
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def one_line_error(code: int, out: str, err: str, *words: str, allow_warnings: bool = False) -> str:
    """The one ``georeg: error:`` line of a command that failed with exit status 2 and no
    traceback, holding every one of ``words``; with ``allow_warnings``, ``WARNING:`` lines
    before it are allowed (a warning that names the likely cause, then the error)."""
    assert code == 2, (code, err)
    assert "Traceback" not in out + err
    lines = err.strip().splitlines()
    if allow_warnings:
        lines = [ln for ln in lines if not ln.startswith("WARNING: ")]
    assert len(lines) == 1, err
    assert lines[0].startswith("georeg: error: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]
