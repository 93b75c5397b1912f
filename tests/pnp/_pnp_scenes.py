"""Shared synthetic scenes of the solver tests (dlt, npoint, refine): a camera about 1500 m
above UTM-sized terrain, landmarks where uniformly drawn pixels' rays meet the ground."""

import numpy as np

from georeg import Camera, Pose

CAM = Camera(3000.0, size=(4000, 3000))
CAM_DIST = Camera(
    (3010.0, 2990.0), (2010.0, 1490.0), (4000, 3000), distortion=(-0.08, 0.02, 0.0, 1e-3, -5e-4)
)
UTM = np.array([500000.0, 6200000.0, 0.0])


def make_scene(
    rng: np.random.Generator,
    n: int,
    pose: Pose,
    camera: Camera,
    relief: float = 150.0,
) -> tuple[np.ndarray, np.ndarray]:
    """n ground points seen by ``pose``: uniform pixels, rays hit terrain z = pose z0 + h."""
    uv_all = rng.uniform([0, 0], np.asarray(camera.size) - 1.0, (4 * n + 50, 2))
    rays = camera.bearings(uv_all) @ pose.R  # map-frame directions
    down = rays[:, 2] < -0.25  # keep rays that reach the ground at a sane depth
    uv, rays = uv_all[down][:n], rays[down][:n]
    assert len(uv) == n
    ground = pose.center[2] - 1500.0 + rng.uniform(-relief, relief, n)
    depth = (ground - pose.center[2]) / rays[:, 2]
    return pose.center + rays * depth[:, None], uv


def scene_pose(h: float, p: float, r: float, offset: np.ndarray = UTM) -> Pose:
    """A camera 1500 m above ``offset`` (plus a small shift) with heading, pitch, roll (deg)."""
    return Pose.from_heading_pitch_roll(offset + [123.4, -56.7, 1500.0], h, p, r)
