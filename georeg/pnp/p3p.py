"""Perspective-3-point solvers: Fischler & Bolles (1980) Appendix A, Lambda Twist, Kneip.

Given three map points and the camera-frame directions of the rays towards them, find every
camera pose (up to four) that sees the points along those rays, in front of the camera.

Methods
-------
``"fischler-bolles"``
    The closed form of Appendix A.a: the biquadratic [A18]-[A23] in ``x = b / a`` (roots by
    the eigenvalues of its companion matrix), the legs by [A24]-[A28] (with the ``m'q = mq'``
    branch [A27] checked against [A3]), a Gauss-Newton polish of the legs (not in the paper;
    see :func:`p3p_fischler_bolles_batch`), the centre of perspective by the plane
    construction of A.d and the orientation by aligning the three rays: the image-plane
    construction at the end of A.d fixes the rotation that carries the world rays CP->control
    point onto the camera rays, which is what the (least-squares, SVD) ray alignment computes.
``"iterative"``
    Appendix A.c: slide vertex A down its leg, place B and C on theirs at distances Rab and Rac
    (four branches), and find every zero of the BC-length mismatch by a fine scan followed by
    bisection (see :func:`iterative_legs`). Slow (milliseconds), very robust; the paper's own
    reference method.
``"lambda-twist"``
    Persson & Nordberg, "Lambda Twist: an accurate fast robust perspective three point (P3P)
    solver", ECCV 2018: diagonalise the pencil of the two homogeneous conics in the leg lengths,
    split its degenerate member into two lines, intersect with one conic, refine the legs by
    Gauss-Newton. The default (see ``bench/bench_p3p.py`` for the measurements).
``"kneip"``
    Kneip, Scaramuzza & Siegwart, CVPR 2011: a quartic in an angle of intermediate frames,
    giving centre and orientation directly. Misses solutions that share that angle (two of
    the four of Figure 5).

All methods work in coordinates recentred on the triple's centroid (UTM-sized coordinates would
otherwise cost ~6 digits). Lambda Twist and the iterative method turn legs into a pose by
:func:`pose_from_legs` (the rotation between the orthonormal frames of the world and camera
triangles); leg equations are refined in the difference-vector form ``|l_i f_i - l_j f_j|^2``,
which does not cancel for nearly parallel rays.

Conventions are those of :class:`georeg.Pose`: ``x_cam = R @ (X - center)``, camera x right,
y down, z forward; bearings need not be unit vectors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Pose
from ..errors import DegenerateInputError, InputError
from . import _kernels

__all__ = [
    "P3PMethod",
    "p3p",
    "p3p_batch",
    "p3p_batch_reference",
    "p3p_fischler_bolles_batch",
    "p3p_kneip_batch",
    "fischler_bolles_quartic",
    "fischler_bolles_legs",
    "iterative_legs",
    "center_from_legs",
    "pose_from_legs",
    "DEFAULT_METHOD",
]

P3PMethod = Literal["fischler-bolles", "iterative", "lambda-twist", "kneip"]
#: Chosen from ``bench/bench_p3p.py`` (2 x 10^4 problems per family): Lambda Twist is the
#: fastest batched solver (~5-7 us/triple vs ~10 Kneip, ~60-100 Fischler-Bolles) and misses
#: the true pose least often among the fast ones (0 in general/aerial scenes, 1e-4 for a 1.5
#: degree field of view or nearly collinear triples, against 1e-3 to 1.4e-2 for the others).
DEFAULT_METHOD: P3PMethod = "lambda-twist"

F64 = NDArray[np.float64]

# Relative residual of [A1]-[A3] above which a candidate leg triple is rejected.
_LEG_TOL = 1e-6


# ----------------------------------------------------------------------------------------
# small batched linear-algebra helpers
# ----------------------------------------------------------------------------------------
def _dot(a: F64, b: F64) -> F64:
    return np.einsum("...i,...i->...", a, b)


def _normalize(v: F64) -> F64:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _solve3(J: F64, r: F64) -> tuple[F64, F64]:
    """Cramer's rule for batched 3x3 systems ``J x = r`` (never raises on singular J)."""
    c1, c2, c3 = J[..., :, 0], J[..., :, 1], J[..., :, 2]
    c23 = np.cross(c2, c3)
    det = _dot(c1, c23)
    safe = np.where(det != 0, det, 1.0)
    x = (
        np.stack([_dot(r, c23), _dot(c1, np.cross(r, c3)), _dot(c1, np.cross(c2, r))], axis=-1)
        / safe[..., None]
    )
    return x, det


# ----------------------------------------------------------------------------------------
# input handling
# ----------------------------------------------------------------------------------------
def _checked_arrays(*named: tuple[str, ArrayLike, tuple[int, ...]]) -> list[F64]:
    """Each ``(name, value, shape)`` as a float array; every shape is checked before any value,
    so a wrong shape is reported ahead of a NaN in another input (p3p, p4p)."""
    arrays = [np.asarray(value, dtype=float) for _, value, _ in named]
    for (name, _, shape), a in zip(named, arrays, strict=True):
        if a.shape != shape:
            raise InputError(f"{name} must have shape {shape}, got {a.shape}")
    for (name, _, _), a in zip(named, arrays, strict=True):
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} contain NaN or inf")
    return arrays


def _check_triple(world_points: ArrayLike, bearings: ArrayLike) -> tuple[F64, F64]:
    X, F = _checked_arrays(("world_points", world_points, (3, 3)), ("bearings", bearings, (3, 3)))
    nf = np.linalg.norm(F, axis=1)
    if np.any(nf == 0):
        raise InputError(f"bearings contain a zero vector (row {int(np.argmin(nf))})")
    Xc = X - X.mean(axis=0)
    scale = np.abs(Xc).max()
    area2 = np.linalg.norm(np.cross(Xc[1] - Xc[0], Xc[2] - Xc[0]))
    if scale == 0 or area2 <= 1e-10 * scale * scale:
        raise DegenerateInputError("world_points are collinear or coincident")
    Fn = F / nf[:, None]
    if abs(np.linalg.det(Fn)) < 1e-14:
        raise DegenerateInputError("bearings are coplanar (the three rays span a plane)")
    return X, Fn


def _triangle_data(Xc: F64, F: F64) -> tuple[F64, ...]:
    """Side lengths and ray cosines with the paper's names (batched over leading axes)."""
    A, B, C = Xc[..., 0, :], Xc[..., 1, :], Xc[..., 2, :]
    fa, fb, fc = F[..., 0, :], F[..., 1, :], F[..., 2, :]
    Rab = np.linalg.norm(A - B, axis=-1)
    Rac = np.linalg.norm(A - C, axis=-1)
    Rbc = np.linalg.norm(B - C, axis=-1)
    return Rab, Rac, Rbc, _dot(fa, fb), _dot(fa, fc), _dot(fb, fc)


# ----------------------------------------------------------------------------------------
# pose from legs (shared by all methods)
# ----------------------------------------------------------------------------------------
def _frame(P: F64) -> F64:
    """Orthonormal frame (columns) of triangles P (..., 3, 3): e1 along P1P2, e3 normal."""
    d1 = P[..., 1, :] - P[..., 0, :]
    d2 = P[..., 2, :] - P[..., 0, :]
    e1 = _normalize(d1)
    e3 = _normalize(np.cross(d1, d2))
    e2 = np.cross(e3, e1)
    return np.stack([e1, e2, e3], axis=-1)


def pose_from_legs(Xc: ArrayLike, F: ArrayLike, legs: ArrayLike) -> tuple[F64, F64]:
    """World->camera rotation and centre from the three legs (batched).

    The camera-frame points ``legs[i] * F[i]`` and the world points form congruent triangles
    when the legs solve [A1]-[A3]; the rotation is the one carrying the world triangle's
    orthonormal frame onto the camera triangle's, and the centre follows from the centroids.

    Parameters
    ----------
    Xc : (..., 3, 3) array
        World points (rows), metres (preferably recentred).
    F : (..., 3, 3) array
        Unit bearings (rows).
    legs : (..., 3) array
        Distances from the centre of perspective to the three points, metres.

    Returns
    -------
    R : (..., 3, 3) array
    C : (..., 3) array
    """
    Xc = np.asarray(Xc, dtype=float)
    F = np.asarray(F, dtype=float)
    legs = np.asarray(legs, dtype=float)
    Y = legs[..., :, None] * F
    R = _frame(Y) @ np.swapaxes(_frame(Xc), -1, -2)
    C = Xc.mean(axis=-2) - np.einsum("...ji,...j->...i", R, Y.mean(axis=-2))
    return R, C


# ----------------------------------------------------------------------------------------
# Fischler & Bolles, Appendix A.a
# ----------------------------------------------------------------------------------------
def fischler_bolles_quartic(
    Rab: ArrayLike,
    Rac: ArrayLike,
    Rbc: ArrayLike,
    cos_ab: ArrayLike,
    cos_ac: ArrayLike,
    cos_bc: ArrayLike,
) -> F64:
    """Coefficients [G4, G3, G2, G1, G0] of the biquadratic [A18] in ``x = b / a``.

    Parameters
    ----------
    Rab, Rac, Rbc : float or array (...)
        Sides of the control-point triangle (any length unit).
    cos_ab, cos_ac, cos_bc : float or array (...)
        Cosines of the face angles at the centre of perspective.

    Returns
    -------
    (5,) or (..., 5) array
        [A19]-[A23], highest degree first (``numpy.roots`` order).
    """
    Rab, Rac, Rbc = (np.asarray(v, dtype=float) for v in (Rab, Rac, Rbc))
    cab, cac, cbc = (np.asarray(v, dtype=float) for v in (cos_ab, cos_ac, cos_bc))
    K1 = Rbc**2 / Rac**2  # [A10]
    K2 = Rbc**2 / Rab**2
    G4 = (K1 * K2 - K1 - K2) ** 2 - 4 * K1 * K2 * cbc**2  # [A19]
    G3 = 4 * (K1 * K2 - K1 - K2) * K2 * (1 - K1) * cab + 4 * K1 * cbc * (  # [A20]
        (K1 * K2 + K2 - K1) * cac + 2 * K2 * cab * cbc
    )
    G2 = (  # [A21]
        (2 * K2 * (1 - K1) * cab) ** 2
        + 2 * (K1 * K2 + K1 - K2) * (K1 * K2 - K1 - K2)
        + 4
        * K1
        * ((K1 - K2) * cbc**2 + (1 - K2) * K1 * cac**2 - 2 * K2 * (1 + K1) * cab * cac * cbc)
    )
    G1 = 4 * (K1 * K2 + K1 - K2) * K2 * (1 - K1) * cab + 4 * K1 * (  # [A22]
        (K1 * K2 - K1 + K2) * cac * cbc + 2 * K1 * K2 * cab * cac**2
    )
    G0 = (K1 * K2 + K1 - K2) ** 2 - 4 * K1**2 * K2 * cac**2  # [A23]
    return np.stack([G4, G3, G2, G1, G0], axis=-1)


def _quartic_real_roots(G: F64, imag_tol: float = 1e-6) -> tuple[F64, NDArray[np.bool_]]:
    """Real roots (..., 4) of quartics G (..., 5) via batched companion eigenvalues."""
    shape = G.shape[:-1]
    G = G.reshape(-1, 5)
    lead = G[:, 0]
    scale = np.abs(G).max(axis=1)
    ok = np.all(np.isfinite(G), axis=1) & (np.abs(lead) > 1e-13 * scale)
    Gn = np.where(ok[:, None], G / np.where(ok, lead, 1.0)[:, None], 0.0)
    comp = np.zeros((G.shape[0], 4, 4))
    comp[:, 0, :] = -Gn[:, 1:]
    comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1.0
    ev = np.linalg.eigvals(comp)
    x = ev.real
    # Double roots (Figure 5 has one) come out as a pair perturbed by ~sqrt(eps): accept a
    # small imaginary part; the leg check [A1]-[A3] downstream rejects anything spurious.
    real = ok[:, None] & (np.abs(ev.imag) <= imag_tol * np.maximum(1.0, np.abs(x)))
    # Two Newton steps polish simple roots; a step is kept only if |G(x)| decreases.
    for _ in range(2):
        p = ((((Gn[:, :1] * x + Gn[:, 1:2]) * x + Gn[:, 2:3]) * x) + Gn[:, 3:4]) * x + Gn[:, 4:5]
        dp = ((4 * Gn[:, :1] * x + 3 * Gn[:, 1:2]) * x + 2 * Gn[:, 2:3]) * x + Gn[:, 3:4]
        xn = x - p / np.where(dp != 0, dp, 1.0)
        pn = ((((Gn[:, :1] * xn + Gn[:, 1:2]) * xn + Gn[:, 2:3]) * xn) + Gn[:, 3:4]) * xn + Gn[
            :, 4:5
        ]
        x = np.where((dp != 0) & (np.abs(pn) < np.abs(p)), xn, x)
    roots = np.asarray(x, dtype=np.float64).reshape(shape + (4,))
    return roots, real.reshape(shape + (4,))


def _leg_residual(legs: F64, Rab: F64, Rac: F64, Rbc: F64, cab: F64, cac: F64, cbc: F64) -> F64:
    """Largest relative residual of [A1]-[A3] for leg triples (..., n, 3)."""
    a, b, c = legs[..., 0], legs[..., 1], legs[..., 2]
    e = [
        (a * a + b * b - 2 * a * b * cab[..., None] - Rab[..., None] ** 2) / Rab[..., None] ** 2,
        (a * a + c * c - 2 * a * c * cac[..., None] - Rac[..., None] ** 2) / Rac[..., None] ** 2,
        (b * b + c * c - 2 * b * c * cbc[..., None] - Rbc[..., None] ** 2) / Rbc[..., None] ** 2,
    ]
    return np.maximum(np.maximum(np.abs(e[0]), np.abs(e[1])), np.abs(e[2]))


def _dedupe(legs: F64, valid: NDArray[np.bool_], rtol: float = 1e-6) -> NDArray[np.bool_]:
    """Mark later copies of the same leg triple (..., n, 3) invalid."""
    n = legs.shape[-2]
    scale = np.abs(legs).max(axis=(-1, -2), keepdims=True)[..., 0]
    valid = valid.copy()
    for i in range(1, n):
        d = np.abs(legs[..., :i, :] - legs[..., i : i + 1, :]).max(axis=-1)
        same = (d <= rtol * scale) & valid[..., :i]
        valid[..., i] &= ~np.any(same, axis=-1)
    return valid


def _compact(
    valid: NDArray[np.bool_], *arrays: F64, n: int = 4
) -> tuple[NDArray[np.bool_], list[F64]]:
    """Move valid entries of axis 1 to the front and keep the first ``n`` (arrays (k, m, ...))."""
    order = np.argsort(~valid, axis=1, kind="stable")[:, :n]
    out = []
    for a in arrays:
        idx = order.reshape(order.shape + (1,) * (a.ndim - 2))
        out.append(np.take_along_axis(a, idx, axis=1))
    return np.take_along_axis(valid, order, axis=1), out


def _fb_legs_batch(
    Rab: F64, Rac: F64, Rbc: F64, cab: F64, cac: F64, cbc: F64, loose: bool = False
) -> tuple[F64, NDArray[np.bool_], F64]:
    """Leg triples (k, 12, 3), validity (k, 12) and the quartic roots (k, 4), [A18]-[A28].

    ``loose`` widens the acceptance of nearly-real roots and of [A3] residuals for callers that
    polish the legs afterwards (clustered roots of an ill-conditioned [A18] are then recovered).
    """
    G = fischler_bolles_quartic(Rab, Rac, Rbc, cab, cac, cbc)
    x, real = _quartic_real_roots(G, 1e-2 if loose else 1e-6)
    K1 = (Rbc**2 / Rac**2)[:, None]
    K2 = (Rbc**2 / Rab**2)[:, None]
    cab_, cac_, cbc_ = cab[:, None], cac[:, None], cbc[:, None]
    root_ok = real & (x > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = Rab[:, None] / np.sqrt(x * x - 2 * x * cab_ + 1)  # [A24]
        b = a * x  # [A25]
        # [A11] / [A12] in the form [A13] / [A14].
        m, p, q = 1 - K1, 2 * (K1 * cac_ - x * cbc_), x * x - K1
        mp, pp, qp = np.ones_like(x), -2 * x * cbc_, x * x * (1 - K2) + 2 * x * K2 * cab_ - K2
        den = m * qp - mp * q
        den_scale = np.abs(m * qp) + np.abs(mp) * (x * x + K1) + 1e-300
        y26 = (pp * q - p * qp) / np.where(den != 0, den, 1.0)  # [A26]
        disc = cac_**2 + (Rac[:, None] ** 2 - a * a) / (a * a)
        sq = np.sqrt(np.maximum(disc, 0.0))
        y27 = np.stack([cac_ + sq, cac_ - sq], axis=-1)  # [A27]
    near = np.abs(den) < 1e-5 * den_scale
    ys = np.concatenate([y26[..., None], y27], axis=-1)  # (k, 4, 3)
    use = np.stack([np.abs(den) > 1e-13 * den_scale, near & (disc >= 0), near & (disc >= 0)], -1)
    aa = np.broadcast_to(a[..., None], ys.shape)
    legs = np.stack([aa, np.broadcast_to(b[..., None], ys.shape), ys * aa], axis=-1)  # [A28]
    legs = legs.reshape(len(Rab), 12, 3)
    valid = (root_ok[..., None] & use).reshape(len(Rab), 12)
    valid &= np.all(np.isfinite(legs), axis=-1) & np.all(legs > 0, axis=-1)
    legs = np.where(valid[..., None], legs, 1.0)
    # [A3] check: strict for [A27] candidates and for [A26] ones whose denominator is nearly
    # zero; a loose sanity bound otherwise, since [A26] loses digits near double roots of [A18]
    # (the residual then measures that loss, not a wrong branch).
    res = _leg_residual(legs, Rab, Rac, Rbc, cab, cac, cbc)
    strict = np.broadcast_to(near[..., None], ys.shape).reshape(len(Rab), 12)
    if loose:
        valid &= res < 0.1
    else:
        valid &= np.where(strict, res < _LEG_TOL, res < 1e-3)
    return legs, valid, x


def fischler_bolles_legs(
    Rab: float, Rac: float, Rbc: float, cos_ab: float, cos_ac: float, cos_bc: float
) -> list[tuple[float, float, float]]:
    """All positive leg triples (a, b, c) of the perspective tetrahedron, Appendix A.a.

    Roots of [A18] give ``x``; [A24] ``a``, [A25] ``b``, [A26] ``y`` (or, when ``m'q = mq'``,
    the two values of [A27], accepted only if they satisfy [A3]) and [A28] ``c``.

    Parameters
    ----------
    Rab, Rac, Rbc : float
        Sides of the control-point triangle.
    cos_ab, cos_ac, cos_bc : float
        Cosines of the face angles at the centre of perspective.

    Returns
    -------
    list of (a, b, c)
        Distinct solutions (at most four), sorted by a, then b, then c.
    """
    args = [np.atleast_1d(np.asarray(v, dtype=float)) for v in (Rab, Rac, Rbc, cos_ab, cos_ac)]
    args.append(np.atleast_1d(np.asarray(cos_bc, dtype=float)))
    legs, valid, _ = _fb_legs_batch(args[0], args[1], args[2], args[3], args[4], args[5])
    valid = _dedupe(legs, valid)
    out = [tuple(float(v) for v in legs[0, i]) for i in range(legs.shape[1]) if valid[0, i]]
    return sorted(out)  # type: ignore[arg-type]


def center_from_legs(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    c: ArrayLike,
    bearings: ArrayLike | None = None,
) -> F64:
    """Centre of perspective L from the control points and the legs, Appendix A.d (batched).

    Planes P1 (normal to AB through L), P2 (normal to AC through L) and P3 (through A, B, C)
    meet at R, the foot of L on P3; ``|RL| = sqrt(a^2 - |AR|^2)`` and L = R +- |RL| n with
    n = AB x AC / |AB x AC|.

    Parameters
    ----------
    A, B, C : (..., 3) arrays
        Control points, metres.
    a, b, c : float or (...) arrays
        Legs |LA|, |LB|, |LC|, metres.
    bearings : (..., 3, 3) array, optional
        Camera-frame rays to A, B, C (rows). When given, the one candidate whose handedness
        matches the rays is returned: ``det[A-L, B-L, C-L]`` has the sign of ``det(bearings)``
        because a proper rotation and positive depths preserve orientation.

    Returns
    -------
    (..., 2, 3) array
        Both candidates [R + |RL| n, R - |RL| n] when ``bearings`` is None;
    (..., 3) array
        the consistent one otherwise.
    """
    A, B, C = (np.asarray(v, dtype=float) for v in (A, B, C))
    a, b, c = (np.asarray(v, dtype=float) for v in (a, b, c))
    AB, AC = B - A, C - A
    Rab, Rac = np.linalg.norm(AB, axis=-1), np.linalg.norm(AC, axis=-1)
    n1, n2 = AB / Rab[..., None], AC / Rac[..., None]
    # Law of cosines in faces LAB and LAC: projections AQ of LA onto AB and AC.
    aq1 = (a * a + Rab * Rab - b * b) / (2 * Rab)
    aq2 = (a * a + Rac * Rac - c * c) / (2 * Rac)
    nrm = np.cross(AB, AC)
    n3 = nrm / np.linalg.norm(nrm, axis=-1)[..., None]
    M = np.stack([n1, n2, n3], axis=-2)
    rhs = np.stack([_dot(n1, A) + aq1, _dot(n2, A) + aq2, _dot(n3, A)], axis=-1)
    Rp, _ = _solve3(M, rhs)
    rl = np.sqrt(np.maximum(a * a - np.sum((Rp - A) ** 2, axis=-1), 0.0))
    cands = np.stack([Rp + rl[..., None] * n3, Rp - rl[..., None] * n3], axis=-2)
    if bearings is None:
        return cands
    # L on the +n side gives det[A-L, B-L, C-L] = -|AB x AC| |RL| < 0.
    sgn = np.sign(np.linalg.det(np.asarray(bearings, dtype=float)))
    return np.where((sgn < 0)[..., None], cands[..., 0, :], cands[..., 1, :])


def _rotation_from_rays(U: F64, F: F64) -> F64:
    """Proper rotation R (..., 3, 3) minimising sum |F_i - R U_i|^2 (rows U, F (..., n, 3))."""
    H = np.einsum("...ni,...nj->...ij", F, U)
    Uh, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Uh @ Vt))
    D = np.ones(H.shape[:-1])
    D[..., 2] = np.where(d == 0, 1.0, d)
    return (Uh * D[..., None, :]) @ Vt


def p3p_fischler_bolles_batch(
    world: ArrayLike, bearings: ArrayLike, polish: bool = True
) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Batched Fischler-Bolles closed form (Appendix A.a + A.d). Same I/O as :func:`p3p_batch`.

    With ``polish`` (the default) the legs from [A24]-[A28] get five Gauss-Newton steps on
    [A1]-[A3] before A.d: near a double root of [A18], [A26] divides two small numbers and
    loses up to half the digits; the polish restores them. ``polish=False`` is the paper's
    arithmetic as printed (used by the benchmark).
    """
    X, F, offset = _prepare_batch(world, bearings)
    finite = np.all(np.isfinite(X), axis=(1, 2)) & np.all(np.isfinite(F), axis=(1, 2))
    X = np.where(finite[:, None, None], X, 0.0)
    F = np.where(finite[:, None, None], F, 0.0)
    k = X.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return _fb_pose_batch(X, F, offset, finite, k, polish)


def _fb_pose_batch(
    X: F64, F: F64, offset: F64, finite: NDArray[np.bool_], k: int, polish: bool
) -> tuple[F64, F64, NDArray[np.bool_]]:
    Rab, Rac, Rbc, cab, cac, cbc = _triangle_data(X, F)
    legs, valid, _ = _fb_legs_batch(Rab, Rac, Rbc, cab, cac, cbc, loose=polish)
    valid &= finite[:, None]
    if polish:
        sq = np.stack([Rab, Rac, Rbc], -1) ** 2
        s2 = np.where(sq.mean(-1) > 0, sq.mean(-1), 1.0)[:, None]
        legs, res = _refine_legs(legs / np.sqrt(s2)[..., None], F, sq / s2, 5)
        legs = legs * np.sqrt(s2)[..., None]
        valid &= res < _LEG_TOL
    else:
        res = _leg_residual(legs, Rab, Rac, Rbc, cab, cac, cbc)
    # Sort by residual before deduplicating so that the best copy of each solution survives.
    order = np.argsort(np.where(valid, res, np.inf), axis=1, kind="stable")
    legs = np.take_along_axis(legs, order[..., None], axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    valid, (legs,) = _compact(_dedupe(legs, valid, rtol=1e-5), legs)
    Xb = np.broadcast_to(X[:, None], (k, 4, 3, 3))
    Fb = np.broadcast_to(F[:, None], (k, 4, 3, 3))
    L = center_from_legs(
        Xb[..., 0, :], Xb[..., 1, :], Xb[..., 2, :], legs[..., 0], legs[..., 1], legs[..., 2], Fb
    )
    U = _normalize(Xb - L[..., None, :])
    R = _rotation_from_rays(U, Fb)
    return _finish(R, L, valid, X, F, offset)


# ----------------------------------------------------------------------------------------
# Appendix A.c: the iterative (sliding-vertex) method
# ----------------------------------------------------------------------------------------
def iterative_legs(
    Rab: float,
    Rac: float,
    Rbc: float,
    cos_ab: float,
    cos_ac: float,
    cos_bc: float,
    n_scan: int = 4096,
) -> list[tuple[float, float, float]]:
    """Leg triples by sliding vertex A down its leg (Appendix A.c, Figure 8).

    For A at distance ``a`` from L, B lies on LB at ``b = a cos_ab +- sqrt(Rab^2 - a^2 sin_ab^2)``
    and C likewise, giving four triangles with the right AB and AC; the solutions are the
    zeros of ``|BC|^2 - Rbc^2``. ``a`` is parametrised by ``t`` in (0, pi) as
    ``a = a_max sin t`` for the leg that limits ``a`` (so its two branches join smoothly at
    ``t = pi / 2``), scanned at ``n_scan`` points, and every sign change is bisected to
    machine precision. Tangential zeros (a double root within one branch) are missed.

    Returns
    -------
    list of (a, b, c)
        Distinct positive solutions, sorted.
    """
    sab = np.sqrt(max(1.0 - cos_ab * cos_ab, 0.0))
    sac = np.sqrt(max(1.0 - cos_ac * cos_ac, 0.0))
    if sab == 0 or sac == 0:
        return []
    swap = Rab / sab > Rac / sac
    if swap:  # let B be the leg that limits a
        Rab, Rac, cos_ab, cos_ac, sab, sac = Rac, Rab, cos_ac, cos_ab, sac, sab
    amax = Rab / sab

    def branch(t: F64, s: float) -> tuple[F64, F64, F64, F64]:
        a = amax * np.sin(t)
        b = a * cos_ab + Rab * np.cos(t)
        c = a * cos_ac + s * np.sqrt(np.maximum(Rac * Rac - (a * sac) ** 2, 0.0))
        return a, b, c, (b * b + c * c - 2 * b * c * cos_bc - Rbc * Rbc) / (Rbc * Rbc)

    t = np.linspace(0.0, np.pi, n_scan + 1)[1:-1]
    sols: list[tuple[float, float, float]] = []
    for s in (1.0, -1.0):
        g = branch(t, s)[3]
        idx = np.nonzero(np.signbit(g[:-1]) != np.signbit(g[1:]))[0]
        lo, hi = t[idx], t[idx + 1]
        # Two zeros closer than the scan step hide in a sampled extremum that approaches zero
        # without crossing it: locate each such extremum (golden section on sign(g) * g) and,
        # if it crosses zero, bracket the zeros on either side of it.
        dg = np.diff(g)
        ext = np.nonzero((dg[:-1] * dg[1:] < 0) & ((g[1:-1] > 0) == (dg[:-1] < 0)))[0] + 1
        if ext.size:
            sg = np.where(g[ext] > 0, 1.0, -1.0)
            el, er = t[ext - 1], t[ext + 1]
            phi = (np.sqrt(5.0) - 1) / 2
            for _ in range(80):
                m1, m2 = er - phi * (er - el), el + phi * (er - el)
                left = sg * branch(m1, s)[3] < sg * branch(m2, s)[3]
                el, er = np.where(left, el, m1), np.where(left, m2, er)
            tm = 0.5 * (el + er)
            cross = sg * branch(tm, s)[3] < 0
            lo = np.concatenate([lo, t[ext - 1][cross], tm[cross]])
            hi = np.concatenate([hi, tm[cross], t[ext + 1][cross]])
        glo = branch(lo, s)[3]
        for _ in range(64):  # bisection, all brackets at once
            mid = 0.5 * (lo + hi)
            gm = branch(mid, s)[3]
            left = np.signbit(gm) == np.signbit(glo)
            lo, glo = np.where(left, mid, lo), np.where(left, gm, glo)
            hi = np.where(left, hi, mid)
        a, b, c, _ = branch(0.5 * (lo + hi), s)
        for ai, bi, ci in zip(a, b, c, strict=True):
            if bi > 0 and ci > 0:
                sols.append((float(ai), float(ci), float(bi)) if swap else (float(ai), bi, ci))
    sols = [(float(a), float(b), float(c)) for a, b, c in sols]
    out: list[tuple[float, float, float]] = []
    for s3 in sorted(sols):
        if not any(
            max(abs(u - v) for u, v in zip(s3, o, strict=True)) < 1e-7 * max(s3) for o in out
        ):
            out.append(s3)
    return out


# ----------------------------------------------------------------------------------------
# Kneip, Scaramuzza & Siegwart 2011, batched
# ----------------------------------------------------------------------------------------
def p3p_kneip_batch(world: ArrayLike, bearings: ArrayLike) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Batched P3P of Kneip et al., "A novel parametrization of the perspective-three-point
    problem for a direct computation of absolute camera position and orientation", CVPR 2011.

    Intermediate camera and world frames reduce the problem to a quartic in ``cos(theta)``
    (the angle of the plane through the centre and P1, P2), from which centre and orientation
    follow directly, without legs. Same I/O as :func:`p3p_batch`.
    """
    X, F, offset = _prepare_batch(world, bearings)
    finite = np.all(np.isfinite(X), axis=(1, 2)) & np.all(np.isfinite(F), axis=(1, 2))
    X = np.where(finite[:, None, None], X, 0.0)
    F = np.where(finite[:, None, None], F, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        R, C, valid = _kneip_core(X, F)
        valid &= finite[:, None]
        R, C, valid = _finish(R, C, valid, X, F, offset)
        # a double root of the quartic returns the same pose twice
        valid = _dedupe(np.where(valid[..., None], C, 0.0), valid)
        valid, (R, C) = _compact(valid, R, C)
        return R, C, valid


def _kneip_core(X0: F64, F0: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
    def frame(a: F64, b: F64) -> F64:
        tx = _normalize(a)
        tz = _normalize(np.cross(a, b))
        return np.stack([tx, np.cross(tz, tx), tz], axis=-2)  # rows

    # The parametrisation needs f3 on the negative-z side of the (f1, f2) frame: swap 1 and 2
    # where it is not.
    T0 = frame(F0[:, 0], F0[:, 1])
    swap = np.einsum("kj,kj->k", T0[:, 2], F0[:, 2]) > 0
    perm = np.where(swap[:, None], [1, 0, 2], [0, 1, 2])
    X = np.take_along_axis(X0, perm[..., None], axis=1)
    F = np.take_along_axis(F0, perm[..., None], axis=1)
    T = frame(F[:, 0], F[:, 1])
    f3 = np.einsum("kij,kj->ki", T, F[:, 2])
    N = frame(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    P3 = np.einsum("kij,kj->ki", N, X[:, 2] - X[:, 0])
    d12 = np.linalg.norm(X[:, 1] - X[:, 0], axis=-1)
    cb = _dot(F[:, 0], F[:, 1])
    b = np.sqrt(1.0 / (1.0 - cb * cb) - 1.0)
    b = np.where(cb < 0, -b, b)  # cot(beta)
    f1, f2 = f3[:, 0] / f3[:, 2], f3[:, 1] / f3[:, 2]  # phi1, phi2
    p1, p2 = P3[:, 0], P3[:, 1]
    d = d12
    a4 = -(f2**2) * p2**4 - f1**2 * p2**4 - p2**4
    a3 = 2 * p2**3 * d * b + 2 * f2**2 * p2**3 * d * b - 2 * f1 * f2 * p2**3 * d
    a2 = (
        -(f2**2) * p1**2 * p2**2
        - f2**2 * p2**2 * d**2 * b**2
        - f2**2 * p2**2 * d**2
        + f2**2 * p2**4
        + f1**2 * p2**4
        + 2 * p1 * p2**2 * d
        + 2 * f1 * f2 * p1 * p2**2 * d * b
        - f1**2 * p1**2 * p2**2
        + 2 * f2**2 * p1 * p2**2 * d
        - p2**2 * d**2 * b**2
        - 2 * p1**2 * p2**2
    )
    a1 = (
        2 * p1**2 * p2 * d * b
        + 2 * f1 * f2 * p2**3 * d
        - 2 * f2**2 * p2**3 * d * b
        - 2 * p1 * p2 * d**2 * b
    )
    a0 = (
        -2 * f1 * f2 * p1 * p2**2 * d * b
        + f2**2 * p2**2 * d**2
        + 2 * p1**3 * d
        - p1**2 * d**2
        + f2**2 * p1**2 * p2**2
        - p1**4
        - 2 * f2**2 * p1 * p2**2 * d
        + f1**2 * p1**2 * p2**2
        + f2**2 * p2**2 * d**2 * b**2
    )
    G = np.stack([a4, a3, a2, a1, a0], axis=-1)
    G = np.where(np.all(np.isfinite(G), axis=-1, keepdims=True), G, 0.0)
    ct, real = _quartic_real_roots(G)  # cos(theta), (k, 4)
    real &= np.abs(ct) <= 1.0 + 1e-9
    ct = np.clip(ct, -1.0, 1.0)
    r12 = (f1 / f2)[:, None]
    p1_, p2_, d_, b_ = p1[:, None], p2[:, None], d[:, None], b[:, None]
    cota = (r12 * p1_ + ct * p2_ - d_ * b_) / (r12 * ct * p2_ - p1_ + d_)
    st = np.sqrt(1.0 - ct * ct)
    sa = np.sqrt(1.0 / (cota * cota + 1.0))
    ca = np.sqrt(1.0 - sa * sa)
    ca = np.where(cota < 0, -ca, ca)
    kk = d_ * (sa * b_ + ca)
    Ceta = np.stack([ca * kk, sa * ct * kk, sa * st * kk], axis=-1)  # (k, 4, 3)
    C = X[:, None, 0] + np.einsum("kji,kmj->kmi", N, Ceta)
    z = np.zeros_like(ct)
    Q = np.stack(
        [
            np.stack([-ca, -sa * ct, -sa * st], -1),
            np.stack([sa, -ca * ct, -ca * st], -1),
            np.stack([z, -st, ct], -1),
        ],
        -2,
    )
    # camera->world is N' Q' T, so world->camera is T' Q N.
    R = np.einsum("kji,kmjl,kln->kmin", T, Q, N)
    valid = real & np.all(np.isfinite(C), -1) & np.all(np.isfinite(R), (-1, -2))
    return R, C, valid


# ----------------------------------------------------------------------------------------
# Lambda Twist (Persson & Nordberg 2018), batched
# ----------------------------------------------------------------------------------------
def _as_batch(world: ArrayLike, bearings: ArrayLike) -> tuple[F64, F64]:
    """Both batches as float arrays, checked to be (k, 3, 3)."""
    X = np.asarray(world, dtype=float)
    F = np.asarray(bearings, dtype=float)
    if X.ndim != 3 or X.shape[1:] != (3, 3) or F.shape != X.shape:
        raise InputError(
            f"world and bearings must both have shape (k, 3, 3), got {X.shape} and {F.shape}"
        )
    return X, F


def _prepare_batch(world: ArrayLike, bearings: ArrayLike) -> tuple[F64, F64, F64]:
    X, F = _as_batch(world, bearings)
    offset = X.mean(axis=1)
    return X - offset[:, None, :], _normalize(F), offset


def _real_cubic_root(c3: F64, c2: F64, c1: F64, c0: F64) -> F64:
    """The real root of largest magnitude of c3 x^3 + c2 x^2 + c1 x + c0 (batched, c3 != 0)."""
    c3s = np.where(c3 != 0, c3, 1.0)
    a, b, c = c2 / c3s, c1 / c3s, c0 / c3s
    p = b - a * a / 3.0
    q = 2.0 * a**3 / 27.0 - a * b / 3.0 + c
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    sd = np.sqrt(np.maximum(disc, 0.0))
    one = np.cbrt(-q / 2.0 + sd) + np.cbrt(-q / 2.0 - sd)
    m = 2.0 * np.sqrt(np.maximum(-p / 3.0, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        arg = np.clip(3.0 * q / (p * np.where(m > 0, m, 1.0)), -1.0, 1.0)
    phi = np.arccos(arg) / 3.0
    three = m[..., None] * np.cos(phi[..., None] - 2.0 * np.pi * np.arange(3) / 3.0)
    pick = np.take_along_axis(three, np.argmax(np.abs(three), axis=-1)[..., None], -1)[..., 0]
    x = np.where(disc > 0, one, pick) - a / 3.0
    for _ in range(2):  # Newton polish, kept only where it helps
        f = ((c3 * x + c2) * x + c1) * x + c0
        df = (3 * c3 * x + 2 * c2) * x + c1
        xn = x - f / np.where(df != 0, df, 1.0)
        fn = ((c3 * xn + c2) * xn + c1) * xn + c0
        x = np.where((df != 0) & (np.abs(fn) < np.abs(f)), xn, x)
    return x


# Structure-of-arrays 3-vectors: three component arrays, each (k,) or (4, k).
Vec = list[F64]


def _vsub(p: Vec, q: Vec) -> Vec:
    """p - q, component by component."""
    return [p[0] - q[0], p[1] - q[1], p[2] - q[2]]


def _vdot(p: Vec, q: Vec) -> F64:
    """p . q, component by component."""
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


def _vcross(p: Vec, q: Vec) -> Vec:
    """p x q, component by component."""
    return [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]]


def _vunit(p: Vec) -> Vec:
    """p / |p| (a zero vector stays zero)."""
    n = np.sqrt(_vdot(p, p))
    n = np.where(n > 0, n, 1.0)
    return [p[0] / n, p[1] / n, p[2] / n]


def _vdet(c0: Vec, c1: Vec, c2: Vec) -> F64:
    """Determinant of the 3x3 matrices with columns c0, c1, c2."""
    return _vdot(c0, _vcross(c1, c2))


@dataclass(frozen=True)
class _Triples:
    """k recentred triples as component arrays, with the coefficients of the leg equations.

    ``a_ij`` are the squared sides divided by ``s2`` (their mean, so that thresholds are
    scale-free), ``b_ij = -2 f_i . f_j``: ``|l_i f_i - l_j f_j|^2 = a_ij`` in units of ``s2``.
    """

    x: list[Vec]
    f: list[Vec]
    a12: F64
    a13: F64
    a23: F64
    b12: F64
    b13: F64
    b23: F64
    s2: F64


def _soa_triples(X: F64, F: F64) -> _Triples:
    """Split (k, 3, 3) points and unit bearings into components; sides relative to the triangle."""
    x = [[np.ascontiguousarray(X[:, i, j]) for j in range(3)] for i in range(3)]
    f = [[np.ascontiguousarray(F[:, i, j]) for j in range(3)] for i in range(3)]
    d12, d13, d23 = _vsub(x[0], x[1]), _vsub(x[0], x[2]), _vsub(x[1], x[2])
    a12, a13, a23 = _vdot(d12, d12), _vdot(d13, d13), _vdot(d23, d23)
    b12, b13, b23 = -2 * _vdot(f[0], f[1]), -2 * _vdot(f[0], f[2]), -2 * _vdot(f[1], f[2])
    s2 = (a12 + a13 + a23) / 3.0
    s2 = np.where(s2 > 0, s2, 1.0)
    return _Triples(x, f, a12 / s2, a13 / s2, a23 / s2, b12, b13, b23, s2)


def _conic_pencil(t: _Triples) -> tuple[list[Vec], list[Vec]]:
    """The two homogeneous conics D1, D2 whose pencil holds the degenerate member.

    Lambda^T M_ij Lambda = a_ij;  D1 = a23 M12 - a12 M23,  D2 = a23 M13 - a13 M23 (symmetric,
    stored as columns of three component arrays).
    """
    a12, a13, a23, b12, b13, b23 = t.a12, t.a13, t.a23, t.b12, t.b13, t.b23
    z = np.zeros_like(a12)
    D1 = [
        [a23, a23 * b12 / 2, z],
        [a23 * b12 / 2, a23 - a12, -a12 * b23 / 2],
        [z, -a12 * b23 / 2, -a12],
    ]
    D2 = [
        [a23, z, a23 * b13 / 2],
        [z, -a13, -a13 * b23 / 2],
        [a23 * b13 / 2, -a13 * b23 / 2, a23 - a13],
    ]
    return D1, D2


def _degenerate_weights(u: list[Vec], v: list[Vec]) -> tuple[F64, F64]:
    """Weights (wa, wb) of the degenerate member D0 = wa D1 + wb D2: det(D0) = 0, a cubic.

    ``u``, ``v`` are D1, D2 by columns (symmetric: rows = columns).
    """
    c3 = _vdet(v[0], v[1], v[2])
    c2 = _vdet(u[0], v[1], v[2]) + _vdet(v[0], u[1], v[2]) + _vdet(v[0], v[1], u[2])
    c1 = _vdet(v[0], u[1], u[2]) + _vdet(u[0], v[1], u[2]) + _vdet(u[0], u[1], v[2])
    c0 = _vdet(u[0], u[1], u[2])
    # If det(D2) is the smaller end, solve the reversed pencil D2 + mu D1 instead.
    rev = np.abs(c3) < np.abs(c0)
    g = _real_cubic_root(
        np.where(rev, c0, c3), np.where(rev, c1, c2), np.where(rev, c2, c1), np.where(rev, c3, c0)
    )
    return np.where(rev, g, 1.0), np.where(rev, 1.0, g)


def _split_degenerate(
    D1: list[Vec], D2: list[Vec], wa: F64, wb: F64
) -> tuple[list[Vec], F64, NDArray[np.bool_]]:
    """Eigenvectors (e1, e2, e3) of D0 by decreasing |eigenvalue|, the line slope s, and which
    triples have a D0 that splits into two real lines (eigenvalues of opposite sign)."""
    D0 = np.empty((wa.shape[0], 3, 3))
    for i in range(3):
        for j in range(3):
            D0[:, i, j] = wa * D1[i][j] + wb * D2[i][j]
    good = np.all(np.isfinite(D0), axis=(1, 2))
    D0[~good] = 0.0
    sig, E = np.linalg.eigh(D0)
    order = np.argsort(-np.abs(sig), axis=1)
    sig = np.take_along_axis(sig, order, axis=1)
    E = np.take_along_axis(E, order[:, None, :], axis=2)
    e = [[E[:, 0, c], E[:, 1, c], E[:, 2, c]] for c in range(3)]
    s1, s2_ = sig[:, 0], sig[:, 1]
    good &= s1 * s2_ < 0
    s = np.sqrt(np.maximum(-s2_ / np.where(s1 != 0, s1, 1.0), 0.0))
    return e, s, good


def _quad(Dq: list[Vec], p: Vec, q: Vec) -> F64:
    """p^T Dq q."""
    return _vdot(p, [_vdot(Dq[0], q), _vdot(Dq[1], q), _vdot(Dq[2], q)])


def _intersect_lines(
    t: _Triples, Dq: list[Vec], e: list[Vec], s: F64, good: NDArray[np.bool_]
) -> tuple[F64, F64, F64, NDArray[np.bool_]]:
    """Legs (4, k) each where the two lines of D0 meet the conic Dq, scaled onto the sides,
    and which of the four are real with positive legs."""
    e1, e2, e3 = e
    A3 = _quad(Dq, e3, e3)
    lam_list: list[list[F64]] = []
    ok_list: list[NDArray[np.bool_]] = []
    for sgn in (1.0, -1.0):
        # sigma1 p^2 + sigma2 q^2 = 0 (p = e1.L, q = e2.L) gives the line (e1 - sgn s e2).L = 0,
        # whose plane is spanned by e3 and v = (s e1 + sgn e2) / |.|.
        vv = _vunit([s * e1[i] + sgn * e2[i] for i in range(3)])
        B = _quad(Dq, e3, vv)
        Cq = _quad(Dq, vv, vv)
        disc = B * B - A3 * Cq
        q = -(B + np.where(B >= 0, 1.0, -1.0) * np.sqrt(np.maximum(disc, 0.0)))
        for al, be in ((q, A3), (Cq, q)):
            lam = [al * e3[i] + be * vv[i] for i in range(3)]
            l1, l2, l3 = lam
            S = (
                2 * (l1 * l1 + l2 * l2 + l3 * l3)
                + t.b12 * l1 * l2
                + t.b13 * l1 * l3
                + t.b23 * l2 * l3
            )
            m = np.sqrt((t.a12 + t.a13 + t.a23) / np.where(S > 0, S, 1.0))
            m = np.where(l1 + l2 + l3 < 0, -m, m)
            lam = [m * l1, m * l2, m * l3]
            ok = good & (disc >= 0) & (S > 0) & (lam[0] > 0) & (lam[1] > 0) & (lam[2] > 0)
            lam_list.append(lam)
            ok_list.append(ok)
    L1 = np.stack([lam[0] for lam in lam_list])
    L2 = np.stack([lam[1] for lam in lam_list])
    L3 = np.stack([lam[2] for lam in lam_list])
    return L1, L2, L3, np.stack(ok_list)


def _leg_residuals(
    t: _Triples, l1: F64, l2: F64, l3: F64
) -> tuple[tuple[F64, F64, F64], tuple[F64, ...]]:
    """Residuals of the three leg equations and the six nonzero entries of their Jacobian.

    |l_i f_i - l_j f_j|^2 - a_ij evaluated on the difference vectors: the expanded form
    l_i^2 + l_j^2 - 2 cos l_i l_j cancels catastrophically for nearly parallel rays (narrow
    fields of view), this one does not.
    """
    f = t.f
    p = [[l1 * f[0][c] for c in range(3)], [l2 * f[1][c] for c in range(3)]]
    p.append([l3 * f[2][c] for c in range(3)])
    u12, u13, u23 = _vsub(p[0], p[1]), _vsub(p[0], p[2]), _vsub(p[1], p[2])
    r = (_vdot(u12, u12) - t.a12, _vdot(u13, u13) - t.a13, _vdot(u23, u23) - t.a23)
    jac = (
        2 * _vdot(f[0], u12),
        -2 * _vdot(f[1], u12),
        2 * _vdot(f[0], u13),
        -2 * _vdot(f[2], u13),
        2 * _vdot(f[1], u23),
        -2 * _vdot(f[2], u23),
    )
    return r, jac


def _polish_legs(
    t: _Triples, L1: F64, L2: F64, L3: F64, refine: int
) -> tuple[F64, F64, F64, tuple[F64, F64, F64]]:
    """Gauss-Newton on the three leg equations (Cramer's rule); the legs and their residuals.

    A step is kept only where it lowers the residual and keeps the legs positive.
    """
    r, jac = _leg_residuals(t, L1, L2, L3)
    # Step length: halved after a rejected step, so that a Jacobian made nearly singular by two
    # close solutions does not freeze the iteration.
    alpha = np.ones_like(L1)
    for _ in range(refine):
        j11, j12, j21, j23, j32, j33 = jac
        dt = -j11 * j23 * j32 - j12 * j21 * j33
        dts = np.where(dt != 0, dt, 1.0)
        # inverse of [[j11, j12, 0], [j21, 0, j23], [0, j32, j33]] applied to r
        x1 = (r[0] * (-j23 * j32) - j12 * (r[1] * j33 - j23 * r[2])) / dts
        x2 = (j11 * (r[1] * j33 - j23 * r[2]) - r[0] * (j21 * j33)) / dts
        x3 = (j11 * (-j32 * r[1]) - j12 * (j21 * r[2]) + r[0] * (j21 * j32)) / dts
        n1, n2, n3 = L1 - alpha * x1, L2 - alpha * x2, L3 - alpha * x3
        rn, jn = _leg_residuals(t, n1, n2, n3)
        better = (
            (dt != 0)
            & (
                np.abs(rn[0]) + np.abs(rn[1]) + np.abs(rn[2])
                < np.abs(r[0]) + np.abs(r[1]) + np.abs(r[2])
            )
            & (n1 > 0)
            & (n2 > 0)
            & (n3 > 0)
        )
        L1, L2, L3 = np.where(better, n1, L1), np.where(better, n2, L2), np.where(better, n3, L3)
        r = tuple(np.where(better, a, b) for a, b in zip(rn, r, strict=True))  # type: ignore[assignment]
        jac = tuple(np.where(better, a, b) for a, b in zip(jn, jac, strict=True))
        alpha = np.where(better, 1.0, 0.5 * alpha)
    return L1, L2, L3, r


def _drop_double_roots(Ls: tuple[F64, F64, F64], valid: NDArray[np.bool_]) -> None:
    """Invalidate, in place, a slot whose legs repeat an earlier valid slot's (a double root)."""
    L1, L2, L3 = Ls
    top = np.maximum(np.maximum(L1, L2), L3).max(axis=0)
    for i in range(1, 4):
        for j in range(i):
            same = valid[j] & (
                np.maximum(
                    np.maximum(np.abs(Ls[0][i] - Ls[0][j]), np.abs(Ls[1][i] - Ls[1][j])),
                    np.abs(Ls[2][i] - Ls[2][j]),
                )
                <= 1e-6 * top
            )
            valid[i] &= ~same


def _pose_from_legs_soa(t: _Triples, L1: F64, L2: F64, L3: F64) -> tuple[F64, F64]:
    """R (4, k, 3, 3) and C (4, k, 3): the world triangle's frame rotated onto the camera's."""
    x, f = t.x, t.f
    Y = [
        [L1 * f[0][c] for c in range(3)],
        [L2 * f[1][c] for c in range(3)],
        [L3 * f[2][c] for c in range(3)],
    ]
    gx1 = _vunit(_vsub(x[1], x[0]))
    gx3 = _vunit(_vcross(_vsub(x[1], x[0]), _vsub(x[2], x[0])))
    gx2 = _vcross(gx3, gx1)
    e12 = _vsub(Y[1], Y[0])
    gy1 = _vunit(e12)
    gy3 = _vunit(_vcross(e12, _vsub(Y[2], Y[0])))
    gy2 = _vcross(gy3, gy1)
    k = t.a12.shape[0]
    R = np.empty((4, k, 3, 3))
    for i in range(3):
        for j in range(3):
            R[:, :, i, j] = gy1[i] * gx1[j] + gy2[i] * gx2[j] + gy3[i] * gx3[j]
    ym = [(Y[0][c] + Y[1][c] + Y[2][c]) / 3.0 for c in range(3)]
    xm = [(x[0][c] + x[1][c] + x[2][c]) / 3.0 for c in range(3)]
    C = np.empty((4, k, 3))
    for j in range(3):
        C[:, :, j] = xm[j] - (R[:, :, 0, j] * ym[0] + R[:, :, 1, j] * ym[1] + R[:, :, 2, j] * ym[2])
    return R, C


def _lambda_twist_soa(X: F64, F: F64, refine: int = 5) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Lambda Twist on k recentred triples, structure-of-arrays throughout.

    Every quantity is a (k,) or (4, k) array of one scalar component: numpy is slow at
    reductions over tiny trailing axes, and this layout keeps the RANSAC inner loop at a few
    microseconds per triple.

    Returns R (k, 4, 3, 3), C (k, 4, 3) (recentred frame) and validity (k, 4).
    """
    t = _soa_triples(X, F)
    D1, D2 = _conic_pencil(t)
    wa, wb = _degenerate_weights(D1, D2)
    e, s, good = _split_degenerate(D1, D2, wa, wb)
    # On a line of the degenerate conic D1 and D2 are proportional; use the one not obtained
    # by cancellation (D2 when D0 ~ D1, i.e. small weight on D2, and vice versa).
    use2 = np.abs(wb) < np.abs(wa)
    Dq = [[np.where(use2, D2[i][j], D1[i][j]) for j in range(3)] for i in range(3)]
    L1, L2, L3, valid = _intersect_lines(t, Dq, e, s, good)
    L1, L2, L3, r = _polish_legs(t, L1, L2, L3, refine)
    res = np.maximum(np.maximum(np.abs(r[0]), np.abs(r[1])), np.abs(r[2])) / np.maximum(
        np.maximum(t.a12, t.a13), t.a23
    )
    valid &= res < _LEG_TOL
    sc = np.sqrt(t.s2)
    L1, L2, L3 = L1 * sc, L2 * sc, L3 * sc
    _drop_double_roots((L1, L2, L3), valid)
    R, C = _pose_from_legs_soa(t, L1, L2, L3)
    return R.transpose(1, 0, 2, 3), C.transpose(1, 0, 2), valid.T


def _leg_equations(lam: F64, F: F64, sq: F64) -> tuple[F64, F64]:
    """Residuals |l_i f_i - l_j f_j|^2 - a_ij (..., n, 3) for pairs 12, 13, 23 and the Jacobian.

    Evaluated on the difference vectors rather than as l_i^2 + l_j^2 - 2 cos l_i l_j, which
    cancels catastrophically for nearly parallel rays.
    """
    P = lam[..., :, None] * F[:, None, :, :]  # (k, n, 3 points, 3)
    pairs = ((0, 1), (0, 2), (1, 2))
    r = []
    J = np.zeros(lam.shape + (3,))
    for row, (i, j) in enumerate(pairs):
        u = P[..., i, :] - P[..., j, :]
        r.append(np.sum(u * u, axis=-1) - sq[:, None, row])
        J[..., row, i] = 2 * np.sum(F[:, None, i, :] * u, axis=-1)
        J[..., row, j] = -2 * np.sum(F[:, None, j, :] * u, axis=-1)
    return np.stack(r, axis=-1), J


def _refine_legs(lam: F64, F: F64, sq: F64, iters: int) -> tuple[F64, F64]:
    """Gauss-Newton on [A1]-[A3] for leg triples lam (k, n, 3) along unit bearings F (k, 3, 3).

    ``sq`` (k, 3) holds the squared sides (ab, ac, bc). A step is kept only where it lowers
    the residual (else the next one is halved). Returns the legs and the largest residual
    relative to the squared sides, (k, n).
    """
    r, J = _leg_equations(lam, F, sq)
    alpha = np.ones(lam.shape[:-1])
    for _ in range(iters):
        dx, det = _solve3(J, r)
        ln = lam - alpha[..., None] * dx
        rn, Jn = _leg_equations(ln, F, sq)
        better = (det != 0) & (np.abs(rn).sum(-1) < np.abs(r).sum(-1)) & np.all(ln > 0, -1)
        lam = np.where(better[..., None], ln, lam)
        r = np.where(better[..., None], rn, r)
        J = np.where(better[..., None, None], Jn, J)
        alpha = np.where(better, 1.0, 0.5 * alpha)
    scale = sq.max(axis=-1)[:, None]
    return lam, np.abs(r).max(axis=-1) / np.where(scale > 0, scale, 1.0)


def _finish(
    R: F64, C: F64, valid: NDArray[np.bool_], X: F64, F: F64, offset: F64
) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Reject solutions with a point behind the camera or non-finite values; undo recentring."""
    Xc = np.einsum("kmij,kmpj->kmpi", R, X[:, None, :, :] - C[:, :, None, :])
    valid = valid & np.all(Xc[..., 2] > 0, axis=-1)
    valid &= np.all(np.isfinite(R), axis=(-1, -2)) & np.all(np.isfinite(C), axis=-1)
    # Reprojection check: each camera-frame point must lie along its bearing.
    cosang = _dot(_normalize(Xc), F[:, None, :, :])
    valid &= np.all(cosang > 1.0 - 1e-6, axis=-1)
    R = np.where(valid[..., None, None], R, np.nan)
    C = np.where(valid[..., None], C + offset[:, None, :], np.nan)
    return R, C, valid


def p3p_batch(world: ArrayLike, bearings: ArrayLike) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Lambda Twist P3P over ``k`` triples (the RANSAC/LD inner loop), compiled.

    The numba kernel :func:`georeg.pnp._kernels.lambda_twist` transcribes
    :func:`p3p_batch_reference` (same formulas, guards and slot order) at well under a
    microsecond of overhead per call instead of ~300 numpy calls; the two agree to rounding
    (up to the order of the solutions of a triple, which follows the eigenvector order).

    Parameters
    ----------
    world : (k, 3, 3) array
        Map points, one triple per row block, metres (any offset; recentred internally).
    bearings : (k, 3, 3) array
        Camera-frame ray directions (need not be unit).

    Returns
    -------
    R : (k, 4, 3, 3) array
        World->camera rotations (NaN where invalid).
    C : (k, 4, 3) array
        Camera centres in map coordinates, metres (NaN where invalid).
    valid : (k, 4) bool array
        Which of the four slots hold a solution (valid ones come first). Degenerate or
        non-finite triples simply have no valid slot.
    """
    X, F = _as_batch(world, bearings)
    return _kernels.lambda_twist(X, F)


def p3p_batch_reference(
    world: ArrayLike, bearings: ArrayLike
) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Vectorised numpy Lambda Twist P3P over ``k`` triples: the reference implementation
    of :func:`p3p_batch` (which tests compare against).

    Parameters and returns are those of :func:`p3p_batch`: ``world`` and ``bearings`` (k, 3, 3);
    ``R`` (k, 4, 3, 3), ``C`` (k, 4, 3) in map coordinates (NaN where invalid) and ``valid``
    (k, 4), valid slots first.
    """
    X, F, offset = _prepare_batch(world, bearings)
    finite = np.all(np.isfinite(X), axis=(1, 2)) & np.all(np.isfinite(F), axis=(1, 2))
    X = np.where(finite[:, None, None], X, 0.0)
    F = np.where(finite[:, None, None], F, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        R, C, valid = _lambda_twist_soa(X, F)
        # Legs are positive, so the points are in front iff every bearing looks forward.
        valid &= (finite & np.all(F[:, :, 2] > 0, axis=1))[:, None]
        valid &= np.all(np.isfinite(C), axis=-1)
        valid, (R, C) = _compact(valid, R, C)
        R[~valid] = np.nan
        C = np.where(valid[..., None], C + offset[:, None, :], np.nan)
        return R, C, valid


def p3p(
    world_points: ArrayLike, bearings: ArrayLike, method: P3PMethod | None = None
) -> list[Pose]:
    """Every pose (at most four) that sees three map points along three camera rays.

    Parameters
    ----------
    world_points : (3, 3) array
        Control points A, B, C (rows), map metres.
    bearings : (3, 3) array
        Camera-frame ray directions to A, B, C (x right, y down, z forward; any length).
    method : {"fischler-bolles", "iterative", "lambda-twist", "kneip"}, optional
        Solver; None selects :data:`DEFAULT_METHOD`.

    Returns
    -------
    list of Pose
        Real solutions with all three points in front of the camera, in no particular order.

    Raises
    ------
    InputError
        Wrong shapes, NaN/inf, zero bearings, unknown method.
    DegenerateInputError
        Collinear control points or coplanar rays.
    """
    X, F = _check_triple(world_points, bearings)
    method = DEFAULT_METHOD if method is None else method
    if method == "lambda-twist":
        R, C, valid = p3p_batch(X[None], F[None])
    elif method == "fischler-bolles":
        R, C, valid = p3p_fischler_bolles_batch(X[None], F[None])
    elif method == "kneip":
        R, C, valid = p3p_kneip_batch(X[None], F[None])
    elif method == "iterative":
        off = X.mean(axis=0)
        Xc = X - off
        Rab, Rac, Rbc, cab, cac, cbc = (float(v) for v in _triangle_data(Xc, F))
        legs = iterative_legs(Rab, Rac, Rbc, cab, cac, cbc)
        if not legs:
            return []
        L = np.asarray(legs)[None]
        n = L.shape[1]
        Xb = np.broadcast_to(Xc, (1, n, 3, 3))
        Fb = np.broadcast_to(F, (1, n, 3, 3))
        R, C = pose_from_legs(Xb, Fb, L)
        R, C, valid = _finish(R, C, np.ones((1, n), bool), Xc[None], F[None], off[None])
    else:
        raise InputError(
            "method must be 'fischler-bolles', 'iterative', 'lambda-twist' or 'kneip', "
            f"got {method!r}"
        )
    return [Pose(R[0, i], C[0, i]) for i in range(R.shape[1]) if valid[0, i]]
