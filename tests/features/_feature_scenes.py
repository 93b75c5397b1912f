"""Shared scenes of the feature-stage tests: a band-limited random texture as the ortho over
flat ground (z = Z0), photographed through the exact plane homography; and a view of the
bundled scene for photos by the independent renderer (:func:`sample_view`)."""

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from affine import Affine
from pyproj import CRS

from georeg.camera import Camera, Pose
from georeg.geo.raster import Raster

Z0 = 100.0
X0, Y0 = 500000.0, 4200800.0  # ortho top-left corner
RES = 0.5
SIZE = 1600
CRS_UTM = CRS.from_epsg(32633)
SAMPLE = Path(__file__).resolve().parents[2] / "sample_imagery"


def texture(h: int, w: int, seed: int, sigmas=(1.5, 4.0, 12.0)) -> np.ndarray:
    """Band-limited multi-scale random texture, grey ~128."""
    rng = np.random.default_rng(seed)
    out = np.zeros((h, w), np.float32)
    for s in sigmas:
        b = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), s)
        out += b / b.std()
    return out * 30 + 128


def make_rasters(seed: int = 0, res: float = RES, size: int = SIZE, sigmas=(1.5, 4.0, 12.0)):
    """(ortho, dem): the texture at ``res`` m and a flat 10 m DEM at Z0 covering it."""
    data = texture(size, size, seed, sigmas)
    ortho = Raster(data, np.ones(data.shape, bool), Affine(res, 0, X0, 0, -res, Y0), CRS_UTM)
    n = int(size * res / 10) + 3
    dem = Raster(
        np.full((n, n), Z0, np.float32),
        np.ones((n, n), bool),
        Affine(10.0, 0, X0 - 10, 0, -10.0, Y0 + 10),
        CRS_UTM,
    )
    return ortho, dem


def truth_homography(ortho: Raster, K: np.ndarray, pose: Pose) -> np.ndarray:
    """Ortho (col, row) pixel -> photo pixel, plane z = Z0 (textbook: K [r1 r2 r3 z0 + t])."""
    t = ortho.transform
    ref = np.array([t.c, t.f, 0.0])  # local origin keeps the matrices well conditioned
    A = np.array([[t.a, t.b, 0.5 * (t.a + t.b)], [t.d, t.e, 0.5 * (t.d + t.e)], [0, 0, 1.0]])
    R, C = pose.R, pose.center - ref
    return K @ np.column_stack([R[:, 0], R[:, 1], R[:, 2] * Z0 - R @ C]) @ A


def render(ortho: Raster, camera: Camera, pose: Pose, ss: int = 2) -> np.ndarray:
    """Photo of the flat scene, supersampled ss x ss and box-averaged (a camera's pixel)."""
    K = camera.K.copy()
    K[:2, :2] *= ss
    K[:2, 2] = ss * K[:2, 2] + (ss - 1) / 2  # pixel u covers ss*u .. ss*u+ss-1
    H = truth_homography(ortho, K, pose)
    w, h = camera.size
    big = cv2.warpPerspective(ortho.data, H, (w * ss, h * ss), flags=cv2.INTER_LINEAR)
    return cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)


@dataclass(frozen=True)
class SampleView:
    """A 400 x 400 view of the bundled scene (heading 30, pitch 3, roll -2 deg; f = 360 px,
    2 m GSD over its 1 m ortho), for photos by the independent renderer.

    ``cam`` and ``R``, ``C`` are the renderer's camera and pose, ``camera`` and ``pose``
    georeg's; ``scene`` the reference opened around the view; ``xyz`` ground points (on the
    DEM) seen on a grid of photo pixels, ``ids`` their names."""

    cam: Any
    R: np.ndarray
    C: np.ndarray
    camera: Camera
    pose: Pose
    scene: Any
    xyz: np.ndarray
    ids: list[str]

    def photo(self, ortho: Path, **photometric: float) -> np.ndarray:
        """The independent renderer's photo of ``ortho`` over the bundled DEM (seed 7)."""
        from georeg.testing import render as ir

        return ir.render(
            ir.Ortho(ortho), ir.Dem(SAMPLE / "dem.tif"), "EPSG:32734", self.cam, self.R, self.C,
            photometric=ir.Photometric(**photometric), seed=7,
        ).image  # fmt: skip

    def projected(self, xyz: np.ndarray) -> np.ndarray:
        """Photo pixels (n, 2) of ground points by the renderer's own camera (the truth)."""
        u, v = self.cam.project(self.R, self.C, np.atleast_2d(xyz))
        return np.column_stack([u, v])


def sample_view(ortho: Path, inset_px: float, n_grid: int) -> SampleView:
    """:class:`SampleView` of ``ortho`` (the bundled one, or a variant of it on its grid)
    with an ``n_grid`` x ``n_grid`` grid of points ``inset_px`` inside the photo's edges."""
    import rasterio

    from georeg.features.prediction import cast_rays
    from georeg.geo.scene import open_scene
    from georeg.geo.viewing import pixel_rays
    from georeg.testing import render as ir

    w = h = 400
    f = 0.9 * w
    with rasterio.open(SAMPLE / "dem.tif") as ds:
        zg = float(next(ds.sample([(331500.0, 6228500.0)]))[0])
    C = np.array([331500.0, 6228500.0, zg + 2.0 * f])  # GSD 2 m over a 1 m ortho
    hpr = (30.0, 3.0, -2.0)
    cam = ir.PinholeCamera(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    camera = Camera(f, size=(w, h))
    pose = Pose.from_heading_pitch_roll(C, *hpr)
    half = 0.6 * 2.0 * w
    box = (C[0] - half, C[1] - half, C[0] + half, C[1] + half)
    scene = open_scene(ortho, SAMPLE / "dem.tif", CRS("EPSG:32734"), box)
    g = np.linspace(inset_px, w - inset_px, n_grid)
    uu, vv = np.meshgrid(g, g)
    dirs = pixel_rays(pose, camera, np.column_stack([uu.ravel(), vv.ravel()]))
    t, _ = cast_rays(scene.dem, pose.center, dirs, (len(dirs), 1, 1))
    xyz = pose.center + dirs * t.reshape(-1, 1)
    R = ir.world_to_camera_hpr(*hpr)
    return SampleView(cam, R, C, camera, pose, scene, xyz, [str(i) for i in range(len(xyz))])
