"""georeg.data: the sample scene as skimage.data gives its images."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import georeg
import georeg.data
from georeg.data import SampleScene, sample_scene

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"


def test_sample_scene_is_the_bundled_one(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(SAMPLE.parent)
    s = sample_scene()
    assert s.folder.resolve() == SAMPLE.resolve()
    assert sorted(s.photos) == ["nadir", "oblique30", "oblique45"]
    for p in (s.ortho, s.dem, s.camera, *s.photos.values(), *s.approx.values()):
        assert p.is_file()
    # What the scene holds is usable as it is.
    assert georeg.read_camera(s.camera).size == (1500, 1000)


def test_sample_scene_in_a_folder_that_holds_one(tmp_path: Path) -> None:
    target = tmp_path / "scene"
    shutil.copytree(SAMPLE, target)
    s = sample_scene(target)
    assert s.folder == target and s.photos["nadir"] == target / "nadir.jpg"
    assert s == SampleScene.from_folder(target)


def test_top_level_names_the_product_only() -> None:
    names = set(dir(georeg))
    for fixture in ("aerial_problem", "LDProblem", "ls_floor"):
        assert fixture not in names
    for product in ("Camera", "Pose", "Raster", "Landmark", "Match", "georegister", "resect"):
        assert product in names
    assert georeg.Landmark.__module__ == "georeg.features.landmarks"
    assert georeg.data.sample_scene is sample_scene


def test_dir_lists_the_product_and_nothing_of_the_loader() -> None:
    georeg.georegister  # noqa: B018  (binds internal submodules such as georeg.pipeline)
    names = set(dir(georeg))
    assert names == {*georeg.__all__, "data", "__version__"}
    for internal in ("importlib", "sys", "types", "Any", "TYPE_CHECKING", "pipeline", "camera"):
        assert internal not in names
