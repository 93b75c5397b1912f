"""Acceptance of RANSAC/LD: 200 seeded synthetic aerial problems (the issue's "Done when").

2000x2000 px, f = 2000 px, 30 landmarks, 1 px noise, gross errors >= 10 px, w from 0.8 down to
0.2, nadir and oblique: the exact inlier set in at least 99 % of the trials.
"""

import itertools

import numpy as np
import pytest

from georeg import ResectionError
from georeg.pnp.resect import resect
from georeg.problems import aerial_problem

SETTINGS = list(itertools.product([0.8, 0.6, 0.4, 0.2], ["nadir", "oblique"]))


@pytest.mark.slow
def test_exact_inlier_set_in_99_percent_of_200_trials():
    exact = 0
    wrong_success = 0
    failures = []
    for k in range(200):
        w, view = SETTINGS[k % len(SETTINGS)]
        prob = aerial_problem(30, w, view=view, seed=10_000 + k)
        try:
            res = resect(prob.world, prob.image, prob.camera, sigma_px=prob.sigma_px, seed=k)
        except ResectionError as e:
            failures.append((k, w, view, str(e)[:80]))
            continue
        if np.array_equal(res.inliers, prob.inlier):
            exact += 1
        else:
            failures.append((k, w, view, "inliers differ"))
        # A returned pose must be consistent with the truth within its own uncertainty.
        dc, _ = prob.pose_error(res.pose)
        sd = np.sqrt(res.std["x"] ** 2 + res.std["y"] ** 2 + res.std["z"] ** 2)
        if dc > 5.0 * sd:
            wrong_success += 1
    assert exact >= 198, failures
    assert wrong_success == 0
