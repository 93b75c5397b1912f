"""The RANSAC paradigm, model-agnostic: engine, samplers, trial-count theory, example models."""
