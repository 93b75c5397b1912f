"""Benchmark of georeg's P3P solvers: Fischler-Bolles closed form, iterative, Lambda Twist, Kneip.

Run ``python bench/bench_p3p.py [--n 20000] [--n-iterative 1000] [--seed 0]``.

For each problem family it reports, per method: time per triple (scalar ``p3p()`` calls and the
batched cores), the distribution of the error of the *best* returned solution against the
known truth (rotation in degrees; centre relative to the camera-to-point distance), and the
fraction of problems where the true solution was missed (best relative error > 1e-6 or no
solution at all).

Problem families
----------------
general     random rotation, three points in a 90 degree field of view at depths 2-10
aerial      UTM-sized coordinates, camera 1.5-3 km up, heading any, pitch/roll +-15 deg,
            triples spread over ~1 km of nearly flat ground (10 m relief), 60 deg field
narrow      aerial, but a 1.5 deg field of view on a 40 m patch from 2-3 km (near-degenerate:
            the rays are almost parallel)
flat-tri    aerial, with nearly collinear triples (third point 2 % of the base off the line)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from georeg.pnp.p3p import (  # noqa: E402
    p3p,
    p3p_batch,
    p3p_fischler_bolles_batch,
    p3p_kneip_batch,
)
from georeg.rotation import rotation_from_hpr, rotvec_to_matrix  # noqa: E402

MISS_TOL = 1e-6


def _rot_batch(rng: np.random.Generator, k: int, aerial: bool) -> np.ndarray:
    if not aerial:
        return rotvec_to_matrix(rng.normal(size=(k, 3)))
    h, p, r = rng.uniform(0, 360, k), rng.uniform(-15, 15, k), rng.uniform(-15, 15, k)
    return np.stack([rotation_from_hpr(*a) for a in zip(h, p, r, strict=True)])


def make_problems(family: str, k: int, seed: int) -> tuple[np.ndarray, ...]:
    """World (k, 3, 3), bearings (k, 3, 3), true R (k, 3, 3), true C (k, 3), scale (k,)."""
    rng = np.random.default_rng(seed)
    aerial = family != "general"
    R = _rot_batch(rng, k, aerial)
    if family == "general":
        C = rng.uniform(-10, 10, (k, 3))
        xy = rng.uniform(-1, 1, (k, 3, 2))
        Xc = np.concatenate([xy, np.ones((k, 3, 1))], -1) * rng.uniform(2, 10, (k, 3, 1))
        X = np.einsum("kji,kpj->kpi", R, Xc) + C[:, None]
    else:
        C = np.array([500_000.0, 4_500_000.0, 0.0]) + rng.uniform(-1e3, 1e3, (k, 3))
        C[:, 2] = rng.uniform(1500, 3000, k)
        half = {"aerial": np.tan(np.radians(30)), "narrow": np.tan(np.radians(0.75))}.get(
            family, np.tan(np.radians(30))
        )
        xy = rng.uniform(-half, half, (k, 3, 2))
        if family == "flat-tri":
            t = rng.uniform(0.2, 0.8, k)
            xy[:, 2] = xy[:, 0] + t[:, None] * (xy[:, 1] - xy[:, 0])
            d = xy[:, 1] - xy[:, 0]
            xy[:, 2] += 0.02 * np.stack([-d[:, 1], d[:, 0]], -1)
        rays = np.einsum("kji,kpj->kpi", R, np.concatenate([xy, np.ones((k, 3, 1))], -1))
        ground = rng.normal(0, 10 if family != "narrow" else 1, (k, 3))
        t = (ground - C[:, None, 2]) / rays[..., 2]
        X = C[:, None] + t[..., None] * rays
    Xc = np.einsum("kij,kpj->kpi", R, X - C[:, None])
    keep = np.all(Xc[..., 2] > 0, axis=1)
    F = Xc / np.linalg.norm(Xc, axis=-1, keepdims=True)
    scale = np.linalg.norm(X - C[:, None], axis=-1).max(axis=1)
    return X[keep], F[keep], R[keep], C[keep], scale[keep]


def _best_errors(
    Rs: np.ndarray, Cs: np.ndarray, valid: np.ndarray, R: np.ndarray, C: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Best (rotation deg, relative centre) error over the returned solutions (k,)."""
    # angle = 2 asin(|R1 - R2|_F / sqrt(8)): no arccos round-off floor near zero
    fro = np.linalg.norm(Rs - R[:, None], axis=(-2, -1))
    er = np.degrees(2 * np.arcsin(np.clip(fro / np.sqrt(8), 0, 1)))
    ec = np.linalg.norm(Cs - C[:, None], axis=-1) / s[:, None]
    er = np.where(valid, er, np.inf)
    ec = np.where(valid, ec, np.inf)
    best = np.argmin(ec, axis=1)
    return np.take_along_axis(er, best[:, None], 1)[:, 0], np.take_along_axis(ec, best[:, None], 1)[
        :, 0
    ]


def _scalar_as_batch(method: str) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, ...]]:
    def run(X: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, ...]:
        k = len(X)
        Rs = np.full((k, 4, 3, 3), np.nan)
        Cs = np.full((k, 4, 3), np.nan)
        valid = np.zeros((k, 4), bool)
        for i in range(k):
            try:
                sols = p3p(X[i], F[i], method=method)  # type: ignore[arg-type]
            except ValueError:
                sols = []
            for j, s in enumerate(sols[:4]):
                Rs[i, j], Cs[i, j], valid[i, j] = s.R, s.center, True
        return Rs, Cs, valid

    return run


def _fmt(x: float) -> str:
    return "inf" if not np.isfinite(x) else f"{x:.1e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=20000, help="problems per family (batched methods)")
    ap.add_argument("--n-scalar", type=int, default=2000, help="problems for scalar timings")
    ap.add_argument(
        "--n-iterative", type=int, default=1000, help="problems for the iterative method"
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    batched: dict[str, Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, ...]]] = {
        "lambda-twist": p3p_batch,
        "fischler-bolles": p3p_fischler_bolles_batch,
        "fischler-bolles raw": lambda X, F: p3p_fischler_bolles_batch(X, F, polish=False),
        "kneip": p3p_kneip_batch,
    }
    scalar = {
        m: _scalar_as_batch(m) for m in ("lambda-twist", "fischler-bolles", "kneip", "iterative")
    }

    print(
        f"{'family':9s} {'method':20s} {'n':>6s} {'us/triple':>10s} {'us/scalar':>10s} "
        f"{'rot med':>8s} {'rot p99':>8s} {'rot max':>8s} {'C med':>8s} {'C p99':>8s} "
        f"{'C max':>8s} {'missed':>8s}"
    )
    for fi, family in enumerate(("general", "aerial", "narrow", "flat-tri")):
        X, F, R, C, s = make_problems(family, args.n, args.seed + fi)
        for name in (
            "lambda-twist",
            "kneip",
            "fischler-bolles",
            "fischler-bolles raw",
            "iterative",
        ):
            if name == "iterative":
                n = min(args.n_iterative, len(X))
                fn = scalar["iterative"]
                t0 = time.perf_counter()
                Rs, Cs, valid = fn(X[:n], F[:n])
                t_batch = float("nan")
                t_scalar = (time.perf_counter() - t0) / n * 1e6
            else:
                n = len(X)
                fn = batched[name]
                fn(X[:100], F[:100])  # warm-up
                t0 = time.perf_counter()
                Rs, Cs, valid = fn(X, F)
                t_batch = (time.perf_counter() - t0) / n * 1e6
                t_scalar = float("nan")
                if name in scalar:
                    ns = min(args.n_scalar, n)
                    t0 = time.perf_counter()
                    scalar[name](X[:ns], F[:ns])
                    t_scalar = (time.perf_counter() - t0) / ns * 1e6
            er, ec = _best_errors(Rs, Cs, valid, R[:n], C[:n], s[:n])
            missed = np.mean(~((ec < MISS_TOL) & (np.radians(er) < MISS_TOL)))
            fin = np.isfinite(ec)
            q = (lambda a: (np.median(a), np.percentile(a, 99), a.max())) if fin.any() else None
            erq = q(er[fin]) if q else (np.inf,) * 3
            ecq = q(ec[fin]) if q else (np.inf,) * 3
            tb = f"{t_batch:10.2f}" if np.isfinite(t_batch) else f"{'-':>10s}"
            ts = f"{t_scalar:10.1f}" if np.isfinite(t_scalar) else f"{'-':>10s}"
            print(
                f"{family:9s} {name:20s} {n:6d} {tb} {ts} "
                + " ".join(f"{_fmt(v):>8s}" for v in (*erq, *ecq))
                + f" {100 * missed:7.3f}%"
            )
        print()


if __name__ == "__main__":
    main()
