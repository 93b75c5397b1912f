"""``georeg solve`` on real but uncommon input files, each built in a tmp dir from the bundled
sample: what used to fail, mislead or be read wrongly, and a few variants that must keep
working. A solve must give the sample photo's true pose within its reported std, or one
``georeg: error:`` line (exit status 2) naming the file and the likely cause.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from PIL import Image
from solve_cli import FAST, run_solve, solve_error

from georeg.cli import main
from georeg.diagnose import FOOT_M, US_SURVEY_FOOT_M, length_unit_m, undeclared_dem_nodata
from georeg.geo.scene import dem_height_unit
from georeg.synth import load_truth_pose

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def _within_std(out: Path) -> dict[str, Any]:
    """RESULT.json of the nadir photo (in the sample's CRS), its pose within 3 reported std
    of the truth on every axis; the result."""
    r = json.loads(out.read_text())
    assert r["crs"]["epsg"] == 32734
    truth = load_truth_pose(SAMPLE / "nadir.truth.json")
    est = dict(zip("xyz", (r["center"][k] for k in "xyz"), strict=True))
    est.update(heading=r["heading_deg"], pitch=r["pitch_deg"], roll=r["roll_deg"])
    want = dict(zip("xyz", truth.center, strict=True))
    want.update(zip(("heading", "pitch", "roll"), truth.heading_pitch_roll(), strict=True))
    for k, v in want.items():
        assert abs(est[k] - v) <= 3.0 * r["std"][k] + 1e-6, (k, est[k], v, r["std"][k])
    return r


def _sample_dem(tmp: Path, name: str, z: np.ndarray, unit: str | None = None, **kw: Any) -> Path:
    """A GeoTIFF on the sample DEM's grid holding ``z`` (band unit ``unit``)."""
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        prof = dict(ds.profile)
    prof.update(dtype=str(z.dtype), **kw)
    p = tmp / name
    with rasterio.open(p, "w", **prof) as ds:
        ds.write(z, 1)
        if unit is not None:
            ds.set_band_unit(1, unit)
    return p


def _heights() -> np.ndarray:
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        return np.asarray(ds.read(1))


# -- DEM height units as writers spell them -----------------------------------------------------


@pytest.mark.parametrize(
    ("name", "metres"),
    [
        ("U.S. Feet", US_SURVEY_FOOT_M),
        ("Feet (US)", US_SURVEY_FOOT_M),
        ("ft (US)", US_SURVEY_FOOT_M),
        ("US feet", US_SURVEY_FOOT_M),
        ("US survey ft", US_SURVEY_FOOT_M),
        ("feet_us", US_SURVEY_FOOT_M),
        ("survey feet", US_SURVEY_FOOT_M),
        ("foot_intl", FOOT_M),
        ("international feet", FOOT_M),
        ("intl ft", FOOT_M),
        ("m asl", 1.0),
        ("metres (EGM2008)", 1.0),
        ("cm (NAP)", 0.01),
        ("Clarke's foot", None),  # another foot: not read as either
        ("British foot (Sears 1922)", None),
        ("height", None),
    ],
)
def test_length_unit_names_are_read_from_their_words(name: str, metres: float | None) -> None:
    """Before, only a fixed list of exact spellings was known; any other (``"U.S. Feet"``,
    ``"foot_intl"``) was taken as metres without a word."""
    assert length_unit_m(name) == metres


def test_dem_band_unit_spelled_feet_us_is_converted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A DEM in US survey feet whose band unit says "Feet (US)": read as metres before, the
    solve ended in "the approximate position may be off by more than 3 sigma_xy_m"."""
    dem = _sample_dem(tmp_path, "dem_ftus.tif", _heights() / US_SURVEY_FOOT_M, unit="Feet (US)")
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, dem=dem, out=out)
    assert code == 0, err
    r = _within_std(out)
    said = f"{dem}: heights in Feet (US) (band unit), converted to metres"
    assert said in r["warnings"] and f"WARNING: {said}" in stdout


def test_dem_band_unit_naming_no_length_is_warned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A band unit that is no length (here "height", heights in metres) is read as metres,
    as an unstated one, and the result's warnings say so (it passed silently before)."""
    dem = _sample_dem(tmp_path, "dem_height.tif", _heights(), unit="height")
    u = dem_height_unit(dem)
    assert (u.metres, u.name, u.source, u.stated) == (1.0, "height", "unknown band unit", False)
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, dem=dem, out=out)
    assert code == 0, err
    r = _within_std(out)
    assert any("band unit 'height' names no length unit georeg knows" in w for w in r["warnings"])


@pytest.mark.parametrize("unit", [None, "pies"])
def test_untagged_feet_dem_in_a_metre_crs_is_named(
    unit: str | None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample DEM's heights in feet, no unit tag (or one naming no length georeg knows),
    CRS still UTM in metres. The nadir camera stays above the heights read as metres, so the
    below-terrain diagnosis does not fire; the feet diagnosis ran only for a DEM whose CRS is
    in feet, and the solve ended in "the approximate position may be off by more than 3
    sigma_xy_m; raise sigma_xy_m". Now one round with the heights read as feet decides, and
    the error says so."""
    dem = _sample_dem(tmp_path, "dem_ft.tif", (_heights() / FOOT_M).astype(np.float32), unit)
    line = solve_error(*run_solve(capsys, dem=dem)[::2])
    assert f"{dem}: the heights look like feet: nothing matched with them read as metres" in line
    stated = "its band unit 'pies' names no length georeg knows" if unit else "the file states"
    assert f"({stated}" in line
    assert f"gdal_edit -units ft {dem}" in line


# -- undeclared nodata above the heights ---------------------------------------------------------


def test_undeclared_high_fill_is_told_from_high_heights() -> None:
    ok = np.ones((50, 50), bool)
    cm = np.linspace(18000.0, 48800.0, 2500).reshape(50, 50)  # a DEM in cm: continuous
    assert undeclared_dem_nodata("d.tif", cm, ok, False) is None
    peak = np.full((50, 50), 4000.0)
    peak[:3] = 8800.0  # a high peak, 4800 m above the rest, but below 9999
    assert undeclared_dem_nodata("d.tif", peak, ok, False) is None
    roof = np.full((50, 50), 20000.0)  # a DSM in cm: terrain at 200 m
    roof[:4, :4] = 21500.0  # a flat roof, 15 m up, its cells all alike
    assert undeclared_dem_nodata("d.tif", roof, ok, False) is None
    void = np.full((50, 50), 200.0)
    void[:2, :2] = 32767.0
    cause = undeclared_dem_nodata("d.tif", void, ok, False)
    assert cause is not None and "4 cell(s)" in cause and "hold 32767, far above" in cause
    assert "(the highest 200)" in cause and "--dem-nodata 32767" in cause


def test_undeclared_float_max_fill_is_named_then_solves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Voids filled with float32's largest value (3.4e38), undeclared, under the camera. It was
    read as heights: "the approximate camera height z=1997.9 m is below the terrain
    (340282346638528859811704183484516925440.0 m under the camera ...): are the DEM's
    heights in centimetres?". Now the fill value is named; given as --dem-nodata it solves."""
    z = _heights().copy()
    yy, xx = np.mgrid[: z.shape[0], : z.shape[1]]
    big = float(np.finfo(np.float32).max)
    z[(yy - 300) ** 2 + (xx - 300) ** 2 < 30**2] = big
    dem = _sample_dem(tmp_path, "dem_void.tif", z)
    line = solve_error(*run_solve(capsys, dem=dem)[::2])
    assert f"{dem}: " in line and f"hold {big!r}, far above every other height" in line
    assert f"--dem-nodata {big!r}" in line
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, dem=dem, out=out, extra=("--dem-nodata", repr(big)))
    assert code == 0, err
    _within_std(out)


# -- photos whose EXIF Orientation says to turn them ---------------------------------------------


def _with_exif_orientation(src: Path, dst: Path, orientation: int) -> Path:
    """``src`` (a JPEG) with an EXIF APP1 segment holding only ``orientation``, the
    compressed data untouched (as a camera writes it)."""
    ex = Image.Exif()
    ex[0x0112] = orientation
    b = ex.tobytes()
    app1 = b"\xff\xe1" + (len(b) + 8).to_bytes(2, "big") + b"Exif\x00\x00" + b
    data = src.read_bytes()
    dst.write_bytes(data[:2] + app1 + data[2:])
    return dst


def test_exif_orientation_is_not_applied(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The stored pixels are what the camera calibration describes: Orientation 6 (turn 90
    degrees clockwise to view) leaves the solve as it was; a photo stored turned, with
    Orientation 8 to show it upright, is refused by its size, naming the tag."""
    photo = _with_exif_orientation(SAMPLE / "nadir.jpg", tmp_path / "exif6.jpg", 6)
    with Image.open(photo) as im:
        assert im.getexif()[0x0112] == 6
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, photo=photo, out=out)
    assert code == 0, err
    _within_std(out)
    with Image.open(SAMPLE / "nadir.jpg") as im:
        im.transpose(Image.Transpose.ROTATE_270).save(tmp_path / "turned.jpg", quality=95)
    turned = _with_exif_orientation(tmp_path / "turned.jpg", tmp_path / "turned8.jpg", 8)
    line = solve_error(*run_solve(capsys, photo=turned)[::2])
    assert f"{turned}: size 1000x1500 does not match the camera size 1500x1000" in line
    assert "EXIF Orientation 8" in line


# -- an APPROX.json whose crs is a GeoJSON 2008 crs member -------------------------------------


def test_approx_crs_as_a_geojson_crs_member(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``"crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32734"}}``, as
    older GDAL and QGIS write a GeoJSON's CRS (copied into an APPROX.json with the position in
    lon/lat here): it was "field 'crs': cannot parse ... Unsupported value of "type""."""
    from pyproj import Transformer

    from georeg.geo.crs import parse_crs

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    lon, lat = Transformer.from_crs(32734, 4326, always_xy=True).transform(a["x"], a["y"])
    a.update(
        x=lon, y=lat, crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    )
    approx = tmp_path / "approx.json"
    approx.write_text(json.dumps(a))
    assert parse_crs({"type": "EPSG", "properties": {"code": 32734}}).to_epsg() == 32734
    out = tmp_path / "R.json"
    code, _, err = run_solve(capsys, approx=approx, out=out)
    assert code == 0, err
    _within_std(out)


def test_prior_in_a_south_orientated_crs_with_a_heading_from_north(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The prior in Hartebeesthoek94 / Lo19 (westing, southing), its heading counted from north
    as elsewhere. georeg's heading counts from grid south there, so the first round finds
    nothing and the retry with the heading flipped solves; the warning now says why (it
    said only "174 deg (heading) off; check it")."""
    from pyproj import Transformer

    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    x, y = Transformer.from_crs(32734, 2048, always_xy=True).transform(a["x"], a["y"])
    a.update(x=x, y=y, crs="EPSG:2048")
    approx = tmp_path / "approx.json"
    approx.write_text(json.dumps(a))
    out = tmp_path / "R.json"
    code, stdout, err = run_solve(capsys, approx=approx, out=out)
    assert code == 0, err
    r = _within_std(out)
    said = "(Hartebeesthoek94 / Lo19 is south-orientated: a heading in it counts from grid south"
    assert any("solved with the heading flipped" in w and said in w for w in r["warnings"])
    assert said in stdout


# -- files that are not images at all ------------------------------------------------------------


def _not_images(tmp: Path) -> dict[str, tuple[Path, str]]:
    """An empty file, a Git LFS pointer, a gzip file and an HTML page, each with what the
    error must say."""
    lfs = b"version https://git-lfs.github.com/spec/v1\noid sha256:" + b"4d" * 32 + b"\nsize 9\n"
    html = b"<!DOCTYPE html>\n<html><body>Sign in to continue</body></html>\n"
    import gzip

    files = {
        "empty": (b"", "an empty file (0 bytes): an interrupted copy or download?"),
        "lfs": (lfs, "a Git LFS pointer"),
        "gz": (gzip.compress((SAMPLE / "camera.json").read_bytes()), "gzip-compressed"),
        "html": (html, "an HTML page (a download that got a login or error page?)"),
    }
    out = {}
    for name, (data, said) in files.items():
        p = tmp / f"{name}.tif"
        p.write_bytes(data)
        out[name] = (p, said)
    return out


def test_files_that_are_not_images_are_named(tmp_path: Path) -> None:
    """GDAL and OpenCV said only "not recognized as being in a supported file format" (or
    "not a readable image") for an empty file, a Git LFS pointer left by a clone without Git
    LFS, a .gz and an HTML page saved by a failed download."""
    from georeg.camera_formats import read_camera
    from georeg.errors import InputError
    from georeg.geo.raster import read_ortho
    from georeg.photo import read_photo

    for p, said in _not_images(tmp_path).values():
        with pytest.raises(InputError, match=r"not a raster but ") as e:
            read_ortho(p)
        assert str(e.value).startswith(f"{p}: ") and said in str(e.value)
        with pytest.raises(InputError, match=r"not a readable image \(TIFF, JPEG or PNG\) but "):
            read_photo(p)
        if p.stat().st_size and not p.name.startswith("gz"):
            j = p.with_suffix(".json")
            j.write_bytes(p.read_bytes())
            with pytest.raises(InputError, match=r"not a camera file but ") as e:
                read_camera(j)
            assert said in str(e.value)


def test_git_lfs_pointer_as_dem_is_named_by_solve(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem, said = _not_images(tmp_path)["lfs"]
    line = solve_error(*run_solve(capsys, dem=dem)[::2])
    assert f"{dem}: not a raster but {said}" in line and "git lfs pull" in line


# -- a camera without a size, and a photo turned or scaled from the one it was made for -------


def test_size_of_centre() -> None:
    from georeg.diagnose import size_of_centre

    assert size_of_centre((749.5, 499.5), (1500, 1000)) is None  # the photo's own centre
    assert size_of_centre((749.5, 499.5), (1000, 1500)) == (1500, 1000)  # turned
    assert size_of_centre((750.0, 500.0), (1000, 1500)) == (1500, 1000)  # corner convention
    assert size_of_centre((749.5, 499.5), (750, 500)) == (1500, 1000)  # a half-size export
    assert size_of_centre((760.5, 505.5), (1500, 1000)) is None  # a calibrated, off-centre pp
    assert size_of_centre((749.5, 499.5), (1400, 1000)) is None  # not in proportion
    assert size_of_centre((750.3, 499.1), (1000, 1500)) is None  # not a centre


@pytest.mark.parametrize("photo", ["turned", "half"])
def test_camera_without_size_and_a_turned_or_scaled_photo(
    photo: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample camera without its ``size``: the photo's size was taken for it, so a photo
    stored turned (1000x1500) or exported at half size got the 1500x1000 camera's focal length
    and principal point, and the solve ended in "no part of the photo matched the reference:
    is it the right photo / area?". The principal point, the centre of a 1500x1000 image,
    tells the size the camera was made for."""
    cam = json.loads((SAMPLE / "camera.json").read_text())
    del cam["size"]
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps(cam))
    with Image.open(SAMPLE / "nadir.jpg") as im:
        im = im.transpose(Image.Transpose.ROTATE_90) if photo == "turned" else im.resize((750, 500))
        p = tmp_path / f"{photo}.png"
        im.save(p)
    args = ["solve", p, "--ortho", SAMPLE / "ortho.tif", "--dem", SAMPLE / "dem.tif"]
    args += ["--camera", camera, "--approx", SAMPLE / "nadir.approx.json", *FAST]
    code = main([str(a) for a in args])
    line = solve_error(code, capsys.readouterr().err)
    size = "1000x1500" if photo == "turned" else "750x500"
    assert f"{p}: size {size} does not fit the camera, which gives no size" in line
    assert "principal point (749.5, 499.5) is the centre of a 1500x1000 image" in line
    why = "rotated (portrait vs landscape)" if photo == "turned" else "scaled by 0.5"
    assert why in line


def test_tiff_photo_with_a_codec_gdal_lacks_names_it(tmp_path: Path) -> None:
    """A TIFF photo compressed with a codec this GDAL lacks (JPEG XL, the compression tag of a
    deflate TIFF set to 50002 here) was "not a readable image (TIFF, JPEG or PNG)"; GDAL's
    reason is now given. As an ortho it already was."""
    import struct

    import tifffile

    from georeg.errors import InputError
    from georeg.photo import read_photo

    p = tmp_path / "jxl.tif"
    tifffile.imwrite(p, np.zeros((64, 64, 3), np.uint8), compression="zlib")
    with tifffile.TiffFile(p) as t:
        off, order = t.pages[0].tags[259].valueoffset, t.byteorder
    data = bytearray(p.read_bytes())
    data[off : off + 2] = struct.pack(order + "H", 50002)
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"jxl\.tif: not a readable image \(a TIFF GDAL ") as e:
        read_photo(p)
    assert "missing codec JXL" in str(e.value)


# -- an ortho whose alpha has a feathered edge ---------------------------------------------------


def test_feathered_alpha_is_a_mask(tmp_path: Path) -> None:
    """A mosaic's alpha band with a feathered (blended) edge crossing the file's centre: more
    than two values there, so it was taken for the near-infrared band of an RGBN ortho and
    ignored, and the transparent half read as valid black ground. Mostly 0 and 255 with a
    ramp between, it is a mask; random image values (an NIR band) still are not."""
    from rasterio.enums import ColorInterp

    from georeg.geo.raster import read_ortho

    with rasterio.open(SAMPLE / "ortho.tif") as ds:
        win = rasterio.windows.Window(1000, 1000, 1000, 1000)
        rgb, tr, crs = ds.read(window=win), ds.window_transform(win), ds.crs
    ramp = np.clip((np.arange(1000) - 500) / 20.0, 0.0, 1.0)  # across the centre
    alpha = np.broadcast_to(np.round(255 * ramp).astype(np.uint8), rgb.shape[1:])
    bands = np.concatenate([np.round(rgb * ramp).astype(np.uint8), alpha[None]])
    p = tmp_path / "feathered.tif"
    prof = dict(driver="GTiff", width=1000, height=1000, count=4, dtype="uint8", crs=crs)
    with rasterio.open(p, "w", transform=tr, photometric="RGB", **prof) as ds:
        ds.write(bands)
        ds.colorinterp = [ColorInterp.red, ColorInterp.green, ColorInterp.blue, ColorInterp.alpha]
    assert np.array_equal(read_ortho(p).valid, alpha > 0)
    nir = np.random.default_rng(0).integers(1, 256, (1000, 1000)).astype(np.uint8)
    with rasterio.open(p, "r+") as ds:
        ds.write(nir, 4)
    assert read_ortho(p).valid.all()


# -- an approximate z in the feet of its CRS -----------------------------------------------------


def test_approx_z_in_the_feet_of_its_crs_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The prior in a transverse Mercator in US survey feet (a state plane's kind), z in those
    feet too, as a US user writes it; z is metres unless the CRS has a vertical axis, so the
    camera was 6.3 km up and the solve ended in "the reference covers too little of the
    photo's footprint ... fill the DEM's voids". Now one round with z read in feet decides."""
    from pyproj import Transformer

    ftus = "+proj=tmerc +lat_0=0 +lon_0=21 +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=us-ft"
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    x, y = Transformer.from_crs(32734, ftus, always_xy=True).transform(a["x"], a["y"])
    a.update(crs=ftus, x=x, y=y, z=a["z"] / US_SURVEY_FOOT_M)
    approx = tmp_path / "approx.json"
    approx.write_text(json.dumps(a))
    line = solve_error(*run_solve(capsys, approx=approx)[::2])
    assert "the approximate z (APPROX.json 'z', --approx-xyzhpr) looks like US survey feet" in line
    assert "read as US survey feet (z=1997.9 m" in line and "EPSG:2230+6360" in line
