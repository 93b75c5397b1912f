"""GridMap: working frame -> a raster's own pixels, checked against pyproj directly."""

import numpy as np
import pytest
from affine import Affine
from pyproj import CRS, Transformer

from georeg.errors import InputError
from georeg.geo.gridmap import GridMap
from georeg.geo.raster import _bilinear_exact

UTM34S = CRS.from_epsg(32734)
GEO = CRS.from_epsg(4326)
# A 2.5e-5 degree grid (about 2.5 m) over Swellendam-like latitudes.
T_GEO = Affine(2.5e-5, 0.0, 20.49, 0.0, -2.5e-5, -33.99)
BOUNDS = (455000.0, 6230000.0, 460000.0, 6236000.0)


def _pyproj_pixels(x, y):
    lon, lat = Transformer.from_crs(UTM34S, GEO, always_xy=True).transform(x, y)
    inv = ~T_GEO
    return inv.d * lon + inv.e * lat + inv.f - 0.5, inv.a * lon + inv.b * lat + inv.c - 0.5


def test_polynomial_map_agrees_with_pyproj_to_its_tolerance() -> None:
    g = GridMap.fit(UTM34S, GEO, T_GEO, BOUNDS)
    rng = np.random.default_rng(0)
    x = rng.uniform(BOUNDS[0], BOUNDS[2], 5000)
    y = rng.uniform(BOUNDS[1], BOUNDS[3], 5000)
    r, c = g(x, y)
    rr, cc = _pyproj_pixels(x, y)
    assert g.degree > 1
    assert np.abs(r - rr).max() < 1e-3 and np.abs(c - cc).max() < 1e-3


def test_affine_map_is_the_pixel_centre_convention() -> None:
    t = Affine(2.0, 0.0, 1000.0, 0.0, -2.0, 5000.0)
    g = GridMap.affine(t)
    # The centre of pixel (row 0, col 0) is at (1001, 4999).
    r, c = g(np.array([1001.0, 1003.0]), np.array([4999.0, 4995.0]))
    assert np.allclose(r, [0.0, 2.0]) and np.allclose(c, [0.0, 1.0])


def test_jacobian_matches_finite_differences() -> None:
    g = GridMap.fit(UTM34S, GEO, T_GEO, BOUNDS)
    x, y, h = 457100.0, 6233300.0, 1.0
    J = g.jacobian(x, y)
    r1, c1 = g(x + h, y)
    r0, c0 = g(x - h, y)
    r3, c3 = g(x, y + h)
    r2, c2 = g(x, y - h)
    fd = np.array([[c1 - c0, c3 - c2], [r1 - r0, r3 - r2]]) / (2 * h)
    # Central differences over 2 m: truncation error far below 1e-9 px/m.
    assert np.allclose(J, fd, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("affine", [True, False])
def test_compiled_sample_equals_numpy_bilinear(affine: bool) -> None:
    rng = np.random.default_rng(1)
    z = rng.normal(size=(60, 70)).astype(np.float32)
    z[10, 10] = np.nan
    g = (
        GridMap.affine(Affine(10.0, 0, 0, 0, -10.0, 600.0))
        if affine
        else GridMap.fit(UTM34S, GEO, T_GEO, BOUNDS)
    )
    if affine:
        x, y = rng.uniform(-20, 720, 4000), rng.uniform(-20, 620, 4000)
    else:
        x = rng.uniform(BOUNDS[0], BOUNDS[2], 4000)
        y = rng.uniform(BOUNDS[1], BOUNDS[3], 4000)
    x[:3] = np.nan
    r, c = g(x, y)
    ref = _bilinear_exact(z, r, c)
    got = g.sample(z, x, y)
    assert np.array_equal(np.isnan(ref), np.isnan(got))
    ok = np.isfinite(ref)
    assert ok.sum() > 100 or not affine
    assert np.allclose(got[ok], ref[ok], rtol=0, atol=1e-9)


def test_region_off_the_earth_is_refused() -> None:
    with pytest.raises(InputError, match="cannot be transformed"):
        GridMap.fit(UTM34S, GEO, T_GEO, (1e9, 1e9, 1.1e9, 1.1e9))


def test_bilinear_pair_equals_numpy_bilinear_of_each_grid() -> None:
    from georeg.geo._kernels import bilinear_pair

    rng = np.random.default_rng(2)
    a = rng.normal(size=(40, 50)).astype(np.float32)
    b = rng.uniform(size=(40, 50)).astype(np.float32)
    a[5, 7] = np.nan
    r = rng.uniform(-2, 41, 3000)
    c = rng.uniform(-2, 51, 3000)
    r[:4] = np.nan
    ga, gb = bilinear_pair(a, b, r, c)
    for got, z in ((ga, a), (gb, b)):
        ref = _bilinear_exact(z, r, c)
        assert np.array_equal(np.isnan(ref), np.isnan(got))
        ok = np.isfinite(ref)
        assert ok.sum() > 2000
        assert np.allclose(got[ok], ref[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize("sigma", [0.0, 0.75, 1.5])
def test_sample_blurred_equals_sampling_the_whole_blurred_window(sigma: float) -> None:
    # Chip by chip crops blurred alone give what a blur of the whole window gives, away
    # from the window's border (where the two reflect at different edges).
    from georeg.geo.raster import Raster
    from georeg.geo.scene import OrthoLayer

    rng = np.random.default_rng(3)
    data = rng.uniform(0, 255, size=(240, 200)).astype(np.float32)
    valid = np.ones(data.shape, bool)
    valid[100:110, 60:75] = False
    g = GridMap.fit(UTM34S, GEO, T_GEO, BOUNDS)
    layer = OrthoLayer(Raster(data, valid, T_GEO, GEO), g, 2.5)
    # Working-frame points whose grid positions lie well inside the window, in 5 chips.
    rows = rng.uniform(30, 210, size=(5, 1, 1)) + rng.uniform(-8, 8, size=(5, 6, 6))
    cols = rng.uniform(30, 170, size=(5, 1, 1)) + rng.uniform(-8, 8, size=(5, 6, 6))
    inv = Transformer.from_crs(GEO, UTM34S, always_xy=True)
    lon = T_GEO.c + T_GEO.a * (cols + 0.5) + T_GEO.b * (rows + 0.5)
    lat = T_GEO.f + T_GEO.d * (cols + 0.5) + T_GEO.e * (rows + 0.5)
    x, y = inv.transform(lon, lat)
    vals, vok = layer.sample_blurred(sigma, x, y)
    d, v = layer.blurred(sigma)
    r, c = g(x, y)
    assert np.allclose(vals, _bilinear_exact(d, r, c), rtol=0, atol=1e-3)
    assert np.allclose(vok, _bilinear_exact(v, r, c), rtol=0, atol=1e-5)
