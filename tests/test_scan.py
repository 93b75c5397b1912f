"""Scanned film: fiducial detection, the interior orientation, and a scan solved end to end.

The scans are synthesized here, independently of georeg.scan: a photo rendered by the
independent renderer (georeg.testing.render) is placed on a film frame with analytic fiducial
marks (supersampled discs), and the film is "scanned" through a known affine (a shift on the
glass, a small rotation, slightly unequal pixel sizes), with grain and blur. The truth (where
each mark lands in the scan, the pose) comes from that construction.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import jsonschema
import numpy as np
import pytest
import rasterio

import georeg
from georeg.cli import main
from georeg.errors import InputError
from georeg.scan import (
    FiducialMark,
    FilmCamera,
    detect_fiducials,
    fit_interior_orientation,
)
from georeg.testing import render as ir

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"

#: A 9 x 9 inch frame camera's layout: four corner and four mid-side marks (mm, y up), on the
#: frame around the image area (|x|, |y| <= IMAGE_MM).
FIDUCIALS = {
    "1": (-112.0, 112.0),
    "2": (112.0, 112.0),
    "3": (112.0, -112.0),
    "4": (-112.0, -112.0),
    "5": (0.0, 113.0),
    "6": (113.0, 0.0),
    "7": (0.0, -113.0),
    "8": (-113.0, 0.0),
}
DOT_MM = 1.2
IMAGE_MM = 109.0
FOCAL_MM = 153.0
PPA_MM = (0.02, -0.015)


def _scan_affine(
    s_mm: float, rot_deg: float, shift_mm: tuple[float, float], size: int
) -> np.ndarray:
    """film_mm = M @ (col, row, 1) for a scan of ``size`` px square: the film centred on the
    glass up to ``shift_mm``, turned by ``rot_deg``, pixels 0.05 % longer along rows."""
    th = math.radians(rot_deg)
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    a = rot @ np.diag([s_mm, -s_mm * 1.0005])
    c = (size - 1) / 2
    t = np.array(shift_mm) - a @ np.array([c, c])
    return np.column_stack([a, t])


def _synth_scan(
    photo: np.ndarray, p_photo_mm: float, affine: np.ndarray, size: int, seed: int
) -> np.ndarray:
    """The scan: each scan pixel's film point (3 x 3 sub-samples) is glass beyond the film's
    edge (bright), the photo inside its image area, a dark frame around it, and the marks."""
    rng = np.random.default_rng(seed)
    ss = 3
    sub = (np.arange(size * ss) + 0.5) / ss - 0.5
    out = np.zeros((size, size), np.float32)
    hph, wph = photo.shape
    for r0 in range(0, size, 128):
        rr = sub[r0 * ss : min(r0 + 128, size) * ss]
        cc, rg = np.meshgrid(sub, rr)
        x = affine[0, 0] * cc + affine[0, 1] * rg + affine[0, 2]
        y = affine[1, 0] * cc + affine[1, 1] * rg + affine[1, 2]
        val = np.full(x.shape, 235.0, np.float32)  # the scanner's glass
        film = (np.abs(x) <= 120.0) & (np.abs(y) <= 120.0)
        val[film] = 18.0  # unexposed frame: dark in a positive
        # The photo's pixel (c, r) is the film point (c - cx, cy - r) * p_photo.
        pc = (x / p_photo_mm + (wph - 1) / 2).astype(np.float32)
        pr = ((hph - 1) / 2 - y / p_photo_mm).astype(np.float32)
        inside = (
            film
            & (np.abs(x) <= IMAGE_MM)
            & (np.abs(y) <= IMAGE_MM)
            & (pc >= 0)
            & (pc <= wph - 1)
            & (pr >= 0)
            & (pr <= hph - 1)
        )
        img = cv2.remap(photo, pc, pr, cv2.INTER_LINEAR)
        val[inside] = img[inside]
        for fx, fy in FIDUCIALS.values():
            val[np.hypot(x - fx, y - fy) <= DOT_MM / 2] = 225.0
        n = len(rr) // ss
        out[r0 : r0 + n] = val.reshape(n, ss, size, ss).mean(axis=(1, 3))
    out = cv2.GaussianBlur(out, (0, 0), 0.7)
    out += rng.normal(0.0, 4.0, out.shape).astype(np.float32)  # film grain and scanner noise
    return np.clip(out, 0, 255).astype(np.uint8)


def _true_marks(affine: np.ndarray) -> dict[str, np.ndarray]:
    a, t = affine[:, :2], affine[:, 2]
    return {n: np.linalg.solve(a, np.array(xy) - t) for n, xy in FIDUCIALS.items()}


def _film(scan_mm: float, **kw: Any) -> FilmCamera:
    return FilmCamera(
        FOCAL_MM,
        FIDUCIALS,
        scan_mm,
        principal_point_mm=PPA_MM,
        mark=FiducialMark("dot", DOT_MM),
        **kw,
    )


@pytest.fixture(scope="module")
def textured_scan() -> dict[str, Any]:
    rng = np.random.default_rng(3)
    photo = cv2.GaussianBlur(rng.uniform(40, 200, (600, 600)).astype(np.float32), (0, 0), 2.0)
    s = 0.15
    size = 1700
    affine = _scan_affine(s, 0.8, (2.3, -1.7), size)
    return {"scan": _synth_scan(photo, 0.4, affine, size, 1), "affine": affine, "s": s}


def test_marks_found_where_the_film_put_them(textured_scan: dict[str, Any]) -> None:
    scan, affine = textured_scan["scan"], textured_scan["affine"]
    found, missing = detect_fiducials(scan, _film(textured_scan["s"]))
    assert missing == [] and list(found) == list(FIDUCIALS)
    truth = _true_marks(affine)
    err = np.array([np.subtract(found[n], truth[n]) for n in FIDUCIALS])
    # Locating a blurred 8 px disc of contrast ~207 under noise 4 has a Cramer-Rao bound of
    # ~0.01 px per axis (sigma / sqrt(sum of the squared gradient)); the parabola through the
    # correlation peak adds a bias of a few hundredths of a pixel. 0.1 px bounds both.
    assert np.abs(err).max() < 0.1


def test_interior_orientation_recovers_the_scan_geometry(textured_scan: dict[str, Any]) -> None:
    film = _film(textured_scan["s"])
    found, missing = detect_fiducials(textured_scan["scan"], film)
    io = fit_interior_orientation(found, film, missing)
    true = textured_scan["affine"]
    # Over the whole frame the fitted map agrees with the scan's to well under the marks'
    # ~0.03 px error each (averaged over eight marks): 0.05 px = 7.5 um.
    corners = np.array([[0, 0], [1699, 0], [0, 1699], [1699, 1699], [850, 850]], float)
    true_mm = corners @ true[:, :2].T + true[:, 2]
    assert np.abs(io.film_from_scan(corners) - true_mm).max() < 0.05 * 0.15
    # A mark's position error (< 0.1 px = 15 um) bounds the residuals.
    assert io.rms_um < 15.0 and np.abs(io.residuals_um).max() < 20.0
    assert io.rotation_deg == pytest.approx(0.8, abs=0.005)
    assert io.pixel_um[0] == pytest.approx(150.0, abs=0.05)
    assert io.pixel_um[1] == pytest.approx(150.075, abs=0.05)
    d = io.to_dict()
    assert set(d["fiducials"]) == set(FIDUCIALS) and d["missing"] == []


def test_a_false_mark_near_a_fiducial_is_outvoted(textured_scan: dict[str, Any]) -> None:
    scan = textured_scan["scan"].copy()
    truth = _true_marks(textured_scan["affine"])
    c, r = (int(round(v)) for v in truth["6"])
    cv2.circle(scan, (c - 20, r + 17), 4, 225, -1)  # a decoy 4 mm away
    scan[r - 6 : r + 7, c - 6 : c + 7] = 18  # and the real mark scratched out
    found, missing = detect_fiducials(scan, _film(textured_scan["s"]))
    assert missing == ["6"] and "6" not in found
    io = fit_interior_orientation(found, _film(textured_scan["s"]), missing)
    assert io.rms_um < 15.0


def test_a_scan_without_marks_is_refused_clearly() -> None:
    rng = np.random.default_rng(0)
    noise = rng.normal(120, 30, (1500, 1500)).clip(0, 255).astype(np.uint8)
    with pytest.raises(InputError, match="consistent fiducial marks of 8.*scan_pixel_mm"):
        detect_fiducials(noise, _film(0.15))


def test_film_camera_checks_its_fields() -> None:
    with pytest.raises(InputError, match="at least 3 fiducials"):
        FilmCamera(153.0, {"1": (0.0, 1.0), "2": (1.0, 0.0)}, 0.02)
    with pytest.raises(InputError, match="on a line"):
        FilmCamera(153.0, {"1": (0.0, 0.0), "2": (1.0, 0.0), "3": (2.0, 0.0)}, 0.02)
    with pytest.raises(InputError, match="scan_pixel_mm must be a positive"):
        FilmCamera(153.0, FIDUCIALS, 0.0)
    with pytest.raises(InputError, match="shape must be one of"):
        FiducialMark("star")


def test_frame_camera_puts_the_principal_point_where_the_report_does() -> None:
    cam = _film(0.02).frame_camera()
    assert cam.size == (11301, 11301)
    assert cam.fx == pytest.approx(FOCAL_MM / 0.02)
    # Frame pixel (0, 0) is film (-113, 113); the PPA (0.02, -0.015) mm is 1 and 0.75 px off
    # the centre pixel.
    assert cam.pp == pytest.approx((5651.0, 5650.75))


@pytest.fixture(scope="module")
def scene_scan(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A scan at 0.2 mm of a photo of the bundled scene taken by a 153 mm film camera at 1 m
    GSD, rendered by the independent renderer through its own pinhole model."""
    p_photo = 0.2  # mm per rendered photo pixel
    w = h = 1091  # the film's 218 mm image area
    f_px = FOCAL_MM / p_photo
    ppx = (w - 1) / 2 + PPA_MM[0] / p_photo
    ppy = (h - 1) / 2 - PPA_MM[1] / p_photo
    cam = ir.PinholeCamera(fx=f_px, fy=f_px, cx=ppx, cy=ppy, width=w, height=h)
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        zg = float(next(ds.sample([(331500.0, 6228500.0)]))[0])
    C = np.array([331480.0, 6228530.0, zg + 1.0 * f_px])
    hpr = (37.0, 1.2, -0.8)
    out = ir.render(
        ir.Ortho(SAMPLE / "ortho.tif"),
        ir.Dem(SAMPLE / "dem.tif"),
        "EPSG:32734",
        cam,
        ir.world_to_camera_hpr(*hpr),
        C,
        supersample=2,
        photometric=ir.Photometric(noise_sigma=1.0, blur_sigma_px=0.4),
        seed=2,
    )
    photo = np.where(out.valid, out.image, 0.0).astype(np.float32)
    size = 1250
    affine = _scan_affine(0.2, -1.3, (-3.1, 2.2), size)
    scan = _synth_scan(photo, p_photo, affine, size, 4)
    d = tmp_path_factory.mktemp("scan")
    cv2.imwrite(str(d / "scan.tif"), scan)
    camera = {
        "focal_mm": FOCAL_MM,
        "principal_point_mm": list(PPA_MM),
        "fiducials_mm": {k: list(v) for k, v in FIDUCIALS.items()},
        "scan_pixel_mm": 0.2,
        "fiducial_mark": {"shape": "dot", "size_mm": DOT_MM, "polarity": "bright"},
    }
    (d / "camera.json").write_text(json.dumps(camera))
    return {"dir": d, "C": C, "hpr": hpr, "affine": affine}


def test_a_scan_solves_end_to_end_with_its_interior_orientation(
    scene_scan: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    d = scene_scan["dir"]
    C, (h0, p0, r0) = scene_scan["C"], scene_scan["hpr"]
    approx = f"{C[0] + 25},{C[1] - 20},{C[2] + 15},{h0 + 2},{p0 - 1},{r0 + 1}"
    code = main(
        [
            "solve",
            str(d / "scan.tif"),
            "--ortho",
            str(SAMPLE / "ortho.tif"),
            "--dem",
            str(SAMPLE / "dem.tif"),
            "--camera",
            str(d / "camera.json"),
            "--approx-xyzhpr",
            approx,
            "--out",
            str(d / "RESULT.json"),
            "--frame-image",
            str(d / "frame.tif"),
            "--quiet",
        ]
    )
    printed = capsys.readouterr()
    assert code == 0, printed.err
    # The frame image, read back by rasterio: film axes, 0.2 mm pixels from (-113, 113) mm, so
    # each mark sits at its film coordinates, and the synthesized dots are bright there.
    with rasterio.open(d / "frame.tif") as ds:
        frame = ds.read(1)
        assert (ds.width, ds.height, ds.dtypes[0]) == (1131, 1131, "uint8")
    for x, y in FIDUCIALS.values():
        c, r = round((x + 113.0) / 0.2), round((113.0 - y) / 0.2)
        beside = c - 6 if x > 0 else c + 6  # 1.2 mm towards the middle: the dark frame
        assert frame[r, c] > 150 and frame[r, beside] < 60, (x, y)
    out = json.loads((d / "RESULT.json").read_text())
    io = out["interior_orientation"]
    assert set(io["fiducials"]) == set(FIDUCIALS) and io["missing"] == []
    # Marks found to ~0.05 px of the 200 um scan pixel: ~10 um.
    assert io["rms_um"] < 20.0
    assert io["rotation_deg"] == pytest.approx(-1.3, abs=0.01)
    assert "interior orientation: 8 of 8 fiducials" in printed.out
    jsonschema.validate(out, json.loads((ROOT / "docs" / "result.schema.json").read_text()))
    c, std = out["center"], out["std"]
    err = {
        "x": c["x"] - C[0],
        "y": c["y"] - C[1],
        "z": c["z"] - C[2],
        "heading": (out["heading_deg"] - h0 + 180) % 360 - 180,
        "pitch": out["pitch_deg"] - p0,
        "roll": out["roll_deg"] - r0,
    }
    # The scan's resampling (twice bilinear) and the marks' ~10 um error are inside the
    # reported std, which the accuracy bench shows covers the error; 4 sigma per axis.
    for k, e in err.items():
        assert abs(e) <= 4 * std[k] + 1e-9, (k, e, std[k])
    # At 1 m GSD, a match error of a tenth of a pixel puts the centre within a metre.
    assert math.hypot(err["x"], err["y"]) < 1.0


def test_read_camera_refuses_a_film_camera_and_says_what_to_do(tmp_path: Path) -> None:
    p = tmp_path / "film.json"
    p.write_text(json.dumps({"focal_mm": 153.0, "fiducials_mm": {"1": [0, 1]}}))
    with pytest.raises(InputError, match="film camera.*georeg solve"):
        georeg.read_camera(p)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"scan_pixel_mm": None}, "needs 'scan_pixel_mm'"),
        ({"fiducials_mm": {"1": [0, 1], "2": "x", "3": [1, 1]}}, "fiducials_mm.2"),
        ({"fiducial_mark": {"shape": "dot", "colour": "red"}}, "fiducial_mark.colour"),
        ({"focal": 153.0}, "unknown field 'focal'"),
        # 0.02 mm scan pixel, frame pixel in metres: 1.6e7 times the scan's pixels (12 TB).
        ({"frame_pixel_mm": 5e-6}, r"frame_pixel_mm 5e-06 is finer than 0.5 of the scan pixel"),
    ],
)
def test_a_bad_film_camera_is_named_in_one_line(
    tmp_path: Path, change: dict[str, Any], message: str
) -> None:
    d = {"focal_mm": 153.0, "fiducials_mm": FIDUCIALS, "scan_pixel_mm": 0.02, **change}
    p = tmp_path / "film.json"
    p.write_text(json.dumps({k: v for k, v in d.items() if v is not None}))
    with pytest.raises(InputError, match=message) as e:
        georeg.read_film_camera(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_solve_of_a_scan_without_marks_exits_2_naming_the_scan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(1)
    scan = tmp_path / "blank.tif"
    cv2.imwrite(str(scan), rng.normal(120, 30, (1300, 1300)).clip(0, 255).astype(np.uint8))
    cam = tmp_path / "film.json"
    cam.write_text(json.dumps({"focal_mm": 153.0, "fiducials_mm": FIDUCIALS, "scan_pixel_mm": 0.2}))
    out = tmp_path / "RESULT.json"
    code = main(
        [
            "solve",
            str(scan),
            "--ortho",
            str(SAMPLE / "ortho.tif"),
            "--dem",
            str(SAMPLE / "dem.tif"),
            "--camera",
            str(cam),
            "--approx-xyzhpr",
            "331500,6228500,900,0,0,0",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert f"{scan}: found " in err and "consistent fiducial marks of 8" in err
    assert "Traceback" not in err and err.count("\n") == 1


def test_frame_image_without_a_film_camera_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "solve",
            str(SAMPLE / "nadir.jpg"),
            "--ortho",
            str(SAMPLE / "ortho.tif"),
            "--dem",
            str(SAMPLE / "dem.tif"),
            "--camera",
            str(SAMPLE / "camera.json"),
            "--approx",
            str(SAMPLE / "nadir.approx.json"),
            "--frame-image",
            str(tmp_path / "frame.tif"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--frame-image needs a film camera (fiducials_mm)" in err
    assert not (tmp_path / "frame.tif").exists()
