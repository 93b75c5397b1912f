"""The rounds of one solve (:class:`_Solve`): first rounds from the priors, with the diagnoses of
a photo that matched nowhere; the rounds that re-predict and match until the pose stops
moving; the wider-template round; and the warnings about the prior the solve ends with."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS

from .. import diagnose
from .._timing import stage
from ..approx import ApproxPose
from ..camera import Camera, Distortion, Pose
from ..errors import DegenerateInputError, GeoregError, InputError, ResectionError
from ..features.landmarks import Landmark
from ..features.matching import Match
from ..geo.raster import Raster, raster_crs
from ..geo.scene import Scene
from ..geo.viewing import ground_points, image_border, pixel_rays
from ..pnp.adjust import Adjustment
from ..pnp.resect import MIN_CONSENSUS, Resection, resect
from ..rotation import rotation_angle_deg
from .landmarks import choose_landmarks, user_landmarks
from .matching import _enough_selected, _next_windows, _screen, _top_reasons, adjust_pose, match
from .options import SolveOptions, _stage_progress
from .photo_input import (
    UNDISTORTED_MIN_PX,
    UNDISTORTED_RATIO,
    distortion_reach_px,
    level_blur_px,
    load_photo,
    pyramid_level,
)
from .priors import _HEIGHT_RETRY, _priors
from .reference import _legacy_rasters, _photo_gsd, _terrain_under, open_reference, start_pose


@dataclass(frozen=True)
class _Rounds:
    """Where the rounds of a guided solve ended: the resection, its good and all matches, the
    landmarks, the number of rounds and their history, the final pose and search windows,
    and the template size of the final matches (level pixels)."""

    res: Resection
    good: list[Match]
    matches: list[Match]
    lms: list[Landmark]
    iterations: int
    history: list[dict[str, float]]
    pose: Pose
    sig: tuple[float, float, float]
    template_px: int


#: The wider templates of the last round are kept unless the pose std from their matches is
#: more than this many times that of the converged round's: an estimated std carries sampling
#: noise of several percent (a few hundred residuals), and the larger templates carry more
#: signal, so they win a near tie.
WIDER_TEMPLATE_MARGIN = 1.2


#: ... and unless the two horizontal positions differ by more than this many times the root
#: sum of squares of their (matching) std: under noise alone the squared shift is at most a
#: scaled chi-square with 2 degrees of freedom, so 1.5 rejects at most ~10 % of noise-only
#: cases (exp(-1.5^2)).
WIDER_TEMPLATE_CONSISTENCY = 1.5
#: Gaussian sigma of the local contrast, in resolution cells of the coarser of photo and
#: reference: Zion's 20 cross-band renders (30 m reference, 20 m photo), fitted on local
#: contrast in every round, solved to rms 0.089, 0.078 and 0.079 GSD at 0.67, 1 and 1.7
#: cells, against 0.102 on the photo itself.
LOCAL_CONTRAST_CELLS = 1.0


#: The rounds stop (from the second on) when the pose moved the predictions by less than
#: this many photo pixels (position over the GSD, rotation times the focal length): the
#: rendered templates then differ from the next round's by a sub-pixel shift, which the
#: re-rendering fit absorbs, and a further round only confirms. Measured on Swellendam and
#: NGI cases: second rounds that moved 0.17-0.2 GSD were followed by third rounds that moved
#: 0.000-0.009 m (under 0.002 GSD). A pose off by a pixel distorts a 28 px template by about
#: 28 / f of a pixel (0.03 px at f = 800 px), and the wider-template round renders at the
#: newest pose anyway: at 1 px, 15 cases of all four suites (``bench/bench_accuracy.py``'s
#: seeds) gave the same errors as at 0.5 px, one with a round fewer.
CONVERGED_PX = 1.0


#: Re-rendering Gauss-Newton steps of each sub-pixel fit in the first matching round (the
#: later rounds take :attr:`MatchOptions.max_iterations <georeg.features.locate.MatchOptions>`):
#: the third step, taken by the 30-40 % of fits not settled after two, moves them by a median
#: 0.02-0.07 px (Swellendam and Zion renders), which the next round, predicted from this
#: round's pose, does not need. One step is too few: with it, NGI frame 05_0184 (a mosaic
#: covering 57 % of it) came out up to 0.3 GSD worse, as the second round's landmarks, chosen
#: at the first round's pose, changed.
FIRST_ROUND_FIT_STEPS = 2


def _matching_std_m(adj: Adjustment) -> float:
    """Horizontal position std (m) from the matches alone: their white and correlated errors,
    not the reference's accuracy (the same for any template size)."""
    t = adj.std_terms
    white, corr = t["matching"], t["correlated"]
    assert isinstance(white, dict) and isinstance(corr, dict)
    return math.sqrt(sum(white[a] ** 2 + corr[a] ** 2 for a in ("x", "y")))


@dataclass(frozen=True)
class _Solve:
    """The inputs every round of a guided solve shares: the photo at its pyramid level and
    that level's camera, the reference files, the working frame, the landmark source, the
    template size and the options."""

    img: NDArray[np.float32]
    camera: Camera
    ortho: str | Path
    dem: str | Path
    wcrs: CRS
    landmarks: str | Path | list[Landmark] | None
    template_px: int
    opt: SolveOptions
    interior_sigma: tuple[float, ...] | None = None  # in this camera's pixels
    full_camera: Camera | None = None  # the photo's, when ``camera`` is a pyramid level's
    local_contrast_px: float = 0.0  # the sub-pixel fits' (:meth:`contrast`)

    def match(
        self,
        pose: Pose,
        scene: Scene,
        lms: list[Landmark],
        sig: tuple[float, float, float],
        legacy: tuple[Raster, Raster] | None,
        note: str,
        aligned: bool = False,
        pose_cov: NDArray[np.float64] | None = None,
        fit_steps: int | None = None,
    ) -> list[Match]:
        cb = _stage_progress(self.opt.progress, note)
        o = self.opt
        return match(
            self.img,
            self.camera,
            pose,
            scene,
            lms,
            sig,
            template_px=self.template_px,
            legacy=legacy,
            min_sigma_px=o.min_sigma_px,
            aligned=aligned,
            progress=cb,
            pose_cov=pose_cov,
            fit_steps=fit_steps,
            local_contrast_px=self.local_contrast_px,
        )

    def resect(self, matches: list[Match]) -> tuple[list[Match], Resection]:
        o = self.opt
        good = _screen(matches, o.max_sigma_px)
        return good, _resect(good, self.camera, o.min_sigma_px, o.confidence, o.seed)

    def landmarks_in(self, scene: Scene, pose: Pose, region: NDArray[np.float64]) -> list[Landmark]:
        o = self.opt
        return choose_landmarks(
            scene, pose, self.camera, region, o.n_landmarks, self.template_px, o.seed
        )

    def first_round(
        self, a: ApproxPose, prior: str, sc: Scene | None = None, note: str = ""
    ) -> _FirstRound:
        """Landmarks chosen around prior ``a`` (in ``sc``, else in a scene opened for it),
        matched once and solved; :class:`_NothingMatched` when they give no pose. ``prior``
        describes ``a``, ``note`` the round on the progress line."""
        o = self.opt
        p0 = start_pose(self.ortho, a)[1]
        if sc is None:
            sc = open_reference(self.ortho, self.dem, self.camera, a, self.wcrs, p0, **o.reference)
        region = _search_region(p0, self.camera, sc)
        if region is None:
            _no_footprint(p0, sc, self.ortho, self.dem)
        assert region is not None
        dropped: list[tuple[str, str]] = []
        if self.landmarks is None:
            lms = self.landmarks_in(sc, p0, region)
            _enough_selected(lms, self.ortho)
        else:
            lms, dropped = user_landmarks(sc, self.landmarks)
        legacy = (
            _legacy_rasters(self.ortho, self.dem, sc, o.dem_nodata)
            if o.prediction == "plane"
            else None
        )
        sig = (a.sigma_xy_m, a.sigma_z_m, a.sigma_angle_deg)
        label = "matching round 1" + (f" ({note})" if note else "")
        # Round 1 only predicts round 2 (its matches reach the result only when it is the
        # last round): fewer fit steps, and renders, do (FIRST_ROUND_FIT_STEPS).
        steps = FIRST_ROUND_FIT_STEPS if o.max_iterations > 1 else None
        matches = self.match(p0, sc, lms, sig, legacy, label, pose_cov=a.pose_cov, fit_steps=steps)
        try:
            good, res = self.resect(matches)
        except (ResectionError, DegenerateInputError) as e:
            tried = diagnose.Attempt(
                prior, len(matches), sum(m.ok for m in matches), _top_reasons(matches)
            )
            raise _NothingMatched(str(e), tried) from None
        return _FirstRound(prior, sc, p0, lms, dropped, legacy, matches, good, res)

    def first_rounds(self, approx: ApproxPose, scene: Scene, pose0: Pose) -> _FirstRound:
        """The first round, after the DEM-unit diagnosis, retried when it finds nothing: with
        a wider prior, then with the heading flipped (``docs/conventions.md``, "When a solve
        fails")."""
        _check_camera_height(
            scene,
            pose0,
            approx,
            self.dem,
            lambda u: self.round_in_unit(
                approx, pose0, u, f"with the DEM's heights read as {diagnose.unit_word(u)}"
            ),
        )
        terrain, _ = _terrain_under(scene, pose0)
        priors = _priors(approx, float(pose0.center[2]) - terrain)
        failed: list[diagnose.Attempt] = []
        for k, (a, prior) in enumerate(priors):
            try:
                return self.first_round(
                    a, prior, None if k else scene, f"retry {prior}" if k else ""
                )
            except _NothingMatched as e:
                failed.append(e.attempt)
            except GeoregError as e:  # a retry's prior that leaves the reference, say
                if k == 0:
                    raise
                failed.append(diagnose.Attempt(prior, 0, 0, str(e)))
        cam = self.full_camera or self.camera
        coarse = None
        if cam.size is not None:
            coarse = diagnose.reference_too_coarse(
                cam.size, _photo_gsd(pose0, cam, scene.dem), scene.ortho.resolution_m
            )
        if coarse is None:
            # Each decides by one more round: on a reference too coarse to match reliably,
            # that round's success says nothing of the units (the sample at 20 m cells
            # matched 6 of 10 with its heights read as feet).
            self.feet_diagnosis(approx, scene, pose0)
            self.approx_z_feet_diagnosis(approx, scene, pose0)
            self.radians_diagnosis(approx)
            self.undistorted_diagnosis(approx, scene)
            self.scale_diagnosis(approx, pose0, float(pose0.center[2]) - terrain)
            self.mirror_diagnosis(approx, scene)
            inverted = self.inverted_round(approx, scene)
            if inverted is not None:
                return inverted
        widest = max(a.sigma_xy_m for a, _ in priors)
        uncovered = diagnose.footprint_uncovered(
            *_footprint_cover(pose0, self.camera, scene), str(self.dem), str(self.ortho)
        )
        raise ResectionError(
            diagnose.nothing_matched(
                failed,
                widest,
                above_ground_m=float(pose0.center[2]) - terrain,
                sigma_z_m=approx.sigma_z_m,
                requested=self.opt.n_landmarks if self.landmarks is None else None,
                uncovered=uncovered,
                coarse=coarse,
                sigma_angle_deg=approx.sigma_angle_deg,
            )
            + diagnose.angles_in_radians(
                (approx.heading, approx.pitch, approx.roll), approx.sigma_angle_deg
            )
            # A footprint far larger than the rasters: a z in feet is one cause. Only one: a
            # reference that ends inside the photo does the same at any height, and an
            # aerial's z read as feet is still well above the terrain, so the hint comes last
            # (put first, it led the error of every leave-one-out NGI frame that failed).
            + (
                diagnose.dem_too_coarse(
                    *_dem_cells_across(pose0, self.camera, scene), str(self.dem)
                )
                if uncovered is None
                else diagnose.height_in_feet(float(pose0.center[2]), terrain, "the approximate z")
            )
        )

    def round_in_unit(
        self, approx: ApproxPose, pose0: Pose, unit: diagnose.HeightUnit, how: str
    ) -> _FirstRound:
        """A first round on a reference opened with the DEM's heights read in ``unit`` (the
        height-unit diagnoses); ``how`` names the reading, as the prior and on the progress
        line."""
        scene = open_reference(
            self.ortho,
            self.dem,
            self.camera,
            approx,
            self.wcrs,
            pose0,
            dem_unit=unit,
            **self.opt.reference,
        )
        return self.first_round(approx, how, scene, f"diagnosis {how}")

    def feet_diagnosis(self, approx: ApproxPose, scene: Scene, pose0: Pose) -> None:
        """When nothing matched and the DEM's heights state no unit (or one georeg does not
        know), one round with the heights read as feet decides: a pose means they are feet,
        said as an error (the heights are not guessed at). The foot is that of the DEM's
        horizontal CRS when it is in feet (a state plane's: its heights usually are too), else
        the international foot, tried only where feet and metres put the terrain more than
        three ``sigma_z_m`` apart (else matching would not tell them apart). Nothing
        otherwise."""
        from ..geo.crs import horizontal_crs

        if scene.dem_unit.stated:
            return
        axis = horizontal_crs(raster_crs(self.dem)).axis_info[0]
        unit = diagnose.length_unit_m(axis.unit_name)
        crs_feet = unit in (diagnose.FOOT_M, diagnose.US_SURVEY_FOOT_M)
        if crs_feet:
            assert unit is not None
            name = str(axis.unit_name)
        else:
            terrain, _ = _terrain_under(scene, pose0)
            unit, name = diagnose.FOOT_M, "foot"
            z = float(pose0.center[2])
            if not diagnose.feet_could_explain(z, terrain, scene.dem_unit, approx.sigma_z_m):
                return
        try:
            r = self.round_in_unit(
                approx,
                pose0,
                diagnose.HeightUnit(unit, name, "assumed"),
                f"with the DEM's heights read in {name}",
            )
        except GeoregError:
            return
        if not _convincing(r):
            return
        raise InputError(
            diagnose.dem_heights_in_feet(
                str(self.dem),
                name,
                len(r.good),
                len(r.matches),
                crs_feet=crs_feet,
                band_unit=scene.dem_unit.name
                if scene.dem_unit.source == "unknown band unit"
                else None,
            )
        )

    def approx_z_feet_diagnosis(self, approx: ApproxPose, scene: Scene, pose0: Pose) -> None:
        """When nothing matched and the approximate pose's CRS is in feet (a state plane's)
        with no vertical axis, so that ``z`` was read in metres: one round with ``z`` read in
        that foot decides (where the two readings are more than three ``sigma_z_m`` apart and
        the feet reading is above the terrain); a pose means ``z`` was given in feet, said as
        an error. Nothing otherwise."""
        crs = approx.crs
        if crs.is_compound or not crs.axis_info:
            return
        axis = crs.axis_info[0]
        unit = diagnose.length_unit_m(axis.unit_name)
        if unit not in (diagnose.FOOT_M, diagnose.US_SURVEY_FOOT_M):
            return
        assert unit is not None
        feet = replace(approx, z=approx.z * unit)
        terrain, _ = _terrain_under(scene, pose0)
        if feet.z <= terrain or approx.z - feet.z <= 3.0 * approx.sigma_z_m:
            return
        name = str(axis.unit_name)
        try:
            r = self.first_round(feet, f"with z read in {name}", None, f"diagnosis, z in {name}")
        except GeoregError:
            return
        if not _convincing(r):
            return
        raise InputError(
            diagnose.approx_z_in_feet(
                crs.name, name, approx.z, feet.z, terrain, len(r.good), len(r.matches)
            )
        )

    def radians_diagnosis(self, approx: ApproxPose) -> None:
        """When nothing matched and the approximate angles may be radians (all within +-2 pi,
        and read so they move the attitude by more than ``sigma_angle_deg``:
        :func:`georeg.diagnose.angles_in_radians`), one round with them read as radians
        decides: a pose means they are radians, said as an error (a heading of 0.18 and a
        nadir photo's pitch and roll of 0 are degrees just as well, so nothing is assumed
        without the photo's word). Nothing otherwise: the failure keeps its hint."""
        hpr = (approx.heading, approx.pitch, approx.roll)
        if not diagnose.angles_in_radians(hpr, approx.sigma_angle_deg):
            return
        h, p, r = (math.degrees(v) for v in hpr)
        rad = replace(approx, heading=h, pitch=p, roll=r)
        try:
            res = self.first_round(rad, "with the angles read as radians", None,
                                   "diagnosis, angles in radians")  # fmt: skip
        except GeoregError:
            return
        raise InputError(diagnose.approx_angles_in_radians(hpr, len(res.good), len(res.matches)))

    def undistorted_diagnosis(self, approx: ApproxPose, scene: Scene) -> None:
        """When nothing matched and the camera's lens distortion moves the image's edges by
        :data:`UNDISTORTED_MIN_PX` or more: one round with the camera without it decides
        whether the photo is already undistorted (an SfM tool's undistorted export given
        with the original calibration); a pose means it is, said as an error. Nothing
        otherwise."""
        reach = distortion_reach_px(self.full_camera or self.camera)
        if reach < UNDISTORTED_MIN_PX or approx.pose_cov is not None:
            return
        plain = replace(self.lighter(), camera=replace(self.camera, distortion=None))
        try:
            r = plain.first_round(
                approx, "with the camera's distortion removed", scene,
                "diagnosis, camera without distortion",
            )  # fmt: skip
        except GeoregError:
            return
        raise InputError(diagnose.photo_undistorted(reach, None, len(r.good), len(r.matches)))

    def lighter(self) -> _Solve:
        """This solve with at most :data:`DIAGNOSIS_LANDMARKS` landmarks, for the rounds that
        only decide whether a reading of the inputs matches at all."""
        n = min(self.opt.n_landmarks, DIAGNOSIS_LANDMARKS)
        return (
            self
            if n == self.opt.n_landmarks
            else replace(self, opt=replace(self.opt, n_landmarks=n))
        )

    def scale_diagnosis(self, approx: ApproxPose, pose0: Pose, above_ground_m: float) -> None:
        """When nothing matched: rounds with the height above the ground ``h`` scaled by
        :data:`SCALE_DIAGNOSIS` factors that the height retries (within 3 ``sigma_z_m``)
        did not try decide whether the photo's scale is off: a pose means that the camera is
        that many times higher or lower above the ground than the prior says, or, as likely,
        that the camera's focal length is off by the factor (another lens, a focal length in
        35 mm equivalent, a wrong pixel pitch); said as an error, since the two cannot be
        told apart here. Nothing otherwise, nor for a global search's candidate."""
        h = above_ground_m
        if approx.pose_cov is not None or not (math.isfinite(h) and h > 0):
            return
        covered = (max(h - 3.0 * approx.sigma_z_m, 0.1 * h), h + 3.0 * approx.sigma_z_m)
        for f in SCALE_DIAGNOSIS:
            if covered[0] <= f * h <= covered[1]:
                continue
            a = replace(approx, z=approx.z + (f - 1.0) * h, pose_cov=None)
            try:
                r = self.lighter().first_round(
                    a, f"with the height above the ground {f:g} times", None,
                    f"diagnosis, height above the ground x {f:g}",
                )  # fmt: skip
            except GeoregError:
                continue
            # The round's own pose says the factor better than the step tried.
            solved = (float(r.res.pose.center[2]) - (float(pose0.center[2]) - h)) / h
            cam = self.full_camera or self.camera
            factor = solved if solved > 0 else f
            raise InputError(
                diagnose.scale_off(factor, h, approx.z, cam.fx, len(r.good), len(r.matches))
            )

    def mirror_diagnosis(self, approx: ApproxPose, scene: Scene) -> None:
        """When nothing matched: one round with the photo mirrored left to right, and one
        with it mirrored so and the heading flipped (the photo mirrored top to bottom),
        decide whether it is a mirror image, as film scanned from its wrong side (emulsion
        down) or a print of a negative turned over is; a pose means it is, said as an error
        (the result's pixels would not be the file's). Nothing otherwise, nor for a user's
        landmarks or a global search's candidate."""
        cam = self.camera
        # A global search's candidate (pose_cov set) is one of many: its failure is no cause.
        if cam.size is None or self.landmarks is not None or approx.pose_cov is not None:
            return
        cx, cy = cam.pp
        d = cam.distortion
        assert isinstance(d, Distortion)
        # x -> -x: the tangential p2 changes sign, k1-k3 and p1 do not.
        mirrored_cam = Camera(
            cam.focal_px, (cam.size[0] - 1 - cx, cy), cam.size, replace(d, p2=-d.p2)
        )
        mirrored = replace(
            self.lighter(), img=np.ascontiguousarray(self.img[:, ::-1]), camera=mirrored_cam
        )
        flipped = replace(approx, heading=(approx.heading + 180.0) % 360.0, pose_cov=None)
        for a, how, sc in ((approx, "left to right", scene), (flipped, "top to bottom", None)):
            try:
                r = mirrored.first_round(
                    a, f"with the photo mirrored {how}", sc, f"diagnosis, photo mirrored {how}"
                )
            except GeoregError:
                continue
            raise InputError(diagnose.photo_mirrored(how, len(r.good), len(r.matches)))

    def inverted_round(self, approx: ApproxPose, scene: Scene) -> _FirstRound | None:
        """When nothing matched: one round with the photo's tones inverted (``lo + hi - v``)
        at the prior as given; its first round when that gives a pose (the solve goes on
        with the inverted photo, whose pixels are the file's), else None. A film negative
        scanned as it is, or a band whose contrast runs against the reference's (thermal,
        some near-infrared against visible), matches so; not tried for a global search's
        candidate."""
        if approx.pose_cov is not None:
            return None
        lo, hi = float(np.nanmin(self.img)), float(np.nanmax(self.img))
        if not hi > lo:
            return None
        inv = replace(self.lighter(), img=np.ascontiguousarray(np.float32(lo + hi) - self.img))
        try:
            first = inv.first_round(approx, _INVERTED, scene, "diagnosis, photo's tones inverted")
        except GeoregError:
            return None
        return replace(first, img=inv.img)

    def iterate(self, first: _FirstRound) -> _Rounds:
        """Rounds of re-prediction through the improved pose and matching in tight windows
        until the pose stops moving."""
        scene, lms, legacy = first.scene, first.lms, first.legacy
        matches, good, new = first.matches, first.good, first.res
        pose = first.pose0
        history: list[dict[str, float]] = []
        res = new
        it = 1
        for it in range(1, self.opt.max_iterations + 1):
            dc = float(np.linalg.norm(new.pose.center - pose.center))
            dr = rotation_angle_deg(new.pose.R, pose.R)
            history.append(
                {"matches": len(good), "inliers": new.n_inliers, "shift_m": dc, "rotation_deg": dr}
            )
            res = new
            gsd = _photo_gsd(new.pose, self.camera, scene.dem)
            converged = dc < CONVERGED_PX * gsd and dr < math.degrees(CONVERGED_PX / self.camera.f)
            pose = new.pose
            sig = _next_windows(new, gsd, self.camera)
            if (converged and it > 1) or it == self.opt.max_iterations:
                break
            if self.landmarks is None and it == 1:
                # The first pose is good to about a GSD: select the landmarks again inside the
                # photo's real footprint. The approximate footprint (widened by the prior's
                # uncertainty) wastes a large share of them outside the photo, and with them
                # accuracy, most of all for obliques, where a few degrees of pitch move the far
                # edge by hundreds of metres.
                inset = 0.5 * self.template_px + 2.0
                inner = _search_region(pose, self.camera, scene, inset_px=inset)
                if inner is not None:
                    again = self.landmarks_in(scene, pose, inner)
                    if len(again) >= len(good):
                        lms = again
            matches = self.match(pose, scene, lms, sig, legacy, f"matching round {it + 1}")
            good, new = self.resect(matches)
        return _Rounds(res, good, matches, lms, it, history, pose, sig, self.template_px)

    def wider_templates(
        self, r: _Rounds, scene: Scene, legacy: tuple[Raster, Raster] | None
    ) -> tuple[_Rounds, Adjustment]:
        """The converged round matched once more with templates ``refine_template_scale``
        times larger, at the final pose and windows. The larger templates are kept unless the
        pose std from their matches (alone, without the reference's accuracy) is more than
        :data:`WIDER_TEMPLATE_MARGIN` times larger, or their position disagrees with the
        first beyond what noise explains (:data:`WIDER_TEMPLATE_CONSISTENCY`).

        Larger templates carry more signal, and where the photo is noise-limited they pin
        each landmark down better; where the reference and the photo differ in ways the
        prediction does not model (relief the DEM lacks, trees, buildings, another sensor),
        larger templates take in more of that difference, and the residuals show it."""
        adj = adjust_pose(r.res, r.good, self.camera, scene, self.interior_sigma)
        k = self.opt.refine_template_scale
        tp = int(round(self.template_px * k)) if k is not None else self.template_px
        h, w = self.img.shape
        if tp <= self.template_px or 2 * tp > min(h, w):
            return r, adj
        again = replace(self, template_px=tp).once_more(r, scene, legacy, "wider templates")
        if again is None:
            return r, adj
        matches, good, res = again
        try:
            adj_w = adjust_pose(res, good, self.camera, scene, self.interior_sigma)
        except (ResectionError, DegenerateInputError):
            return r, adj
        s1, s2 = _matching_std_m(adj), _matching_std_m(adj_w)
        if s2 > WIDER_TEMPLATE_MARGIN * s1:
            return r, adj
        # Two estimates from overlapping pixels differ by at most sqrt(s1^2 + s2^2) (rms) when
        # only noise separates them; a larger shift means an error that grows with the
        # template (parallax of buildings and trees the DEM lacks, a reference made from other
        # views), which the residuals cannot show (it moves the whole pose): keep the first.
        shift = float(np.hypot(*(adj_w.pose.center[:2] - adj.pose.center[:2])))
        if shift > WIDER_TEMPLATE_CONSISTENCY * math.hypot(s1, s2):
            return r, adj
        return replace(r, res=res, good=good, matches=matches, template_px=tp), adj_w

    def contrast(
        self, r: _Rounds, scene: Scene, legacy: tuple[Raster, Raster] | None
    ) -> tuple[_Solve, _Rounds]:
        """With ``local_contrast``: the converged round matched once more on local contrast
        (:mod:`georeg.features.locate`) at the final pose and windows, and kept for this round
        and the ones after it (unless it fails, or its consensus is not trustworthy).

        It is an option, not a default, because the consensus cannot tell when it helps. On
        the bench's cross-band Zion renders the local fit's pose was closer to the truth
        (20 solves: horizontal median 0.089 -> 0.064 GSD) and its residuals smaller; on the
        leave-one-out NGI and drone frames its residuals were smaller too, in every solve, but
        its poses were further from the truth (NGI median 0.19 -> 0.22 GSD, worst 0.31 ->
        0.42). It weighs edges, and there the edges that differ are those of buildings and
        trees seen from another view, displaced the same way across the frame, which
        residuals do not show."""
        if not self.opt.local_contrast or legacy is not None:
            return self, r
        gsd = _photo_gsd(r.pose, self.camera, scene.dem)
        # One resolution cell of the coarser of photo and reference.
        s = LOCAL_CONTRAST_CELLS * max(1.0, scene.ortho.resolution_m / gsd)
        if not math.isfinite(s):
            return self, r
        local = replace(self, local_contrast_px=s)
        again = local.once_more(r, scene, legacy, "local contrast")
        if again is None:
            return self, r
        matches, good, res = again
        return local, replace(r, res=res, good=good, matches=matches, pose=res.pose)

    def once_more(
        self, r: _Rounds, scene: Scene, legacy: tuple[Raster, Raster] | None, what: str
    ) -> tuple[list[Match], list[Match], Resection] | None:
        """The converged round ``r`` matched and resected once more with these settings
        (``what`` names them in the progress): (matches, good ones, resection), or None when
        it fails or its consensus is not trustworthy (``max_sigma0``)."""
        try:
            label = f"matching round {r.iterations + 1} ({what})"
            # At the converged pose every prediction is good to a fraction of a pixel: each
            # fit starts at the whole-pixel peak, and its first render is the prediction.
            matches = self.match(r.pose, scene, r.lms, r.sig, legacy, label, aligned=True)
            good, res = self.resect(matches)
        except (ResectionError, DegenerateInputError):
            return None
        if res.sigma0 > self.opt.max_sigma0:
            return None
        return matches, good, res


def _undistorted_photo(
    good: list[Match],
    res: Resection,
    camera: Camera,
    opt: SolveOptions,
    full_camera: Camera | None = None,
) -> str | None:
    """The error for a photo that is already undistorted while its camera has a lens
    distortion (:data:`UNDISTORTED_MIN_PX` or more at the border): the matches' consensus
    without the distortion is :data:`UNDISTORTED_RATIO` times the one with it. None
    otherwise. Solved with the wrong model, such a photo gave a pose 29 GSD off whose std
    did not cover it (an ODM drone frame, k1 = -0.26, undistorted by OpenCV). ``camera``
    is the matched pyramid level's, ``full_camera`` the photo's (for the pixels said)."""
    reach = distortion_reach_px(full_camera or camera)
    if reach < UNDISTORTED_MIN_PX:
        return None
    plain = replace(camera, distortion=None)
    try:
        res0 = _resect(good, plain, opt.min_sigma_px, opt.confidence, opt.seed)
    except (ResectionError, DegenerateInputError):
        return None
    if res0.n_inliers < max(UNDISTORTED_RATIO * res.n_inliers, res.n_inliers + MIN_CONSENSUS):
        return None
    return diagnose.photo_undistorted(reach, res.n_inliers, res0.n_inliers, len(good))


def _no_footprint(pose0: Pose, scene: Scene, ortho: str | Path, dem: str | Path) -> None:
    z_here, ok_here = scene.heights([pose0.center[0]], [pose0.center[1]])
    why = "check the approximate pose and its CRS"
    if ok_here[0] and pose0.center[2] <= z_here[0]:
        why = (
            f"the approximate camera height z={pose0.center[2]:.1f} is not above the "
            f"terrain there ({z_here[0]:.1f} in {dem})"
        )
    else:
        _, pitch, roll = pose0.heading_pitch_roll()
        axis = float(pose0.optical_axis[2])
        why = diagnose.attitude_near_horizon(axis, pitch, roll, "the approximate attitude") or why
    raise InputError(
        f"{ortho}: the photo's footprint (from the approximate pose) does not intersect "
        f"the DEM / orthophoto: {why}"
    )


#: Landmarks of a diagnosis round (the photo's scale, mirrored or inverted): it decides only
#: whether a reading matches at all, which 40 tell as 150 do, at a third of the time (the
#: sample scene: 23 of 40 matched with a mirrored photo mirrored back, 24 at a focal length
#: 0.8 times the true one; the wrong readings matched at most 5 of 150).
DIAGNOSIS_LANDMARKS = 40


#: Factors of the height above the ground that the scale diagnosis tries (when the height
#: retries did not), nearest first: matching follows about 20 % of scale, so steps of 1.3
#: and 1.69 cover focal lengths and heights from about 0.5 to 2 times the given ones.
SCALE_DIAGNOSIS = (1.3, 1 / 1.3, 1.69, 1 / 1.69)


#: A retried solve's warning names the prior's pitch and roll errors from this (degrees).
TILT_NOTED_DEG = 10.0


#: The prior of a first round matched with the photo's tones inverted.
_INVERTED = "with the photo's tones inverted"


@dataclass
class _FirstRound:
    """What the first matching round found, and where: the prior it tried (``"as given"`` or
    a retry's), the scene and landmarks, the approximate pose, the matches and the pose."""

    prior: str
    scene: Scene
    pose0: Pose
    lms: list[Landmark]
    dropped: list[tuple[str, str]]
    legacy: tuple[Raster, Raster] | None
    matches: list[Match]
    good: list[Match]
    res: Resection
    img: NDArray[np.float32] | None = None  # the photo as matched, when not as read (inverted)


class _NothingMatched(ResectionError):
    """A first round whose matches gave no pose (``attempt``: its match statistics)."""

    def __init__(self, message: str, attempt: diagnose.Attempt) -> None:
        super().__init__(message)
        self.attempt = attempt


@stage("resection")
def _resect(
    good: list[Match], camera: Camera, min_sigma_px: float, confidence: float, seed: int | None
) -> Resection:
    """RANSAC/LD on the screened matches, each gated at its sigma floored at
    ``min_sigma_px`` (px)."""
    return resect(
        np.array([m.xyz for m in good]),
        np.array([m.uv for m in good]),
        camera,
        sigma_px=np.array([max(m.sigma_px, min_sigma_px) for m in good]),
        quality=np.array([m.score for m in good]),
        confidence=confidence,
        seed=seed,
    )


def _auto_gsd(camera: Camera, scene: Scene, pose0: Pose, dem: str | Path) -> float | None:
    """The photo's GSD at the approximate pose, for :func:`pyramid_level`; None when the
    camera is at or below the terrain (no GSD to speak of: :func:`_check_camera_height`
    names the mistake, at level 0)."""
    terrain, known = _terrain_under(scene, pose0)
    z = float(pose0.center[2])
    if diagnose.camera_below_terrain(z, terrain, str(dem), known) is not None:
        return None
    return _photo_gsd(pose0, camera, scene.dem)


def _auto_photo(
    photo: str | Path | NDArray[Any],
    camera: Camera,
    scene: Scene,
    pose0: Pose,
    dem: str | Path,
    template_px: int | None,
) -> tuple[NDArray[np.float32], Camera, int, int, str | None]:
    """The photo at the automatic level (:func:`load_photo`'s image, level camera and
    template, the level, a note for the warnings or None).

    The GSD's level (:func:`pyramid_level`) is read and the photo's blur measured on it
    (:func:`level_blur_px`, on pixels already read); a photo blurred beyond its level's pixel
    is read again at the level its blur gives. A sharp photo keeps the GSD's level, read once."""
    gsd = _auto_gsd(camera, scene, pose0, dem)
    res = scene.ortho.resolution_m
    level = 0 if gsd is None else pyramid_level(gsd, res, camera.size, photo)
    img, level_camera, tpx = load_photo(photo, camera, template_px, level)
    if gsd is None:
        return img, level_camera, tpx, level, None
    blur = level_blur_px(img, level)
    coarser = pyramid_level(gsd, res, camera.size, photo, blur)
    if coarser <= level:
        return img, level_camera, tpx, level, None
    img, level_camera, tpx = load_photo(photo, camera, template_px, coarser)
    note = (
        f"the photo is blurred (its edges are as wide as a Gaussian blur of {blur:.1f} px): "
        f"matched at pyramid level {coarser} (1/{1 << coarser} scale), whose pixels are its "
        "resolution"
    )
    return img, level_camera, tpx, coarser, note


def _check_camera_height(
    scene: Scene,
    pose0: Pose,
    approx: ApproxPose,
    dem: str | Path,
    as_unit: Callable[[diagnose.HeightUnit], _FirstRound],
) -> None:
    """Fail when the approximate camera is at or below the terrain under it (the lowest of
    the photo's region when it is off the DEM). Two mistakes put it there: z given as height
    above ground, or a DEM in feet or decimetres that does not say so (a DEM in centimetres
    or millimetres puts the terrain above any on Earth, which the first message names).
    When such a unit could explain it, ``as_unit`` (a first round with the heights read in
    it) decides: a pose means that unit."""
    c = pose0.center
    terrain, known = _terrain_under(scene, pose0)
    cause = diagnose.camera_below_terrain(float(c[2]), terrain, str(dem), known)
    if cause is None:
        return
    for unit in (diagnose.FEET, diagnose.DECIMETRES):
        if not diagnose.unit_could_explain(
            float(c[2]), terrain, scene.dem_unit, approx.sigma_z_m, unit
        ):
            continue
        try:
            r = as_unit(unit)
        except GeoregError:
            continue
        raise InputError(
            diagnose.dem_in_untagged_unit(
                str(dem), unit, float(c[2]), terrain, len(r.good), len(r.matches)
            )
        )
    raise InputError(cause)


def _warnings(
    first: _FirstRound, res: Resection, scene: Scene, pose0: Pose, approx_crs: Any = None
) -> list[str]:
    """What the solve assumed: a retried first round (and how far off the approximate pose
    ``pose0`` was; a heading flipped in a south-orientated ``approx_crs`` says that it counts
    from grid south there), DEM heights converted from feet, or read as metres under a band
    unit that names no length georeg knows."""
    out = []
    if first.prior == _INVERTED:
        out.append(
            "nothing matched with the photo as it is; solved with its tones inverted (a film "
            "negative, or a band whose contrast runs against the reference's?): invert the "
            "photo for an orthophoto of it (ImageMagick: magick PHOTO -negate OUT)"
        )
    elif first.prior != "as given":
        d = float(np.hypot(*(res.pose.center[:2] - pose0.center[:2])))
        dh, dp, dr = (
            abs((a - b + 180.0) % 360.0 - 180.0)
            for a, b in zip(res.pose.heading_pitch_roll(), pose0.heading_pitch_roll(), strict=True)
        )
        why = ""
        if first.prior.startswith("with the heading flipped") and _south_orientated(approx_crs):
            why = (
                f" ({approx_crs.name} is south-orientated: a heading in it counts from grid "
                "south, clockwise, docs/conventions.md)"
            )
        dz = float(res.pose.center[2] - pose0.center[2])
        z_off = ""
        if first.prior.startswith(_HEIGHT_RETRY):
            z_off = f", its z {abs(dz):.0f} m too {'low' if dz > 0 else 'high'}"
        if max(dp, dr) >= TILT_NOTED_DEG:
            # A prior's tilt far off (an oblique camera given as nadir) solves by a retry too,
            # which would otherwise be put down to the position or heading alone.
            z_off += f", its pitch {dp:.0f} deg and roll {dr:.0f} deg off"
        out.append(
            f"nothing matched with the approximate pose as given; solved {first.prior}: the "
            f"approximate pose is {d:.0f} m and {dh:.0f} deg (heading) off{z_off}; check it{why}"
        )
    from ..geo.scene import dem_unit_note

    note = dem_unit_note(scene.dem_path, scene.dem_unit)
    flat = _constant_dem(scene)
    return out + [n for n in (note, flat) if n is not None]


#: The share of a diagnosis round's landmarks its consensus must hold to name a cause (heights
#: or z in feet): the sample's DEM in feet gave 81 of 150 and 93 of 136 matched; a photo too
#: blurred to match at all gave a consensus of 11 of 146 with the heights read as feet, and
#: was told its DEM was in feet.
DIAGNOSIS_MIN_SHARE = 0.2


def _convincing(r: _FirstRound) -> bool:
    """Whether a diagnosis round's pose is backed by a consensus a cause can be named on:
    at least :data:`DIAGNOSIS_MIN_SHARE` of its landmarks and twice the six-member rule."""
    n = r.res.n_inliers
    return n >= max(2 * MIN_CONSENSUS, DIAGNOSIS_MIN_SHARE * len(r.matches))


def _constant_dem(scene: Scene) -> str | None:
    """A warning when every height of the DEM under the photo is the same number: a
    placeholder or a fill, not terrain (real elevation models vary by centimetres to metres
    even over a lake). Solved over relief it does not hold, such a DEM gave a z 210 m off
    with a std of 1.2 m and no other sign than a small consensus."""
    z = scene.dem.z
    z = z[np.isfinite(z)]
    if z.size < 4 or float(z.max()) != float(z.min()):
        return None
    return (
        f"{scene.dem_path}: every height under the photo is {float(z[0]):g} m (a constant DEM: "
        "a placeholder, a fill?); the pose and its std hold only if the ground there is that "
        "flat: give a DEM of the terrain"
    )


#: Combined sigmas (the prior's and the solution's) beyond which a solved pose is said to
#: disagree with its approximate pose: 5 sigma is about 1 in 1.7 million for a Gaussian error,
#: so an honest GNSS/INS prior is not flagged, while a reference that is no orthophoto is (a
#: raw NGI frame with its nominal geotransform as --ortho gave a pose with z 440 m = 6 sigma
#: and x 1.5 km = 9 sigma from the exact prior, a small consensus and status ok).
_PRIOR_SIGMAS = 5.0


def _far_from_prior(
    pose0: Pose,
    pose: Pose,
    approx: ApproxPose,
    std: dict[str, float],
    above_ground_m: float | None = None,
    focal_px: float | None = None,
) -> str | None:
    """A warning when the solved ``pose`` lies more than :data:`_PRIOR_SIGMAS` combined
    sigmas from the approximate pose ``pose0`` (both in the working frame) on some axis,
    naming the worst; None otherwise. Either is then wrong, and the result cannot say which.
    When the worst is z and the prior's height above the ground ``above_ground_m`` is known,
    the camera's focal length (``focal_px``) is named too: a focal length s times too long
    puts the solved camera s times as high above the ground."""
    d = pose.center - pose0.center
    dh = [
        (a - b + 180.0) % 360.0 - 180.0
        for a, b in zip(pose.heading_pitch_roll(), pose0.heading_pitch_roll(), strict=True)
    ]
    axes = [
        ("x", float(d[0]), approx.sigma_xy_m, "m"),
        ("y", float(d[1]), approx.sigma_xy_m, "m"),
        ("z", float(d[2]), approx.sigma_z_m, "m"),
        *(
            (k, dh[i], approx.sigma_angle_deg, "deg")
            for i, k in enumerate(("heading", "pitch", "roll"))
        ),
    ]
    worst = max(axes, key=lambda a: abs(a[1]) / math.hypot(a[2], std.get(a[0], 0.0)))
    name, off, sigma, unit = worst
    n = abs(off) / math.hypot(sigma, std.get(name, 0.0))
    if not n > _PRIOR_SIGMAS:
        return None
    focal = ""
    h = above_ground_m
    if name == "z" and h is not None and math.isfinite(h) and h > 0 and h + off > 0:
        ratio = (h + off) / h
        focal = (
            f", the camera's focal length (the solved height above the ground is {ratio:.3g} "
            f"times the prior's, as a focal length {ratio:.3g} times the true one gives"
            + (f": focal_px {focal_px:.6g} for {focal_px / ratio:.6g}?" if focal_px else "")
            + ")"
        )
    return (
        f"the solved pose is {n:.1f} sigma from the approximate pose in {name} ({off:+.4g} "
        f"{unit}; sigma {sigma:g} {unit} prior, {std.get(name, 0.0):.3g} {unit} solution): one "
        "of them is wrong. Check the reference (an --ortho that is not an orthophoto, e.g. a "
        "frame photo with a nominal geotransform), the prior (another photo's, heights in "
        f"another datum){focal} and its sigmas before using the pose"
    )


def _south_orientated(crs: Any) -> bool:
    """Whether a CRS's second horizontal axis points south (the EPSG Lo systems: westing,
    southing), where georeg's heading counts from grid south; False for None."""
    if crs is None:
        return False
    from ..geo.crs import horizontal_crs

    axes = horizontal_crs(crs).axis_info
    return len(axes) >= 2 and str(axes[1].direction).lower() == "south"


def _search_region(
    pose: Pose, camera: Camera, scene: Scene, inset_px: float = 0.0
) -> NDArray[np.float64] | None:
    """Where to look for landmarks (working frame): the footprint of the photo's border rays
    (``inset_px`` inside the border) on the DEM. Where rays miss the DEM -- a camera whose
    view reaches past the reference, or covers all of it from high up -- they are taken to
    the plane of the window's median height (rays flatter than 10 degrees below the horizon
    are left out), and the polygon is clipped to the reference window: what overlaps. None
    when nothing does."""
    uv = image_border(camera, n=9, inset_px=inset_px)
    P, ok = ground_points(pose, camera, scene.dem, uv)
    if ok.all():
        return P[:, :2]
    d = pixel_rays(pose, camera, uv)
    steep = d[:, 2] < -math.sin(math.radians(10.0))
    t = (float(np.nanmedian(scene.dem.z)) - pose.center[2]) / np.where(steep, d[:, 2], -1.0)
    keep = ok | (steep & (t > 0))
    pts = np.where(ok[:, None], P[:, :2], pose.center[:2] + t[:, None] * d[:, :2])[keep]
    return _clip_to_box(pts, scene.bounds)


def _on_median_plane(pose: Pose, d: NDArray[np.float64], scene: Scene) -> NDArray[np.float64]:
    """(n, 2) map positions where the downward rays ``d`` (n, 3) from the camera cut the
    plane of the DEM window's median height (not the DEM, whose holes or coarseness the
    callers are judging)."""
    t = (float(np.nanmedian(scene.dem.z)) - pose.center[2]) / d[:, 2]
    return np.asarray(pose.center[:2] + t[:, None] * d[:, :2], dtype=np.float64)


def _dem_cells_across(pose: Pose, camera: Camera, scene: Scene) -> tuple[float, float]:
    """(DEM cells, metres per cell) along the shorter of the photo's middle row and middle
    column, taken to the plane of the DEM window's median height; NaN when a ray of either
    misses that plane (an oblique's horizon)."""
    assert camera.size is not None
    w, h = camera.size
    ends = [(0.0, 0.5 * (h - 1)), (w - 1.0, 0.5 * (h - 1)), (0.5 * (w - 1), 0.0)]
    ends.append((0.5 * (w - 1), h - 1.0))
    d = pixel_rays(pose, camera, np.array(ends))
    if not np.all(d[:, 2] < 0):
        return math.nan, math.nan
    xy = _on_median_plane(pose, d, scene)
    rows, cols = scene.dem.gridmap(xy[:, 0], xy[:, 1])
    rc = np.column_stack([rows, cols])
    cells = [float(np.linalg.norm(rc[1] - rc[0])), float(np.linalg.norm(rc[3] - rc[2]))]
    metres = [float(np.linalg.norm(xy[1] - xy[0])), float(np.linalg.norm(xy[3] - xy[2]))]
    k = int(np.argmin(cells))
    return cells[k], metres[k] / max(cells[k], 1e-9)


def _footprint_cover(pose: Pose, camera: Camera, scene: Scene) -> tuple[float, float]:
    """Shares (0-1) of the photo's footprint where the DEM has a height and where the ortho
    has a valid pixel: a grid of the photo's pixels taken to the plane of the window's median
    height (not to the DEM, whose holes are in question). Points off the windows count as
    not covered; rays flatter than 5 degrees below the horizon are left out."""
    assert camera.size is not None
    w, h = camera.size
    u, v = np.meshgrid(np.linspace(0.0, w - 1.0, 16), np.linspace(0.0, h - 1.0, 12))
    d = pixel_rays(pose, camera, np.column_stack([u.ravel(), v.ravel()]))
    d = d[d[:, 2] < -math.sin(math.radians(5.0))]
    if len(d) == 0:
        return 1.0, 1.0  # nothing to tell
    xy = _on_median_plane(pose, d, scene)
    dem_ok = scene.heights(xy[:, 0], xy[:, 1])[1]
    ortho_ok = scene.ortho.sample(xy[:, 0], xy[:, 1])[1]
    return float(np.mean(dem_ok)), float(np.mean(ortho_ok))


def _clip_to_box(
    poly: NDArray[np.float64], box: tuple[float, float, float, float]
) -> NDArray[np.float64] | None:
    """The part of polygon ``poly`` (k, 2) inside ``box`` (left, bottom, right, top)
    (Sutherland-Hodgman); None when less than a triangle of positive area is left."""
    pts = [np.asarray(p, dtype=float) for p in poly]
    for axis, bound, sign in (
        (0, box[0], 1.0),
        (0, box[2], -1.0),
        (1, box[1], 1.0),
        (1, box[3], -1.0),
    ):
        out = []
        for i, cur in enumerate(pts):
            prev = pts[i - 1]
            c_in = sign * (cur[axis] - bound) >= 0.0
            p_in = sign * (prev[axis] - bound) >= 0.0
            if c_in != p_in:
                f = (bound - prev[axis]) / (cur[axis] - prev[axis])
                out.append(prev + f * (cur - prev))
            if c_in:
                out.append(cur)
        pts = out
        if not pts:
            return None
    a = np.array(pts)
    area = 0.5 * abs(
        float(np.dot(a[:, 0], np.roll(a[:, 1], -1)) - np.dot(a[:, 1], np.roll(a[:, 0], -1)))
    )
    return a if len(a) >= 3 and area > 0.0 else None
