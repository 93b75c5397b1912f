"""Real oblique drone frames with SfM exterior orientation (Orthority's ODM test data).

Four DJI FC6310R frames (1368 x 912 px, 4x downsampled), about 30 degrees oblique in four
directions from ~100 m above a road, a river bank and dense trees; EO from OpenSfM (UTM 51N),
camera from OpenSfM's "brown" model, DSM 0.8 m with NaN holes. There is no independent
orthophoto: the three *other* frames are orthorectified with their EO (:mod:`georeg.ortho`) into
a reference mosaic, and the held-out frame is georegistered against it from an approximate pose
5-9 m and 3-5 degrees off (drone GNSS/IMU scale), then compared with its EO. Truth is the SfM
solution, never georeg's output.

Camera model (``_odm_camera``; OpenSfM's docs, geometry.rst): normalized image coordinates
have the origin at the image centre and are scaled by max(w, h) on *both* axes; pixel =
max(w, h) * n + ((w - 1) / 2, (h - 1) / 2) with pixel (0, 0) the centre of the top-left pixel
(georeg's convention). The brown model is x_d = f (x d_r + 2 p1 x y + p2 (r^2 + 2 x^2)) + c_x,
y_d = f (y d_r + p1 (r^2 + 2 y^2) + 2 p2 x y) + c_y: OpenCV's order, the same as
:class:`georeg.camera.Distortion`. So f_px = f * max(w, h), pp = (w-1)/2 + c_x max(w, h),
(h-1)/2 + c_y max(w, h). Checked by ``test_orthos_of_overlapping_frames_agree``: with it the
five overlapping pairs' orthos agree to < 0.15 cells of 0.4 m (phase correlation, peaks
0.5-0.7, NCC 0.85-0.91); without distortion (k1 = -0.26) they do not agree at all (NCC
0.02-0.69), and scaling c_y by the height instead of max(w, h) (a 2 px shift) lowers the NCC of
every pair (0.73-0.86) and shifts them by 0.5-1.3 cells.

Accuracy and why the tolerances are what they are (measured; template 32 px, reference at
0.2 m, ~1.8x the photo's 0.11 m GSD at the image centre):

* Most landmarks fail to match even from the true pose: tree crowns, smeared across the 0.8 m
  DSM by three obliques from other directions, look different in every view (and there are
  moving cars, water, occluded ground behind trees and DSM holes). Of 150 landmarks 29-38 are
  kept (sigma <= 1 px; the rest are "imprecise", low-peak or ambiguous), mostly road markings,
  kerbs and roofs; 28-32 of them form the consensus. Checked: >= 20.
* Consensus matches lie a median 0.42-0.64 px and at most 1.62 px from where the EO puts them:
  checked at median < 0.8 px and max < 2.5 px (no gross outlier).
* Centre errors are 0.05-0.13 m horizontally (0.44-1.19 GSD) and |dz| < 0.1 m; attitude errors
  0.03-0.08 degrees (1 px = 0.063 degrees), the same for every prior tried (three azimuths per
  frame, 5-9 m, 3-5 degrees). The reported sd (x, y ~0.03-0.05 m, z ~0.02 m) is optimistic by
  up to 4x (0142: dz = 0.09 m = 4 sd(z)): the reference carries the other frames' SfM EO, the
  DSM's errors and the orthos' relief displacement of trees; the "truth" is itself an SfM EO.
  So the check is absolute: horizontal < 2 GSD, |dz| < 1.5 GSD, attitude < 0.15 degrees.
* The template is the default for a 1368x912 photo (32 px). A 48 px template leaves too
  few good matches for 0018 (it overlaps only two of
  the other frames; 4-5 good matches); 64 px fails for three frames: larger chips cover more
  trees, whose appearance changes with the viewing direction.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from orthority_data import first_valid_mosaic

from georeg.camera import Camera, Pose
from georeg.cli.ortho import read_colour_photo
from georeg.geo.crs import horizontal_crs
from georeg.geo.raster import read_dem
from georeg.ortho import OrthoImage, orthorectify, photo_footprint, photo_gsd, write_orthophoto
from georeg.pipeline import ApproxPose, georegister
from georeg.rotation import rotation_angle_deg

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "orthority_aerial_frames_eo"
ODM = DATA / "odm"
DSM = ODM / "odm_dem" / "dsm.tif"

pytestmark = [
    pytest.mark.shared_data,
    pytest.mark.skipif(not (DATA / "io" / "odm_xyz_opk.csv").is_file(), reason=f"{DATA} absent"),
]

TEMPLATE_PX = None  # the default for the photo size (32 px here)
REF_RES_M = 0.2


def _odm_camera(pp_scale_y: str = "max", distortion: bool = True) -> Camera:
    """The OpenSfM brown camera as a :class:`Camera` (see the module docstring); the keyword
    arguments build the *wrong* variants the agreement test must reject."""
    rec = json.loads((ODM / "opensfm" / "reconstruction.json").read_text())[0]
    (c,) = rec["cameras"].values()
    assert c["projection_type"] == "brown"
    w, h = int(c["width"]), int(c["height"])
    s = max(w, h)
    sy = s if pp_scale_y == "max" else h
    pp = ((w - 1) / 2.0 + c["c_x"] * s, (h - 1) / 2.0 + c["c_y"] * sy)
    dist = {k: float(c[k]) for k in ("k1", "k2", "k3", "p1", "p2")} if distortion else None
    return Camera((c["focal_x"] * s, c["focal_y"] * s), pp, (w, h), dist)


def _eo() -> dict[str, Pose]:
    out = {}
    # Space-separated, names in single quotes (Orthority's CSV writer).
    with open(DATA / "io" / "odm_xyz_opk.csv", newline="") as fh:
        rows = list(csv.reader(fh, delimiter=" ", quotechar="'"))
    head = rows[0]
    for row in rows[1:]:
        r = dict(zip(head, row, strict=True))
        c = np.array([float(r[k]) for k in ("x", "y", "z")])
        out[r["filename"]] = Pose.from_omega_phi_kappa(
            c, float(r["omega"]), float(r["phi"]), float(r["kappa"])
        )
    return out


@pytest.fixture(scope="module")
def odm() -> dict:
    poses = _eo()
    return {
        "camera": _odm_camera(),
        "dem": read_dem(DSM),
        "poses": poses,
        "photos": {k: read_colour_photo(ODM / "images" / f"{k}.tif") for k in poses},
    }


def _orthos(odm: dict, camera: Camera, res: float) -> dict[str, OrthoImage]:
    dem = odm["dem"]
    # Obliques see DSM cells near the horizon; their sample positions must not overflow.
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return {
            k: orthorectify(odm["photos"][k], camera, p, dem, resolution=res, bounds=dem.bounds)
            for k, p in odm["poses"].items()
        }


def _pair_agreement(a: OrthoImage, b: OrthoImage) -> tuple[float, float, float, float]:
    """(dx, dy, peak, ncc) of two orthos on one grid over their common valid area."""
    import cv2

    both = a.valid & b.valid
    rows, cols = np.nonzero(both)
    sl = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
    m = both[sl]
    ga, gb = (o.data.mean(axis=0)[sl] for o in (a, b))
    fa = np.where(m, ga - ga[m].mean(), 0).astype(np.float32)
    fb = np.where(m, gb - gb[m].mean(), 0).astype(np.float32)
    # Power-of-two crops: cv2.phaseCorrelate reports a spurious half-cell shift when it pads.
    n0, n1 = (2 ** int(math.log2(s)) for s in fa.shape)
    (dx, dy), peak = cv2.phaseCorrelate(fb[:n0, :n1], fa[:n0, :n1])
    return float(dx), float(dy), float(peak), float(np.corrcoef(ga[m], gb[m])[0, 1])


def test_orthos_of_overlapping_frames_agree(odm: dict) -> None:
    res = 0.4
    right = _orthos(odm, odm["camera"], res)
    wrong = {
        "no distortion": _orthos(odm, _odm_camera(distortion=False), res),
        "c_y scaled by h": _orthos(odm, _odm_camera(pp_scale_y="h"), res),
    }
    keys = list(odm["poses"])
    n_pairs = 0
    for i, ka in enumerate(keys):
        for kb in keys[i + 1 :]:
            overlap = (right[ka].valid & right[kb].valid).sum() * res**2
            if overlap < 1000.0:  # 0018 and 0140 look in opposite directions
                continue
            n_pairs += 1
            dx, dy, peak, ncc = _pair_agreement(right[ka], right[kb])
            # Independent oblique frames from four directions land the ground in one place.
            assert abs(dx) < 0.35 and abs(dy) < 0.35, (ka, kb, dx, dy)
            assert peak > 0.3 and ncc > 0.8, (ka, kb, peak, ncc)
            for name, o in wrong.items():
                ncc_w = _pair_agreement(o[ka], o[kb])[3]
                assert ncc_w < ncc - 0.01, (name, ka, kb, ncc_w, ncc)
    assert n_pairs == 5


def _mosaic(odm: dict, keys: list[str], res: float) -> OrthoImage:
    """Orthorectify ``keys`` with their EO on one grid over their footprints (first valid
    wins)."""
    camera, dem = odm["camera"], odm["dem"]
    fp = np.concatenate([photo_footprint(odm["poses"][k], camera, dem) for k in keys])
    dl, db, dr, dt = dem.bounds
    b = (
        max(math.floor(fp[:, 0].min() / res) * res, dl),
        max(math.floor(fp[:, 1].min() / res) * res, db),
        min(math.ceil(fp[:, 0].max() / res) * res, dr),
        min(math.ceil(fp[:, 1].max() / res) * res, dt),
    )
    return first_valid_mosaic(
        orthorectify(odm["photos"][k], camera, odm["poses"][k], dem, resolution=res, bounds=b)
        for k in keys
    )


CASES = [
    # (target, prior offset azimuth (deg), horizontal offset (m), dz (m), d heading/pitch/roll)
    ("100_0005_0018", 75.0, 7.0, 4.0, (-4.0, 3.0, 3.0)),
    ("100_0005_0136", 200.0, 9.0, -3.0, (3.0, -4.0, 2.0)),
    ("100_0005_0140", 320.0, 5.0, 2.0, (5.0, 3.0, -4.0)),
    ("100_0005_0142", 130.0, 8.0, -2.0, (-3.0, -3.5, 4.5)),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0][-4:] for c in CASES])
def test_frame_against_mosaic_of_the_others(odm: dict, tmp_path: Path, case: tuple) -> None:
    target, az, off, dz, dhpr = case
    camera, dem = odm["camera"], odm["dem"]
    others = [k for k in odm["poses"] if k != target]
    ref = write_orthophoto(tmp_path / "ref.tif", _mosaic(odm, others, REF_RES_M))
    truth: Pose = odm["poses"][target]
    h, p, r = truth.heading_pitch_roll()
    a = math.radians(az)
    c = truth.center
    approx = ApproxPose(
        horizontal_crs(dem.crs),
        float(c[0] + off * math.cos(a)),
        float(c[1] + off * math.sin(a)),
        float(c[2] + dz),
        h + dhpr[0],
        p + dhpr[1],
        r + dhpr[2],
        sigma_xy_m=10.0,
        sigma_z_m=5.0,
        sigma_angle_deg=5.0,
    )
    res = georegister(
        ODM / "images" / f"{target}.tif", ref, DSM, camera, approx, template_px=TEMPLATE_PX
    )

    gsd = photo_gsd(truth, camera, dem)
    assert 0.1 < gsd < 0.12  # ~100 m above the ground, 0.11 m at the image centre
    d = res.pose.center - truth.center
    good = [m for m in res.matches if m.ok]
    inl = res.resection.inliers
    uv_true = truth.project(np.array([m.xyz for m in good]), camera)
    err = np.linalg.norm(uv_true - np.array([m.uv for m in good]), axis=1)[inl]
    e = {
        "d": d.round(3).tolist(),
        "gsd": gsd,
        "inliers": int(res.resection.n_inliers),
        "att": rotation_angle_deg(res.pose.R, truth.R),
        "cons_med": float(np.median(err)),
        "cons_max": float(err.max()),
    }
    assert e["inliers"] >= 20, e
    assert e["cons_max"] < 2.5 and e["cons_med"] < 0.8, e  # no gross outlier in the consensus
    assert math.hypot(d[0], d[1]) < 2.0 * gsd, e
    assert abs(d[2]) < 1.5 * gsd, e
    assert e["att"] < 0.15, e
