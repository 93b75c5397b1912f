"""n-point pose (n >= 4) to seed refinement: EPnP (Lepetit, Moreno-Noguer & Fua, IJCV 2009).

Method (implemented here in numpy, following the paper):

1. World points are recentred on their centroid (so UTM-sized coordinates lose no precision)
   and written as barycentric combinations ``X_i = sum_j alpha_ij c_j`` of 4 control points
   (the centroid plus the principal axes scaled by their RMS extent), or of 3 control points
   when the scene is planar.
2. Each correspondence gives two linear equations in the 12 (planar: 9) camera-frame control
   point coordinates; the solution lies in the null space of the ``2n x 12`` matrix ``M``,
   spanned by the eigenvectors ``v_k`` of ``M^T M`` with the smallest eigenvalues.
3. For N = 1..4 (planar: 1..3) kernel vectors the weights ``beta`` of ``sum_k beta_k v_k`` are
   found from the preserved inter-control-point distances: linearised (products
   ``beta_a beta_b`` as unknowns, the paper's ``L beta = rho``, with the paper's reduced set of
   unknowns when there are more products than distances; for n <= 8 every choice of pivot
   beta is tried, not only the first), then refined by Gauss-Newton on the distance equations.
4. Each candidate gives camera-frame points; the pose follows by absolute orientation (SVD,
   no scale). The candidate with the lowest reprojection error wins and is optionally polished
   by a few Gauss-Newton steps on the reprojection error (:func:`georeg.pnp.refine.gauss_newton`).

For nearly planar scenes (smallest principal extent < 5 % of the largest) both the general and
the planar parametrisation are tried and the better one is kept. For n = 4 and 5 the candidates
of a closed-form P3P on every triple (the paper's P4P recipe, Section III.A) are added: with so
few points EPnP's linearised N = 4 start is unreliable (wrong basin for ~5 % of oblique views).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import Camera, Pose, require_camera
from ..errors import DegenerateInputError, InputError
from .dlt import validate_correspondences
from .refine import gauss_newton

__all__ = ["pnp", "epnp_normalized"]

_PLANAR_TOL = 1e-6  # smallest/largest principal extent below which only the planar case runs
_BOTH_TOL = 0.05  # below this both cases run and the lower reprojection error wins
_COLLINEAR_TOL = 1e-9


def _control_points(
    Xc: NDArray[np.float64], planar: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Control points (k, 3) and barycentric coordinates alphas (n, k) of recentred points."""
    n = Xc.shape[0]
    _, s, Vt = np.linalg.svd(Xc, full_matrices=False)
    k = 3 if planar else 4
    axes = Vt[: k - 1] * (s[: k - 1, None] / np.sqrt(n))  # RMS extent along each axis
    ctrl = np.vstack([np.zeros(3), axes])
    # X = c0 + sum_j a_j (c_j - c0) with c0 = 0: the a_j are coordinates along the scaled axes.
    a = (Xc @ Vt[: k - 1].T) / (s[: k - 1] / np.sqrt(n))
    alphas = np.concatenate([1.0 - a.sum(axis=1, keepdims=True), a], axis=1)
    return ctrl, alphas


def _absolute_orientation(
    Xw: NDArray[np.float64], Xc: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """R, t with Xc ~ R Xw + t in least squares (Kabsch/Umeyama without scale)."""
    mw = Xw.mean(axis=0)
    mc = Xc.mean(axis=0)
    H = (Xw - mw).T @ (Xc - mc)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return R, mc - R @ mw


def _solve_case(
    Xc: NDArray[np.float64], xy: NDArray[np.float64], planar: bool, beta_iterations: int
) -> list[tuple[float, NDArray[np.float64], NDArray[np.float64]]]:
    """All EPnP candidates (reprojection cost, R, C_local) for one control-point layout."""
    n = Xc.shape[0]
    ctrl, alphas = _control_points(Xc, planar)
    k = ctrl.shape[0]
    # Rows of M for point i and control point j: [a, 0, -a x] and [0, a, -a y].
    M = np.zeros((2 * n, 3 * k))
    M[0::2, 0::3] = alphas
    M[0::2, 2::3] = -alphas * xy[:, 0:1]
    M[1::2, 1::3] = alphas
    M[1::2, 2::3] = -alphas * xy[:, 1:2]
    _, V = np.linalg.eigh(M.T @ M)
    n_kernel = k  # 4 general, 3 planar (the paper's N = 1..4)
    kernel = V[:, :n_kernel].T.reshape(n_kernel, k, 3)  # smallest eigenvalues first

    pairs = list(combinations(range(k), 2))
    ia = np.array([p[0] for p in pairs])
    ib = np.array([p[1] for p in pairs])
    rho = np.sum((ctrl[ia] - ctrl[ib]) ** 2, axis=1)  # (P,)
    dv = kernel[:, ia] - kernel[:, ib]  # (N, P, 3)
    G = np.einsum("apk,bpk->abp", dv, dv)  # dv_a . dv_b per pair

    out: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = []
    for N in range(1, n_kernel + 1):
        for beta0 in _initial_betas(G[:N, :N], rho, all_pivots=n <= 8):
            beta = _refine_betas(beta0, dv[:N], rho, beta_iterations)
            cc = np.einsum("a,akd->kd", beta, kernel[:N])  # camera-frame control points
            Xcam = alphas @ cc
            if np.mean(Xcam[:, 2]) < 0:  # the kernel sign is arbitrary; points must be in front
                Xcam = -Xcam
            R, t = _absolute_orientation(Xc, Xcam)
            C = -R.T @ t
            P = (Xc - C) @ R.T
            z = P[:, 2]
            if np.any(z <= 0):
                cost = np.inf
            else:
                cost = float(np.sum((P[:, :2] / z[:, None] - xy) ** 2))
            out.append((cost, R, C))
    return out


def _initial_betas(
    G: NDArray[np.float64], rho: NDArray[np.float64], all_pivots: bool = False
) -> list[NDArray[np.float64]]:
    """Linearised betas from ||sum_a beta_a dv_a||^2 = rho with products as unknowns.

    With at most as many products as distance equations all products are unknowns and one
    start results. Otherwise (general N = 4, planar N = 3) the paper keeps only the products
    ``beta_p beta_b`` with one pivot p (pretending the others vanish): p = 1 as in the paper,
    or every pivot with ``all_pivots`` (more starts, for small n where the first one can
    start Gauss-Newton in the wrong basin).
    """
    N = G.shape[0]
    P = rho.shape[0]
    full = [(a, b) for a in range(N) for b in range(a, N)]
    if len(full) <= P:
        systems = [(full, -1)]
    else:
        pivots = range(N) if all_pivots else range(1)
        systems = [([(min(p, b), max(p, b)) for b in range(N)], p) for p in pivots]
    out = []
    for terms, pivot in systems:
        L = np.stack([G[a, b] * (1.0 if a == b else 2.0) for a, b in terms], axis=1)  # (P, T)
        sol = np.linalg.lstsq(L, rho, rcond=None)[0]
        prod = dict(zip(terms, sol, strict=True))
        # Pivot on the largest square for the most accurate square root.
        piv = pivot if pivot >= 0 else int(np.argmax([prod[(a, a)] for a in range(N)]))
        sq = prod[(piv, piv)]
        if not sq > 0:
            continue
        bp = np.sqrt(sq)
        beta = np.zeros(N)
        for a in range(N):
            beta[a] = bp if a == piv else prod.get((min(a, piv), max(a, piv)), 0.0) / bp
        out.append(beta)
    return out


def _refine_betas(
    beta: NDArray[np.float64], dv: NDArray[np.float64], rho: NDArray[np.float64], iterations: int
) -> NDArray[np.float64]:
    """Gauss-Newton on r_p(beta) = ||sum_a beta_a dv_ap||^2 - rho_p."""
    for _ in range(iterations):
        d = np.einsum("a,apk->pk", beta, dv)  # (P, 3)
        r = np.sum(d * d, axis=1) - rho
        J = 2.0 * np.einsum("pk,apk->pa", d, dv)  # (P, N)
        # N <= 4 unknowns: the normal equations are tiny and far cheaper than lstsq.
        JtJ = J.T @ J
        try:
            step = np.linalg.solve(JtJ + 1e-14 * np.trace(JtJ) * np.eye(J.shape[1]), -J.T @ r)
        except np.linalg.LinAlgError:
            break
        beta = beta + step
        if np.max(np.abs(step)) <= 1e-12 * np.max(np.abs(beta)):
            break
    return beta


def _p3p_poses(
    Xw: NDArray[np.float64], bear: NDArray[np.float64]
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """All poses (R, C) from 3 points (3, 3) and unit bearings (3, 3): system [A*] of the paper.

    With leg lengths s1, s2 = u s1, s3 = v s1, eliminating s1 from [A*] leaves two conics in
    (u, v); both are quadratics in u with the same leading coefficient b^2, so their resultant
    is a quartic in v (the paper's biquadratic) and u follows linearly from their difference.
    """
    P = np.polynomial.polynomial
    a2 = float(np.sum((Xw[1] - Xw[2]) ** 2))
    b2 = float(np.sum((Xw[0] - Xw[2]) ** 2))
    c2 = float(np.sum((Xw[0] - Xw[1]) ** 2))
    ca = float(bear[1] @ bear[2])
    cb = float(bear[0] @ bear[2])
    cg = float(bear[0] @ bear[1])
    # Polynomials in v, lowest degree first.
    w = np.array([1.0, -2.0 * cb, 1.0])  # 1 + v^2 - 2 v cos(beta)
    p2, p1 = b2, np.array([-2.0 * b2 * cg])
    p0 = P.polysub([b2], c2 * w)
    q1 = np.array([0.0, -2.0 * b2 * ca])
    q0 = P.polysub([0.0, 0.0, b2], a2 * w)
    # Resultant of p2 u^2 + p1 u + p0 and q2 u^2 + q1 u + q0 with p2 = q2.
    e = P.polymul([p2], P.polysub(q0, p0))
    f = P.polymul([p2], P.polysub(q1, p1))
    g: NDArray[np.float64] = P.polysub(P.polymul(p1, q0), P.polymul(q1, p0))
    res = P.polysub(P.polymul(e, e), P.polymul(f, g))
    out = []
    for v in P.polyroots(res):
        if abs(v.imag) > 1e-6 * max(1.0, abs(v.real)) or v.real <= 0:
            continue
        v = v.real
        den = P.polyval(v, P.polysub(p1, q1))
        if abs(den) < 1e-300:
            continue
        u = P.polyval(v, P.polysub(q0, p0)) / den
        wv = 1.0 + v * v - 2.0 * v * cb
        if u <= 0 or wv <= 0:
            continue
        s1 = np.sqrt(b2 / wv)
        cam = np.array([s1, u * s1, v * s1])[:, None] * bear
        R, t = _absolute_orientation(Xw, cam)
        out.append((R, -R.T @ t))
    return out


def _p3p_candidates(
    Xc: NDArray[np.float64], xy: NDArray[np.float64]
) -> list[tuple[float, NDArray[np.float64], NDArray[np.float64]]]:
    """For n = 4, 5: P3P on every triple, scored on all points (the paper's P4P recipe).

    EPnP with 4 points and 4 control points is exactly the system [A*] for 4 legs, and its
    linearised start for N = 4 lands in a wrong basin for ~5 % of oblique views.
    """
    n = Xc.shape[0]
    bear = np.concatenate([xy, np.ones((n, 1))], axis=1)
    bear /= np.linalg.norm(bear, axis=1, keepdims=True)
    out = []
    for tri in combinations(range(n), 3):
        idx = list(tri)
        for R, C in _p3p_poses(Xc[idx], bear[idx]):
            Pc = (Xc - C) @ R.T
            if np.all(Pc[:, 2] > 0):
                out.append((float(np.sum((Pc[:, :2] / Pc[:, 2:] - xy) ** 2)), R, C))
    return out


def epnp_normalized(
    X: NDArray[np.float64],
    xy: NDArray[np.float64],
    *,
    beta_iterations: int = 10,
    polish_iterations: int = 2,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """EPnP core on ideal normalized image coordinates, without input validation.

    Parameters
    ----------
    X : (n, 3) array
        Map points, metres (any origin: recentred internally).
    xy : (n, 2) array
        Ideal normalized image coordinates.
    beta_iterations : int
        Gauss-Newton iterations on the betas of each candidate.
    polish_iterations : int
        Gauss-Newton iterations on the reprojection error of the winner (0 = pure EPnP).

    Returns
    -------
    R : (3, 3) array
    C : (3,) array
        Centre, metres, in the frame of ``X``.

    Raises
    ------
    DegenerateInputError
        Collinear points, or no candidate with all points in front of the camera.
    """
    cw = X.mean(axis=0)
    Xc = X - cw
    s = np.linalg.svd(Xc, compute_uv=False)
    if s[0] == 0 or s[1] < _COLLINEAR_TOL * s[0]:
        raise DegenerateInputError("pnp: world points are collinear (or coincide)")
    ratio = s[2] / s[0]
    cases = [True] if ratio < _PLANAR_TOL else ([False, True] if ratio < _BOTH_TOL else [False])
    cands: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = []
    for planar in cases:
        cands.extend(_solve_case(Xc, xy, planar, beta_iterations))
    if Xc.shape[0] <= 5:
        cands.extend(_p3p_candidates(Xc, xy))
    cands = [c for c in cands if np.isfinite(c[0])]
    if not cands:
        raise DegenerateInputError("pnp: no EPnP solution puts all points in front of the camera")
    _, R, C = min(cands, key=lambda c: c[0])
    if polish_iterations > 0:
        R, C, _ = gauss_newton(R, C, Xc, xy, None, polish_iterations)
    return R, C + cw


def pnp(
    world_points: ArrayLike,
    image_points: ArrayLike,
    camera: Camera,
    method: str = "epnp",
    *,
    polish_iterations: int = 2,
) -> Pose:
    """Camera pose from n >= 4 correspondences (EPnP), planar or not; a seed for refinement.

    Parameters
    ----------
    world_points : (n, 3) array_like
        Map coordinates, metres (UTM-sized values are fine: recentred internally).
    image_points : (n, 2) array_like
        Pixel coordinates as measured (distortion is removed with ``camera``).
    camera : Camera
        Known calibration.
    method : {"epnp"}
        The only method implemented.
    polish_iterations : int
        Gauss-Newton steps on the reprojection error after EPnP (0 for the bare algorithm).

    Returns
    -------
    Pose

    Raises
    ------
    InputError
        Unknown method or wrong shapes.
    DegenerateInputError
        n < 4, NaN/inf, duplicated or collinear world points, or no valid solution.
    """
    require_camera(camera, "pnp")
    if method != "epnp":
        raise InputError(f"pnp: unknown method {method!r} (available: 'epnp')")
    X, uv = validate_correspondences(world_points, image_points, 4, "pnp")
    R, C = epnp_normalized(X, camera.normalized(uv), polish_iterations=polish_iterations)
    return Pose(R, C)
