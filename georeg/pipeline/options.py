"""Options of :func:`georeg.georegister` (:class:`SolveOptions`) and their checks."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .._checks import TEMPLATE_PX_RANGE, check_int, check_real, check_seed
from .._options import merge_options
from ..errors import InputError
from ..pnp.resect import MIN_CONSENSUS

ProgressFn = Callable[[str, int, int], None]


@dataclass(frozen=True)
class SolveOptions:
    """Options of :func:`georegister`, validated on creation; every field is also accepted by
    :func:`georegister` as a keyword shortcut (``georegister(..., n_landmarks=80)``).

    Attributes
    ----------
    crs : CRS-like, optional
        CRS of the result; default the ortho's CRS when projected, else its UTM zone.
    n_landmarks : int
        Landmarks to select automatically.
    template_px : int, optional
        Side of the correlation template in pixels of the pyramid level matched (see
        ``photo_level``); default :func:`default_template_px` of that level's size.
    photo_level : int or "auto"
        Level of the photo's pyramid to match at: the photo decimated by ``2**level`` (block
        means, read decimated where the format allows: :func:`georeg.photo.read_photo_level`).
        ``"auto"`` (default) takes the coarsest level whose GSD at the approximate pose is
        still no coarser than the reference ortho's pixel (:func:`pyramid_level`): a photo
        ten times finer than the reference is matched at level 3; a photo blurred beyond
        its pixel (measured on that level: :func:`georeg.photo.blur_sigma_px`) at the
        coarser level whose pixel is its resolution, with a warning. Matches, their sigma and
        residuals are reported in full-resolution pixels; ``template_px``, ``min_sigma_px``
        and ``max_sigma_px`` are in pixels of the level matched.
    prediction : {"render", "plane"}
        How the reference is predicted in photo geometry: ``"render"`` casts every template
        pixel into the DEM (:mod:`georeg.features.prediction`); ``"plane"`` warps ortho
        chips through a local DEM plane (the earlier matcher, kept for comparison).
    max_iterations : int
        Largest number of match-and-solve rounds.
    confidence : float
        The paper's confidence number G, passed to :func:`georeg.resect`.
    max_sigma0 : float
        Largest admitted a-posteriori sigma of unit weight of the RANSAC/LD consensus:
        residuals far above the matches' sigma mean the solution is not trustworthy.
    min_sigma_px : float
        Floor of a match's sigma for the RANSAC/LD consensus gate (px): the matches' own
        Cramér-Rao bounds (often ~0.01-0.05 px) ignore model errors, and a gate that narrow
        would reject correct landmarks. The final adjustment uses the bounds themselves plus
        a model error estimated from the residuals.
    max_sigma_px : float
        Matches less precise than this (px) are dropped with a reason: a vague match widens
        its gate enough to admit a wrong landmark.
    seed : int, optional
        Seed of every random choice.
    dem_nodata : float, optional
        Extra DEM nodata value (e.g. 0 for SRTM tiles with an untagged 0 fill).
    ortho_sigma_m, dem_sigma_m : float, optional
        One-sigma accuracy of the reference: ortho horizontal (per axis) and DEM vertical,
        metres. Default: the file's metadata when it states one, else one ortho pixel and a
        tenth of a DEM cell, or the relief its cells cannot hold where that is more
        (``docs/conventions.md``).
    frame_correlation : float
        Share of the reference variance common to the whole footprint (0..1).
    interior_sigma : (float, float) or (float, float, float), optional
        1-sigma of the camera's interior orientation, propagated into the pose's std
        (``std_terms["interior"]``): focal length (relative, 0.01 = 1 %), principal point
        (pixels of the full-size photo, per axis) and optionally the aspect fx / fy
        (relative; :class:`georeg.pnp.adjust.AdjustOptions`). Default: 0 for a camera given,
        the tags' own (:mod:`georeg.exif_camera`) for a camera taken from the photo's tags.
    refine_template_scale : float, optional
        After the rounds converge, the landmarks are matched once more with templates this
        many times larger, and the larger ones are kept unless the pose std from their matches
        is clearly worse (:data:`WIDER_TEMPLATE_MARGIN`); ``RESULT.json``'s ``template_px``
        says which. None (or 1) keeps the first size.
    local_contrast : bool
        Match the converged round once more on both images' local contrast, and keep it
        (:mod:`georeg.features.locate`): for a reference in another band, season or sensor,
        whose tones are not an affine function of the photo's over a template. Off by
        default: where the photo and the reference differ by the view instead (a mosaic of
        other frames) it makes the pose worse (``docs/conventions.md``).
    search_area : (minx, miny, maxx, maxy), optional
        Without an approximate pose: where the camera may be, in ``search_crs`` (default the
        ortho's CRS); default the whole ortho.
    search_crs : CRS-like, optional
        CRS of ``search_area``.
    height_range : (min, max), optional
        Without an approximate pose: camera height above the ground, metres (default
        :data:`georeg.find_pose.DEFAULT_HEIGHT_RANGE_M`).
    altitude_range : (min, max), optional
        Without an approximate pose, instead of ``height_range``: the camera's height in the
        DEM's vertical datum, metres (e.g. a GNSS altitude and its uncertainty).
    progress : callable(stage, i, n), optional
        Called while matching (per landmark).
    """

    crs: Any = None
    n_landmarks: int = 150
    template_px: int | None = None
    photo_level: int | str = "auto"
    prediction: str = "render"
    max_iterations: int = 4
    confidence: float = 0.99
    max_sigma0: float = 3.0
    min_sigma_px: float = 0.3
    max_sigma_px: float = 1.0
    seed: int | None = 0
    dem_nodata: float | None = None
    ortho_sigma_m: float | None = None
    dem_sigma_m: float | None = None
    frame_correlation: float = 0.5
    interior_sigma: tuple[float, ...] | None = None
    refine_template_scale: float | None = 2.0
    local_contrast: bool = False
    search_area: tuple[float, float, float, float] | None = None
    search_crs: Any = None
    height_range: tuple[float, float] | None = None
    altitude_range: tuple[float, float] | None = None
    progress: ProgressFn | None = None

    def __post_init__(self) -> None:
        if self.prediction not in ("render", "plane"):
            raise InputError(f"prediction must be 'render' or 'plane', got {self.prediction!r}")
        if not isinstance(self.local_contrast, bool):
            raise InputError(f"local_contrast must be True or False, got {self.local_contrast!r}")
        lv = self.photo_level
        if not (lv == "auto" or (isinstance(lv, int) and not isinstance(lv, bool) and lv >= 0)):
            raise InputError(f"photo_level must be 'auto' or a level >= 0, got {lv!r}")
        _check_solve_numbers(self)

    @classmethod
    def merged(cls, options: SolveOptions | None, shortcuts: dict[str, Any]) -> SolveOptions:
        """``options`` (default: the defaults) with the keyword ``shortcuts`` applied."""
        return merge_options(cls, options, shortcuts, "georegister")

    @property
    def reference(self) -> dict[str, Any]:
        """The keyword arguments of :func:`open_reference` these options set."""
        return {
            "dem_nodata": self.dem_nodata,
            "ortho_sigma_m": self.ortho_sigma_m,
            "dem_sigma_m": self.dem_sigma_m,
            "frame_correlation": self.frame_correlation,
        }


def _check_solve_numbers(o: SolveOptions) -> None:
    """Refuse a numeric field of ``o`` out of range or of the wrong type (InputError naming
    the field and the value); the limits shared with ``georeg solve`` are in
    :mod:`georeg._checks`."""
    check_int("n_landmarks", o.n_landmarks, MIN_CONSENSUS, why="the six-member rule")
    if o.template_px is not None:
        check_int("template_px", o.template_px, *TEMPLATE_PX_RANGE)
    check_int("max_iterations", o.max_iterations, 1)
    check_real("confidence", o.confidence, minimum=0.0, maximum=1.0, min_open=True, max_open=True)
    check_real("max_sigma0", o.max_sigma0, minimum=0.0, min_open=True)
    lo = check_real("min_sigma_px", o.min_sigma_px, minimum=0.0, min_open=True)
    hi = check_real("max_sigma_px", o.max_sigma_px, minimum=0.0, min_open=True)
    if lo is not None and hi is not None and lo > hi:
        raise InputError(
            f"min_sigma_px must be <= max_sigma_px, got min_sigma_px={o.min_sigma_px!r} > "
            f"max_sigma_px={o.max_sigma_px!r}"
        )
    check_seed("seed", o.seed)
    check_real("dem_nodata", o.dem_nodata, optional=True)
    check_real("ortho_sigma_m", o.ortho_sigma_m, minimum=0.0, optional=True)
    check_real("dem_sigma_m", o.dem_sigma_m, minimum=0.0, optional=True)
    check_real("frame_correlation", o.frame_correlation, minimum=0.0, maximum=1.0)
    check_real("refine_template_scale", o.refine_template_scale, minimum=1.0, optional=True)
    if o.interior_sigma is not None:
        try:
            iv = [float(v) for v in o.interior_sigma]
        except (TypeError, ValueError):
            iv = []
        ok = len(iv) in (2, 3) and all(math.isfinite(v) and v >= 0.0 for v in iv)
        if not ok or iv[0] >= 1.0 or (len(iv) == 3 and iv[2] >= 1.0):
            raise InputError(
                "interior_sigma must be (focal, principal point[, aspect]): the focal length's "
                "relative sigma (0 <= s < 1; 0.01 = 1 %), the principal point's (px, >= 0) and "
                f"the aspect's (relative, 0 <= s < 1), got {o.interior_sigma!r}"
            )
    ranges = (
        ("search_area", o.search_area, 4),
        ("height_range", o.height_range, 2),
        ("altitude_range", o.altitude_range, 2),
    )
    for name, value, n in ranges:
        if value is None:
            continue
        try:
            vals = [float(v) for v in value]
        except (TypeError, ValueError):
            vals = []
        if len(vals) != n or not all(map(math.isfinite, vals)):
            raise InputError(f"{name} must be {n} finite numbers or None, got {value!r}")
    if o.search_area is not None:
        x0, y0, x1, y1 = (float(v) for v in o.search_area)
        if not (x1 > x0 and y1 > y0):
            raise InputError(
                f"search_area must be (minx, miny, maxx, maxy) with minx < maxx and "
                f"miny < maxy, got {o.search_area!r}"
            )
    if o.height_range is not None:
        h0, h1 = (float(v) for v in o.height_range)
        if not 0.0 < h0 <= h1:
            raise InputError(
                f"height_range must be (min, max) metres with 0 < min <= max, got "
                f"{o.height_range!r}"
            )
    if o.altitude_range is not None:
        a0, a1 = (float(v) for v in o.altitude_range)
        if not a0 <= a1:
            raise InputError(f"altitude_range must be (min, max) with min <= max, got {a0}, {a1}")
        if o.height_range is not None:
            raise InputError("give height_range or altitude_range, not both")
    if o.progress is not None and not callable(o.progress):
        raise InputError(f"progress must be a callable(stage, i, n) or None, got {o.progress!r}")


def _stage_progress(progress: ProgressFn | None, stage: str) -> Callable[[int, int], None] | None:
    if progress is None:
        return None
    return lambda i, n: progress(stage, i, n)
