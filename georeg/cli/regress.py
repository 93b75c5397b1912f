"""``georeg regress``: run the seeded regression suites (the paper's experiments and beyond)
and write a report folder; with ``--compare OLD_DIR``, test the new run against an old one.

Exit status: 0 ok; 2 bad input or usage; 1 internal error; 3 (``EXIT_REGRESSION``) when
``--compare`` finds a figure worse beyond its noise.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import InputError
from . import (
    dask_options,
    handle_errors,
    writable_dir,
)

__all__ = ["regress_command"]


def _parse_set(values: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for v in values:
        key, sep, val = v.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--set needs KEY=VALUE, got {v!r}")
        k = key.strip()
        if k in out and out[k] != val.strip():
            # The last one won, silently: the report was labelled with one value of two.
            raise InputError(f"--set {k} is given twice ({out[k]}, {val.strip()}): give it once")
        out[k] = val.strip()
    return out


def _check_out(out: Path) -> None:
    """Refuse an ``--out`` folder that holds files and is no report (no ``records.json``):
    the report's files (``records.csv``, ``report.md``, plots) were written among the
    user's, over any of the same name (``--out .``, ``--out ~/data``)."""
    if not out.is_dir() or (out / "records.json").is_file():
        return
    held = sorted(p.name for p in out.iterdir())
    if held:
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise InputError(
            f"--out {out}: a folder that holds other files ({shown}) and no report "
            "(records.json): give a new or empty folder, or an earlier report's to replace it"
        )


@click.command("regress")
@click.option(
    "--suite",
    "suites",
    multiple=True,
    help="Suite to run (repeatable): ivc, table1, ive, breakdown, danger, image. Default: all.",
)
@click.option("--trials", type=click.IntRange(min=1), default=None, help="Trials per setting.")
@click.option("--seed", type=int, default=0, show_default=True, help="Run seed.")
@click.option("--quick", is_flag=True, help="Few trials and a small breakdown grid (CI).")
@click.option(
    "--full",
    is_flag=True,
    help="Many trials and every image-suite level: tighter statistics, a run of hours.",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a suite parameter (e.g. noise_px=2, max_trials=3); labelled in the report.",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    callback=writable_dir,
    help="Report folder (report.html, report.md, records.csv, records.json, PNG plots).",
)
@click.option(
    "--compare",
    "compare_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Old report folder: exit 3 when a figure got worse beyond its noise.",
)
@dask_options
@click.option("--no-progress", is_flag=True, help="No progress bar on stderr.")
@handle_errors
def regress_command(
    suites: tuple[str, ...],
    trials: int | None,
    seed: int,
    quick: bool,
    full: bool,
    overrides: tuple[str, ...],
    out: Path,
    compare_dir: Path | None,
    workers: int,
    scheduler: str | None,
    no_progress: bool,
) -> int:
    """Run the regression suites and write a report folder.

    With --workers N or --scheduler ADDRESS the trials of every suite run as Dask futures, in
    chunks; every trial is seeded by the suite seed and its index, so the records are those
    of a run in this process.
    """
    if quick and full:
        raise InputError("--quick and --full exclude each other")
    overrides_d = _parse_set(overrides)
    _check_out(out)
    from .. import _jit, regress

    regress._plt()  # fail early, with the install hint, when matplotlib is missing
    try:
        old = regress.load(compare_dir) if compare_dir is not None else None
    except InputError as e:
        raise InputError(f"--compare {e}") from None
    # Said at the first compile: a suite's first trial runs the resection at once.
    _jit.announce_cold_cache(_jit.RESECTION_KERNELS, check=False)
    t0 = time.perf_counter()
    result = regress.run(
        suites or None,
        trials=trials,
        seed=seed,
        mode="quick" if quick else "full" if full else "default",
        overrides=overrides_d,
        progress=None if no_progress else regress.stderr_progress,
        workers=workers,
        scheduler=scheduler,
    )
    cmp = regress.compare(old, result) if old is not None else None
    files = regress.write_report(result, out, cmp)
    if cmp is not None:
        regress.write_comparison(cmp, out)
    click.echo(f"report: {files['html']} ({time.perf_counter() - t0:.1f} s)")
    if cmp is not None:
        worse = cmp.regressed
        click.echo(f"compare: {len(cmp.tests)} tests at alpha {cmp.alpha:g}, {len(worse)} worse")
        for t in worse:
            click.echo(
                f"  WORSE {t.suite}/{t.method}/{t.group}: {t.figure} {t.old} -> {t.new} "
                f"(p = {t.p:.2g}, {t.test})"
            )
        if worse:
            raise SystemExit(regress.EXIT_REGRESSION)
    return 0
