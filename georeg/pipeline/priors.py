"""The approximate poses a first round is tried from: the user's, then wider priors, other
headings and heights when nothing matched (:func:`_priors`)."""

from __future__ import annotations

import math
from dataclasses import replace

from .. import diagnose
from ..approx import ApproxPose
from ..rotation import hpr_from_opk

#: An approximate optical axis less than this far below the horizon (degrees) is named as the
#: cause of a footprint that misses the rasters: its ground is tens of kilometres away.
NEAR_HORIZON_DEG = diagnose.NEAR_HORIZON_DEG


#: Factor by which a retry widens the prior's sigma_xy_m when the first round found nothing.
WIDER_PRIOR = 5.0


#: Factor between the heights above the terrain that the height retries try, within the
#: prior's 3 sigma: matching follows a scale about ``diagnose.SCALE_TOLERANCE`` (20 %) off,
#: so steps of 1.3 leave at most 14 % uncovered.
HEIGHT_STEP = 1.3


_HEIGHT_RETRY = "with the height above the ground "


#: Heading steps (degrees) of the retries that turn the prior's heading within its own 3
#: sigma. Templates rendered at the prior correlate with a photo turned by up to about 12
#: degrees from it (NGI frames against a mosaic of the others: 8 of 8 solved with the heading
#: 8 and 12 degrees off, 2 of 8 with 16), so steps of 20 leave at most 10 uncovered.
HEADING_STEP_DEG = 20.0


#: A prior tilted at least this much (pitch or roll, degrees) also gets the retries of the
#: other conventions of a tilt: its pitch's or roll's sign reversed (a pitch counted positive
#: toward the back, a roll toward the left), pitch and roll swapped (the axes of another body
#: frame), and its angles read as omega, phi, kappa. The sample's 30 deg oblique failed with
#: each of these mistakes in its prior ("no part of the photo matched the reference").
TILT_RETRY_DEG = 10.0


def _priors(
    approx: ApproxPose, above_ground_m: float | None = None
) -> list[tuple[ApproxPose, str]]:
    """The approximate pose as given, then what a first round that finds nothing retries:
    the heading turned by :data:`HEADING_STEP_DEG` steps up to its 3 sigma (a turn the
    templates, rendered at one heading, would not follow), the camera's height above the
    ground (``above_ground_m`` at the prior) scaled by :data:`HEIGHT_STEP` steps within 3
    ``sigma_z_m`` (a scale they would not follow), the position's sigma widened by
    :data:`WIDER_PRIOR`, then the heading flipped by 180 degrees (a flight line flown the
    other way), then the heading's sense reversed (-heading), then quarter turns of it
    (:func:`_quarter_turn_retries`), then for a tilted prior the other conventions of its
    tilt (:func:`_tilt_retries`); with a description of each. A
    global search's candidate (``pose_cov`` given) gets no heading, height or tilt retries."""
    # A full covariance (an image-anchored prior) belongs to the pose as given: the retries
    # fall back to the sigmas.
    wide = replace(approx, sigma_xy_m=WIDER_PRIOR * approx.sigma_xy_m, pose_cov=None)
    flipped = replace(approx, heading=(approx.heading + 180.0) % 360.0, pose_cov=None)
    out = [(approx, "as given")]
    if approx.pose_cov is None:
        # A global search's candidate (an image-anchored prior, the only kind with a full
        # covariance) comes from its own grid of headings and heights.
        out += _heading_retries(approx) + _height_retries(approx, above_ground_m)
    out += [
        (wide, f"with sigma_xy_m widened to {wide.sigma_xy_m:g}"),
        (flipped, f"with the heading flipped to {flipped.heading:g}"),
    ]
    # A kappa (about -heading for a near-vertical photo) or a yaw counted counter-clockwise
    # given as the heading: the heading's sense reversed, unless that is (nearly) the
    # heading as given or flipped, which were tried.
    reversed_ = replace(approx, heading=(-approx.heading) % 360.0, pose_cov=None)
    near = 3.0 * approx.sigma_angle_deg
    if all(_angle_apart(reversed_.heading, a.heading) > near for a in (approx, flipped)):
        out.append(
            (
                reversed_,
                f"with the heading's sense reversed to {reversed_.heading:g} (a kappa or a "
                "counter-clockwise yaw given as heading?)",
            )
        )
    if approx.pose_cov is None:
        out += _quarter_turn_retries(approx, [a.heading for a, _ in out])
        out += _tilt_retries(approx)
    return out


def _quarter_turn_retries(approx: ApproxPose, tried: list[float]) -> list[tuple[ApproxPose, str]]:
    """The prior with its heading turned by +-90 degrees (a camera mounted across the flight
    line, its image's top to one side, given the aircraft's heading) and as 90 - heading (an
    angle counted counter-clockwise from east, a script's atan2), each unless within 3
    ``sigma_angle_deg`` of a heading in ``tried``."""
    h = approx.heading
    near = 3.0 * approx.sigma_angle_deg
    out: list[tuple[ApproxPose, str]] = []
    for heading, why in (
        (
            (h + 90.0) % 360.0,
            "turned by +90 deg to {:g} (a camera mounted across the flight line?)",
        ),
        (
            (h - 90.0) % 360.0,
            "turned by -90 deg to {:g} (a camera mounted across the flight line?)",
        ),
        (
            (90.0 - h) % 360.0,
            "as 90 - heading, {:g} (an angle counted counter-clockwise from east?)",
        ),
    ):
        if all(_angle_apart(heading, t) > near for t in tried + [a.heading for a, _ in out]):
            a = replace(approx, heading=heading, pose_cov=None)
            out.append((a, "with the heading " + why.format(heading)))
    return out


def _tilt_retries(approx: ApproxPose) -> list[tuple[ApproxPose, str]]:
    """For a prior tilted by :data:`TILT_RETRY_DEG` or more: the prior with its pitch's sign
    reversed, its roll's, and pitch and roll swapped, then with its three angles read as
    omega, phi, kappa (in that order, and with kappa and omega swapped), each only when it
    moves the attitude by more than 3 ``sigma_angle_deg``."""
    h, p, r = approx.heading, approx.pitch, approx.roll
    if max(abs(p), abs(r)) < TILT_RETRY_DEG:
        return []
    near = 3.0 * approx.sigma_angle_deg
    out = []
    for pitch, roll, how in (
        (-p, r, f"with the pitch's sign reversed to {-p:g} (a pitch counted the other way?)"),
        (p, -r, f"with the roll's sign reversed to {-r:g} (a roll counted the other way?)"),
        (r, p, f"with pitch and roll swapped to {r:g}, {p:g} (another body frame's axes?)"),
    ):
        if max(abs(pitch - p), abs(roll - r)) > near:
            out.append((replace(approx, pitch=pitch, roll=roll, pose_cov=None), how))
    # Omega, phi, kappa given as heading, pitch, roll: in that order, or kappa as the heading
    # and omega as the roll.
    for opk, how in (
        ((h, p, r), "read as omega, phi, kappa"),
        ((r, p, h), "read as kappa, phi, omega"),
    ):
        hpr = hpr_from_opk(*opk)
        if max(_angle_apart(a, b) for a, b in zip(hpr, (h, p, r), strict=True)) > near:
            a = replace(approx, heading=hpr[0] % 360.0, pitch=hpr[1], roll=hpr[2], pose_cov=None)
            out.append((a, f"with the heading, pitch and roll {how} (an omega, phi, kappa?)"))
    return out


def _heading_retries(approx: ApproxPose) -> list[tuple[ApproxPose, str]]:
    """The prior with its heading turned by +- :data:`HEADING_STEP_DEG`, +- twice that, ...,
    up to 3 ``sigma_angle_deg`` (short of 180, the flipped retry's)."""
    reach = min(3.0 * approx.sigma_angle_deg, 180.0)
    out = []
    k = 1
    while k * HEADING_STEP_DEG <= reach and k * HEADING_STEP_DEG < 180.0:
        for turn in (k * HEADING_STEP_DEG, -k * HEADING_STEP_DEG):
            a = replace(approx, heading=(approx.heading + turn) % 360.0, pose_cov=None)
            out.append((a, f"with the heading turned by {turn:+g} deg to {a.heading:g}"))
        k += 1
    return out


def _height_retries(
    approx: ApproxPose, above_ground_m: float | None
) -> list[tuple[ApproxPose, str]]:
    """The prior with its height above the ground ``h`` scaled by :data:`HEIGHT_STEP`
    (1.3, 1.69, ... times, and as many times less, alternately) within ``h +- 3 sigma_z_m``,
    no lower than a tenth of ``h``; none when ``h`` is unknown or not positive, or when that
    range stays within the scale matching follows."""
    h = above_ground_m
    if h is None or not (math.isfinite(h) and h > 0):
        return []
    lo = max(h - 3.0 * approx.sigma_z_m, 0.1 * h)
    hi = h + 3.0 * approx.sigma_z_m
    out = []
    k = 1
    while True:
        tries = [f for f in (HEIGHT_STEP**k, HEIGHT_STEP**-k) if lo <= f * h <= hi]
        if not tries:
            break
        for f in tries:
            a = replace(approx, z=approx.z + (f - 1.0) * h, pose_cov=None)
            out.append((a, f"{_HEIGHT_RETRY}{f * h:.0f} m (z {a.z:.6g})"))
        k += 1
    return out


def _angle_apart(a: float, b: float) -> float:
    """How far apart two headings are, degrees in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)
