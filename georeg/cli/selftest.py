"""``georeg selftest``: compile (or load) every numba kernel, solve a sample photo, and report
the time and where numba caches the kernels (``georeg/_jit.py``).

Run once after installing to move the first run's ~20 s of compiling out of the first real
solve; later runs of it take a few seconds and check the installation end to end.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import click

from .. import _jit
from . import EXIT_INTERNAL, fail, handle_errors

__all__ = ["selftest_command", "WARMERS"]


def _warm_resect() -> None:
    """RANSAC/LD on a small synthetic problem: P3P (Lambda Twist), P3P covariances,
    Mahalanobis gating, spread sampling, Gauss-Newton, the attitude Jacobian."""
    from ..pnp.resect import resect
    from ..problems import aerial_problem

    prob = aerial_problem(30, 0.8, view="oblique", seed=3)
    resect(prob.world, prob.image, prob.camera, sigma_px=1.0, seed=0)


def _warm_correlation() -> None:
    """The coloured-noise covariance of a match on a tiny template."""
    import numpy as np

    from ..features._kernels import coloured_products

    rng = np.random.default_rng(0)
    J = rng.normal(size=(12, 12, 2))
    e = rng.normal(size=(12, 12))
    coloured_products(J, e, np.ones((12, 12), dtype=bool), 2)


def _warm_sampling() -> None:
    """A DEM sampled through an affine grid map, as rendering does."""
    import numpy as np
    from affine import Affine

    from ..geo.gridmap import GridMap

    z = np.arange(20.0, dtype=np.float32).reshape(4, 5)
    g = GridMap.affine(Affine(10.0, 0.0, 0.0, 0.0, -10.0, 40.0))
    # x and y of one shape, as rendering passes them (the argument types select the compiled
    # version, and the cache holds the ones the pipeline uses).
    g.sample(z, np.array([12.0, 25.0, 31.0]), np.array([17.0, 12.0, 28.0]))


#: Step name, the kernel modules it compiles, the warm-up.
WARMERS: tuple[tuple[str, tuple[str, ...], Callable[[], None]], ...] = (
    ("resection", ("georeg.pnp._kernels", "georeg.robust._kernels"), _warm_resect),
    ("correlation", ("georeg.features._kernels",), _warm_correlation),
    ("DEM sampling", ("georeg.geo._kernels",), _warm_sampling),
)

#: The sample solve must land this close to the truth (metres; the demo gets centimetres).
_MAX_ERROR_M = 2.0


def _sample_scene(scene: Path, tmp: Path) -> tuple[Path, bool]:
    """The sample scene found (:func:`_find_sample_imagery`), else a small one synthesized
    into ``tmp``."""
    if scene != Path():
        return scene, False
    from ..sample_scene import make_sample_scene

    make_sample_scene(tmp, seed=0, extent_m=1500.0, ortho_res=2.0, photo_size=(750, 500))
    return tmp, True


def _solve_sample(scene: Path) -> str:
    """Solve the sample's oblique45 photo; the line to print (raises when it is off)."""
    import numpy as np

    from .. import ApproxPose, Camera, georegister
    from ..rotation import rotation_angle_deg
    from ..synth import load_truth_pose

    name = "oblique45"
    photo = next(iter(sorted(scene.glob(f"{name}.*[gf]"))), None)
    if photo is None:
        raise click.ClickException(f"{scene}: no {name} photo")
    result = georegister(
        photo,
        scene / "ortho.tif",
        scene / "dem.tif",
        Camera.from_json(scene / "camera.json"),
        ApproxPose.from_json(scene / f"{name}.approx.json"),
        n_landmarks=60,
        seed=0,
        ortho_sigma_m=0.0,
        dem_sigma_m=0.0,
    )
    truth = load_truth_pose(scene / f"{name}.truth.json")
    err = float(np.linalg.norm(result.pose.center[:2] - truth.center[:2]))
    err_r = rotation_angle_deg(result.pose.R, truth.R)
    line = f"{photo.name}: {err:.3f} m horizontal, {err_r:.4f} deg attitude from the truth"
    if not err < _MAX_ERROR_M:
        fail(f"selftest: the sample solve is off ({line}; expected < {_MAX_ERROR_M} m)", 1)
    return line


@click.command("selftest")
@click.option(
    "--data",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Sample scene folder (default: ./sample_imagery or the checkout's, else synthesized).",
)
@click.option(
    "--no-solve", "no_solve", is_flag=True, help="Only compile/load the kernels; no sample solve."
)
@handle_errors
def selftest_command(data: Path | None, no_solve: bool) -> None:
    """Compile every numerical kernel (once; cached) and solve a sample photo."""
    from .solve import _find_sample_imagery

    t_all = time.perf_counter()
    # A bad --data is said before the compiling, not after it.
    found = Path() if no_solve else _find_sample_imagery(data)
    watch = _jit.announce_cold_cache()
    import numba

    before = _jit.cache_state()
    click.echo(f"numba {numba.__version__}, kernel cache: {before.where}")
    if before.known:
        click.echo(f"cached before    = {before.total - len(before.missing)} of {before.total}")
    for step, _modules, warm in WARMERS:
        n0 = watch.compiles
        t0 = time.perf_counter()
        warm()
        how = "compiled" if watch.compiles > n0 else "loaded from the cache"
        click.echo(f"{step:<16s} = {time.perf_counter() - t0:6.2f} s ({how})")
    if not no_solve:
        with tempfile.TemporaryDirectory(prefix="georeg-selftest-") as tmp:
            scene, made = _sample_scene(found, Path(tmp))
            t0 = time.perf_counter()
            line = _solve_sample(scene)
            what = "synthesized scene" if made else "sample solve"
            click.echo(f"{what:<16s} = {time.perf_counter() - t0:6.2f} s, {line}")
    after = _jit.cache_state()
    total = time.perf_counter() - t_all
    if after.known and after.missing:
        fail(
            f"selftest: {len(after.missing)} of {after.total} kernels are not cached "
            f"({', '.join(after.missing[:3])}{' ...' if len(after.missing) > 3 else ''}); "
            f"is {after.where} writable? (NUMBA_CACHE_DIR sets another place)",
            EXIT_INTERNAL,
        )
    n = f"{after.total} of {after.total}" if after.known else "(cache state unknown)"
    click.echo(f"ok: {n} kernels cached in {after.where}; {total:.1f} s")
