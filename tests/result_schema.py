"""RESULT.json against its JSON Schema (``docs/result.schema.json``, draft 2020-12, with format
checks), as every test that writes a RESULT.json reads it back: the schema file is the
independent definition, jsonschema the consumer."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "docs" / "result.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(
    SCHEMA, format_checker=jsonschema.Draft202012Validator.FORMAT_CHECKER
)


def schema_errors(d: Any) -> list[str]:
    """Every way ``d`` breaks the schema, as ``path: message`` lines."""
    return sorted(f"{e.json_path}: {e.message}" for e in VALIDATOR.iter_errors(d))


def assert_valid(d: Any) -> None:
    """``d`` is a valid RESULT.json document."""
    errors = schema_errors(d)
    assert not errors, "\n".join(errors[:20])


def read_valid(path: str | Path) -> dict[str, Any]:
    """The RESULT.json at ``path``, read as JSON and checked against the schema."""
    d = json.loads(Path(path).read_text())
    assert_valid(d)
    return d
