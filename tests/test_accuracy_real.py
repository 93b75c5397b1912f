"""Accuracy of georegister on real geodata, against truth that does not come from georeg.

Cases (``tests/accuracy_cases.py``): two Swellendam renders (NGI ortho + SRTM; one nadir, one
~30-degree oblique), one Landsat render (Zion, 1.9 km of relief) solved against the band it
was rendered from (band 3; its cross-band solve against band 4 is tracked by the bench) and
one NGI frame against a mosaic of the other three (leave-one-out, truth =
aerotriangulation). The photos of the renders come from
``tests/independent_render.py``, which shares no code with georeg.

Tolerances are physics-based, not fitted to today's output:

* renders: the reference *is* the truth, so the only error sources are matching and the
  solve: horizontal error <= 0.1 GSD; attitude <= 0.005 degrees (0.1 px of the renders'
  f = 1000 px camera is 0.0057 degrees);
* NGI leave-one-out: the mosaic inherits the other frames' AT and DEM errors (~2 px
  consistency per the data's SOURCE.md): <= 0.5 GSD and <= 0.03 degrees;
* every case: each axis' error within 3 reported standard deviations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import accuracy_cases as ac
import pytest

pytestmark = pytest.mark.shared_data


def _swellendam_nadir(tmp: Path) -> ac.AccuracyCase:
    return ac.swellendam_case(ac.SWELLENDAM_TILES[0], False, "mild", 11)


def _swellendam_oblique(tmp: Path) -> ac.AccuracyCase:
    return ac.swellendam_case(ac.SWELLENDAM_TILES[1], True, "strong", 12, distortion=True)


def _zion_same_band(tmp: Path) -> ac.AccuracyCase:
    return ac.zion_same_band(ac.zion_case(21))


def _ngi(tmp: Path) -> ac.AccuracyCase:
    return ac.ngi_case("05_0184", 31, tmp)


# (builder, data present?, horizontal tolerance in GSD, attitude tolerance in degrees)
CASES: dict[str, tuple[Callable[[Path], ac.AccuracyCase], Callable[[], bool], float, float]] = {
    "swellendam-nadir": (_swellendam_nadir, ac.swellendam_available, 0.1, 0.005),
    "swellendam-oblique": (_swellendam_oblique, ac.swellendam_available, 0.1, 0.005),
    # The cross-band Landsat case (target 0.1 GSD, 0.01 deg) is not met yet: measured 0.14-0.26
    # GSD. It is tracked, with its FAIL, by bench/bench_accuracy.py, not relaxed here. The same
    # photo against its own band is a render whose reference is the truth, as Swellendam's:
    # f = 1000 px, so 0.1 px is 0.0057 degrees.
    "zion-same-band": (_zion_same_band, ac.zion_available, 0.1, 0.005),
    "ngi-leave-one-out": (_ngi, ac.ngi_available, 0.5, 0.03),
}


@pytest.mark.parametrize("name", list(CASES))
def test_pose_accuracy(name: str, tmp_path: Path) -> None:
    build, available, tol_gsd, tol_deg = CASES[name]
    if not available():
        pytest.skip(f"{ac.DATA} absent")
    case = build(tmp_path)
    if case.suite in ("swellendam", "zion"):
        # The renderer's own error budget: coordinate fits far below a millimetre.
        assert case.info["lattice_error"] < 1e-5, case.info
    out = ac.solve(case, "render")
    assert out.ok, out.error
    e = {
        "gsd_m": round(case.gsd_m, 3),
        "horizontal_gsd": round(out.horizontal_m / case.gsd_m, 4),
        "attitude_deg": round(out.attitude_deg, 5),
        "err": {k: round(v, 5) for k, v in out.err.items()},
        "std": {k: round(v, 5) for k, v in out.std.items()},
        "unsupported": out.unsupported,
    }
    assert out.horizontal_m <= tol_gsd * case.gsd_m, e
    assert out.attitude_deg <= tol_deg, e
    for axis, z in out.z_scores().items():
        assert math.isfinite(z) and abs(z) <= 3.0, (axis, e)


@pytest.mark.parametrize("frame", ac.ODM_KEYS)
def test_drone_frame_against_a_coarse_reference(frame: str, tmp_path: Path) -> None:
    """A real drone frame (0.11 m GSD) against a 1 m mosaic of the other three, a GSD ratio
    of about 9, as under a national ortho. Matched at pyramid level 3, the frame sees only
    about 150 x 100 reference cells, and its 12-20 matches carry the mosaic's own error
    (measured on the 0.2 m mosaics, ``ac.reference_error``: a coarser mosaic's cells sit
    where the same EO and DSM put the fine ones). The pose is then known to a few tenths of a
    metre, so the check is that it solves and that each axis lies within 3 of its reported
    std (which includes that reference error)."""
    if not ac.odm_available():
        pytest.skip(f"{ac.DATA} absent")
    case = ac.odm_case(frame, 4000 + ac.ODM_KEYS.index(frame), tmp_path, res=1.0, error_res=0.2)
    out = ac.solve(case, "render")
    assert out.ok, out.error
    e = {k: (round(out.err[k], 4), round(out.std[k], 4)) for k in out.err}
    for axis, z in out.z_scores().items():
        assert math.isfinite(z) and abs(z) <= 3.0, (axis, e)


@pytest.mark.parametrize("frame", ac.ODM_KEYS)
def test_drone_frame_against_a_too_coarse_reference(frame: str, tmp_path: Path) -> None:
    """The same frames against a 2 m mosaic (GSD ratio about 19: 46-55 reference pixels
    across the frame). A solve must then either land within 3 reported std or say that the
    reference is too coarse for the photo, not blame the prior or its heading."""
    if not ac.odm_available():
        pytest.skip(f"{ac.DATA} absent")
    case = ac.odm_case(frame, 5000 + ac.ODM_KEYS.index(frame), tmp_path, res=2.0, error_res=0.2)
    out = ac.solve(case, "render")
    if not out.ok:
        assert "pixels of the reference ortho" in out.error, out.error
        assert "sigma_xy_m" not in out.error.split(" (tried")[0], out.error
        return
    for axis, z in out.z_scores().items():
        assert math.isfinite(z) and abs(z) <= 3.0, (axis, out.err, out.std)


def test_a_photo_too_blurred_to_match_is_not_said_to_have_a_dem_in_feet() -> None:
    """The Swellendam nadir render blurred by a 6 px Gaussian, matched at full resolution:
    nothing matched, and one diagnosis round with the DEM's heights read as feet found a
    consensus of 11 of 146 landmarks, which was taken for proof that the DEM was in feet (an
    InputError). A cause is named only on a consensus of a fifth of the landmarks (the DEM
    really in feet gives over half)."""
    if not ac.swellendam_available():
        pytest.skip(f"{ac.DATA} absent")
    case, photo = _blurred_nadir(6.0)
    # At full resolution (photo_level 0): the automatic level matches this photo at level 2,
    # where it solves (test_blurred_photo_solves_at_its_effective_resolution).
    out = ac.solve(case, "render", photo=photo, photo_level=0)
    if out.ok:  # a solve must then be right within its std
        assert all(abs(z) <= 3.0 for z in out.z_scores().values()), (out.err, out.std)
        return
    assert "look like feet" not in out.error, out.error


def _blurred_nadir(sigma_px: float) -> tuple[ac.AccuracyCase, Any]:
    """The Swellendam nadir render, stretched to 8-bit grey and blurred by a Gaussian of
    ``sigma_px``."""
    import cv2
    import numpy as np

    case = _swellendam_nadir(Path())
    lo, hi = np.percentile(case.photo, [0.5, 99.5])
    grey = (np.clip((case.photo - lo) / (hi - lo), 0.0, 1.0) * 255.0).astype(np.float32)
    return case, cv2.GaussianBlur(grey, (0, 0), sigma_px)


@pytest.mark.parametrize("blur_px", [5.0, 6.0])
def test_blurred_photo_solves_at_its_effective_resolution(blur_px: float) -> None:
    """The Swellendam nadir render (GSD 1.5 m, at level 0 by the GSD rule: the ortho's pixel
    is 2.5e-5 degrees, about 2.5 m) blurred by a Gaussian of 5 or 6 px. At full resolution
    the 5 px photo solved with a z error of 6.6 sigma and the 6 px one matched nothing; its
    edges read as a 4.7-5.6 px blur, whose level is 2 (pixels of 4:
    ``floor(log2(blur / SHARP_PSF_PX))``), where every axis is within 3 reported sigma."""
    if not ac.swellendam_available():
        pytest.skip(f"{ac.DATA} absent")
    import georeg

    case, photo = _blurred_nadir(blur_px)
    kwargs, _ = ac.georegister_kwargs(case, "render")
    res = georeg.georegister(
        photo, case.ortho_path, case.dem_path, case.camera, case.approx, **kwargs
    )
    assert res.photo_level == 2
    assert any("blurred" in w for w in res.warnings), res.warnings
    err = ac.pose_errors(res, case.truth)
    for axis in ac.AXES:
        std = float(res.std[axis])
        assert math.isfinite(std) and abs(err[axis]) <= 3.0 * std, (axis, err, dict(res.std))


def test_the_fit_on_local_contrast_is_used_when_asked_and_said() -> None:
    """The Zion render of band 3 solved against band 4 with ``local_contrast``: it solves,
    each axis within 3 of its std, and RESULT.json says the final fit was on local contrast;
    by default it is not."""
    if not ac.zion_available():
        pytest.skip(f"{ac.DATA} absent")
    import georeg
    from georeg.formats import georeg_result_to_dict

    case = ac.zion_case(21)
    kwargs, _ = ac.georegister_kwargs(case, "render")
    used = {}
    for on in (True, False):
        res = georeg.georegister(
            case.photo,
            case.ortho_path,
            case.dem_path,
            case.camera,
            case.approx,
            local_contrast=on,
            **kwargs,
        )
        used[on] = georeg_result_to_dict(res)["local_contrast"]
    assert used == {True: True, False: False}
    out = ac.solve(case, "render", local_contrast=True)
    assert out.ok, out.error
    for axis, z in out.z_scores().items():
        assert abs(z) <= 3.0, (axis, out.err, out.std)
