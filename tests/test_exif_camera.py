"""A camera from the photo's own tags (``georeg.exif_camera``), and the interior orientation's
uncertainty in the pose's std (``adjust``'s ``interior_sigma``).

Expected cameras are worked out by hand from the tag definitions (EXIF 2.3 / CIPA DC-008 for
the focal-plane resolution and the 35 mm equivalent, DJI's ``DewarpData`` layout), not by
georeg. The real drone frames (``../shared/data``, skipped without them) carry DJI's factory
calibration; it is compared with OpenSfM's self-calibration of the same flight, read from its
``reconstruction.json`` here by OpenSfM's documented model, not by georeg's reader.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from result_schema import read_valid
from solve_cli import FAST, solve_error

from georeg.camera import Camera, Pose
from georeg.cli import main
from georeg.errors import InputError
from georeg.exif_camera import FULL_FRAME_DIAGONAL_MM, camera_from_tags
from georeg.pnp.adjust import adjust

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
ODM = ROOT.parent / "shared" / "data" / "orthority_aerial_frames_eo" / "odm"

_EXIF_IFD = 0x8769


def _jpeg(
    path: Path, size: tuple[int, int], exif_ifd: dict[int, object], xmp: str | None = None
) -> Path:
    """A grey JPEG of ``size`` (w, h) with these Exif-IFD tags and XMP packet."""
    w, h = size
    rng = np.random.default_rng(0)
    im = Image.fromarray(rng.integers(0, 255, (h, w), dtype=np.uint8))
    exif = Image.Exif()
    ifd = exif.get_ifd(_EXIF_IFD)
    for k, v in exif_ifd.items():
        ifd[k] = v
    kw: dict[str, object] = {"exif": exif}
    if xmp is not None:
        kw["xmp"] = xmp.encode()
    im.save(path, "JPEG", **kw)  # type: ignore[arg-type]
    return path


def _dji_xmp(**fields: str) -> str:
    attrs = "\n".join(f'   drone-dji:{k}="{v}"' for k, v in fields.items())
    return (
        '<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF '
        'xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">'
        '<rdf:Description rdf:about="DJI Meta Data" '
        f'xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"\n{attrs}>'
        "</rdf:Description></rdf:RDF></x:xmpmeta>"
    )


def test_focal_length_and_focal_plane_resolution(tmp_path: Path) -> None:
    # 8.8 mm on a sensor of 5472 px over 13.2 mm: 414.545... px/mm, so 3648.0 px.
    p = _jpeg(tmp_path / "a.jpg", (96, 64), {0x920A: 8.8, 0xA20E: 5472 / 1.32, 0xA210: 3})
    tc = camera_from_tags(p)
    assert tc.camera.fx == pytest.approx(8.8 * 5472 / 13.2, rel=1e-9)
    assert tc.camera.fy == pytest.approx(tc.camera.fx, rel=1e-9)  # no Y resolution: square
    assert tc.camera.pp == pytest.approx((47.5, 31.5))  # the centre, pixel-centre convention
    assert tc.camera.dist.is_zero
    assert tc.source == "EXIF focal length and focal-plane resolution"
    assert tc.focal_sigma == pytest.approx(0.03)


def test_35mm_equivalent_uses_the_diagonal(tmp_path: Path) -> None:
    p = _jpeg(tmp_path / "b.jpg", (1368, 912), {0x920A: 8.8, 0xA405: 24})
    tc = camera_from_tags(p)
    # CIPA DC-008: same diagonal angle of view as on 36 x 24 mm (diagonal 43.267 mm).
    assert FULL_FRAME_DIAGONAL_MM == pytest.approx(43.2666, abs=1e-4)
    assert tc.camera.fx == pytest.approx(24 * math.hypot(1368, 912) / 43.26661, rel=1e-5)
    # The whole-millimetre rounding of the 35 mm figure adds to the marking's 3 %.
    assert tc.focal_sigma == pytest.approx(math.hypot(0.03, 0.5 / math.sqrt(3) / 24))


def test_dji_dewarp_data_on_a_resized_photo(tmp_path: Path) -> None:
    # Tags of a 5472 x 3648 frame on a photo resized 4x to 1368 x 912.
    xmp = _dji_xmp(
        DewarpData="2018-09-07;3657.02,3650.62,-4.03,23.10,-0.267098,0.111977,0.000924881,"
        "0.0000882056,-0.0331614",
        DewarpFlag="0",
        CalibratedFocalLength="3666.666504",
        CalibratedOpticalCenterX="2736.0",
        CalibratedOpticalCenterY="1824.0",
    )
    p = _jpeg(tmp_path / "c.jpg", (1368, 912), {0xA002: 5472, 0xA003: 3648}, xmp)
    tc = camera_from_tags(p)
    c = tc.camera
    assert tc.source == "DJI DewarpData calibration"
    assert (c.fx, c.fy) == pytest.approx((3657.02 / 4, 3650.62 / 4), rel=1e-9)
    # Centre of the full frame (corner origin) 2736 + offset, scaled by 1/4, then to pixel
    # centres (-0.5).
    assert c.pp == pytest.approx(((2736 - 4.03) / 4 - 0.5, (1824 + 23.10) / 4 - 0.5))
    # OpenCV's k1, k2, p1, p2, k3 order, by name.
    d = c.dist
    assert (d.k1, d.k2, d.p1, d.p2, d.k3) == pytest.approx(
        (-0.267098, 0.111977, 0.000924881, 0.0000882056, -0.0331614)
    )
    assert tc.principal_point_sigma_px == pytest.approx(0.002 * 1368)
    # fx and fy calibrated apart, 0.5 % each: a common 0.35 % and an aspect 0.71 %.
    assert tc.interior_sigma == pytest.approx((0.005 / math.sqrt(2), 2.736, 0.005 * math.sqrt(2)))


def test_public_name() -> None:
    import georeg

    assert georeg.camera_from_tags is camera_from_tags and "camera_from_tags" in georeg.__all__


def test_dji_already_undistorted_and_calibrated_focal_only(tmp_path: Path) -> None:
    xmp = _dji_xmp(DewarpData="d;3657.02,3650.62,0,0,-0.27,0.11,0,0,-0.03", DewarpFlag="1")
    tc = camera_from_tags(_jpeg(tmp_path / "d.jpg", (96, 64), {}, xmp))
    assert tc.camera.dist.is_zero and "already undistorted" in tc.source
    xmp = _dji_xmp(
        CalibratedFocalLength="100.0",
        CalibratedOpticalCenterX="48.0",
        CalibratedOpticalCenterY="32.0",
    )
    tc = camera_from_tags(_jpeg(tmp_path / "e.jpg", (96, 64), {}, xmp))
    assert tc.source == "DJI calibrated focal length"
    assert (tc.camera.fx, tc.camera.pp) == (100.0, (47.5, 31.5))


def test_focal_tags_that_disagree_are_refused(tmp_path: Path) -> None:
    # 8.8 mm at 414.5 px/mm is 3648 px; a 35 mm figure of 24 mm on this 96 x 64 image is 64 px.
    p = _jpeg(
        tmp_path / "g.jpg", (96, 64), {0x920A: 8.8, 0xA20E: 5472 / 1.32, 0xA210: 3, 0xA405: 24}
    )
    with pytest.raises(InputError, match="disagree on the focal length"):
        camera_from_tags(p)
    # They agree on a 5472 x 3648 frame's tags resized to 1368 x 912 (24 mm: 3647 px full size).
    tags = {0x920A: 8.8, 0xA20E: 5472 / 1.32, 0xA210: 3, 0xA405: 24, 0xA002: 5472, 0xA003: 3648}
    p = _jpeg(tmp_path / "h.jpg", (1368, 912), tags)
    assert camera_from_tags(p).camera.fx == pytest.approx(3648 / 4)


@pytest.mark.parametrize(
    ("size", "why"),
    [((1368, 800), "cropped or resized unevenly"), ((912, 1368), "turned by 90 degrees")],
)
def test_tags_of_another_frame_are_refused(tmp_path: Path, size: tuple[int, int], why: str) -> None:
    p = _jpeg(tmp_path / "f.jpg", size, {0x920A: 8.8, 0xA405: 24, 0xA002: 5472, 0xA003: 3648})
    with pytest.raises(InputError, match=why):
        camera_from_tags(p)


def _solve(capsys: pytest.CaptureFixture[str], photo: Path, *extra: str) -> tuple[int, str]:
    """(exit status, stderr) of ``georeg solve`` of ``photo`` on the sample scene."""
    args = ["solve", str(photo), "--ortho", str(SAMPLE / "ortho.tif")]
    args += ["--dem", str(SAMPLE / "dem.tif"), "--approx", str(SAMPLE / "nadir.approx.json")]
    args += FAST
    code = main([*args, *extra])
    return code, capsys.readouterr().err


def test_solve_without_camera_and_without_focal_tags_says_so(
    capsys: pytest.CaptureFixture[str],
) -> None:
    line = solve_error(*_solve(capsys, SAMPLE / "nadir.jpg"))
    assert "nadir.jpg" in line and "no focal length" in line and "--camera" in line


def test_a_focal_length_without_the_sensor_size_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """EXIF FocalLength alone (no focal-plane resolution, no 35 mm equivalent): the tags hold
    a focal length, but not what turns it into pixels; said so, not "no focal length"."""
    p = _jpeg(tmp_path / "f.jpg", (1500, 1000), {0x920A: 8.8})
    line = solve_error(*_solve(capsys, p))
    assert "f.jpg" in line and "a focal length (8.8 mm) but not the sensor's size" in line
    assert "no focal length" not in line and "--camera" in line


def test_solve_takes_the_camera_from_the_tags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The bundled nadir photo with its camera's focal length written into its EXIF
    (focal-plane resolution): solved without --camera, the pose is the one solved with that
    camera as a file, and the std grows by the interior term alone."""
    cam = json.loads((SAMPLE / "camera.json").read_text())
    f_px = float(np.mean(cam["focal_px"])) if isinstance(cam["focal_px"], list) else cam["focal_px"]
    w, h = cam["size"]
    with Image.open(SAMPLE / "nadir.jpg") as im:
        exif = Image.Exif()
        ifd = exif.get_ifd(_EXIF_IFD)
        # f = 10 mm at f_px / 10 px per mm: the camera file's focal length exactly.
        ifd[0x920A], ifd[0xA20E], ifd[0xA20F], ifd[0xA210] = 10.0, f_px / 10, f_px / 10, 4
        im.save(tmp_path / "nadir.jpg", "JPEG", exif=exif, quality=95)
    photo = tmp_path / "nadir.jpg"
    # The camera the tags describe, as a file: the sample's without its (small) distortion.
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps({k: v for k, v in cam.items() if k != "distortion"}))
    code, err = _solve(capsys, photo, "--camera", str(plain), "--out", str(tmp_path / "given.json"))
    assert code == 0, err
    code, err = _solve(capsys, photo, "--out", str(tmp_path / "tags.json"))
    assert code == 0, err
    assert "no camera file given" in err  # warned on the terminal too
    a = read_valid(tmp_path / "given.json")
    b = read_valid(tmp_path / "tags.json")  # the schema knows "camera" and the interior term
    # The camera recorded is a camera file georeg (and the user) can read back.
    (tmp_path / "cam.json").write_text(json.dumps(b["camera"]))
    assert Camera.from_json(tmp_path / "cam.json") == Camera.from_json(plain)
    assert (w, h) == (b["camera"]["size"][0], b["camera"]["size"][1])
    assert "no camera file given" in b["warnings"][0] and "focal 3 %" in b["warnings"][0]
    # Same camera, same photo: the same pose to the printed digits' rounding.
    assert b["center"] == pytest.approx(a["center"], abs=0.01)
    inter = b["std_terms"]["interior"]
    assert a["std_terms"]["interior"]["z"] == 0.0
    # A 3 % focal error moves a nadir camera's height by 3 % of its height above ground.
    above = a["center"]["z"] - 300.0  # the sample's terrain lies at 0-600 m
    assert 0.01 * above < inter["z"] < 0.05 * (above + 300.0)
    for k in ("x", "y", "z", "heading", "pitch", "roll"):
        assert b["std"][k] ** 2 == pytest.approx(a["std"][k] ** 2 + inter[k] ** 2, rel=0.05)
    # georeg ortho without --camera takes the camera that RESULT.json records.
    ortho = tmp_path / "o.tif"
    args = ["ortho", str(photo), "--dem", str(SAMPLE / "dem.tif"), "--pose-json"]
    assert main([*args, str(tmp_path / "tags.json"), "--out", str(ortho)]) == 0
    import rasterio

    with rasterio.open(ortho) as ds:
        assert ds.crs is not None and ds.count >= 1 and ds.read(1).any()


def _grid_problem(
    seed: int,
) -> tuple[Pose, np.ndarray, np.ndarray, np.ndarray, Camera]:
    """An oblique camera over rough ground and its exact observations."""
    rng = np.random.default_rng(seed)
    cam = Camera(
        focal_px=(1500.0, 1490.0),
        size=(2000, 1500),
        principal_point=(1010.0, 740.0),
        distortion={"k1": -0.12, "k2": 0.05, "p1": 0.001, "p2": -0.0005, "k3": 0.0},
    )
    pose = Pose.from_heading_pitch_roll(np.array([100.0, -50.0, 900.0]), 30.0, 20.0, 2.0)
    uv = np.stack([rng.uniform(50, 1950, 60), rng.uniform(50, 1450, 60)], axis=1)
    rays = (pose.R.T @ np.c_[cam.normalized(uv), np.ones(60)].T).T  # world directions
    depth = rng.uniform(600.0, 1200.0, 60)  # ground 600-1200 m below the camera
    X = pose.center + rays * (depth / -rays[:, 2])[:, None]
    return pose, X, uv, np.broadcast_to(np.eye(2) * 0.09, (60, 2, 2)).copy(), cam


def test_interior_term_is_the_pose_shift_of_a_one_sigma_camera_error() -> None:
    """The propagated term equals, per parameter, the pose change of re-solving the same
    observations with the camera moved by its 1 sigma (finite differences: no linearisation
    shared with the code)."""
    pose, X, uv, cov, cam = _grid_problem(3)
    uv = pose.project(X, cam)  # exact observations
    sf, spp, sa = 0.01, 4.0, 0.006
    base = adjust(pose, X, uv, cov, cam, interior_sigma=(sf, spp, sa), estimate_model_error=False)
    shifted = [
        Camera(focal_px=(cam.fx * (1 + sf), cam.fy * (1 + sf)), size=cam.size,
               principal_point=cam.pp, distortion=cam.dist),
        Camera(focal_px=cam.focal_px, size=cam.size, distortion=cam.dist,
               principal_point=(cam.pp[0] + spp, cam.pp[1])),
        Camera(focal_px=cam.focal_px, size=cam.size, distortion=cam.dist,
               principal_point=(cam.pp[0], cam.pp[1] + spp)),
        Camera(focal_px=(cam.fx * (1 + sa / 2), cam.fy * (1 - sa / 2)), size=cam.size,
               principal_point=cam.pp, distortion=cam.dist),
    ]  # fmt: skip
    var = np.zeros(6)
    for c in shifted:
        # The term is the adjustment's linear response on its points: re-solved on all of
        # them (a camera error moves every observation; the screening would set aside those
        # it moves most, another estimator).
        a = adjust(pose, X, uv, cov, c, estimate_model_error=False, reject_sigma=None)
        d = np.r_[
            a.pose.center - base.pose.center,
            np.array(a.pose.heading_pitch_roll()) - np.array(base.pose.heading_pitch_roll()),
        ]
        var += d**2
    got = base.std_terms["interior"]
    assert isinstance(got, dict)
    for i, k in enumerate(("x", "y", "z", "heading", "pitch", "roll")):
        assert got[k] == pytest.approx(math.sqrt(var[i]), rel=0.03, abs=1e-6), k
        assert base.std[k] >= got[k]
    # Without interior_sigma the term is zero and the std is unchanged.
    plain = adjust(pose, X, uv, cov, cam, estimate_model_error=False)
    assert plain.std_terms["interior"] == {k: 0.0 for k in got}


# -- the real drone frames ----------------------------------------------------------------


needs_odm = pytest.mark.skipif(not (ODM / "images").is_dir(), reason=f"{ODM} absent")


@pytest.mark.shared_data
@needs_odm
@pytest.mark.parametrize("frame", ["100_0005_0018", "100_0005_0140"])
def test_dji_factory_calibration_agrees_with_opensfm(frame: str) -> None:
    """DJI's factory calibration in the frames' XMP against OpenSfM's self-calibration of
    the flight (its 'brown' model: normalized by max(w, h) on both axes, the origin at the
    image centre): within twice the sigma the tags' camera claims."""
    tc = camera_from_tags(ODM / "images" / f"{frame}.tif")
    rec = json.loads((ODM / "opensfm" / "reconstruction.json").read_text())[0]
    (sfm,) = rec["cameras"].values()
    w, h = sfm["width"], sfm["height"]
    m = max(w, h)
    c = tc.camera
    assert c.size == (w, h)
    f_sfm = sfm["focal_x"] * m
    assert abs(c.f / f_sfm - 1.0) <= 2 * tc.focal_sigma
    assert sfm["focal_y"] == sfm["focal_x"]  # square pixels in the self-calibration
    assert abs(c.fx / c.fy - 1.0) <= 2 * tc.aspect_sigma
    pp_sfm = ((w - 1) / 2 + sfm["c_x"] * m, (h - 1) / 2 + sfm["c_y"] * m)
    for a, b in zip(c.pp, pp_sfm, strict=True):
        assert abs(a - b) <= 2 * tc.principal_point_sigma_px
    # Distortion: the two models move the image corners alike (OpenCV's Brown model on
    # normalized coordinates; compared at the corner's normalized position, in pixels).
    corner = np.array([(w / 2) / c.f, (h / 2) / c.f])
    x, y = corner
    r2 = x * x + y * y

    def moved(k1: float, k2: float, k3: float, p1: float, p2: float) -> np.ndarray:
        rad = k1 * r2 + k2 * r2**2 + k3 * r2**3
        return np.array(
            [x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
             y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y]
        ) * c.f  # fmt: skip

    d = c.dist
    ours = moved(d.k1, d.k2, d.k3, d.p1, d.p2)
    theirs = moved(sfm["k1"], sfm["k2"], sfm["k3"], sfm["p1"], sfm["p2"])
    # About 100 px of barrel distortion at the corner; the calibrations agree to a few px
    # (the principal point's 2-sigma is 5.5 px here).
    assert np.abs(ours).max() > 50
    assert np.abs(ours - theirs).max() <= 2 * tc.principal_point_sigma_px


def _tagged_copy(src: Path, dst: Path, focal_mm: float = 10.0) -> Path:
    """``src`` saved as ``dst`` with the sample camera's focal length in its EXIF (mm and
    focal-plane resolution)."""
    f_px = float(json.loads((SAMPLE / "camera.json").read_text())["focal_px"])
    with Image.open(src) as im:
        exif = Image.Exif()
        ifd = exif.get_ifd(_EXIF_IFD)
        ifd[0x920A], ifd[0xA20E], ifd[0xA20F], ifd[0xA210] = focal_mm, f_px / 10, f_px / 10, 4
        im.save(dst, "JPEG", exif=exif, quality=95)
    return dst


def _flight(photos: Path, out: Path, *extra: str) -> int:
    args = ["flight", str(photos), "--ortho", str(SAMPLE / "ortho.tif"), "--dem"]
    return main([*args, str(SAMPLE / "dem.tif"), "--out", str(out), *extra])


def test_flight_takes_the_camera_from_the_photos_tags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A flight without --camera: every photo solved with the tags' camera and its sigma; the
    flight's Orthority camera file is that camera; a rerun skips the photos (same inputs);
    the flight files are rebuilt from the results alone (--collect, no camera)."""
    import yaml

    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("nadir", "oblique30"):
        _tagged_copy(SAMPLE / f"{name}.jpg", photos / f"{name}.jpg")
        (photos / f"{name}.approx.json").write_text((SAMPLE / f"{name}.approx.json").read_text())
    out = tmp_path / "out"
    assert _flight(photos, out) == 0, capsys.readouterr()
    for name in ("nadir", "oblique30"):
        d = read_valid(out / f"{name}.result.json")
        assert d["status"] == "ok"
        assert "no camera file given" in d["warnings"][0], d["warnings"]
        assert d["std_terms"]["interior"]["z"] > 0.0
        assert d["camera"]["focal_px"] == pytest.approx(1451.0)
    (oty,) = yaml.safe_load((out / "orthority_int_param.yaml").read_text()).values()
    # Orthority's focal length is relative to the larger side (its docs: 'focal_len' with
    # 'sensor_size' unset is normalised).
    assert "focal_len" in oty
    capsys.readouterr()
    assert _flight(photos, out) == 0
    assert "2 before" in capsys.readouterr().out
    (out / "exterior_orientations.csv").unlink()
    assert main(["flight", "--collect", "--ortho", str(SAMPLE / "ortho.tif"), "--dem",
                 str(SAMPLE / "dem.tif"), "--out", str(out)]) == 0  # fmt: skip
    assert (out / "exterior_orientations.csv").is_file()


def test_flight_of_two_cameras_without_camera_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    photos = tmp_path / "photos"
    photos.mkdir()
    _tagged_copy(SAMPLE / "nadir.jpg", photos / "a.jpg", 10.0)
    _tagged_copy(SAMPLE / "nadir.jpg", photos / "b.jpg", 12.0)  # zoomed in
    line = solve_error(_flight(photos, tmp_path / "out"), capsys.readouterr().err)
    assert "b.jpg" in line and "another camera" in line and "--camera" in line
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.shared_data
@needs_odm
def test_real_drone_frame_without_a_camera_file_is_covered_by_its_std(tmp_path: Path) -> None:
    """A real DJI frame solved with the camera from its own tags (georeg.georegister with
    camera=None) against a mosaic of the other frames (tests/accuracy_cases.py): the SfM
    truth lies within 3 of the reported std on every axis (a correct std fails this in 0.3 %
    of axes), where the std without the interior term does not cover the height."""
    import accuracy_cases as ac

    import georeg

    case = ac.odm_case("100_0005_0018", 4000, tmp_path)
    kw, _ = ac.georegister_kwargs(case, "render")
    res = georeg.georegister(
        ODM / "images" / "100_0005_0018.tif", case.ortho_path, case.dem_path, None,
        case.approx, **kw,
    )  # fmt: skip
    assert "no camera file given" in res.warnings[0]
    err = ac.pose_errors(res, case.truth)
    inter = res.std_terms["interior"]
    for k in ac.AXES:
        assert abs(err[k]) <= 3 * res.std[k], (k, err[k], res.std[k])
    # The focal length from the tags is off the SfM one by 0.28 %: at ~115 m range that is
    # a decimetre or more of height, many times the match-only std of z.
    without = math.sqrt(max(res.std["z"] ** 2 - inter["z"] ** 2, 0.0))
    assert abs(err["z"]) > 3 * without


def test_georegister_without_camera_needs_a_photo_file() -> None:
    import georeg

    img = np.zeros((100, 150), np.float32)
    with pytest.raises(InputError, match="photo is an array: give a camera"):
        georeg.georegister(img, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", None, None)


def _with_gps(src: Path, dst: Path, xyz: tuple[float, float, float], epsg: int) -> Path:
    """``src`` saved as ``dst`` with an EXIF GPS block at ``xyz`` (in ``epsg``; altitude
    above sea level), as a camera with a GPS unit writes it (degrees, minutes, seconds)."""
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(epsg, 4326, always_xy=True).transform(xyz[0], xyz[1])

    def dms(v: float) -> tuple[float, float, float]:
        v = abs(v)
        d, m = int(v), int((v - int(v)) * 60)
        return (float(d), float(m), (v - d - m / 60.0) * 3600.0)

    with Image.open(src) as im:
        exif = Image.Exif()
        gps = exif.get_ifd(0x8825)
        gps[1], gps[2] = ("S" if lat < 0 else "N"), dms(lat)
        gps[3], gps[4] = ("W" if lon < 0 else "E"), dms(lon)
        gps[5], gps[6] = b"\x00", float(xyz[2])
        im.save(dst, "JPEG", exif=exif, quality=95)
    return dst


def test_solve_from_a_gps_position_without_attitude_searches_around_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A near-vertical photo whose tags give a GPS position (20 m off) but no attitude, and
    no --approx: the global search around the position finds it, and the pose lies within 3
    of its std of the truth (the sample's own truth file)."""
    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    x, y, z = truth["pose"]["center"]
    photo = _with_gps(
        SAMPLE / "nadir.jpg", tmp_path / "gps.jpg", (x + 12.0, y - 16.0, z + 25.0), 32734
    )
    args = ["solve", str(photo), "--ortho", str(SAMPLE / "ortho.tif"), "--dem"]
    args += [str(SAMPLE / "dem.tif"), "--camera", str(SAMPLE / "camera.json"), *FAST]
    code = main([*args, "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 0, err
    d = read_valid(tmp_path / "r.json")
    assert "position but no attitude" in d["warnings"][0]
    assert any("global search" in w for w in d["warnings"][1:])
    for k, v in zip("xyz", (x, y, z), strict=True):
        assert abs(d["center"][k] - v) <= 3 * d["std"][k], (k, d["center"][k], v, d["std"][k])
    assert (
        abs((d["heading_deg"] - truth["pose"]["heading"] + 180) % 360 - 180)
        <= 3 * d["std"]["heading"]
    )


def test_flight_searches_around_the_gps_position_of_a_photo_without_attitude(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    x, y, z = truth["pose"]["center"]
    photos = tmp_path / "photos"
    photos.mkdir()
    _with_gps(SAMPLE / "nadir.jpg", photos / "gps.jpg", (x - 20.0, y + 10.0, z - 30.0), 32734)
    out = tmp_path / "out"
    assert _flight(photos, out, "--camera", str(SAMPLE / "camera.json")) == 0, capsys.readouterr()
    d = read_valid(out / "gps.result.json")
    assert "position but no attitude" in d["warnings"][0]
    assert math.hypot(d["center"]["x"] - x, d["center"]["y"] - y) <= 3 * math.hypot(
        d["std"]["x"], d["std"]["y"]
    )


@pytest.mark.parametrize("kind", ["xyz", "lla", "table", "odm"])
def test_a_prior_of_a_position_alone_searches_around_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    """An APPROX.json that gives the camera's position (easting, northing or latitude,
    longitude; 20 m off) and no attitude, or a geotag table of positions alone (filename,
    latitude, longitude, altitude), was refused ('field heading is required'): solve and
    flight now search for the pose around it, as for a photo's GPS tags, and the pose lies
    within 3 of its std of the truth."""
    from pyproj import Transformer

    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    x, y, z = truth["pose"]["center"]
    lon, lat = Transformer.from_crs(32734, 4326, always_xy=True).transform(x + 12.0, y - 16.0)
    photos = tmp_path / "photos"
    photos.mkdir()
    photo = photos / "p.jpg"
    photo.write_bytes((SAMPLE / "nadir.jpg").read_bytes())
    if kind == "odm":  # OpenDroneMap's geo.txt: projection line, name x y z yaw pitch roll
        prior = tmp_path / "geo.txt"
        prior.write_text(f"EPSG:4326\np.jpg {lon!r} {lat!r} {z + 25.0} 0 0 0\n")
    elif kind == "table":
        prior = tmp_path / "geotags.csv"
        prior.write_text(
            f"filename,latitude,longitude,altitude\np.jpg,{lat!r},{lon!r},{z + 25.0}\n"
        )
    else:
        d: dict[str, object] = {"crs": "EPSG:32734", "x": x + 12.0, "y": y - 16.0, "z": z + 25.0}
        if kind == "lla":
            d = {"latitude": lat, "longitude": lon, "altitude": z + 25.0}
        prior = photos / "p.approx.json"
        prior.write_text(json.dumps(d))
    args = ["solve", str(photo), "--ortho", str(SAMPLE / "ortho.tif"), "--dem"]
    args += [str(SAMPLE / "dem.tif"), "--camera", str(SAMPLE / "camera.json"), *FAST]
    code = main([*args, "--approx", str(prior), "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 0, err
    out = tmp_path / "out"
    table = ("--approx", str(prior)) if kind in ("table", "odm") else ()
    code = _flight(photos, out, "--camera", str(SAMPLE / "camera.json"), *table)
    assert code == 0, capsys.readouterr()
    for r in (read_valid(tmp_path / "r.json"), read_valid(out / "p.result.json")):
        assert "a position without an attitude: searched for the pose" in r["warnings"][0]
        for k, v in zip("xyz", (x, y, z), strict=True):
            assert abs(r["center"][k] - v) <= 3 * r["std"][k], (k, r["center"][k], v, r["std"][k])


def test_georegister_searches_around_a_mapping_of_a_position_alone() -> None:
    """The Python API as the CLI: ``approx`` a mapping (or APPROX.json) of a position and no
    attitude is searched for around it, and the result's first warning says so (it was
    'approx: field heading is required')."""
    import georeg

    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    x, y, z = truth["pose"]["center"]
    r = georeg.georegister(
        SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif", SAMPLE / "camera.json",
        {"crs": "EPSG:32734", "x": x - 15.0, "y": y + 10.0, "z": z + 20.0}, n_landmarks=40,
    )  # fmt: skip
    assert r.warnings[0].startswith("approx: a position without an attitude: searched for")
    for k, v in enumerate((x, y, z)):
        assert abs(r.center[k] - v) <= 3 * r.std["xyz"[k]]


@pytest.mark.parametrize("value", ["1,2,3,4", "5", "-1,2", "1,2,100"])
def test_interior_sigma_option_is_checked(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _solve(capsys, SAMPLE / "nadir.jpg", "--camera", str(SAMPLE / "camera.json"),
                       "--interior-sigma", value)  # fmt: skip
    assert "--interior-sigma" in solve_error(code, err)


def test_flight_refuses_a_tagged_photo_the_camera_does_not_fit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A flight without --camera: a photo with no focal tags at all is solved with the
    flight's camera, but one whose tags describe another frame (cropped after it was taken)
    stops the flight before any work."""
    photos = tmp_path / "photos"
    photos.mkdir()
    _tagged_copy(SAMPLE / "nadir.jpg", photos / "a.jpg")
    with Image.open(SAMPLE / "nadir.jpg") as im:
        exif = Image.Exif()
        ifd = exif.get_ifd(_EXIF_IFD)
        ifd[0x920A], ifd[0xA20E], ifd[0xA210], ifd[0xA002], ifd[0xA003] = 10.0, 145.1, 4, 1500, 1000
        im.crop((0, 0, 1500, 900)).save(photos / "b.jpg", "JPEG", exif=exif, quality=95)
    line = solve_error(_flight(photos, tmp_path / "out"), capsys.readouterr().err)
    assert "b.jpg" in line and "cropped" in line
