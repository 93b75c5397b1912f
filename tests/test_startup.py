"""The first-run compile notice (georeg/_jit.py) and ``georeg selftest``.

A cold numba cache is made with a fresh ``NUMBA_CACHE_DIR`` in a subprocess, and only the one
small kernel of :mod:`georeg.robust._kernels` is compiled (about a second), so these tests do
not pay the ~20 s of compiling everything; ``bench/bench_startup.py`` measures that.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from correspondence_files import write_correspondences

from georeg import _jit
from georeg.cli import main
from georeg.cli.selftest import WARMERS

ROOT = Path(__file__).resolve().parents[1]

# One small kernel, through its public wrapper, in a process whose cache is NUMBA_CACHE_DIR.
SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from georeg import _jit

    mods = {mods}
    state = _jit.cache_state(("georeg.robust._kernels",))
    print("STATE", state.cold, len(state.missing), state.total, state.where, flush=True)
    print("BEFORE", file=sys.stderr, flush=True)
    watch = _jit.announce_compiles(mods)
    print("AFTER", file=sys.stderr, flush=True)
    from georeg.robust._kernels import spread_choose

    choice, stuck = spread_choose(
        np.full((2, 3), 0.5), np.array([4, 4]), np.array([[0, 1], [2, 3]]), 1,
        np.arange(8.0).reshape(4, 2), 0.5,
    )
    assert choice.tolist() == [2, 2] and stuck.tolist() == [False, True]
    # One of the lowering registries numba's target refresh imports (georeg._numba).
    print("REGISTRIES", "numba.np.arraymath" in sys.modules, flush=True)
    print("COMPILES", watch.compiles, flush=True)
    """
)


def _run(cache: Path, mods: tuple[str, ...], **env_vars: str) -> tuple[list[str], list[str]]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.update(env_vars)
    env.pop("NUMBA_DISABLE_JIT", None)
    if not env["NUMBA_CACHE_DIR"]:  # "": numba's own choice of place
        del env["NUMBA_CACHE_DIR"]
    r = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(mods=repr(mods))],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.splitlines(), r.stderr.splitlines()


def _notice(where: str) -> str:
    return _jit.NOTICE.format(where=where)


def test_cold_cache_is_announced_before_the_compile_and_warm_is_silent(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    out, err = _run(cache, ("georeg.robust._kernels",))
    state, compiles = out[0].split(), out[-1]
    # Cold: the one kernel is missing, its cache is under NUMBA_CACHE_DIR.
    assert state[1:4] == ["True", "1", "1"]
    where = state[4]
    assert Path(where).parent == cache and Path(where).name.startswith("robust_")
    # The notice comes once, at announce time (before the kernel is even imported).
    assert err == ["BEFORE", _notice(where), "AFTER"]
    assert int(compiles.split()[1]) >= 1
    assert out[-2] == "REGISTRIES True"  # compiling needed them
    # numba wrote the index and the code there (keyed by the source file's directory).
    written = sorted(p.name for p in Path(where).iterdir())
    assert any(re.fullmatch(r"_kernels\._spread_choose-\d+\.py\d+\.nbi", n) for n in written)
    assert any(n.endswith(".nbc") for n in written)

    # Warm: nothing on stderr, nothing compiled.
    out, err = _run(cache, ("georeg.robust._kernels",))
    assert out[0].split()[1:4] == ["False", "0", "1"]
    assert err == ["BEFORE", "AFTER"]
    assert out[-1] == "COMPILES 0"
    # ... and the cached kernel ran without numba's lowering registries (georeg._numba).
    assert out[-2] == "REGISTRIES False"


def test_compile_the_check_did_not_foresee_is_announced_when_it_starts(tmp_path: Path) -> None:
    """Checking no modules up front: the notice comes from numba's compile event."""
    cache = tmp_path / "numba-cache"
    out, err = _run(cache, ())
    assert err[:2] == ["BEFORE", "AFTER"] and len(err) == 3
    assert err[2].startswith(_notice("").split("cached in")[0]) and str(cache) in err[2]
    assert out[-1] != "COMPILES 0"


def test_user_wide_cache_of_a_read_only_install_is_found(tmp_path: Path) -> None:
    """Where the package directory is not writable (a system site-packages) numba caches in
    its user-wide directory; the state and the notice name that one. Forced here with numba's
    locator override, since running as root makes every directory writable."""
    import numba.core.config

    if not hasattr(numba.core.config, "CACHE_LOCATOR_CLASSES"):
        pytest.skip("this numba has no NUMBA_CACHE_LOCATOR_CLASSES")
    home = tmp_path / "xdg-cache"
    out, err = _run(
        Path(""),
        ("georeg.robust._kernels",),
        NUMBA_CACHE_DIR="",
        NUMBA_CACHE_LOCATOR_CLASSES="UserWideCacheLocator",
        XDG_CACHE_HOME=str(home),
    )
    where = Path(out[0].split()[4])
    assert out[0].split()[1:4] == ["True", "1", "1"]
    assert where.parent == home / "numba" and where.name.startswith("robust_")
    assert err == ["BEFORE", _notice(str(where)), "AFTER"]
    assert any(p.suffix == ".nbi" for p in where.iterdir())


def test_kernels_finds_every_jitted_function() -> None:
    """Every decorated kernel in the modules is inspected (a new one cannot be missed)."""
    for mod in _jit.KERNEL_MODULES:
        src = (ROOT / Path(*mod.split("."))).with_suffix(".py").read_text()
        decorated = re.findall(r"^@(?:_jit|kernel)$", src, flags=re.M)
        assert len(_jit.kernels((mod,))) == len(decorated) > 0, mod
    # ... and the modules are all there are: every kernel comes from georeg._numba's
    # decorator, the one place that calls numba's.
    found = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "georeg").rglob("*.py")
        if "from .._numba import kernel" in p.read_text()
    }
    assert found == set(_jit.KERNEL_MODULES)
    callers = {p.name for p in (ROOT / "georeg").rglob("*.py") if "nb.njit(" in p.read_text()}
    assert callers == {"_numba.py"}


def test_watch_announces_once_and_honours_quiet() -> None:
    import io

    w = _jit.CompileWatch()
    buf = io.StringIO()
    w.quiet = True
    w.announce("/somewhere", stream=buf)
    assert buf.getvalue() == "" and not w.announced
    w.quiet = False
    w.announce("/somewhere", stream=buf)
    w.announce("/elsewhere", stream=buf)
    assert buf.getvalue() == _notice("/somewhere") + "\n"


def test_describe_cache_location() -> None:
    d = _jit._describe
    assert d(["/a/georeg/pnp/__pycache__", "/a/georeg/geo/__pycache__"]) == os.path.join(
        "/a/georeg", "*", "__pycache__"
    )
    assert d(["/c/robust_ab12", "/c/pnp_cd34"]) == "/c"
    assert d(["/c/robust_ab12"]) == "/c/robust_ab12"


def test_selftest_warms_every_kernel(capsys: pytest.CaptureFixture[str]) -> None:
    """``georeg selftest --no-solve``: every kernel loaded or compiled, and cached after."""
    code = main(["selftest", "--no-solve"])
    out = capsys.readouterr().out
    assert code == 0, out
    state = _jit.cache_state()
    assert state.known and state.missing == () and state.total > 0
    for step in ("resection", "correlation", "DEM sampling"):
        assert re.search(
            rf"^{step}\s+=\s+[\d.]+ s \((compiled|loaded from the cache)\)$", out, re.M
        )
    assert f"ok: {state.total} of {state.total} kernels cached in {state.where}" in out
    # A warm cache is silent.
    watch = _jit.announce_compiles()
    n = watch.compiles
    for _, _, warm in WARMERS:
        warm()
    assert watch.compiles == n
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------------------------------------
# The commands on a cold cache: the notice first, before the heavy imports; a bad input alone.

SAMPLE = ROOT / "sample_imagery"
_SCENE = ["--ortho", str(SAMPLE / "ortho.tif"), "--dem", str(SAMPLE / "dem.tif")]
_CAMERA = ["--camera", str(SAMPLE / "camera.json")]

# ``georeg ARGS`` as a user starts it, each stderr line recorded as it is written, with
# whether numba had been imported by then; the process ends when it starts to import the
# pipeline (the compiles that follow are not waited for), or when the command does.
EARLY = textwrap.dedent(
    """
    import os, sys
    from georeg.cli import main

    class Err:
        def write(self, s):
            s = s.decode() if isinstance(s, bytes) else s  # click.echo may write bytes
            for line in s.splitlines():
                if line.strip():
                    print("ERR", "numba" in sys.modules, line.strip(), flush=True)
            return len(s)

        def flush(self):
            pass

    class StopAtThePipeline:
        def find_spec(self, name, path=None, target=None):
            if name == "georeg.pipeline":
                print("PIPELINE", flush=True)
                os._exit(0)

    sys.stderr = Err()
    sys.meta_path.insert(0, StopAtThePipeline())
    print("CODE", main(sys.argv[1:]), flush=True)
    """
)


def _cold_env(cache: Path) -> dict[str, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONUNBUFFERED="1")
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _early(args: list[str], cache: Path, cwd: Path = ROOT) -> list[str]:
    r = subprocess.run(
        [sys.executable, "-c", EARLY, *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=_cold_env(cache),
        cwd=cwd,
    )
    assert r.returncode == 0, r.stderr
    return [ln for ln in r.stdout.splitlines() if ln.startswith(("ERR ", "CODE ", "PIPELINE"))]


def _first_stderr_line(args: list[str], cache: Path, cwd: Path) -> str:
    """The first line a real ``georeg`` process writes on stderr; the process is then ended
    (a cold run would go on compiling for a minute)."""
    code = "import sys; from georeg.cli import main; sys.exit(main(sys.argv[1:]))"
    p = subprocess.Popen(
        [sys.executable, "-c", code, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=_cold_env(cache),
        cwd=cwd,
    )
    try:
        assert p.stderr is not None
        return p.stderr.readline().rstrip("\n")
    finally:
        p.kill()
        p.wait()


@pytest.mark.parametrize("quiet", [False, True], ids=["plain", "quiet"])
@pytest.mark.parametrize("name", ["demo", "solve"])
def test_cold_demo_and_solve_say_so_before_importing_numba(
    name: str, quiet: bool, tmp_path: Path
) -> None:
    cache = tmp_path / "numba-cache"
    args = ["demo", "--out", str(tmp_path / "demo")]
    if name == "solve":
        args = ["solve", str(SAMPLE / "nadir.jpg"), *_SCENE, *_CAMERA]
        args += ["--approx", str(SAMPLE / "nadir.approx.json")]
    lines = _early(args + ["--quiet"] * quiet, cache)
    if quiet:
        assert lines == ["PIPELINE"]
    else:
        # The first line, once the inputs are read, and before numba is imported (within a
        # second of the start, not the seconds numba, scipy and the pipeline take).
        assert lines == [f"ERR False {_notice(str(cache))}", "PIPELINE"]


def _bad_camera(tmp: Path) -> list[str]:
    (tmp / "cam.json").write_text('{"focal_px": "2000"}')
    return ["--camera", str(tmp / "cam.json")]


def _not_a_geotiff(tmp: Path) -> str:
    (tmp / "dem.tif").write_text("not a raster\n")
    return str(tmp / "dem.tif")


def _wrong_size_photo(tmp: Path) -> str:
    # A copy: the ortho itself as PHOTO is refused earlier, as the same file as --ortho.
    (tmp / "big.tif").write_bytes((SAMPLE / "ortho.tif").read_bytes())
    return str(tmp / "big.tif")


def _no_scene(tmp: Path) -> str:
    (tmp / "empty").mkdir()
    return str(tmp / "empty")


# Bad input found before any compile, each in a process of its own on a cold cache, without
# --quiet: the error is the only line (the notice, if any, comes once the inputs are good).
_PHOTO = str(SAMPLE / "nadir.jpg")
_APPROX = ["--approx", str(SAMPLE / "nadir.approx.json")]
BAD_COLD: dict[str, Any] = {
    "demo-unknown-option": lambda t: (["demo", "--nonsense"], "--nonsense"),
    "demo-data-not-a-scene": lambda t: (["demo", "--data", _no_scene(t)], "not a sample scene"),
    "solve-missing-option": lambda t: (["solve", _PHOTO, "--ortho", "o.tif"], "--dem"),
    "solve-bad-seed": lambda t: (["solve", _PHOTO, *_SCENE, *_CAMERA, "--seed", "-1"], "--seed"),
    "solve-out-dir-missing": lambda t: (
        ["solve", _PHOTO, *_SCENE, *_CAMERA, *_APPROX, "--out", str(t / "no" / "R.json")],
        "does not exist",
    ),
    "solve-bad-camera": lambda t: (["solve", _PHOTO, *_SCENE, *_bad_camera(t)], "focal_px"),
    "solve-dem-not-a-geotiff": lambda t: (
        ["solve", _PHOTO, *_SCENE[:2], "--dem", _not_a_geotiff(t), *_CAMERA, *_APPROX],
        "dem.tif",
    ),
    "solve-photo-size": lambda t: (
        ["solve", _wrong_size_photo(t), *_SCENE, *_CAMERA, *_APPROX],
        "does not match the camera size",
    ),
    "solve-approx-crs": lambda t: (
        ["solve", _PHOTO, *_SCENE, *_CAMERA, "--approx-xyzhpr", "1,2,3,4,5,6"]
        + ["--approx-crs", "garbage"],
        "--approx-crs",
    ),
    "flight-no-photo": lambda t: (
        ["flight", _no_scene(t), *_SCENE, *_CAMERA, "--out", str(t / "o")],
        "no photo found",
    ),
    "resect-bad-csv": lambda t: (["resect", _not_a_geotiff(t), *_CAMERA], "header"),
    "selftest-data-not-a-scene": lambda t: (
        ["selftest", "--data", _no_scene(t)],
        "not a sample scene",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_COLD))
def test_bad_input_on_a_cold_cache_is_one_line(case: str, tmp_path: Path) -> None:
    args, word = BAD_COLD[case](tmp_path)
    cmd = [sys.executable, "-m", "georeg.cli", *args]
    env = _cold_env(tmp_path / "numba-cache")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("georeg: error: ") and word in lines[0], lines
    assert not (tmp_path / "numba-cache").exists() or not any(
        (tmp_path / "numba-cache").rglob("*.nbi")
    )  # nothing compiled: the error came first


def _flight_folder(tmp: Path) -> Path:
    photos = tmp / "photos"
    photos.mkdir()
    for f in ("nadir.jpg", "nadir.approx.json"):
        os.symlink(SAMPLE / f, photos / f)
    return photos


# Good input on a cold cache: the notice is the first line on stderr (before the progress,
# and before the workers of a flight compile in their own processes, silently). resect and
# regress say so at their first compile, which comes at once.
GOOD_COLD: dict[str, Any] = {
    "demo": lambda t: ["demo", "--out", str(t / "demo")],
    "solve": lambda t: ["solve", _PHOTO, *_SCENE, *_CAMERA, *_APPROX],
    "flight": lambda t: (
        ["flight", str(_flight_folder(t)), *_SCENE, *_CAMERA] + ["--out", str(t / "o")]
    ),
    "selftest": lambda t: ["selftest", "--no-solve"],
    "resect": lambda t: ["resect", *_correspondences(t)],
}


def _correspondences(tmp: Path) -> list[str]:
    from georeg.problems import aerial_problem

    csv, cam = write_correspondences(tmp, aerial_problem(20, 1.0, seed=0), name="c.csv")
    return [str(csv), "--camera", str(cam)]


@pytest.mark.parametrize("name", sorted(GOOD_COLD))
def test_cold_command_starts_with_the_notice(name: str, tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    first = _first_stderr_line(GOOD_COLD[name](tmp_path), cache, ROOT)
    assert first == _notice(str(cache))


def test_flight_epilog_names_the_libraries_exit_status() -> None:
    import importlib

    from georeg.cli.flight import EXIT_SOME_FAILED

    # import_module: ``georeg.flight`` is also the function's name.
    assert importlib.import_module("georeg.flight").EXIT_SOME_FAILED == EXIT_SOME_FAILED
