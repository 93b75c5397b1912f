"""Shared synthetic scenes of the feature-stage tests: a band-limited random texture as the
ortho over flat ground (z = Z0), photographed through the exact plane homography."""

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
