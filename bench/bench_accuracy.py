"""Accuracy benchmark of georegister on real geodata with truth independent of georeg.

    python bench/bench_accuracy.py [--quick] [--seeds N] [--no-memory]

Suites (``tests/accuracy_cases.py``): Swellendam renders (NGI ortho + SRTM, nadir and
25-30 degree oblique, random heading, photometric changes, with and without lens distortion),
cross-band Landsat renders (Zion; band 3 photo, band 4 reference; each photo also solved
against band 3 as a control), NGI frames against a mosaic of the other three (AT truth) and
ODM drone frames against a mosaic of the other three (SfM truth). Each photo is solved with
``prediction="render"`` and ``prediction="plane"`` in the same run (when georegister takes
``prediction``; else once with today's default), the first case once untimed first, so that
neither side's time includes loading numba's kernels.

Prints Markdown: a table per suite (for the leave-one-out suites also the share of each
photo that the mosaic of the other frames covers), a summary with PASS/FAIL against the
targets, a coverage table (fraction of solves with |error / std| <= 1 and <= 2 per axis) and
the peak memory of a solve on the normal reference next to one on a ~10x larger (upsampled)
reference. Failures are counted and shown, never dropped. Numbers georeg does not report yet
are printed as "-". Progress goes to stderr. Needs ``../shared/data``; writes only to a
temporary directory.
"""

from __future__ import annotations

import argparse
import math
import pickle
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import accuracy_cases as ac  # noqa: E402

SUITES = ("swellendam", "zion", "ngi", "odm")
#: Suites whose reference is a mosaic of the other frames (one per frame, whatever the seed).
LEAVE_ONE_OUT = ("ngi", "odm")
TITLES = {
    "swellendam": "Swellendam renders (NGI ortho + SRTM)",
    "zion": "Cross-band Landsat renders (Zion, b3 photo vs b4 reference)",
    "ngi": "NGI leave-one-out (AT truth)",
    "odm": "Drone frames leave-one-out (SfM truth)",
}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- case lists -------------------------------------------------------------------------------


def case_specs(quick: bool, seeds: int, tmp: Path) -> Iterator[tuple[str, Callable[[], Any]]]:
    """(suite, builder) for every case; builders are called lazily (renders take seconds)."""
    if ac.swellendam_available():
        if quick:
            configs = [
                (ac.SWELLENDAM_TILES[0], False, "mild"),
                (ac.SWELLENDAM_TILES[1], True, "strong"),
            ]
        else:
            configs = [
                (tile, obl, var)
                for tile in ac.SWELLENDAM_TILES
                for obl in (False, True)
                for var in ("mild", "strong")
            ]
        for k in range(1 if quick else seeds):
            for i, (tile, obl, var) in enumerate(configs):
                seed = 1000 + 100 * k + i
                yield (
                    "swellendam",
                    (
                        lambda t=tile, o=obl, v=var, s=seed: ac.swellendam_case(
                            t, o, v, s, distortion=s % 2 == 1
                        )
                    ),
                )
    if ac.zion_available():
        variants = ["mild"] if quick else ["mild", "strong", "mild", "strong"]
        for k in range(1 if quick else seeds):
            for i, var in enumerate(variants):
                seed = 2000 + 100 * k + i
                yield "zion", (lambda v=var, s=seed: ac.zion_case(s, v))
    if ac.ngi_available():
        keys = ac.NGI_KEYS[1:2] if quick else ac.NGI_KEYS
        for k in range(1 if quick else seeds):
            for i, key in enumerate(keys):
                seed = 3000 + 100 * k + i
                yield "ngi", (lambda kk=key, s=seed: ac.ngi_case(kk, s, tmp))
    if ac.odm_available():
        keys = ac.ODM_KEYS[1:2] if quick else ac.ODM_KEYS
        for k in range(1 if quick else seeds):
            for i, key in enumerate(keys):
                seed = 4000 + 100 * k + i
                yield "odm", (lambda kk=key, s=seed: ac.odm_case(kk, s, tmp))


# -- formatting -------------------------------------------------------------------------------


def f(v: float | None, nd: int = 3) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def med(vals: list[float]) -> float | None:
    return float(np.median(vals)) if vals else None


def worst(vals: list[float]) -> float | None:
    return float(np.max(vals)) if vals else None


def verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("PASS" if ok else "FAIL")


def suite_table(
    suite: str, rows: list[tuple[ac.Outcome, ac.Outcome | None]], has_plane: bool
) -> None:
    print(f"\n### {TITLES[suite]}\n")
    print(
        "| case | GSD (m) | horiz (m) | horiz (GSD) | vert (m) | att max (deg) | err/CRB "
        "| time (s) | plane horiz (GSD) | plane att (deg) | plane time (s) | time render/plane |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r, p in rows:
        c = r.case
        g = c.gsd_m
        if r.ok:
            cells = [
                f(r.horizontal_m),
                f(r.horizontal_m / g, 4),
                f(r.err["z"]),
                f(r.attitude_deg, 5),
                f(r.crb_ratio(), 2),
            ]
        else:
            cells = [f"FAILED: {r.error[:60]}", "-", "-", "-", "-"]
        if p is not None and p.ok:
            pc = [
                f(p.horizontal_m / g, 4),
                f(p.attitude_deg, 5),
                f(p.seconds, 2),
                f(r.seconds / p.seconds, 2),
            ]
        elif p is not None:
            pc = [f"FAILED: {p.error[:40]}", "-", f(p.seconds, 2), "-"]
        else:
            pc = ["-"] * 4
        print(
            f"| {c.name} | {f(g, 3)} | "
            + " | ".join(cells)
            + f" | {f(r.seconds, 2)} | "
            + " | ".join(pc)
            + " |"
        )
    ok = [r for r, _ in rows if r.ok]
    fails = len(rows) - len(ok)
    hg = [r.horizontal_m / r.case.gsd_m for r in ok]
    att = [r.attitude_deg for r in ok]
    crb = [x for x in (r.crb_ratio() for r in ok) if x is not None]
    print(
        f"\n{len(rows)} solves, **{fails} failed**; horizontal median {f(med(hg), 4)} / worst "
        f"{f(worst(hg), 4)} GSD; attitude median {f(med(att), 5)} / worst {f(worst(att), 5)} deg; "
        f"err/CRB median {f(med(crb), 2)}"
        + ("" if has_plane else "; local-plane comparison not run (--no-plane)")
    )
    covers: dict[str, float] = {}
    for r, _ in rows:
        if "reference_cover" in r.case.info:
            covers[r.case.name.split(" s")[0]] = r.case.info["reference_cover"]
    if covers:
        print(
            "reference mosaic covers "
            + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(covers.items()))
            + " of the photo (at the true pose): the matches lie in that part only"
        )
        c = rows[0][0].case
        print(
            f"reference error against the truth (measured, accuracy_cases.reference_error): "
            f"{c.ortho_sigma_m:.3g} m per axis, {100 * c.frame_correlation:.0f} % of its variance "
            "common to a frame; given as ortho_sigma_m, frame_correlation, dem_sigma_m = 0"
        )
        core, tail = c.info.get("reference_tail", (math.nan, math.nan))
        s0 = [r.std_terms.get("sigma0", math.nan) for r, _ in rows if r.ok and r.std_terms]
        print(
            f"its core (1.4826 MAD about each frame's median) {core:.3g} m per axis, "
            f"{100 * tail:.0f} % of the patches beyond 3 of it (0.3 % for a Gaussian), a tail "
            "the consensus rejects only in part; the solves' a-posteriori sigma0 median "
            f"{f(med(s0), 2)} (under 1: the stated sigmas exceed what the residuals show)"
        )
    if has_plane:
        pok = [p for _, p in rows if p is not None and p.ok]
        ratios = [r.seconds / p.seconds for r, p in rows if p and r.ok and p.ok]
        pf = sum(1 for _, p in rows if p is not None and not p.ok)
        phg = [p.horizontal_m / p.case.gsd_m for p in pok]
        print(
            f"plane: {pf} failed; horizontal median {f(med(phg), 4)} / worst "
            f"{f(worst(phg), 4)} GSD; median time render/plane {f(med(ratios), 2)}"
        )


def same_band_table(rows: list[tuple[ac.Outcome, ac.Outcome, ac.Outcome | None]]) -> None:
    """The Zion photos solved against band 3 as well (:func:`accuracy_cases.zion_same_band`),
    and against band 4 with ``local_contrast``, next to their band-4 solves: what the band
    pair costs, against the pipeline's own error, and what the fit on local contrast changes
    (accuracy and the coverage of its std)."""
    has_lc = any(lc is not None for _, _, lc in rows)
    print("\n#### Controls: the same photos against their own band (b3 -> b3)", end="")
    print(", and against band 4 with local_contrast\n" if has_lc else "\n")
    head = ["b3->b4", "b3->b3"] + (["b3->b4 local contrast"] if has_lc else [])
    print("| case | " + " | ".join(f"{h} horiz (GSD) | {h} err/CRB" for h in head) + " |")
    print("|---|" + "---|---|" * len(head))
    for row in rows:
        g = row[0].case.gsd_m
        cells = []
        for o in row[: len(head)]:
            if o is None or not o.ok:
                cells += ["FAILED" if o is not None else "-", "-"]
            else:
                cells += [f(o.horizontal_m / g, 4), f(o.crb_ratio(), 2)]
        print(f"| {row[0].case.name} | " + " | ".join(cells) + " |")
    line = []
    for j, label in enumerate(head):
        outs = [row[j] for row in rows if row[j] is not None]
        ok = [o for o in outs if o is not None and o.ok]
        hg = [o.horizontal_m / o.case.gsd_m for o in ok]
        crb = [x for x in (o.crb_ratio() for o in ok) if x is not None]
        z = np.abs([v for o in ok for v in o.z_scores().values()])
        cover = (
            f", within 1 / 2 sd {100 * np.mean(z <= 1):.0f} / {100 * np.mean(z <= 2):.0f} %"
            if z.size
            else ""
        )
        line.append(
            f"{label}: {len(outs) - len(ok)} failed, horizontal median {f(med(hg), 4)} / worst "
            f"{f(worst(hg), 4)} GSD, err/CRB median {f(med(crb), 2)}{cover}"
        )
    print("\n" + "; ".join(line))
    print(
        "Same photos, DEM, poses and noise: the difference between b3->b4 and b3->b3 is what "
        "the two bands differ by (their content, any band-to-band displacement), not the "
        "pipeline."
    )


def targets(
    results: dict[str, list[tuple[ac.Outcome, ac.Outcome | None]]], has_plane: bool
) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) rows."""
    out: list[tuple[str, str, str]] = []

    def ok_of(s: str) -> list[ac.Outcome]:
        return [r for r, _ in results.get(s, []) if r.ok]

    def nfail(s: str) -> int:
        return sum(1 for r, _ in results.get(s, []) if not r.ok)

    if results.get("swellendam"):
        rs = ok_of("swellendam")
        hg = [r.horizontal_m / r.case.gsd_m for r in rs]
        att = [r.attitude_deg for r in rs]
        fl = nfail("swellendam")
        out.append(
            (
                "Swellendam: median horizontal <= 0.05 GSD",
                f(med(hg), 4),
                verdict(fl == 0 and bool(hg) and med(hg) <= 0.05),
            )
        )
        out.append(
            (
                "Swellendam: worst horizontal <= 0.1 GSD",
                f(worst(hg), 4) + (f" ({fl} failed)" if fl else ""),
                verdict(fl == 0 and bool(hg) and worst(hg) <= 0.1),
            )
        )
        out.append(
            (
                "Swellendam: attitude <= 0.005 deg (worst)",
                f(worst(att), 5),
                verdict(fl == 0 and bool(att) and worst(att) <= 0.005),
            )
        )
    if results.get("zion"):
        rs = ok_of("zion")
        fl = nfail("zion")
        hg = [r.horizontal_m / r.case.gsd_m for r in rs]
        att = [r.attitude_deg for r in rs]
        out.append(
            (
                "Landsat: horizontal <= 0.1 GSD (worst)",
                f(worst(hg), 4) + (f" ({fl} failed)" if fl else ""),
                verdict(fl == 0 and bool(hg) and worst(hg) <= 0.1),
            )
        )
        out.append(
            (
                "Landsat: attitude <= 0.01 deg (worst)",
                f(worst(att), 5),
                verdict(fl == 0 and bool(att) and worst(att) <= 0.01),
            )
        )
    if results.get("ngi"):
        rs = ok_of("ngi")
        fl = nfail("ngi")
        hg = [r.horizontal_m / r.case.gsd_m for r in rs]
        att = [r.attitude_deg for r in rs]
        out.append(
            (
                "NGI: every frame <= 0.5 GSD",
                f(worst(hg), 4) + (f" ({fl} failed)" if fl else ""),
                verdict(fl == 0 and bool(hg) and worst(hg) <= 0.5),
            )
        )
        out.append(
            (
                "NGI: every frame <= 0.03 deg",
                f(worst(att), 5),
                verdict(fl == 0 and bool(att) and worst(att) <= 0.03),
            )
        )
    if results.get("odm"):
        pairs = results["odm"]
        if has_plane:
            rh = [r.horizontal_m / r.case.gsd_m for r, p in pairs if r.ok]
            ph = [p.horizontal_m / p.case.gsd_m for _, p in pairs if p is not None and p.ok]
            rf = sum(1 for r, _ in pairs if not r.ok)
            pf = sum(1 for _, p in pairs if p is not None and not p.ok)
            good = rf <= pf and bool(rh) and bool(ph) and med(rh) <= 1.1 * med(ph)
            out.append(
                (
                    "Drone: no worse than plane (median horiz, failures)",
                    f"{f(med(rh), 3)} vs {f(med(ph), 3)} GSD; {rf} vs {pf} failed",
                    verdict(good),
                )
            )
        else:
            out.append(("Drone: no worse than today", "not compared (--no-plane)", "-"))
    for s in SUITES:
        if not results.get(s):
            continue
        crb = [x for x in (r.crb_ratio() for r in ok_of(s)) if x is not None]
        out.append(
            (
                f"{s}: pose error / CRB <= 1.5 (median)",
                f(med(crb), 2) if crb else "- (no crb_std)",
                verdict(None if not crb else med(crb) <= 1.5),
            )
        )
    return out


def _interval(z: NDArray[np.float64], limit: float) -> str:
    from georeg.regress import _wilson  # the regression report's interval

    lo, hi = _wilson(int(np.sum(z <= limit)), int(z.size))
    lo, hi = max(lo, 0.0), min(hi, 1.0)
    return f"{lo:.0%}-{hi:.0%}"


def coverage(all_ok: list[ac.Outcome]) -> tuple[list[str], bool | None]:
    lines = [
        "| axis | n | abs(err/std) <= 1 | 95 % interval | abs(err/std) <= 2 | 95 % interval |",
        "|---|---|---|---|---|---|",
    ]
    good = True
    for a in ac.AXES:
        z = np.array([abs(r.z_scores()[a]) for r in all_ok])
        if z.size == 0:
            return lines, None
        f1, f2 = float(np.mean(z <= 1)), float(np.mean(z <= 2))
        good &= f2 >= 0.95 and 0.60 <= f1 <= 0.75
        lines.append(
            f"| {a} | {z.size} | {f1:.0%} | {_interval(z, 1)} | {f2:.0%} | {_interval(z, 2)} |"
        )
    # A leave-one-out frame keeps its reference, and so the reference's error, over every
    # seed (the seeds change the photometry and the prior): its solves are not independent.
    refs = {
        (r.case.suite, r.case.name.rsplit(" s", 1)[0])
        for r in all_ok
        if r.case.suite in LEAVE_ONE_OUT
    }
    n_loo = sum(r.case.suite in LEAVE_ONE_OUT for r in all_ok)
    lines.append(
        f"\nIntervals: Wilson 95 % for the true share, from n solves taken as independent "
        f"(a correct std puts 68 % within 1 sd; the 60-75 % band spans -1.7 / +1.5 binomial "
        f"sd at n = 100). They are too narrow: the {n_loo} leave-one-out solves hold only "
        f"{len(refs)} distinct references, whose errors each frame's seeds share."
    )
    return lines, good


# -- memory -----------------------------------------------------------------------------------


def _rss_mb(field: str) -> float:
    """``VmRSS`` or ``VmHWM`` (peak) of this process in MB from /proc (Linux), else the
    getrusage peak. ``ru_maxrss`` alone would not do: Linux carries it over from the forking
    parent across exec, so a child would report the bench's own peak."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    # ru_maxrss is in kilobytes on Linux.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory_child(job: Path, ortho: str) -> None:
    """Run one solve from a pickled case; print RSS before, peak RSS during, time, ok."""
    import georeg  # noqa: F401  (imported before the baseline)

    case = pickle.loads(job.read_bytes())
    case.ortho_path = Path(ortho)
    base = _rss_mb("VmRSS")
    try:
        # Reset the peak so that it is the solve's ("5" = clear the high-water mark).
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass
    t0 = time.perf_counter()
    out = ac.solve(case, "render")
    dt = time.perf_counter() - t0
    print(f"{base:.1f} {_rss_mb('VmHWM'):.1f} {dt:.2f} {int(out.ok)} {out.error[:80]!r}")


def upsampled_reference(src: Path, dst: Path, factor: float) -> tuple[int, int]:
    """Write ``src`` upsampled by ``factor`` per axis (bilinear) as a tiled deflate GeoTIFF."""
    import rasterio
    from rasterio.enums import Resampling

    with rasterio.open(src) as ds:
        h, w = int(ds.height * factor), int(ds.width * factor)
        prof = ds.profile.copy()
        prof.update(
            width=w,
            height=h,
            transform=ds.transform * ds.transform.scale(ds.width / w, ds.height / h),
            compress="deflate",
            tiled=True,
            blockxsize=512,
            blockysize=512,
        )
        with rasterio.open(dst, "w", **prof) as out:
            # Band by band: the whole upsampled RGBA would be ~130 MB in memory at once.
            for b in range(1, ds.count + 1):
                out.write(ds.read(b, out_shape=(h, w), resampling=Resampling.bilinear), b)
    return w, h


def extended_reference(src: Path, dst: Path, factor: float) -> tuple[int, int]:
    """Write ``src`` inside a raster ``factor`` times wider and taller at the same resolution
    (the original in the middle, mirrored copies around it: real texture everywhere), tiled
    deflate GeoTIFF. The photo's footprint stays in the original part."""
    import rasterio
    from affine import Affine

    with rasterio.open(src) as ds:
        h0, w0 = ds.height, ds.width
        h, w = int(h0 * factor), int(w0 * factor)
        pr, pc = (h - h0) // 2, (w - w0) // 2
        t = ds.transform
        prof = ds.profile.copy()
        prof.update(
            width=w,
            height=h,
            transform=t * Affine.translation(-pc, -pr),
            compress="deflate",
            tiled=True,
            blockxsize=512,
            blockysize=512,
        )
        with rasterio.open(dst, "w", **prof) as out:
            for b in range(1, ds.count + 1):
                band = ds.read(b)
                out.write(np.pad(band, ((pr, h - h0 - pr), (pc, w - w0 - pc)), "symmetric"), b)
    return w, h


def memory_section(tmp: Path) -> None:
    print("\n## Memory (peak RSS of one solve, separate processes)\n")
    if not ac.swellendam_available():
        print("Swellendam data absent: skipped.")
        return
    case = ac.swellendam_case(ac.SWELLENDAM_TILES[0], False, "mild", 77)
    job = tmp / "memjob.pkl"
    job.write_bytes(pickle.dumps(case))
    src = case.ortho_path
    big = tmp / "ortho_10x.tif"
    wide = tmp / "ortho_10x_extent.tif"
    log("writing the 10x references ...")
    w, h = upsampled_reference(src, big, math.sqrt(10.0))
    extended_reference(src, wide, math.sqrt(10.0))
    print("| reference | pixels | RSS before (MB) | peak RSS in the solve (MB) | solve (s) | ok |")
    print("|---|---|---|---|---|---|")
    peaks = []
    import rasterio

    labels = (("normal", src), ("10x extent, same resolution", wide), ("10x upsampled", big))
    for label, path in labels:
        with rasterio.open(path) as ds:
            npx = ds.width * ds.height
        cmd = [sys.executable, __file__, "--memory-child", str(job), str(path)]
        p = subprocess.run(cmd, capture_output=True, text=True, check=False)
        try:
            base, peak, secs, ok, _ = p.stdout.strip().splitlines()[-1].split(" ", 4)
            peaks.append(float(peak))
            print(
                f"| {label} {path.name} | {npx / 1e6:.1f} M | {float(base):.0f} | "
                f"{float(peak):.0f} | {secs} | {'yes' if ok == '1' else 'no'} |"
            )
        except (ValueError, IndexError):
            print(
                f"| {label} | {npx / 1e6:.1f} M | - | - | - | "
                f"child failed: {p.stderr.strip()[-120:]} |"
            )
    if len(peaks) == 3:
        print(
            "\nMemory flat on the 10x larger reference (peak <= 1.2 x normal): "
            f"{verdict(peaks[1] <= 1.2 * peaks[0])} ({peaks[1] / peaks[0]:.2f}x). On the 10x "
            f"upsampled one ({w}x{h} px, pixels 3.2x finer) the solve reads the finer pixels its "
            f"photo can use: {peaks[2] / peaks[0]:.2f}x."
        )


# -- main -------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one case per suite configuration family")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per case configuration (full run)")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory comparison")
    ap.add_argument(
        "--no-plane",
        action="store_true",
        help="skip the local-plane comparison runs (no time ratio; about half the wall time)",
    )
    ap.add_argument("--memory-only", action="store_true", help="only the memory comparison")
    ap.add_argument("--memory-child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.memory_child:
        memory_child(Path(a.memory_child[0]), a.memory_child[1])
        return
    if a.memory_only:
        memory_section(Path(tempfile.mkdtemp(prefix="georeg_bench_mem_")))
        return
    if not ac.DATA.is_dir():
        print(f"{ac.DATA} absent: nothing to benchmark.")
        return
    import dataclasses
    import inspect

    import georeg

    accepted = set(inspect.signature(georeg.georegister).parameters)
    if hasattr(georeg, "SolveOptions"):  # keyword shortcuts for its fields
        accepted |= {f.name for f in dataclasses.fields(georeg.SolveOptions)}
    has_plane = "prediction" in accepted and not a.no_plane
    render = "render" if has_plane else None  # None: georegister's default prediction
    tmp = Path(tempfile.mkdtemp(prefix="georeg_bench_acc_"))
    results: dict[str, list[tuple[ac.Outcome, ac.Outcome | None]]] = {}
    t_start = time.perf_counter()
    build_errors: list[str] = []
    # Zion: (b3 -> b4, b3 -> b3, b3 -> b4 on local contrast)
    controls: list[tuple[ac.Outcome, ac.Outcome, ac.Outcome | None]] = []
    for suite, build in case_specs(a.quick, a.seeds, tmp):
        t0 = time.perf_counter()
        try:
            case = build()
        except Exception as e:  # a case that cannot be built is shown, not dropped
            build_errors.append(f"{suite}: {type(e).__name__}: {e}")
            log(f"[{suite}] build failed: {e}")
            continue
        tb = time.perf_counter() - t0
        if not results:
            # Untimed: the first solve of a process loads numba's cached kernels (about half
            # a second), which would count against whichever side ran first.
            ac.solve(case, render)
            if has_plane:
                ac.solve(case, "plane")
        r = ac.solve(case, render)
        p = ac.solve(case, "plane") if has_plane else None
        results.setdefault(suite, []).append((r, p))
        if suite == "zion":
            same = ac.solve(ac.zion_same_band(case), render)
            lc = (
                ac.solve(case, render, local_contrast=True)
                if "local_contrast" in accepted
                else None
            )
            controls.append((r, same, lc))
        msg = (
            f"h={r.horizontal_m / case.gsd_m:.3f} GSD att={r.attitude_deg:.4f}"
            if r.ok
            else r.error[:80]
        )
        log(f"[{suite}] {case.name}: built {tb:.1f}s, solved {r.seconds:.1f}s: {msg}")
    has_crb = any(r.crb_std for rs in results.values() for r, _ in rs)
    print(f"# georeg accuracy benchmark ({'quick' if a.quick else f'full, {a.seeds} seeds'})\n")
    print(
        f"local-plane comparison: {'yes' if has_plane else 'skipped (plane columns -)'}; "
        f"`crb_std`: {'yes' if has_crb else 'not yet (-)'}; "
        f"wall time {time.perf_counter() - t_start:.0f} s"
    )
    if build_errors:
        print("\nCases that could not be built: " + "; ".join(build_errors))
    for s in SUITES:
        if results.get(s):
            suite_table(s, results[s], has_plane)
        if s == "zion" and controls:
            same_band_table(controls)
    all_ok = [r for rs in results.values() for r, _ in rs if r.ok]
    n_all = sum(len(rs) for rs in results.values())
    print(f"\n## Coverage of the reported std ({len(all_ok)} successful of {n_all} solves)\n")
    lines, cov_ok = coverage(all_ok)
    print("\n".join(lines))
    print("\nPer suite (all six axes pooled):\n")
    print("| suite | n | abs(err/std) <= 1 | abs(err/std) <= 2 | rms err/std |")
    print("|---|---|---|---|---|")
    for s in SUITES:
        ok = [r for r, _ in results.get(s, []) if r.ok]
        if ok:
            z = np.abs([[r.z_scores()[x] for x in ac.AXES] for r in ok])
            print(
                f"| {s} | {len(ok)} | {np.mean(z <= 1):.0%} | {np.mean(z <= 2):.0%} | "
                f"{np.sqrt(np.mean(z**2)):.2f} |"
            )
    print("\nPer suite and axis, abs(err/std) <= 1 / <= 2:\n")
    print("| suite | " + " | ".join(ac.AXES) + " |")
    print("|---|" + "---|" * len(ac.AXES))
    for s in SUITES:
        ok = [r for r, _ in results.get(s, []) if r.ok]
        if ok:
            z = np.abs([[r.z_scores()[x] for x in ac.AXES] for r in ok])
            cells = [f"{np.mean(z[:, i] <= 1):.0%} / {np.mean(z[:, i] <= 2):.0%}" for i in range(6)]
            print(f"| {s} | " + " | ".join(cells) + " |")
    rows = targets(results, has_plane)
    rows.append(
        (
            "Coverage: abs(err/std) <= 2 in >= 95 %, <= 1 in 60-75 % (every axis)",
            "table above",
            verdict(cov_ok),
        )
    )
    times = [r.seconds for s in ("swellendam", "zion") for r, _ in results.get(s, []) if r.ok]
    ptimes = [
        p.seconds for s in ("swellendam", "zion") for _, p in results.get(s, []) if p and p.ok
    ]
    if has_plane:
        tv = verdict(bool(times) and bool(ptimes) and med(times) <= 1.1 * med(ptimes))
        rows.append(
            (
                "Time per 800x800 photo no worse than plane (median, <= 1.1x)",
                f"{f(med(times), 2)} s vs {f(med(ptimes), 2)} s",
                tv,
            )
        )
    else:
        rows.append(
            (
                "Time per 800x800 photo (today ~2.5 s)",
                f"{f(med(times), 2)} s median",
                verdict(bool(times) and med(times) <= 2.75),
            )
        )
    print("\n## Targets\n")
    print("| target | measured | verdict |")
    print("|---|---|---|")
    for t, m, v in rows:
        print(f"| {t} | {m} | {v} |")
    if not a.no_memory:
        memory_section(tmp)


if __name__ == "__main__":
    main()
