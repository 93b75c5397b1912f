"""Reading cost of georeg's tabular readers, and ``georeg resect`` on a large file.

Run ``python bench/bench_readers.py [--rows 10000 100000] [--resect-rows 100000]``.

For each row count, seeded files are written and each reader's best of three wall times is
reported, with its best CPU time (what the read costs when other processes share the machine),
the CPU time per row and the ratio of that to the smallest count's (a linear reader keeps the
time per row flat; a quadratic one multiplies it by the ratio of the counts):

- the correspondence CSV ``id,X,Y,Z,x,y,sigma_px`` (:func:`georeg.formats.read_correspondences`)
  of a synthetic aerial problem (``georeg.problems.aerial_problem``, 70 % good
  correspondences); target: 100,000 rows in under 2 s;
- landmarks as CSV and as a GeoJSON FeatureCollection of Points
  (:func:`georeg.features.landmarks.read_landmarks`);
- a flight's approximate poses as CSV (:func:`georeg.approx.read_approx_csv`; every row's
  position is checked through pyproj), at a tenth of the row counts.

The exit status is 1 when the 100,000-row correspondence read misses its target, a reader's
time per row at the largest count is over ``MAX_PER_ROW_RATIO`` times its smallest count's, or
the resect run fails. Then ``georeg resect`` runs on the ``--resect-rows`` file as a separate
process, the way a user starts it (the ``georeg`` script beside this Python, else ``python -m
georeg.cli``), with a numba cache warmed by a first small run, and its wall time is reported.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from georeg.approx import read_approx_csv
from georeg.features.landmarks import read_landmarks
from georeg.formats import read_correspondences
from georeg.problems import aerial_problem

TARGET_100K_S = 2.0
#: Time per row at the largest count over the smallest count's: 1 for a linear reader, the
#: ratio of the counts (10 by default) for a quadratic one; above this the bench fails.
MAX_PER_ROW_RATIO = 2.5


def write_problem(d: Path, rows: int) -> tuple[Path, Path]:
    """Write ``rows`` correspondences and their camera; return (CSV, camera JSON)."""
    prob = aerial_problem(rows, 0.7, seed=rows)
    lines = ["id,X,Y,Z,x,y,sigma_px"]
    lines += [
        f"L{i},{X[0]:.4f},{X[1]:.4f},{X[2]:.4f},{uv[0]:.4f},{uv[1]:.4f},1.0"
        for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True))
    ]
    csv_path = d / f"corr_{rows}.csv"
    csv_path.write_text("\n".join(lines) + "\n")
    cam = d / "camera.json"
    cam.write_text(json.dumps(prob.camera.to_dict()))
    return csv_path, cam


def write_landmarks_csv(d: Path, rows: int) -> Path:
    """``rows`` landmarks ``id,x,y,z`` on a 1 m grid (every tenth without z)."""
    p = d / f"lm_{rows}.csv"
    lines = ["id,x,y,z"] + [
        f"L{i},{331000 + i % 1000},{6228000 + i // 1000},{'' if i % 10 == 0 else i % 50}"
        for i in range(rows)
    ]
    p.write_text("\n".join(lines) + "\n")
    return p


def write_landmarks_geojson(d: Path, rows: int) -> Path:
    """The same landmarks as a GeoJSON FeatureCollection of Points (id in the feature)."""
    feats = [
        {
            "type": "Feature",
            "id": f"L{i}",
            "geometry": {
                "type": "Point",
                "coordinates": [331000.0 + i % 1000, 6228000.0 + i // 1000, float(i % 50)],
            },
            "properties": {},
        }
        for i in range(rows)
    ]
    p = d / f"lm_{rows}.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return p


def write_approx_csv(d: Path, rows: int) -> Path:
    """``rows`` photos' approximate poses (UTM 34S, heading/pitch/roll)."""
    p = d / f"approx_{rows}.csv"
    lines = ["filename,x,y,z,heading,pitch,roll"] + [
        f"p{i}.jpg,{331000 + i % 1000},{6228000 + i // 1000},1000,{i % 360},0,0"
        for i in range(rows)
    ]
    p.write_text("\n".join(lines) + "\n")
    return p


def time_read(read: Callable[[Path], Any], path: Path, repeat: int = 3) -> tuple[float, float]:
    """Best wall and best CPU time (this process) of ``repeat`` reads of ``path``, seconds.
    On a loaded machine the CPU time is what the read costs, the wall time what it took."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        read(path)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def _command() -> list[str]:
    script = Path(sys.executable).with_name("georeg")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "georeg.cli"]


def time_resect(csv_path: Path, cam: Path) -> tuple[float, int, str]:
    """Wall time, exit status and last stdout line of ``georeg resect`` on the file."""
    t0 = time.perf_counter()
    p = subprocess.run(
        [*_command(), "resect", str(csv_path), "--camera", str(cam), "--seed", "1"],
        capture_output=True,
        text=True,
        check=False,
    )
    dt = time.perf_counter() - t0
    lines = (p.stdout or p.stderr).strip().splitlines()
    return dt, p.returncode, lines[0] if lines else ""


def _readers(d: Path) -> list[tuple[str, Callable[[Path], Any], Callable[[int], Path], int]]:
    """(name, reader, writer of an n-row file, divisor of the row counts)."""
    return [
        ("correspondences CSV", read_correspondences, lambda n: write_problem(d, n)[0], 1),
        ("landmarks CSV", read_landmarks, lambda n: write_landmarks_csv(d, n), 1),
        ("landmarks GeoJSON", read_landmarks, lambda n: write_landmarks_geojson(d, n), 1),
        (
            "approx CSV (pyproj per row)",
            lambda p: read_approx_csv(p, crs="EPSG:32734"),
            lambda n: write_approx_csv(d, n),
            10,
        ),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--resect-rows", type=int, default=100_000)
    args = ap.parse_args(argv)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        print(
            f"{'reader':<28} {'rows':>9} {'read s':>8} {'cpu s':>8} {'cpu us/row':>10} "
            f"{'per-row vs first':>17}"
        )
        for name, read, write, div in _readers(d):
            base: float | None = None
            per = 0.0
            for n in sorted({max(1, r // div) for r in args.rows}):
                t, cpu = time_read(read, write(n))
                per = cpu / n  # CPU: the linearity check holds on a loaded machine too
                base = per if base is None else base
                print(
                    f"{name:<28} {n:>9} {t:>8.3f} {cpu:>8.3f} {per * 1e6:>10.2f} "
                    f"{per / base:>16.2f}x"
                )
                if name.startswith("correspondences") and n == 100_000 and t >= TARGET_100K_S:
                    ok = False
            if base is not None and per / base > MAX_PER_ROW_RATIO:
                print(f"{name}: time per row grows {per / base:.1f}x: not linear")
                ok = False
        print(
            f"target: correspondences, 100000 rows in < {TARGET_100K_S:.0f} s; time per row "
            f"within {MAX_PER_ROW_RATIO}x across counts: {'met' if ok else 'MISSED'}"
        )
        small, cam = write_problem(d, 200)
        time_resect(small, cam)  # warm the numba cache: the big run measures resect, not jit
        big, cam = write_problem(d, args.resect_rows)
        dt, code, first = time_resect(big, cam)
        print(f"georeg resect, {args.resect_rows} rows: {dt:.2f} s (exit {code}): {first}")
        ok = ok and code == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
