"""The camera from the photo's own tags against a calibration: the real DJI drone frames
solved with the SfM camera and with the camera of their XMP tags (no camera file).

    python bench/bench_tag_camera.py [--seeds N]

Cases: the four ODM frames of ``../shared/data`` (skipped without them), each against a 0.2 m
mosaic of the other three and its SfM truth, as in ``bench_accuracy.py``'s drone suite
(``tests/accuracy_cases.py``, ``odm_case``); priors seeded per frame. Each is solved twice
with ``georeg.georegister``: with OpenSfM's self-calibrated camera (the suite's), and with
``camera=None``, the camera of DJI's factory calibration in the frame's XMP
(``georeg.exif_camera``) with its assumed uncertainty in the std.

Printed: per solve the error and the reported std per position axis, the interior term of
the std, and the shares of axes within 1 and 2 std for each camera. A trustworthy std covers
the truth on the tags' camera as on the calibrated one: the tags' camera is 0.1-0.3 % off the
SfM focal length, which moves the camera by decimetres along its range.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import accuracy_cases as ac  # noqa: E402

import georeg  # noqa: E402

AXES = ("x", "y", "z")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=1, help="priors per frame (default 1)")
    args = ap.parse_args()
    if not ac.odm_available():
        print("ODM frames absent (../shared/data): nothing to measure")
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench_tag_camera_"))
    print(
        "| frame | camera | "
        + " | ".join(f"{a} err / std (m)" for a in AXES)
        + " | interior z (m) | time (s) |"
    )
    print("|---|---|" + "---|" * (len(AXES) + 2))
    within: dict[str, list[float]] = {"sfm": [], "tags": []}
    failed = {"sfm": 0, "tags": 0}
    for s in range(args.seeds):
        for i, key in enumerate(ac.ODM_KEYS):
            case = ac.odm_case(key, 4000 + 100 * s + i, tmp)
            kw, _ = ac.georegister_kwargs(case, "render")
            photo = ac.ORTHORITY / "odm" / "images" / f"{key}.tif"
            for label, cam, ph in (("sfm", case.camera, case.photo), ("tags", None, photo)):
                t0 = time.perf_counter()
                try:
                    res = georeg.georegister(
                        ph, case.ortho_path, case.dem_path, cam, case.approx, **kw
                    )
                except georeg.GeoregError as e:
                    failed[label] += 1
                    print(f"| {key[-4:]} s{s} | {label} | failed: {str(e)[:80]} |")
                    continue
                dt = time.perf_counter() - t0
                err = ac.pose_errors(res, case.truth)
                inter = res.std_terms.get("interior", {})
                within[label] += [abs(err[a]) / res.std[a] for a in AXES]
                cells = " | ".join(f"{err[a]:+.3f} / {res.std[a]:.3f}" for a in AXES)
                print(
                    f"| {key[-4:]} s{s} | {label} | {cells} | {inter.get('z', 0.0):.3f} | "
                    f"{dt:.1f} |"
                )
    print()
    print("| camera | axes | within 1 std | within 2 std | failed solves |")
    print("|---|---|---|---|---|")
    for label, r in within.items():
        n = len(r)
        one = sum(v <= 1 for v in r) / n if n else math.nan
        two = sum(v <= 2 for v in r) / n if n else math.nan
        print(f"| {label} | {n} | {one:.0%} | {two:.0%} | {failed[label]} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
