"""Synthetic Location Determination Problems (LDPs) with known truth.

The problems imitate the paper's aerial case (Fischler & Bolles 1980, Section IV.D-E): a
2000 x 2000 pixel image, a focal length of 2000 pixels, about 1 km flying height, landmarks with
one-pixel Gaussian localisation error, and a fraction ``1 - w`` of gross errors that lie at least
``min_gross_px`` (10 pixels in the paper) from their true image positions.

Landmarks sit on a smooth random terrain inside the camera footprint: image positions are drawn
uniformly over the image and back-projected to the first intersection of their ray with the
terrain, so every landmark is visible and the scene has real relief (unless ``planar=True``).
Map coordinates are UTM-sized (``origin`` defaults to easting 500 km, northing 6200 km), as users
pass them; solvers that do not re-centre lose precision, which is part of what a benchmark sees.

Everything is a pure function of the arguments: the same ``seed`` gives the same problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._options import merge_options
from .camera import Camera, Pose
from .errors import DegenerateInputError, InputError
from .pnp._geometry import projection_jacobian
from .rotation import left_jacobian, rotation_angle_deg, rotvec_to_matrix

__all__ = [
    "AerialOptions",
    "LDProblem",
    "Terrain",
    "aerial_problem",
    "camera_from_problem",
    "ls_floor",
    "gross_count",
]

View = Literal["nadir", "oblique"]
Outliers = Literal["uniform", "near"]


@dataclass(frozen=True)
class Terrain:
    """A smooth random height field: a sum of plane waves around a base height.

    ``h(x, y) = base + sum_k a_k sin(kx_k (x - x0) + ky_k (y - y0) + phase_k)`` in metres.

    Parameters
    ----------
    base : float
        Mean terrain height, metres.
    x0, y0 : float
        Reference point of the waves (map metres); keeps the phase arguments small.
    amp : (K,) array
        Wave amplitudes, metres. ``sum(|amp|)`` is half the largest possible peak-to-peak relief.
    kvec : (K, 2) array
        Wave vectors, radians per metre.
    phase : (K,) array
        Phases, radians.
    """

    base: float
    x0: float
    y0: float
    amp: NDArray[np.float64]
    kvec: NDArray[np.float64]
    phase: NDArray[np.float64]

    def height(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Terrain height (n,) in metres at map positions ``xy`` (n, 2)."""
        xy = np.asarray(xy, dtype=float)
        d = np.stack([xy[..., 0] - self.x0, xy[..., 1] - self.y0], axis=-1)
        return self.base + np.sin(d @ self.kvec.T + self.phase) @ self.amp

    def gradient(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Terrain gradient (n, 2), dimensionless (metres per metre)."""
        xy = np.asarray(xy, dtype=float)
        d = np.stack([xy[..., 0] - self.x0, xy[..., 1] - self.y0], axis=-1)
        return (np.cos(d @ self.kvec.T + self.phase) * self.amp) @ self.kvec

    @property
    def max_slope(self) -> float:
        """An upper bound of ``|grad h|`` over the whole plane."""
        return float(np.sum(np.abs(self.amp) * np.linalg.norm(self.kvec, axis=1)))

    def intersect(self, origin: ArrayLike, directions: ArrayLike) -> NDArray[np.float64]:
        """First intersections of rays with the terrain.

        Parameters
        ----------
        origin : (3,) array
            Common ray origin (the centre of perspective), metres, above the terrain.
        directions : (n, 3) array
            Ray directions in the map frame (need not be unit); must point downward.

        Returns
        -------
        (n, 3) array
            Map points on the terrain, metres.
        """
        C = np.asarray(origin, dtype=float)
        D = np.asarray(directions, dtype=float)
        D = D / np.linalg.norm(D, axis=1, keepdims=True)
        if np.any(D[:, 2] >= 0):
            raise DegenerateInputError("a viewing ray does not point downward (camera sees sky)")

        def f(t: NDArray[np.float64]) -> NDArray[np.float64]:
            P = C + t[:, None] * D
            return P[:, 2] - self.height(P[:, :2])

        # |df/dt| <= |d_z| + max_slope * |d_xy|, so stepping by f / L never passes the first
        # root (the visible surface point) however rough the terrain or grazing the ray.
        lip = np.abs(D[:, 2]) + self.max_slope * np.linalg.norm(D[:, :2], axis=1)
        t = np.zeros(len(D))
        ft = f(t)
        if np.any(ft <= 0):
            raise DegenerateInputError("the camera centre is not above the terrain")
        for _ in range(2000):
            t = t + ft / lip
            ft = f(t)
            if np.all(ft < 1e-3):
                break
        # Newton polish from just above the root (converges quadratically there).
        for _ in range(8):
            P = C + t[:, None] * D
            dfdt = D[:, 2] - np.sum(self.gradient(P[:, :2]) * D[:, :2], axis=1)
            t = t - ft / dfdt
            ft = f(t)
        return C + t[:, None] * D


@dataclass(frozen=True, eq=False)
class LDProblem:
    """A Location Determination Problem with its truth.

    Attributes
    ----------
    world : (m, 3) array
        Landmark map coordinates, metres (raw, UTM-sized).
    image : (m, 2) array
        Observed image positions, pixels (pixel-centre convention); gross errors included.
    sigma_px : (m,) array
        Expected localisation error of each image position, pixels (the paper's 6th tuple entry).
    camera : Camera
        Pinhole camera (no distortion), principal point at the image centre.
    pose : Pose
        The true exterior orientation.
    inlier : (m,) bool array
        True for the good correspondences, False for the gross errors.
    true_image : (m, 2) array
        Exact projections of ``world`` through ``pose``, pixels.
    view, w, seed : the generation settings (``w`` is the nominal good fraction).
    terrain : Terrain or None
        The surface the landmarks were placed on.
    """

    world: NDArray[np.float64]
    image: NDArray[np.float64]
    sigma_px: NDArray[np.float64]
    camera: Camera
    pose: Pose
    inlier: NDArray[np.bool_]
    true_image: NDArray[np.float64]
    view: str = "nadir"
    w: float = 1.0
    seed: int | None = None
    terrain: Terrain | None = field(default=None, repr=False)

    @property
    def m(self) -> int:
        """Number of correspondences."""
        return int(len(self.world))

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier))

    @property
    def n_outliers(self) -> int:
        return self.m - self.n_inliers

    def reprojection_error(self, pose: Pose | None = None) -> NDArray[np.float64]:
        """Distances (m,) in pixels between ``image`` and the projections through ``pose``
        (default: the truth)."""
        p = self.pose if pose is None else pose
        return np.asarray(np.linalg.norm(p.project(self.world, self.camera) - self.image, axis=1))

    def pose_error(self, pose: Pose) -> tuple[float, float]:
        """(centre error in metres, attitude error in degrees) of ``pose`` against the truth."""
        dc = float(np.linalg.norm(np.asarray(pose.center) - self.pose.center))
        return dc, rotation_angle_deg(pose.R, self.pose.R)

    def is_success(
        self, pose: Pose | None, center_tol_m: float = 5.0, rot_tol_deg: float = 0.5
    ) -> bool:
        """True when ``pose`` is within ``center_tol_m`` metres and ``rot_tol_deg`` degrees."""
        if pose is None:
            return False
        dc, dr = self.pose_error(pose)
        return bool(dc < center_tol_m and dr < rot_tol_deg)

    def shifted(self, offset: ArrayLike) -> LDProblem:
        """The same problem with map coordinates expressed relative to ``offset`` (3,)."""
        o = np.asarray(offset, dtype=float).reshape(3)
        return replace(self, world=self.world - o, pose=self.pose.shifted(o), terrain=None)


def gross_count(m: int, w: float) -> int:
    """Number of gross errors ``round((1 - w) m)`` (halves round up)."""
    # The epsilon keeps e.g. (1 - 0.9) * 5 = 0.4999... from rounding down.
    return int(math.floor((1.0 - w) * m + 0.5 + 1e-9))


def _check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise InputError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def _random_terrain(
    rng: np.random.Generator, base: float, x0: float, y0: float, relief_m: float
) -> Terrain:
    k = 8
    wavelength = rng.uniform(400.0, 4000.0, k)
    direction = rng.uniform(0.0, 2.0 * np.pi, k)
    kvec = (2.0 * np.pi / wavelength)[:, None] * np.stack(
        [np.cos(direction), np.sin(direction)], axis=1
    )
    # Longer waves carry more height, as in real landscapes; scale so that the relief can never
    # exceed relief_m peak to peak.
    amp = wavelength * rng.uniform(0.5, 1.0, k)
    amp = amp * (0.5 * relief_m / amp.sum())
    return Terrain(base, x0, y0, amp, kvec, rng.uniform(0.0, 2.0 * np.pi, k))


@dataclass(frozen=True)
class AerialOptions:
    """Settings of :func:`aerial_problem`; every field is also accepted by
    :func:`aerial_problem` as a keyword shortcut (``aerial_problem(30, 0.5, seed=1, noise_px=0)``).

    Attributes
    ----------
    size : (int, int)
        Image (width, height), pixels.
    focal_px : float
        Focal length, pixels.
    noise_px : float
        Standard deviation of the Gaussian image noise of good correspondences, pixels; also
        the stored ``sigma_px`` of every correspondence (1 when ``noise_px`` is 0, so that
        weights stay finite).
    min_gross_px : float
        Smallest distance of a gross error from its true projection, pixels.
    origin : (float, float)
        Map easting and northing (metres) around which the camera is placed (within +-500 m).
    altitude_m : float
        Flying height of the camera above the mean terrain height, metres.
    relief_m : float
        Largest possible peak-to-peak terrain relief, metres (ignored when ``planar``).
    ground_m : float
        Mean terrain height above the map datum, metres.
    planar : bool
        Flat terrain (all landmarks on the plane z = ``ground_m``).
    outliers : {"uniform", "near"}
        ``"uniform"``: gross errors uniform over the image; ``"near"``: displaced from the true
        projection by ``min_gross_px`` to ``4 min_gross_px`` in a random direction (the typical
        correlation mismatch), kept inside the image.
    """

    size: tuple[int, int] = (2000, 2000)
    focal_px: float = 2000.0
    noise_px: float = 1.0
    min_gross_px: float = 10.0
    origin: tuple[float, float] = (500000.0, 6200000.0)
    altitude_m: float = 1000.0
    relief_m: float = 100.0
    ground_m: float = 250.0
    planar: bool = False
    outliers: Outliers = "uniform"


def _checked_settings(
    m: int, w: float, view: View, opt: AerialOptions
) -> tuple[float, AerialOptions, Camera]:
    """Validate the arguments (InputError naming the first bad one): w, the options with the
    lengths as floats (relief 0 when planar), and the camera."""
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
        raise InputError(f"m must be an integer >= 1, got {m!r}")
    w = float(w)
    if not (0.0 <= w <= 1.0):
        raise InputError(f"w must be in [0, 1], got {w!r}")
    if view not in ("nadir", "oblique"):
        raise InputError(f"view must be 'nadir' or 'oblique', got {view!r}")
    if opt.outliers not in ("uniform", "near"):
        raise InputError(f"outliers must be 'uniform' or 'near', got {opt.outliers!r}")
    focal_px = _check_positive("focal_px", opt.focal_px)
    noise_px = _check_positive("noise_px", opt.noise_px, allow_zero=True)
    min_gross_px = _check_positive("min_gross_px", opt.min_gross_px, allow_zero=True)
    altitude_m = _check_positive("altitude_m", opt.altitude_m)
    relief_m = 0.0 if opt.planar else _check_positive("relief_m", opt.relief_m, allow_zero=True)
    if not math.isfinite(float(opt.ground_m)):
        raise InputError(f"ground_m must be finite, got {opt.ground_m!r}")
    origin = opt.origin
    if len(origin) != 2 or not all(math.isfinite(float(v)) for v in origin):
        raise InputError(f"origin must be (easting, northing), got {origin!r}")
    camera = Camera(focal_px, size=opt.size)
    width, height = camera.size  # type: ignore[misc]
    if relief_m >= altitude_m:
        raise InputError(f"relief_m ({relief_m}) must be below altitude_m ({altitude_m})")
    diag = math.hypot(width, height)
    if min_gross_px > 0.25 * diag and opt.outliers == "uniform":
        raise InputError(f"min_gross_px={min_gross_px} is too large for a {width}x{height} image")
    opt = replace(
        opt,
        focal_px=focal_px,
        noise_px=noise_px,
        min_gross_px=min_gross_px,
        altitude_m=altitude_m,
        relief_m=relief_m,
    )
    return w, opt, camera


def _random_pose(
    rng: np.random.Generator, view: View, opt: AerialOptions
) -> tuple[NDArray[np.float64], Pose]:
    """Camera centre within +-500 m of the origin at the flying height, and its attitude."""
    x0, y0 = float(opt.origin[0]), float(opt.origin[1])
    center = np.array(
        [
            x0 + rng.uniform(-500.0, 500.0),
            y0 + rng.uniform(-500.0, 500.0),
            float(opt.ground_m) + opt.altitude_m,
        ]
    )
    heading = rng.uniform(0.0, 360.0)
    pitch = rng.uniform(-3.0, 3.0) if view == "nadir" else rng.uniform(30.0, 45.0)
    roll = rng.uniform(-3.0, 3.0)
    return center, Pose.from_heading_pitch_roll(center, heading, pitch, roll)


def _place_gross(
    rng: np.random.Generator,
    image: NDArray[np.float64],
    true_image: NDArray[np.float64],
    gross_idx: NDArray[np.intp],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64]],
    opt: AerialOptions,
) -> None:
    """Overwrite ``image`` at ``gross_idx`` with gross errors at least ``min_gross_px`` from
    the truth and inside ``bounds`` (redrawn until they are)."""
    lo, hi = bounds
    min_gross_px = opt.min_gross_px
    todo = gross_idx.copy()
    for _ in range(10000):
        if todo.size == 0:
            break
        if opt.outliers == "uniform":
            cand = rng.uniform(lo, hi, (todo.size, 2))
        else:
            r = rng.uniform(min_gross_px, 4.0 * max(min_gross_px, 1.0), todo.size)
            a = rng.uniform(0.0, 2.0 * np.pi, todo.size)
            cand = true_image[todo] + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
        image[todo] = cand
        far = np.linalg.norm(cand - true_image[todo], axis=1) >= min_gross_px
        inside = np.all((cand >= lo) & (cand <= hi), axis=1)
        todo = todo[~(far & inside)]
    else:  # pragma: no cover - only with absurd settings
        raise InputError("could not place gross errors; lower min_gross_px")


def aerial_problem(
    m: int,
    w: float,
    *,
    view: View = "nadir",
    seed: int,
    options: AerialOptions | None = None,
    **shortcuts: Any,
) -> LDProblem:
    """A seeded synthetic aerial Location Determination Problem.

    Parameters
    ----------
    m : int
        Number of correspondences (>= 1).
    w : float
        Fraction of good correspondences, in [0, 1]; exactly ``round((1 - w) m)`` randomly chosen
        correspondences are gross errors.
    view : {"nadir", "oblique"}
        ``"nadir"``: pitch and roll uniform in +-3 degrees; ``"oblique"``: pitch uniform in
        [30, 45] degrees, roll in +-3 degrees. Heading is uniform in [0, 360) for both.
    seed : int
        Seed of every random choice; equal seeds give identical problems.
    options : AerialOptions, optional
        Image size, focal length, noise, gross-error placement and terrain (default
        ``AerialOptions()``).
    **shortcuts
        Any field of :class:`AerialOptions` by keyword (``noise_px=0.0``, ``planar=True``,
        ...), applied over ``options``.

    Returns
    -------
    LDProblem

    Raises
    ------
    InputError
        For an invalid argument or setting (names it).
    TypeError
        For a keyword that is not a field of :class:`AerialOptions`.
    """
    opt = merge_options(AerialOptions, options, shortcuts, "aerial_problem")
    w, opt, camera = _checked_settings(m, w, view, opt)
    width, height = camera.size  # type: ignore[misc]
    noise_px = opt.noise_px

    rng = np.random.default_rng(seed)
    x0, y0 = float(opt.origin[0]), float(opt.origin[1])
    terrain = _random_terrain(rng, float(opt.ground_m), x0, y0, opt.relief_m)
    center, pose = _random_pose(rng, view, opt)

    lo = np.array([-0.5, -0.5])
    hi = np.array([width - 0.5, height - 0.5])
    uv_true = rng.uniform(lo, hi, (m, 2))
    rays = camera.bearings(uv_true) @ pose.R  # camera frame -> map frame (R.T @ b per row)
    world = terrain.intersect(center, rays)
    # Re-project so that the stored truth is exactly the projection of the stored points.
    true_image = pose.project(world, camera)

    n_gross = gross_count(m, w)
    gross_idx = rng.permutation(m)[:n_gross]
    inlier = np.ones(m, dtype=bool)
    inlier[gross_idx] = False

    image = true_image + rng.normal(0.0, noise_px, (m, 2)) if noise_px > 0 else true_image.copy()
    _place_gross(rng, image, true_image, gross_idx, (lo, hi), opt)

    return LDProblem(
        world=world,
        image=image,
        sigma_px=np.full(m, noise_px if noise_px > 0 else 1.0),
        camera=camera,
        pose=pose,
        inlier=inlier,
        true_image=true_image,
        view=view,
        w=w,
        seed=seed,
        terrain=terrain,
    )


def camera_from_problem(problem: LDProblem) -> Camera:
    """The problem's camera: pinhole, ``f = focal_px``, principal point at the image centre."""
    return problem.camera


def ls_floor(problem: LDProblem, start: Pose | None = None) -> Pose:
    """Least-squares pose on the true inliers only: the accuracy floor of any robust method.

    Minimises the sum of squared reprojection errors (pixels, weighted by ``1 / sigma_px``) of the
    good correspondences with ``scipy.optimize.least_squares`` (Levenberg-Marquardt), starting
    from ``start`` (default: the truth). It is computed in a frame centred on the inliers so that
    UTM-sized coordinates cost no precision.

    Parameters
    ----------
    problem : LDProblem
    start : Pose, optional
        Starting pose; the truth by default.

    Returns
    -------
    Pose
        In the problem's (raw) map frame.
    """
    from scipy.optimize import least_squares

    idx = np.flatnonzero(problem.inlier)
    if idx.size < 3:
        raise DegenerateInputError(f"ls_floor needs >= 3 true inliers, the problem has {idx.size}")
    cam = problem.camera
    if not cam.dist.is_zero:
        raise InputError("ls_floor supports cameras without distortion only")
    X = problem.world[idx]
    offset = X.mean(axis=0)
    X = X - offset
    p0 = problem.pose if start is None else start
    R0 = np.asarray(p0.R)
    C0 = np.asarray(p0.center) - offset
    cx, cy = cam.pp
    fvec = np.array([cam.fx, cam.fy])
    obs = (problem.image[idx] - np.array([cx, cy])) / fvec  # ideal normalized coordinates
    wgt = (fvec / problem.sigma_px[idx, None]).ravel()  # normalized -> pixels / sigma

    def unpack(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return rotvec_to_matrix(p[3:]) @ R0, C0 + p[:3]

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        R, C = unpack(p)
        xy, _, _ = projection_jacobian(R, C, X)
        return (xy - obs).ravel() * wgt

    def jac(p: NDArray[np.float64]) -> NDArray[np.float64]:
        R, C = unpack(p)
        _, _, J = projection_jacobian(R, C, X)
        J = J.reshape(-1, 6).copy()
        J[:, 3:] = J[:, 3:] @ left_jacobian(p[3:])
        return J * wgt[:, None]

    method = "lm" if 2 * idx.size >= 6 else "trf"
    sol = least_squares(resid, np.zeros(6), jac=jac, method=method, xtol=1e-12, ftol=1e-12)
    R, C = unpack(sol.x)
    # Re-orthonormalise against round-off before building the Pose.
    u, _, vt = np.linalg.svd(R)
    return Pose(u @ vt, C + offset)
