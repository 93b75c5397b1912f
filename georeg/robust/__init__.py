"""The RANSAC paradigm, model-agnostic: engine, samplers, trial-count theory, example models."""

from .engine import RansacModel, RansacOptions, RansacResult, ransac
from .models import Circle2D, Line2D
from .samplers import (
    ExhaustiveSampler,
    ProsacSampler,
    Sampler,
    SpreadSampler,
    UniformSampler,
    make_sampler,
    prosac_schedule,
)
from .theory import consensus_threshold, expected_trials, trials_for_confidence, trials_sd

__all__ = [
    "ransac",
    "RansacModel",
    "RansacOptions",
    "RansacResult",
    "Line2D",
    "Circle2D",
    "Sampler",
    "UniformSampler",
    "ProsacSampler",
    "SpreadSampler",
    "ExhaustiveSampler",
    "make_sampler",
    "prosac_schedule",
    "expected_trials",
    "trials_sd",
    "trials_for_confidence",
    "consensus_threshold",
]
