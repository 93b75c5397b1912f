"""From photo to pose: landmarks -> correlation matches -> RANSAC/LD -> result.

:func:`georegister` is the application: it reads the photo, the orthophoto and the DEM, works in
a metric projected frame (the ortho's CRS when it is one, else the UTM zone of the scene),
selects or reads landmarks, finds them in the photo by normalized cross-correlation guided by
the approximate pose, solves the pose with :func:`georeg.resect`, then re-predicts every
landmark through the improved pose and matches again with tight windows until the pose stops
moving. Only this package and the CLI see every stage.

One module per stage, in the order the data flow through them; each stage is a public function
of this package, replaceable from Python:

* :mod:`.photo_input` - the photo and its camera (grey, at a pyramid level, checked);
* :mod:`.reference` - the ortho and DEM around the footprint, the start pose;
* :mod:`.landmarks` - landmarks chosen on the ortho or read from a list;
* :mod:`.matching` - one round: matches in the photo, the adjusted pose;
* :mod:`.priors`, :mod:`.solve` - the rounds of a solve, from the priors to the last match;
* :mod:`.result` - :class:`GeoregResult`;
* :mod:`.options` - :class:`SolveOptions`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._jsonfile import json_kind
from .._threads import single_threaded_blas
from ..approx import ApproxPose, _from_result
from ..camera import Camera
from ..errors import InputError, ResectionError
from ..features.landmarks import Landmark
from ..geo.crs import transfer_pose
from ..geo.raster import raster_crs
from ..photo import read_photo
from ..pnp.resect import ResectOptions
from .landmarks import choose_landmarks, user_landmarks
from .matching import MatchRoundOptions, adjust_pose, match
from .options import SolveOptions
from .photo_input import (
    SEARCH_SIDE_PX,
    _camera_from_tags,
    _grey_array,
    _interior_at,
    _photo_size,
    _resection_to_full,
    default_template_px,
    load_photo,
    photo_camera,
    pyramid_level,
    smooth_dither,
    to_full_resolution,
)
from .reference import ReferenceOptions, _reference, _terrain_under, open_reference, start_pose
from .result import GeoregResult, SolveRecord, _result_crs, make_result
from .solve import (
    _INVERTED,
    _auto_photo,
    _far_from_prior,
    _Solve,
    _undistorted_photo,
    _warnings,
)

__all__ = [
    "ApproxPose",
    "GeoregResult",
    "SolveOptions",
    "georegister",
    "load_photo",
    "start_pose",
    "open_reference",
    "ReferenceOptions",
    "choose_landmarks",
    "user_landmarks",
    "match",
    "MatchRoundOptions",
    "adjust_pose",
    "make_result",
    "SolveRecord",
    "default_template_px",
    "photo_camera",
    "pyramid_level",
    "to_full_resolution",
    "read_photo",
    "transfer_pose",
]


@single_threaded_blas
def georegister(
    photo: str | Path | NDArray[Any],
    ortho: str | Path,
    dem: str | Path,
    camera: Camera | str | Path | None,
    approx: ApproxPose | str | Path | Mapping[str, Any] | None = None,
    *,
    landmarks: str | Path | list[Landmark] | None = None,
    options: SolveOptions | None = None,
    **shortcuts: Any,
) -> GeoregResult:
    """Find the pose of an aerial photo from an orthophoto and a DEM.

    A short composition of the stages (each a function of this module, usable alone):
    :func:`load_photo` -> :func:`start_pose` -> :func:`open_reference` (the scene) ->
    :func:`choose_landmarks` -> rounds of :func:`match` (prediction and matching) and
    :func:`georeg.resect` -> :func:`adjust_pose` (refinement) -> :func:`make_result`.

    Parameters
    ----------
    photo : path or (h, w) array, or colour (h, w, 3 or 4) or (3 or 4, h, w) array
        The photograph (plain image; its size must match ``camera.size`` when given). Colour
        is matched as the mean of its bands (alpha dropped), as a colour file is. An array-like
        (a PIL image, an xarray or dask array) is taken as ``numpy.asarray`` of it.
    ortho, dem : path, or an open rasterio dataset
        Reference orthophoto and DEM GeoTIFFs (any CRS; they may differ in CRS and
        resolution). A dataset is read again by its ``name`` (the solve reads windows of its
        own), which may be a GDAL ``/vsi...`` path such as a ``rasterio.MemoryFile``'s.
    camera : Camera, path of a camera file, camera JSON mapping, or None
        Interior orientation (a path is read by :func:`georeg.read_camera`, a mapping by
        :meth:`Camera.from_dict`). None takes it from the photo file's own tags (DJI's
        calibration, EXIF focal length: :func:`georeg.exif_camera.camera_from_tags`), with
        their uncertainty in the std (``interior_sigma``) and a warning that says so.
    approx : ApproxPose, APPROX.json or CSV path, APPROX.json mapping or GeoregResult; optional
        Approximate pose and its uncertainty: it guides the correlation. A path is read as
        ``georeg solve --approx`` reads it (a table's row by the photo's name; the ortho's
        CRS when the file names none), a mapping by :meth:`ApproxPose.from_dict`; an earlier
        result (or its :meth:`GeoregResult.to_dict`) is its pose with the default sigmas.
        Without one, and with ``search_area`` and/or ``height_range`` given, the coarse global
        search (:mod:`georeg.search`, experimental) finds candidates for near-vertical
        photos, and the guided solve from each decides (the consensus least likely by chance wins;
        ``warnings`` say so, with the runners-up).
    landmarks : path or list of Landmark, optional
        A landmark list (CSV or GeoJSON, coordinates in the ortho's CRS) instead of automatic
        selection.
    options : SolveOptions, optional
        Everything else (:class:`SolveOptions`: output CRS, landmark count, template size,
        pyramid level, prediction, RANSAC/LD settings, reference accuracy, global search,
        progress callback).
    **shortcuts
        Any field of :class:`SolveOptions` by name, applied over ``options``.

    Returns
    -------
    GeoregResult
        Its ``warnings`` say what the solve had to assume.

    Raises
    ------
    InputError
        Missing approximate pose, unreadable or mismatched inputs, and the mistakes
        :mod:`georeg.diagnose` recognises: rasters swapped, a camera below the terrain (z
        given above ground, or a DEM in feet that does not say so).
    ResectionError
        No significant consensus, or residuals far above the matches' sigma. A first round
        that finds nothing is retried with ``sigma_xy_m`` widened, then with the heading
        flipped, before that (``docs/conventions.md``, "When a solve fails").
    """
    opt = SolveOptions.merged(options, shortcuts)
    ortho, dem = _reference(ortho, "ortho"), _reference(dem, "dem")
    if not isinstance(photo, str | os.PathLike | np.ndarray) and (
        hasattr(photo, "__array_interface__") or hasattr(photo, "__array__")
    ):
        # A PIL image, an xarray / dask array: the pixels as numpy, as every stage takes them
        # (a PIL image was 'photo must be a path ... or an image numpy array').
        photo = np.asarray(photo)
    tag_note = None
    if camera is None:
        camera, opt, tag_note = _camera_from_tags(photo, opt)
    position_note = None
    if opt.search_area is None and opt.height_range is None and not opt.altitude_range:
        # A position without an attitude (an APPROX.json, a geotag table's row, a mapping):
        # searched for around it, as ``georeg solve`` and ``georeg flight`` do.
        found = _position_prior(approx, photo, ortho)
        if found is not None:
            from ..approx import search_options

            approx, opt, position_note = None, replace(opt, **search_options(found[0])), found[1]
    camera, approx = _camera_and_approx(camera, approx, photo, ortho)
    full_camera = photo_camera(photo, camera)
    if isinstance(photo, np.ndarray):
        photo = _grey_array(photo)  # colour as the mean of its bands, once for every stage
    if approx is None:
        found_pose = _search_and_solve(photo, ortho, dem, full_camera, landmarks, opt)
        if position_note is not None:
            found_pose.warnings.insert(0, position_note)
        return found_pose
    if opt.search_area is not None or opt.height_range is not None or opt.altitude_range:
        # The guided solve would ignore them: a user who meant to bound the search by them
        # would not learn that the prior alone decided.
        raise InputError(
            "search_area and height_range run the global search, which is for a photo "
            "without an approximate pose: give them or approx, not both"
        )
    wcrs, pose0 = start_pose(ortho, approx)
    out_crs = _result_crs(opt.crs, ortho, wcrs)
    scene = open_reference(ortho, dem, full_camera, approx, wcrs, pose0, **opt.reference)
    blurred = None
    if opt.photo_level == "auto":
        img, camera, template_px, level, blurred = _auto_photo(
            photo, full_camera, scene, pose0, dem, opt.template_px
        )
    else:
        level = int(opt.photo_level)
        img, camera, template_px = load_photo(photo, full_camera, opt.template_px, level)
    img, dithered = smooth_dither(img, level)
    interior = _interior_at(opt.interior_sigma, camera, full_camera)
    solve = _Solve(
        img, camera, ortho, dem, wcrs, landmarks, template_px, opt, interior, full_camera
    )
    first = solve.first_rounds(approx, scene, pose0)
    if first.img is not None:  # matched with its tones inverted: every round is so
        solve = replace(solve, img=first.img)
    scene = first.scene
    rounds = solve.iterate(first)
    if rounds.res.sigma0 > opt.max_sigma0:
        res = rounds.res
        raise ResectionError(
            f"the consensus of {res.n_inliers} landmarks has residuals far above the matches' "
            f"sigma (sigma0 = {res.sigma0:.2f} > {opt.max_sigma0}); the pose is not trustworthy"
        )
    solve, rounds = solve.contrast(rounds, scene, first.legacy)
    rounds, adj = solve.wider_templates(rounds, scene, first.legacy)
    undistorted = _undistorted_photo(rounds.good, rounds.res, solve.camera, opt, full_camera)
    if undistorted is not None:
        raise InputError(undistorted)
    res, good, matches = rounds.res, rounds.good, rounds.matches
    if level:
        # Back to full-resolution pixels before the adjustment, so that everything reported
        # (matches, sigma, residuals, model errors) is in the photo's own pixels.
        matches = [to_full_resolution(m, level) for m in matches]
        good = [m for m in matches if m.ok]
        res = _resection_to_full(res, level)
        camera = full_camera
        adj = adjust_pose(res, good, camera, scene, opt.interior_sigma)
    notes = _warnings(first, res, scene, pose0, approx.crs)
    notes[:0] = [n for n in (tag_note, blurred, dithered) if n is not None]
    record = SolveRecord(
        rounds.lms, matches, first.dropped, rounds.iterations, rounds.history, notes
    )
    out = make_result(res, adj, camera, scene, out_crs, dem, record)
    out.photo_level = level
    out.template_px = rounds.template_px
    out.local_contrast = solve.local_contrast_px > 0
    # A retried prior has its own warning (how far off it was); a global-search candidate's
    # image-anchored prior is not described by its sigmas alone.
    if first.prior in ("as given", _INVERTED) and approx.pose_cov is None:
        terrain, _ = _terrain_under(scene, pose0)
        h = float(pose0.center[2]) - terrain
        far = _far_from_prior(pose0, out.pose, approx, out.std, h, full_camera.fx)
        if far:
            out.warnings.append(far)
    return out


def _search_and_solve(
    photo: str | Path | NDArray[Any],
    ortho: str | Path,
    dem: str | Path,
    camera: Camera,
    landmarks: str | Path | list[Landmark] | None,
    opt: SolveOptions,
) -> GeoregResult:
    """No approximate pose: the global search's candidates (image-anchored priors), each
    solved guided; the consensus least likely by chance wins."""
    if opt.search_area is None and opt.height_range is None and opt.altitude_range is None:
        raise InputError(
            "an approximate pose is needed to guide the correlation: give an APPROX.json "
            "(--approx, fields crs, x, y, z, heading, pitch, roll), --approx-xyzhpr or "
            "--approx-opk (in Python: approx=, an ApproxPose or its file); or ask for the "
            "global search of a near-vertical photo with --search-area MINX,MINY,MAXX,MAXY "
            "and/or --height-range MIN,MAX (search_area=, height_range=)"
        )
    from ..find_pose import search_approx

    # The search is coarse: a level of at most SEARCH_SIDE_PX on the short side is plenty,
    # and a 450 MP frame is never held at full resolution.
    short = min(camera.size) if camera.size is not None else 0
    s_level = max(0, math.ceil(math.log2(short / SEARCH_SIDE_PX))) if short else 0
    img, s_camera, _ = load_photo(photo, camera, None, s_level)
    img, _ = smooth_dither(img, s_level)  # the guided solves say so in their warnings
    cands, found, _ = search_approx(
        img,
        ortho,
        dem,
        s_camera,
        opt.search_area,
        opt.search_crs,
        opt.height_range,
        altitude_range=opt.altitude_range,
    )
    top = found.candidates[0]
    peaks = (
        f"best peak: correlation {top.score:.2f}, z {top.z:.1f} (needs "
        f"{found.significance_z:.1f}), margin {found.margin:.2f} over the best elsewhere"
    )
    # Name only what the user has not narrowed yet.
    narrow = " / ".join(
        name
        for name, given in (
            ("--search-area (search_area)", opt.search_area is not None),
            ("--height-range (height_range)", opt.height_range is not None),
        )
        if not given
    )
    tighter = f"narrow it with {narrow}, or give" if narrow else "give"
    not_found = (
        "no approximate pose given, and the photo was not found in the search area "
        f"({peaks}{{}}): is it the right area (and a near-vertical photo)? {tighter} an "
        "approximate pose (--approx, approx=)"
    )
    if not cands:
        raise ResectionError(not_found.format(""))
    guided = replace(opt, search_area=None, search_crs=None, height_range=None, altitude_range=None)
    # Every candidate is solved, best peak first; the winner is the consensus least likely
    # by chance (resect's a-contrario count of wrong hypotheses with as large a consensus,
    # which weighs the inliers against the matches tried and the gate), not the largest.
    # A best peak that does not stand out of the search's null (low-resolution images of one
    # landscape correlate well almost everywhere) is no evidence either way: its candidates
    # are still solved, and the photo is found only when a consensus is significant with
    # the candidates tried counted (Bonferroni), the a-contrario test the search stands in for.
    bar = math.inf if found.significant else ResectOptions().significance / len(cands)
    solved: list[tuple[float, int, GeoregResult]] = []
    cand_errors: list[str] = []
    for k, cand in enumerate(cands):
        try:
            r = georegister(photo, ortho, dem, camera, cand, landmarks=landmarks, options=guided)
        except (ResectionError, InputError) as e:
            # InputError: a candidate's geometry the photo cannot be solved at (e.g. so low
            # that the photo covers too few reference pixels); the inputs themselves were
            # read by the search already.
            cand_errors.append(f"candidate {k + 1}: {e}")
            continue
        if _chance(r) > bar:
            cand_errors.append(
                f"candidate {k + 1}: consensus of {r.resection.n_inliers} expected "
                f"{_chance(r):.2g} times by chance, more than {bar:.2g}"
            )
            continue
        solved.append((_chance(r), k, r))
    if not solved and not found.significant:
        raise ResectionError(
            not_found.format(
                f"; none of its {len(cands)} candidate(s) gave a significant consensus"
            )
        )
    if not solved:
        raise ResectionError(
            f"no approximate pose given; the global search's {len(cands)} candidate(s) "
            f"gave no consensus ({peaks}): " + "; ".join(cand_errors)[:400]
        )
    solved.sort(key=lambda t: (t[0], -t[2].resection.n_inliers, t[1]))
    nfa, k, r = solved[0]
    others = ", ".join(
        f"candidate {j + 1}: {o.resection.n_inliers} inliers, chance {c:.2g}"
        for c, j, o in solved[1:]
    )
    failed = f"; {len(cand_errors)} gave no consensus" if cand_errors else ""
    r.warnings.append(
        f"no approximate pose: found by the global search (candidate {k + 1} of "
        f"{len(cands)}: {r.resection.n_inliers} inliers, chance consensus {nfa:.2g}"
        + (f"; runners-up {others}" if others else "")
        + f"{failed}; {peaks}"
        + ("" if found.significant else f" (not significant alone; the consensus is, <= {bar:.2g})")
        + f"; {found.hypotheses} heading/height hypotheses)"
    )
    return r


def _chance(r: GeoregResult) -> float:
    """The final consensus's expected count of chance hypotheses as good (resect's)."""
    v = r.resection.extra.get("chance_consensus") if r.resection.extra else None
    return float(v) if v is not None else math.inf


def _position_prior(
    approx: Any, photo: Any, ortho: str | Path
) -> tuple[dict[str, Any], str] | None:
    """The global search's bounds and its warning for :func:`georegister`'s ``approx`` when it
    gives a position and no attitude (:func:`georeg.approx.position_search`: an APPROX.json,
    the photo's row of a geotag table, or such a mapping), else None."""
    from ..approx import position_search, position_search_note, position_search_of

    if isinstance(approx, str | os.PathLike):
        path = Path(os.fspath(approx))
        name = Path(os.fspath(photo)) if isinstance(photo, str | os.PathLike) else None
        bounds = position_search(path, photo=name, default_crs=lambda: raster_crs(ortho))
        return None if bounds is None else (bounds, position_search_note(path, bounds))
    if isinstance(approx, Mapping) and json_kind(dict(approx)) != "result":
        bounds = position_search_of(approx, "approx")
        return None if bounds is None else (bounds, position_search_note("approx", bounds))
    return None


def _camera_and_approx(
    camera: Any, approx: Any, photo: Any, ortho: str | Path
) -> tuple[Camera, ApproxPose | None]:
    """:func:`georegister`'s camera and approximate pose given as objects, files or (the
    pose) a mapping, as objects; anything else is an InputError naming the argument (it was
    an AttributeError deep in a stage)."""
    from ..approx import read_approx
    from ..camera_formats import read_camera

    if isinstance(camera, str | os.PathLike):
        # Of a file's several cameras, the one of the photo's size.
        camera = read_camera(Path(os.fspath(camera)), size=lambda: _photo_size(photo))
    elif isinstance(camera, Mapping):  # a camera JSON's object (Camera.to_dict(), a config's)
        camera = Camera.from_dict(camera)
    if not isinstance(camera, Camera):
        raise InputError(
            f"camera must be a georeg.Camera, the path of a camera file or a camera JSON "
            f"mapping, got a {type(camera).__name__}"
        )
    if isinstance(approx, str | os.PathLike):
        name = Path(os.fspath(photo)) if isinstance(photo, str | os.PathLike) else None
        approx = read_approx(Path(os.fspath(approx)), name, default_crs=lambda: raster_crs(ortho))
    elif isinstance(approx, GeoregResult):  # an earlier solve's (this photo's, a neighbour's)
        x, y, z = (float(v) for v in approx.center)
        approx = ApproxPose(
            approx.crs, x, y, z, approx.heading_deg, approx.pitch_deg, approx.roll_deg
        )
    elif isinstance(approx, Mapping) and json_kind(dict(approx)) == "result":
        approx = _from_result(ApproxPose, approx, "approx")  # GeoregResult.to_dict()'s
    elif isinstance(approx, Mapping):
        approx = ApproxPose.from_dict(approx, source="approx", json_numbers=True)
    if approx is not None and not isinstance(approx, ApproxPose):
        raise InputError(
            "approx must be a georeg.ApproxPose, the path of an APPROX.json or CSV table, an "
            f"APPROX.json mapping, a GeoregResult or None, got a {type(approx).__name__}"
        )
    return camera, approx
