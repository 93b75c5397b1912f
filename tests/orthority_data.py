"""Where the tests find Orthority's test data (``../shared/data/orthority_aerial_frames_eo``:
the NGI frames with their EO, the drone frames), and the mark of a test that needs it."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "orthority_aerial_frames_eo"
IO = DATA / "io"
_skip_without_data = pytest.mark.skipif(
    not (IO / "ngi_xyz_opk.csv").is_file(), reason=f"{DATA} absent"
)


def needs_data(f: Any) -> Any:
    """Mark a test as using ../shared/data (Orthority's test data), skipped when absent."""
    return pytest.mark.shared_data(_skip_without_data(f))


def first_valid_mosaic(orthos: Iterable[Any]) -> Any:
    """Orthophotos on one grid (:class:`georeg.ortho.OrthoImage`) merged, each cell from the
    first that sees it: the reference mosaic the real-data tests build from known poses."""
    out = None
    for o in orthos:
        if out is None:
            out = o
        else:
            m = ~out.valid & o.valid
            out.data[:, m] = o.data[:, m]
            out.valid |= m
    assert out is not None, "no orthophoto to merge"
    return out
