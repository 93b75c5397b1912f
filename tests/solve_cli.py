"""``georeg solve`` on the bundled sample through the CLI's ``main``, and its one error line:
shared by the tests of failure causes and of input variants."""

from __future__ import annotations

from pathlib import Path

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
