"""Landmark selection on synthetic orthos and landmark file reading."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from affine import Affine
from pyproj import CRS

from georeg.errors import InputError
from georeg.features.landmarks import (
    Landmark,
    fill_heights,
    landmarks_crs,
    read_landmarks,
    select_landmarks,
)
from georeg.geo.raster import Raster

X0, Y0 = 300000.0, 5000000.0
CRS_UTM = CRS.from_epsg(32633)


def texture(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.zeros((h, w), np.float32)
    for s in (1.5, 4.0, 12.0):
        b = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), s)
        out += b / b.std()
    return out * 30 + 128


def tilted_dem(res: float = 10.0, n: int = 130) -> Raster:
    T = Affine(res, 0, X0 - 2 * res, 0, -res, Y0 + 2 * res)
    rows, cols = np.mgrid[0:n, 0:n].astype(float)
    x = T.c + res * (cols + 0.5)
    y = T.f - res * (rows + 0.5)
    return Raster(dem_height(x, y).astype(np.float32), np.ones((n, n), bool), T, CRS_UTM)


def dem_height(x, y):
    return 400.0 + 0.03 * (x - X0) - 0.01 * (y - Y0)


@pytest.fixture(scope="module")
def scene():
    """1200 x 1200 ortho (1 m) in 3 x 3 blocks of 400 px: some flat, periodic or nodata."""
    data = texture(1200, 1200, 0)
    valid = np.ones(data.shape, bool)
    data[0:400, 0:400] = 90.0  # flat (a lake)
    yy, xx = np.mgrid[0:400, 800:1200]
    data[0:400, 800:1200] = 128 + 40 * np.sin(2 * np.pi * xx / 10) * np.sin(2 * np.pi * yy / 10)
    valid[800:1200, 0:400] = False  # nodata
    data[800:1200, 0:400] = 0.0
    ortho = Raster(data, valid, Affine(1.0, 0, X0, 0, -1.0, Y0), CRS_UTM)
    dem = tilted_dem()
    # A DEM hole under one textured block.
    r, c = dem.map_to_pixel(X0 + 1000.0, Y0 - 1000.0)
    dem.valid[int(r) - 8 : int(r) + 9, int(c) - 8 : int(c) + 9] = False  # +- 80 m
    return ortho, dem


def _block(ortho: Raster, lm: Landmark) -> tuple[int, int]:
    r, c = ortho.map_to_pixel(lm.x, lm.y)
    return int(r // 400), int(c // 400)


def test_selection_avoids_bad_areas_and_spreads(scene):
    ortho, dem = scene
    lms = select_landmarks(ortho, dem, 40, chip_px=48, search_radius_px=24)
    assert len(lms) == 40
    blocks = [_block(ortho, lm) for lm in lms]
    assert not {(0, 0), (0, 2), (2, 0)} & set(blocks)  # flat, periodic, nodata
    # Chips are entirely on valid ortho and away from the DEM hole.
    for lm in lms:
        r, c = ortho.map_to_pixel(lm.x, lm.y)
        r, c = int(round(float(r))), int(round(float(c)))
        assert ortho.valid[r - 24 : r + 25, c - 24 : c + 25].all()
        # DEM samples within ~90 m (Chebyshev) of the hole centre are invalid; the chip's
        # corners reach 24 m out.
        assert max(abs(lm.x - (X0 + 1000)), abs(lm.y - (Y0 - 1000))) > 90 - 24 - 5
    # Spread: all six usable blocks get landmarks, no two closer than a chip.
    counts = {b: blocks.count(b) for b in set(blocks)}
    assert set(counts) == {(0, 1), (1, 0), (1, 1), (1, 2), (2, 1), (2, 2)}
    assert min(counts.values()) >= 3
    xy = np.array([[lm.x, lm.y] for lm in lms])
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    d[np.diag_indices(len(lms))] = np.inf
    assert d.min() >= 48 - 1e-9
    # Heights from the DEM (a plane, so bilinear interpolation is exact).
    z = np.array([lm.z for lm in lms])
    assert np.allclose(z, dem_height(xy[:, 0], xy[:, 1]), atol=1e-3)
    assert all(lm.distinctiveness >= 0.25 and lm.source == "auto" for lm in lms)
    assert len({lm.id for lm in lms}) == len(lms)


def test_selection_respects_region_and_is_deterministic(scene):
    ortho, dem = scene
    region = (X0 + 420.0, Y0 - 780.0, X0 + 780.0, Y0 - 420.0)  # the centre block
    a = select_landmarks(ortho, dem, 12, region=region, chip_px=32, seed=4)
    b = select_landmarks(ortho, dem, 12, region=region, chip_px=32, seed=4)
    assert a == b and len(a) == 12
    for lm in a:
        assert region[0] <= lm.x <= region[2] and region[1] <= lm.y <= region[3]
    poly = np.array([[X0 + 420, Y0 - 420], [X0 + 780, Y0 - 420], [X0 + 420, Y0 - 780]])
    tri = select_landmarks(ortho, dem, 6, region=poly, chip_px=32)
    # Inside the triangle: below the line from (420, -420) to (420, -780) side... x + |y| <= c.
    for lm in tri:
        assert (lm.x - X0) + (Y0 - lm.y) <= 1200 + 1.0
    with pytest.raises(InputError, match="region"):
        select_landmarks(ortho, dem, 5, region=(1, 2, 0, 3))


@pytest.mark.parametrize("chip_px", [32, 160])  # 160: a reduced grid (factor 3)
def test_selection_in_a_region_is_the_same_on_the_window_cut_to_it(scene, monkeypatch, chip_px):
    # The ortho is cut to the region (plus margins) before the filters run; the landmarks
    # must be those of the whole window. The region is off the grid's bins on purpose.
    import georeg.features.landmarks as lmod

    ortho, dem = scene
    region = np.array(
        [[X0 + 433.0, Y0 - 411.0], [X0 + 797.0, Y0 - 470.0], [X0 + 611.0, Y0 - 793.0]]
    )
    f = lmod._reduction(ortho.shape, chip_px)
    assert lmod._cropped(ortho, region, f, chip_px, 32).data.size < 0.7 * ortho.data.size  # a cut
    cut = select_landmarks(ortho, dem, 25, region=region, chip_px=chip_px, seed=2)
    monkeypatch.setattr(lmod, "_cropped", lambda o, *a: o)
    whole = select_landmarks(ortho, dem, 25, region=region, chip_px=chip_px, seed=2)
    assert cut == whole and len(cut) > 0


def test_selection_on_featureless_ortho_returns_nothing():
    ortho = Raster(
        np.full((300, 300), 50.0, np.float32),
        np.ones((300, 300), bool),
        Affine(1.0, 0, X0, 0, -1.0, Y0),
        CRS_UTM,
    )
    assert select_landmarks(ortho, tilted_dem(), 10, min_strength=1e-3) == []


def test_read_csv_and_geojson(tmp_path):
    p = tmp_path / "gcp.csv"
    p.write_text(
        "ID, X ,y,z,comment\n# a comment\nA,300010.5,4999990,412.5,church\nB,300020,4999980,,\n"
    )
    lms = read_landmarks(p)
    assert [lm.id for lm in lms] == ["A", "B"]
    assert (lms[0].x, lms[0].y, lms[0].z) == (300010.5, 4999990.0, 412.5)
    assert math.isnan(lms[1].z)
    assert lms[1].source == "gcp.csv:4"

    g = tmp_path / "gcp.geojson"
    fc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "id": "p1",
                "geometry": {"type": "Point", "coordinates": [1, 2, 3]},
            },
            {
                "type": "Feature",
                "properties": {"id": 7, "z": 9.5},
                "geometry": {"type": "Point", "coordinates": [4, 5]},
            },
            {
                "type": "Feature",
                "properties": {"id": "q"},
                "geometry": {"type": "Point", "coordinates": [6, 7]},
            },
        ],
    }
    g.write_text(json.dumps(fc))
    lms = read_landmarks(g)
    assert [(lm.id, lm.x, lm.y) for lm in lms] == [("p1", 1, 2), ("7", 4, 5), ("q", 6, 7)]
    assert lms[0].z == 3 and lms[1].z == 9.5 and math.isnan(lms[2].z)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("name,x,y\nA,1,2\n", "line 1"),
        ("id,x,y\nA,1,2\nB,oops,3\n", "line 3.*x is not a number"),
        ("id,x,y,z\nA,1,2,3\nB,1\n", "line 3"),
        ("id,x,y\nA,1,2\nA,3,4\n", "duplicate landmark id 'A'"),
        ("id,x,y\nA,1,nan\n", "line 2.*not finite"),
        ("id,x,y\n", "no landmarks"),
    ],
)
def test_bad_csv_names_the_line(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_landmarks(p)
    assert "bad.csv" in str(e.value)


@pytest.mark.parametrize(
    ("features", "match"),
    [
        ([{"id": "a", "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}],
         "feature 0.*Point"),
        ([{"id": "a", "geometry": {"type": "Point", "coordinates": [0, 0]}},
          {"geometry": {"type": "Point", "coordinates": [0, 0]}}], "feature 1.*no id"),
        ([{"id": "a", "geometry": {"type": "Point", "coordinates": [0, "x"]}}],
         "feature 0.*y is not a number"),
        ([{"id": "a", "geometry": {"type": "Point", "coordinates": [0]}}], "feature 0"),
    ],
)  # fmt: skip
def test_bad_geojson_names_the_feature(tmp_path, features, match):
    p = tmp_path / "bad.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    with pytest.raises(InputError, match=match):
        read_landmarks(p)


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_landmarks(tmp_path / "missing.csv")
    p = tmp_path / "x.geojson"
    p.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_landmarks(p)
    p.write_text(json.dumps({"type": "Feature"}))
    with pytest.raises(InputError, match="FeatureCollection"):
        read_landmarks(p)


def test_landmarks_crs_of_a_file(tmp_path):
    """A CSV and a GeoJSON in map units are in the ortho's CRS; a GeoJSON of degrees under a
    projected ortho is RFC 7946's longitude, latitude; a GeoJSON's crs member wins."""
    utm = CRS.from_epsg(32734)
    csv_ = tmp_path / "g.csv"
    csv_.write_text("id,x,y\na,19.2,-34.1\n")
    assert landmarks_crs(csv_, read_landmarks(csv_), utm) is utm

    def geojson(name, xy, crs=None):
        doc = {"type": "FeatureCollection", "features": [
            {"type": "Feature", "id": "a", "geometry": {"type": "Point", "coordinates": xy}}
        ]}  # fmt: skip
        if crs is not None:
            doc["crs"] = {"type": "name", "properties": {"name": crs}}
        p = tmp_path / name
        p.write_text(json.dumps(doc))
        return landmarks_crs(p, read_landmarks(p), utm)

    assert geojson("m.geojson", [331500.0, 6228500.0]) is utm
    assert geojson("deg.geojson", [19.2, -34.1]).equals(CRS.from_user_input("OGC:CRS84"))
    assert geojson("deg.geojson", [19.2, -34.1], "EPSG:4326").to_epsg() == 4326
    assert geojson("c.geojson", [1e6, 2e6], "urn:ogc:def:crs:EPSG::3857").to_epsg() == 3857
    with pytest.raises(InputError, match="bad.geojson: the GeoJSON's crs 'EPSG:nope'"):
        geojson("bad.geojson", [1.0, 2.0], "EPSG:nope")


def test_fill_heights_from_dem():
    dem = tilted_dem()
    lms = [
        Landmark("given", X0 + 10, Y0 - 10, 5.0),
        Landmark("fill", X0 + 333.3, Y0 - 444.4),
        Landmark("outside", X0 - 5000, Y0),
    ]
    kept, dropped = fill_heights(lms, dem)
    assert [lm.id for lm in kept] == ["given", "fill"]
    assert kept[0].z == 5.0
    assert kept[1].z == pytest.approx(dem_height(X0 + 333.3, Y0 - 444.4), abs=1e-3)
    assert [(lm.id, "no DEM height" in why) for lm, why in dropped] == [("outside", True)]


def test_a_footprint_of_few_corners_is_filled_with_textured_chips(scene, monkeypatch):
    # A footprint a few chips wide (a photo much finer than the reference) has fewer corner
    # maxima than landmarks wanted; the strongest chips of the remaining bins top them up,
    # after the corners and a chip apart, so that most of the footprint is used.
    import georeg.features.landmarks as lmod

    ortho, dem = scene
    region = (X0 + 440.0, Y0 - 560.0, X0 + 560.0, Y0 - 440.0)  # 120 m, the textured centre
    chip = 16
    filled = select_landmarks(ortho, dem, 150, region=region, chip_px=chip, seed=1)
    peaks = lmod._corner_peaks
    monkeypatch.setattr(lmod, "_corner_peaks", lambda g, u, m, n: peaks(g, u, m, 0))
    corners = select_landmarks(ortho, dem, 150, region=region, chip_px=chip, seed=1)
    assert 0 < len(corners) < 150
    assert {(lm.x, lm.y) for lm in corners} <= {(lm.x, lm.y) for lm in filled}
    # Non-overlapping 16 m chips with centres in a 120 m square: at most (120 / 16 + 1)^2.
    assert len(filled) >= 0.4 * (120 / chip + 1) ** 2 and len(filled) > 1.5 * len(corners)
    xy = np.array([[lm.x, lm.y] for lm in filled])
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    d[np.diag_indices(len(filled))] = np.inf
    assert d.min() >= chip - 1e-9
    # A fill's chip shares no pixel with any other chip: a chip apart along x or y.
    fills = [i for i, lm in enumerate(filled) if (lm.x, lm.y) not in {(c.x, c.y) for c in corners}]
    cheb = np.abs(xy[:, None] - xy[None]).max(axis=2)
    cheb[np.diag_indices(len(filled))] = np.inf
    assert fills and cheb[fills].min() >= chip - 1e-9
    # The region's mask holds the pixels its edges touch: centres up to a pixel (1 m) out.
    assert (xy[:, 0] >= region[0] - 1).all() and (xy[:, 0] <= region[2] + 1).all()
    assert (xy[:, 1] >= region[1] - 1).all() and (xy[:, 1] <= region[3] + 1).all()
    assert all(lm.distinctiveness >= 0.25 for lm in filled)


@pytest.mark.parametrize("seed", range(6))
def test_strongest_per_bin_is_the_first_strongest_pixel_of_each_bin(seed):
    """Brute force: per bin (row-major), the strongest candidate, ties to the first in
    row-major order (quantised strengths make ties common, as on a plateau)."""
    from georeg.features.landmarks import _strongest_per_bin

    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(20, 120, 2))
    b = int(rng.integers(1, 13))
    nb = w // b + 1
    strength = np.round(rng.random((h, w)) * 4).astype(np.float32)
    pr, pc = np.nonzero(rng.random((h, w)) < rng.uniform(0.05, 0.9))
    want: dict[tuple[int, int], tuple[int, int]] = {}
    for r, c in zip(pr.tolist(), pc.tolist(), strict=True):  # row-major already
        key = (r // b, c // b)
        if key not in want or strength[r, c] > strength[want[key]]:
            want[key] = (r, c)
    got_r, got_c = _strongest_per_bin(pr, pc, strength, b, nb)
    expect = [want[k] for k in sorted(want)]
    assert list(zip(got_r.tolist(), got_c.tolist(), strict=True)) == expect
