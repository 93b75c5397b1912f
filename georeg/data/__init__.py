"""Sample data, as :mod:`skimage.data`: :func:`sample_scene` gives georeg's sample scene.

The scene is procedural (nothing from real data; :mod:`georeg.sample_scene` makes it): a DEM,
an orthophoto, a camera and three photos with their truth and an approximate pose each.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["SampleScene", "sample_scene", "find_sample_scene"]

#: The files that make a folder a sample scene.
SCENE_FILES = ("camera.json", "ortho.tif", "dem.tif")


@dataclass(frozen=True)
class SampleScene:
    """Paths of a sample scene.

    Attributes
    ----------
    folder : Path
    ortho, dem, camera : Path
        Reference orthophoto and DEM (GeoTIFF, EPSG:32734) and the camera (georeg JSON).
    photos, approx, truth : dict of str -> Path
        Per photo name (``nadir``, ``oblique30``, ``oblique45``): the photo, its approximate
        pose (APPROX.json) and its true pose.
    """

    folder: Path
    ortho: Path
    dem: Path
    camera: Path
    photos: dict[str, Path]
    approx: dict[str, Path]
    truth: dict[str, Path]

    @classmethod
    def from_folder(cls, folder: str | Path) -> SampleScene:
        f = Path(folder)
        photos: dict[str, Path] = {}
        for a in sorted(f.glob("*.approx.json")):
            name = a.name.removesuffix(".approx.json")
            photo = next(iter(sorted(f.glob(f"{name}.*[gf]"))), None)  # .jpg/.png/.tif
            if photo is not None:
                photos[name] = photo
        return cls(
            folder=f,
            ortho=f / "ortho.tif",
            dem=f / "dem.tif",
            camera=f / "camera.json",
            photos=photos,
            approx={n: f / f"{n}.approx.json" for n in photos},
            truth={n: f / f"{n}.truth.json" for n in photos},
        )


def _is_scene(folder: Path) -> bool:
    return all((folder / name).is_file() for name in SCENE_FILES)


def find_sample_scene() -> Path | None:
    """The bundled ``sample_imagery/`` folder: in the working directory, else beside the
    source checkout; None when neither has one (an installed wheel carries no imagery)."""
    for c in (
        Path.cwd() / "sample_imagery",
        Path(__file__).resolve().parents[2] / "sample_imagery",
    ):
        if _is_scene(c):
            return c
    return None


def sample_scene(folder: str | Path | None = None) -> SampleScene:
    """The sample scene: the bundled ``sample_imagery/`` when there is one, else synthesized.

    Parameters
    ----------
    folder : path, optional
        Where to synthesize the scene when none is bundled (and where to look first: a folder
        that already holds one is used as it is). Default: ``georeg-sample-scene`` in the
        user's cache directory (``$XDG_CACHE_HOME``, else ``~/.cache``). Synthesis is
        deterministic and takes about a minute.

    Returns
    -------
    SampleScene
    """
    import os

    if folder is not None and _is_scene(Path(folder)):
        return SampleScene.from_folder(folder)
    bundled = find_sample_scene() if folder is None else None
    if bundled is not None:
        return SampleScene.from_folder(bundled)
    if folder is None:
        cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        folder = cache / "georeg-sample-scene"
    target = Path(folder)
    if not _is_scene(target):
        from ..sample_scene import make_sample_scene

        make_sample_scene(target, seed=0)
    return SampleScene.from_folder(target)
