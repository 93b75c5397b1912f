"""Real aerial frames with aerotriangulated exterior orientation (Orthority's NGI test data).

There is no independent orthophoto, so one is built from real imagery: frame(s) A are
orthorectified with their known EO (:mod:`georeg.ortho`) into a GeoTIFF, then an overlapping
frame B is georegistered against it (+ the DEM) from an approximate pose ~100 m and 3-5 degrees
off, and compared with B's known EO. Truth is the aerotriangulation, never georeg's output.

Accuracy and why the tolerances are what they are (measured, template 24 px, see the report):

* The data are 12x downsampled (GSD ~5.9 m at the image centre) and the DEM has 24 m cells;
  matches of correct landmarks lie a median 0.2-0.4 px, at most ~1.3 px, from where the AT puts
  them. That is what the consensus is checked against (no gross outlier: every consensus match
  within 2 px of its AT projection).
* Same-strip pairs overlap by only ~36 % of the frame *width*: every landmark lies in a band
  ~200 px wide along one long image edge. Such a band barely separates a sideways shift of the
  camera from a roll about the flight line (relief is ~500 m against ~4.8 km of flying height),
  so the resection itself reports sd(x) ~ 9-10 m and sd(roll) ~ 0.10-0.12 deg; measured errors
  (these priors) are 5.5-20.6 m and 0.06-0.24 deg, within 2 sd; other priors select other
  landmarks and gave 2-27 m, 0.02-0.32 deg. One GSD / 0.05 deg is not supportable by this
  geometry; the pair test checks the error against the reported sd (3 sd + 1 GSD) and a loose
  absolute bound.
* With a reference mosaic of the three *other* frames, landmarks surround B on two or three
  sides; sd(x) drops to ~3 m and the measured errors are 1.6-8.8 m (0.27-1.45 GSD) and
  0.02-0.10 deg: checked at 2 GSD and 0.12 deg. The worst (06_0253, 8.8 m = 3 sd(x)) shows the
  sd is optimistic by a little: the reference carries the other frames' AT and DEM errors.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from orthority_data import first_valid_mosaic

from georeg.camera import Camera, Pose
from georeg.cli.ortho import read_colour_photo
from georeg.geo.crs import horizontal_crs
from georeg.geo.raster import Raster, read_dem, read_ortho
from georeg.ortho import OrthoImage, orthorectify, photo_footprint, photo_gsd, write_orthophoto
from georeg.pipeline import ApproxPose, GeoregResult, georegister
from georeg.rotation import rotation_angle_deg, rotation_from_opk

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "orthority_aerial_frames_eo"

pytestmark = [
    pytest.mark.shared_data,
    pytest.mark.skipif(not (DATA / "io" / "ngi_xyz_opk.csv").is_file(), reason=f"{DATA} absent"),
]

TEMPLATE_PX = None  # the default for the photo size (24 px here)
CONSENSUS_TOL_PX = 2.0


def _ngi_camera() -> Camera:
    # io/ngi_int_param.yaml: 640 x 1152 px, focal 120 mm, sensor 92.16 x 165.888 mm, cx=cy=0
    # (principal point at the image centre).
    return Camera.from_metric(120.0, (92.16 / 640, 165.888 / 1152), (640, 1152))


def _eo() -> dict[str, tuple[np.ndarray, tuple[float, float, float]]]:
    out = {}
    with open(DATA / "io" / "ngi_xyz_opk.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            key = row["filename"].removeprefix("3324c_2015_1004_").removesuffix("_RGB")
            c = np.array([float(row[k]) for k in ("x", "y", "z")])
            out[key] = (c, (float(row["omega"]), float(row["phi"]), float(row["kappa"])))
    return out


@pytest.fixture(scope="module")
def ngi() -> dict:
    camera = _ngi_camera()
    dem = read_dem(DATA / "ngi" / "dem.tif")
    poses = {k: Pose.from_omega_phi_kappa(c, *opk) for k, (c, opk) in _eo().items()}
    photos = {k: DATA / "ngi" / f"3324c_2015_1004_{k}_RGB.tif" for k in poses}
    return {"camera": camera, "dem": dem, "poses": poses, "photos": photos}


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_opk_reading_is_orthoritys(ngi: dict) -> None:
    # Orthority: R = Rx(o) Ry(p) Rz(k) diag(1, -1, -1) is camera (OpenCV axes) -> world, so
    # world -> camera is its transpose.
    for _key, (_, (o, p, k)) in _eo().items():
        o_, p_, k_ = np.radians([o, p, k])
        R = _rx(o_) @ _ry(p_) @ _rz(k_) @ np.diag([1.0, -1.0, -1.0])
        np.testing.assert_allclose(rotation_from_opk(o, p, k), R.T, atol=1e-12)


def test_dem_projects_into_every_frame(ngi: dict) -> None:
    camera, dem = ngi["camera"], ngi["dem"]
    h, w = dem.shape
    rr, cc = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    x, y = dem.pixel_to_map(rr.ravel(), cc.ravel())
    X = np.stack([x, y, dem.data.ravel()], axis=1)
    for key, pose in ngi["poses"].items():
        uv = pose.project(X, camera)
        inside = camera.contains(uv)
        # Every image corner has DEM cells projecting near it: the DEM covers the frame.
        for corner in ([0, 0], [639, 0], [0, 1151], [639, 1151]):
            d = np.linalg.norm(uv[inside] - np.array(corner, float), axis=1)
            assert d.min() < 10.0, (key, corner)
        # As many cells as the footprint holds (~3.9 x 6.9 km of 24 m cells).
        gsd = photo_gsd(pose, camera, dem)
        expected = 640 * 1152 * gsd**2 / 24.0**2
        assert 0.8 < inside.sum() / expected < 1.25, key
        assert 5.5 < gsd < 6.5


def _ortho(
    ngi: dict, keys: list[str], res: float = 6.0, grid_keys: list[str] | None = None
) -> OrthoImage:
    """Orthorectify ``keys`` with their EO on one grid (first valid wins) spanning the
    footprints of ``grid_keys`` (default ``keys``)."""
    camera, dem = ngi["camera"], ngi["dem"]
    span = keys if grid_keys is None else grid_keys
    fp = np.concatenate([photo_footprint(ngi["poses"][k], camera, dem) for k in span])
    b = (
        math.floor(fp[:, 0].min() / res) * res,
        math.floor(fp[:, 1].min() / res) * res,
        math.ceil(fp[:, 0].max() / res) * res,
        math.ceil(fp[:, 1].max() / res) * res,
    )
    return first_valid_mosaic(
        orthorectify(
            read_colour_photo(ngi["photos"][k]), camera, ngi["poses"][k], dem, resolution=res,
            bounds=b,
        )
        for k in keys
    )  # fmt: skip


@pytest.mark.parametrize("pair", [("05_0182", "05_0184"), ("06_0251", "06_0253")])
def test_orthos_of_overlapping_frames_agree(ngi: dict, pair: tuple[str, str]) -> None:
    import cv2

    a, b = (_ortho(ngi, [k], grid_keys=list(pair)) for k in pair)
    both = a.valid & b.valid
    assert both.sum() * 36.0 > 5e6  # same strip: ~1.3 x 6.8 km, a third of the frame width
    rows, cols = np.nonzero(both)
    sl = (slice(rows.min() + 4, rows.max() - 4), slice(cols.min() + 4, cols.max() - 4))
    m = both[sl]
    ga, gb = (o.data.mean(axis=0)[sl] for o in (a, b))
    fa = np.where(m, ga - ga[m].mean(), 0).astype(np.float32)
    fb = np.where(m, gb - gb[m].mean(), 0).astype(np.float32)
    # Power-of-two crops: cv2.phaseCorrelate reports a spurious half-pixel shift (even for
    # identical images) when it pads to another DFT size.
    n0, n1 = (2 ** int(math.log2(s)) for s in fa.shape)
    fa, fb = fa[:n0, :n1], fb[:n0, :n1]
    (dx, dy), peak = cv2.phaseCorrelate(fb, fa)
    # Independent real frames, independently orthorectified: the same ground at the same place.
    assert abs(dx) < 0.5 and abs(dy) < 0.5, (dx, dy)
    assert peak > 0.1
    ncc = float(np.corrcoef(ga[m], gb[m])[0, 1])
    assert ncc > 0.5


def _approx(
    truth: Pose, crs: object, az_deg: float, dhpr: tuple[float, float, float]
) -> ApproxPose:
    h, p, r = truth.heading_pitch_roll()
    a = math.radians(az_deg)
    c = truth.center
    return ApproxPose(
        horizontal_crs(crs),
        float(c[0] + 100.0 * math.cos(a)),
        float(c[1] + 100.0 * math.sin(a)),
        float(c[2] + 30.0),
        h + dhpr[0],
        p + dhpr[1],
        r + dhpr[2],
    )


def _solve(
    ngi: dict, ref_keys: list[str], target: str, tmp_path: Path, az: float, dhpr: tuple
) -> tuple[GeoregResult, dict[str, float]]:
    path = write_orthophoto(tmp_path / f"ref_{'_'.join(ref_keys)}.tif", _ortho(ngi, ref_keys))
    camera, dem = ngi["camera"], ngi["dem"]
    truth: Pose = ngi["poses"][target]
    approx = _approx(truth, dem.crs, az, dhpr)
    r = georegister(
        ngi["photos"][target],
        path,
        DATA / "ngi" / "dem.tif",
        camera,
        approx,
        template_px=TEMPLATE_PX,
    )
    pose = r.pose
    d = pose.center - truth.center
    good = [m for m in r.matches if m.ok]
    inl = r.resection.inliers
    uv_true = truth.project(np.array([m.xyz for m in good]), camera)
    res_true = np.linalg.norm(uv_true - np.array([m.uv for m in good]), axis=1)
    return r, {
        "dx": float(d[0]),
        "dy": float(d[1]),
        "dz": float(d[2]),
        "horizontal": float(np.hypot(d[0], d[1])),
        "attitude": rotation_angle_deg(pose.R, truth.R),
        "gsd": photo_gsd(truth, camera, dem),
        "n_inliers": int(r.resection.n_inliers),
        "consensus_max_px": float(res_true[inl].max()),
        "consensus_median_px": float(np.median(res_true[inl])),
    }


def _check_against_sd(r: GeoregResult, e: dict[str, float]) -> None:
    sd = r.std
    for axis in ("x", "y", "z"):
        assert abs(e[f"d{axis}"]) < 3.0 * sd[axis] + e["gsd"], (axis, e, sd)
    att_sd = math.hypot(sd["heading"], sd["pitch"], sd["roll"])
    assert e["attitude"] < 3.0 * att_sd + 0.02, (e, sd)


PAIRS = [
    # (reference frame, target frame, prior offset azimuth, heading/pitch/roll offsets)
    ("05_0182", "05_0184", 37.0, (4.0, -3.0, 3.0)),
    ("05_0184", "05_0182", 200.0, (-3.0, 4.0, -3.5)),
    ("06_0251", "06_0253", 120.0, (3.5, 3.0, -4.0)),
    ("06_0253", "06_0251", 300.0, (-5.0, -3.0, 3.0)),
]


@pytest.mark.parametrize("case", PAIRS, ids=[f"{a}->{b}" for a, b, *_ in PAIRS])
def test_same_strip_pair(ngi: dict, tmp_path: Path, case: tuple) -> None:
    ref, target, az, dhpr = case
    r, e = _solve(ngi, [ref], target, tmp_path, az, dhpr)
    assert e["n_inliers"] >= 25, e
    assert e["consensus_max_px"] < CONSENSUS_TOL_PX, e  # no gross outlier in the consensus
    assert e["consensus_median_px"] < 0.6, e
    _check_against_sd(r, e)
    # One-sided overlap (see the module docstring): loose absolute bounds.
    assert e["horizontal"] < 6.0 * e["gsd"], e
    assert e["attitude"] < 0.4, e


@pytest.mark.parametrize("target", ["05_0182", "05_0184", "06_0251", "06_0253"])
def test_frame_against_mosaic_of_the_others(ngi: dict, tmp_path: Path, target: str) -> None:
    others = [k for k in ngi["poses"] if k != target]
    r, e = _solve(ngi, others, target, tmp_path, 75.0, (-4.0, 3.0, 3.0))
    assert e["n_inliers"] >= 40, e
    assert e["consensus_max_px"] < CONSENSUS_TOL_PX, e
    _check_against_sd(r, e)
    assert e["horizontal"] < 2.0 * e["gsd"], e
    assert abs(e["dz"]) < 1.0 * e["gsd"], e
    assert e["attitude"] < 0.12, e


def test_reference_mosaic_is_a_real_geotiff(ngi: dict, tmp_path: Path) -> None:
    o = _ortho(ngi, ["05_0182"])
    p = write_orthophoto(tmp_path / "a.tif", o)
    back: Raster = read_ortho(p)
    assert back.transform == o.transform
    assert horizontal_crs(back.crs).equals(horizontal_crs(ngi["dem"].crs))
    np.testing.assert_array_equal(back.valid, o.valid)
