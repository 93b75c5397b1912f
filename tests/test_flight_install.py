"""From a fresh ``pip install .`` in a directory outside the checkout, ``georeg flight`` runs on
photos synthesized from ``sample_imagery/``: on local processes (``--workers 2``) and on a
``dask.distributed`` LocalCluster started by the test (``--scheduler``), whose workers run the
installed georeg too (issue 8, "Done when").

The new venv gets no network: georeg is installed with ``--no-deps --no-build-isolation`` and
its dependencies come from this test's environment through a ``.pth`` file naming this
environment's site-packages (a plain path line: the ``.pth`` files *there*, e.g. the editable
install of the checkout, are not run, so ``import georeg`` is the installed copy)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

from georeg.sample_flight import make_sample_flight

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"

pytest.importorskip("dask.distributed", reason="georeg[dask] is not installed")

ROOT = Path(__file__).resolve().parents[1]


def _venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def _checkout_copy(dest: Path) -> Path:
    """The checkout's files as git sees them (tracked and new, not ignored), copied to
    ``dest``: pip builds in the source tree, which must not be the checkout."""
    try:
        ls = (
            subprocess.run(
                ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                cwd=ROOT,
                capture_output=True,
                check=True,
            )
            .stdout.decode()
            .split("\0")
        )
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: cannot list the package's files")
    for rel in filter(None, ls):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("install")
    src = _checkout_copy(base / "src")
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = _venv_python(venv)
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    (site / "_georeg_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [str(py), "-m", "pip", "install", "--no-deps", "-q", str(src)]
    run = dict(capture_output=True, text=True, timeout=600, cwd=base, env=_clean_env())
    # Offline with the build backend at hand; a setuptools that cannot build wheels by itself
    # (< 70.1 without the 'wheel' package, as venv's bundled one) builds in pip's isolated
    # environment instead, from the package index (as `pip install .` does).
    proc = subprocess.run([*pip, "--no-build-isolation", "--no-index"], **run)
    if proc.returncode != 0 and "bdist_wheel" in proc.stdout + proc.stderr:
        proc = subprocess.run(pip, **run)
        if proc.returncode != 0 and "No matching distribution" in proc.stdout + proc.stderr:
            pytest.skip("no package index to fetch the build backend (setuptools) from")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    shutil.rmtree(src)  # the install must not need its source
    where = subprocess.run(
        [str(py), "-c", "import georeg, dask.distributed; print(georeg.__file__)"],
        capture_output=True,
        text=True,
        cwd=base,
        check=True,
        env=_clean_env(),
    ).stdout.strip()
    assert Path(where).is_relative_to(venv), where  # the installed copy, not the checkout's
    georeg = venv / "bin" / "georeg"
    assert georeg.is_file()
    photos = base / "photos"
    flight = make_sample_flight(photos, 3, scale=0.5, seed=11, sample_dir=SAMPLE)
    (photos / "no_pose.jpg").write_bytes((photos / "photo_000.jpg").read_bytes())
    return base, venv, georeg, flight


def _clean_env() -> dict[str, str]:
    """The environment without PYTHONPATH: a fresh install must not see the checkout (a
    developer's PYTHONPATH pointing at a worktree would shadow the installed copy)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def _run_flight(georeg: Path, flight: dict, out: Path, *extra: str, cwd: Path):
    env = _clean_env()
    cmd = [
        str(georeg),
        "flight",
        str(flight["photos"][0].parent),
        "--ortho",
        str(flight["ortho"]),
        "--dem",
        str(flight["dem"]),
        "--camera",
        str(flight["camera"]),
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=cwd, env=env)


def _check(out: Path, proc: subprocess.CompletedProcess, flight: dict) -> None:
    assert proc.returncode == 3, proc.stdout + proc.stderr[-3000:]  # no_pose.jpg has no pose
    lines = proc.stdout.splitlines()
    assert "no_pose.jpg: no approximate pose" in lines
    assert lines[-1].startswith("3 of 4 photos georegistered")
    s = json.loads((out / "flight_summary.json").read_text())
    assert [p["status"] for p in s["photos"]] == ["no_approx", "done", "done", "done"]
    for p in flight["photos"]:
        d = json.loads((out / f"{p.stem}.result.json").read_text())
        truth = json.loads(p.with_name(p.stem + ".truth.json").read_text())["pose"]["center"]
        assert d["status"] == "ok" and d["n_inliers"] >= 20
        assert abs(d["center"]["x"] - truth[0]) < 3 and abs(d["center"]["y"] - truth[1]) < 3
    for f in (
        "exterior_orientations.csv",
        "footprints.geojson",
        "flight_report.html",
        "colmap/images.txt",
        "gcp_list.txt",
    ):
        assert (out / f).is_file(), f


@pytest.mark.slow
def test_installed_georeg_flight_on_local_processes(installed):
    base, _, georeg, flight = installed
    out = base / "out_local"
    proc = _run_flight(georeg, flight, out, "--workers", "2", cwd=base)
    _check(out, proc, flight)


_CLUSTER = textwrap.dedent(
    """
    import sys
    from dask.distributed import Client, LocalCluster

    def where():
        import georeg
        return georeg.__file__

    if __name__ == "__main__":
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            print(cluster.scheduler_address, flush=True)
            print("WORKERS", sorted(set(client.run(where).values())), flush=True)
            sys.stdin.read()  # until the test closes it
    """
)


@pytest.mark.slow
def test_installed_georeg_flight_on_a_local_cluster_by_address(installed):
    base, venv, georeg, flight = installed
    script = base / "cluster.py"
    script.write_text(_CLUSTER)
    cluster = subprocess.Popen(
        [str(_venv_python(venv)), str(script)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=base,
        env=_clean_env(),
    )
    try:
        address = cluster.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), cluster.stderr.read()
        workers = cluster.stdout.readline()
        # The cluster's workers import the installed georeg, not the checkout's.
        assert workers.startswith("WORKERS") and str(venv) in workers and str(ROOT) not in workers
        out = base / "out_cluster"
        proc = _run_flight(georeg, flight, out, "--scheduler", address, cwd=base)
        _check(out, proc, flight)
    finally:
        cluster.stdin.close()
        try:
            cluster.wait(timeout=60)
        except subprocess.TimeoutExpired:
            cluster.kill()
            cluster.wait()
