"""``georeg solve`` on the bundled sample with its rasters and prior georeferenced the other
ways real files come: rotated, sheared, bottom-up and mirrored grids, a PixelIsPoint DEM,
GCP/RPC-only and CRS-less rasters, strongly convergent and polar CRSs, CRSs in feet, a prior
in geographic 3D or geocentric, ortho and DEM in two CRSs, a datum shift, a scene on a UTM
zone boundary, a high-latitude western-hemisphere scene with rasters in degrees, a scene on
the antimeridian, one 8 km from the South Pole, and SRTM .hgt tiles.

Each variant is built here from the sample with rasterio / pyproj / numpy / OpenCV, and its
truth is the sample's truth pose moved with pyproj (never with georeg's code). A variant
must solve to the sample's own accuracy or be refused with one ``georeg: error:`` line.

Rasters that change CRS are resampled by :func:`_resample` (pyproj at every 8th pixel,
interpolated in between, then OpenCV bilinear), not by ``rasterio.warp.reproject``: GDAL's
warper places its output up to 0.55 m (0.1 source cell) off pyproj's position for a UTM-like
grid warped to EPSG:4326 at 70 N (0.12 m at 34 S), for a linear field too, which is more
than the tolerance below and is no error of georeg's.

Tolerance (:func:`_check`): the base sample solve is within 0.03 m and 0.001 deg of the
truth. A variant's error budget is one extra bilinear resampling (no bias, a little smoothing)
and the transforms' rounding, so 0.3 m horizontally (a third of the ortho's 1 m pixel; a
half-pixel slip of the ortho, 0.5 m, or of a 5 m DEM cell, 2.5 m, fails it) and 0.3 m / 1800
m ~ 0.01 deg, doubled, for the angles; each also within 3 reported std. Heights get the
documented scale-factor term: the solved height above the ground is k_working / k_truth
times the true one (docs/conventions.md), with k from pyproj's projection factors.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rasterio
import rasterio.warp
from affine import Affine
from pyproj import CRS, Proj, Transformer
from solve_cli import SAMPLE, run_solve, solve_error

from georeg.diagnose import FOOT_M, US_SURVEY_FOOT_M
from georeg.synth import load_truth_pose

TRUTHS = {
    p: load_truth_pose(SAMPLE / f"{p}.truth.json") for p in ("nadir", "oblique30", "oblique45")
}
TRUTH = TRUTHS["nadir"]
UTM34S = CRS.from_epsg(32734)
with rasterio.open(SAMPLE / "dem.tif") as _ds:
    #: Each camera's height above the sample DEM's ground under it (nadir: about 1800 m).
    ABOVE_GROUND_M = {
        p: float(t.center[2]) - float(next(_ds.sample([t.center[:2]]))[0])
        for p, t in TRUTHS.items()
    }

XY_TOL_M = 0.3
ANGLE_TOL_DEG = 0.02


# -- helpers: building variants -------------------------------------------------------------


def _profile(src: Path) -> tuple[np.ndarray, dict[str, Any]]:
    with rasterio.open(src) as ds:
        a = ds.read()
        prof = dict(ds.profile)
    for k in ("blockxsize", "blockysize", "tiled", "photometric", "jpeg_quality", "compress"):
        prof.pop(k, None)
    prof["compress"] = "deflate"
    if prof["count"] == 3:
        prof["photometric"] = "rgb"
    return a, prof


def _write(dst: Path, a: np.ndarray, prof: dict[str, Any], **kw: Any) -> Path:
    with rasterio.open(dst, "w", **{**prof, **kw}) as o:
        o.write(np.ascontiguousarray(a))
    return dst


def _relabel(src: Path, dst: Path, crs: Any) -> Path:
    """The raster's cells and numbers unchanged under another CRS: the sample moved to another
    place on the Earth, its truth pose the same numbers in that CRS."""
    a, prof = _profile(src)
    return _write(dst, a, prof, crs=crs)


def _resample(
    src: Path, dst: Path, crs: Any, tr: Affine, w: int, h: int, *, src_crs: Any = None
) -> Path:
    """``src`` bilinearly resampled onto the grid (``crs``, ``tr``, ``w`` x ``h``): pyproj at
    every 8th pixel centre, bilinear in between (the map is smooth to micrometres over 8
    pixels), then OpenCV's bilinear; nodata (0 for the ortho, -9999 for the DEM) off ``src``."""
    a, prof = _profile(src)
    with rasterio.open(src) as ds:
        st, scrs = ds.transform, src_crs if src_crs is not None else ds.crs
    step = 8
    rn, cn = np.arange(0, h + step, step), np.arange(0, w + step, step)
    C, R = np.meshgrid(cn + 0.5, rn + 0.5)
    X, Y = tr * (C, R)
    Xs, Ys = Transformer.from_crs(crs, scrs, always_xy=True).transform(X, Y)
    inv = ~st
    cols = inv.a * Xs + inv.b * Ys + inv.c - 0.5
    rows = inv.d * Xs + inv.e * Ys + inv.f - 0.5
    # Node values at pixel (i, j) = (rn, cn): bilinear over the node grid, in float64.
    fr = np.arange(h)[:, None] / step
    fc = np.arange(w)[None, :] / step
    r0, c0 = np.floor(fr).astype(int), np.floor(fc).astype(int)
    tr_, tc = fr - r0, fc - c0

    def interp(v: np.ndarray) -> np.ndarray:
        return (
            v[r0, c0] * (1 - tr_) * (1 - tc)
            + v[r0, c0 + 1] * (1 - tr_) * tc
            + v[r0 + 1, c0] * tr_ * (1 - tc)
            + v[r0 + 1, c0 + 1] * tr_ * tc
        )

    mc, mr = interp(cols).astype(np.float32), interp(rows).astype(np.float32)
    nod = 0 if prof["count"] == 3 else -9999
    out = np.stack(
        [
            cv2.remap(
                b.astype(np.float32),
                mc,
                mr,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=float("nan"),
            )
            for b in a
        ]
    )
    bad = ~np.isfinite(out).all(axis=0)
    if nod == 0:
        out = np.clip(np.nan_to_num(out), 1, 255)  # 0 is nodata
    out[:, bad] = nod
    return _write(
        dst, out.astype(a.dtype), prof, crs=crs, transform=tr, width=w, height=h, nodata=nod
    )


def _grid_in(src: Path, crs: Any, res: Any = None, src_crs: Any = None) -> tuple[Affine, int, int]:
    """GDAL's default grid for ``src`` in ``crs`` (only the grid: the cells are ours)."""
    with rasterio.open(src) as ds:
        s = src_crs if src_crs is not None else ds.crs
        tr, w, h = rasterio.warp.calculate_default_transform(
            s, crs, ds.width, ds.height, *ds.bounds, resolution=res
        )
    return tr, w, h


def _approx_in(
    tmp: Path, crs: Any, frame: Any = UTM34S, name: str = "approx.json", photo: str = "nadir"
) -> Path:
    """The sample ``photo``'s prior (numbers in ``frame``) moved to ``crs`` by pyproj: x, y,
    and the heading kept from true north (grid heading there = true heading - its
    convergence)."""
    a = json.loads((SAMPLE / f"{photo}.approx.json").read_text())
    x, y = Transformer.from_crs(frame, crs, always_xy=True).transform(a["x"], a["y"])
    true = a["heading"] + _convergence(frame, a["x"], a["y"], frame)
    heading = true - _convergence(crs, a["x"], a["y"], frame)
    a.update(crs=CRS.from_user_input(crs).to_wkt(), x=x, y=y, heading=heading)
    p = tmp / name
    p.write_text(json.dumps(a))
    return p


# -- helpers: the truth and the check -------------------------------------------------------


def _lonlat(frame: Any, x: float, y: float) -> tuple[float, float]:
    lon, lat = Transformer.from_crs(frame, 4326, always_xy=True).transform(x, y)
    return float(lon), float(lat)


def _convergence(crs: Any, x: float, y: float, frame: Any = UTM34S) -> float:
    """Meridian convergence (deg, grid heading of a line = true heading - this) of ``crs`` at
    the point (``x``, ``y`` in ``frame``), by differencing pyproj: the grid azimuth of a
    100 m step due true north is minus the convergence."""
    lon, lat = _lonlat(frame, x, y)
    f = Transformer.from_crs(4326, crs, always_xy=True)
    x0, y0 = f.transform(lon, lat)
    x1, y1 = f.transform(lon, lat + 1e-3)
    return -math.degrees(math.atan2(x1 - x0, y1 - y0))


def _scale(crs: Any, lon: float, lat: float) -> float:
    """Point scale factor of a conformal metric ``crs`` at (lon, lat), pyproj's."""
    c = CRS.from_user_input(crs)
    assert c.axis_info[0].unit_conversion_factor == 1.0
    return float(Proj(c).get_factors(lon, lat).meridional_scale)


def _check(
    r: dict[str, Any],
    frame: Any = UTM34S,
    z_unit_m: float = 1.0,
    xy_unit_m: float | None = None,
    photo: str = "nadir",
) -> None:
    """The result ``r`` (RESULT.json) is ``photo``'s truth (numbers in ``frame``, the frame the
    photo was rendered in) moved to the result's CRS by pyproj, within the module's tolerance
    and 3 reported std (std are metres and degrees); z in ``z_unit_m``, x/y in the result
    CRS's unit (``xy_unit_m``, default its axis unit)."""
    TRUTH = TRUTHS[photo]
    HPR = dict(zip(("heading", "pitch", "roll"), TRUTH.heading_pitch_roll(), strict=True))
    rc = CRS.from_user_input(r["crs"]["wkt"])
    u = xy_unit_m if xy_unit_m is not None else rc.axis_info[0].unit_conversion_factor
    tx, ty = Transformer.from_crs(frame, rc, always_xy=True).transform(*TRUTH.center[:2])
    lon, lat = _lonlat(frame, *TRUTH.center[:2])
    wc = CRS.from_user_input(r["working_crs"]["wkt"])
    # The documented scale convention: height above ground k_working / k_truth times true.
    dz = (_scale(wc, lon, lat) / _scale(frame, lon, lat) - 1.0) * ABOVE_GROUND_M[photo]
    st = r["std"]
    err_m = {
        "x": (r["center"]["x"] - tx) * u,
        "y": (r["center"]["y"] - ty) * u,
        "z": r["center"]["z"] * z_unit_m - (TRUTH.center[2] + dz),
    }
    for k, e in err_m.items():
        assert abs(e) <= min(XY_TOL_M, 3.0 * st[k]), (k, e, st[k], r["crs"]["name"])
    true = HPR["heading"] + _convergence(frame, *TRUTH.center[:2], frame)
    grid = true - _convergence(rc, *TRUTH.center[:2], frame)
    err_deg = {
        "heading": (r["heading_deg"] - grid + 180.0) % 360.0 - 180.0,
        "true": (r["true_heading_deg"] - true + 180.0) % 360.0 - 180.0,
        "pitch": r["pitch_deg"] - HPR["pitch"],
        "roll": r["roll_deg"] - HPR["roll"],
    }
    for k, e in err_deg.items():
        s = st["heading" if k == "true" else k]
        assert abs(e) <= min(ANGLE_TOL_DEG, 3.0 * s), (k, e, s, r["crs"]["name"])


def _solve(
    capsys: pytest.CaptureFixture[str], tmp: Path, *photo_approx: Path, **kw: Any
) -> dict[str, Any]:
    out = tmp / "RESULT.json"
    code, _, err = run_solve(capsys, *photo_approx, out=out, **kw)
    assert code == 0, err
    return dict(json.loads(out.read_text()))


# -- 1, 2: rotated, sheared, bottom-up and mirrored grids ------------------------------------


@pytest.fixture(scope="module")
def grids(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    """(ortho, DEM) pairs in UTM 34S on unusual grids about the nadir photo's centre."""
    tmp = tmp_path_factory.mktemp("grids")
    cx, cy = 331500.0, 6228500.0
    out: dict[str, tuple[Path, Path]] = {}
    # Rotated 20 deg and sheared (15, 5 deg): 2.2 km and 2 km squares, inside the sample.
    for tag, m, half in (
        ("rotated", Affine.rotation(20.0), 1100.0),
        ("sheared", Affine.shear(15.0, 5.0), 1000.0),
    ):
        pair = []
        for name, res in (("ortho", 1.0), ("dem", 5.0)):
            n = int(2 * half / res)
            tr = Affine.translation(cx, cy) * m * Affine.translation(-half, half)
            tr = tr * Affine.scale(res, -res)
            pair.append(
                _resample(SAMPLE / f"{name}.tif", tmp / f"{name}_{tag}.tif", UTM34S, tr, n, n)
            )
        out[tag] = (pair[0], pair[1])
    # Bottom-up (positive y pixel size) and mirrored (negative x pixel size): the same cells.
    for tag in ("bottom-up", "mirrored"):
        pair = []
        for name in ("ortho", "dem"):
            a, prof = _profile(SAMPLE / f"{name}.tif")
            t, h, w = prof["transform"], prof["height"], prof["width"]
            if tag == "bottom-up":
                a, tr = a[:, ::-1, :], Affine(t.a, 0.0, t.c, 0.0, -t.e, t.f + t.e * h)
            else:
                a, tr = a[:, :, ::-1], Affine(-t.a, 0.0, t.c + t.a * w, 0.0, t.e, t.f)
            pair.append(_write(tmp / f"{name}_{tag}.tif", a, prof, transform=tr))
        out[tag] = (pair[0], pair[1])
    return out


@pytest.mark.parametrize(
    ("tag", "which"),
    [
        ("rotated", "ortho"),
        ("rotated", "dem"),
        ("rotated", "both"),
        ("sheared", "both"),
        ("bottom-up", "ortho"),
        ("bottom-up", "dem"),
        ("mirrored", "both"),
    ],
)
def test_unusual_grids_solve(
    grids: dict[str, tuple[Path, Path]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    tag: str,
    which: str,
) -> None:
    """Rotated and sheared geotransforms, bottom-up rows and mirrored columns, for the ortho,
    the DEM or both, solve as the sample does."""
    o, d = grids[tag]
    kw = (
        {"ortho": o}
        if which == "ortho"
        else {"dem": d}
        if which == "dem"
        else {"ortho": o, "dem": d}
    )
    _check(_solve(capsys, tmp_path, **kw))


# -- 3, 5: GCP-only, RPC-only, no CRS, pixel coordinates -------------------------------------


def test_rasters_without_a_map_grid_or_crs_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An ortho (or DEM) georeferenced only by GCPs or RPCs, one with no CRS and one with its
    pixel grid as its geotransform: one error line naming the file and the way out."""
    from rasterio.control import GroundControlPoint
    from rasterio.rpc import RPC

    a, prof = _profile(SAMPLE / "ortho.tif")
    t = prof.pop("transform")
    prof.pop("crs")
    small = a[:, 1000:1600, 1000:1600]  # enough for a header check
    sp = dict(prof, width=600, height=600)
    gcps = [
        GroundControlPoint(r, c, *(t * (1000 + c, 1000 + r))) for r in (0, 600) for c in (0, 600)
    ]
    rpc = RPC(
        height_off=300,
        height_scale=200,
        lat_off=-34.07,
        lat_scale=0.01,
        long_off=19.17,
        long_scale=0.01,
        line_off=300,
        line_scale=300,
        samp_off=300,
        samp_scale=300,
        line_num_coeff=[0, 0, -1] + [0] * 17,
        line_den_coeff=[1] + [0] * 19,
        samp_num_coeff=[0, 1] + [0] * 18,
        samp_den_coeff=[1] + [0] * 19,
    )
    cases: dict[str, tuple[str, list[str]]] = {}
    for tag, kind in (("gcps", "ortho"), ("rpcs", "ortho"), ("gcps-dem", "dem")):
        p = tmp_path / f"{tag}.tif"
        data = small if kind == "ortho" else _profile(SAMPLE / "dem.tif")[0][:, :200, :200]
        pp = sp if kind == "ortho" else dict(_profile(SAMPLE / "dem.tif")[1], width=200, height=200)
        pp = {k: v for k, v in pp.items() if k not in ("crs", "transform")}
        with rasterio.open(p, "w", **pp) as ds:
            ds.write(data)
            if tag.startswith("gcps"):
                ds.gcps = (gcps, rasterio.crs.CRS.from_epsg(32734))
            else:
                ds.rpcs = rpc
        what = "4 ground control points only" if tag.startswith("gcps") else "RPCs only"
        how = "gdalwarp -t_srs EPSG:... " + ("-rpc " if tag == "rpcs" else "") + "in.tif out.tif"
        cases[tag] = (kind, [f"{p}: the GeoTIFF is georeferenced by {what}", how])
    p = _write(tmp_path / "nocrs.tif", a, prof, transform=t)
    cases["nocrs"] = (
        "ortho",
        [f"{p}: the GeoTIFF has no coordinate reference system", "gdal_edit -a_srs EPSG:"],
    )
    d, dprof = _profile(SAMPLE / "dem.tif")
    p = _write(tmp_path / "nocrs-dem.tif", d, {**dprof, "crs": None})
    cases["nocrs-dem"] = ("dem", [f"{p}: the GeoTIFF has no coordinate reference system"])
    # The pixel grid as the geotransform (x 0..3000, y 0..3000 "metres") under a real CRS.
    p = _write(tmp_path / "pixels.tif", a, prof, crs=UTM34S, transform=Affine(1, 0, 0, 0, -1, 3000))
    cases["pixels"] = (
        "ortho",
        [str(p), "do not overlap", "x 0.0..3000.0, y 0.0..3000.0", "pixel coordinates"],
    )
    for tag, (kind, want) in cases.items():
        line = solve_error(*run_solve(capsys, **{kind: tmp_path / f"{tag}.tif"})[::2])
        for w in want:
            assert w in line, (tag, w, line)


# -- 4: a PixelIsPoint DEM -------------------------------------------------------------------


def test_pixel_is_point_dem_keeps_its_heights_at_the_cell_centres(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An SRTM-style DEM with AREA_OR_POINT=Point: its GeoTIFF tiepoint is the top-left cell's
    centre (read here with tifffile, not GDAL); georeg's heights at the positions that
    tiepoint gives the cells are the cells' values, and the solve is the sample's."""
    tifffile = pytest.importorskip("tifffile")
    from pyproj import CRS as _CRS

    from georeg.geo.scene import open_heights

    z, prof = _profile(SAMPLE / "dem.tif")
    p = tmp_path / "dem_point.tif"
    with rasterio.open(p, "w", **prof) as ds:
        ds.update_tags(AREA_OR_POINT="Point")
        ds.write(z)
    with tifffile.TiffFile(p) as tf:
        page = tf.pages[0]
        tie = page.tags["ModelTiepointTag"].value
        scale = page.tags["ModelPixelScaleTag"].value
        assert page.geotiff_tags["GTRasterTypeGeoKey"] == 2  # RasterPixelIsPoint
    assert tie[:2] == (0.0, 0.0)
    # Cell (r, c) is at the tiepoint + (c, -r) cells: no half-pixel offset for a point grid.
    rows, cols = np.array([10, 200, 371, 555]), np.array([17, 300, 222, 480])
    x, y = tie[3] + cols * scale[0], tie[4] - rows * scale[1]
    hg = open_heights(
        p, _CRS.from_epsg(32734), (x.min() - 50, y.min() - 50, x.max() + 50, y.max() + 50)
    )
    got, ok = hg.sample(x, y)
    assert ok.all()
    np.testing.assert_allclose(got, z[0, rows, cols], atol=1e-3)
    _check(_solve(capsys, tmp_path, dem=p))


# -- 6: strongly convergent and polar CRSs ---------------------------------------------------


def _tm13_true_scale() -> str:
    """A transverse Mercator on 13 E, 6.2 deg west of the scene, with its scale factor chosen so
    that it is true to scale at the scene (georeg then solves in it; convergence -3.5 deg)."""
    lon, lat = _lonlat(UTM34S, *TRUTH.center[:2])
    base = "+proj=tmerc +lat_0=0 +lon_0=13 +x_0=500000 +y_0=10000000 +ellps=WGS84 +units=m"
    k = float(Proj(CRS(base + " +k=1")).get_factors(lon, lat).meridional_scale)
    return f"{base} +k={1.0 / k:.9f} +no_defs"


CONVERGENT = {
    "tm-6deg-off": "+proj=tmerc +lat_0=0 +lon_0=13 +k=1 +x_0=500000 +y_0=10000000 "
    "+ellps=WGS84 +units=m +no_defs",
    "tm-6deg-off-true-scale": _tm13_true_scale(),
    "polar-stereographic": "EPSG:3031",
}


@pytest.fixture(scope="module")
def convergent(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path, Path]]:
    tmp = tmp_path_factory.mktemp("convergent")
    out = {}
    for tag, crs in CONVERGENT.items():
        files = [
            _resample(
                SAMPLE / f"{n}.tif",
                tmp / f"{n}_{tag}.tif",
                crs,
                *_grid_in(SAMPLE / f"{n}.tif", crs),
            )
            for n in ("ortho", "dem")
        ]
        out[tag] = (files[0], files[1], tmp)
    return out


@pytest.mark.parametrize(
    ("tag", "photo"),
    [
        *((t, "nadir") for t in CONVERGENT),
        ("polar-stereographic", "oblique30"),
        ("tm-6deg-off-true-scale", "oblique45"),
    ],
)
def test_convergent_crs_heading_grid_and_true(
    convergent: dict[str, tuple[Path, Path, Path]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    tag: str,
    photo: str,
) -> None:
    """Ortho, DEM and prior in a CRS whose grid north is 3.5 deg (transverse Mercator 6 deg
    off) or 19 deg (Antarctic polar stereographic) from true north: RESULT's grid heading is
    the truth's in that CRS and its true heading the truth's (convergences by pyproj); the
    oblique photos' pitch (30, 45 deg) and roll stay theirs, not mixed by the rotation."""
    assert abs(_convergence(CONVERGENT[tag], *TRUTH.center[:2])) > 3.0  # the premise
    o, d, tmp = convergent[tag]
    a = _approx_in(tmp_path, CONVERGENT[tag], photo=photo)
    r = _solve(capsys, tmp_path, SAMPLE / f"{photo}.jpg", a, ortho=o, dem=d)
    crs = CRS.from_user_input(CONVERGENT[tag])
    assert CRS.from_user_input(r["crs"]["wkt"]).equals(crs)
    # True to scale, the transverse Mercator is the working frame (convergence in the solve);
    # the others are not (scale 1.004 and 1.9): the solve runs in UTM and is transferred.
    assert CRS.from_user_input(r["working_crs"]["wkt"]).equals(crs) == tag.endswith("scale")
    _check(r, photo=photo)


# -- 7: US survey and international feet -----------------------------------------------------


@pytest.mark.parametrize(
    ("unit", "band_unit", "vertical", "foot"),
    [("us-ft", "US survey foot", 6360, US_SURVEY_FOOT_M), ("ft", "foot", 8228, FOOT_M)],
    ids=["us-survey-feet", "international-feet"],
)
def test_feet_crs_ortho_dem_and_prior(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    unit: str,
    band_unit: str,
    vertical: int,
    foot: float,
) -> None:
    """Ortho, DEM (heights in feet, declared by the band unit) and prior in a transverse
    Mercator in feet centred on the scene: RESULT is in the UTM zone (the ortho's CRS is not in
    metres, docs/conventions.md); with ``--crs`` that CRS plus a vertical in the same feet,
    x, y and z are the truth in feet and the std stay metres (covariance_frame)."""
    crs = (
        "+proj=tmerc +lat_0=-34 +lon_0=19.2 +k=1 +x_0=100000 +y_0=50000 +ellps=WGS84 "
        f"+units={unit} +no_defs"
    )
    o = _resample(
        SAMPLE / "ortho.tif", tmp_path / "ortho.tif", crs, *_grid_in(SAMPLE / "ortho.tif", crs)
    )
    d = _resample(SAMPLE / "dem.tif", tmp_path / "dem.tif", crs, *_grid_in(SAMPLE / "dem.tif", crs))
    with rasterio.open(d, "r+") as ds:
        z = ds.read(1)
        z[z != -9999] /= np.float32(foot)
        ds.write(z, 1)
        ds.set_band_unit(1, band_unit)
    a = _approx_in(tmp_path, crs)
    r = _solve(capsys, tmp_path, ortho=o, dem=d, approx=a)
    assert r["crs"]["epsg"] == 32734
    _check(r)
    comp = CRS.from_json_dict(
        {
            "type": "CompoundCRS",
            "name": f"tmerc {unit} + height {unit}",
            "components": [CRS(crs).to_json_dict(), CRS.from_epsg(vertical).to_json_dict()],
        }
    )
    r = _solve(capsys, tmp_path, ortho=o, dem=d, approx=a, extra=("--crs", comp.to_wkt()))
    assert r["covariance_frame"] == "working_crs" and r["covariance_units"][:3] == ["m"] * 3
    _check(r, z_unit_m=foot, xy_unit_m=foot)


# -- 8: prior in geographic 3D; ortho and DEM in two other CRSs ------------------------------


def test_prior_in_geographic_3d(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The prior in EPSG:4979 (longitude, latitude, ellipsoidal height; the sample has no
    vertical datum, so its heights are the same numbers), ortho and DEM in UTM."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    lon, lat = _lonlat(UTM34S, a["x"], a["y"])
    a.update(
        crs="EPSG:4979", x=lon, y=lat, heading=a["heading"] + _convergence(UTM34S, a["x"], a["y"])
    )
    p = tmp_path / "approx.json"
    p.write_text(json.dumps(a))
    _check(_solve(capsys, tmp_path, approx=p))


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("mixed")
    o35 = _resample(
        SAMPLE / "ortho.tif",
        tmp / "ortho_32735.tif",
        "EPSG:32735",
        *_grid_in(SAMPLE / "ortho.tif", "EPSG:32735"),
    )
    d4326 = _resample(
        SAMPLE / "dem.tif",
        tmp / "dem_4326.tif",
        "EPSG:4326",
        *_grid_in(SAMPLE / "dem.tif", "EPSG:4326"),
    )
    # Cape / UTM 34S: the Cape datum is ~300 m off WGS 84 here (pyproj's Helmert shift).
    cape = _resample(
        SAMPLE / "ortho.tif",
        tmp / "ortho_cape.tif",
        "EPSG:22234",
        *_grid_in(SAMPLE / "ortho.tif", "EPSG:22234"),
    )
    return {"ortho-32735": o35, "dem-4326": d4326, "ortho-cape": cape}


def test_ortho_and_dem_in_two_other_crs(
    mixed: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The ortho in the neighbouring UTM zone (35S, 7.8 deg from its meridian) and the DEM in
    EPSG:4326, the prior in 34S: RESULT is in the ortho's CRS and is the truth there."""
    r = _solve(capsys, tmp_path, ortho=mixed["ortho-32735"], dem=mixed["dem-4326"])
    assert r["crs"]["epsg"] == 32735
    _check(r)


def test_ortho_on_another_datum(
    mixed: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The ortho in Cape / UTM 34S (EPSG:22234), DEM and prior in WGS 84 / UTM 34S: the ~300 m
    datum shift is applied (pyproj's), not taken as the prior's error."""
    x, y = Transformer.from_crs(32734, 22234, always_xy=True).transform(*TRUTH.center[:2])
    assert math.hypot(x - TRUTH.center[0], y - TRUTH.center[1]) > 200.0  # the premise
    r = _solve(capsys, tmp_path, ortho=mixed["ortho-cape"])
    assert r["crs"]["epsg"] == 22234
    _check(r)


# -- 9: a UTM zone boundary; high latitude, western hemisphere, DEM in degrees ---------------

#: The sample moved to 18.004 E, 34.07 S (the 33S/34S boundary is 18 E), on a transverse
#: Mercator like UTM's (k 0.9996) on 19.83 E: its numbers are the sample's.
ZONE_EDGE = (
    "+proj=tmerc +lat_0=0 +lon_0=19.83 +k=0.9996 +x_0=500000 +y_0=10000000 +datum=WGS84 "
    "+units=m +no_defs"
)
#: The sample moved to 127.4 W, 69.9 N on a transverse Mercator on 123 W (k 0.9996).
ARCTIC = (
    "+proj=tmerc +lat_0=70 +lon_0=-123 +k=0.9996 +x_0=500000 +y_0=6228500 +datum=WGS84 "
    "+units=m +no_defs"
)


@pytest.fixture(scope="module")
def moved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("moved")
    out: dict[str, Path] = {}
    for tag, crs in (("edge", ZONE_EDGE), ("arctic", ARCTIC)):
        for n in ("ortho", "dem"):
            out[f"{n}-{tag}"] = _relabel(SAMPLE / f"{n}.tif", tmp / f"{n}_{tag}.tif", crs)
    e = ZONE_EDGE
    out["ortho-edge-33"] = _resample(
        out["ortho-edge"],
        tmp / "ortho_edge_33.tif",
        "EPSG:32733",
        *_grid_in(out["ortho-edge"], "EPSG:32733", src_crs=e),
    )
    out["dem-edge-34"] = _resample(
        out["dem-edge"],
        tmp / "dem_edge_34.tif",
        "EPSG:32734",
        *_grid_in(out["dem-edge"], "EPSG:32734", src_crs=e),
    )
    # Degree cells of about 5 m (DEM) and 1 m (ortho) each way: 2.9 times as many degrees
    # across as up at 70 N.
    lon, lat = _lonlat(ARCTIC, *TRUTH.center[:2])
    per_m = (1.0 / (111320.0 * math.cos(math.radians(lat))), 1.0 / 111650.0)
    for n, cell in (("dem", 5.0), ("ortho", 1.0)):
        src = out[f"{n}-arctic"]
        g = _grid_in(src, "EPSG:4326", res=(cell * per_m[0], cell * per_m[1]))
        out[f"{n}-arctic-4326"] = _resample(src, tmp / f"{n}_arctic_4326.tif", "EPSG:4326", *g)
    return out


def _prior_moved(tmp: Path, frame: str, crs: Any = None) -> Path:
    """The sample's prior moved with the sample to ``frame`` (the same numbers), given in
    ``crs`` (default ``frame``)."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    a["crs"] = frame
    p = tmp / "approx_frame.json"
    p.write_text(json.dumps(a))
    if crs is None:
        return p
    return _approx_in(tmp, crs, frame=CRS(frame))


def test_scene_on_a_utm_zone_boundary(
    moved: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A scene on 18 E: the ortho in UTM 33S (at its zone's east edge), the DEM and prior in
    34S (at its west edge)."""
    lon, _ = _lonlat(ZONE_EDGE, *TRUTH.center[:2])
    assert abs(lon - 18.0) < 0.01  # the premise
    r = _solve(
        capsys,
        tmp_path,
        ortho=moved["ortho-edge-33"],
        dem=moved["dem-edge-34"],
        approx=_prior_moved(tmp_path, ZONE_EDGE, "EPSG:32734"),
    )
    assert r["crs"]["epsg"] == 32733
    _check(r, frame=CRS(ZONE_EDGE))


@pytest.mark.parametrize("which", ["dem", "ortho"])
def test_arctic_western_hemisphere_rasters_in_degrees(
    moved: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], which: str
) -> None:
    """The scene at 127 W, 70 N (negative longitudes, convergence -4 deg) with the DEM, or the
    ortho, in EPSG:4326 with cells 2.9 times as many degrees wide as high."""
    o = moved["ortho-arctic-4326"] if which == "ortho" else moved["ortho-arctic"]
    d = moved["dem-arctic-4326"] if which == "dem" else moved["dem-arctic"]
    r = _solve(
        capsys,
        tmp_path,
        ortho=o,
        dem=d,
        approx=_prior_moved(tmp_path, ARCTIC),
        extra=("--crs", ARCTIC),
    )
    _check(r, frame=CRS(ARCTIC))


# -- a CRS tag naming another zone or hemisphere --------------------------------------------


def test_numbers_of_one_crs_under_another_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample's numbers with the CRS of the other hemisphere (UTM 34N) or the next zone
    (35S): on the prior, the error said only "lies outside the raster ... check the approximate
    pose and its CRS"; on the DEM, only "do not overlap". Both now say the numbers are on the
    other file in its own CRS."""
    for crs in ("EPSG:32634", "EPSG:32735"):
        a = json.loads((SAMPLE / "nadir.approx.json").read_text())
        a["crs"] = crs
        p = tmp_path / "approx.json"
        p.write_text(json.dumps(a))
        line = solve_error(*run_solve(capsys, approx=p)[::2])
        name = CRS.from_user_input(crs).name
        assert (
            "x=331460.9, y=6228459.24 is on the raster in its own CRS (WGS 84 / UTM zone 34S)"
            in line
        )
        assert f"is the CRS of the approximate pose ({name}) wrong?" in line
    dem = _relabel(SAMPLE / "dem.tif", tmp_path / "dem_34n.tif", "EPSG:32634")
    line = solve_error(*run_solve(capsys, dem=dem)[::2])
    assert f"{dem} do not overlap" in line
    assert (
        "their numbers overlap in their own CRSs (the ortho's WGS 84 / UTM zone 34S, the DEM's "
        "WGS 84 / UTM zone 34N): one of the two CRS tags is likely wrong" in line
    )


# -- the antimeridian: a geographic raster over 180 degrees ----------------------------------

#: The sample moved to 180 E, 17 S (Fiji) on a transverse Mercator on 180 (k 0.9996).
FIJI = (
    "+proj=tmerc +lat_0=-17 +lon_0=180 +k=0.9996 +x_0=331500 +y_0=6228500 +datum=WGS84 "
    "+units=m +no_defs"
)


@pytest.fixture(scope="module")
def antimeridian(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The moved sample, and its DEM and ortho in EPSG:4326 on grids over 180 degrees, as
    179.986..180.014 (longitudes past 180, as gdalwarp writes them there) and as
    -180.014..-179.986; cells of about 5 m and 1 m (GDAL's default grid has no width here)."""
    tmp = tmp_path_factory.mktemp("antimeridian")
    out = {n: _relabel(SAMPLE / f"{n}.tif", tmp / f"{n}_fiji.tif", FIJI) for n in ("ortho", "dem")}
    lon, lat = _lonlat(FIJI, *TRUTH.center[:2])
    assert abs(abs(lon) - 180.0) < 1e-6  # the premise
    per_m = (1.0 / (111320.0 * math.cos(math.radians(lat))), 1.0 / 110700.0)
    for n, cell, east in (("dem", 5.0, 180.0), ("dem", 5.0, -180.0), ("ortho", 1.0, 180.0)):
        k = int(3000 / cell)
        tr = Affine(
            cell * per_m[0],
            0.0,
            east - 1500.0 * per_m[0],
            0.0,
            -cell * per_m[1],
            lat + 1500.0 * per_m[1],
        )
        out[f"{n}-{east:+.0f}"] = _resample(
            out[n], tmp / f"{n}_{east:+.0f}.tif", "EPSG:4326", tr, k, k
        )
    return out


@pytest.mark.parametrize("case", ["dem-+180", "dem--180", "ortho-+180"])
def test_geographic_raster_over_the_antimeridian(
    antimeridian: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    """A scene on 180 degrees with the DEM or the ortho in EPSG:4326: pyproj gives -179.99
    for 180.01, which the grid fit took 360 degrees off the raster ("the map ... is not
    smooth over the region (error 3.7e+06 px); the region is too large for its projection"),
    and the ortho's landmark region fell off it ("no part of the photo matched")."""
    kind = case.split("-")[0]
    o = antimeridian[case] if kind == "ortho" else antimeridian["ortho"]
    d = antimeridian[case] if kind == "dem" else antimeridian["dem"]
    r = _solve(
        capsys, tmp_path, ortho=o, dem=d, approx=_prior_moved(tmp_path, FIJI), extra=("--crs", FIJI)
    )
    _check(r, frame=CRS(FIJI))


# -- a prior in geocentric (ECEF) coordinates -------------------------------------------------


def test_prior_in_geocentric_coordinates_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The prior as GNSS ECEF X, Y, Z (EPSG:4978, named just "WGS 84"): refused, as before,
    and now saying it is geocentric and what to give; --approx-crs the same."""
    a = json.loads((SAMPLE / "nadir.approx.json").read_text())
    t = Transformer.from_crs(UTM34S.to_3d(), 4978, always_xy=True)
    a["x"], a["y"], a["z"] = t.transform(a["x"], a["y"], a["z"])
    a["crs"] = "EPSG:4978"
    p = tmp_path / "approx.json"
    p.write_text(json.dumps(a))
    line = solve_error(*run_solve(capsys, approx=p)[::2])
    assert f"{p}: field 'crs': 'WGS 84' has no horizontal coordinates" in line
    assert "it is geocentric (Earth-centred X, Y, Z)" in line and "EPSG:4979" in line
    line = solve_error(*run_solve(capsys, extra=("--approx-crs", "EPSG:4978"))[::2])
    assert "--approx-crs: 'WGS 84' (EPSG:4978) has no horizontal coordinates" in line
    assert "it is geocentric" in line


# -- SRTM .hgt tiles (a point grid) ----------------------------------------------------------


def test_srtm_hgt_tile_is_read_on_its_point_grid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 3-arc-second SRTM tile, S35E019.hgt (1201 x 1201 big-endian int16, no header; its
    cells are points on whole multiples of 3" from the tile's corner, SRTM's definition), and
    the same zipped, as NASA delivers it: refused before ("GDAL driver SRTMHGT"). Heights
    at the points the SRTM definition gives the cells are the cells' values, and the solve
    holds within 3 reported std (the 92 m cells are far coarser than the sample's 5 m)."""
    import zipfile

    from georeg.geo.scene import open_heights

    n = 1201
    rr, cc = np.mgrid[0:n, 0:n]
    lon, lat = 19.0 + cc / 1200.0, -34.0 - rr / 1200.0
    x, y = Transformer.from_crs(4326, 32734, always_xy=True).transform(lon, lat)
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        z, inv = ds.read(1), ~ds.transform
    col = (inv.a * x + inv.b * y + inv.c - 0.5).astype(np.float32)
    row = (inv.d * x + inv.e * y + inv.f - 0.5).astype(np.float32)
    v = cv2.remap(z, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=300)
    hgt = np.round(v).astype(">i2")
    p = tmp_path / "S35E019.hgt"
    hgt.tofile(p)
    zp = tmp_path / "S35E019.SRTMGL3.hgt.zip"
    with zipfile.ZipFile(zp, "w") as zf:
        zf.write(p, "S35E019.hgt")
    rs, cs = np.array([80, 85, 90, 84]), np.array([200, 205, 210, 199])  # on the sample
    px, py = x[rs, cs], y[rs, cs]
    for dem in (p, zp):
        b = (px.min() - 200, py.min() - 200, px.max() + 200, py.max() + 200)
        got, ok = open_heights(dem, UTM34S, b).sample(px, py)
        assert ok.all()
        np.testing.assert_allclose(got, hgt[rs, cs], atol=1e-3)
    r = _solve(capsys, tmp_path, dem=zp)
    st = r["std"]
    for k, want in zip("xyz", TRUTH.center, strict=True):
        assert abs(r["center"][k] - want) <= 3.0 * st[k], (k, r["center"][k], want, st[k])


# -- 8 km from the South Pole ---------------------------------------------------------------

#: The sample moved to 8 km from the South Pole (89.93 S, 30 E) on a polar stereographic true
#: to scale at the pole (k 1): grid north is 30 deg from true north there and turns by 20 deg
#: across the scene.
POLE = (
    "+proj=stere +lat_0=-90 +lat_ts=-90 +k=1 +x_0=327500 +y_0=6221572 +datum=WGS84 +units=m "
    "+no_defs"
)


def test_near_the_pole(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Ortho, DEM and prior in the polar stereographic solve (grid heading and true heading,
    30 deg apart, both the truth's); the DEM in EPSG:4326 (longitude spans 21 deg over the
    scene) is refused saying why and to warp it to a polar stereographic CRS, not that "the
    region is too large for its projection"."""
    o = _relabel(SAMPLE / "ortho.tif", tmp_path / "ortho_pole.tif", POLE)
    d = _relabel(SAMPLE / "dem.tif", tmp_path / "dem_pole.tif", POLE)
    lon, lat = _lonlat(POLE, *TRUTH.center[:2])
    assert lat < -89.9 and abs(_convergence(POLE, *TRUTH.center[:2], POLE) + 30.0) < 0.01
    a = _prior_moved(tmp_path, POLE)
    _check(_solve(capsys, tmp_path, ortho=o, dem=d, approx=a), frame=CRS(POLE))
    # Cells of about 5 m each way: 0.037 deg of longitude, 4.5e-5 deg of latitude.
    dlat = 5.0 / 111700.0
    dlon = dlat / math.cos(math.radians(lat))
    tr = Affine(dlon, 0.0, lon - 400 * dlon, 0.0, -dlat, lat + 330 * dlat)
    d4 = _resample(d, tmp_path / "dem_pole_4326.tif", "EPSG:4326", tr, 800, 660)
    line = solve_error(*run_solve(capsys, approx=a, ortho=o, dem=d4)[::2])
    assert f"{d4}: the map from the working frame" in line
    assert "longitude/latitude cells at latitude -89.93 bend too fast" in line
    assert "gdalwarp -t_srs EPSG:3031" in line
