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

import pytest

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
    # numba wrote the index and the code there (keyed by the source file's directory).
    written = sorted(p.name for p in Path(where).iterdir())
    assert any(re.fullmatch(r"_kernels\._spread_choose-\d+\.py\d+\.nbi", n) for n in written)
    assert any(n.endswith(".nbc") for n in written)

    # Warm: nothing on stderr, nothing compiled.
    out, err = _run(cache, ("georeg.robust._kernels",))
    assert out[0].split()[1:4] == ["False", "0", "1"]
    assert err == ["BEFORE", "AFTER"]
    assert out[-1] == "COMPILES 0"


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
        decorated = re.findall(r"^@(?:_jit|nb\.njit\b)", src, flags=re.M)
        assert len(_jit.kernels((mod,))) == len(decorated) > 0, mod
    # ... and the modules are all there are.
    found = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "georeg").rglob("*.py")
        if "njit" in p.read_text() and p.name != "_jit.py"
    }
    assert found == set(_jit.KERNEL_MODULES)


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


def test_cold_flight_says_so_before_its_workers_compile(tmp_path: Path) -> None:
    # flight's workers compile in their own processes; the command says so at its start.
    sample = ROOT / "sample_imagery"
    (tmp_path / "photos").mkdir()
    cache = tmp_path / "numba-cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.pop("NUMBA_DISABLE_JIT", None)
    args = ["flight", str(tmp_path / "photos"), "--ortho", str(sample / "ortho.tif")]
    args += ["--dem", str(sample / "dem.tif"), "--camera", str(sample / "camera.json")]
    args += ["--out", str(tmp_path / "o")]
    code = "import sys; from georeg.cli import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    err = r.stderr.splitlines()
    assert err and err[0] == _notice(str(cache)), r.stderr
