"""Features: landmark selection/reading, pose-warped chips, NCC matching, sub-pixel refinement.

From photo to pose, stage one: landmarks (map points with distinctive ortho texture) are
predicted in the photo through an approximate pose, their ortho chips are rendered as the photo
would see them, correlated inside a search window derived from the pose uncertainty and refined
to sub-pixel precision by least-squares matching. The resulting 2-D/3-D correspondences with
their image sigmas feed the RANSAC resection.
"""

from .landmarks import Landmark, LandmarkOptions, fill_heights, read_landmarks, select_landmarks
from .matching import LandmarkMatchOptions, Match, match_landmarks, search_ellipses, second_peak
from .subpixel import LSMResult, lsm_refine, parabola_peak, peak_curvature
from .warp import (
    LocalPlane,
    WarpedTemplate,
    WarpOptions,
    fit_local_plane,
    fit_local_planes,
    plane_homography,
    warp_template,
)

__all__ = [
    "Landmark",
    "select_landmarks",
    "LandmarkOptions",
    "read_landmarks",
    "fill_heights",
    "Match",
    "match_landmarks",
    "LandmarkMatchOptions",
    "search_ellipses",
    "second_peak",
    "LSMResult",
    "lsm_refine",
    "parabola_peak",
    "peak_curvature",
    "LocalPlane",
    "WarpedTemplate",
    "fit_local_plane",
    "fit_local_planes",
    "plane_homography",
    "warp_template",
    "WarpOptions",
]
