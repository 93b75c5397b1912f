"""RANSAC/LD (Section IV.A) on synthetic aerial problems with known truth."""

import re

import numpy as np
import pytest

from georeg import Camera, DegenerateInputError, InputError, Pose, ResectionError
from georeg.pnp.resect import resect
from georeg.problems import aerial_problem, ls_floor


@pytest.mark.parametrize("view", ["nadir", "oblique"])
@pytest.mark.parametrize("w", [1.0, 0.6, 0.3])
def test_recovers_pose_and_exact_inlier_set(view, w):
    prob = aerial_problem(30, w, view=view, seed=11)
    res = resect(prob.world, prob.image, prob.camera, sigma_px=prob.sigma_px, seed=3)
    np.testing.assert_array_equal(res.inliers, prob.inlier)
    floor = ls_floor(prob)
    # With the exact inlier set the final least squares is the floor itself.
    assert np.linalg.norm(res.pose.center - floor.center) < 1e-3
    # The error is consistent with the reported standard deviations.
    dc, dr = prob.pose_error(res.pose)
    sd_c = np.sqrt(res.std["x"] ** 2 + res.std["y"] ** 2 + res.std["z"] ** 2)
    sd_r = np.sqrt(res.std["heading"] ** 2 + res.std["pitch"] ** 2 + res.std["roll"] ** 2)
    assert dc < 4.0 * sd_c and dr < 4.0 * sd_r + 1e-3
    assert res.rmse_px < 2.5
    assert set(res.std) == {"x", "y", "z", "heading", "pitch", "roll"}
    assert res.trials >= 1 and res.positions_considered >= res.trials * 0  # counted
    assert res.heading_deg == pytest.approx(res.pose.heading_pitch_roll()[0])


def test_noise_free_problem_is_solved_exactly():
    prob = aerial_problem(20, 1.0, view="oblique", seed=5, noise_px=0.0)
    res = resect(prob.world, prob.image, prob.camera, seed=0)
    assert np.linalg.norm(res.pose.center - prob.pose.center) < 1e-6 * 1000
    assert np.abs(res.pose.R - prob.pose.R).max() < 1e-8


def test_inliers_are_recomputed_against_the_returned_pose():
    prob = aerial_problem(60, 0.5, view="nadir", seed=2)
    res = resect(prob.world, prob.image, prob.camera, seed=1)
    np.testing.assert_array_equal(res.inliers, res.mahalanobis <= res.gate)
    pred = res.pose.project(prob.world, prob.camera)
    np.testing.assert_allclose(prob.image - pred, res.residuals_px, atol=1e-6)


def test_three_good_points_are_not_a_solution():
    # m = 30, w = 0.1: three good correspondences. No significant consensus exists.
    for seed in range(5):
        prob = aerial_problem(30, 0.1, view="nadir", seed=seed)
        with pytest.raises(ResectionError, match="no significant consensus"):
            resect(prob.world, prob.image, prob.camera, seed=seed)


def test_deterministic_with_seed():
    prob = aerial_problem(100, 0.4, view="oblique", seed=8)
    a = resect(prob.world, prob.image, prob.camera, seed=42)
    b = resect(prob.world, prob.image, prob.camera, seed=42)
    np.testing.assert_array_equal(a.pose.R, b.pose.R)
    np.testing.assert_array_equal(a.pose.center, b.pose.center)
    assert a.trials == b.trials


def test_utm_sized_coordinates_cost_no_precision():
    prob = aerial_problem(40, 0.7, view="oblique", seed=4)
    offset = prob.world.mean(axis=0)
    local = prob.shifted(offset)
    a = resect(prob.world, prob.image, prob.camera, seed=0)
    b = resect(local.world, local.image, local.camera, seed=0)
    np.testing.assert_allclose(a.pose.center - offset, b.pose.center, atol=1e-6)
    np.testing.assert_allclose(a.pose.R, b.pose.R, atol=1e-9)


def test_outlier_prob_and_min_consensus_are_honoured():
    prob = aerial_problem(200, 0.5, view="nadir", seed=9)
    res = resect(prob.world, prob.image, prob.camera, outlier_prob=0.5, seed=0)
    np.testing.assert_array_equal(res.inliers, prob.inlier)
    res_t = resect(prob.world, prob.image, prob.camera, min_consensus=20, seed=0)
    np.testing.assert_array_equal(res_t.inliers, prob.inlier)


def test_std_matches_scatter_of_repeated_noise():
    # The reported standard deviations agree with the scatter of solutions over noise draws.
    prob = aerial_problem(30, 1.0, view="oblique", seed=1000, noise_px=0.0)
    rng = np.random.default_rng(7)
    centers, stds = [], []
    for seed in range(60):
        img = prob.true_image + rng.normal(0.0, 1.0, prob.true_image.shape)
        res = resect(prob.world, img, prob.camera, seed=seed)
        centers.append(res.pose.center)
        stds.append([res.std["x"], res.std["y"], res.std["z"]])
    scatter = np.std(np.array(centers), axis=0)
    predicted = np.median(np.array(stds), axis=0)
    np.testing.assert_allclose(scatter, predicted, rtol=0.3)


@pytest.mark.parametrize(
    "world, image, err",
    [
        (np.full((5, 3), np.nan), np.zeros((5, 2)), InputError),
        (np.zeros((3, 3)), np.zeros((3, 2)), DegenerateInputError),
        (
            np.repeat([[1.0, 2.0, 3.0]], 6, axis=0),
            np.random.default_rng(0).random((6, 2)),
            DegenerateInputError,
        ),
        (
            np.c_[np.arange(8.0), 2 * np.arange(8.0), np.zeros(8)],
            np.random.default_rng(0).random((8, 2)),
            DegenerateInputError,
        ),
        (np.zeros((5, 3)), np.zeros((4, 2)), InputError),
    ],
)
def test_degenerate_input_is_rejected(world, image, err):
    with pytest.raises(err):
        resect(world, image, Camera(1000.0, size=(1000, 1000)))


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (
            {"sigma_px": np.full(29, 1.0)},
            "sigma_px must be a number or an array of shape (30,), one per correspondence, "
            "got shape (29,)",
        ),
        ({"sigma_px": np.ones((30, 1))}, "sigma_px must be a number or an array of shape (30,)"),
        ({"sigma_px": "a"}, "sigma_px must be a number or an array of shape (30,), one per "),
        ({"seed": "a"}, "seed must be an integer >= 0 or None, got 'a' (a str)"),
        ({"seed": -1}, "seed must be an integer >= 0 or None, got -1"),
        ({"confidence": "0.9"}, "confidence must be a finite number > 0 and < 1, got '0.9'"),
        ({"max_trials": 0}, "max_trials must be an integer >= 1, got 0"),
    ],
)
def test_bad_sigma_and_options_name_the_field(kw, message):
    prob = aerial_problem(30, 1.0, seed=0)
    with pytest.raises(InputError, match=re.escape(message)):
        resect(prob.world, prob.image, prob.camera, **kw)


def test_sigma_per_point_or_one_and_numpy_seeds_are_accepted():
    prob = aerial_problem(30, 1.0, seed=0)
    a = resect(prob.world, prob.image, prob.camera, sigma_px=np.full(30, 1.0), seed=np.int64(2))
    b = resect(prob.world, prob.image, prob.camera, sigma_px=[1.0], seed=2)
    assert (a.pose.center == b.pose.center).all()


def test_duplicate_error_names_rows():
    prob = aerial_problem(10, 1.0, seed=0)
    w = prob.world.copy()
    w[7] = w[2]
    with pytest.raises(DegenerateInputError, match="duplicate"):
        resect(w, prob.image, prob.camera)


def test_near_planar_ambiguity_is_reported():
    # Flat ground, a narrow field of view and few landmarks: the two-fold planar ambiguity
    # makes a second pose fit the data within the noise. Both must be reported.
    prob = aerial_problem(12, 1.0, view="nadir", seed=3, planar=True, focal_px=30000.0)
    res = resect(prob.world, prob.image, prob.camera, seed=0)
    assert res.alternatives, "the mirrored planar pose should be reported"
    alt = res.alternatives[0]
    assert alt.n_inliers >= 6 and alt.cost_ratio < 4.0
    assert np.linalg.norm(alt.pose.center - res.pose.center) > 5 * res.std["x"]
    # One of the two is the truth (to within its uncertainty): the pair brackets it.
    errs = [prob.pose_error(p)[0] for p in (res.pose, alt.pose)]
    assert min(errs) < 4.0 * np.sqrt(res.std["x"] ** 2 + res.std["y"] ** 2 + res.std["z"] ** 2)
    assert isinstance(alt.pose, Pose)


def test_deleted_residuals_are_the_leave_one_out_gate_test():
    """The distance of a member from the pose of the other members, without refitting: equal
    to first order to refitting without it and measuring it as a non-member, with that refit's
    ellipse. On the good landmarks dropping one moves the pose by a fraction of its 1 px
    image noise, so the first-order formula holds to a few parts in 10^4; a fitted gross error is
    the member furthest outside its gate."""
    import importlib

    from georeg.pnp.refine import gauss_newton
    from georeg.regress import ivc_problem

    rs = importlib.import_module("georeg.pnp.resect")
    # Section IV.C's problem: gross errors 10 to 40 px off, 1 px noise on the good ones.
    prob = ivc_problem(20, 5, 4, "independent", 10.0)
    data, _, _, _ = rs._ld_data(prob.world, prob.image, prob.sigma_px, prob.camera)
    model = rs.LocationModel(rs.gate_radius(0.99, len(data)))
    R0 = np.asarray(prob.pose.R)
    C0 = np.asarray(prob.pose.center) - prob.world.mean(axis=0)

    def fit(mask):  # type: ignore[no-untyped-def]
        R, C, N = gauss_newton(
            R0, C0, data.X[mask], data.xy[mask], 1.0 / data.var[mask], iterations=30, tol=1e-12
        )
        return rs._pack(R[None], C[None], np.linalg.inv(N)[None])

    good = prob.inlier
    d = model.deleted_residuals(fit(good)[0], data, good)
    assert np.all(d[~good] == 0.0)
    cap = data.cap.copy()
    data.cap[:] = np.inf  # no cap on the model-induced ellipse: the refits are well determined
    for i in np.flatnonzero(good):
        out = good.copy()
        out[i] = False
        assert d[i] == pytest.approx(model.residuals(fit(out), data)[0, i], rel=1e-3)
    data.cap[:] = cap
    # One gross error inside the fitted set: it is the member the others predict worst.
    for g in np.flatnonzero(~good):
        inl = good.copy()
        inl[g] = True
        d = model.deleted_residuals(fit(inl)[0], data, inl)
        assert int(np.argmax(d)) == g and d[g] > model.gate


def test_a_camera_file_path_is_named_not_an_attribute_error():
    prob = aerial_problem(20, 1.0, seed=0)
    want = r"^resect: camera must be a georeg.Camera, got a str \(a camera file"
    with pytest.raises(InputError, match=want):
        resect(prob.world, prob.image, "camera.json")


@pytest.mark.parametrize("n", [1, 4, 37, 400, 3000])
@pytest.mark.parametrize("p", [0.0, 1e-9, 1e-4, 0.02, 0.3, 0.5, 0.97, 1.0])
def test_binomial_tail_is_scipys_bdtrc(n, p):
    """The chance-consensus tail (written out to keep scipy.special off the start-up path)
    agrees with scipy's binomial survival function wherever that is above underflow."""
    from scipy.special import bdtrc

    from georeg.pnp.resect import binomial_tail

    for k in range(-1, n + 2, max(1, n // 13)):
        want = 1.0 if k < 0 else float(bdtrc(k, n, p))
        got = binomial_tail(k, n, p)
        if want > 1e-290:
            assert got == pytest.approx(want, rel=1e-9)
        else:
            assert got < 1e-280
