"""Approximate poses exported by photogrammetry software (``georeg/approx_metashape.py``,
``georeg/approx.py``; docs/formats.md, "Exterior orientations exported by Metashape and
Pix4D"): Agisoft Metashape's camera reference export (yaw/pitch/roll or omega/phi/kappa, source
and estimated values, the CRS in a comment or not at all), Pix4D's calibrated external camera
parameters (projected and WGS 84), and a drone geotag table with Pix4D's column names.

The expected rotations are built here from the published conventions, never with georeg's
converters: Metashape's ``Utils.ypr2mat`` (camera x right, y up, z back -> local east-north-up
= ``Rz(-yaw) Rx(pitch) Ry(roll)``, checked against the matrix Metashape printed on Agisoft's
forum), the PATB omega/phi/kappa of Pix4D and Orthority, and the true north of each camera
from pyproj.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from axis_rotations import rx, ry, rz
from orthority_data import DATA, IO, needs_data
from pyproj import CRS, Transformer
from scipy.spatial.transform import Rotation

from georeg import InputError
from georeg.approx import ApproxPose, read_approx, read_approx_csv
from georeg.camera import Pose
from georeg.cli import main
from georeg.pipeline import transfer_pose
from georeg.rotation import rotation_angle_deg, rotation_from_hpr
from pipelines.flight import find_jobs

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"
PHOTO = "oblique45"  # the quickest sample photo to solve
UTM34S = CRS.from_epsg(32734)


# -- the published conventions, by hand -----------------------------------------------------------


FLIP = np.diag([1.0, -1.0, -1.0])  # camera x right, y up, z back <-> x right, y down, z ahead

# Metashape.Utils.ypr2mat(Metashape.Vector((30, 91, 0))) as Metashape printed it (Agisoft forum,
# topic 12200, reply 1), and the same matrix printed for (210, 89, 180).
YPR2MAT_30_91_0 = np.array(
    [
        [0.8660254037844387, -0.008726203218641737, -0.4999238475781956],
        [-0.49999999999999994, -0.01511422733185856, -0.8658935039207541],
        [0.0, 0.9998476951563913, -0.017452406437283477],
    ]
)


def ypr2mat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Metashape's yaw, pitch, roll: classic camera (x right, y up, z back) -> local ENU."""
    return rz(-yaw) @ rx(pitch) @ ry(roll)


def true_enu_in_grid(world: CRS, x: float, y: float) -> np.ndarray:
    """Columns: true east, true north, up at (x, y) as vectors of ``world``'s grid frame (the
    grid direction of a geodetic step north, centred, from pyproj)."""
    if world.is_geographic:
        return np.eye(3)
    to_geo = Transformer.from_crs(world, world.geodetic_crs, always_xy=True)
    to_grid = Transformer.from_crs(world.geodetic_crs, world, always_xy=True)
    lon, lat = to_geo.transform(x, y)
    n = np.subtract(to_grid.transform(lon, lat + 1e-3), to_grid.transform(lon, lat - 1e-3))
    n = np.array([n[0], n[1], 0.0]) / math.hypot(n[0], n[1])
    return np.column_stack([[n[1], -n[0], 0.0], n, [0.0, 0.0, 1.0]])


def metashape_ypr_R(ypr: tuple[float, float, float], world: CRS, x: float, y: float) -> np.ndarray:
    """World -> camera (x right, y down, z ahead) in ``world`` for Metashape's yaw, pitch, roll
    (yaw from true north)."""
    cam_to_world = true_enu_in_grid(world, x, y) @ ypr2mat(*ypr)
    return FLIP @ cam_to_world.T


def metashape_ypr(R: np.ndarray, world: CRS, x: float, y: float) -> tuple[float, float, float]:
    """The inverse of :func:`metashape_ypr_R`, by scipy: ``Rz(a) Rx(b) Ry(c)`` is the intrinsic
    z-x'-y'' sequence (a, b, c) = (-yaw, pitch, roll)."""
    enu = true_enu_in_grid(world, x, y).T @ (R.T @ FLIP)
    a, b, c = Rotation.from_matrix(enu).as_euler("ZXY", degrees=True)
    return float(-a), float(b), float(c)


def patb_R(o: float, p: float, k: float) -> np.ndarray:
    """World -> camera from PATB camera(x right, y up, z back) -> world Rx(o) Ry(p) Rz(k)."""
    return FLIP @ (rx(o) @ ry(p) @ rz(k)).T


def pix4d_rpy_R(rpy: tuple[float, float, float], world: CRS, x: float, y: float) -> np.ndarray:
    """World -> camera for Pix4D's (Orthority's) roll, pitch, yaw: body (x front, y right,
    z down) -> NED is Rz(yaw) Ry(pitch) Rx(roll); PATB camera -> body [[0,1,0],[1,0,0],[0,0,-1]]."""
    roll, pitch, yaw = rpy
    enu = true_enu_in_grid(world, x, y)
    ned_in_grid = np.column_stack([enu[:, 1], enu[:, 0], -enu[:, 2]])
    c_bB = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    return FLIP @ (ned_in_grid @ rz(yaw) @ ry(pitch) @ rx(roll) @ c_bB).T


def hpr_R(h: float, p: float, r: float) -> np.ndarray:
    """World -> camera for georeg's heading, pitch, roll (docs/conventions.md): NED <- body is
    the active Rz(h) Ry(p) Rx(r); body (forward = image up, right, down) -> camera."""
    map_to_ned = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    body_to_cam = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return body_to_cam @ (rz(h) @ ry(p) @ rx(r)).T @ map_to_ned


def _R(a: ApproxPose) -> np.ndarray:
    return rotation_from_hpr(a.heading, a.pitch, a.roll)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_hand_ypr2mat_is_metashapes_printed_matrix() -> None:
    # The test's own formula against Metashape's output, for both spellings of the rotation.
    np.testing.assert_allclose(ypr2mat(30.0, 91.0, 0.0), YPR2MAT_30_91_0, atol=1e-15)
    np.testing.assert_allclose(ypr2mat(210.0, 89.0, 180.0), YPR2MAT_30_91_0, atol=1e-15)
    # (y, p, r) and (y + 180, 180 - p, r + 180) are one rotation only with roll about the
    # camera's y axis: roll about its z axis would not give the printed pair.
    alt = rz(-210.0) @ rx(89.0) @ rz(180.0)
    assert np.abs(alt - YPR2MAT_30_91_0).max() > 0.5
    # Metashape's YPR is Pix4D's (Orthority's) roll/pitch/yaw: the same numbers, one rotation.
    for ypr in [(30.0, 0.0, 0.0), (120.0, 35.0, 8.0), (-75.0, 12.0, -20.0)]:
        R1 = metashape_ypr_R(ypr, CRS.from_epsg(4326), 21.1, -33.9)
        R2 = pix4d_rpy_R(ypr[::-1], CRS.from_epsg(4326), 21.1, -33.9)
        np.testing.assert_allclose(R1, R2, atol=1e-12)


# -- Metashape: yaw, pitch, roll ------------------------------------------------------------------


def _metashape(rows: list[tuple[Any, ...]], *, crs_line: str = "", delimiter: str = ",") -> str:
    head = ["Label", "X/Longitude", "Y/Latitude", "Z/Altitude", "Yaw", "Pitch", "Roll"]
    head += ["Accuracy_X/Y/Z_(m)", "X_est", "Y_est", "Z_est", "Yaw_est", "Pitch_est", "Roll_est"]
    head += ["X_err", "Y_err", "Z_err", "Yaw_err", "Pitch_err", "Roll_err"]
    lines = [f"# Cameras ({len(rows)})", "# " + delimiter.join(head)]
    if crs_line:
        lines.insert(1, crs_line)
    for r in rows:
        cells = [str(v) for v in r]
        cells += [""] * (len(head) - len(cells))
        lines.append(delimiter.join(cells))
    return "\n".join(lines) + "\n"


def test_metashape_ypr_reads_metashapes_printed_matrix(tmp_path: Path) -> None:
    # In WGS 84 (grid north is true north) the rotation is the one Metashape printed, from
    # either spelling; a pitch beyond 90 (looking up past the horizon) is kept as it is.
    t = _write(
        tmp_path / "cameras.txt",
        _metashape(
            [
                ("a", 21.1, -33.9, 900.0, 30.0, 91.0, 0.0),
                ("b", 21.1, -33.9, 900.0, 210.0, 89.0, 180.0),
            ],
            crs_line="# Coordinate system: WGS 84 (EPSG::4326)",
        ),
    )
    for r in read_approx_csv(t):
        assert r.pose.crs.to_epsg() == 4326 and (r.pose.x, r.pose.y) == (21.1, -33.9)
        np.testing.assert_allclose(_R(r.pose), FLIP @ YPR2MAT_30_91_0.T, atol=1e-12)


def test_metashape_ypr_nadir_and_oblique_in_utm(tmp_path: Path) -> None:
    x, y, z = 331460.9, 6228459.24, 1997.89
    nadir, oblique = (30.0, 0.0, 0.0), (120.0, 35.0, 8.0)
    t = _write(
        tmp_path / "cameras.csv",
        _metashape(
            [("nadir", x, y, z, *nadir), ("oblique", x, y, z, *oblique)],
            crs_line="# Coordinate system: WGS 84 / UTM zone 34S (EPSG::32734)",
        ),
    )
    a, b = (r.pose for r in read_approx_csv(t))
    enu = true_enu_in_grid(UTM34S, x, y)
    # Nadir: the optical axis straight down, the image top 30 degrees east of true north.
    R = _R(a)
    np.testing.assert_allclose(R[2], [0.0, 0.0, -1.0], atol=1e-12)
    top = -R[1]
    assert math.degrees(math.atan2(top @ enu[:, 0], top @ enu[:, 1])) == pytest.approx(30.0)
    assert a.pitch == 0.0 and a.roll == 0.0
    assert a.heading == pytest.approx(29.0, abs=0.05)  # grid: the convergence here is 1.02 deg
    np.testing.assert_allclose(R, metashape_ypr_R(nadir, UTM34S, x, y), atol=1e-9)
    # Oblique: pitch tilts the optical axis toward the image top, roll toward the image left.
    R = _R(b)
    np.testing.assert_allclose(R, metashape_ypr_R(oblique, UTM34S, x, y), atol=1e-9)
    # The optical axis in the level frame of the yaw (forward, right, down): pitch turns it
    # forward by sin(pitch) cos(roll), roll to the left by sin(roll).
    axis, yaw = R[2], math.radians(oblique[0])
    forward = math.cos(yaw) * enu[:, 1] + math.sin(yaw) * enu[:, 0]
    right = -math.sin(yaw) * enu[:, 1] + math.cos(yaw) * enu[:, 0]
    p, r = math.radians(35.0), math.radians(8.0)
    assert axis @ forward == pytest.approx(math.sin(p) * math.cos(r), abs=1e-9)
    assert axis @ right == pytest.approx(-math.sin(r), abs=1e-9)
    assert -axis[2] == pytest.approx(math.cos(p) * math.cos(r), abs=1e-9)
    assert b.pitch == 35.0 and b.roll == 8.0


@pytest.mark.parametrize(
    "text, encoding",
    [
        # Tab delimited, Windows line ends and BOM, a quoted label with a space, no space
        # after the '#', a trailing delimiter.
        (
            "# Cameras (1)\r\n#Label\tX/Easting\tY/Northing\tZ/Altitude\tYaw\tPitch\tRoll\r\n"
            '"DJI 0001.JPG"\t331460.9\t6228459.24\t1997.89\t10\t2\t-1\t\r\n',
            "utf-8-sig",
        ),
        # Space delimited, as PhotoScan's older names with a space ("X est") and units.
        (
            "# Label X/East Y/North Z/Altitude Yaw Pitch Roll X_est Y_est Z_est Yaw_est "
            "Pitch_est Roll_est\n"
            '"DJI 0001.JPG" 1 2 3 4 5 6 331460.9 6228459.24 1997.89 10 2 -1\n',
            "utf-16",
        ),
        (
            "# Label;X/Easting (m);Y/Northing (m);Z/Altitude (m);X est;Y est;Z est;"
            "Yaw est (deg);Pitch est (deg);Roll est (deg);Yaw (deg);Pitch (deg);Roll (deg)\n"
            "DJI 0001.JPG;1;2;3;331460.9;6228459.24;1997.89;10;2;-1;4;5;6\n",
            "utf-8",
        ),
    ],
    ids=["tab-crlf-bom", "space-utf16", "semicolon-units"],
)
def test_metashape_layouts_as_written(text: str, encoding: str, tmp_path: Path) -> None:
    t = tmp_path / "cameras.txt"
    t.write_text(text, encoding=encoding, newline="")
    a = read_approx(t, "/flight/DJI 0001.JPG", crs="EPSG:32734")
    assert (a.x, a.y, a.z, a.pitch, a.roll) == (331460.9, 6228459.24, 1997.89, 2.0, -1.0)
    np.testing.assert_allclose(
        _R(a), metashape_ypr_R((10.0, 2.0, -1.0), UTM34S, a.x, a.y), atol=1e-9
    )


# -- the NGI frames (Orthority's test data) in Metashape's and Pix4D's layouts -------------------


def _ngi_rows() -> list[dict[str, str]]:
    with open(IO / "ngi_xyz_opk.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _ngi_crs() -> CRS:
    return CRS.from_user_input((IO / "ngi_xyz_opk.prj").read_text())


def _same_poses(rows: list[Any], truth: list[Any], pos_tol: float = 0.0) -> None:
    assert [r.name for r in rows] == [t.name for t in truth]
    for r, t in zip(rows, truth, strict=True):
        a, b = r.pose, t.pose
        assert a.crs.equals(b.crs)
        np.testing.assert_allclose([a.x, a.y, a.z], [b.x, b.y, b.z], rtol=0, atol=pos_tol)
        np.testing.assert_allclose(_R(a), _R(b), atol=1e-9)
        assert (a.sigma_xy_m, a.sigma_z_m, a.sigma_angle_deg) == (100.0, 50.0, 5.0)


@needs_data
def test_ngi_as_metashape_opk_estimated_values(tmp_path: Path) -> None:
    # Tab delimited, the NGI values as the estimated ones, a rougher GNSS/INS as the source,
    # one camera not aligned (no estimates: its source values are read), the CRS in a .prj.
    truth = read_approx_csv(IO / "ngi_xyz_opk.csv")
    head = "Label\tX/Easting\tY/Northing\tZ/Altitude\tOmega\tPhi\tKappa\tX_est\tY_est\tZ_est"
    head += "\tOmega_est\tPhi_est\tKappa_est\tX_err\tY_err\tZ_err\tOmega_err\tPhi_err\tKappa_err"
    lines = [f"# Cameras ({len(truth)})", "# " + head]
    for i, r in enumerate(_ngi_rows()):
        vals = [r[k] for k in ("x", "y", "z", "omega", "phi", "kappa")]
        gnss = [f"{float(v) + 1.5:.3f}" for v in vals]
        est = vals if i != 2 else [""] * 6
        src = gnss if i != 2 else vals
        lines.append("\t".join([r["filename"], *src, *est, *(["0.1"] * 6)]))
    t = _write(tmp_path / "ngi_metashape.txt", "\n".join(lines) + "\n")
    shutil.copy(IO / "ngi_xyz_opk.prj", tmp_path / "ngi_metashape.prj")
    rows = read_approx_csv(t)
    _same_poses(rows, truth)
    assert [r.pose for r in rows] == [t.pose for t in truth]  # the same numbers, exactly
    # The flight reads it as it reads Orthority's table: its photos, in the table's order.
    jobs = find_jobs(DATA / "ngi", t, None, seed=7)
    assert [Path(j.photo).stem for j in jobs] == [r.name for r in truth]
    for j, r in zip(jobs, truth, strict=True):
        assert ApproxPose.from_dict(j.approx, source=j.photo) == r.pose


@needs_data
def test_ngi_as_metashape_ypr_with_approx_crs(tmp_path: Path) -> None:
    # Yaw, pitch, roll from the NGI rotations by Metashape's convention (yaw from true north);
    # no CRS in the file: --approx-crs gives it. The grid heading comes from a numerical
    # meridian convergence, hence 1e-9 and not equality.
    world = _ngi_crs()
    truth = read_approx_csv(IO / "ngi_xyz_opk.csv")
    rows = []
    for r in _ngi_rows():
        x, y = float(r["x"]), float(r["y"])
        ypr = metashape_ypr(patb_R(*(float(r[k]) for k in ("omega", "phi", "kappa"))), world, x, y)
        rows.append((r["filename"], r["x"], r["y"], r["z"], *(repr(v) for v in ypr)))
    t = _write(tmp_path / "ngi_ypr.txt", _metashape(rows))
    got = read_approx_csv(t, crs=(IO / "ngi_xyz_opk.prj").read_text())
    _same_poses(got, truth)
    # And the photo's row by the stem of its file, as for the other tables.
    photo = DATA / "ngi" / f"{truth[1].name}.tif"
    assert read_approx(t, photo, crs=world) == got[1].pose


@needs_data
def test_ngi_as_pix4d_calibrated_external_camera_parameters(tmp_path: Path) -> None:
    truth = read_approx_csv(IO / "ngi_xyz_opk.csv")
    prj = (IO / "ngi_xyz_opk.prj").read_text()
    lines = ["imageName X Y Z Omega Phi Kappa"]
    for r in _ngi_rows():
        vals = " ".join(r[k] for k in ("x", "y", "z", "omega", "phi", "kappa"))
        lines.append(f"{r['filename']}.tif {vals}")
    t = _write(tmp_path / "ngi_calibrated_external_camera_parameters.txt", "\n".join(lines) + "\n")
    rows = read_approx_csv(t, crs=prj)
    assert [r.name for r in rows] == [f"{r.name}.tif" for r in truth]
    for r, s in zip(rows, truth, strict=True):
        assert r.pose == s.pose
    # The WGS 84 variant: the position as latitude, longitude; the angles still those of the
    # output CRS (--approx-crs), into which the position goes back.
    to_lla = Transformer.from_crs(_ngi_crs(), CRS.from_epsg(4326), always_xy=True)
    lines = ["imageName latitude longitude altitude omega phi kappa"]
    for r in _ngi_rows():
        lon, lat = to_lla.transform(float(r["x"]), float(r["y"]))
        angles = " ".join(r[k] for k in ("omega", "phi", "kappa"))
        lines.append(f"{r['filename']}.tif {lat!r} {lon!r} {r['z']} {angles}")
    t = _write(
        tmp_path / "ngi_calibrated_external_camera_parameters_wgs84.txt", "\n".join(lines) + "\n"
    )
    rows = read_approx_csv(t, crs=prj)
    for r, s in zip(rows, truth, strict=True):
        assert r.name == f"{s.name}.tif" and r.pose.crs.equals(s.pose.crs)
        np.testing.assert_allclose([r.pose.x, r.pose.y], [s.pose.x, s.pose.y], rtol=0, atol=1e-6)
        assert (r.pose.z, r.pose.heading, r.pose.pitch, r.pose.roll) == (
            s.pose.z,
            s.pose.heading,
            s.pose.pitch,
            s.pose.roll,
        )


def test_drone_geotag_table_with_pix4d_names(tmp_path: Path) -> None:
    # A drone geotag table as Pix4D names its columns (imageName, units in brackets) with
    # yaw, pitch, roll (Pix4D's: pitch 0 is nadir) reads as Orthority's lat/lon roll/pitch/yaw.
    # Numbers: Orthority's odm_lla_rpy.csv.
    recs = [
        ("100_0005_0018.tif", 24.68027804, 120.9517016, 186.57, 92.9, 30.0, 0.0),
        ("100_0005_0136.tif", 24.68014678, 120.95166508, 186.65, -175.8, 30.0, 0.0),
    ]
    geotag = "imageName,latitude [decimal degrees],longitude [decimal degrees],altitude [meter],"
    geotag += "yaw [degrees],pitch [degrees],roll [degrees],accuracy horizontal [meter]\n"
    geotag += "".join(",".join(str(v) for v in r) + ",5\n" for r in recs)
    orth = "filename latitude longitude altitude roll pitch yaw\n"
    orth += "".join(f"{r[0]} {r[1]} {r[2]} {r[3]} {r[6]} {r[5]} {r[4]}\n" for r in recs)
    a = read_approx_csv(_write(tmp_path / "geotag.csv", geotag))
    b = read_approx_csv(_write(tmp_path / "odm_lla_rpy.csv", orth))
    assert [(r.name, r.pose) for r in a] == [(r.name, r.pose) for r in b]
    utm = CRS.from_epsg(32651)
    for r, rec in zip(a, recs, strict=True):
        assert (r.pose.x, r.pose.y, r.pose.heading) == (rec[2], rec[1], rec[4] % 360.0)
        x, y = Transformer.from_crs(4326, utm, always_xy=True).transform(rec[2], rec[1])
        R = pix4d_rpy_R((rec[6], rec[5], rec[4]), utm, x, y)
        _, hpr = transfer_pose(np.array([r.pose.x, r.pose.y, r.pose.z]), _hpr(r.pose), 4326, utm)
        assert rotation_angle_deg(rotation_from_hpr(*hpr), R) < 1e-4


def test_drone_geotag_table_with_dji_gimbal_angles(tmp_path: Path) -> None:
    # DJI's gimbal angles (XMP names, as a tag dump writes them) beside the aircraft's: the
    # gimbal's are the camera's, its pitch -90 is nadir (Orthority's and Metashape's DJI
    # reading: pitch + 90); the aircraft's yaw, pitch, roll are not read.
    text = "imageName,latitude,longitude,altitude,GimbalRollDegree,GimbalYawDegree,"
    text += "GimbalPitchDegree,yaw,pitch,roll\n"
    text += "DJI_0001.JPG,-33.95,21.1,1500.0,0.0,45.0,-90.0,44.0,3.0,-2.0\n"
    text += "DJI_0002.JPG,-33.96,21.2,1510.0,1.5,-120.0,-60.0,-118.0,2.0,1.0\n"
    a, b = (r.pose for r in read_approx_csv(_write(tmp_path / "geotag.csv", text)))
    assert (a.heading, a.pitch, a.roll) == (45.0, 0.0, 0.0)
    np.testing.assert_allclose(_R(a)[2], [0.0, 0.0, -1.0], atol=1e-12)  # straight down
    assert (b.heading, b.pitch, b.roll) == (240.0, 30.0, 1.5)
    orth = "filename latitude longitude altitude roll pitch yaw\n"
    orth += "DJI_0002.JPG -33.96 21.2 1510.0 1.5 30.0 -120.0\n"
    assert read_approx_csv(_write(tmp_path / "odm_lla_rpy.csv", orth))[0].pose == b
    # The gimbal's angles go together; a bad value names the gimbal column.
    bad = text.replace(",GimbalRollDegree", ",Roll").replace("imageName", "photo")
    with pytest.raises(InputError, match=r"geotag\.csv, line 1: column 'gimbal roll' is missing"):
        read_approx_csv(_write(tmp_path / "geotag.csv", bad))
    bad = text.replace("-60.0", "-6O")
    with pytest.raises(
        InputError, match=r"geotag\.csv, line 3: field 'gimbalpitchdegree': not a number: '-6O'"
    ):
        read_approx_csv(_write(tmp_path / "geotag.csv", bad))


def _hpr(a: ApproxPose) -> tuple[float, float, float]:
    return (a.heading, a.pitch, a.roll)


# -- errors: one line naming the file, the line and the column -------------------------------------

_HEAD = "# Cameras (1)\n# Label,X/Easting,Y/Northing,Z/Altitude,Yaw,Pitch,Roll\n"
_ROW = "IMG_1,331460.9,6228459.24,1997.89,10,0,0\n"


@pytest.mark.parametrize(
    "text, kwargs, words",
    [
        (
            "# Label,X/Easting,Y/Northing,Z/Altitude,Yaw,Pitch\n" + _ROW,
            {},
            ["line 1", "column 'Roll' is missing"],
        ),
        (_HEAD + "IMG_1,331460.9,6228459.24,1997.89,10,abc,0\n", {}, ["line 3", "'Pitch'", "abc"]),
        (_HEAD + "IMG_1,331460.9,6228459.24,1997.89,10,0,\n", {}, ["line 3", "'Roll'", "empty"]),
        (_HEAD + "IMG_1,331460.9,6228459.24\n", {}, ["line 3", "'Z/Altitude' is missing"]),
        (
            "# Label,X/Easting,Y/Northing,Z/Altitude,Alpha,Nu,Kappa\n" + _ROW,
            {},
            ["line 1", "column 'Alpha'", "ANK", "yaw, pitch, roll or omega, phi, kappa"],
        ),
        (
            "# Label,X/Easting,Y/Northing,Z/Altitude,Phi,Omega,Kappa\n" + _ROW,
            {},
            ["line 1", "column 'Phi'", "POK"],
        ),
        (
            "# Label,X/Easting,Y/Northing,Z/Altitude,Yaw,Pitch,Roll,Omega,Phi,Kappa\n" + _ROW,
            {},
            ["line 1", "both yaw, pitch, roll and omega, phi, kappa"],
        ),
        ("# Label,X/Easting,Y/Northing,Z/Altitude\n" + _ROW, {}, ["line 1", "no Yaw, Pitch"]),
        (_HEAD + _ROW + _ROW, {}, ["line 4", "'IMG_1' is listed twice", "line 3"]),
        (
            _HEAD + "IMG_1,21.1,-33.9,900,10,0,0\n",
            {"default": "EPSG:32734"},
            ["no coordinate system", "look like longitude, latitude", "--approx-crs EPSG:4326"],
        ),
        (
            "# Coordinate system: Local Coordinates (m)\n" + _HEAD + _ROW,
            {},
            ["line 1", "Local Coordinates (m)", "--approx-crs"],
        ),
        (_HEAD + _ROW, {"default": None}, ["no coordinate system for X, Y, Z", ".prj"]),
        (
            "# EPSG::32734\n" + _HEAD + _ROW,
            {"crs": "EPSG:32735"},
            ["line 4", "comment on line 1", "--approx-crs", "different places"],
        ),
        (_HEAD, {}, ["no cameras after the header"]),
    ],
    ids=[
        "missing-column",
        "not-a-number",
        "empty-value",
        "short-row",
        "ank",
        "pok",
        "two-angle-sets",
        "no-angles",
        "duplicate",
        "lon-lat-without-crs",
        "unreadable-crs-comment",
        "no-crs",
        "crs-conflict",
        "no-rows",
    ],
)
def test_metashape_errors_are_one_line(
    text: str, kwargs: dict, words: list[str], tmp_path: Path
) -> None:
    p = _write(tmp_path / "cameras.txt", text)
    with pytest.raises(InputError) as e:
        read_approx_csv(p, crs=kwargs.get("crs"), default_crs=kwargs.get("default", "EPSG:32734"))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(p)), msg
    for w in words:
        assert w in msg, (w, msg)


def test_metashape_lon_lat_with_approx_crs_and_markers_section(tmp_path: Path) -> None:
    # Longitude, latitude without a CRS line read with --approx-crs EPSG:4326; the markers'
    # section after the cameras is not read as cameras; an unreadable CRS comment gives way
    # to --approx-crs.
    text = "# Coordinate system: Local Coordinates (m)\n" + _HEAD
    text += "IMG_1,21.1,-33.9,900,10,0,0\n# Markers (1)\n# Label,X,Y,Z\npoint 1,21.1,-33.9,0\n"
    rows = read_approx_csv(_write(tmp_path / "cameras.txt", text), crs="EPSG:4326")
    assert [(r.name, r.pose.x, r.pose.y, r.pose.heading) for r in rows] == [
        ("IMG_1", 21.1, -33.9, 10.0)
    ]


# -- the command line ------------------------------------------------------------------------------


def _solve(tmp_path: Path, tag: str, approx: Path) -> Pose:
    out = tmp_path / f"{tag}.json"
    args = ["solve", str(SAMPLE / f"{PHOTO}.jpg"), "--ortho", str(SAMPLE / "ortho.tif")]
    args += ["--dem", str(SAMPLE / "dem.tif"), "--camera", str(SAMPLE / "camera.json")]
    assert main([*args, "--approx", str(approx), "--quiet", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    c = d["center"]
    return Pose.from_heading_pitch_roll(
        np.array([c["x"], c["y"], c["z"]]), d["heading_deg"], d["pitch_deg"], d["roll_deg"]
    )


def test_solve_with_a_metashape_export_as_with_approx_json(tmp_path: Path) -> None:
    # The sample photo's APPROX.json written as Metashape's export: yaw from true north, comma
    # delimited, another camera first, the CRS in a comment line.
    src = SAMPLE / f"{PHOTO}.approx.json"
    a = json.loads(src.read_text())
    x, y, z = a["x"], a["y"], a["z"]
    R = hpr_R(a["heading"], a["pitch"], a["roll"])
    yaw, pitch, roll = metashape_ypr(R, UTM34S, x, y)
    table = _write(
        tmp_path / "cameras.txt",
        _metashape(
            [("nadir", x, y, z, 10.0, 0.0, 0.0), (PHOTO, x, y, z, yaw, pitch, roll)],
            crs_line="# Coordinate system: WGS 84 / UTM zone 34S (EPSG::32734)",
        ),
    )
    prior = read_approx(table, SAMPLE / f"{PHOTO}.jpg")
    json_prior = read_approx(src)
    assert (prior.x, prior.y, prior.z) == (json_prior.x, json_prior.y, json_prior.z)
    assert rotation_angle_deg(_R(prior), _R(json_prior)) < 1e-6
    p = _solve(tmp_path, "metashape", table)
    q = _solve(tmp_path, "json", src)
    assert np.linalg.norm(p.center - q.center) < 1e-3  # metres
    assert rotation_angle_deg(p.R, q.R) < 1e-4  # degrees
