"""The seeded suites of ``georeg regress``, as data (Fischler & Bolles 1980, Section IV).

Each :class:`Suite` names a runner of :mod:`georeg.regress`, its parameters and its trial
counts (default, ``--quick`` and ``--full``). The paper's printed numbers are kept here too, so
that the report can show them beside ours; they are quoted, never asserted.

``pipelines/regression.py`` is the runnable definition from a checkout; this module is the one
the installed ``georeg regress`` command uses (``pipelines/`` is not installed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "Suite",
    "SUITES",
    "QUICK_PARAMS",
    "FULL_PARAMS",
    "PAPER_TABLE1",
    "PAPER_IVE_STD",
    "PAPER_IVC",
    "FEET",
]

#: Metres per international foot (the paper's units in Section IV.E).
FEET = 0.3048


@dataclass(frozen=True)
class Suite:
    """One seeded scenario suite.

    Attributes
    ----------
    name : str
        Identifier used by ``--suite``.
    title : str
        Heading in the report.
    runner : str
        Name of the runner in :data:`georeg.regress.RUNNERS`.
    params : dict
        Keyword parameters of the runner (``--set KEY=VALUE`` overrides them).
    trials : int
        Trials per setting of a default run.
    quick : int
        Trials per setting of a ``--quick`` run (CI).
    full : int
        Trials per setting of a ``--full`` run.
    """

    name: str
    title: str
    runner: str
    params: dict[str, Any] = field(default_factory=dict)
    trials: int = 50
    quick: int = 5
    full: int = 200


SUITES: dict[str, Suite] = {
    s.name: s
    for s in (
        Suite(
            "ivc",
            "Section IV.C: least-squares pruning against RANSAC/LD",
            "ivc",
            {
                "m": 20,
                "n_gross": 5,
                "noise_px": 1.0,
                "min_gross_px": 10.0,
                "layouts": ("independent", "shifted"),
                "approx_sigma_m": 30.0,
                "approx_sigma_deg": 1.0,
                "max_trials": None,
            },
            trials=100,
            quick=8,
            full=500,
        ),
        Suite(
            "table1",
            "Table 1: synthetic problems of 30 landmarks",
            "table1",
            {
                "m": 30,
                "ws": (0.8, 0.6),
                "views": ("nadir", "oblique"),
                "noise_px": 1.0,
                "min_gross_px": 10.0,
                "max_trials": None,
            },
            trials=50,
            quick=5,
            full=250,
        ),
        Suite(
            "ive",
            "Section IV.E: the 'real' problem's geometry, and calibration of the reported sigmas",
            "ive",
            {
                "m": 25,
                "n_gross": 3,
                "altitude_ft": 4000.0,
                "lens_in": 6.0,
                "size_px": 2000,
                "gsd_ft": 2.0,
                "noise_px": 1.0,
                "min_gross_px": 10.0,
                "max_trials": None,
            },
            trials=500,
            quick=20,
            full=2000,
        ),
        Suite(
            "breakdown",
            "Beyond the paper: breakdown against the inlier ratio, with poselib and pycolmap",
            "breakdown",
            {
                "ms": (30, 100, 300, 1000),
                "ws": (0.9, 0.7, 0.5, 0.3, 0.2, 0.1, 0.05),
                "noise_px": 1.0,
                "min_gross_px": 10.0,
                "peers": True,
                "max_trials": None,
            },
            trials=8,
            quick=2,
            full=40,
        ),
        Suite(
            "danger",
            "Beyond the paper: the danger cylinder and the ambiguous P3P configurations",
            "danger",
            {
                "ratios": (
                    0.0,
                    0.5,
                    0.8,
                    0.9,
                    0.95,
                    0.98,
                    0.99,
                    1.0,
                    1.01,
                    1.02,
                    1.05,
                    1.1,
                    1.2,
                    1.5,
                    2.0,
                ),
                "height_m": 1000.0,
                "radius_m": 400.0,
                "focal_px": 1000.0,
                "noise_px": 1.0,
                "circle_ratios": (0.0, 0.5, 0.9, 1.0, 1.1, 1.5),
                "circle_m": 12,
                "circle_gross": 2,
            },
            trials=30,
            quick=3,
            full=200,
        ),
        Suite(
            "image",
            "Beyond the paper: image-level suites on rendered photos of the sample scene "
            "(and of ../shared/data when present)",
            "image",
            {
                "levels": "hardest",
                "size_px": (600, 400),
                "supersample": 2,
                "shared": True,
                "shared_levels": "base",
            },
            trials=1,
            quick=1,
            full=3,
        ),
    )
}

#: Quick runs use a smaller breakdown grid (the full grid is minutes), a shorter danger-cylinder
#: grid and the image suite's base case on the bundled scene only.
QUICK_PARAMS: dict[str, dict[str, Any]] = {
    "breakdown": {"ms": (30, 100), "ws": (0.9, 0.5, 0.2)},
    "danger": {"ratios": (0.0, 0.9, 0.99, 1.0, 1.01, 1.1, 2.0), "circle_ratios": (0.0, 1.0)},
    "image": {"levels": "base", "shared": False},
}

#: Full runs render every level of every image factor (not only the hardest), on the shared
#: scenes too.
FULL_PARAMS: dict[str, dict[str, Any]] = {
    "image": {"levels": "all", "shared_levels": "all"},
}

#: The paper's Table 1 (Section IV.D): rows of (good correspondences, final consensus set,
#: triples considered, camera positions considered) for "ten typical problems".
PAPER_TABLE1: dict[float, list[tuple[int, int, int, int]]] = {
    0.8: [(22, 19, 6, 10), (23, 23, 1, 3), (19, 19, 2, 3), (25, 25, 1, 2), (24, 23, 3, 8)],
    0.6: [(21, 20, 11, 21), (17, 17, 1, 1), (17, 16, 6, 8), (18, 16, 9, 21), (21, 18, 9, 15)],
}

#: The paper's final standard deviations of Section IV.E (feet and degrees).
PAPER_IVE_STD: dict[str, float] = {
    "x": 0.1,
    "y": 6.4,
    "z": 2.1,
    "heading": 0.01,
    "pitch": 0.10,
    "roll": 0.12,
}

#: Section IV.C as printed: the pruning heuristic deleted two gross errors, then stopped after
#: a third deletion and returned 18 correspondences of which three were gross errors; RANSAC
#: found the correct solution on its second triple with all good and no gross correspondences.
PAPER_IVC: dict[str, Any] = {
    "m": 20,
    "gross": 5,
    "heuristic_kept": 18,
    "heuristic_gross_kept": 3,
    "ransac_gross_kept": 0,
    "ransac_triples": 2,
}
