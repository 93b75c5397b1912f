"""Ray/DEM intersection of the prediction: the compiled per-ray Newton iteration against an
analytic plane and against the vectorised numpy formulation it replaced."""

import numpy as np
from affine import Affine
from pyproj import CRS

from georeg.features.prediction import _NEWTON_TOL_M, _newton
from georeg.geo.gridmap import GridMap
from georeg.geo.viewing import HeightGrid

UTM34S = CRS.from_epsg(32734)
GEO = CRS.from_epsg(4326)


def _newton_reference(dem, O, D, t0, iterations=8):
    """The numpy formulation (all rays stepped together until every one has converged)."""
    t = t0.copy()
    g = dem.gridmap
    ok = np.isfinite(t)
    fp = None
    for _ in range(iterations):
        x = O[:, 0] + t * D[:, 0]
        y = O[:, 1] + t * D[:, 1]
        h = g.sample(dem.z, x, y)
        f = O[:, 2] + t * D[:, 2] - h
        if fp is None:
            dt = 0.5
            fp = D[:, 2] - (g.sample(dem.z, x + dt * D[:, 0], y + dt * D[:, 1]) - h) / dt
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where(fp < -1e-9, f / fp, np.nan)
        t = t - step
        ok &= np.isfinite(t)
        if np.all(~ok | (np.abs(np.nan_to_num(step)) < _NEWTON_TOL_M)):
            break
    f = O[:, 2] + t * D[:, 2] - g.sample(dem.z, O[:, 0] + t * D[:, 0], O[:, 1] + t * D[:, 1])
    ok &= np.isfinite(f) & (np.abs(f) < 1e-3) & (t > 0)
    return t, ok


def _rays(rng, n, center, spread):
    d = np.column_stack([rng.normal(0, spread, n), rng.normal(0, spread, n), -np.ones(n)])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_newton_meets_a_plane_where_the_algebra_says() -> None:
    # z = a x + b y + c on a 10 m grid: bilinear interpolation of a plane is the plane, so the
    # hit of O + t D is t = (a Ox + b Oy + c - Oz) / (Dz - a Dx - b Dy) exactly.
    a, b, c = 0.05, -0.03, 200.0
    rows, cols = 120, 140
    T = Affine(10.0, 0.0, 0.0, 0.0, -10.0, rows * 10.0)
    xc = (np.arange(cols) + 0.5) * 10.0
    yc = rows * 10.0 - (np.arange(rows) + 0.5) * 10.0
    z = (a * xc[None, :] + b * yc[:, None] + c).astype(np.float32)
    dem = HeightGrid(z, GridMap.affine(T))
    rng = np.random.default_rng(3)
    O = np.array([700.0, 600.0, 1500.0])
    D = _rays(rng, 2000, O, 0.3)
    t_true = (a * O[0] + b * O[1] + c - O[2]) / (D[:, 2] - a * D[:, 0] - b * D[:, 1])
    inside = np.all((np.abs(O[:2] + t_true[:, None] * D[:, :2] - [700.0, 600.0]) < 500.0), axis=1)
    t0 = t_true * rng.uniform(0.97, 1.03, t_true.shape)  # a start a few per cent off
    t, ok = _newton(dem, O, D, t0)
    assert ok[inside].all()
    # float32 heights (~1e-5 relative of 200-300 m) bound the agreement, not the iteration.
    np.testing.assert_allclose(t[inside], t_true[inside], atol=5e-3)


def test_compiled_newton_equals_the_numpy_formulation_on_a_curved_map() -> None:
    # Rough terrain on a geographic grid seen from a UTM working frame (a polynomial map):
    # per-ray stopping may take one step fewer than the all-rays loop, which moves t by less
    # than the tolerance.
    T = Affine(2.5e-5, 0.0, 20.49, 0.0, -2.5e-5, -33.99)
    bounds = (455000.0, 6230000.0, 460000.0, 6236000.0)
    g = GridMap.fit(UTM34S, GEO, T, bounds)
    rng = np.random.default_rng(5)
    r, c = g(np.array([bounds[0], bounds[2]]), np.array([bounds[3], bounds[1]]))
    h, w = int(max(r)) + 3, int(max(c)) + 3
    yy, xx = np.mgrid[0:h, 0:w]
    z = 300.0 + 40.0 * np.sin(xx / 37.0) * np.cos(yy / 23.0) + rng.normal(0, 0.3, (h, w))
    z[50:60, 70:90] = np.nan  # a hole: rays landing there must fail in both
    dem = HeightGrid(z.astype(np.float32), g)
    O = np.array([457500.0, 6233000.0, 2500.0])
    D = _rays(rng, 5000, O, 0.25)
    # Starts a few metres off the hit, as the interpolated coarse ranges give them.
    t_hit, _ = _newton_reference(dem, np.broadcast_to(O, D.shape), D, (300.0 - O[2]) / D[:, 2], 60)
    t0 = t_hit + rng.normal(0.0, 2.0, t_hit.shape)
    t_ref, ok_ref = _newton_reference(dem, np.broadcast_to(O, D.shape), D, t0)
    t_new, ok_new = _newton(dem, O, D, t0)
    assert ok_ref.mean() > 0.9
    assert (ok_new == ok_ref).mean() > 0.999
    both = ok_new & ok_ref
    np.testing.assert_allclose(t_new[both], t_ref[both], atol=10 * _NEWTON_TOL_M)


def test_chip_rays_find_the_first_hit_at_occlusion_edges() -> None:
    # Flat ground with a block 25 m high and 30 m wide seen obliquely: chips straddle the
    # block's near and far edges, where the range jumps (the roof hides the ground behind).
    # Every pixel's range, from a first render (coarse march + Newton) and from a re-render
    # half a pixel away started from the first, is the exact first hit of its own ray
    # (ray_dem_distance from the camera, itself checked against dense stepping).
    from georeg.features.prediction import cast_rays
    from georeg.geo.viewing import ray_dem_distance

    res = 1.0
    tr = Affine(res, 0, 0.0, 0, -res, 400.0)
    z = np.zeros((400, 400), np.float32)
    z[185:215, 150:250] = 25.0  # rows = north-south, the block runs east-west
    dem = HeightGrid(z, GridMap.affine(tr))
    center = np.array([200.0, 100.0, 120.0])  # south of the block, looking north
    f = 400.0
    n, th, tw = 6, 24, 24
    rng = np.random.default_rng(3)
    # Chip centres along the line of sight over the block, a few pixels apart.
    v0 = rng.uniform(-60, 60, n)
    u0 = rng.uniform(-40, 40, n)

    def dirs(shift: float) -> np.ndarray:
        c, r = np.meshgrid(np.arange(tw) - tw / 2 + shift, np.arange(th) - th / 2 + shift)
        uu = (u0[:, None, None] + c[None]).reshape(-1)
        vv = (v0[:, None, None] + r[None]).reshape(-1)
        # Camera looking north, 40 degrees below the horizon: image u east, v down.
        tilt = np.radians(40.0)
        fwd = np.array([0.0, np.cos(tilt), -np.sin(tilt)])
        down = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])
        east = np.array([1.0, 0.0, 0.0])
        d = f * fwd + uu[:, None] * east + vv[:, None] * down
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    first = None
    for shift in (0.0, 0.5):
        D = dirs(shift)
        t, ok = cast_rays(dem, center, D, (n, th, tw), start=first)
        te, oke = ray_dem_distance(dem, np.broadcast_to(center, D.shape), D)
        te = te.reshape(n, th, tw)
        assert np.array_equal(ok, oke.reshape(n, th, tw))
        jumps = np.abs(np.diff(te, axis=1)) > 5.0
        assert jumps.sum() >= tw  # the chips do straddle occlusion edges
        assert np.nanmax(np.abs(t - te)) < 1e-3
        first = t


def test_window3_is_scipys_3x3_max_and_min_filter():
    """The occlusion-edge test's 3 x 3 max / min (kept off scipy.ndimage for start-up) is
    scipy's maximum_filter / minimum_filter of size (1, 3, 3), infinities and edges included."""
    from scipy.ndimage import maximum_filter, minimum_filter

    from georeg.features.prediction import _window3

    rng = np.random.default_rng(1)
    for shape in [(1, 1, 1), (2, 1, 5), (3, 4, 1), (2, 7, 9)]:
        a = rng.normal(size=shape)
        a[a > 1] = np.inf
        a[a < -1.2] = -np.inf
        assert np.array_equal(_window3(a, np.maximum), maximum_filter(a, size=(1, 3, 3)))
        assert np.array_equal(_window3(a, np.minimum), minimum_filter(a, size=(1, 3, 3)))
