"""Batch pipelines over whole flights (run as scripts: ``python -m pipelines.flight``)."""
