"""Location determination: minimal and n-point solvers, refinement and RANSAC/LD resection.

Solvers, the robust estimator and refinement are kept apart (as PoseLib does): ``p3p`` /
``p4p_planar`` / ``dlt`` / ``pnp`` are minimal or linear solvers, ``refine`` is least squares,
``resect`` is the paper's RANSAC/LD algorithm that combines them with :mod:`georeg.robust`.
"""

from .dlt import dlt, dlt_matrix
from .npoint import pnp
from .p3p import p3p, p3p_batch
from .p4p import P4PSteps, fischler_bolles_p4p, p4p_planar
from .refine import RefineOptions, RefineResult, covariance_hpr, refine
from .resect import MIN_CONSENSUS, Alternative, Resection, ResectOptions, gate_radius, resect

__all__ = [
    "p3p",
    "p3p_batch",
    "p4p_planar",
    "fischler_bolles_p4p",
    "P4PSteps",
    "dlt",
    "dlt_matrix",
    "pnp",
    "refine",
    "RefineOptions",
    "RefineResult",
    "covariance_hpr",
    "resect",
    "Resection",
    "ResectOptions",
    "Alternative",
    "gate_radius",
    "MIN_CONSENSUS",
]
