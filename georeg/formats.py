"""File formats at the edges: correspondence CSV, camera and result JSON, flight outputs.

Schemas are documented in ``docs/formats.md``; RESULT.json (every command, one schema,
``RESULT_SCHEMA``) also as a JSON Schema in ``docs/result.schema.json``.

Every writer goes through :func:`atomic_write` so that nothing already written is lost or left
half-written when a run fails.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._atomic import atomic_path
from ._textfile import check_last_row_whole
from .errors import InputError

if TYPE_CHECKING:  # importing it loads numba and scipy: seconds a light command need not pay
    from .pnp.resect import Resection

__all__ = [
    "RESULT_SCHEMA",
    "COVARIANCE_ORDER",
    "COVARIANCE_UNITS",
    "Correspondences",
    "read_correspondences",
    "resection_to_dict",
    "georeg_result_to_dict",
    "failure_to_dict",
    "result_inputs",
    "command_inputs",
    "file_record",
    "json_ready",
    "georeg_version",
    "created_utc",
    "atomic_write",
    "write_json",
    "eo_record",
    "write_eo_csv",
    "write_orthority_csv",
    "prj_path",
    "footprints_geojson",
]


@dataclass(frozen=True)
class Correspondences:
    """The paper's list of 6-tuples: landmark map coordinates, image position, expected error."""

    ids: list[str]
    world: NDArray[np.float64]  # (n, 3) metres
    image: NDArray[np.float64]  # (n, 2) pixels
    sigma_px: NDArray[np.float64] | None  # (n,) or None when the file has no sigma column


_REQUIRED = ("id", "x", "y", "z", "u", "v")
_ALIASES = {"X": "x", "Y": "y", "Z": "z", "x_px": "u", "y_px": "v", "col": "u", "row": "v"}


def read_correspondences(path: str | Path) -> Correspondences:
    """Read a correspondence CSV ``id,X,Y,Z,x,y[,sigma_px]`` with a header line.

    Upper-case X, Y, Z are map coordinates (metres), lower-case x, y image pixels; the header
    may also name the image columns ``u, v``. Fields are separated by commas, semicolons or
    tabs, as the header line is (:func:`_delimiter`: a spreadsheet's export in a locale with a
    decimal comma uses semicolons). Errors name the file, line and field.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise InputError(f"{p}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text CSV file") from None
    delimiter = _delimiter(text)
    rows = _csv_records(p, text, delimiter)
    if not rows:
        raise InputError(f"{p}: empty file")
    header_line, header_row = rows[0]
    header = [h.strip() for h in header_row]
    cols = _map_header(header, p, header_line, delimiter)
    has_sigma = "sigma_px" in cols
    keys = ("x", "y", "z", "u", "v") + (("sigma_px",) if has_sigma else ())
    data = rows[1:]
    if not data:
        raise InputError(f"{p}: no correspondences after the header")
    check_last_row_whole(p, text, data)
    # Linear in the rows: a column-wise pass for the common, valid file; the row-wise pass
    # below (also linear) finds the first bad line in file order when this one sees a problem.
    fast = _correspondence_columns(data, len(header), cols, keys)
    if fast is None:
        fast = _correspondence_rows(p, data, header, cols, keys)
    ids, a = fast
    sig = a[:, 5].copy() if has_sigma else None
    return Correspondences(ids, a[:, :3].copy(), a[:, 3:5].copy(), sig)


def _correspondence_columns(
    data: list[tuple[int, list[str]]], n_fields: int, cols: Mapping[str, int], keys: tuple[str, ...]
) -> tuple[list[str], NDArray[np.float64]] | None:
    """Ids and the (n, len(keys)) values of valid rows, or None when any row has a problem
    (a wrong field count, an empty or duplicate id, a value that is not a finite number, a
    sigma <= 0): then :func:`_correspondence_rows` names it."""
    if any(len(row) != n_fields for _, row in data):
        return None
    i_id = cols["id"]
    ids = [row[i_id].strip() for _, row in data]
    if not all(ids) or len(set(ids)) != len(ids):
        return None
    a = np.empty((len(data), len(keys)))
    for j, key in enumerate(keys):
        i = cols[key]
        try:
            a[:, j] = list(map(float, [row[i] for _, row in data]))
        except ValueError:
            return None
    if not np.isfinite(a).all() or (len(keys) == 6 and not (a[:, 5] > 0).all()):
        return None
    return ids, a


def _correspondence_rows(
    p: Path,
    data: list[tuple[int, list[str]]],
    header: list[str],
    cols: Mapping[str, int],
    keys: tuple[str, ...],
) -> tuple[list[str], NDArray[np.float64]]:
    """Row by row, in file order: the first problem is an error naming its line and field."""
    ids: list[str] = []
    first_line: dict[str, int] = {}  # id -> its line: the duplicate check is O(1) per row
    vals: list[list[float]] = []
    for lineno, row in data:
        if len(row) != len(header):
            raise InputError(f"{p}, line {lineno}: expected {len(header)} fields, got {len(row)}")
        rec: list[float] = []
        for key in keys:
            raw = row[cols[key]].strip()
            try:
                v = float(raw)
            except ValueError:
                hint = " (a decimal comma? write a point)" if "," in raw else ""
                raise InputError(
                    f"{p}, line {lineno}, field '{header[cols[key]]}': not a number: {raw!r}" + hint
                ) from None
            if not math.isfinite(v):
                raise InputError(
                    f"{p}, line {lineno}, field '{header[cols[key]]}': not finite: {raw!r}"
                )
            if key == "sigma_px" and v <= 0:
                raise InputError(
                    f"{p}, line {lineno}, field '{header[cols[key]]}': must be > 0, got {raw}"
                )
            rec.append(v)
        ident = row[cols["id"]].strip()
        if not ident:
            raise InputError(f"{p}, line {lineno}, field 'id': empty")
        if ident in first_line:
            raise InputError(
                f"{p}, line {lineno}, field 'id': duplicate id {ident!r} "
                f"(also line {first_line[ident]})"
            )
        first_line[ident] = lineno
        ids.append(ident)
        vals.append(rec)
    return ids, np.asarray(vals, dtype=float).reshape(len(vals), len(keys))


#: Field separators of a correspondence CSV, in the order they are looked for in its header.
_DELIMITERS = (",", ";", "\t")


def _delimiter(text: str) -> str:
    """The field separator of a CSV table with a header line: the first of comma, semicolon
    and tab found in its first non-blank line (the header names no field with one of them),
    else a comma. The header decides, not a guess over the data (``csv.Sniffer``), whose
    quoted ids and decimal commas could mislead it."""
    first = next((ln for ln in text.splitlines() if ln.strip()), "")
    return next((d for d in _DELIMITERS if d in first), ",")


def _csv_records(p: Path, text: str, delimiter: str = ",") -> list[tuple[int, list[str]]]:
    """The non-blank CSV records of ``text`` with the line each starts on (1-based).

    One pass (linear in the size of the file); a record the ``csv`` module cannot read (e.g. a
    field beyond its 128 KiB limit) is an :class:`InputError` naming the line.
    """
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    out: list[tuple[int, list[str]]] = []
    start = 1
    try:
        for row in reader:
            # Blank and whitespace-only lines are skipped (one comma makes a record).
            if len(row) > 1 or (row and row[0].strip()):
                out.append((start, row))
            start = reader.line_num + 1
    except csv.Error as e:
        raise InputError(f"{p}, line {start}: not readable as CSV ({e})") from None
    return out


def _map_header(header: list[str], p: Path, line: int = 1, delimiter: str = ",") -> dict[str, int]:
    cols: dict[str, int] = {}
    for i, h in enumerate(header):
        key = _ALIASES.get(h, h)
        # The paper's own names: upper-case X, Y, Z for the map and lower-case x, y for pixels.
        if h == "x" and "X" in header:
            key = "u"
        elif h == "y" and "Y" in header:
            key = "v"
        elif h.lower() in ("sigma", "sigma_px", "std_px"):
            key = "sigma_px"
        if key in cols:
            # Two columns for one field: which one is meant cannot be guessed.
            raise InputError(
                f"{p}, line {line}: columns {cols[key] + 1} ({header[cols[key]]!r}) and {i + 1} "
                f"({h!r}) both give '{key}'"
            )
        cols[key] = i
    missing = [k for k in _REQUIRED if k not in cols]
    if missing and len(header) == 1:
        raise InputError(
            f"{p}, line {line}: header must name id,X,Y,Z,x,y[,sigma_px], separated by commas, "
            f"semicolons or tabs; found one field {header[0][:60]!r} (another separator?)"
        )
    if missing:
        # Named as the header names them: map X, Y, Z and image x, y (or u, v).
        names = {"x": "X", "y": "Y", "z": "Z", "u": "x (or u)", "v": "y (or v)"}
        sep = {",": "", ";": " (separated by semicolons)", "\t": " (separated by tabs)"}
        raise InputError(
            f"{p}, line {line}: header must name id,X,Y,Z,x,y[,sigma_px]; missing "
            f"{', '.join(names.get(k, k) for k in missing)}{sep.get(delimiter, '')}"
        )
    return cols


# -- RESULT.json: one schema for every command -------------------------------------------------

#: Version tag of the RESULT.json schema (``docs/result.schema.json``).
RESULT_SCHEMA = "georeg-result/2"
#: Order of the pose parameters in ``covariance`` (and the keys of ``std``).
COVARIANCE_ORDER = ("x", "y", "z", "heading", "pitch", "roll")
#: Units of those parameters; entry (i, j) of the covariance has unit ``u_i * u_j``.
COVARIANCE_UNITS = ("m", "m", "m", "deg", "deg", "deg")
#: Click parameters that do not change a result (they are not recorded in ``inputs``).
NOT_RESULT_OPTIONS = frozenset({"out_path", "out_dir", "quiet"})


def georeg_version() -> str:
    """The installed georeg's version (package metadata, else ``georeg.__version__``).

    Returns
    -------
    str
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("georeg")
    except PackageNotFoundError:
        from . import __version__

        return __version__


def created_utc() -> str:
    """The time a result is written, ISO 8601 UTC to the second (``2024-05-01T12:00:00Z``).

    ``SOURCE_DATE_EPOCH`` (seconds since 1970, https://reproducible-builds.org), when set,
    replaces the clock so that two runs on the same inputs write byte-identical files.

    Returns
    -------
    str

    Raises
    ------
    InputError
        ``SOURCE_DATE_EPOCH`` is set but is not a whole number of seconds in range.
    """
    raw = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if raw:
        try:
            seconds = int(raw)
            if seconds < 0:
                raise ValueError(raw)
            t = datetime.fromtimestamp(seconds, tz=UTC)
        except (ValueError, OverflowError, OSError):
            raise InputError(
                f"SOURCE_DATE_EPOCH must be a whole number of seconds since 1970, got {raw!r}"
            ) from None
    else:
        t = datetime.now(UTC).replace(microsecond=0)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def file_record(path: str | Path) -> dict[str, Any]:
    """Path (as given), size in bytes and SHA-256 of an input file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        ``{"path", "size", "sha256"}``; size and hash are None when the file cannot be read
        (any more) when the result is written.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            digest = hashlib.file_digest(fh, "sha256").hexdigest()
            size = os.fstat(fh.fileno()).st_size
    except OSError:
        return {"path": str(p), "size": None, "sha256": None}
    return {"path": str(p), "size": int(size), "sha256": digest}


def json_ready(v: Any) -> Any:
    """A JSON-ready copy of an option value (paths and CRSs as text, tuples as lists)."""
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [json_ready(x) for x in v]
    if v is None or isinstance(v, bool | int | float | str):
        return v
    if hasattr(v, "to_wkt"):
        return str(v.to_wkt())
    return str(v)


def result_inputs(
    files: Mapping[str, str | Path | None], options: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The ``inputs`` block of a RESULT.json.

    Parameters
    ----------
    files : mapping
        Role (``photo``, ``ortho``, ``dem``, ``camera``, ``approx``, ``landmarks``,
        ``correspondences``) -> path; None entries are left out. Each is recorded by
        :func:`file_record` (hashed now).
    options : mapping, optional
        The settings that affect the result (seed, sigmas, CRS ...), recorded as given.

    Returns
    -------
    dict
        ``{"files": {role: {"path", "size", "sha256"}}, "options": {...}}``.
    """
    return {
        "files": {k: file_record(v) for k, v in files.items() if v is not None},
        "options": {k: json_ready(v) for k, v in (options or {}).items()},
    }


def command_inputs(
    ctx: Any, exclude: frozenset[str] = NOT_RESULT_OPTIONS, **more: Any
) -> dict[str, Any]:
    """The ``inputs`` block of a click command's result, from its context.

    Every parameter of type :class:`click.Path` is an input file (its role is the parameter
    name without a ``_path`` suffix); every other parameter is an option. Reading the
    parameters from the context keeps the record complete when options are added.

    Parameters
    ----------
    ctx : click.Context
        The running command's context (``click.get_current_context()``).
    exclude : frozenset of str
        Parameter names that do not affect the result.
    **more
        Extra options to record (settings the command fixes itself).

    Returns
    -------
    dict
        As :func:`result_inputs`.
    """
    import click

    files: dict[str, str | Path | None] = {}
    options: dict[str, Any] = {}
    for p in ctx.command.params:
        name = p.name
        if name is None or name in exclude or name not in ctx.params:
            continue
        value = ctx.params[name]
        if isinstance(p.type, click.Path):
            files[name.removesuffix("_path")] = value
        else:
            options[name] = value
    options.update(more)
    return result_inputs(files, options)


def _header(command: str, status: str, inputs: dict[str, Any] | None) -> dict[str, Any]:
    return {
        "schema": RESULT_SCHEMA,
        "georeg_version": georeg_version(),
        "created_utc": created_utc(),
        "command": command,
        "status": status,
        "inputs": inputs if inputs is not None else {"files": {}, "options": {}},
    }


def failure_to_dict(error: str, *, command: str, inputs: dict[str, Any] | None) -> dict[str, Any]:
    """The RESULT.json of a photo that could not be georegistered (batch runs write one per
    failed photo; the command-line commands write nothing on failure).

    Parameters
    ----------
    error : str
        Why (the one-line error message).
    command : str
        ``"flight"`` (or another batch driver).
    inputs : dict or None
        As :func:`result_inputs`.

    Returns
    -------
    dict
    """
    return {**_header(command, "failed", inputs), "error": error}


# -- rounding ------------------------------------------------------------------------------------

# A rounded value is within half a quantum of the exact one. With quanta no larger than
# 1/2000 of the smallest standard deviation (the square root of the smallest eigenvalue of the
# position or of the attitude block of the covariance), reading a RESULT.json back moves the
# centre by at most sqrt(3)/4000 and the attitude by at most 3/4000 (three angles, or the nine
# rotation entries) of that smallest std: below 1e-3 std in every direction.
_QUANTUM_PER_STD = 1.0 / 2000.0
_MIN_DECIMALS_M = 3  # never coarser than a millimetre
_MIN_DECIMALS_DEG = 5  # never coarser than 1e-5 degree (0.2 mm at 1 km)
_MIN_DECIMALS_ROT = 7  # rotation-matrix entries (radian-like)
_PX_DECIMALS = 4  # image positions and residuals: 1e-4 pixel
_STD_DIGITS = 4  # significant digits of standard deviations


@dataclass(frozen=True)
class _Digits:
    """Decimals to keep (None = full precision) for one pose and its covariance."""

    xy: int | None = None
    z: int | None = None
    angle: int | None = None
    rotation: int | None = None
    enabled: bool = True


def _decimals(scale: float, floor: int) -> int | None:
    if not (math.isfinite(scale) and scale > 0):
        return None
    return max(floor, math.ceil(math.log10(1.0 / (scale * _QUANTUM_PER_STD)) - 1e-9))


def _metres_per_unit(crs: Any) -> float:
    """Largest metres per horizontal coordinate unit of ``crs`` (1 for none)."""
    if crs is None:
        return 1.0
    from .geo.crs import horizontal_crs

    try:
        h = horizontal_crs(crs)
        f = float(h.axis_info[0].unit_conversion_factor)
    except (InputError, IndexError, AttributeError):
        return 1.0
    if not (math.isfinite(f) and f > 0):
        return 1.0
    # Angular units convert to radians: one radian along a meridian is an Earth radius.
    return f * 6_378_137.0 if h.is_geographic else f


def _mm_decimals(crs: Any) -> int:
    """Decimals of a horizontal coordinate in ``crs`` units that resolve a millimetre."""
    return math.ceil(math.log10(10**_MIN_DECIMALS_M * _metres_per_unit(crs)) - 1e-9)


def _digits(cov: Any, crs: Any, enabled: bool = True) -> _Digits:
    """Decimals justified by a (6, 6) covariance over (x, y, z [m], h, p, r [deg])."""
    if not enabled:
        return _Digits(enabled=False)
    c = np.asarray(cov, dtype=float)
    if c.shape != (6, 6) or not np.all(np.isfinite(c)):
        return _Digits()
    ev_pos = float(np.linalg.eigvalsh(0.5 * (c[:3, :3] + c[:3, :3].T))[0])
    ev_ang = float(np.linalg.eigvalsh(0.5 * (c[3:, 3:] + c[3:, 3:].T))[0])
    s_pos = math.sqrt(ev_pos) if ev_pos > 0 else math.nan
    s_ang = math.sqrt(ev_ang) if ev_ang > 0 else math.nan
    mpu = _metres_per_unit(crs)
    return _Digits(
        xy=_decimals(s_pos / mpu, _mm_decimals(crs)),
        z=_decimals(s_pos, _MIN_DECIMALS_M),
        angle=_decimals(s_ang, _MIN_DECIMALS_DEG),
        rotation=_decimals(math.radians(s_ang), _MIN_DECIMALS_ROT),
    )


def _rnd(v: Any, decimals: int | None) -> float:
    """``v`` rounded to ``decimals`` (None: as is); -0.0 becomes 0.0."""
    f = float(v)
    if decimals is None or not math.isfinite(f):
        return f
    return round(f, decimals) + 0.0


def _sig(v: Any, digits: int, enabled: bool = True) -> float:
    """``v`` to ``digits`` significant digits."""
    f = float(v)
    if not enabled or not math.isfinite(f) or f == 0.0:
        return f
    return round(f, digits - 1 - math.floor(math.log10(abs(f)))) + 0.0


def _px(v: Any, d: _Digits) -> float:
    return _rnd(v, _PX_DECIMALS if d.enabled else None)


def _std_dict(std: Mapping[str, Any], d: _Digits) -> dict[str, float]:
    return {k: _sig(std[k], _STD_DIGITS, d.enabled) for k in COVARIANCE_ORDER}


def _center(c: Any, d: _Digits) -> dict[str, float]:
    return {"x": _rnd(c[0], d.xy), "y": _rnd(c[1], d.xy), "z": _rnd(c[2], d.z)}


def _pose_fields(
    center: Any,
    hpr: tuple[float, float, float],
    cov: Any,
    std: Mapping[str, Any],
    d: _Digits,
) -> dict[str, Any]:
    """centre, attitude (hpr and opk), rotation, std and covariance of a pose."""
    from .rotation import opk_from_rotation, rotation_from_hpr

    R = rotation_from_hpr(*hpr)
    o, p, k = opk_from_rotation(R)
    return {
        "center": _center(center, d),
        "heading_deg": _rnd(hpr[0], d.angle) % 360.0,
        "pitch_deg": _rnd(hpr[1], d.angle),
        "roll_deg": _rnd(hpr[2], d.angle),
        "omega_deg": _rnd(o, d.angle),
        "phi_deg": _rnd(p, d.angle),
        "kappa_deg": _rnd(k, d.angle),
        "rotation_world_to_camera": [[_rnd(v, d.rotation) for v in row] for row in R],
        "std": _std_dict(std, d),
        "covariance": np.asarray(cov, dtype=float).tolist(),
        "covariance_order": list(COVARIANCE_ORDER),
        "covariance_units": list(COVARIANCE_UNITS),
    }


def _alternatives(res: Resection, d: _Digits) -> list[dict[str, Any]]:
    return [
        {
            "center": _center(a.pose.center, d),
            "heading_pitch_roll_deg": [_rnd(v, d.angle) for v in a.pose.heading_pitch_roll()],
            "n_inliers": int(a.n_inliers),
            "rmse_px": _px(a.rmse_px, d),
            "cost_ratio": _sig(a.cost_ratio, 6, d.enabled),
        }
        for a in res.alternatives
    ]


def _residual_records(
    ids: list[str],
    residuals_px: Any,
    mahalanobis: Any,
    inliers: Any,
    d: _Digits,
) -> list[dict[str, Any]]:
    return [
        {
            "id": i,
            "du_px": _px(r[0], d),
            "dv_px": _px(r[1], d),
            "mahalanobis": _px(m, d),
            "inlier": bool(ok),
        }
        for i, r, m, ok in zip(ids, residuals_px, mahalanobis, inliers, strict=True)
    ]


def resection_to_dict(
    res: Resection,
    ids: list[str] | None = None,
    *,
    crs: Any = None,
    command: str = "resect",
    inputs: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
    rounding: bool = True,
) -> dict[str, Any]:
    """The RESULT.json of ``georeg resect`` (``docs/result.schema.json``).

    Parameters
    ----------
    res : Resection
    ids : list of str, optional
        Correspondence ids (default ``"0"``, ``"1"``, ...).
    crs : optional
        CRS of the map coordinates (anything :func:`georeg.geo.crs.parse_crs` reads);
        ``crs`` is null without one.
    command : str
        The command that ran.
    inputs : dict, optional
        As :func:`result_inputs`.
    extra : dict, optional
        Fields to add.
    rounding : bool
        Round to what the standard deviations justify (see ``docs/formats.md``); False
        keeps full precision.

    Returns
    -------
    dict
    """
    from .geo.crs import crs_to_dict

    n = res.inliers.size
    ids = ids if ids is not None else [str(i) for i in range(n)]
    d = _digits(res.covariance, crs, rounding)
    out: dict[str, Any] = {
        **_header(command, "ok", inputs),
        "crs": None if crs is None else crs_to_dict(crs),
        **_pose_fields(res.pose.center, res.pose.heading_pitch_roll(), res.covariance, res.std, d),
        "covariance_frame": "crs",
        "rmse_px": _px(res.rmse_px, d),
        "sigma0": _sig(res.sigma0, 6, d.enabled),
        "trials": int(res.trials),
        "positions_considered": int(res.positions_considered),
        "n_inliers": int(res.n_inliers),
        "inliers": [i for i, ok in zip(ids, res.inliers, strict=True) if ok],
        "outliers": [i for i, ok in zip(ids, res.inliers, strict=True) if not ok],
        "residuals": _residual_records(ids, res.residuals_px, res.mahalanobis, res.inliers, d),
        "alternatives": _alternatives(res, d),
    }
    if extra:
        out.update(extra)
    return out


def _outlier_reason(res: Any, i: int) -> str:
    """Why match ``i`` is not in the consensus: RANSAC/LD's gate, or the adjustment's
    screening (:func:`georeg.pipeline.result.screened_consensus`)."""
    aside = res.extra.get("set_aside", {})
    if i in aside:
        return f"set aside by the adjustment's screening: distance {aside[i]:.1f} robust sigma"
    return f"gross error: Mahalanobis distance {res.mahalanobis[i]:.1f}"


def _final_residuals(result: Any, good: list[Any], camera: Any) -> NDArray[np.float64]:
    """Observed minus predicted (ideal pixels) of the matches under the final pose."""
    pose = result.pose
    X = np.array([m.xyz for m in good], dtype=float).reshape(-1, 3)
    uv = np.array([m.uv for m in good], dtype=float).reshape(-1, 2)
    Xc = pose.to_camera(X)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy_hat = Xc[:, :2] / Xc[:, 2:3]
    return np.asarray((camera.normalized(uv) - xy_hat) * np.array([camera.fx, camera.fy]))


def georeg_result_to_dict(
    result: Any,
    *,
    camera: Any = None,
    command: str = "solve",
    inputs: dict[str, Any] | None = None,
    rounding: bool = True,
) -> dict[str, Any]:
    """The RESULT.json of ``georeg solve`` (also ``demo`` and the flight pipeline).

    Parameters
    ----------
    result : GeoregResult
    camera : Camera, optional
        The camera of the solve: residuals (and ``rmse_px``) are then those of the final
        (adjusted) pose. Without it they are the RANSAC/LD pose's.
    command : str
        ``"solve"``, ``"demo"`` or ``"flight"``.
    inputs : dict, optional
        As :func:`result_inputs`.
    rounding : bool
        Round to what the standard deviations justify; False keeps full precision.

    Returns
    -------
    dict
        Schema in ``docs/result.schema.json``.
    """
    from .geo.crs import crs_to_dict, transform_points, vertical_unit

    res = result.resection
    good = [m for m in result.matches if m.ok]
    ids = [m.landmark_id for m in good]
    adj = result.adjustment
    cov = adj.covariance if adj is not None else res.covariance
    d = _digits(cov, result.crs, rounding)
    if camera is not None and good:
        resid = _final_residuals(result, good, camera)
        inl = np.asarray(res.inliers, dtype=bool)
        rmse = float(np.sqrt(np.mean(np.sum(resid[inl] ** 2, axis=1)))) if inl.any() else math.nan
    else:
        resid, rmse = np.asarray(res.residuals_px, dtype=float), float(res.rmse_px)
    by_id = dict(zip(ids, range(len(ids)), strict=True))
    same = result.crs.equals(result.working_crs)
    # Landmark coordinates to the millimetre (they come from the reference rasters).
    lm_digits = _Digits(xy=_mm_decimals(result.crs), z=_MIN_DECIMALS_M) if d.enabled else d
    records: list[dict[str, Any]] = []
    # Heights in the unit of the CRS's vertical axis, as the centre's (transfer_pose).
    z_per_m = 1.0 if same else 1.0 / vertical_unit(result.crs)[1]
    for m in result.matches:
        X = np.asarray(m.xyz, dtype=float)
        if not same:
            xo, yo = transform_points(result.working_crs, result.crs, [X[0]], [X[1]])
            X = np.array([xo[0], yo[0], X[2] * z_per_m])
        rec: dict[str, Any] = {
            "id": m.landmark_id,
            **_center(X, lm_digits),
            "u_px": _px(m.uv[0], d),
            "v_px": _px(m.uv[1], d),
            "score": _px(m.score, d),
            "peak_ratio": _px(m.ratio, d),
            "sigma_px": _px(m.sigma_px, d),
            "matched": bool(m.ok),
        }
        if m.ok:
            i = by_id[m.landmark_id]
            rec["inlier"] = bool(res.inliers[i])
            rec["residual_px"] = _px(np.hypot(*resid[i]), d)
            if not res.inliers[i]:
                rec["reason"] = _outlier_reason(res, i)
        else:
            rec["inlier"] = False
            rec["reason"] = m.reason
        records.append(rec)
    for ident, reason in result.dropped:
        records.append({"id": ident, "matched": False, "inlier": False, "reason": reason})
    ra = result.reference_accuracy
    hpr = (result.heading_deg, result.pitch_deg, result.roll_deg)
    return {
        **_header(command, "ok", inputs),
        "crs": crs_to_dict(result.crs),
        "working_crs": crs_to_dict(result.working_crs),
        "vertical_datum": result.vertical_datum,
        **_pose_fields(result.center, hpr, cov, result.std, d),
        "covariance_frame": "crs" if same else "working_crs",
        "true_heading_deg": _rnd(result.true_heading_deg, d.angle) % 360.0,
        "crb_std": {k: _sig(v, _STD_DIGITS, d.enabled) for k, v in result.crb_std.items()},
        "std_terms": _std_terms(result.std_terms, d),
        "reference_accuracy": (
            None
            if ra is None
            else {
                "ortho_sigma_m": float(ra.ortho_sigma_m),
                "dem_sigma_m": float(ra.dem_sigma_m),
                "frame_correlation": float(ra.frame_correlation),
                "source": str(ra.source),
                "extent_radius_m": None
                if ra.extent_radius_m is None
                else _sig(ra.extent_radius_m, 6, d.enabled),
            }
        ),
        "rmse_px": _px(rmse, d),
        "sigma0": _sig(res.sigma0, 6, d.enabled),
        "trials": int(res.trials),
        "positions_considered": int(res.positions_considered),
        "n_landmarks": len(result.landmarks),
        "n_matched": len(ids),
        "n_inliers": int(res.n_inliers),
        "inliers": [i for i, ok in zip(ids, res.inliers, strict=True) if ok],
        "outliers": [i for i, ok in zip(ids, res.inliers, strict=True) if not ok],
        "residuals": _residual_records(ids, resid, res.mahalanobis, res.inliers, d),
        "iterations": int(result.iterations),
        "photo_level": int(getattr(result, "photo_level", 0)),
        "template_px": int(getattr(result, "template_px", 0)),
        "local_contrast": bool(getattr(result, "local_contrast", False)),
        "history": [
            {k: v if isinstance(v, int) else _sig(v, 6, d.enabled) for k, v in h.items()}
            for h in result.history
        ],
        "alternatives": _alternatives(res, d),
        "warnings": [str(w) for w in getattr(result, "warnings", ())],
        "landmarks": records,
    }


def _std_terms(terms: Mapping[str, Any], d: _Digits) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in terms.items():
        if isinstance(v, Mapping):
            out[k] = {a: _sig(b, _STD_DIGITS, d.enabled) for a, b in v.items()}
        else:
            out[k] = _sig(v, 6, d.enabled)
    return out


@contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` only on success.

    The temporary file is hidden and ends in ``.tmp`` (``.<name>.georeg-tmp-<random>.tmp``,
    :func:`georeg._atomic.is_temporary`), so that one left by a crash matches no pattern that
    looks for results (``*.json``, ``*.csv``). An exception or an ending signal removes it and
    leaves ``path`` as it was (:mod:`georeg._atomic`).

    Parameters
    ----------
    path : str or Path
        The file to write.
    mode : str
        ``open`` mode, ``"w"`` (text) or ``"wb"``.

    Yields
    ------
    file object
    """
    with atomic_path(path, suffix=".tmp") as tmp, open(tmp, mode) as fh:
        yield fh


def write_json(path: str | Path, obj: Any) -> None:
    """Write JSON atomically (NaN written as null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        return v

    with atomic_write(path) as fh:
        json.dump(clean(obj), fh, indent=2)
        fh.write("\n")


# -- exterior orientations (flights) -------------------------------------------------------------

#: Columns of the exterior-orientation CSV (one row per photo; angles in degrees).
EO_COLUMNS = (
    "photo", "status", "x", "y", "z", "omega", "phi", "kappa", "heading", "pitch", "roll",
    "true_heading", "std_x", "std_y", "std_z", "std_heading", "std_pitch", "std_roll",
    "rmse_px", "n_inliers", "reason",
)  # fmt: skip

#: Columns of the Orthority exterior-parameter CSV (its legacy order, readable headerless too).
ORTHORITY_COLUMNS = ("filename", "x", "y", "z", "omega", "phi", "kappa")


def eo_record(
    photo: str, result: Any | None, reason: str = "", *, crs: Any = None
) -> dict[str, Any]:
    """One row of the exterior-orientation CSV.

    Parameters
    ----------
    photo : str
        The photo's file name.
    result : GeoregResult or None
        The solve; None for a failed photo (then ``reason`` says why).
    reason : str
    crs : optional
        CRS of the row's ``x, y, z`` and grid attitude (default the result's own): a flight
        CSV has one CRS (its ``.prj``), so a photo solved in another one is transferred
        (:func:`georeg.geo.crs.transfer_pose`; standard deviations are kept, they are metric).

    Returns
    -------
    dict
        Keys :data:`EO_COLUMNS` (only ``photo``, ``status``, ``reason`` for a failed photo).
    """
    if result is None:
        return {"photo": photo, "status": "failed", "reason": reason}
    from .geo.crs import parse_crs, transfer_pose, true_heading
    from .rotation import opk_from_rotation, rotation_from_hpr

    c: Any = np.asarray(result.center, dtype=float)
    hpr = (result.heading_deg, result.pitch_deg, result.roll_deg)
    th = result.true_heading_deg
    out_crs = result.crs
    # A RESULT.json read back gives its omega, phi, kappa: copied, so that the row agrees
    # with the file to the last digit.
    opk = getattr(result, "omega_phi_kappa_deg", None)
    if crs is not None and not parse_crs(crs).equals(result.crs):
        out_crs = parse_crs(crs)
        c, hpr = transfer_pose(c, hpr, result.crs, out_crs)
        th = true_heading(hpr[0], out_crs, c[0], c[1])
        opk = None
    adj = result.adjustment
    d = _digits(adj.covariance if adj is not None else result.resection.covariance, out_crs)
    # As RESULT.json computes them (_pose_fields), from the unrounded attitude.
    o, p, k = opk if opk is not None else opk_from_rotation(rotation_from_hpr(*hpr))
    sd = result.std
    return {
        "photo": photo,
        "status": "ok",
        **_center(c, d),
        "omega": _rnd(o, d.angle),
        "phi": _rnd(p, d.angle),
        "kappa": _rnd(k, d.angle),
        "heading": _rnd(hpr[0], d.angle) % 360.0,
        "pitch": _rnd(hpr[1], d.angle),
        "roll": _rnd(hpr[2], d.angle),
        "true_heading": _rnd(th, d.angle) % 360.0,
        **{f"std_{key}": _sig(sd[key], _STD_DIGITS) for key in COVARIANCE_ORDER},
        "rmse_px": _rnd(result.resection.rmse_px, _PX_DECIMALS),
        "n_inliers": int(result.resection.n_inliers),
        "reason": reason,
    }


def _csv_text(columns: tuple[str, ...], records: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def prj_path(csv_path: str | Path) -> Path:
    """The ``.prj`` sidecar of a CSV file: same folder and stem."""
    return Path(csv_path).with_suffix(".prj")


def _write_csv_with_prj(path: str | Path, text: str, crs: Any) -> None:
    """Write a CSV and its ``.prj`` (the WKT of ``crs``): both go to temporary files first and
    are renamed only when both are written. Without a CRS a ``.prj`` left by an earlier run is
    removed, so that it cannot describe the new file."""
    from .geo.crs import parse_crs

    prj = prj_path(path)
    if crs is None:
        with atomic_write(path) as fh:
            fh.write(text)
        prj.unlink(missing_ok=True)
        return
    wkt = parse_crs(crs).to_wkt()
    with atomic_write(prj) as fp, atomic_write(path) as fc:
        fp.write(wkt + "\n")
        fc.write(text)


def write_eo_csv(path: str | Path, records: list[dict[str, Any]], crs: Any = None) -> None:
    """Write exterior orientations (:data:`EO_COLUMNS`) as CSV, with the ``.prj`` sidecar that
    names the CRS of ``x, y, z`` (WKT, as Orthority and Pix4D exports have), atomically.

    Parameters
    ----------
    path : str or Path
    records : list of dict
        Rows from :func:`eo_record`.
    crs : optional
        CRS of the rows (None: no ``.prj``, e.g. when no photo was solved).
    """
    _write_csv_with_prj(path, _csv_text(EO_COLUMNS, records), crs)


def write_orthority_csv(path: str | Path, records: list[dict[str, Any]], crs: Any) -> None:
    """Write the solved photos as Orthority exterior parameters (``filename, x, y, z, omega,
    phi, kappa``, degrees, PATB omega/phi/kappa) with the ``.prj`` Orthority reads the CRS
    from; failed photos are left out (Orthority reads every row as a pose).

    Parameters
    ----------
    path : str or Path
    records : list of dict
        Rows from :func:`eo_record`.
    crs : optional
        CRS of the rows.
    """
    rows = [{"filename": r["photo"], **r} for r in records if r.get("status") == "ok"]
    _write_csv_with_prj(path, _csv_text(ORTHORITY_COLUMNS, rows), crs)


#: The camera id of the Orthority interior-parameter file a flight writes.
ORTHORITY_CAMERA_ID = "georeg_camera"


def orthority_int_param(camera: Any, name: str = ORTHORITY_CAMERA_ID) -> dict[str, Any]:
    """A camera as Orthority interior parameters (``{name: {type, im_size, focal_len,
    sensor_size, cx, cy, k1, k2, p1, p2, k3}}``, the YAML mapping of ``oty frame
    --int-param``).

    ``sensor_size`` is the image size, so ``focal_len`` is in pixels (``f_px = focal_len *
    im_size / sensor_size`` per axis: no normalised-focal ambiguity); ``cx, cy`` are the
    principal point's offset from the image centre over ``max(w, h)`` (both pixel origins at
    the centre of the top-left pixel); type ``brown`` is OpenCV's k1, k2, p1, p2, k3, georeg's
    distortion, ``pinhole`` without distortion. The inverse of georeg's Orthority reader
    (:func:`georeg.read_camera`).

    Parameters
    ----------
    camera : Camera
        With its image size.
    name : str

    Returns
    -------
    dict
    """
    if camera.size is None:
        raise InputError("an Orthority camera needs the image size")
    w, h = (int(v) for v in camera.size)
    s = max(w, h)
    d: dict[str, Any] = {
        "type": "pinhole" if camera.dist.is_zero else "brown",
        "im_size": [w, h],
        "focal_len": [float(camera.fx), float(camera.fy)],
        "sensor_size": [float(w), float(h)],
        "cx": float((camera.pp[0] - (w - 1) / 2.0) / s),
        "cy": float((camera.pp[1] - (h - 1) / 2.0) / s),
    }
    if not camera.dist.is_zero:
        for k in ("k1", "k2", "p1", "p2", "k3"):
            d[k] = float(getattr(camera.dist, k))
    return {name: d}


def write_orthority_int_param(path: str | Path, camera: Any) -> None:
    """Write :func:`orthority_int_param` as YAML, atomically."""
    import yaml

    with atomic_write(path) as fh:
        yaml.safe_dump(orthority_int_param(camera), fh, sort_keys=False)


def _ccw(ring: list[list[float]]) -> list[list[float]]:
    """The closed ring counter-clockwise in its own (x = east, y = north) axes (RFC 7946
    section 3.1.6: exterior rings counter-clockwise)."""
    a = np.asarray(ring, dtype=float)
    x, y = a[:, 0], a[:, 1]
    twice_area = float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
    return ring if twice_area >= 0 else ring[::-1]


def footprints_geojson(items: list[tuple[str, Any]]) -> dict[str, Any]:
    """GeoJSON FeatureCollection of the solved photos: camera positions and footprints.

    RFC 7946: WGS 84 (no ``crs`` member), positions [longitude, latitude] in that order,
    exterior rings counter-clockwise in those axes and closed.

    Parameters
    ----------
    items : list of (str, GeoregResult)

    Returns
    -------
    dict
    """
    from pyproj import CRS

    from .geo.crs import transform_points

    wgs84 = CRS.from_epsg(4326)
    feats: list[dict[str, Any]] = []
    for photo, r in items:
        props = {
            "photo": photo,
            "z": _rnd(r.center[2], _MIN_DECIMALS_M),
            "heading_deg": _rnd(r.heading_deg, _MIN_DECIMALS_DEG),
            "pitch_deg": _rnd(r.pitch_deg, _MIN_DECIMALS_DEG),
            "roll_deg": _rnd(r.roll_deg, _MIN_DECIMALS_DEG),
            "n_inliers": int(r.resection.n_inliers),
        }
        lon, lat = transform_points(r.crs, wgs84, [r.center[0]], [r.center[1]])
        feats.append(
            {
                "type": "Feature",
                "properties": {**props, "kind": "camera"},
                "geometry": {
                    "type": "Point",
                    "coordinates": [_rnd(lon[0], _LONLAT_DECIMALS), _rnd(lat[0], _LONLAT_DECIMALS)],
                },
            }
        )
        if r.footprint is not None and len(r.footprint) >= 3:
            fx, fy = transform_points(r.crs, wgs84, r.footprint[:, 0], r.footprint[:, 1])
            ring = [
                [_rnd(a, _LONLAT_DECIMALS), _rnd(b, _LONLAT_DECIMALS)]
                for a, b in zip(fx, fy, strict=True)
            ]
            ring.append(ring[0])
            feats.append(
                {
                    "type": "Feature",
                    "properties": {**props, "kind": "footprint"},
                    "geometry": {"type": "Polygon", "coordinates": [_ccw(ring)]},
                }
            )
    return {"type": "FeatureCollection", "features": feats}


_LONLAT_DECIMALS = 8  # about a millimetre
