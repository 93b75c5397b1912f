"""User mistakes not covered by ``test_bad_inputs.py`` and ``test_fuzz.py``.

A real user's slips with the sample scene: an output path that is one of the inputs, the same
path for two outputs, the ortho given as the photo, a flight rerun into the folder that holds
its priors or with its orthophotos among the photos, a table of priors that leaves photos out,
a misspelt camera field, landmarks, a search area or a pose in degrees or with x and y swapped,
heights in feet, an ortho and a DEM of two places, a truncated raster, a URL, an unquoted
pattern, another photo's RESULT.json. Each bad input is one ``georeg: error:`` line naming
the file or option and the likely cause, exit status 2, and every input file is left as it
was.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from solve_cli import one_line_error, run_main

from georeg.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
PHOTO = "oblique45"  # the quickest of the sample photos to solve
POSE = "331600,6229000,2000,0,0,0"


_run = run_main
_one_line_error = one_line_error


@pytest.fixture()
def inputs(tmp_path: Path) -> dict[str, Path]:
    """Copies of the sample's files in tmp_path (outputs may then be aimed at them)."""
    names = {
        "photo": f"{PHOTO}.jpg",
        "ortho": "ortho.tif",
        "dem": "dem.tif",
        "camera": "camera.json",
        "approx": f"{PHOTO}.approx.json",
    }
    out = {}
    for key, name in names.items():
        out[key] = tmp_path / name
        shutil.copyfile(SAMPLE / name, out[key])
    return out


def _solve(f: dict[str, Path], **change: Any) -> list[Any]:
    g = {**f, **change}
    return ["solve", g["photo"], "--ortho", g["ortho"], "--dem", g["dem"],
            "--camera", g["camera"], "--approx", g["approx"],
            "--landmark-count", "40", "--quiet"]  # fmt: skip


def _contents(f: dict[str, Path]) -> dict[str, bytes]:
    return {k: p.read_bytes() for k, p in f.items()}


# -- an output that is an input, two outputs on one path --------------------------------------


@pytest.mark.parametrize("target", ["camera", "approx", "photo", "ortho", "dem"])
def test_solve_out_that_is_an_input_is_refused(
    target: str, inputs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """``--out camera.json`` (tab completion's slip): the solve ran and replaced the camera
    file (or the photo, the ortho) with RESULT.json, exit status 0."""
    before = _contents(inputs)
    option = {"photo": "PHOTO"}.get(target, f"--{target}")
    # Written another way (./x/../x): the same file.
    out = inputs[target].parent / "." / inputs[target].name
    code, so, se = _run(_solve(inputs) + ["--out", out], capsys)
    _one_line_error(code, so, se, f"--out {out}", f"is the {option} file (an input)", "overwrite")
    assert _contents(inputs) == before


def test_other_commands_out_that_is_an_input_is_refused(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _contents(inputs)
    f = inputs
    csv = tmp_path / "corr.csv"
    csv.write_text("id,X,Y,Z,x,y\n")
    link = tmp_path / "link.json"
    link.symlink_to(f["camera"])  # a symbolic link to an input is that input
    cases = [
        (["ortho", f["photo"], "--dem", f["dem"], "--camera", f["camera"], "--pose", POSE,
          "--out", f["dem"]], "--out", "--dem"),
        (["synth", "--ortho", f["ortho"], "--dem", f["dem"], "--camera", f["camera"],
          "--pose", POSE, "--out", tmp_path / "p.png", "--truth", link], "--truth", "--camera"),
        (["resect", csv, "--camera", f["camera"], "--out", csv], "--out", "CORRESPONDENCES"),
    ]  # fmt: skip
    for args, option, other in cases:
        code, so, se = _run(args, capsys)
        _one_line_error(code, so, se, f"{option} ", f"is the {other} file (an input)")
    assert _contents(inputs) == before
    assert csv.read_text() == "id,X,Y,Z,x,y\n"
    assert not (tmp_path / "p.png").exists()


def test_the_same_path_for_two_outputs_is_refused(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """synth --out p.png --truth p.png wrote the photo, then the truth JSON over it."""
    f = inputs
    p = tmp_path / "p.png"
    args = ["synth", "--ortho", f["ortho"], "--dem", f["dem"], "--camera", f["camera"],
            "--pose", POSE, "--out", p, "--truth", tmp_path / "." / "p.png"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "--truth", "the same path as --out")
    assert not p.exists()
    # Two output folders may be one: flight --ortho-dir OUT (its files have their own names).
    from georeg.cli import check_outputs_against_inputs
    from georeg.cli.flight import flight_command

    refs = ["--ortho", f["ortho"], "--dem", f["dem"], "--camera", f["camera"]]
    out = str(tmp_path / "out")
    args = [str(f["photo"]), *map(str, refs), "--out", out, "--ortho-dir", out]
    ctx = flight_command.make_context("flight", args)
    check_outputs_against_inputs(ctx)  # no error


@pytest.mark.parametrize(
    "photo, ortho, dem, option, other",
    [
        ("ortho", "ortho", "dem", "--ortho", "PHOTO"),  # the ortho given as the photo
        ("dem", "ortho", "dem", "--dem", "PHOTO"),
    ],
    ids=["photo-is-the-ortho", "photo-is-the-dem"],
)
def test_the_photo_given_as_the_ortho_or_dem_is_refused(
    photo: str,
    ortho: str,
    dem: str,
    option: str,
    other: str,
    inputs: dict[str, Path],
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The ortho given as PHOTO was "size 3000x3000 does not match the camera size ...: the
    photo was resized or cropped", which sent the user after the camera file."""
    f = inputs
    args = _solve(f, photo=f[photo], ortho=f[ortho], dem=f[dem])
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"{option} {f[ortho if option == '--ortho' else dem]}",
                    f"the same file as {other}", "two files")  # fmt: skip


def test_a_copy_of_the_ortho_as_the_photo_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A copy of the ortho (not the --ortho file) given as the photo: the size mismatch sent
    the user after the camera ("resized or cropped, or ... another camera's") only."""
    copy = tmp_path / "photo.tif"
    shutil.copyfile(SAMPLE / "ortho.tif", copy)
    s = {"photo": copy, "ortho": SAMPLE / "ortho.tif", "dem": SAMPLE / "dem.tif",
         "camera": SAMPLE / "camera.json", "approx": SAMPLE / f"{PHOTO}.approx.json"}  # fmt: skip
    code, so, se = _run(_solve(s), capsys)
    _one_line_error(code, so, se, f"{copy}: size 3000x3000", "a georeferenced raster (EPSG:32734",
                    "the orthophoto or the DEM given as the photo?")  # fmt: skip


def test_an_output_folder_may_be_an_input_folder(
    inputs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """Results written beside the inputs are no mistake (nothing is overwritten)."""
    out = inputs["photo"].parent / "R.json"
    code, _, err = _run(_solve(inputs) + ["--out", out], capsys)
    assert code == 0, err
    assert json.loads(out.read_text())["status"] == "ok"


# -- flight: a rerun into the folder of its priors ---------------------------------------------


def _flight_folder(tmp_path: Path) -> Path:
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("nadir", PHOTO):
        shutil.copyfile(SAMPLE / f"{name}.jpg", photos / f"{name}.jpg")
    return photos


def test_flight_priors_in_the_output_folder_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An earlier run's orthority_ext_param.csv given as --approx of a rerun into the same
    --out: the flight ran and replaced the priors with its results."""
    photos = _flight_folder(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    prior = out / "orthority_ext_param.csv"
    text = (
        "filename,x,y,z,heading,pitch,roll,crs\n"
        f"{PHOTO}.jpg,{a['x']},{a['y']},{a['z']},{a['heading']},{a['pitch']},{a['roll']},"
        f"{a['crs']}\n"
    )
    prior.write_text(text)
    cam = out / "orthority_int_param.yaml"
    shutil.copyfile(SAMPLE / "camera.json", out / "camera.json")
    refs = ["--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif"]
    for args, file, what in [
        (["--camera", out / "camera.json", "--approx", prior], prior, "approx"),
        (["--camera", cam, "--approx", tmp_path / "p.csv"], cam, "camera"),
    ]:
        if file == cam:
            shutil.copyfile(SAMPLE / "camera.json", cam)  # any content: the name is refused
            shutil.copyfile(prior, tmp_path / "p.csv")
        code, so, se = _run(["flight", photos, *refs, *args, "--out", out], capsys)
        _one_line_error(code, so, se, f"{file}: the {what} file is one the flight writes",
                        f"output folder {out}", "overwritten")  # fmt: skip
    args = ["flight", "--collect", *refs, "--camera", cam, "--out", out]
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"{cam}: the camera file is one the flight writes")
    assert prior.read_text() == text
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["orthority_ext_param.csv", "orthority_int_param.yaml", "camera.json"]
    )


def test_flight_approx_that_is_one_photos_json_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One photo's APPROX.json given as the flight's --approx table: "line 1: no photo
    column: the header needs 'filename' ...; got '{'"."""
    photos = _flight_folder(tmp_path)
    args = ["flight", photos, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--approx", SAMPLE / f"{PHOTO}.approx.json",
            "--out", tmp_path / "out"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"{PHOTO}.approx.json: an APPROX.json, one photo's prior",
                    "not a table of priors", "<stem>.approx.json beside it")  # fmt: skip
    assert not (tmp_path / "out").exists()


def test_flight_says_which_photos_a_table_leaves_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A table of priors missing some photos of the folder: they were left out silently and
    the summary said "1 of 1 photos georegistered"."""
    from georeg.flight import find_jobs

    photos = _flight_folder(tmp_path)
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    prior = tmp_path / "prior.csv"
    prior.write_text(
        "filename,x,y,z,heading,pitch,roll,crs\n"
        f"{PHOTO}.jpg,{a['x']},{a['y']},{a['z']},{a['heading']},{a['pitch']},{a['roll']},"
        f"{a['crs']}\n"
    )
    with pytest.warns(UserWarning, match=r"prior.csv: 1 photo\(s\) found are not in the table"):
        jobs = find_jobs(photos, prior)
    assert [Path(j.photo).name for j in jobs] == [f"{PHOTO}.jpg"]


# -- camera file -------------------------------------------------------------------------------


def test_a_misspelt_focal_field_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``focal_lenght_px`` is too far from any field name to be suggested; the error said only
    "needs 'focal_px'", and the user's file seemed to have it."""
    cam = json.loads((SAMPLE / "camera.json").read_text())
    cam["focal_lenght_px"] = cam.pop("focal_px")
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(cam))
    args = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", SAMPLE / "dem.tif", "--camera", p,
            "--pose", POSE, "--out", tmp_path / "o.tif"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "cam.json", "needs 'focal_px'", "'focal_lenght_px'", "misspelt")


# -- landmark lists ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def landmark_points(
    tmp_path_factory: pytest.TempPathFactory,
) -> list[tuple[str, float, float, float]]:
    """Landmarks of the photo's footprint with their DEM heights (those of a solve)."""
    out = tmp_path_factory.mktemp("landmarks") / "R.json"
    args = ["solve", SAMPLE / f"{PHOTO}.jpg", "--ortho", SAMPLE / "ortho.tif",
            "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json",
            "--approx", SAMPLE / f"{PHOTO}.approx.json", "--landmark-count", "40",
            "--quiet", "--out", out]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    lms = json.loads(out.read_text())["landmarks"]
    return [(d["id"], d["x"], d["y"], d["z"]) for d in lms]


def test_landmark_csv_in_latitude_longitude_columns_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A GCP list exported as id,lat,lon,z: 'header needs columns id,x,y[,z]' did not say that
    degrees go in a GeoJSON."""
    from georeg.errors import InputError
    from georeg.features.landmarks import read_landmarks

    p = tmp_path / "gcp.csv"
    p.write_text("id,lat,lon,z\nA,-34.06,21.17,250\n")
    with pytest.raises(InputError, match=r"gcp.csv, line 1: header .* latitude and longitude "
                       r"are not read from a CSV .* GeoJSON"):  # fmt: skip
        read_landmarks(p)


def _lonlat(x: float, y: float) -> tuple[float, float]:
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(32734, 4326, always_xy=True).transform(x, y)
    return float(lon), float(lat)


@pytest.mark.parametrize(
    "case, words",
    [
        ("xy-swapped", ["only 0 of", "x and y look swapped", "on the DEM"]),
        ("lonlat", ["only 0 of", "look like degrees", "WGS 84 / UTM zone 34S"]),
        ("latlon", ["only 0 of", "look like degrees"]),
        ("z-in-feet", ["z look like feet", "3.281 times the DEM's heights"]),
    ],
)
def test_landmarks_in_the_wrong_crs_or_unit_are_named(
    case: str,
    words: list[str],
    landmark_points: list[tuple[str, float, float, float]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Landmarks with their z given but x, y swapped or in degrees were 'usable' (only those
    without z were checked against the DEM), and z in feet passed too: the solve then
    matched none and blamed the approximate height ("z is 635 m above the terrain ...")."""
    rows = []
    for i, x, y, z in landmark_points:
        if case == "xy-swapped":
            x, y = y, x
        elif case in ("lonlat", "latlon"):
            x, y = _lonlat(x, y)
            x, y = (y, x) if case == "latlon" else (x, y)
        elif case == "z-in-feet":
            z = z / 0.3048
        rows.append(f"{i},{x:.8f},{y:.8f},{z:.2f}\n")
    p = tmp_path / "gcp.csv"
    p.write_text("id,x,y,z\n" + "".join(rows))
    args = ["solve", SAMPLE / f"{PHOTO}.jpg", "--ortho", SAMPLE / "ortho.tif",
            "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json",
            "--approx", SAMPLE / f"{PHOTO}.approx.json", "--landmarks", p, "--quiet"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "gcp.csv", *words)


# -- ortho ---------------------------------------------------------------------------------------


def test_ortho_out_not_a_tiff_name_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--out o.png`` wrote a GeoTIFF named o.png (exit 0), which PNG readers refuse."""
    truth = json.loads((SAMPLE / f"{PHOTO}.truth.json").read_text())["pose"]
    pose = ",".join(str(v) for v in [*truth["center"], truth["heading"], truth["pitch"],
                                     truth["roll"]])  # fmt: skip
    base = ["ortho", SAMPLE / f"{PHOTO}.jpg", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--pose", pose]  # fmt: skip
    for name in ("o.png", "o.jpg"):
        code, so, se = _run([*base, "--out", tmp_path / name], capsys)
        _one_line_error(code, so, se, f"--out {tmp_path / name}", "GeoTIFF", ".tif")
    assert list(tmp_path.iterdir()) == []
    # The camera 3.3 times higher (z in feet) looking 45 degrees down: the centre ray leaves
    # the DEM. It said "give the output resolution", as if that were the cause.
    high = pose.replace(str(truth["center"][2]), str(truth["center"][2] / 0.3048))
    args = [*base[:-1], high, "--out", tmp_path / "o.tif"]
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "misses the DEM", "check the pose", "z in metres")
    assert list(tmp_path.iterdir()) == []


# -- URLs ----------------------------------------------------------------------------------------


def test_urls_are_named_as_urls(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A URL pasted as a file: the photo said "https:/example.com/p.jpg: photo not found" and
    the camera "cannot read camera file" (pathlib folds the '//'); an output URL said
    "directory s3:/bucket does not exist"."""
    names = [("photo", f"{PHOTO}.jpg"), ("ortho", "ortho.tif"), ("dem", "dem.tif"),
             ("camera", "camera.json"), ("approx", f"{PHOTO}.approx.json")]  # fmt: skip
    s = {k: SAMPLE / v for k, v in names}
    cases = [
        (_solve(s, photo="https://example.com/p.jpg"), "PHOTO https://example.com/p.jpg"),
        (_solve(s, camera="http://host/camera.json"), "--camera http://host/camera.json"),
        (_solve(s, dem="s3://bucket/dem.tif"), "--dem s3://bucket/dem.tif"),
        (_solve(s) + ["--out", "s3://bucket/r.json"], "--out s3://bucket/r.json"),
        (["flight", "https://host/photos", "--ortho", s["ortho"], "--dem", s["dem"],
          "--camera", s["camera"], "--out", tmp_path / "fl"], "PHOTOS https://host/photos"),
    ]  # fmt: skip
    for args, words in cases:
        code, so, se = _run(args, capsys)
        _one_line_error(code, so, se, f"{words}: a URL", "local files")
    assert list(tmp_path.iterdir()) == []


# -- approximate pose ------------------------------------------------------------------------------


def test_approx_height_in_feet_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """z in feet (3274.5 for 998.1 m): the footprint was 4.5 times too large and the error
    named only the rasters' cover ("fill the DEM's voids ..."), not the unit."""
    a = json.loads((SAMPLE / f"{PHOTO}.approx.json").read_text())
    z = a["z"]
    a["z"] = round(z / 0.3048, 2)
    p = tmp_path / "approx.json"
    p.write_text(json.dumps(a))
    args = ["solve", SAMPLE / f"{PHOTO}.jpg", "--ortho", SAMPLE / "ortho.tif",
            "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json",
            "--approx", p, "--landmark-count", "40", "--quiet"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"z={a['z']:g} m", f"if it is in feet it is {z:.1f} m", "metres")


# -- truncated rasters -------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["ortho", "dem"])
def test_truncated_rasters_are_named_as_truncated(
    which: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A partial download of the ortho or DEM: its header reads, its tiles do not. The DEM
    said "georeg: error: Read failed. See previous exception for details." (no file, no
    cause), the ortho "... (Read failed. See previous exception for details.)"."""
    src = SAMPLE / f"{which}.tif"
    cut = tmp_path / f"{which}_part.tif"
    cut.write_bytes(src.read_bytes()[: {"ortho": 1_000_000, "dem": 300_000}[which]])
    truth = json.loads((SAMPLE / f"{PHOTO}.truth.json").read_text())["pose"]
    pose = ",".join(str(v) for v in [*truth["center"], truth["heading"], truth["pitch"],
                                     truth["roll"]])  # fmt: skip
    refs = {"ortho": SAMPLE / "ortho.tif", "dem": SAMPLE / "dem.tif", which: cut}
    s = {"photo": SAMPLE / f"{PHOTO}.jpg", "camera": SAMPLE / "camera.json",
         "approx": SAMPLE / f"{PHOTO}.approx.json", **refs}  # fmt: skip
    runs = [_solve(s) + ["--out", tmp_path / "R.json"],
            ["synth", "--ortho", refs["ortho"], "--dem", refs["dem"], "--camera", s["camera"],
             "--pose", pose, "--out", tmp_path / "p.png"]]  # fmt: skip
    if which == "dem":
        runs.append(["ortho", s["photo"], "--dem", cut, "--camera", s["camera"],
                     "--pose", pose, "--out", tmp_path / "o.tif"])  # fmt: skip
    for args in runs:
        code, so, se = _run(args, capsys)
        line = _one_line_error(code, so, se, f"{cut}: cannot read", "truncated or corrupt",
                               "got ")  # fmt: skip
        assert "See previous exception" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [cut.name]


def test_an_unwrapped_rasterio_read_error_names_gdals_reasons(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The last resort for a read no reader wraps: GDAL's reasons down the chain, not
    rasterio's "See previous exception for details"."""
    import rasterio.errors

    import georeg.formats

    def cut(path: Any) -> Any:
        try:
            raise RuntimeError("x.tif, band 1: IReadBlock failed at X offset 2, Y offset 0")
        except RuntimeError as e:
            raise rasterio.errors.RasterioIOError(
                "Read failed. See previous exception for details."
            ) from e

    monkeypatch.setattr(georeg.formats, "read_correspondences", cut)
    csv = tmp_path / "c.csv"
    csv.write_text("id,X,Y,Z,x,y\n")
    code, so, se = _run(["resect", csv, "--camera", SAMPLE / "camera.json"], capsys)
    _one_line_error(code, so, se, "x.tif, band 1: IReadBlock failed", "truncated or corrupt")


def test_flight_names_files_that_are_no_images(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A zero-byte or text file named .jpg among the photos (a failed copy) was counted
    "without an approximate pose", the reason of a photo without tags: it is not an image."""
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "zero.jpg").write_bytes(b"")
    (photos / "page.jpg").write_text("<html>404 Not Found</html>\n")
    shutil.copyfile(SAMPLE / "nadir.jpg", photos / "notags.jpg")  # no tags, no approx.json
    out = tmp_path / "out"
    args = ["flight", photos, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--out", out]  # fmt: skip
    code, so, _ = _run(args, capsys)
    assert code == 3
    for name in ("zero.jpg", "page.jpg"):
        assert f"{name}: failed: {photos / name}: not a readable image" in so, so
    assert "notags.jpg: no approximate pose" in so, so


def test_flight_camera_that_fits_none_of_the_photos_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Another flight's camera file: every photo failed on its own ("size 1500x1000 does not
    match the camera size"), exit 3, where the one input is the mistake."""
    photos = _flight_folder(tmp_path)
    for name in ("nadir", PHOTO):
        shutil.copyfile(SAMPLE / f"{name}.approx.json", photos / f"{name}.approx.json")
    cam = tmp_path / "other_camera.json"
    cam.write_text('{"focal_px": 1451.0, "principal_point": [399.5, 399.5], "size": [800, 800]}')
    out = tmp_path / "out"
    args = ["flight", photos, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", cam, "--out", out]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, str(cam), "800x800", "none of the 2 photos (1500x1000)")
    assert not out.exists()
    # Of two sizes, the commoner is shown.
    import cv2

    small = cv2.resize(cv2.imread(str(SAMPLE / "nadir.jpg")), (750, 500))
    cv2.imwrite(str(photos / "small.jpg"), small)
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "none of the 3 photos (1500x1000 for 2, 1 other size)")


# -- resect ----------------------------------------------------------------------------------------


def test_resect_degrees_beside_metres_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """X, Y in degrees (a GPS export) beside Z in metres: "no significant consensus: largest
    consensus has 3 of 20 data ...", without the file or the cause."""
    import numpy as np

    from georeg.problems import aerial_problem

    prob = aerial_problem(20, 1.0, seed=0)
    world = np.array(prob.world, float)
    world[:, 0] = 21.0 + (world[:, 0] - world[:, 0].mean()) / 1e5
    world[:, 1] = -34.0 + (world[:, 1] - world[:, 1].mean()) / 1.1e5
    csv = tmp_path / "corr.csv"
    rows = [f"L{i},{X[0]:.9f},{X[1]:.9f},{X[2]:.3f},{u[0]:.3f},{u[1]:.3f}"
            for i, (X, u) in enumerate(zip(world, prob.image, strict=True))]  # fmt: skip
    csv.write_text("id,X,Y,Z,x,y\n" + "\n".join(rows) + "\n")
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps(prob.camera.to_dict()))
    code, so, se = _run(["resect", csv, "--camera", cam, "--crs", "EPSG:32734"], capsys)
    _one_line_error(code, so, se, f"{csv}: ", "look like longitude and latitude in degrees",
                    "one metric frame")  # fmt: skip


# -- an unquoted pattern -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "command, words",
    [
        ("flight", ["PHOTOS is one folder, pattern or file", "quote it ('photos/*.jpg')"]),
        ("solve", ["solve locates one PHOTO", "georeg flight"]),
    ],
)
def test_an_unquoted_pattern_is_named(
    command: str, words: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``georeg flight photos/*.jpg``: the shell gives every photo, and click said only "Got
    unexpected extra argument (photos/b.jpg)"."""
    photos = _flight_folder(tmp_path)
    names = sorted(photos.iterdir())
    refs = ["--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json"]  # fmt: skip
    out = ["--out", tmp_path / "out"] if command == "flight" else []
    code, so, se = _run([command, *names, *refs, *out], capsys)
    _one_line_error(code, so, se, "unexpected extra argument", *words)
    assert not (tmp_path / "out").exists()


def test_ortho_with_another_photos_result_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``georeg ortho b.jpg --pose-json a.result.json`` (a script's lists one off): b was
    rectified with a's pose into a plausible, wrong orthophoto, exit 0."""
    truth = json.loads((SAMPLE / f"{PHOTO}.truth.json").read_text())["pose"]
    result = {"crs": "EPSG:32734", "center": dict(zip("xyz", truth["center"], strict=True)),
              "heading_deg": truth["heading"], "pitch_deg": truth["pitch"],
              "roll_deg": truth["roll"],
              "inputs": {"files": {"photo": {"path": "photos/a.jpg", "size": 10,
                                             "sha256": "0" * 64}}}}  # fmt: skip
    r = tmp_path / "a.result.json"
    r.write_text(json.dumps(result))
    photo = tmp_path / "b.jpg"
    shutil.copyfile(SAMPLE / f"{PHOTO}.jpg", photo)
    args = ["ortho", photo, "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json",
            "--pose-json", r, "--out", tmp_path / "o.tif"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"--pose-json {r}: the result of another photo (photos/a.jpg)",
                    f"not of {photo}")  # fmt: skip
    assert not (tmp_path / "o.tif").exists()
    # The same name with other content: the photo changed since the solve, a warning.
    photo = photo.rename(tmp_path / "a.jpg")
    args[1] = photo
    code, _, err = _run(args, capsys)
    assert code == 0, err
    warned = [ln for ln in err.splitlines() if ln.startswith("WARNING: ")]
    assert len(warned) == 1 and "had other content when it was solved" in warned[0], err


def test_an_ortho_and_dem_of_two_places_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An ortho and a DEM that share no ground (the DEM of the next sheet): the error blamed
    the approximate pose ("the photo's footprint ... lies outside the raster ...; check the
    approximate pose and its CRS"), which was not the cause."""
    import rasterio
    from affine import Affine

    with rasterio.open(SAMPLE / "dem.tif") as ds:
        prof, z = dict(ds.profile), ds.read(1)
    t = prof["transform"]
    prof["transform"] = Affine(t.a, t.b, t.c + 10000.0, t.d, t.e, t.f)  # 10 km east
    dem = tmp_path / "next_sheet.tif"
    with rasterio.open(dem, "w", **prof) as out:
        out.write(z, 1)
    s = {"photo": SAMPLE / f"{PHOTO}.jpg", "ortho": SAMPLE / "ortho.tif", "dem": dem,
         "camera": SAMPLE / "camera.json", "approx": SAMPLE / f"{PHOTO}.approx.json"}  # fmt: skip
    code, so, se = _run(_solve(s), capsys)
    _one_line_error(code, so, se, f"ortho.tif and {dem} do not overlap",
                    "the DEM x 340000.0..343000.0", "two places")  # fmt: skip


@pytest.mark.parametrize(
    "area, words",
    [
        ("21.1,-34.1,21.2,-34.0", ["look like longitude and latitude", "--approx-crs EPSG:4326"]),
        ("6228000,331000,6229000,332000", ["x and y look swapped", "x=331500, y=6228500"]),
    ],
    ids=["degrees", "swapped"],
)
def test_a_search_area_off_the_ortho_names_the_mix_up(
    area: str, words: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """It said "--search-area (21.1, -34.1, 21.2, -34.0) does not overlap the ortho ortho.tif",
    without the ortho's extent or the likely cause."""
    args = ["solve", SAMPLE / "nadir.jpg", "--ortho", SAMPLE / "ortho.tif",
            "--dem", SAMPLE / "dem.tif", "--camera", SAMPLE / "camera.json",
            "--search-area", area, "--quiet"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, f"--search-area {area.replace('-34.0', '-34')} does not "
                    "overlap", "extent x 330000.0..333000.0", *words)  # fmt: skip


def test_flight_orthos_written_among_the_photos_are_no_photos(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--ortho-dir PHOTOS: the rerun took the flight's own <stem>.ortho.tif for a photo
    "without an approximate pose" (exit 3)."""
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in (f"{PHOTO}.jpg", f"{PHOTO}.approx.json"):
        shutil.copyfile(SAMPLE / name, photos / name)
    args = ["flight", photos, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--out", tmp_path / "out",
            "--ortho-dir", photos]  # fmt: skip
    for _ in range(2):
        code, so, err = _run(args, capsys)
        assert code == 0, so + err
        assert "1 of 1 photos georegistered" in so, so
    assert (photos / f"{PHOTO}.ortho.tif").is_file()
    # A rerun without --ortho-dir: the ortho beside its photo is not a photo either.
    code, so, err = _run(args[:-2], capsys)
    assert code == 0, so + err
    assert "1 of 1 photos georegistered" in so, so


# -- synth -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "pose, words",
    [
        ("21.17,-34.06,1000,200,45,1.5", ["look like longitude and latitude", "--crs EPSG:4326"]),
        ("6229401.8,331623.6,1029,200,45,1.5", ["x and y look swapped"]),
    ],
    ids=["degrees", "swapped"],
)
def test_synth_pose_off_the_dem_names_the_mix_up(
    pose: str, words: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It said "sees none of the DEM dem.tif (check the pose and its CRS)" alone."""
    args = ["synth", "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif",
            "--camera", SAMPLE / "camera.json", "--pose", pose,
            "--out", tmp_path / "p.png"]  # fmt: skip
    code, so, se = _run(args, capsys)
    _one_line_error(code, so, se, "sees none of the DEM", *words)
    assert list(tmp_path.iterdir()) == []
