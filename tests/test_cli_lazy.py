"""Start-up: ``import georeg`` and ``georeg --help`` import no numerical library (PEP 562
names and click's lazy command loading), the lazy names and command summaries are the real
ones, ``georeg solve --verbose`` prints the time per stage, and Ctrl-C ends a command with one
line and exit status 130. The timings themselves are measured by ``bench/bench_startup.py``."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import click
import pytest

import georeg
from georeg import _timing
from georeg.cli import COMMANDS, EXIT_INTERRUPTED, cli, main

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
HEAVY = ("numpy", "cv2", "rasterio", "numba", "scipy", "pyproj", "yaml", "PIL")


def _imported_by(code: str) -> list[str]:
    """The heavy top-level packages a fresh interpreter has imported after ``code``."""
    probe = "\n".join(
        [
            "import contextlib, io, sys",
            "with contextlib.redirect_stdout(io.StringIO()):",
            textwrap.indent(code, "    "),
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r}))",
        ]
    )
    r = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "code",
    [
        "import georeg",
        "import georeg.cli",
        "from georeg.cli import main\nassert main(['--help']) == 0",
        "from georeg.cli import main\nassert main(['--version']) == 0",
        "import georeg\nassert georeg.InputError and georeg.__version__",
    ],
    ids=["import", "import-cli", "help", "version", "errors"],
)
def test_start_up_imports_no_numerical_library(code: str) -> None:
    assert _imported_by(code) == []


@pytest.mark.parametrize("module", ["georeg", "georeg.cli"])
def test_python_dash_m_runs_the_command_line(module: str) -> None:
    """``python -m georeg`` was 'No module named georeg.__main__'."""
    r = subprocess.run(
        [sys.executable, "-m", module, "solve", "--ortho"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 2 and r.stderr.startswith("georeg: error: "), r.stderr
    assert "--ortho" in r.stderr and "Traceback" not in r.stderr


def test_a_command_imports_what_it_uses_only() -> None:
    """``georeg regress --help`` loads the regress command, not solve's pipeline."""
    assert "numba" not in _imported_by("from georeg.cli import main\nmain(['regress', '-h'])")


def test_lazy_names_are_the_modules_own() -> None:
    assert sorted(georeg.__all__) == sorted(georeg._SOURCES)
    assert set(georeg.__all__) <= set(dir(georeg))
    for name in georeg.__all__:
        mod = importlib.import_module(georeg._SOURCES[name], "georeg")
        assert getattr(georeg, name) is getattr(mod, name), name
    from georeg import Camera, georegister  # from-imports resolve the same way

    assert Camera is georeg.camera.Camera and georegister is georeg.pipeline.georegister
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        georeg.nonesuch  # noqa: B018


def test_functions_named_like_their_module_stay_functions() -> None:
    """``georeg.pnp`` and ``georeg.flight`` are functions, as they were when ``georeg``
    imported everything, even after their submodules are imported (which sets the package
    attribute to the module)."""
    code = textwrap.dedent(
        """
        import types, georeg
        import georeg.flight, georeg.pnp.resect  # the submodules first
        from georeg.cli.flight import flight_command  # noqa: F401
        assert callable(georeg.pnp) and not isinstance(georeg.pnp, types.ModuleType)
        assert callable(georeg.flight) and not isinstance(georeg.flight, types.ModuleType)
        import sys
        assert georeg.pnp is sys.modules["georeg.pnp"].pnp
        assert georeg.flight is sys.modules["georeg.flight"].flight
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def test_lazy_summaries_are_the_commands_own() -> None:
    ctx = click.Context(cli)
    lazy_help = cli.get_help(ctx)  # before any command is loaded here (or after: same text)
    assert sorted(cli.list_commands(ctx)) == sorted(COMMANDS)
    for name, spec in COMMANDS.items():
        cmd = cli.get_command(ctx, name)
        assert cmd is not None and cmd.name == name, name
        assert cli.get_command(ctx, name) is cmd  # loaded once
        stand_in = click.Command(name, help=spec.summary)
        for width in (20, 45, 74, 200):
            assert stand_in.get_short_help_str(width) == cmd.get_short_help_str(width)
    assert cli.get_help(ctx) == lazy_help  # every command loaded: the same listing
    assert main(["nonesuch"]) == 2


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_command_modules_import_no_numerical_library(name: str) -> None:
    """A command that compiles kernels checks its inputs and announces a cold cache before
    it imports numpy, numba or the pipeline (tests/test_startup.py): its module imports
    click and the standard library only. synth and ortho compile nothing and may."""
    module = COMMANDS[name].target.split(":")[0]
    heavy = _imported_by(f"import georeg.cli{module}")
    assert heavy == [] or name in ("synth", "ortho"), heavy


def test_stage_times_are_exclusive_and_add_up() -> None:
    with _timing.collect() as t:
        with _timing.stage("outer"):
            time.sleep(0.02)
            with _timing.stage("inner"):
                time.sleep(0.05)

        @_timing.stage("decorated")
        def f() -> int:
            return 7

        assert f() == 7 and f() == 7
    assert list(t.seconds) == ["inner", "outer", "decorated"]
    assert t.calls["decorated"] == 2
    assert 0.04 < t.seconds["inner"] and 0.015 < t.seconds["outer"] < t.seconds["inner"]
    assert abs(sum(t.seconds.values()) + t.unattributed - t.total) < 1e-9
    with _timing.stage("nobody listens"):  # no collect(): nothing kept, nothing fails
        pass
    table = t.after({"start-up (python)": 0.5}).table()
    rows = _timing.parse_table(table)
    assert list(rows) == ["start-up (python)", "inner", "outer", "decorated", "other", "total"]
    assert rows["start-up (python)"] == 0.5
    assert abs(rows["total"] - (t.total + 0.5)) < 1e-3
    p = _timing.process_seconds()
    assert p is None or 0.0 < p < 24 * 3600


def _solve_args(*extra: str) -> list[str]:
    name = "oblique45"
    return [
        "solve",
        str(SAMPLE / f"{name}.jpg"),
        "--ortho",
        str(SAMPLE / "ortho.tif"),
        "--dem",
        str(SAMPLE / "dem.tif"),
        "--camera",
        str(SAMPLE / "camera.json"),
        "--approx",
        str(SAMPLE / f"{name}.approx.json"),
        *extra,
    ]


def test_solve_verbose_prints_the_time_per_stage(tmp_path: Path) -> None:
    err, out = io.StringIO(), io.StringIO()
    result = tmp_path / "RESULT.json"
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(_solve_args("--quiet", "--verbose", "--out", str(result)))
    assert code == 0, err.getvalue()
    options = json.loads(result.read_text())["inputs"]["options"]
    assert "verbose" not in options and "seed" in options  # not an option of the result
    assert "time per stage" not in out.getvalue() and "camera centre" in out.getvalue()
    lines = err.getvalue().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("time per stage"))
    rows = _timing.parse_table("\n".join(lines[start + 1 :]))
    assert list(rows)[-1] == "total" and len(rows) == len(lines) - start - 1, lines
    for s in (
        "inputs (camera, approx)",
        "photo",
        "scene/rasters",
        "landmarks",
        "matching (render + NCC)",
        "resection",
        "refinement",
        "result",
        "writing",
        "other",
        "total",
    ):
        assert s in rows, (s, lines)
    total = rows.pop("total")
    assert abs(sum(rows.values()) - total) < 0.001 * len(rows)  # rounded to ms


class _Interrupt(Exception):
    pass


def test_keyboard_interrupt_is_one_line_and_status_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import georeg.pipeline

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(georeg.pipeline, "georegister", interrupted)
    assert main(_solve_args("--quiet")) == EXIT_INTERRUPTED == 130
    err = capsys.readouterr().err
    assert err.strip() == "georeg: interrupted" and "Traceback" not in err


def test_ctrl_c_during_a_solve_ends_it_with_status_130(tmp_path: Path) -> None:
    """A real SIGINT in the middle of ``georeg solve`` (after the first matching round):
    no traceback, one line, exit status 130, no RESULT.json."""
    out = tmp_path / "RESULT.json"
    # SIGINT as from a terminal, whatever the disposition the test runner passes on.
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from georeg.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, "-c", code, *_solve_args("--out", str(out))],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert p.stderr is not None
        first = p.stderr.readline()  # "matching round 1: n/n landmarks" (or the notice)
        assert first, p.communicate()
        p.send_signal(signal.SIGINT)
        stdout, rest = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    if "camera centre" in stdout:
        pytest.skip("the solve finished before the signal came")
    assert p.returncode == 130, (first, rest)
    assert "Traceback" not in rest
    assert [line for line in rest.splitlines() if line.strip()][-1] == "georeg: interrupted"
    assert not out.exists()
