"""Section IV.C of ``georeg regress``: the paper's least-squares pruning heuristic as real code
(its fit is genuine least squares, it follows the paper's stopping rule), the two layouts of
gross errors, and RANSAC/LD beside it on the same data. No expected output is written here:
the assertions follow from the math, with tolerances from the 1 px noise."""

from __future__ import annotations

import numpy as np
import pytest

from georeg import regress
from georeg.camera import Pose
from georeg.pnp.refine import refine
from georeg.regression_suites import SUITES

M, N_GROSS, MIN_GROSS = 20, 5, 10.0


def _approx(p, seed: int) -> Pose:
    rng = np.random.default_rng([seed, 1])
    h, pi, ro = p.pose.heading_pitch_roll()
    return Pose.from_heading_pitch_roll(
        np.asarray(p.pose.center) + rng.normal(0.0, 30.0, 3),
        *(np.array([h, pi, ro]) + rng.normal(0.0, 1.0, 3)),
    )


def _wssr(pose: Pose, p, keep) -> float:
    r = (pose.project(p.world[keep], p.camera) - p.image[keep]) / p.sigma_px[keep, None]
    return float(np.sum(r * r))


@pytest.mark.parametrize("layout", regress.IVC_LAYOUTS)
def test_ivc_problem_has_the_papers_gross_errors(layout: str):
    for seed in range(6):
        p = regress.ivc_problem(M, N_GROSS, seed, layout, MIN_GROSS)
        assert p.m == M and p.n_outliers == N_GROSS
        d = p.image - p.true_image
        dist = np.linalg.norm(d, axis=1)
        # Gross errors: "further than 10 pixels from their actual locations" (and <= 4x + noise).
        assert np.all(dist[~p.inlier] >= MIN_GROSS - 1e-9)
        assert np.all(dist[~p.inlier] <= 4 * MIN_GROSS + 5.0)
        # Good ones: 1 px Gaussian noise per coordinate (5 sigma bound on each coordinate).
        assert np.all(np.abs(d[p.inlier]) < 5.0)
        inside = (p.image >= 0) & (p.image <= np.asarray(p.camera.size, dtype=float))
        assert inside.all()
        if layout == "shifted":
            # One common displacement, up to each mistake's own noise (5 sigma per coordinate).
            g = d[~p.inlier]
            assert np.all(np.abs(g - g.mean(axis=0)) < 2 * 5.0)
            # The mistakes are the landmarks nearest (in the image) one of them.
            gi = set(np.flatnonzero(~p.inlier).tolist())
            assert any(
                set(
                    np.argsort(np.linalg.norm(p.true_image - p.true_image[c], axis=1))[:N_GROSS]
                ).__eq__(gi)
                for c in range(M)
            )
    # The same landmarks, camera and pose for both layouts of a seed.
    a = regress.ivc_problem(M, N_GROSS, 3, "independent", MIN_GROSS)
    b = regress.ivc_problem(M, N_GROSS, 3, "shifted", MIN_GROSS)
    np.testing.assert_array_equal(a.world, b.world)
    np.testing.assert_array_equal(a.true_image, b.true_image)


@pytest.mark.parametrize("scale", ["fit", "prior"])
@pytest.mark.parametrize("layout", regress.IVC_LAYOUTS)
def test_ls_pruning_is_least_squares_and_follows_the_papers_rule(layout: str, scale: str):
    for seed in range(5):
        p = regress.ivc_problem(M, N_GROSS, seed, layout, MIN_GROSS)
        pr = regress.ls_pruning(
            p.world, p.image, p.camera, _approx(p, seed), sigma_px=p.sigma_px, scale=scale
        )
        keep = pr.kept
        # Genuine least squares: refitting the kept set from the returned pose does not move
        # it, and no pose (the truth included) has a smaller weighted SSR on that set.
        again = refine(pr.pose, p.world[keep], p.image[keep], p.camera, sigma_px=p.sigma_px[keep])
        assert np.linalg.norm(np.asarray(again.pose.center) - pr.pose.center) < 1e-3
        assert _wssr(pr.pose, p, keep) <= _wssr(again.pose, p, keep) * (1 + 1e-9) + 1e-9
        assert _wssr(pr.pose, p, keep) <= _wssr(p.pose, p, keep) + 1e-6
        # The paper's rule: every tentative deletion but the last was a gross error (normalized
        # error above three sigma) and stayed out; the last was consistent and was put back
        # (unless the data ran out first).
        tested = pr.tested
        assert len(tested) >= 1
        assert all(e > regress.PRUNE_SIGMAS for _, e in tested[: pr.deletions])
        if keep.sum() > 6:
            assert len(tested) == pr.deletions + 1
            assert tested[-1][1] <= regress.PRUNE_SIGMAS and keep[tested[-1][0]]
        deleted = {j for j, _ in tested[: pr.deletions]}
        assert deleted == set(np.flatnonzero(~keep))
        # The first deletion is the worst residual of the all-data least-squares fit.
        full = refine(_approx(p, seed), p.world, p.image, p.camera, sigma_px=p.sigma_px)
        worst = int(np.argmax(np.linalg.norm(full.residuals_px, axis=1)))
        assert tested[0][0] == worst


def test_ls_pruning_normalized_error_is_bounded_by_the_raw_error():
    """The normalized error divides the raw left-out error by at least its own noise sigma
    (the model's prediction uncertainty only adds to it, and little with 15+ landmarks)."""
    p = regress.ivc_problem(M, N_GROSS, 1, "independent", MIN_GROSS)
    pr = regress.ls_pruning(p.world, p.image, p.camera, p.pose, sigma_px=p.sigma_px, scale="prior")
    keep = np.ones(M, dtype=bool)
    for j, e in pr.tested:
        trial = keep.copy()
        trial[j] = False
        fit = refine(pr.pose, p.world[trial], p.image[trial], p.camera, sigma_px=1.0)
        raw = float(np.linalg.norm(fit.pose.project(p.world[j : j + 1], p.camera)[0] - p.image[j]))
        assert e <= raw / p.sigma_px[j] + 1e-4
        # ... and by no more than the model's prediction spread of a few tenths of a pixel.
        assert e >= raw / (p.sigma_px[j] * 1.5)
        if e > regress.PRUNE_SIGMAS:
            keep = trial
    with pytest.raises(Exception, match="scale"):
        regress.ls_pruning(p.world, p.image, p.camera, p.pose, scale="median")  # type: ignore[arg-type]


def test_ivc_suite_runs_every_method_on_the_same_data_and_reports_the_counts(tmp_path):
    n = 8
    res = regress.run(["ivc"], trials=n, mode="quick")
    recs = res["records"]
    layouts = SUITES["ivc"].params["layouts"]
    assert len(recs) == n * len(layouts) * len(regress.IVC_METHODS)
    for layout in layouts:
        seeds = {
            m: [r["seed"] for r in recs if r["group"] == layout and r["method"] == m]
            for m in regress.IVC_METHODS
        }
        assert len({tuple(v) for v in seeds.values()}) == 1 and len(seeds["resect"]) == n
    for r in recs:
        assert r["returned"], r
        assert r["n_gross"] == N_GROSS and r["m"] == M
        assert r["gross_kept"] + r["good_dropped"] + r["n_final"] >= r["n_good"]
        assert r["precision"] == pytest.approx((r["n_final"] - r["gross_kept"]) / r["n_final"])
        assert r["recall"] == pytest.approx((r["n_good"] - r["good_dropped"]) / r["n_good"])
        if r["method"] == "resect":
            # RANSAC/LD removes every gross error (all >= 10 px, its gates ~4 sigma = 4 px) in
            # these trials; with exactly the good set its pose is that set's least squares.
            assert r["gross_kept"] == 0, r
            if r["exact"]:
                p = regress.ivc_problem(M, N_GROSS, r["seed"], r["group"], MIN_GROSS)
                ls = refine(p.pose, p.world[p.inlier], p.image[p.inlier], p.camera)
                assert r["center_err_m"] == pytest.approx(p.pose_error(ls.pose)[0], abs=0.05)
    # The report states the per-method counts of the records, whatever they are.
    regress.write_report(res, tmp_path)
    md = (tmp_path / "report.md").read_text()
    for layout in layouts:
        for m in regress.IVC_METHODS:
            g = [r for r in recs if r["group"] == layout and r["method"] == m]
            k = sum(r["gross_kept"] > 0 for r in g)
            assert f"{k}/{len(g)}" in md
    assert "first problem on which the heuristic failed" in md or "kept no gross" in md


def test_normalized_error_uses_the_distorted_pixel_jacobian():
    """With lens distortion the prediction covariance needs d pixels / d pose through the
    distortion: the normalized error equals one built from a finite-difference Jacobian."""
    import dataclasses

    from georeg.camera import Distortion

    p = regress.ivc_problem(M, N_GROSS, 2, "independent", MIN_GROSS)
    cam = dataclasses.replace(p.camera, distortion=Distortion(k1=-0.05, p1=0.001))
    img = cam.pixels(p.camera.normalized(p.true_image)) + (p.image - p.true_image)
    keep = np.arange(M) != 0
    fit = refine(p.pose, p.world[keep], img[keep], cam)
    R, C = np.asarray(fit.pose.R), np.asarray(fit.pose.center)

    def pix(dp: np.ndarray) -> np.ndarray:
        from georeg.rotation import rotvec_to_matrix

        # The native parameters: centre shift, then a rotation in camera axes (R' = exp(t) R).
        return Pose(rotvec_to_matrix(dp[3:]) @ R, C + dp[:3]).project(p.world[:1], cam)[0]

    h = np.r_[np.full(3, 1e-3), np.full(3, 1e-7)]
    J = np.stack(
        [(pix(np.eye(6)[k] * h[k]) - pix(-np.eye(6)[k] * h[k])) / (2 * h[k]) for k in range(6)],
        axis=1,
    )
    cov = np.eye(2) + J @ np.asarray(fit.covariance_native) @ J.T
    e = fit.pose.project(p.world[:1], cam)[0] - img[0]
    want = float(np.sqrt(e @ np.linalg.solve(cov, e)))
    assert regress._left_out_error(fit, p.world[0], img[0], cam, 1.0) == pytest.approx(
        want, rel=1e-3
    )


@pytest.mark.parametrize("layout", regress.IVC_LAYOUTS)
def test_resect_removes_every_gross_error(layout: str):
    """RANSAC/LD on a seeded block of IV.C problems returns exactly the true inlier set, and so
    the least-squares pose of the true inliers.

    The premise, checked first on every problem: the consensus of the least-squares pose of
    the true inliers, with resect's own gates, is the true inlier set. It follows from the
    setting: the gates hold every good landmark with probability >= G = 0.99 (Bonferroni over
    the 20), and a gross error 10 to 40 px off lies far outside a gate of ~3.9 sigma around a
    prediction whose own spread is a fraction of a pixel. resect ranks consensus sets by the
    truncated quadratic cost of their least-squares pose: dropping a good landmark adds
    gate^2 to it, and keeping a gross error adds the misfit it spreads over the others, so it
    must return that set. Seeds 0-99 hold the
    problems on which resect used to keep 1-3 gross errors (seed 48 of the independent layout;
    1, 28, 42, 45, 64, 67, 76, 79, 91 of the shifted one, whose five gross errors share one
    displacement and so move the least-squares pose together).
    """
    import importlib

    from scipy.stats import chi2

    from georeg.pnp.resect import resect

    rs = importlib.import_module("georeg.pnp.resect")
    seeds = range(100)
    for seed in seeds:
        p = regress.ivc_problem(M, N_GROSS, seed, layout, MIN_GROSS)
        good = p.inlier
        ls = refine(
            p.pose,
            p.world[good],
            p.image[good],
            p.camera,
            sigma_px=p.sigma_px[good],
            variance="a-priori",
        )
        data, origin, _, _ = rs._ld_data(p.world, p.image, p.sigma_px, p.camera)
        gate = rs.gate_radius(0.99, M)
        params = rs._pack(
            np.asarray(ls.pose.R)[None],
            (np.asarray(ls.pose.center) - origin)[None],
            np.asarray(ls.covariance_native)[None],
        )
        d = rs.LocationModel(gate).residuals(params, data)[0]
        np.testing.assert_array_equal(d <= gate, good, err_msg=f"premise, seed {seed}")

        res = resect(p.world, p.image, p.camera, sigma_px=p.sigma_px, seed=seed)
        assert not np.any(res.inliers & ~good), f"gross error kept, seed {seed}"
        np.testing.assert_array_equal(res.inliers, good, err_msg=f"seed {seed}")
        # The same least-squares problem: only the convergence tolerance separates the poses.
        sd_c = float(np.sqrt(ls.std["x"] ** 2 + ls.std["y"] ** 2 + ls.std["z"] ** 2))
        assert np.linalg.norm(res.pose.center - ls.pose.center) < 0.01 * sd_c, seed
        # ... and the pose error is that of least squares under 1 px noise: its centre error,
        # normalized by the reported covariance, is chi-square with 3 degrees of freedom
        # (bound at 1 % over the whole block, Bonferroni).
        e = np.asarray(res.pose.center) - np.asarray(p.pose.center)
        q = float(e @ np.linalg.solve(res.covariance[:3, :3], e))
        assert q < chi2.ppf(1.0 - 0.01 / (2 * len(seeds)), 3), (seed, q)
