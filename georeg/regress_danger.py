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
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = ["run_danger", "section_danger", "fig5_problem", "look_at", "centre_std_per_px"]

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


def run_danger(
    trials: int,
    seed: int,
    *,
    ratios: tuple[float, ...],
    height_m: float,
    radius_m: float,
    focal_px: float,
    noise_px: float,
    circle_ratios: tuple[float, ...],
    circle_m: int,
    circle_gross: int,
    progress: Any = None,
    start: int = 0,
) -> list[Record]:
    """The ``danger`` suite (see the module docstring): trials ``start`` to
    ``start + trials - 1``, the Figure 5 records only in the chunk that starts at 0."""
    from .camera import Camera
    from .errors import GeoregError
    from .pnp.resect import resect

    out = _fig5_records() if start == 0 else []  # trial-independent: once per run
    total = trials * (len(ratios) + len(circle_ratios) + 1)
    done = 0
    for i in range(start, start + trials):
        s_i = seed + i
        rng = np.random.default_rng([s_i, 7])
        P = _triangle(rng, radius_m)
        o, r = _circumcircle(P)
        az = rng.uniform(0, 2 * math.pi)
        noise = rng.normal(0.0, noise_px, (3, 2))
        for s in ratios:
            C = o + np.array([s * r * math.cos(az), s * r * math.sin(az), height_m])
            R = look_at(C, P.mean(axis=0))
            std = centre_std_per_px(R, C, P, focal_px)
            F = _bearings(R, C, P)
            uv = _project(R, C, P, focal_px) + noise
            Fn = np.column_stack([uv / focal_px, np.ones(3)])
            for method in ("lambda-twist", "fischler-bolles"):
                rec = _rec("cylinder", method, i, s_i, float(s))
                cs = _solve(method, P, F)
                d = [float(np.linalg.norm(c - C)) for c in cs]
                rec["n_solutions"] = len(cs)
                rec["circumradius_m"] = r
                rec["std_per_px_m"] = std
                rec["noise_px"] = noise_px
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
                    rec["success"] = bool(e < 3.0 * noise_px * std + 1e-6)
                out.append(rec)
            done += 1
            if progress:
                progress("danger", done, total)
        # The full problem: landmarks on one circle (or spread over the disc, the control).
        cam = Camera(focal_px=focal_px, size=(2000, 2000))
        for layout, svals in (("circle", circle_ratios), ("disc", (1.0,))):
            for s in svals:
                rng2 = np.random.default_rng([s_i, 11])
                ang = np.sort(rng2.uniform(0, 2 * math.pi, circle_m))
                rad = radius_m * (np.ones(circle_m) if layout == "circle" else
                                  np.sqrt(rng2.uniform(0.05, 1.0, circle_m)))  # fmt: skip
                X = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(circle_m)])
                C = np.array([s * radius_m * math.cos(az), s * radius_m * math.sin(az), height_m])
                R = look_at(C, np.zeros(3))
                uv = _project(R, C, X, focal_px) + rng2.normal(0, noise_px, (circle_m, 2))
                bad = rng2.choice(circle_m, circle_gross, replace=False)
                dirs = rng2.normal(size=(circle_gross, 2))
                dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
                uv[bad] += dirs * rng2.uniform(15.0, 40.0, (circle_gross, 1))
                uv += np.asarray(cam.pp)
                rec = _rec(layout, "resect", i, s_i, float(s))
                rec["std_per_px_m"] = centre_std_per_px(R, C, X, focal_px)
                t0 = time.perf_counter()
                try:
                    res = resect(X, uv, cam, sigma_px=noise_px, seed=s_i)
                except GeoregError as e:
                    rec["error"] = f"{type(e).__name__}: {e}"[:160]
                else:
                    err = float(np.linalg.norm(np.asarray(res.pose.center) - C))
                    std_c = math.sqrt(sum(res.std[a] ** 2 for a in ("x", "y", "z")))
                    inl = np.ones(circle_m, dtype=bool)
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
                out.append(rec)
                done += 1
                if progress:
                    progress("danger", done, total)
    return out


def section_danger(records: list[Record]) -> Any:
    """The report section of the ``danger`` suite."""
    from .regress import Section, Table, _fmt, _median, _plt, _png, _rate, _select

    rs = _select(records, suite="danger")
    fig5 = _select(rs, group="fig5")
    t5 = Table(
        "Figure 5 (the paper's tetrahedron: four solutions, legs (4,4,4) and L rotated about "
        "each side, which shortens the opposite leg to 1)",
        ["method", "solutions returned", "paper's solutions found", "legs (LA/LB/LC)"],
        [
            [r["method"], _fmt(r["n_solutions"]), f"{r['paper_solutions_found']}/4", r["legs"]]
            for r in fig5
        ],
    )
    cyl = _select(rs, group="cylinder")
    ratios = sorted({float(r["ratio"]) for r in cyl})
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
    tc = Table(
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
    crow = []
    for layout in ("circle", "disc"):
        g_all = _select(rs, group=layout)
        for s in sorted({float(r["ratio"]) for r in g_all}):
            g = [r for r in g_all if r["ratio"] == s]
            crow.append(
                [
                    layout,
                    f"{s:g}",
                    str(len(g)),
                    _rate(g, "returned"),
                    _rate(g, "success"),
                    _fmt(_median(r.get("center_err_m", math.nan) for r in g), 3),
                    _fmt(_median(r.get("std_center_m", math.nan) for r in g), 3),
                    _fmt(_median(r["std_per_px_m"] for r in g), 3),
                    _fmt(float(np.mean([r.get("n_alternatives", 0) for r in g])), 2),
                    _fmt(_median(r.get("triples", math.nan) for r in g), 1),
                ]
            )
    tr = Table(
        "The whole problem: landmarks on one circle (every triple shares one danger cylinder) "
        "or spread over the disc, 2 gross errors, solved by resect",
        [
            "layout",
            "s",
            "trials",
            "returned",
            "success (exact set, err <= 3 std)",
            "median centre err (m)",
            "median reported centre std (m)",
            "first-order std per px, all landmarks (m)",
            "mean alternatives reported",
            "median triples",
        ],
        crow,
    )
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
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
            axes[0].plot(sm1, ns, marker=mk, ms=3, ls=ls, label=f"{meth}, {lab}")
    axes[0].set_xscale("symlog", linthresh=0.01)
    axes[0].axvline(0.0, color="r", lw=0.8)
    axes[0].set_xlabel("s - 1 (s = distance from circumcentre / circumradius)")
    axes[0].set_ylabel("mean real P3P solutions")
    axes[0].legend(fontsize=6)
    lt = [r for r in cyl if r["method"] == "lambda-twist" and r["ratio"] != 1.0]
    dist = np.array([abs(float(r["ratio"]) - 1.0) for r in lt])
    std = np.array([float(r["std_per_px_m"]) for r in lt])
    comp = np.array([float(r.get("companion_m", math.nan)) for r in lt])
    axes[1].loglog(dist, std, ".", ms=3, label="first-order centre std per px (m)")
    axes[1].loglog(dist, comp, "x", ms=3, label="true-to-companion distance (m)")
    ok = (dist > 0.005) & (dist < 0.3) & np.isfinite(std)
    if ok.any():
        k = float(np.exp(np.median(np.log(std[ok] * dist[ok]))))
        xs = np.logspace(-2.2, 0, 20)
        axes[1].loglog(xs, k / xs, "k--", lw=1, label="~ 1 / |s - 1|")
    axes[1].set_xlabel("|s - 1| (distance to the danger cylinder / r)")
    axes[1].set_ylabel("metres")
    axes[1].legend(fontsize=6)
    g = _select(rs, group="circle")
    sv = sorted({float(r["ratio"]) for r in g})
    axes[2].plot(
        sv, [_median(r.get("std_center_m", math.nan) for r in g if r["ratio"] == s) for s in sv],
        "o-", label="resect: reported centre std",
    )  # fmt: skip
    axes[2].plot(
        sv, [_median(r.get("center_err_m", math.nan) for r in g if r["ratio"] == s) for s in sv],
        "s--", label="resect: centre error",
    )  # fmt: skip
    axes[2].set_ylim(bottom=0)
    axes[2].axvline(1.0, color="r", lw=0.8)
    axes[2].set_xlabel("s (12 landmarks on one circle)")
    axes[2].set_ylabel("metres (median)")
    axes[2].legend(fontsize=6)
    fig.tight_layout()
    text = [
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
    return Section(
        "Beyond the paper: the danger cylinder and the ambiguous P3P configurations",
        text,
        [t5, tc, tr],
        [("danger.png", "P3P solutions, conditioning and resect near the danger cylinder",
          _png(fig))],
    )  # fmt: skip
