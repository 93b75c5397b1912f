"""End-to-end georegistration: photo + ortho + DEM + approximate pose -> pose.

Acceptance (the issue's "done when"): on synthesized imagery (nadir and 30-45 degree obliques,
approximate pose off by up to 100 m and 5 degrees) the camera centre is recovered to within one
GSD horizontally and the attitude to within 0.05 degrees, with no wrong landmark in the final
consensus set. Truth comes from the renderer's pose, never from the pipeline: the GSD is
computed here from the truth pose and the DEM, and every consensus landmark is checked
against where the *true* pose puts it.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from pyproj import CRS

from georeg.camera import Camera, Pose
from georeg.errors import InputError, ResectionError
from georeg.geo.crs import transform_points, true_heading
from georeg.geo.raster import Raster, read_dem, read_ortho
from georeg.pipeline import ApproxPose, GeoregResult, georegister
from georeg.rotation import rotation_angle_deg
from georeg.synth import load_truth_pose, photo_ground_points, render_photo, synthesize

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
SHARED = ROOT.parent / "shared" / "data"
SWELLENDAM = SHARED / "swellendam_ngi_ortho_srtm"
UTM34S = CRS.from_epsg(32734)

#: Largest distance (px) between a consensus landmark's match and its true image position.
#: Correct matches on these scenes lie within ~1.4 px of the truth (the model errors of
#: rendering vs. matching: DEM interpolation, blur, foreshortening of the chip; the resection's
#: gate at the 0.3 px sigma floor is ~1.3 px), whereas a wrong landmark -- a similar feature
#: elsewhere, a repeated texture -- lies at least a correlation main lobe away, several pixels.
CONSENSUS_TOL_PX = 1.5
ATTITUDE_TOL_DEG = 0.05


# -- checks ------------------------------------------------------------------------------------


def truth_gsd(dem: Raster, camera: Camera, pose: Pose) -> float:
    """Metres per pixel at the image centre: camera-to-ground distance / focal length."""
    assert camera.size is not None
    w, h = camera.size
    P, ok = photo_ground_points(dem, camera, pose, [[(w - 1) / 2.0, (h - 1) / 2.0]])
    assert ok[0], "the image centre's ray misses the DEM"
    return float(np.linalg.norm(P[0] - pose.center)) / camera.f


def check_result(
    r: GeoregResult, truth: Pose, camera: Camera, dem_truth: Raster, label: str
) -> dict[str, float]:
    """Assert the acceptance criteria; return the measured errors (for the report)."""
    gsd = truth_gsd(dem_truth, camera, truth)
    d = r.pose.center - truth.center
    e_h = float(np.hypot(d[0], d[1]))
    e_att = rotation_angle_deg(r.pose.R, truth.R)
    nums = {"gsd_m": gsd, "horiz_m": e_h, "horiz_gsd": e_h / gsd, "vert_m": float(abs(d[2]))}
    nums["attitude_deg"] = e_att
    print(f"{label}: " + ", ".join(f"{k} {v:.4f}" for k, v in nums.items()))
    assert e_h <= gsd, f"{label}: horizontal error {e_h:.3f} m > 1 GSD ({gsd:.3f} m)"
    assert e_att <= ATTITUDE_TOL_DEG, f"{label}: attitude error {e_att:.4f} deg"

    # No wrong landmark in the consensus: the landmark's map point, on the true terrain,
    # seen through the true pose, is where it was matched.
    good = [m for m in r.matches if m.ok]
    inl = r.resection.inliers
    assert len(good) == inl.size
    cons = [m for m, i in zip(good, inl, strict=True) if i]
    assert len(cons) >= 20, f"{label}: only {len(cons)} landmarks in the consensus"
    xyz = np.array([m.xyz for m in cons])
    z, okz = dem_truth.sample(xyz[:, 0], xyz[:, 1])
    assert okz.all()
    uv_true = truth.project(np.column_stack([xyz[:, :2], z]), camera)
    err = np.hypot(*(np.array([m.uv for m in cons]) - uv_true).T)
    worst = int(np.argmax(err))
    assert err[worst] <= CONSENSUS_TOL_PX, (
        f"{label}: consensus landmark {cons[worst].landmark_id} is {err[worst]:.2f} px from "
        "its true position"
    )
    nums["consensus"] = len(cons)
    nums["max_consensus_err_px"] = float(err.max())
    return nums


def perturbed(
    truth: Pose, crs: CRS, azimuth_deg: float, dz: float, dhpr: tuple[float, float, float]
) -> ApproxPose:
    """An approximate pose 100 m from the truth horizontally (towards ``azimuth_deg``)."""
    a = math.radians(azimuth_deg)
    h, p, r = truth.heading_pitch_roll()
    c = truth.center
    return ApproxPose(
        crs,
        c[0] + 100.0 * math.sin(a),
        c[1] + 100.0 * math.cos(a),
        c[2] + dz,
        h + dhpr[0],
        p + dhpr[1],
        r + dhpr[2],
    )


def aimed_pose(
    dem: Raster, target: tuple[float, float], agl: float, heading: float, pitch: float, roll: float
) -> Pose:
    """A camera ``agl`` metres above the ground point ``target`` it looks at (axis through it)."""
    z, ok = dem.sample(target[0], target[1])
    assert ok
    back = agl * math.tan(math.radians(pitch))
    hr = math.radians(heading)
    c = np.array([target[0] - back * math.sin(hr), target[1] - back * math.cos(hr), float(z) + agl])
    return Pose.from_heading_pitch_roll(c, heading, pitch, roll)


# -- the bundled sample scene -------------------------------------------------------------------


@pytest.fixture(scope="module")
def sample_camera() -> Camera:
    return Camera.from_json(SAMPLE / "camera.json")


@pytest.fixture(scope="module")
def sample_dem() -> Raster:
    return read_dem(SAMPLE / "dem.tif")


@pytest.mark.parametrize("name", ["nadir", "oblique30", "oblique45"])
def test_sample_scene(name: str, sample_camera: Camera, sample_dem: Raster) -> None:
    approx = ApproxPose.from_json(SAMPLE / f"{name}.approx.json")
    truth = load_truth_pose(SAMPLE / f"{name}.truth.json")
    r = georegister(
        SAMPLE / f"{name}.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx
    )
    assert r.working_crs.equals(UTM34S) and r.crs.equals(UTM34S)
    np.testing.assert_allclose(r.center, r.pose.center)
    check_result(r, truth, sample_camera, sample_dem, name)
    # The reported precision is honest: the error is within a few standard deviations.
    d = r.pose.center - truth.center
    assert np.hypot(d[0], d[1]) <= 5.0 * math.hypot(r.std["x"], r.std["y"]) + 0.05


def _reprojected(src: Path, dst: Path, crs: str) -> Path:
    """``src`` warped into ``crs`` by GDAL (bilinear), as a user's reference often comes."""
    import rasterio
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    with rasterio.open(src) as s:
        tr, w, h = calculate_default_transform(s.crs, crs, s.width, s.height, *s.bounds)
        prof = {
            k: v for k, v in s.profile.items() if k not in ("photometric", "compress", "blockxsize")
        }
        prof.update(crs=crs, transform=tr, width=w, height=h, compress="deflate")
        with rasterio.open(dst, "w", **prof) as d:
            for b in range(1, s.count + 1):
                reproject(rasterio.band(s, b), rasterio.band(d, b), resampling=Resampling.bilinear)
    return dst


@pytest.mark.parametrize("name", ["nadir", "oblique45"])
def test_web_mercator_reference_solves_true_to_scale(
    name: str, sample_camera: Camera, sample_dem: Raster, tmp_path: Path
) -> None:
    # Web Mercator is metric but 1.21x too large here (1 / cos 34 deg): solved in it as one
    # Cartesian frame with heights, the flying height came out 1.21x too (376 m too high on the
    # nadir photo). The solve runs in the UTM zone and writes the ortho's CRS.
    ortho = _reprojected(SAMPLE / "ortho.tif", tmp_path / "ortho_3857.tif", "EPSG:3857")
    dem = _reprojected(SAMPLE / "dem.tif", tmp_path / "dem_3857.tif", "EPSG:3857")
    approx = ApproxPose.from_json(SAMPLE / f"{name}.approx.json")
    truth = load_truth_pose(SAMPLE / f"{name}.truth.json")
    r = georegister(SAMPLE / f"{name}.jpg", ortho, dem, sample_camera, approx)
    assert r.working_crs.equals(UTM34S) and r.crs.to_epsg() == 3857
    check_result(r, truth, sample_camera, sample_dem, f"{name} (Web Mercator reference)")
    assert abs(r.pose.center[2] - truth.center[2]) <= 3.0 * r.std["z"]
    # The written position is the working-frame one carried into Web Mercator.
    x, y = transform_points(UTM34S, 3857, [r.pose.center[0]], [r.pose.center[1]])
    np.testing.assert_allclose(r.center, [x[0], y[0], r.pose.center[2]], atol=1e-6)


# -- new photos synthesized from the sample ortho + DEM -----------------------------------------

# (name, ground target, height above it, heading, pitch, roll, prior azimuth, dz, d(hpr)).
# Each prior is off by the full 100 m horizontally and 5 degrees in every angle.
SYNTH_CASES = [
    ("nadir-h120", (331300.0, 6228700.0), 1500.0, 120.0, 0.0, -1.5, 45.0, 40.0, (5, -5, 5)),
    ("oblique30-h300", (331600.0, 6228300.0), 1000.0, 300.0, 30.0, 2.0, 315.0, -40.0, (-5, 5, -5)),
    ("oblique45-h135", (331400.0, 6228600.0), 750.0, 135.0, 45.0, -1.0, 135.0, 40.0, (5, 5, 5)),
]


@pytest.fixture(scope="module")
def sample_ortho() -> Raster:
    return read_ortho(SAMPLE / "ortho.tif")


@pytest.mark.parametrize("case", SYNTH_CASES, ids=[c[0] for c in SYNTH_CASES])
def test_synthesized_photo(
    case: tuple, sample_camera: Camera, sample_dem: Raster, sample_ortho: Raster
) -> None:
    name, target, agl, head, pitch, roll, az, dz, dhpr = case
    truth = aimed_pose(sample_dem, target, agl, head, pitch, roll)
    img, valid = render_photo(
        sample_ortho,
        sample_dem,
        sample_camera,
        truth,
        noise_std=2.5,
        blur_sigma=0.6,
        gain=1.05,
        gamma=0.95,
        vignetting=0.3,
        seed=sum(map(ord, name)),
    )
    assert valid.all()
    approx = perturbed(truth, UTM34S, az, dz, dhpr)
    r = georegister(img, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx)
    check_result(r, truth, sample_camera, sample_dem, name)


# -- real NGI orthophoto + SRTM (test-only data, skipped when absent) ---------------------------

REAL_ORTHO = SWELLENDAM / "3420B_2010_328_RGB_LATLNG.tif"
REAL_CASES = [
    # (name, lon, lat, height above ground, heading, pitch, roll, DEM file, its extra nodata)
    ("ngi-nadir", 20.512, -34.040, 2000.0, 20.0, 0.0, 1.0, "srtm_41_19_4326.tif", None),
    ("ngi-oblique30", 20.513, -34.030, 1500.0, 170.0, 30.0, -1.0, "srtm_41_19.tif", 0.0),
]


@pytest.mark.shared_data
@pytest.mark.parametrize("case", REAL_CASES, ids=[c[0] for c in REAL_CASES])
def test_real_ngi_ortho_srtm(case: tuple, tmp_path: Path) -> None:
    if not REAL_ORTHO.is_file():
        pytest.skip(f"{SWELLENDAM} not present")
    name, lon, lat, agl, head, pitch, roll, dem_name, nodata = case
    # The photo is rendered in UTM 34S from the EPSG:4326 ortho and the EPSG:4326 SRTM; the
    # pipeline is given the ortho in EPSG:4326 and either DEM, and must choose UTM itself.
    render_dem = read_dem(SWELLENDAM / "srtm_41_19_4326.tif", dst_crs=UTM34S)
    x, y = transform_points(CRS.from_epsg(4326), UTM34S, [lon], [lat])
    truth = aimed_pose(render_dem, (float(x[0]), float(y[0])), agl, head, pitch, roll)
    camera = Camera(1451.0, size=(1500, 1000), distortion={"k1": -0.005, "k2": 0.001})
    photo = tmp_path / f"{name}.png"
    rec = synthesize(
        REAL_ORTHO,
        SWELLENDAM / "srtm_41_19_4326.tif",
        camera,
        truth,
        photo,
        crs=UTM34S,
        noise_std=2.0,
        blur_sigma=0.5,
        seed=11,
    )
    assert rec["valid_fraction"] > 0.99
    # The prior comes in another CRS: longitude/latitude, heading from true north.
    ap = perturbed(truth, UTM34S, 225.0, 40.0, (5, -5, 5))
    lon_a, lat_a = transform_points(UTM34S, CRS.from_epsg(4326), [ap.x], [ap.y])
    th = float(true_heading(ap.heading, UTM34S, ap.x, ap.y))
    approx = replace(ap, crs=CRS.from_epsg(4326), x=float(lon_a[0]), y=float(lat_a[0]), heading=th)
    r = georegister(photo, REAL_ORTHO, SWELLENDAM / dem_name, camera, approx, dem_nodata=nodata)
    assert r.working_crs.equals(UTM34S)
    check_result(r, truth, camera, render_dem, f"{name} ({dem_name})")


# -- failure modes ------------------------------------------------------------------------------


def test_no_approx_says_how_to_give_one(sample_camera: Camera) -> None:
    with pytest.raises(InputError) as e:
        georegister(
            SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, None
        )
    msg = str(e.value)
    assert "approximate pose" in msg and "--approx" in msg and "--approx-xyzhpr" in msg
    assert "heading" in msg


def test_photo_size_disagrees_with_camera(sample_camera: Camera, tmp_path: Path) -> None:
    img = cv2.imread(str(SAMPLE / "nadir.jpg"))
    small = tmp_path / "cropped.png"
    cv2.imwrite(str(small), img[:900, :1400])
    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    with pytest.raises(InputError) as e:
        georegister(small, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx)
    msg = str(e.value)
    assert str(small) in msg and "1400x900" in msg and "1500x1000" in msg


def test_colour_array_solves_as_the_colour_file(sample_camera: Camera) -> None:
    """A colour array was refused ('photo must be a grey (h, w) image') although the same
    photo as a file solves: it is matched as the mean of its bands, as the file is."""
    approx = ApproxPose.from_json(SAMPLE / "oblique45.approx.json")
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    kw = {"seed": 0, "n_landmarks": 40}
    from_file = georegister(SAMPLE / "oblique45.jpg", *refs, sample_camera, approx, **kw)
    rgb = cv2.cvtColor(cv2.imread(str(SAMPLE / "oblique45.jpg")), cv2.COLOR_BGR2RGB)
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    for photo in (rgb, rgba, np.moveaxis(rgb, 2, 0)):  # OpenCV/Pillow, with alpha, rasterio
        r = georegister(photo, *refs, sample_camera, approx, **kw)
        np.testing.assert_allclose(r.center, from_file.center, atol=1e-6)
    with pytest.raises(
        InputError, match=r"grey \(h, w\) image or colour .* got shape \(1000, 1500, 2\)"
    ):
        georegister(rgb[..., :2], *refs, sample_camera, approx, **kw)


def test_camera_and_approx_as_files_or_a_mapping(sample_camera: Camera, tmp_path: Path) -> None:
    """A camera file's path, an APPROX.json's path or its dict, as ``georeg solve`` takes
    them, were an AttributeError ('str' object has no attribute 'size' / 'crs')."""
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    kw = {"seed": 0, "n_landmarks": 40}
    photo, approx_path = SAMPLE / "oblique45.jpg", SAMPLE / "oblique45.approx.json"
    ref = georegister(photo, *refs, sample_camera, ApproxPose.from_json(approx_path), **kw)
    table = tmp_path / "flight.csv"  # a CSV row with no CRS: the ortho's, as solve reads it
    a = json.loads(approx_path.read_text())
    table.write_text(
        "photo,x,y,z,heading,pitch,roll\n"
        + ",".join(
            str(v) for v in ["oblique45.jpg", *(a[k] for k in "x y z heading pitch roll".split())]
        )
        + "\n"
    )
    for camera, approx in [
        (str(SAMPLE / "camera.json"), approx_path),
        (SAMPLE / "camera.json", str(approx_path)),
        (sample_camera, a),
        (sample_camera, table),
    ]:
        r = georegister(str(photo), *refs, camera, approx, **kw)  # type: ignore[arg-type]
        np.testing.assert_allclose(r.center, ref.center, atol=1e-6)
    # A camera JSON's mapping (Camera.to_dict()) was refused while an APPROX.json's was read.
    r = georegister(photo, *refs, sample_camera.to_dict(), a, **kw)  # type: ignore[arg-type]
    np.testing.assert_allclose(r.center, ref.center, atol=1e-6)
    with pytest.raises(InputError, match="^camera: field 'focal_px' must be a number"):
        georegister(photo, *refs, {"focal_px": "1451"}, a)  # type: ignore[arg-type]
    with pytest.raises(
        InputError,
        match="^camera must be a georeg.Camera, the path of a camera file or a camera JSON "
        "mapping, got a list$",
    ):
        georegister(photo, *refs, [1451.0], a)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="^approx must be a georeg.ApproxPose, .* got a list$"):
        georegister(photo, *refs, sample_camera, [1, 2, 3])  # type: ignore[arg-type]
    with pytest.raises(InputError, match="^approx: field 'z' is required"):
        georegister(photo, *refs, sample_camera, {k: v for k, v in a.items() if k != "z"})


def test_photo_of_noise_gives_no_pose(sample_camera: Camera) -> None:
    noise = np.random.default_rng(5).normal(128.0, 40.0, (1000, 1500)).astype(np.float32)
    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    with pytest.raises(ResectionError):
        georegister(noise, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx)


@pytest.mark.parametrize(
    ("photo", "message"),
    [
        (np.full((1000, 1500), np.nan, np.float32), "photo: no valid pixels (every value is NaN"),
        (np.full((1000, 1500), 7.0, np.float32), "photo: no texture, every valid pixel is 7 ("),
        (np.full((1000, 1500), 255, np.uint8), "photo: no texture, every valid pixel is 255 ("),
        (
            np.where(np.eye(1000, 1500) > 0, np.nan, 3.0).astype(np.float32),
            "photo: no texture, every valid pixel is 3 (",
        ),
        (
            [[1.0, 2.0], [3.0, 4.0]],
            "photo must be a path (str or Path) to an image file or an image numpy array, "
            "got a list",
        ),
        (np.zeros((1000, 1500), complex), "photo: a complex128 array is not an image"),
    ],
    ids=["all-nan", "constant", "constant-uint8", "constant-and-nan", "list", "complex"],
)
def test_photo_without_content_is_refused_as_input(
    sample_camera: Camera, photo: object, message: str
) -> None:
    """Nothing to correlate is the photo's fault, said before any matching (it was "no part
    of the photo matched the reference ... raise sigma_xy_m", a TypeError for a list and a
    ComplexWarning for a complex array)."""
    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    with warnings.catch_warnings():
        warnings.simplefilter("error", np.exceptions.ComplexWarning)
        with pytest.raises(InputError, match=re.escape(message)):
            georegister(photo, SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx)  # type: ignore[arg-type]


def test_photo_of_another_place_gives_no_pose(sample_camera: Camera) -> None:
    # The oblique45 photo (centre near 331600, 6229400, looking south-south-west) given the
    # nadir photo's prior: the ortho under the prior's footprint is not what the photo shows.
    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    with pytest.raises(ResectionError):
        georegister(
            SAMPLE / "oblique45.jpg",
            SAMPLE / "ortho.tif",
            SAMPLE / "dem.tif",
            sample_camera,
            approx,
        )


@pytest.mark.shared_data
def test_prior_5km_away_gives_no_pose(tmp_path: Path) -> None:
    """A real-ortho photo, a prior 5 km along the 8 km tile: a different place, no pose."""
    if not REAL_ORTHO.is_file():
        pytest.skip(f"{SWELLENDAM} not present")
    dem_path = SWELLENDAM / "srtm_41_19_4326.tif"
    dem = read_dem(dem_path, dst_crs=UTM34S)
    x, y = transform_points(CRS.from_epsg(4326), UTM34S, [20.512], [-34.060])
    truth = aimed_pose(dem, (float(x[0]), float(y[0])), 2000.0, 0.0, 0.0, 0.0)
    camera = Camera(1451.0, size=(900, 600))
    photo = tmp_path / "far.png"
    synthesize(REAL_ORTHO, dem_path, camera, truth, photo, crs=UTM34S, noise_std=2.0, seed=3)
    approx = replace(perturbed(truth, UTM34S, 0.0, 0.0, (0, 0, 0)), y=truth.center[1] + 5000.0)
    with pytest.raises(ResectionError):
        georegister(photo, REAL_ORTHO, dem_path, camera, approx)


def test_next_round_windows_are_n_sigma_of_the_pose_std() -> None:
    """The rounds after the first search within the matcher's n_sigma (3) standard deviations
    of the improved pose, not 3 x 3: the windows were 9 sigma wide, and took in the next
    repeat of periodic texture (crop rows), refusing its landmarks as ambiguous. Floors: a
    window of 2 GSD and 2 px of rotation."""
    from types import SimpleNamespace

    from georeg.features.locate import MatchOptions
    from georeg.pipeline.matching import _next_windows

    n = MatchOptions().n_sigma
    cam = Camera(1000.0, size=(1000, 800))
    sd = {"x": 0.3, "y": 0.4, "z": 0.6, "heading": 0.05, "pitch": 0.2, "roll": 0.1}
    xy, z, ang = _next_windows(SimpleNamespace(std=sd), 0.1, cam)  # type: ignore[arg-type]
    # sigmas: the horizontal std (hypot of x, y), z, the largest angle
    assert (xy, z, ang) == pytest.approx((0.5, 0.6, 0.2))
    tiny = dict.fromkeys(sd, 1e-6)
    xy, z, ang = _next_windows(SimpleNamespace(std=tiny), 0.1, cam)  # type: ignore[arg-type]
    assert n * xy == pytest.approx(2 * 0.1) and n * z == pytest.approx(2 * 0.1)
    assert math.radians(n * ang) * cam.f == pytest.approx(2.0)


def test_result_repr_pickle_and_dict(sample_camera: Camera) -> None:
    """For a pipeline (Dask, logs): the repr was 100 kB (every landmark and match), there was
    no to_dict; the result pickles and its dict is RESULT.json's and JSON-ready."""
    import pickle

    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    r = georegister(SAMPLE / "nadir.jpg", *refs, sample_camera, approx, seed=0, n_landmarks=40)
    text = repr(r)
    assert len(text) < 500 and "\n" not in text, text
    assert text.startswith("GeoregResult(crs='EPSG:32734', center=(331") and "n_inliers=" in text
    assert len(repr(r.resection)) < 400 and len(repr(approx)) < 300
    assert re.fullmatch(
        r"Pose\(center=\(331\d{3}\.\d{3}, 6228\d{3}\.\d{3}, 20\d\d\.\d{3}\), "
        r"heading=1\d\.\d{5}, pitch=-?\d\.\d{5}, roll=-?\d\.\d{5}\)",
        repr(r.pose),
    )
    assert repr(approx).startswith("ApproxPose(crs='EPSG:32734', x=331460.9")
    back = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(back.center, r.center)
    d = json.loads(json.dumps(r.to_dict(sample_camera)))
    assert d["schema"] == "georeg-result/2" and d["n_inliers"] == r.resection.n_inliers
    assert abs(d["center"]["x"] - r.center[0]) < 1e-3


def test_references_as_rasterio_datasets(sample_camera: Camera, tmp_path: Path) -> None:
    """An open rasterio dataset (a pipeline's) was 'file not found' under its repr; it is
    read by its name, a MemoryFile's /vsimem/ one too. An array is refused naming the role."""
    import rasterio

    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    kw = {"seed": 0, "n_landmarks": 40}
    ref = georegister(
        SAMPLE / "nadir.jpg", SAMPLE / "ortho.tif", SAMPLE / "dem.tif", sample_camera, approx, **kw
    )
    with (
        rasterio.open(SAMPLE / "ortho.tif") as ortho,
        rasterio.MemoryFile((SAMPLE / "dem.tif").read_bytes()) as mem,
        mem.open() as dem,
    ):
        r = georegister(SAMPLE / "nadir.jpg", ortho, dem, sample_camera, approx, **kw)
        np.testing.assert_allclose(r.center, ref.center, atol=1e-6)
        with pytest.raises(InputError, match="^dem must be the path of a raster file or an"):
            georegister(SAMPLE / "nadir.jpg", ortho, dem.read(1), sample_camera, approx)


def test_photo_as_a_pil_image(sample_camera: Camera) -> None:
    """A PIL image (what a pipeline that opened the photo has) was refused: 'photo must be a
    path (str or Path) to an image file or an image numpy array, got a JpegImageFile'."""
    from PIL import Image

    approx = ApproxPose.from_json(SAMPLE / "nadir.approx.json")
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    kw = {"seed": 0, "n_landmarks": 40}
    ref = georegister(
        np.asarray(Image.open(SAMPLE / "nadir.jpg")), *refs, sample_camera, approx, **kw
    )
    with Image.open(SAMPLE / "nadir.jpg") as im:
        r = georegister(im, *refs, sample_camera, approx, **kw)  # type: ignore[arg-type]
    np.testing.assert_allclose(r.center, ref.center, atol=1e-6)


def test_an_earlier_result_as_the_approximate_pose(sample_camera: Camera) -> None:
    """A GeoregResult or its to_dict() as approx (a pipeline re-solving, or starting the next
    photo from the last): 'approx must be a georeg.ApproxPose ...' / 'field x is required'."""
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    kw = {"seed": 0, "n_landmarks": 40}
    first = georegister(
        SAMPLE / "nadir.jpg", *refs, sample_camera, SAMPLE / "nadir.approx.json", **kw
    )
    for prior in (first, first.to_dict(sample_camera)):
        r = georegister(SAMPLE / "nadir.jpg", *refs, sample_camera, prior, **kw)  # type: ignore[arg-type]
        np.testing.assert_allclose(r.center, first.center, atol=0.5)


def test_photo_array_of_another_size_names_the_cause(sample_camera: Camera) -> None:
    """An array's size mismatch said only the two sizes; a file's named the cause."""
    img = cv2.imread(str(SAMPLE / "nadir.jpg"), cv2.IMREAD_GRAYSCALE)
    refs = (SAMPLE / "ortho.tif", SAMPLE / "dem.tif")
    approx = SAMPLE / "nadir.approx.json"
    with pytest.raises(InputError, match=r"array shape \(1500, 1000\).*rotated .*transposed"):
        georegister(img.T, *refs, sample_camera, approx)
    with pytest.raises(InputError, match=r"scaled by 0\.5 \(a preview"):
        georegister(img[::2, ::2], *refs, sample_camera, approx)
