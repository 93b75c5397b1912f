"""The ambiguous configurations of P3P (Fischler & Bolles 1980, Figures 3 and 5; the "danger
cylinder"), as a suite of :mod:`georeg.regress`.

Three parts, all with truths built here from plain geometry (numpy and scipy only):

``fig5``
    The paper's perspective tetrahedron of Figure 5 and Appendix A.b: an equilateral base of
    side 2 sqrt(3), legs of 4. The paper proves four solutions, with legs (4, 4, 4) and the
    three rotations (1, 1, 4) about each side. Every P3P method of :func:`georeg.pnp.p3p.p3p`
    solves it; the record says how many solutions it returned and whether their legs are the
    paper's.
``cylinder``
    A random landmark triangle on flat ground (z = 0), its circumcircle of radius r, and the
    camera at height H above the point at distance s r from the circumcentre (s = 1: on the
    danger cylinder, the vertical cylinder through the circumcircle, where two of the P3P
    solutions coincide and the Jacobian of the three image points with respect to the pose is
    singular). Per s: the number of real solutions the solver returns from the exact rays, the
    distance between the true solution and its nearest companion, the first-order centre
    standard deviation per pixel of image noise (from a finite-difference Jacobian of a
    pinhole written here), and, with ``noise_px`` of image noise, the error of the solution
    nearest the truth (or no solution at all). Theory: the Jacobian's smallest singular value
    vanishes linearly in the distance to the cylinder, so the std grows like 1 / |s - 1|.
``circle``
    The full problem with ``m`` landmarks on one circle (so every triple has the same danger
    cylinder) and 2 gross errors, solved by :func:`georeg.pnp.resect.resect` with the camera at
    s r from the centre: how resect reports it (success, reported std, alternatives, triples).
    A control group has the same number of landmarks spread over the disc.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ._options import merge_options

__all__ = [
    "DangerOptions",
    "run_danger",
    "section_danger",
    "fig5_problem",
    "look_at",
    "centre_std_per_px",
]

F64 = NDArray[np.float64]
Record = dict[str, Any]

#: P3P methods compared on the exact rays.
METHODS = ("lambda-twist", "fischler-bolles", "iterative", "kneip")
#: The paper's four solutions of Figure 5 (legs LA, LB, LC): the tetrahedron itself and L
#: rotated about BC, AC or AB, which moves one leg from 4 to 1 (Appendix A.b: the roots of the
#: biquadratic in b / a are 1, 1, 4 and 0.25).
FIG5_LEGS = ((4.0, 4.0, 4.0), (1.0, 4.0, 4.0), (4.0, 1.0, 4.0), (4.0, 4.0, 1.0))


def look_at(C: F64, target: F64) -> F64:
    """World->camera rotation (x right, y down, z forward) of a camera at ``C`` whose optical
    axis points at ``target``, image "up" towards map north where possible."""
    z = np.asarray(target, float) - np.asarray(C, float)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)  # right = forward x north, for a downward forward axis
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def _project(R: F64, C: F64, X: F64, f: float) -> F64:
    xc = (X - C) @ R.T
    return f * xc[:, :2] / xc[:, 2:3]


def centre_std_per_px(R: F64, C: F64, X: F64, f: float) -> float:
    """First-order std (m) of the camera centre from 1 px of noise on each image coordinate of
    the points ``X`` (a central-difference Jacobian of a plain pinhole, pose = centre and a
    small rotation in the camera frame); inf when the Jacobian is singular."""

    def proj(p: F64) -> F64:
        Rp = Rotation.from_rotvec(p[3:]).as_matrix() @ R
        return _project(Rp, C + p[:3], X, f).ravel()

    scale = float(np.linalg.norm(X - C, axis=1).mean())
    steps = np.array([1e-4 * scale] * 3 + [1e-6] * 3)
    J = np.empty((2 * len(X), 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = steps[k]
        J[:, k] = (proj(e) - proj(-e)) / (2 * steps[k])
    s = np.linalg.svd(J, compute_uv=False)
    if s[-1] <= 1e-12 * s[0]:
        return math.inf
    cov = np.linalg.pinv(J.T @ J)
    return float(math.sqrt(max(np.trace(cov[:3, :3]), 0.0)))


def fig5_problem() -> tuple[F64, F64, F64]:
    """The tetrahedron of Figure 5: (world points A, B, C (3, 3), camera centre L, R), L above
    the centroid of the equilateral base of side 2 sqrt(3) with legs of 4."""
    r = 2.0  # circumradius of an equilateral triangle of side 2 sqrt(3)
    ang = np.radians([90.0, 210.0, 330.0])
    X = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros(3)])
    L = np.array([0.0, 0.0, math.sqrt(16.0 - r * r)])
    return X, L, look_at(L, np.zeros(3))


def _bearings(R: F64, C: F64, X: F64) -> F64:
    b = (X - C) @ R.T
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def _triangle(rng: np.random.Generator, radius: float) -> F64:
    """A random triangle with every angle >= 25 degrees, on z = 0, vertices within radius."""
    while True:
        P = np.column_stack([rng.uniform(-radius, radius, (3, 2)), np.zeros(3)])
        a = np.linalg.norm(P[1] - P[2])
        b = np.linalg.norm(P[0] - P[2])
        c = np.linalg.norm(P[0] - P[1])
        cos = np.clip(
            [(b * b + c * c - a * a) / (2 * b * c), (a * a + c * c - b * b) / (2 * a * c)], -1, 1
        )
        angs = np.degrees(np.arccos(cos))
        if min(angs.min(), 180.0 - angs.sum()) >= 25.0 and min(a, b, c) > 0.3 * radius:
            return P


def _circumcircle(P: F64) -> tuple[F64, float]:
    (ax, ay), (bx, by), (cx, cy) = P[:, :2]
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = (ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)
    uy = (ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)
    o = np.array([ux / d, uy / d, 0.0])
    return o, float(np.linalg.norm(P[0] - o))


def _solve(method: str, X: F64, F: F64) -> list[F64]:
    from .errors import GeoregError
    from .pnp.p3p import p3p

    try:
        return [np.asarray(p.center, dtype=float) for p in p3p(X, F, method=method)]  # type: ignore[arg-type]
    except GeoregError:
        return []


def _rec(group: str, method: str, trial: int, seed: int, s: float) -> Record:
    return {
        "suite": "danger",
        "group": group,
        "method": method,
        "trial": trial,
        "seed": seed,
        "ratio": s,
        "returned": False,
        "success": False,
        "error": "",
    }


def _fig5_records() -> list[Record]:
    X, L, R = fig5_problem()
    F = _bearings(R, L, X)
    out = []
    for method in METHODS:
        rec = _rec("fig5", method, 0, 0, 0.0)
        centres = _solve(method, X, F)
        legs = sorted(tuple(float(v) for v in np.linalg.norm(X - c, axis=1)) for c in centres)
        found = sum(1 for want in FIG5_LEGS if any(np.allclose(lg, want, atol=1e-6) for lg in legs))
        rec.update(
            n_solutions=len(centres),
            paper_solutions_found=found,
            returned=bool(centres),
            success=found == len(FIG5_LEGS) and len(centres) == len(FIG5_LEGS),
            legs=";".join("/".join(f"{v:.4f}" for v in lg) for lg in legs),
        )
        out.append(rec)
    return out


@dataclass(frozen=True)
class DangerOptions:
    """Settings of :func:`run_danger`; the defaults are the suite's parameters
    (:data:`georeg.regression_suites.SUITES`).

    Attributes
    ----------
    ratios : tuple of float
        Camera distances from the triangle's circumcentre, in circumradii (1: on the danger
        cylinder).
    height_m : float
        Camera height above the ground, metres.
    radius_m : float
        Radius within which the landmarks lie, metres.
    focal_px : float
        Focal length, pixels.
    noise_px : float
        Image noise, pixels (standard deviation).
    circle_ratios : tuple of float
        Camera distances from the centre of the landmark circle, in radii (the full problem).
    circle_m, circle_gross : int
        Landmarks of the full problem, and gross errors among them.
    """

    ratios: tuple[float, ...] = (0.0, 0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 1.0, 1.01, 1.02, 1.05,
                                 1.1, 1.2, 1.5, 2.0)  # fmt: skip
    height_m: float = 1000.0
    radius_m: float = 400.0
    focal_px: float = 1000.0
    noise_px: float = 1.0
    circle_ratios: tuple[float, ...] = (0.0, 0.5, 0.9, 1.0, 1.1, 1.5)
    circle_m: int = 12
    circle_gross: int = 2


@dataclass(frozen=True)
class _Trial:
    """One trial's draws: the landmark triangle ``P``, its circumcentre ``o`` and radius ``r``,
    the camera's azimuth ``az`` about it and the image noise of the three points."""

    i: int
    seed: int
    P: F64
    o: F64
    r: float
    az: float
    noise: F64


def _draw_trial(i: int, seed: int, opt: DangerOptions) -> _Trial:
    """Trial ``i``'s draws, from its own seed alone (in this order)."""
    rng = np.random.default_rng([seed, 7])
    P = _triangle(rng, opt.radius_m)
    o, r = _circumcircle(P)
    az = rng.uniform(0, 2 * math.pi)
    noise = rng.normal(0.0, opt.noise_px, (3, 2))
    return _Trial(i, seed, P, o, r, az, noise)


def _cylinder_records(t: _Trial, s: float, opt: DangerOptions) -> list[Record]:
    """The camera at ``s`` circumradii from the circumcentre: per solver, the solutions from
    the exact rays (count, error, nearest companion) and from the noisy ones, and the
    first-order centre std per pixel."""
    P, r, az = t.P, t.r, t.az
    C = t.o + np.array([s * r * math.cos(az), s * r * math.sin(az), opt.height_m])
    R = look_at(C, P.mean(axis=0))
    std = centre_std_per_px(R, C, P, opt.focal_px)
    F = _bearings(R, C, P)
    uv = _project(R, C, P, opt.focal_px) + t.noise
    Fn = np.column_stack([uv / opt.focal_px, np.ones(3)])
    out = []
    for method in ("lambda-twist", "fischler-bolles"):
        rec = _rec("cylinder", method, t.i, t.seed, float(s))
        cs = _solve(method, P, F)
        d = [float(np.linalg.norm(c - C)) for c in cs]
        rec["n_solutions"] = len(cs)
        rec["circumradius_m"] = r
        rec["std_per_px_m"] = std
        rec["noise_px"] = opt.noise_px
        if cs:
            j = int(np.argmin(d))
            rec["err_exact_m"] = d[j]
            others = [float(np.linalg.norm(c - cs[j])) for k, c in enumerate(cs) if k != j]
            rec["companion_m"] = min(others) if others else math.nan
        csn = _solve(method, P, Fn)
        rec["n_solutions_noisy"] = len(csn)
        if csn:
            e = min(float(np.linalg.norm(c - C)) for c in csn)
            rec.update(err_noisy_m=e, returned=True)
            rec["success"] = bool(e < 3.0 * opt.noise_px * std + 1e-6)
        out.append(rec)
    return out


def _circle_problem(
    t: _Trial, layout: str, s: float, opt: DangerOptions, pp: F64
) -> tuple[F64, F64, F64, F64, NDArray[np.intp]]:
    """The full problem of ``layout`` ("circle" or "disc"), camera at ``s`` radii from the
    centre: (landmarks, camera centre, rotation, image points with ``circle_gross`` gross
    errors, the indices of those errors), from the trial's second seed (in this order)."""
    m = opt.circle_m
    rng2 = np.random.default_rng([t.seed, 11])
    ang = np.sort(rng2.uniform(0, 2 * math.pi, m))
    rad = opt.radius_m * (np.ones(m) if layout == "circle" else np.sqrt(rng2.uniform(0.05, 1.0, m)))
    X = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(m)])
    C = np.array(
        [s * opt.radius_m * math.cos(t.az), s * opt.radius_m * math.sin(t.az), opt.height_m]
    )
    R = look_at(C, np.zeros(3))
    uv = _project(R, C, X, opt.focal_px) + rng2.normal(0, opt.noise_px, (m, 2))
    bad = rng2.choice(m, opt.circle_gross, replace=False)
    dirs = rng2.normal(size=(opt.circle_gross, 2))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    uv[bad] += dirs * rng2.uniform(15.0, 40.0, (opt.circle_gross, 1))
    uv += pp
    return X, C, R, uv, bad


def _circle_record(t: _Trial, layout: str, s: float, opt: DangerOptions, cam: Any) -> Record:
    """resect on the full problem (:func:`_circle_problem`): how it reports it (success,
    reported std, alternatives, triples); a refusal is recorded."""
    from .errors import GeoregError
    from .pnp.resect import resect

    X, C, R, uv, bad = _circle_problem(t, layout, s, opt, np.asarray(cam.pp))
    rec = _rec(layout, "resect", t.i, t.seed, float(s))
    rec["std_per_px_m"] = centre_std_per_px(R, C, X, opt.focal_px)
    t0 = time.perf_counter()
    try:
        res = resect(X, uv, cam, sigma_px=opt.noise_px, seed=t.seed)
    except GeoregError as e:
        rec["error"] = f"{type(e).__name__}: {e}"[:160]
    else:
        err = float(np.linalg.norm(np.asarray(res.pose.center) - C))
        std_c = math.sqrt(sum(res.std[a] ** 2 for a in ("x", "y", "z")))
        inl = np.ones(opt.circle_m, dtype=bool)
        inl[bad] = False
        rec.update(
            returned=True,
            center_err_m=err,
            std_center_m=std_c,
            z_center=err / std_c if std_c > 0 else math.inf,
            # Exact consensus and an error within 3 reported sigmas (the geometry
            # sets the precision: ~6 m per px here, so no fixed metre tolerance).
            success=bool(np.array_equal(res.inliers, inl) and err <= 3.0 * std_c),
            n_alternatives=len(res.alternatives),
            triples=int(res.trials),
            positions=int(res.positions_considered),
        )
    rec["runtime_s"] = time.perf_counter() - t0
    return rec


def run_danger(
    trials: int,
    seed: int,
    options: DangerOptions | None = None,
    *,
    progress: Any = None,
    start: int = 0,
    **shortcuts: Any,
) -> list[Record]:
    """The ``danger`` suite (see the module docstring): trials ``start`` to
    ``start + trials - 1``, the Figure 5 records only in the chunk that starts at 0.
    Settings: :class:`DangerOptions` (or its fields as keywords)."""
    from .camera import Camera

    opt = merge_options(DangerOptions, options, shortcuts, "run_danger")
    out = _fig5_records() if start == 0 else []  # trial-independent: once per run
    total = trials * (len(opt.ratios) + len(opt.circle_ratios) + 1)
    done = 0
    for i in range(start, start + trials):
        t = _draw_trial(i, seed + i, opt)
        for s in opt.ratios:
            out += _cylinder_records(t, s, opt)
            done += 1
            if progress:
                progress("danger", done, total)
        # The full problem: landmarks on one circle (or spread over the disc, the control).
        cam = Camera(focal_px=opt.focal_px, size=(2000, 2000))
        for layout, svals in (("circle", opt.circle_ratios), ("disc", (1.0,))):
            for s in svals:
                out.append(_circle_record(t, layout, s, opt, cam))
                done += 1
                if progress:
                    progress("danger", done, total)
    return out


def _fig5_table(rs: list[Record]) -> Any:
    """Figure 5: per P3P method, the solutions returned and the paper's found among them."""
    from .regress import Table, _fmt, _select

    return Table(
        "Figure 5 (the paper's tetrahedron: four solutions, legs (4,4,4) and L rotated about "
        "each side, which shortens the opposite leg to 1)",
        ["method", "solutions returned", "paper's solutions found", "legs (LA/LB/LC)"],
        [
            [r["method"], _fmt(r["n_solutions"]), f"{r['paper_solutions_found']}/4", r["legs"]]
            for r in _select(rs, group="fig5")
        ],
    )


def _cylinder_table(cyl: list[Record], ratios: list[float]) -> Any:
    """Per distance s from the circumcentre: solutions of both solvers, conditioning, and
    Lambda Twist on the noisy rays."""
    from .regress import Table, _fmt, _median, _rate

    rows = []
    for s in ratios:
        g = [r for r in cyl if r["ratio"] == s and r["method"] == "lambda-twist"]
        gf = [r for r in cyl if r["ratio"] == s and r["method"] == "fischler-bolles"]
        rows.append(
            [
                f"{s:g}",
                str(len(g)),
                _fmt(float(np.mean([r["n_solutions"] for r in g])), 2),
                _fmt(float(np.mean([r["n_solutions"] for r in gf])), 2),
                _fmt(_median(r.get("companion_m", math.nan) for r in g), 3),
                _fmt(_median(r["std_per_px_m"] for r in g), 3),
                _fmt(_median(r.get("err_noisy_m", math.nan) for r in g), 3),
                _rate(g, "returned"),
                _rate(g, "success"),
            ]
        )
    noise = f"{float(cyl[0]['noise_px']):g} px" if cyl else "-"
    return Table(
        "Camera at s x circumradius from the circumcentre (s = 1: on the danger cylinder); "
        "medians over the random triangles",
        [
            "s",
            "trials",
            "solutions (Lambda Twist)",
            "solutions (Fischler-Bolles)",
            "true-to-companion distance (m)",
            "first-order centre std per px (m)",
            f"centre error with {noise} noise (m)",
            "noisy: any solution",
            "noisy: within 3 std",
        ],
        rows,
    )


def _resect_table(rs: list[Record]) -> Any:
    """The full problem: per layout and s, how resect reported it."""
    from .regress import Column, _column_table, _fmt, _median, _rate, _select

    groups = []
    for layout in ("circle", "disc"):
        g_all = _select(rs, group=layout)
        for s in sorted({float(r["ratio"]) for r in g_all}):
            groups.append([r for r in g_all if r["ratio"] == s])

    def median(key: str, nd: int) -> Callable[[list[Record]], str]:
        return lambda g: _fmt(_median(r.get(key, math.nan) for r in g), nd)

    columns: list[Column] = [
        ("layout", lambda g: g[0]["group"]),
        ("s", lambda g: f"{float(g[0]['ratio']):g}"),
        ("trials", lambda g: str(len(g))),
        ("returned", lambda g: _rate(g, "returned")),
        ("success (exact set, err <= 3 std)", lambda g: _rate(g, "success")),
        ("median centre err (m)", median("center_err_m", 3)),
        ("median reported centre std (m)", median("std_center_m", 3)),
        ("first-order std per px, all landmarks (m)", median("std_per_px_m", 3)),
        (
            "mean alternatives reported",
            lambda g: _fmt(float(np.mean([r.get("n_alternatives", 0) for r in g])), 2),
        ),
        ("median triples", median("triples", 1)),
    ]
    return _column_table(
        "The whole problem: landmarks on one circle (every triple shares one danger cylinder) "
        "or spread over the disc, 2 gross errors, solved by resect",
        columns,
        groups,
    )


def _plot_solutions(ax: Any, cyl: list[Record], ratios: list[float]) -> None:
    """Panel: mean real P3P solutions against s - 1, exact and noisy rays, both solvers."""
    sm1 = [s - 1.0 for s in ratios]
    for meth, mk in (("lambda-twist", "o"), ("fischler-bolles", "s")):
        for key, ls, lab in (
            ("n_solutions", "-", "exact rays"),
            ("n_solutions_noisy", "--", "noisy rays"),
        ):
            ns = [
                float(np.mean([r[key] for r in cyl if r["ratio"] == s and r["method"] == meth]))
                for s in ratios
            ]
            ax.plot(sm1, ns, marker=mk, ms=3, ls=ls, label=f"{meth}, {lab}")
    ax.set_xscale("symlog", linthresh=0.01)
    ax.axvline(0.0, color="r", lw=0.8)
    ax.set_xlabel("s - 1 (s = distance from circumcentre / circumradius)")
    ax.set_ylabel("mean real P3P solutions")
    ax.legend(fontsize=6)


def _plot_conditioning(ax: Any, cyl: list[Record]) -> None:
    """Panel: centre std per px and companion distance against the distance to the cylinder,
    with the 1 / |s - 1| law fitted to the middle range."""
    lt = [r for r in cyl if r["method"] == "lambda-twist" and r["ratio"] != 1.0]
    dist = np.array([abs(float(r["ratio"]) - 1.0) for r in lt])
    std = np.array([float(r["std_per_px_m"]) for r in lt])
    comp = np.array([float(r.get("companion_m", math.nan)) for r in lt])
    ax.loglog(dist, std, ".", ms=3, label="first-order centre std per px (m)")
    ax.loglog(dist, comp, "x", ms=3, label="true-to-companion distance (m)")
    ok = (dist > 0.005) & (dist < 0.3) & np.isfinite(std)
    if ok.any():
        k = float(np.exp(np.median(np.log(std[ok] * dist[ok]))))
        xs = np.logspace(-2.2, 0, 20)
        ax.loglog(xs, k / xs, "k--", lw=1, label="~ 1 / |s - 1|")
    ax.set_xlabel("|s - 1| (distance to the danger cylinder / r)")
    ax.set_ylabel("metres")
    ax.legend(fontsize=6)


def _plot_circle(ax: Any, rs: list[Record]) -> None:
    """Panel: resect's reported centre std and centre error against s, landmarks on a circle."""
    from .regress import _median, _select

    g = _select(rs, group="circle")
    sv = sorted({float(r["ratio"]) for r in g})
    ax.plot(
        sv, [_median(r.get("std_center_m", math.nan) for r in g if r["ratio"] == s) for s in sv],
        "o-", label="resect: reported centre std",
    )  # fmt: skip
    ax.plot(
        sv, [_median(r.get("center_err_m", math.nan) for r in g if r["ratio"] == s) for s in sv],
        "s--", label="resect: centre error",
    )  # fmt: skip
    ax.set_ylim(bottom=0)
    ax.axvline(1.0, color="r", lw=0.8)
    ax.set_xlabel("s (12 landmarks on one circle)")
    ax.set_ylabel("metres (median)")
    ax.legend(fontsize=6)


#: The danger section's paragraphs: what Figures 3 and 5 show, and how georeg reports it.
_DANGER_TEXT = [
    "Figure 5 of the paper shows that P3P can have four solutions; Figure 3's principle "
    "(a centre of perspective on the circle through the control points sees them under "
    "the same angles) is behind its P4P/P5P examples (Figures 6 and 7, whose coordinates are "
    "only drawn, not printed, so they are not rebuilt here) and behind the 'danger "
    "cylinder' of P3P: with the camera on the vertical cylinder through the circumcircle "
    "of the landmark triangle, two solutions merge and the pose is not determined to first "
    "order.",
    "How georeg reports it: p3p returns every real solution (two of them close together "
    "near s = 1, or none when noise makes that pair complex); resect turns each into a "
    "hypothesis with its first-order covariance, so a hypothesis from a triple near its "
    "cylinder has wide error ellipses rather than a confident wrong consensus, and the "
    "final least squares on all consensus members (which do not share that cylinder "
    "unless they all lie on one circle) reports the pose's own std.",
]


def section_danger(records: list[Record]) -> Any:
    """The report section of the ``danger`` suite."""
    from .regress import Section, _plt, _png, _select

    rs = _select(records, suite="danger")
    cyl = _select(rs, group="cylinder")
    ratios = sorted({float(r["ratio"]) for r in cyl})
    tables = [_fig5_table(rs), _cylinder_table(cyl, ratios), _resect_table(rs)]
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    _plot_solutions(axes[0], cyl, ratios)
    _plot_conditioning(axes[1], cyl)
    _plot_circle(axes[2], rs)
    fig.tight_layout()
    return Section(
        "Beyond the paper: the danger cylinder and the ambiguous P3P configurations",
        list(_DANGER_TEXT),
        tables,
        [("danger.png", "P3P solutions, conditioning and resect near the danger cylinder",
          _png(fig))],
    )  # fmt: skip
