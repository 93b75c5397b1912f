"""``georeg resect``: RANSAC/LD on a list of correspondences (the paper's 6-tuples)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from .. import _jit
from ..errors import GeoregError, InputError, ResectionError
from . import (
    OutFile,
    camera_option,
    crs_option,
    handle_errors,
    writable_file,
)

# The resection (numba, scipy) is imported once the inputs are read: a bad file is reported
# without waiting for it.
if TYPE_CHECKING:
    from ..pnp.resect import Resection


def format_summary(res: Resection, ids: list[str]) -> str:
    """A readable summary of a resection (what the CLI prints)."""
    c = res.pose.center
    s = res.std
    h, p, r = res.pose.heading_pitch_roll()
    o, ph, k = res.pose.omega_phi_kappa()
    out = [
        f"camera centre   x = {c[0]:.3f} m  (sd {s['x']:.3f})",
        f"                y = {c[1]:.3f} m  (sd {s['y']:.3f})",
        f"                z = {c[2]:.3f} m  (sd {s['z']:.3f})",
        f"attitude  heading = {h:9.4f} deg (sd {s['heading']:.4f})",
        f"            pitch = {p:9.4f} deg (sd {s['pitch']:.4f})",
        f"             roll = {r:9.4f} deg (sd {s['roll']:.4f})",
        f"omega/phi/kappa   = {o:.4f}, {ph:.4f}, {k:.4f} deg",
        f"consensus         = {res.n_inliers} of {res.inliers.size} landmarks, "
        f"rmse {res.rmse_px:.3f} px, sigma0 {res.sigma0:.3f}",
        f"triples tried     = {res.trials}, camera positions considered {res.positions_considered}",
    ]
    outl = [i for i, ok in zip(ids, res.inliers, strict=True) if not ok]
    if outl:
        shown = ", ".join(outl[:20]) + (" ..." if len(outl) > 20 else "")
        out.append(f"gross errors      = {shown}")
    for a in res.alternatives:
        ac = a.pose.center
        out.append(
            f"AMBIGUITY: another pose explains {a.n_inliers} landmarks "
            f"(fit cost x{a.cost_ratio:.2f}) at ({ac[0]:.1f}, {ac[1]:.1f}, {ac[2]:.1f})"
        )
    return "\n".join(out)


@click.command("resect")
@click.argument("correspondences", type=click.Path(dir_okay=False, path_type=Path))
@camera_option()
@click.option(
    "--outlier-prob",
    type=click.FloatRange(0.0, 1.0, max_open=True),
    default=None,
    help="Probability 1-w that a correspondence is a gross error (default: estimated).",
)
@click.option(
    "--confidence",
    type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
    default=0.99,
    show_default=True,
    help="The paper's confidence number G (gates and trial count).",
)
@click.option(
    "--sigma",
    "sigma_px",
    type=float,
    default=1.0,
    show_default=True,
    help="Image error in pixels where the CSV has no sigma column.",
)
@click.option(
    "--min-consensus",
    type=click.IntRange(6),
    default=None,
    help="The paper's threshold t: stop once a consensus this large is found.",
)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Random seed.")
@click.option(
    "--out",
    "out_path",
    type=OutFile(json="the result"),
    default=None,
    callback=writable_file,
    help="Write the result JSON here.",
)
@click.option("--crs", default=None, help="CRS of the map coordinates (recorded in the JSON).")
@handle_errors
def resect_command(
    correspondences: Path,
    camera_path: Path,
    outlier_prob: float | None,
    confidence: float,
    sigma_px: float,
    min_consensus: int | None,
    seed: int,
    out_path: Path | None,
    crs: str | None,
) -> None:
    """Locate the camera from CORRESPONDENCES (CSV: id,X,Y,Z,x,y[,sigma_px])."""
    import warnings

    import numpy as np

    from .. import diagnose, formats
    from ..camera_formats import read_camera

    # Options first: a bad value must not cost a run, nor be found only when writing.
    if not (math.isfinite(sigma_px) and sigma_px > 0):
        raise InputError(f"--sigma must be a finite number > 0, got {sigma_px!r}")
    crs_option(crs, "--crs")
    corr = formats.read_correspondences(correspondences)
    camera = read_camera(camera_path)
    try:
        camera.check_over_points(corr.image)  # a camera without size: over the points' image
    except InputError as e:
        raise InputError(f"{camera_path}: {e}") from None
    _check_image_points(corr, camera, correspondences)
    sig = corr.sigma_px if corr.sigma_px is not None else np.full(len(corr.ids), sigma_px)
    # Not checked up front: resect() refuses degenerate point sets before it compiles
    # anything, and its first compile comes at once, announced then.
    _jit.announce_cold_cache(_jit.RESECTION_KERNELS, check=False)
    from ..pnp.resect import resect

    def run(world: Any) -> Any:
        return resect(
            world,
            corr.image,
            camera,
            sigma_px=sig,
            outlier_prob=outlier_prob,
            confidence=confidence,
            min_consensus=min_consensus,
            seed=seed,
        )

    try:
        res = run(corr.world)
    except InputError as e:
        # Too few, duplicate or degenerate correspondences: a property of the file.
        raise InputError(f"{correspondences}: {e}") from None
    except ResectionError as e:
        hint = _degrees_hint(corr.world) or _z_in_feet(corr.world, 0, run)
        if not hint:
            raise
        raise ResectionError(f"{correspondences}: {e}{hint}") from None
    if res.n_inliers < len(corr.ids):
        feet = _z_in_feet(corr.world, res.n_inliers, run)
        if feet:
            raise InputError(
                f"{correspondences}: {res.n_inliers} of {len(corr.ids)} landmarks fit one pose "
                f"(the rest called gross errors){feet}"
            )
    looks_up = diagnose.looking_up_from_below(
        res.pose.R, res.pose.center, corr.world[np.asarray(res.inliers, bool), 2]
    )
    if looks_up:
        warnings.warn(f"{correspondences}: {looks_up}", UserWarning, stacklevel=2)
    click.echo(format_summary(res, corr.ids))
    if out_path is not None:
        inputs = formats.command_inputs(click.get_current_context())
        formats.write_json(
            out_path,
            formats.resection_to_dict(res, corr.ids, crs=crs, command="resect", inputs=inputs),
        )
        click.echo(f"wrote {out_path}")


def _degrees_hint(world: Any) -> str:
    """For a resection that found no consensus: X, Y that look like longitude and latitude
    (all within +-180, +-90 and spanning less than a degree) beside Z in metres, or "". A
    pose needs X, Y, Z in one metric frame; in degrees the map points are a 100 000 times
    too close together and no triple agrees ("no significant consensus", nothing more)."""
    import numpy as np

    xy = np.asarray(world, float)[:, :2]
    if not (np.all(np.abs(xy[:, 0]) <= 180.0) and np.all(np.abs(xy[:, 1]) <= 90.0)):
        return ""
    span = np.ptp(xy, axis=0)
    if float(span.max()) >= 1.0:
        return ""
    return (
        f"; X, Y look like longitude and latitude in degrees (they span {span[0]:.4g} x "
        f"{span[1]:.4g}) beside Z in metres: give X, Y, Z in one metric frame (a projected "
        "CRS such as the UTM zone)"
    )


#: Landmarks more (at least, and as a share of all) that a consensus with Z read as feet
#: must have than the one with Z as given, for Z to be named as feet: valid heights in
#: metres lose landmarks when scaled by 0.3048 (gross errors stay gross errors), heights in
#: feet gain a sixth to a half of them (20 of 20 for 13 to 15 on the synthetic problems).
_FEET_MORE, _FEET_MORE_SHARE = 4, 0.15


def _z_in_feet(world: Any, n_inliers: int, run: Callable[[Any], Any]) -> str:
    """For a resection that left landmarks out (``n_inliers`` of them in its consensus, 0
    when it found none): Z in feet beside X, Y in metres, or "". Heights 3.28 times too far
    apart bend the terrain's relief, so that about half the landmarks fit no pose and are
    called gross errors (a flat terrain only shifts the camera's z, which nothing tells).
    ``run`` resects a copy of ``world`` with Z read as international feet; much the larger
    consensus names the unit."""
    import numpy as np

    from ..diagnose import FOOT_M

    w = np.array(world, float)
    w[:, 2] *= FOOT_M
    try:
        n_feet = int(run(w).n_inliers)
    except GeoregError:
        return ""
    if n_feet < n_inliers + max(_FEET_MORE, _FEET_MORE_SHARE * len(w)):
        return ""
    return (
        f"; with Z read as feet, {n_feet} of {len(w)} fit one pose: Z looks like feet (an "
        "altimeter's or a state plane's heights) beside X, Y in metres: give X, Y, Z in one "
        "metric frame (Z x 0.3048)"
    )


def _check_image_points(corr: Any, camera: Any, path: Path) -> None:
    """Image points outside the camera's image: most of them is a convention mistake (pixels
    from the image centre, y up, mm), refused; a few are gross errors, a warning."""
    import warnings

    from .. import diagnose

    if camera.size is None:
        return
    n, shown = diagnose.points_outside_image(corr.image, list(corr.ids), camera.size)
    if n == 0:
        return
    w, h = camera.size
    what = f"{n} of {len(corr.ids)} correspondences have x, y outside the {w} x {h} image"
    if 2 * n > len(corr.ids):
        raise InputError(
            f"{path}: {what} ({shown}): x, y are pixels from the centre of the top-left pixel, "
            "x right and y down; are they from the image centre, y up, in mm, or of another "
            "camera?"
        )
    warnings.warn(f"{path}: {what} ({shown}): gross errors?", UserWarning, stacklevel=2)
