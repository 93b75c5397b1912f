"""``georeg solve`` on seven user mistakes, each built from the sample scene in a tmp dir.

They all used to end in the same "only 0 landmarks matched ... ambiguous" line. Now the
safe fixes solve, with the pose checked against the truth: a DEM in feet that says so, a
prior 1 km off (the retry with a wider prior), a heading 180 degrees off (the retry with it
flipped), and a camera 6 km up whose view covers the whole reference. The rest fail with
exit status 2 and a line naming the cause: a DEM in feet that does not say so, z given as
height above ground, a photo of another place, and --ortho and --dem swapped. A few tests
call the pure checks of :mod:`georeg.diagnose` on their own (cases a solve cannot reach
cheaply). ``docs/conventions.md`` ("When a solve fails") describes the checks and retries.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS as RioCRS
from result_schema import read_valid
from solve_cli import run_solve, solve_error

from georeg.camera import Camera, Pose
from georeg.cli import main
from georeg.diagnose import (
    COARSE_DEM_CELLS,
    FOOT_M,
    US_SURVEY_FOOT_M,
    Attempt,
    angles_in_radians,
    dem_too_coarse,
    footprint_uncovered,
    nothing_matched,
    ortho_looks_like_dem,
    photo_size_mismatch,
    reference_too_coarse,
)
from georeg.errors import InputError
from georeg.geo.raster import read_dem
from georeg.geo.scene import dem_height_unit
from georeg.rotation import rotation_angle_deg
from georeg.synth import load_truth_pose, synthesize

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def _prior_off(stdout: str, retry: str) -> tuple[float, float]:
    """From the WARNING line of a solve that needed ``retry``: how far off (m, heading deg)
    it says the approximate pose was."""
    lines = [ln for ln in stdout.splitlines() if ln.startswith("WARNING: nothing matched")]
    assert len(lines) == 1, stdout
    m = re.search(
        rf"solved {re.escape(retry)}: the approximate pose is (\d+) m and (\d+) deg "
        r"\(heading\) off; check it",
        lines[0],
    )
    assert m, lines[0]
    return float(m.group(1)), float(m.group(2))


def _off(approx: dict[str, Any], truth: Pose) -> tuple[float, float]:
    """How far (m horizontally, heading deg) the APPROX.json ``approx`` is from the truth."""
    dm = math.hypot(approx["x"] - truth.center[0], approx["y"] - truth.center[1])
    h = truth.heading_pitch_roll()[0]
    return dm, abs((approx["heading"] - h + 180.0) % 360.0 - 180.0)


def _approx(tmp: Path, name: str, **changes: float) -> Path:
    """The sample photo ``name``'s APPROX.json with ``changes``, written to ``tmp``."""
    d = json.loads((SAMPLE / f"{name}.approx.json").read_text())
    d.update(changes)
    p = tmp / f"{name}.approx.json"
    p.write_text(json.dumps(d))
    return p


def _dem(tmp: Path, z: np.ndarray, unit: str | None = None, crs: Any = None) -> Path:
    """A GeoTIFF on the sample DEM's grid holding heights ``z`` (band unit ``unit``)."""
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        prof = dict(ds.profile)
    prof.update(width=z.shape[1], height=z.shape[0])
    if crs is not None:
        prof["crs"] = RioCRS.from_user_input(crs)
    p = tmp / "dem_mistaken.tif"
    with rasterio.open(p, "w", **prof) as ds:
        ds.write(z.astype(np.float32), 1)
        if unit is not None:
            ds.set_band_unit(1, unit)
    return p


def _sample_heights() -> np.ndarray:
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        return np.asarray(ds.read(1))


def _check_pose(out: Path, truth: Pose, max_xy_m: float) -> None:
    """RESULT.json, valid against its schema, with a pose within ``max_xy_m`` metres of the
    truth, horizontally and in z (so z is in metres), and within 0.05 degrees in attitude."""
    d = read_valid(out)
    c = d["center"]
    est = Pose.from_heading_pitch_roll(
        [c["x"], c["y"], c["z"]], d["heading_deg"], d["pitch_deg"], d["roll_deg"]
    )
    assert math.hypot(c["x"] - truth.center[0], c["y"] - truth.center[1]) < max_xy_m, c
    assert abs(c["z"] - truth.center[2]) < max_xy_m, c
    assert rotation_angle_deg(est.R, truth.R) < 0.05


# -- 1. a DEM in feet ---------------------------------------------------------------------------


# A DEM in centimetres (a LiDAR DEM as int32 cm) said so by its band unit was read as metres
# before: the camera 'below the terrain ... are the heights in centimetres?'.
@pytest.mark.parametrize(("unit", "metres"), [("ft", FOOT_M), ("cm", 0.01)])
def test_dem_in_feet_tagged_is_converted(
    unit: str, metres: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = _dem(tmp_path, _sample_heights() / metres, unit=unit)
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(
        capsys, SAMPLE / "nadir.jpg", SAMPLE / "nadir.approx.json", dem=dem, out=out
    )
    assert code == 0, err
    # Solved, and the conversion is said on stdout and in RESULT.json.
    said = f"{dem}: heights in {unit} (band unit), converted to metres"
    assert f"WARNING: {said}" in stdout
    assert said in json.loads(out.read_text())["warnings"]
    # The nadir photo's GSD is about 1.2 m; z comes out in metres, not feet.
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def test_dem_height_unit_from_band_unit_or_vertical_crs(tmp_path: Path) -> None:
    z = _sample_heights()[:20, :20]
    assert dem_height_unit(SAMPLE / "dem.tif").metres == 1.0  # unstated: metres
    assert not dem_height_unit(SAMPLE / "dem.tif").stated
    assert dem_height_unit(_dem(tmp_path, z, unit="ft")).metres == FOOT_M
    for unit, metres in [("cm", 0.01), ("Millimetres", 0.001), ("decimeter", 0.1), ("km", 1e3)]:
        assert dem_height_unit(_dem(tmp_path, z, unit=unit)).metres == metres
    # NAVD88 height (ftUS): the vertical part of a compound CRS.
    u = dem_height_unit(_dem(tmp_path, z, crs="EPSG:32734+6360"))
    assert u.stated and u.metres == pytest.approx(US_SURVEY_FOOT_M)
    with pytest.raises(InputError, match="band unit 'm' and the vertical CRS's unit"):
        dem_height_unit(_dem(tmp_path, z, unit="m", crs="EPSG:32734+6360"))


def test_dem_in_untagged_feet_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Read as metres, the feet put the terrain under oblique45's camera (z 998 m) at 1190 m.
    dem = _dem(tmp_path, _sample_heights() / FOOT_M)
    code, _, err = run_solve(
        capsys, SAMPLE / "oblique45.jpg", SAMPLE / "oblique45.approx.json", dem=dem
    )
    line = solve_error(code, err)
    assert f"{dem}: the heights look like feet, not metres" in line
    assert "z=998.1 m) is below the terrain under it (1190.5)" in line
    assert f"gdal_edit -units ft {dem}" in line


def test_dem_in_untagged_decimetres_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An int16 DEM in decimetres (as some national DEMs come) with no unit tag puts the
    terrain under the nadir camera (z 1998 m) at about 2200 m: it was named as 'is z height
    above ground?'. A round with the heights read as decimetres now matches and names them;
    tagged 'dm', the same file solves."""
    dem = _dem(tmp_path, np.round(_sample_heights() * 10.0))
    code, _, err = run_solve(capsys, dem=dem)
    line = solve_error(code, err)
    assert f"{dem}: the heights look like decimetres, not metres" in line
    assert f"gdal_edit -units dm {dem}" in line
    assert "is z height above ground" not in line
    with rasterio.open(dem, "r+") as ds:
        ds.set_band_unit(1, "dm")
    out = tmp_path / "r.json"
    code, _, err = run_solve(capsys, dem=dem, out=out)
    assert code == 0, err
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def test_untagged_dem_in_a_feet_crs_is_named_when_nothing_matches(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample rasters in a transverse Mercator in US survey feet (a state plane's kind),
    the DEM's heights in those feet without a unit tag: read as metres nothing matches (the
    camera stays above the terrain, so the below-terrain diagnosis does not fire; before,
    'no part of the photo matched'); read as the CRS's feet it solves, and the error says so."""
    import rasterio.warp

    ftus = "+proj=tmerc +lat_0=-34 +lon_0=20.5 +k=0.9999 +x_0=200000 +units=us-ft +ellps=WGS84"
    out = {}
    for name, scale in (("ortho", None), ("dem", 3937.0 / 1200.0)):
        with rasterio.open(SAMPLE / f"{name}.tif") as ds:
            tr, w, h = rasterio.warp.calculate_default_transform(
                ds.crs, ftus, ds.width, ds.height, *ds.bounds
            )
            prof = dict(ds.profile, crs=ftus, transform=tr, width=w, height=h)
            prof.update(compress="deflate", photometric="rgb" if name == "ortho" else None)
            data = np.zeros((ds.count, h, w), np.float32)
            rasterio.warp.reproject(ds.read().astype(np.float32), data, src_transform=ds.transform,
                                    src_crs=ds.crs, dst_transform=tr, dst_crs=ftus)  # fmt: skip
        if scale is not None:
            data *= np.float32(scale)
        out[name] = tmp_path / f"{name}_ftus.tif"
        with rasterio.open(out[name], "w", **{k: v for k, v in prof.items() if v is not None}) as o:
            o.write(data.astype(prof["dtype"]))
    # The nadir photo (z 1998 m) stays above the heights in feet read as metres (< 1400).
    code, _, err = run_solve(
        capsys,
        SAMPLE / "nadir.jpg",
        SAMPLE / "nadir.approx.json",
        dem=out["dem"],
        ortho=out["ortho"],
    )
    line = solve_error(code, err)
    assert f"{out['dem']}: the heights look like US survey feet" in line
    assert "nothing matched with them read as metres" in line
    assert f"gdal_edit -units ftUS {out['dem']}" in line


def test_undeclared_nodata_is_told_from_deep_terrain() -> None:
    """The lowest value is taken for an undeclared nodata value only when it is <= -999 and
    1000 below every other value: sea-floor depths (continuous) and a low valley are not."""
    from georeg.diagnose import undeclared_dem_nodata

    ok = np.ones((50, 50), bool)
    sea = np.linspace(-5000.0, 300.0, 2500).reshape(50, 50)  # continuous down to -5000
    assert undeclared_dem_nodata("d.tif", sea, ok, False) is None
    valley = np.full((50, 50), 200.0)
    valley[:5] = -420.0  # the Dead Sea shore, 620 m below the rest
    assert undeclared_dem_nodata("d.tif", valley, ok, False) is None
    void = np.full((50, 50), 200.0)
    void[:2, :3] = -9999.0
    cause = undeclared_dem_nodata("d.tif", void, ok, True)
    assert cause is not None and "6 cell(s)" in cause and "hold -9999" in cause
    assert "gdal_edit -a_nodata -9999 d.tif" in cause and "--dem-nodata" not in cause
    assert undeclared_dem_nodata("d.tif", void, ok & (void != -9999.0), True) is None


# -- 2. a prior 1 km off ------------------------------------------------------------------------


def test_prior_1km_off_solves_with_a_wider_prior(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    approx = _approx(tmp_path, "nadir", x=a["x"] + 1000.0)  # sigma_xy_m stays 100
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    assert "matching round 1 (retry with sigma_xy_m widened to 500): 40/40 landmarks" in err
    assert "heading flipped" not in err  # the first retry solved it
    # The cause is named: how far off the prior was, on stdout and in RESULT.json.
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    off_m, off_deg = _prior_off(stdout, "with sigma_xy_m widened to 500")
    want_m, want_deg = _off(json.loads(approx.read_text()), truth)
    assert want_m > 900.0 and abs(off_m - want_m) < 2.0 and abs(off_deg - want_deg) < 1.0
    assert any("sigma_xy_m widened" in w for w in json.loads(out.read_text())["warnings"])
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


# -- 3. a heading 180 degrees off ---------------------------------------------------------------


def test_heading_flipped_solves_with_the_flipped_retry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    approx = _approx(tmp_path, "nadir", heading=a["heading"] + 180.0)
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    assert f"matching round 1 (retry with the heading flipped to {a['heading']:g})" in err
    off_m, off_deg = _prior_off(stdout, f"with the heading flipped to {a['heading']:g}")
    want_m, want_deg = _off(
        json.loads(approx.read_text()), load_truth_pose(SAMPLE / "nadir.truth.json")
    )
    assert want_deg > 170.0 and abs(off_deg - want_deg) < 1.0 and abs(off_m - want_m) < 2.0
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def test_an_oblique_photo_given_as_nadir_names_the_tilt(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The 30 degree oblique sample with a prior of pitch and roll 0 (a tilted mount left out)
    solves by the wider prior's retry; the warning said only how far the position and
    heading were off, and now names the tilt too."""
    approx = _approx(tmp_path, "oblique30", pitch=0.0, roll=0.0)
    out = tmp_path / "R.json"
    many = ("--landmark-count", "150")  # 40 are too few that far off
    code, stdout, err = run_solve(capsys, SAMPLE / "oblique30.jpg", approx, out=out, extra=many)
    assert code == 0, err
    truth = load_truth_pose(SAMPLE / "oblique30.truth.json")
    pitch, roll = truth.heading_pitch_roll()[1:]
    m = re.search(r"its pitch (\d+) deg and roll (\d+) deg off; check it", stdout)
    assert m, stdout
    assert abs(float(m.group(1)) - abs(pitch)) <= 1.0 and abs(float(m.group(2)) - abs(roll)) <= 1.0
    _check_pose(out, truth, 5.5)  # 3 sigma of its std (x, y, z 1.4-1.8 m)


@pytest.mark.parametrize("turn", ["+90", "90 - heading"])
def test_a_heading_a_quarter_turn_off_solves_with_its_retry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], turn: str
) -> None:
    """The nadir photo's prior with its heading turned by 90 degrees (a camera mounted across
    the flight line, given the aircraft's heading) or given as 90 - heading (counted
    counter-clockwise from east): both ended as 'the approximate position may be off'."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    h = a["heading"]
    wrong = (h + 90.0) % 360.0 if turn == "+90" else (90.0 - h) % 360.0
    approx = _approx(tmp_path, "nadir", heading=wrong)
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    said = (
        f"solved with the heading turned by -90 deg to {h:g} (a camera mounted across"
        if turn == "+90"
        else f"solved with the heading as 90 - heading, {h:g} (an angle counted counter-clockwise"
    )
    assert said in stdout, stdout
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


@pytest.mark.parametrize("mistake", ["pitch sign", "pitch and roll swapped", "omega phi kappa"])
def test_a_tilt_in_another_convention_solves_with_its_retry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mistake: str
) -> None:
    """The 30 degree oblique sample with its prior's pitch given with the other sign, with
    pitch and roll swapped, or with its omega, phi, kappa as heading, pitch, roll: 'no part of
    the photo matched the reference'. The retry of that convention solves, and the warning
    names it."""
    from georeg import opk_from_hpr

    a = json.loads((SAMPLE / "oblique30.approx.json").read_text())
    p, r = a["pitch"], a["roll"]
    o, f, k = opk_from_hpr(a["heading"], p, r)
    wrong = {
        "pitch sign": {"pitch": -p},
        "pitch and roll swapped": {"pitch": r, "roll": p},
        "omega phi kappa": {"heading": k, "pitch": f, "roll": o},  # kappa as the heading
    }[mistake]
    approx = _approx(tmp_path, "oblique30", **wrong)
    out = tmp_path / "R.json"
    many = ("--landmark-count", "150")  # 40 are too few this far off, as for the nadir prior
    code, stdout, err = run_solve(capsys, SAMPLE / "oblique30.jpg", approx, out=out, extra=many)
    assert code == 0, err
    said = {
        "pitch sign": f"solved with the pitch's sign reversed to {p:g} (a pitch counted the",
        "pitch and roll swapped": f"solved with pitch and roll swapped to {p:g}, {r:g} (another",
        "omega phi kappa": "solved with the heading, pitch and roll read as kappa, phi, omega",
    }[mistake]
    assert said in stdout, stdout
    _check_pose(out, load_truth_pose(SAMPLE / "oblique30.truth.json"), 5.5)


def test_kappa_given_as_heading_solves_with_the_reversed_retry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The nadir photo's kappa (about -heading) given as its heading, 21 degrees off: it
    ended as 'the approximate position may be off by more than 3 sigma_xy_m'."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    approx = _approx(tmp_path, "nadir", heading=-a["heading"])
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    assert f"(retry with the heading's sense reversed to {a['heading']:g} (a kappa" in err
    assert "a kappa or a counter-clockwise yaw given as heading?" in stdout
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


# -- 4. z given as height above ground ----------------------------------------------------------


def test_z_as_height_above_ground_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A scene 2000 m higher (the photo is the same: camera and terrain rise together), and z
    # given as the camera's height above the ground under it instead of in the DEM's datum.
    dem = _dem(tmp_path, _sample_heights() + 2000.0)
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    terrain = float(read_dem(dem).sample([a["x"]], [a["y"]])[0][0])
    agl = a["z"] - (terrain - 2000.0)
    code, _, err = run_solve(
        capsys, SAMPLE / "nadir.jpg", _approx(tmp_path, "nadir", z=agl), dem=dem
    )
    line = solve_error(code, err)
    assert f"camera height z={agl:.1f} m is below the terrain ({terrain:.1f} m" in line
    assert "is z height above ground? give it in the DEM's vertical datum" in line
    # Feet could have put the camera above this terrain too: the diagnosis ruled them out.
    assert "(diagnosis with the DEM's heights read as feet)" in err
    assert "feet" not in line


def test_dem_in_centimetres_is_named_not_z_above_ground(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Heights no terrain has: the error asked whether z was height above ground.
    dem = _dem(tmp_path, _sample_heights() * 100.0)
    code, _, err = run_solve(capsys, SAMPLE / "nadir.jpg", SAMPLE / "nadir.approx.json", dem=dem)
    line = solve_error(code, err)
    assert "higher than any terrain on Earth: are the DEM's heights in centimetres" in line
    assert "height above ground" not in line


def test_angles_in_radians_are_hinted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The nadir photo's heading, pitch, roll in radians: the error named only the position
    # and the height, never the angles; then only as a maybe. One round with them read as
    # radians now matches, and the error says they are.
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    rad = {k: math.radians(a[k]) for k in ("heading", "pitch", "roll")}
    code, _, err = run_solve(capsys, SAMPLE / "nadir.jpg", _approx(tmp_path, "nadir", **rad))
    line = solve_error(code, err)
    assert (
        "heading, pitch, roll (APPROX.json, --approx-xyzhpr) 0.18415, -0.0732689, -0.0544717 "
        "look like radians: read as degrees nothing matched, read as radians (10.6, -4.2, "
        "-3.1 degrees)"
    ) in line, line
    assert line.endswith("give them in degrees"), line


def test_heading_off_within_its_sigma_solves_by_turning_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A heading 21 degrees off (the sample's prior turned by 25 away from its truth's 15),
    with the prior's sigma_angle_deg 10: templates rendered at the prior's heading do not
    follow a photo turned that far, so the first round found nothing; the retries turn the
    heading in 20 degree steps up to the 3 sigma the prior allows, and the warning says how
    far off the heading was."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    approx = _approx(tmp_path, "nadir", heading=a["heading"] + 25.0, sigma_angle_deg=10.0)
    out = tmp_path / "r.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    assert "matching round 1 (retry with the heading turned by -20 deg to 15.551" in err
    assert re.search(
        r"WARNING: nothing matched with the approximate pose as given; solved with the "
        r"heading turned by -20 deg to 15.551: the approximate pose is \d+ m and 21 deg "
        r"\(heading\) off",
        stdout,
    ), stdout
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def test_height_off_within_its_sigma_solves_by_scaling_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The prior's z 35 % too high above the ground, with a sigma_z_m that admits it: the
    templates, rendered at that scale, did not match (matching follows about 20 %); the
    retries scale the height above the ground by 1.3 steps within 3 sigma_z_m, and the
    warning says how far off z was."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        ground = float(next(ds.sample([(a["x"], a["y"])]))[0])
    z = ground + 1.35 * (truth.center[2] - ground)
    approx = _approx(tmp_path, "nadir", z=z, sigma_z_m=300.0)
    out = tmp_path / "r.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    assert "matching round 1 (retry with the height above the ground " in err
    m = re.search(r"its z (\d+) m too high; check it", stdout)
    assert m is not None, stdout
    assert abs(int(m.group(1)) - (z - truth.center[2])) <= 2, (m.group(0), z - truth.center[2])
    _check_pose(out, truth, 1.0)


def test_which_retries_a_prior_gets() -> None:
    from georeg.pipeline import ApproxPose
    from georeg.pipeline.priors import _priors

    a = ApproxPose("EPSG:32734", 0.0, 0.0, 1000.0, 350.0, 0.0, 0.0, 50.0, 100.0, 14.0)
    names = [n for _, n in _priors(a, 800.0)]
    turns = [n for n in names if "heading turned" in n and "flight line" not in n]
    # 3 sigma = 42 deg: +-20 and +-40, wrapping through north.
    assert turns == [
        "with the heading turned by +20 deg to 10",
        "with the heading turned by -20 deg to 330",
        "with the heading turned by +40 deg to 30",
        "with the heading turned by -40 deg to 310",
    ]
    # 800 m +- 300 m above the ground: 1040 and 615 m (x 1.3, / 1.3), not 1352 or 473.
    heights = [n for n in names if "height above the ground" in n]
    assert heights == [
        "with the height above the ground 1040 m (z 1240)",
        "with the height above the ground 615 m (z 815.385)",
    ]
    assert names[0] == "as given" and names.index(heights[-1]) < names.index(
        "with sigma_xy_m widened to 250"
    )
    # Tight sigmas: the retries as before.
    tight = replace(a, sigma_z_m=20.0, sigma_angle_deg=2.0)
    assert not any(
        ("turned" in n and "flight line" not in n) or "height" in n
        for _, n in _priors(tight, 800.0)
    )
    # A search candidate (a full covariance): its grid covered headings and heights.
    cand = replace(a, pose_cov=np.eye(6))
    assert not any("turned" in n or "height" in n for _, n in _priors(cand, 800.0))
    # Quarter turns after the flipped and reversed headings (350 + 90 = 80, 350 - 90 = 260,
    # 90 - 350 = 100), none within 3 sigma of a heading tried (with 14 deg, 100 is of 80).
    five = [n for _, n in _priors(replace(a, sigma_angle_deg=5.0), 800.0)]
    quarter = [n for n in five if "90" in n and "heading" in n]
    assert [n for n in names if "90" in n and "heading" in n] == quarter[:2]
    assert quarter == [
        "with the heading turned by +90 deg to 80 (a camera mounted across the flight line?)",
        "with the heading turned by -90 deg to 260 (a camera mounted across the flight line?)",
        "with the heading as 90 - heading, 100 (an angle counted counter-clockwise from east?)",
    ]
    assert five.index(quarter[0]) > five.index("with the heading flipped to 170")
    # Heading 45: -90 (315) is the reversed heading, 90 - 45 the heading itself: not again.
    h45 = [n for _, n in _priors(replace(a, heading=45.0), 800.0) if "90" in n]
    assert h45 == [
        "with the heading turned by +90 deg to 135 (a camera mounted across the flight line?)"
    ]
    # A nadir prior gets no tilt retries; a tilted one its other conventions.
    assert not any("pitch" in n or "roll" in n for n in names)
    tilted = replace(a, pitch=30.0, roll=-10.0, sigma_angle_deg=5.0)
    tilt = [
        (t.pitch, t.roll, n)
        for t, n in _priors(tilted, 800.0)
        if "sign reversed" in n or "swapped" in n
    ]
    assert [(p, r) for p, r, _ in tilt] == [(-30.0, -10.0), (30.0, 10.0), (-10.0, 30.0)]
    assert tilt[0][2] == "with the pitch's sign reversed to -30 (a pitch counted the other way?)"
    # A roll of 1 deg reversed is within 3 sigma of the prior: not retried.
    slight = replace(tilted, roll=1.0)
    assert [n for _, n in _priors(slight, 800.0) if "roll's sign" in n] == []
    assert not any("pitch" in n for _, n in _priors(replace(cand, pitch=30.0), 800.0))
    # Its angles read as omega, phi, kappa, in order and with kappa first: the attitude those
    # give, as heading, pitch, roll.
    from georeg import hpr_from_opk

    opk = [(t, n) for t, n in _priors(tilted, 800.0) if "omega" in n]
    assert [n for _, n in opk] == [
        "with the heading, pitch and roll read as omega, phi, kappa (an omega, phi, kappa?)",
        "with the heading, pitch and roll read as kappa, phi, omega (an omega, phi, kappa?)",
    ]
    for (t, _), angles in zip(opk, [(350.0, 30.0, -10.0), (-10.0, 30.0, 350.0)], strict=True):
        h, p, r = hpr_from_opk(*angles)
        assert (t.heading, t.pitch, t.roll) == pytest.approx((h % 360.0, p, r))


def test_angles_in_radians_hint_only_when_radians_would_change_them() -> None:
    assert angles_in_radians((200.0, 45.0, 1.5), 5.0) == ""  # degrees beyond 2 pi
    assert angles_in_radians((0.05, 0.02, -0.01), 5.0) == ""  # as radians within 1 sigma
    assert "(-171.9, 0.0, 0.0)" in angles_in_radians((-3.0, 0.0, 0.0), 5.0)


# -- 5. a photo of another place ----------------------------------------------------------------


def test_photo_of_another_place_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A textured landscape that no camera pose can see in the reference: smoothed noise of
    # the sample photo's size, mean and contrast (its mirror image is named as such, below).
    img = cv2.imread(str(SAMPLE / "nadir.jpg"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    rng = np.random.default_rng(17)
    field = cv2.GaussianBlur(rng.standard_normal(img.shape).astype(np.float32), (0, 0), 3.0)
    field = img.mean() + field * (img.std() / field.std())
    photo = tmp_path / "elsewhere.jpg"
    cv2.imwrite(str(photo), np.clip(field, 0, 255).astype(np.uint8))
    code, _, err = run_solve(capsys, photo, SAMPLE / "nadir.approx.json")
    line = solve_error(code, err)
    assert "no part of the photo matched the reference: is it the right photo / area?" in line
    assert (
        "tried the prior as given, with sigma_xy_m widened to 500, with the heading flipped to"
        in line
    )
    assert "of 40 landmarks matched; most common reasons: " in line
    for retry in ("sigma_xy_m widened to 500", "the heading flipped to"):
        assert f"matching round 1 (retry with {retry}" in err


@pytest.mark.parametrize(("how", "flip"), [("left to right", 1), ("top to bottom", 0)])
def test_a_mirror_image_photo_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], how: str, flip: int
) -> None:
    """Film scanned from its wrong side (emulsion down) gives a mirror image, which no pose
    sees: it ended in 'no part of the photo matched ... is it the right photo / area?'. Once
    nothing matched, one round with the photo mirrored (and one with it mirrored and the
    heading flipped, which is the photo mirrored top to bottom) names it, and nothing is
    written."""
    photo = tmp_path / "scan.jpg"
    cv2.imwrite(str(photo), cv2.flip(cv2.imread(str(SAMPLE / "nadir.jpg")), flip))
    result = tmp_path / "r.json"
    code, _, err = run_solve(capsys, photo, SAMPLE / "nadir.approx.json", out=result)
    line = solve_error(code, err)
    head = f"georeg: error: the photo is a mirror image: as it is nothing matched, mirrored {how} "
    assert line.startswith(head)
    assert "film scanned from its wrong side?" in line
    assert f"-{'flop' if flip else 'flip'} OUT" in line
    assert f"matching round 1 (diagnosis, photo mirrored {how})" in err
    assert not result.exists()


def test_a_negative_photo_solves_with_its_tones_inverted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A film negative scanned as it is (or a band whose contrast runs against the
    reference's) matches nothing: it ended in 'no part of the photo matched the reference'.
    One round with its tones inverted now finds the pose, which holds for the file as it is
    (the same pixels), and the result warns of it."""
    photo = tmp_path / "negative.jpg"
    cv2.imwrite(str(photo), 255 - cv2.imread(str(SAMPLE / "nadir.jpg")))
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, photo, SAMPLE / "nadir.approx.json", out=out)
    assert code == 0, err
    assert "matching round 1 (diagnosis, photo's tones inverted)" in err
    assert (
        "WARNING: nothing matched with the photo as it is; solved with its tones inverted" in stdout
    )
    assert any("tones inverted" in w for w in read_valid(out)["warnings"])
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def _camera_scaled(tmp: Path, k: float) -> Path:
    """The sample camera with its focal length k times the true one."""
    cam = json.loads((SAMPLE / "camera.json").read_text())
    cam["focal_px"] = cam["focal_px"] * k
    p = tmp / f"camera_x{k:g}.json"
    p.write_text(json.dumps(cam))
    return p


@pytest.mark.parametrize("k", [0.7, 1.4])
def test_a_focal_length_far_off_is_named_with_the_height(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], k: float
) -> None:
    """A camera file of another lens (focal length 0.7 or 1.4 times the true one) scales the
    photo by more than matching follows, beyond the height retries of a prior with sigma_z
    50 m: it ended in 'the approximate position may be off by more than 3 sigma_xy_m'. Rounds
    with the height above the ground scaled now find the scale, and the error names both
    causes, with the focal length that would agree with the prior's height (the true one
    within what the prior's z error explains: it is 36 m off of 1780 m, 2 %)."""
    cam = _camera_scaled(tmp_path, k)
    out = tmp_path / "r.json"
    code, _, err = run_solve(capsys, extra=("--camera", str(cam)), out=out)
    line = solve_error(code, err)
    assert line.startswith("georeg: error: the photo's scale is off: nothing matched at the prior")
    assert "Either z is off by that much" in line and "the camera's focal length is" in line
    m = re.search(r"focal_px [\d.]+ would be ([\d.]+)", line)
    assert m is not None, line
    true_f = json.loads((SAMPLE / "camera.json").read_text())["focal_px"]
    assert abs(float(m.group(1)) / true_f - 1.0) < 0.05
    assert not out.exists()


def test_a_focal_length_somewhat_off_solves_and_the_warning_names_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A focal length 0.8 times the true one is within what matching follows: the photo
    solves with the camera 0.8 times as high above the ground, and the warning that the
    pose is far from the prior in z names the focal length among the causes, with the value
    that would agree with the prior."""
    out = tmp_path / "r.json"
    # With 150 landmarks (40 match too few at this scale, and the scale diagnosis names it).
    extra = ("--camera", str(_camera_scaled(tmp_path, 0.8)), "--landmark-count", "150")
    code, _, err = run_solve(capsys, extra=extra, out=out)
    assert code == 0, err
    warn = next(
        w for w in read_valid(out)["warnings"] if "sigma from the approximate pose in z" in w
    )
    assert "the camera's focal length (the solved height above the ground is 0.8" in warn
    m = re.search(r"focal_px [\d.]+ for ([\d.]+)\?", warn)
    assert m is not None, warn
    true_f = json.loads((SAMPLE / "camera.json").read_text())["focal_px"]
    assert abs(float(m.group(1)) / true_f - 1.0) < 0.05


def test_a_dithered_bilevel_photo_solves_after_a_low_pass(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A scan saved as a bilevel TIFF (Floyd-Steinberg dithered by Pillow) has dots where the
    photo had grey: a default solve matched 0 of 150 landmarks ("no part of the photo
    matched"). Low-passed first, it solves, and the result says so."""
    from PIL import Image

    photo = tmp_path / "bilevel.tif"
    Image.open(SAMPLE / "nadir.jpg").convert("1").save(photo)
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, photo, out=out)
    assert code == 0, err
    warns = read_valid(out)["warnings"]
    assert any("2 grey levels only (a dithered or halftone scan?)" in w for w in warns), warns
    _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 1.0)


def test_an_already_undistorted_photo_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A photo an SfM tool exported undistorted, given with its camera's original lens
    distortion (here k1 -0.12, which moves the border by tens of pixels): the pose that came
    out was far off, its std not covering it (an ODM drone frame: 29 GSD), or nothing
    matched. Fitting the final matches without the distortion now decides, and the error
    says so; the photo as the camera took it (rendered by the independent renderer) solves."""
    import independent_render as ir

    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    cam = {"focal_px": 725.5, "size": [750, 500], "distortion": {"k1": -0.12, "k2": 0.02}}
    cam_path = tmp_path / "camera.json"
    cam_path.write_text(json.dumps(cam))
    camera = Camera(725.5, size=(750, 500), distortion={"k1": -0.12, "k2": 0.02})
    r = ir.render(
        ir.Ortho(SAMPLE / "ortho.tif"), ir.Dem(SAMPLE / "dem.tif"), "EPSG:32734",
        ir.PinholeCamera.from_camera(camera), truth.R, truth.center, supersample=2,
    )  # fmt: skip
    taken = np.clip(r.image, 0, 255).astype(np.uint8)
    K = np.array([[725.5, 0, 374.5], [0, 725.5, 249.5], [0, 0, 1]])
    flat = cv2.undistort(taken, K, np.array([-0.12, 0.02, 0.0, 0.0, 0.0]))
    for name, img in (("taken.png", taken), ("undistorted.png", flat)):
        cv2.imwrite(str(tmp_path / name), img)
    out = tmp_path / "r.json"
    code, _, err = run_solve(
        capsys, tmp_path / "taken.png", extra=("--camera", str(cam_path)), out=out
    )
    assert code == 0, err
    _check_pose(out, truth, 6.0)  # 3 sigma of this solve's std (x, y, z 1.4-2.0 m)
    out.unlink()
    code, _, err = run_solve(
        capsys, tmp_path / "undistorted.png", extra=("--camera", str(cam_path)), out=out
    )
    line = solve_error(code, err)
    assert line.startswith("georeg: error: the photo looks already undistorted: with the camera's")
    assert "give the camera without distortion for this photo, or the original photo" in line
    assert not out.exists()


def test_dem_with_a_hole_under_most_of_the_photo_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A DEM with a nodata void under most of the nadir photo: the error names the DEM and
    how little of the footprint it covers, not 'is it the right photo / area?' (most
    landmarks fell on nodata, whatever the prior)."""
    z = _sample_heights().astype(np.float32)
    z[150:450, 150:450] = np.nan  # 1.5 km square under the camera, of a ~2 km footprint
    dem = _dem(tmp_path, z)
    with rasterio.open(dem, "r+") as ds:
        ds.nodata = float("nan")
    code, _, err = run_solve(capsys, SAMPLE / "nadir.jpg", SAMPLE / "nadir.approx.json", dem=dem)
    line = solve_error(code, err)
    assert re.search(
        r"the reference covers too little of the photo's footprint at the approximate pose: "
        rf"{re.escape(str(dem))} has heights under only \d+ % of it",
        line,
    ), line
    assert "gdal_fillnodata" in line and "right photo" not in line
    assert "on nodata" in line


def test_footprint_uncovered_names_the_raster_short_of_data() -> None:
    assert footprint_uncovered(0.9, 0.6, "dem.tif", "ortho.tif") is None
    msg = footprint_uncovered(0.9, 0.3, "dem.tif", "ortho.tif")
    assert msg is not None and "ortho.tif has valid pixels under only 30 %" in msg
    assert "dem.tif" not in msg
    given = Attempt("as given", 40, 0, "on nodata (30)")
    assert nothing_matched([given], 500.0, uncovered=msg).startswith(msg + " (tried the prior")


def test_reference_too_coarse_is_named_only_under_its_threshold() -> None:
    # 1500 px at 1.2 m across a 20 m reference: 90 reference pixels, under 96.
    msg = reference_too_coarse((1500, 1000), 1.2, 20.0)
    assert msg is not None and msg.startswith("the photo covers only about 90x60 pixels")
    assert "17x coarser" in msg and "at most about 12 m pixels" in msg
    assert reference_too_coarse((1500, 1000), 1.2, 12.0) is None  # 100 across
    given = Attempt("as given", 12, 2, "ambiguous (8)")
    out = nothing_matched([given], 500.0, requested=150, coarse=msg)
    assert out.startswith(msg + " (tried the prior as given")
    # Few landmarks in a small footprint: the coarseness is the cause, not --landmark-count.
    assert "--landmark-count" not in out


def test_dem_too_coarse_is_hinted_only_under_its_threshold() -> None:
    msg = dem_too_coarse(3.4, 30.0, "dem.tif")
    assert msg.startswith("; or the DEM may be too coarse for this photo: dem.tif has 30 m cells")
    assert "about 3 across the photo's footprint" in msg and "a finer DEM" in msg
    assert dem_too_coarse(COARSE_DEM_CELLS + 0.1, 30.0, "dem.tif") == ""
    assert dem_too_coarse(math.nan, 30.0, "dem.tif") == ""


def test_dem_cells_across_a_nadir_footprint() -> None:
    """A nadir camera H = 800 m above a flat DEM of 25 m cells, f = 1000 px, 1200 x 900 px:
    the middle column (899 px) spans 899 * 800 / 1000 = 719.2 m on the ground, 28.8 cells;
    the middle row is longer. Turning the camera (heading 30 deg) changes neither."""
    from types import SimpleNamespace

    from affine import Affine

    from georeg.geo.gridmap import GridMap
    from georeg.geo.viewing import HeightGrid
    from georeg.pipeline.solve import _dem_cells_across

    z = np.full((200, 200), 100.0, dtype=np.float32)
    grid = HeightGrid(z, GridMap.affine(Affine(25.0, 0, 0.0, 0, -25.0, 5000.0)))
    scene = SimpleNamespace(dem=grid)
    cam = Camera(1000.0, (599.5, 449.5), (1200, 900))
    for heading in (0.0, 30.0):
        pose = Pose.from_heading_pitch_roll((2500.0, 2500.0, 900.0), heading, 0.0, 0.0)
        cells, cell_m = _dem_cells_across(pose, cam, scene)  # type: ignore[arg-type]
        assert cells == pytest.approx(899 * 0.8 / 25.0, rel=1e-6)
        assert cell_m == pytest.approx(25.0, rel=1e-6)
    # An oblique whose top row looks above the horizon: no footprint to count.
    high = Pose.from_heading_pitch_roll((2500.0, 2500.0, 900.0), 0.0, 70.0, 0.0)
    assert math.isnan(_dem_cells_across(high, cam, scene)[0])  # type: ignore[arg-type]


def test_a_reference_too_coarse_for_the_photo_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample ortho averaged to 20 m cells: the nadir photo's 1000 px short side spans
    about 62 of them, above the 48 below which a solve is refused outright but too few to
    tell landmarks apart. A solve either succeeds (within a 20 m cell) or names the
    reference's coarseness, not the prior."""
    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        k = 20
        shape = (ds.count, ds.height // k, ds.width // k)
        a = ds.read(out_shape=shape, resampling=rasterio.enums.Resampling.average)
        prof = {
            "driver": "GTiff",
            "dtype": "uint8",
            "count": ds.count,
            "width": shape[2],
            "height": shape[1],
            "crs": ds.crs,
            "transform": ds.transform * ds.transform.scale(k, k),
        }
    ortho = tmp_path / "ortho_20m.tif"
    with rasterio.open(ortho, "w", **prof) as ds:
        ds.write(a)
    out = tmp_path / "r.json"
    code, _, err = run_solve(capsys, ortho=ortho, out=out)
    if code == 0:
        _check_pose(out, load_truth_pose(SAMPLE / "nadir.truth.json"), 20.0)
        return
    line = solve_error(code, err)
    assert "the photo covers only about " in line and "20 m, 16x coarser" in line, line
    assert "too few to tell landmarks apart" in line and "sigma_xy_m" not in line.split("(")[0]


# -- 6. --ortho and --dem swapped ---------------------------------------------------------------


@pytest.mark.parametrize("case", ["swapped", "ortho-as-dem"])
def test_ortho_and_dem_swapped_is_named(case: str, capsys: pytest.CaptureFixture[str]) -> None:
    ortho, dem = SAMPLE / "ortho.tif", SAMPLE / "dem.tif"
    ortho_arg, dem_arg = (dem, ortho) if case == "swapped" else (ortho, ortho)
    code, _, err = run_solve(
        capsys, SAMPLE / "nadir.jpg", SAMPLE / "nadir.approx.json", ortho=ortho_arg, dem=dem_arg
    )
    line = solve_error(code, err)
    if case == "swapped":
        assert f"{dem} looks like a DEM (one float32 band of heights 180-488 m)" in line
    else:
        assert f"{ortho} looks like an orthophoto (3 uint8 bands, values " in line
    assert line.endswith("--ortho and --dem swapped?")


# -- 7. a camera 6 km up ------------------------------------------------------------------------


def test_camera_6km_up_sees_all_of_the_reference(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # From 6300 m the photo (about 6.1 x 4.1 km on the ground) covers the whole 3 x 3 km
    # reference: none of its border rays meets the DEM.
    camera = Camera.from_json(SAMPLE / "camera.json")
    truth = Pose.from_heading_pitch_roll([331500.0, 6228500.0, 6300.0], 15.0, 0.0, 1.0)
    photo = tmp_path / "high.jpg"
    synthesize(
        SAMPLE / "ortho.tif",
        SAMPLE / "dem.tif",
        camera,
        truth,
        photo,
        noise_std=2.0,
        blur_sigma=0.5,
        seed=1,
        colour=True,
    )
    approx = tmp_path / "high.approx.json"
    approx.write_text(
        json.dumps(
            {
                "crs": "EPSG:32734",
                "x": 331440.0,
                "y": 6228560.0,
                "z": 6270.0,
                "heading": 19.0,
                "pitch": -3.0,
                "roll": 3.0,
            }
        )
    )
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, photo, approx, out=out)
    assert code == 0, err
    _check_pose(out, truth, 2.0)  # GSD about 4.2 m


# -- plurals -------------------------------------------------------------------------------------


def test_one_landmark_is_singular(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A featureless ortho but for one small textured patch under the nadir photo.
    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        prof = dict(ds.profile)
    prof.update(compress="deflate", photometric="rgb")
    rgb = np.full((3, prof["height"], prof["width"]), 120, np.uint8)
    rgb[:, 1494:1506, 1494:1506] = np.random.default_rng(0).integers(0, 255, (12, 12))
    ortho = tmp_path / "one_patch.tif"
    with rasterio.open(ortho, "w", **prof) as ds:
        ds.write(rgb)
    code, _, err = run_solve(
        capsys, SAMPLE / "nadir.jpg", SAMPLE / "nadir.approx.json", ortho=ortho
    )
    line = solve_error(code, err)
    assert f"{ortho}: only 1 landmark could be selected" in line


# -- the pure checks on their own ---------------------------------------------------------------


def test_float_ortho_with_image_texture_is_not_a_dem() -> None:
    """A float32 grey ortho is unusual but valid: image texture tells it from heights."""
    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        grey = ds.read(window=((1000, 1400), (1000, 1400))).mean(axis=0).astype(np.float32)
    ok = np.ones(grey.shape, bool)
    assert ortho_looks_like_dem("grey.tif", 1, "float32", grey, ok) is None
    z = _sample_heights()[200:280, 200:280]
    assert "looks like a DEM" in str(ortho_looks_like_dem("z.tif", 1, "float32", z, z > 0))
    assert ortho_looks_like_dem("z.tif", 1, "uint16", z, z > 0) is None  # DN, not heights


def test_no_pose_after_the_retries_names_the_likelier_cause() -> None:
    given = Attempt("as given", 40, 0, "ambiguous (30)")
    wide = Attempt("with sigma_xy_m widened to 500", 40, 4, "ambiguous (20)")
    msg = nothing_matched([given, wide], 500.0)
    assert msg.startswith("the approximate position may be off by more than 3 sigma_xy_m")
    assert "(1500 m); raise sigma_xy_m" in msg and "4 of 40 landmarks matched" in msg
    msg = nothing_matched([given, replace(wide, matched=1)], 500.0)
    assert msg.startswith("no part of the photo matched the reference")
    assert "best with sigma_xy_m widened to 500: 1 of 40 landmarks matched" in msg


def test_few_landmarks_are_named_before_the_prior() -> None:
    """5 of 6 landmarks matched is the landmark count's fault, not the prior's."""
    tries = [Attempt("as given", 6, 5, "sub-pixel fit did not converge (1)")]
    msg = nothing_matched(tries, 500.0, above_ground_m=1800.0, sigma_z_m=50.0, requested=6)
    assert msg.startswith("only 6 landmarks were asked for (--landmark-count): too few")
    assert "use at least 20" in msg and "5 of 6 landmarks matched" in msg
    assert "sigma_xy_m" not in msg.split("(tried")[0]
    msg = nothing_matched(tries, 500.0, requested=None)
    assert msg.startswith("only 6 landmarks were given (--landmarks)")
    msg = nothing_matched([replace(tries[0], landmarks=9)], 500.0, requested=150)
    assert msg.startswith("only 9 landmarks could be chosen in the footprint")


def test_the_height_the_retries_covered_is_named() -> None:
    tries = [Attempt("as given", 150, 5, "ambiguous (108)")]
    # A tight sigma_z: the scale matching follows, 20 %.
    msg = nothing_matched(tries, 500.0, above_ground_m=1427.0, sigma_z_m=50.0, requested=150)
    assert msg.startswith("the approximate position may be off by more than 3 sigma_xy_m")
    assert "or z may be off by more than about 20 % of its 1427 m above the terrain" in msg
    # A wide one: the height retries covered its 3 sigma.
    msg = nothing_matched(tries, 500.0, above_ground_m=1264.0, sigma_z_m=500.0, requested=150)
    assert "or z may be off by more than about 119 % of its 1264 m above the terrain" in msg


def test_the_heading_the_retries_covered_is_named() -> None:
    """A heading 20-30 degrees off with the default sigma_angle_deg (a crab angle on a
    heading from the track): the message named only the position and z."""
    tries = [Attempt("as given", 150, 5, "ambiguous (108)")]
    msg = nothing_matched(tries, 150.0, above_ground_m=1500.0, sigma_angle_deg=1.5)
    assert "or the heading may be off by more than 3 sigma_angle_deg (4.5 deg; raise " in msg
    assert "sigma_angle_deg" not in nothing_matched(tries, 150.0, above_ground_m=1500.0)


def test_photo_size_a_few_pixels_off_is_a_crop_not_a_resize() -> None:
    msg = photo_size_mismatch((1499, 1000), (1500, 1000))
    assert msg.startswith("the photo is 1 px narrower than the camera's image: cropped")
    assert "scaled" not in msg
    assert "2 px wider and 3 px shorter" in photo_size_mismatch((1502, 997), (1500, 1000))
    assert "scaled by 0.5 " in photo_size_mismatch((750, 500), (1500, 1000))
    assert "rotated" in photo_size_mismatch((1000, 1500), (1500, 1000))
    # ... or the camera file's size in the other order (it said "rotated" only)
    assert "or the camera's size is given as [height, width] (it is [width, height])" in (
        photo_size_mismatch((1000, 1500), (1500, 1000))
    )
    assert "thumbnail" in photo_size_mismatch((100, 60), (1500, 1000))


def test_small_landmark_count_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["solve", SAMPLE / "nadir.jpg", "--ortho", SAMPLE / "ortho.tif", "--dem",
            SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json", "--approx",
            SAMPLE / "nadir.approx.json", "--landmark-count", "6", "--quiet"]  # fmt: skip
    code = main([str(a) for a in args])
    line = solve_error(code, capsys.readouterr().err)
    assert "only 6 landmarks were asked for (--landmark-count): too few" in line
    assert "raise sigma_xy_m" not in line


def test_height_500_m_low_with_a_wide_sigma_z_solves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """z 500 m too low (x, y 57 m off, as the sample's approximate pose is) with sigma_z_m
    500: it used to end as 'the approximate height may be too far off to match'; the height
    retries, within the 3 sigma that admits, solve it and the warning names the height."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    approx = _approx(tmp_path, "nadir", z=a["z"] - 500.0, sigma_z_m=500.0)
    out = tmp_path / "r.json"
    code, stdout, err = run_solve(capsys, SAMPLE / "nadir.jpg", approx, out=out)
    assert code == 0, err
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    low = truth.center[2] - (a["z"] - 500.0)
    m = re.search(r"its z (\d+) m too low; check it", stdout)
    assert m is not None and abs(int(m.group(1)) - low) <= 2, (stdout, low)
    _check_pose(out, truth, 1.0)


def test_photo_cropped_by_one_pixel_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    photo = tmp_path / "crop.jpg"
    cv2.imwrite(str(photo), cv2.imread(str(SAMPLE / "nadir.jpg"))[:, :1499])
    code, _, err = run_solve(capsys, photo, SAMPLE / "nadir.approx.json")
    line = solve_error(code, err)
    assert "size 1499x1000 does not match the camera size 1500x1000" in line
    assert "1 px narrower than the camera's image: cropped" in line
