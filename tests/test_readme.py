"""The README's Python example runs as written, on the bundled sample scene."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import rasterio

import georeg

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_imagery"


def _python_example() -> str:
    """The README's Python block from its georegister part on (the resect part above it
    needs correspondences of the reader's own)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (block,) = [b for b in blocks if "georeg.georegister(" in b]
    return block[block.index("approx = ") :]


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_readme_python_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copy(SAMPLE / "nadir.jpg", tmp_path / "photo.jpg")
    shutil.copy(SAMPLE / "ortho.tif", tmp_path / "ortho.tif")
    shutil.copy(SAMPLE / "dem.tif", tmp_path / "dem.tif")
    shutil.copy(SAMPLE / "nadir.approx.json", tmp_path / "APPROX.json")
    monkeypatch.chdir(tmp_path)
    names = {"georeg": georeg, "cam": georeg.read_camera(SAMPLE / "camera.json")}
    exec(compile(_python_example(), "README.md", "exec"), names)

    truth = json.loads((SAMPLE / "nadir.truth.json").read_text())
    c = np.asarray(names["result"].center, dtype=float)
    t = np.asarray(truth["pose"]["center"], dtype=float)
    assert np.hypot(*(c[:2] - t[:2])) < 0.5  # the sample's GSD is about 1.4 m
    written = json.loads((tmp_path / "RESULT.json").read_text())
    assert written["center"]["x"] == pytest.approx(c[0], abs=1e-3)
    assert (tmp_path / "eo.csv").read_text().count("\n") == 2  # header and the photo
    assert names["footprints"]["type"] == "FeatureCollection"
    with rasterio.open(tmp_path / "photo_ortho.tif") as ds:
        assert ds.count == 3 and ds.crs is not None
        assert (ds.read_masks(1) > 0).mean() > 0.3  # the photo's ground, not all nodata
