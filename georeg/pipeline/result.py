"""The result of a solve: :class:`GeoregResult`, and the stage that makes it from the last round
(:func:`make_result`, :class:`SolveRecord`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS

from .._timing import stage
from ..approx import _position_crs
from ..camera import Camera, Pose
from ..features.landmarks import Landmark
from ..features.matching import Match
from ..geo.crs import (
    is_metric_projected,
    transfer_pose,
    transform_points,
    true_heading,
    vertical_datum_name,
)
from ..geo.raster import raster_crs
from ..geo.scene import ReferenceAccuracy, Scene
from ..geo.viewing import HeightGrid, footprint
from ..pnp.adjust import Adjustment
from ..pnp.resect import Resection


@dataclass
class GeoregResult:
    """What :func:`georegister` found.

    Attributes
    ----------
    resection : Resection
        The final RANSAC/LD result in the working frame (``working_crs``).
    crs : pyproj.CRS
        Output CRS (``center`` and ``heading_deg`` are in it).
    center : (3,) array
        Camera centre in ``crs`` (height as the DEM's vertical datum).
    heading_deg, pitch_deg, roll_deg : float
        Attitude relative to ``crs``'s grid north.
    true_heading_deg : float
        Heading relative to true north.
    landmarks : list of Landmark
        Every landmark considered (working frame).
    matches : list of Match
        The final matches, one per landmark that reached matching.
    dropped : list of (id, reason)
        Landmarks dropped before matching (no height, outside the photo, ...).
    working_crs : pyproj.CRS
        The metric frame the solve happened in.
    iterations : int
        Match-and-solve rounds.
    history : list of dict
        Per round: number of matches, inliers, centre shift (m), rotation change (deg).
    vertical_datum : str or None
        Vertical datum of the DEM (heights are carried through as given).
    footprint : (k, 2) array or None
        Where the photo's border meets the DEM under the solved pose, in ``crs``.
    adjustment : Adjustment or None
        The final generalised least-squares adjustment (pose, covariance with every term,
        the matches' Cramér-Rao bound, which terms make up the std).
    reference_accuracy : ReferenceAccuracy or None
        The reference accuracy that went into the std.
    warnings : list of str
        What the solve had to assume: a retry of the first round with a wider prior or the
        heading flipped (``docs/conventions.md``, "When a solve fails"), DEM heights converted
        from feet.
    photo_level : int
        Pyramid level the photo was matched at (decimated by ``2**photo_level``); every pixel
        quantity above is in full-resolution pixels all the same.
    template_px : int
        Side of the correlation templates of the final matches, in pixels of that level.
    local_contrast : bool
        Whether the final matches were fitted on local contrast (``SolveOptions.local_contrast``).

    Notes
    -----
    ``pose`` (property) is the same pose in ``working_crs``, not in ``crs``: with ``crs``
    geographic or Web Mercator its ``center`` differs from ``center`` above. It is what
    :func:`georeg.ortho.read_photo_dem` and :func:`georeg.orthorectify` take, with
    ``working_crs`` as the frame. ``std`` (property): one-sigma ``x, y, z`` (metres, along
    the axes of ``working_crs``) and ``heading, pitch, roll`` (degrees). To write the
    result's files: :func:`georeg.formats.georeg_result_to_dict` and
    :func:`~georeg.formats.write_json` (RESULT.json), :func:`~georeg.formats.eo_record` and
    :func:`~georeg.formats.write_eo_csv` (EO CSV), :func:`~georeg.formats.footprints_geojson`.
    """

    resection: Resection
    crs: CRS
    center: NDArray[np.float64]
    heading_deg: float
    pitch_deg: float
    roll_deg: float
    true_heading_deg: float
    landmarks: list[Landmark]
    matches: list[Match]
    dropped: list[tuple[str, str]]
    working_crs: CRS
    iterations: int
    history: list[dict[str, float]] = field(default_factory=list)
    vertical_datum: str | None = None
    footprint: NDArray[np.float64] | None = None
    adjustment: Adjustment | None = None
    reference_accuracy: ReferenceAccuracy | None = None
    warnings: list[str] = field(default_factory=list)
    photo_level: int = 0
    template_px: int = 0
    local_contrast: bool = False

    @property
    def pose(self) -> Pose:
        """The pose in the working frame (``working_crs``; ``center`` and ``heading_deg``
        are in ``crs``)."""
        return self.adjustment.pose if self.adjustment is not None else self.resection.pose

    @property
    def std(self) -> dict[str, float]:
        """One-sigma of x, y, z (m) and heading, pitch, roll (deg): matching, model error and
        reference accuracy included (``std_terms`` says how much each contributes)."""
        return self.adjustment.std if self.adjustment is not None else self.resection.std

    @property
    def crb_std(self) -> dict[str, float]:
        """The pose's Cramér-Rao bound from the matches' covariances alone."""
        return self.adjustment.crb_std if self.adjustment is not None else {}

    @property
    def std_terms(self) -> dict[str, Any]:
        return dict(self.adjustment.std_terms) if self.adjustment is not None else {}

    def __repr__(self) -> str:
        # The dataclass's printed every landmark and match: 100 kB for one photo.
        from ..geo.crs import crs_label
        from ..pnp.resect import _short, _xyz

        n_matched = sum(1 for m in self.matches if m.ok)
        return (
            f"GeoregResult(crs={crs_label(self.crs)!r}, "
            f"center={_xyz(self.center, self.crs.is_geographic)}, "
            f"heading_deg={self.heading_deg:.4f}, pitch_deg={self.pitch_deg:.4f}, "
            f"roll_deg={self.roll_deg:.4f}, std={_short(self.std)}, "
            f"n_inliers={self.resection.n_inliers} of {n_matched} matched "
            f"({len(self.landmarks)} landmarks), rmse_px={self.resection.rmse_px:.3f}, "
            f"warnings={len(self.warnings)})"
        )

    def to_dict(self, camera: Camera | None = None, *, rounding: bool = True) -> dict[str, Any]:
        """The RESULT.json record of this result (:func:`georeg.formats.georeg_result_to_dict`,
        ``"command": "solve"``, no ``inputs.files``), JSON-ready.

        Parameters
        ----------
        camera : Camera, optional
            The camera of the solve: residuals and ``rmse_px`` are then the adjusted pose's
            (as ``georeg solve`` writes them), else the RANSAC/LD pose's.
        rounding : bool
            Round to what the standard deviations justify (RESULT.json); False keeps full
            precision.
        """
        from ..formats import georeg_result_to_dict

        return georeg_result_to_dict(self, camera=camera, rounding=rounding)


@dataclass(frozen=True)
class SolveRecord:
    """What the rounds of a solve found, for :func:`make_result`; every field is also
    accepted by it as a keyword (``make_result(..., lms=..., matches=...)``).

    Attributes
    ----------
    lms : list of Landmark
        Every landmark considered (working frame).
    matches : list of Match
        The final matches.
    dropped : list of (id, reason)
        Landmarks dropped before matching.
    iterations : int
        Match-and-solve rounds.
    history : list of dict
        Per round: matches, inliers, centre shift (m), rotation change (deg).
    warnings : list of str, optional
        What the solve had to assume.
    """

    lms: list[Landmark]
    matches: list[Match]
    dropped: list[tuple[str, str]]
    iterations: int
    history: list[dict[str, float]]
    warnings: list[str] | None = None


@stage("result")
def make_result(
    res: Resection,
    adj: Adjustment,
    camera: Camera,
    scene: Scene,
    out_crs: CRS,
    dem: str | Path,
    record: SolveRecord | None = None,
    **fields: Any,
) -> GeoregResult:
    """The result in the output CRS: ``record`` (:class:`SolveRecord`, or its fields as
    keywords) says what the rounds found and what the solve had to assume."""
    # Not merge_options: the record has no defaults, and a missing field must fail as a
    # missing argument did.
    rec = replace(record, **fields) if record is not None else SolveRecord(**fields)
    c_out, hpr_out = transfer_pose(
        adj.pose.center, adj.pose.heading_pitch_roll(), scene.crs, out_crs
    )
    th = true_heading(hpr_out[0], out_crs, c_out[0], c_out[1])
    return GeoregResult(
        resection=screened_consensus(res, adj),
        crs=out_crs,
        center=c_out,
        heading_deg=hpr_out[0],
        pitch_deg=hpr_out[1],
        roll_deg=hpr_out[2],
        true_heading_deg=float(th),
        landmarks=rec.lms,
        matches=rec.matches,
        dropped=rec.dropped,
        working_crs=scene.crs,
        iterations=rec.iterations,
        history=rec.history,
        vertical_datum=vertical_datum_name(raster_crs(dem)),
        footprint=_footprint_in(adj.pose, camera, scene.dem, scene.crs, out_crs),
        adjustment=adj,
        reference_accuracy=scene.accuracy,
        warnings=list(rec.warnings or []),
    )


def screened_consensus(res: Resection, adj: Adjustment) -> Resection:
    """The consensus less the matches the adjustment's screening set aside
    (:attr:`georeg.pnp.adjust.AdjustOptions.reject_sigma`), so that every output names the
    matches the pose rests on. ``res.extra["set_aside"]`` maps each one's index (in the
    consensus's matches) to its screening distance; ``res`` itself when none was."""
    keep = np.asarray(adj.inliers, dtype=bool)
    inl = np.nonzero(res.inliers)[0]
    if keep.size != inl.size or keep.all():
        return res
    inliers = np.asarray(res.inliers, dtype=bool).copy()
    inliers[inl[~keep]] = False
    dist = np.asarray(adj.screening_distance, dtype=float)[~keep]
    aside = {int(i): float(d) for i, d in zip(inl[~keep], dist, strict=True)}
    return replace(res, inliers=inliers, extra={**res.extra, "set_aside": aside})


def _result_crs(crs: Any, ortho: str | Path, wcrs: CRS) -> CRS:
    """The CRS a result is written in: ``crs`` when given, else the ortho's when it is
    projected in metres (even where it is too far from true scale to solve in), else the
    working frame (the UTM zone)."""
    if crs is not None:
        return _position_crs(crs)
    ocrs = raster_crs(ortho)
    return ocrs if is_metric_projected(ocrs) else wcrs


def _footprint(
    pose: Pose, camera: Camera, dem: HeightGrid, inset_px: float = 0.0
) -> NDArray[np.float64] | None:
    return footprint(pose, camera, dem, inset_px=inset_px)


def _footprint_in(
    pose: Pose, camera: Camera, dem: HeightGrid, src: CRS, dst: CRS
) -> NDArray[np.float64] | None:
    fp = _footprint(pose, camera, dem)
    if fp is None or src.equals(dst):
        return fp
    x, y = transform_points(src, dst, fp[:, 0], fp[:, 1])
    return np.stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)], axis=1)
