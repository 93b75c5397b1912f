"""File formats at the edges: correspondence CSV, camera and result JSON.

Schemas are documented in ``docs/formats.md``.

Every writer goes through :func:`atomic_write` so that nothing already written is lost or left
half-written when a run fails.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from ._atomic import atomic_path
from .errors import InputError
from .pnp.resect import Resection

__all__ = [
    "Correspondences",
    "read_correspondences",
    "resection_to_dict",
    "atomic_write",
    "write_json",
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
    may also name the image columns ``u, v``. Errors name the file, line and field.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise InputError(f"{p}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text CSV file") from None
    rows = list(csv.reader(line for line in text.splitlines() if line.strip()))
    if not rows:
        raise InputError(f"{p}: empty file")
    header = [h.strip() for h in rows[0]]
    cols = _map_header(header, p)
    ids: list[str] = []
    vals: list[list[float]] = []
    sig: list[float] = []
    has_sigma = "sigma_px" in cols
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"{p}, line {lineno}: expected {len(header)} fields, got {len(row)}")
        rec: list[float] = []
        for key in ("x", "y", "z", "u", "v") + (("sigma_px",) if has_sigma else ()):
            raw = row[cols[key]].strip()
            try:
                v = float(raw)
            except ValueError:
                raise InputError(
                    f"{p}, line {lineno}, field '{header[cols[key]]}': not a number: {raw!r}"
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
        if ident in ids:
            raise InputError(f"{p}, line {lineno}, field 'id': duplicate id {ident!r}")
        ids.append(ident)
        vals.append(rec[:5])
        if has_sigma:
            sig.append(rec[5])
    if not ids:
        raise InputError(f"{p}: no correspondences after the header")
    a = np.asarray(vals, dtype=float)
    return Correspondences(ids, a[:, :3], a[:, 3:5], np.asarray(sig) if has_sigma else None)


def _map_header(header: list[str], p: Path) -> dict[str, int]:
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
                f"{p}, line 1: columns {cols[key] + 1} ({header[cols[key]]!r}) and {i + 1} "
                f"({h!r}) both give '{key}'"
            )
        cols[key] = i
    missing = [k for k in _REQUIRED if k not in cols]
    if missing:
        raise InputError(
            f"{p}, line 1: header must name id,X,Y,Z,x,y[,sigma_px]; missing {missing}"
        )
    return cols


def resection_to_dict(
    res: Resection,
    ids: list[str] | None = None,
    *,
    crs: str | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The result JSON of ``georeg resect`` (schema in ``docs/formats.md``)."""
    h, pch, r = res.pose.heading_pitch_roll()
    o, ph, k = res.pose.omega_phi_kappa()
    n = res.inliers.size
    ids = ids if ids is not None else [str(i) for i in range(n)]
    out: dict[str, Any] = {
        "crs": crs,
        "center": dict(zip(("x", "y", "z"), map(float, res.pose.center), strict=True)),
        "heading_deg": h,
        "pitch_deg": pch,
        "roll_deg": r,
        "omega_deg": o,
        "phi_deg": ph,
        "kappa_deg": k,
        "rotation_world_to_camera": res.pose.R.tolist(),
        "std": res.std,
        "covariance": res.covariance.tolist(),
        "rmse_px": res.rmse_px,
        "sigma0": res.sigma0,
        "trials": res.trials,
        "positions_considered": res.positions_considered,
        "n_inliers": res.n_inliers,
        "inliers": [i for i, ok in zip(ids, res.inliers, strict=True) if ok],
        "outliers": [i for i, ok in zip(ids, res.inliers, strict=True) if not ok],
        "residuals": [
            {
                "id": i,
                "du_px": float(d[0]),
                "dv_px": float(d[1]),
                "mahalanobis": float(m),
                "inlier": bool(ok),
            }
            for i, d, m, ok in zip(ids, res.residuals_px, res.mahalanobis, res.inliers, strict=True)
        ],
        "alternatives": [
            {
                "center": dict(zip(("x", "y", "z"), map(float, a.pose.center), strict=True)),
                "heading_pitch_roll_deg": list(a.pose.heading_pitch_roll()),
                "n_inliers": a.n_inliers,
                "rmse_px": a.rmse_px,
                "cost_ratio": a.cost_ratio,
            }
            for a in res.alternatives
        ],
    }
    if extra:
        out.update(extra)
    return out


@contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` only on success."""
    with atomic_path(path) as tmp, open(tmp, mode) as fh:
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


def georeg_result_to_dict(result: Any) -> dict[str, Any]:
    """The RESULT.json of ``georeg solve`` (schema in ``docs/formats.md``)."""
    from .geo.crs import crs_to_dict, transform_points
    from .rotation import opk_from_hpr

    res = result.resection
    ids = [m.landmark_id for m in result.matches if m.ok]
    base = resection_to_dict(res, ids)
    o, p, k = opk_from_hpr(result.heading_deg, result.pitch_deg, result.roll_deg)
    by_id = dict(zip(ids, range(len(ids)), strict=True))
    records: list[dict[str, Any]] = []
    same = result.crs.equals(result.working_crs)
    for m in result.matches:
        X = np.asarray(m.xyz, dtype=float)
        if not same:
            xo, yo = transform_points(result.working_crs, result.crs, [X[0]], [X[1]])
            X = np.array([xo[0], yo[0], X[2]])
        rec: dict[str, Any] = {
            "id": m.landmark_id,
            "x": float(X[0]),
            "y": float(X[1]),
            "z": float(X[2]),
            "u_px": float(m.uv[0]),
            "v_px": float(m.uv[1]),
            "score": float(m.score),
            "peak_ratio": float(m.ratio),
            "sigma_px": float(m.sigma_px),
            "matched": bool(m.ok),
        }
        if m.ok:
            i = by_id[m.landmark_id]
            rec["inlier"] = bool(res.inliers[i])
            rec["residual_px"] = float(np.hypot(*res.residuals_px[i]))
            if not res.inliers[i]:
                rec["reason"] = f"gross error: Mahalanobis distance {res.mahalanobis[i]:.1f}"
        else:
            rec["inlier"] = False
            rec["reason"] = m.reason
        records.append(rec)
    for ident, reason in result.dropped:
        records.append({"id": ident, "matched": False, "inlier": False, "reason": reason})
    return {
        "crs": crs_to_dict(result.crs),
        "center": dict(zip(("x", "y", "z"), map(float, result.center), strict=True)),
        "vertical_datum": result.vertical_datum,
        "heading_deg": result.heading_deg,
        "pitch_deg": result.pitch_deg,
        "roll_deg": result.roll_deg,
        "true_heading_deg": result.true_heading_deg,
        "omega_deg": o,
        "phi_deg": p,
        "kappa_deg": k,
        "std": result.std,
        "crb_std": result.crb_std,
        "std_terms": result.std_terms,
        "reference_accuracy": (
            None
            if result.reference_accuracy is None
            else {
                "ortho_sigma_m": result.reference_accuracy.ortho_sigma_m,
                "dem_sigma_m": result.reference_accuracy.dem_sigma_m,
                "frame_correlation": result.reference_accuracy.frame_correlation,
                "source": result.reference_accuracy.source,
            }
        ),
        "rmse_px": base["rmse_px"],
        "sigma0": base["sigma0"],
        "trials": base["trials"],
        "positions_considered": base["positions_considered"],
        "n_landmarks": len(result.landmarks),
        "n_matched": len(ids),
        "n_inliers": base["n_inliers"],
        "iterations": result.iterations,
        "history": result.history,
        "working_crs": crs_to_dict(result.working_crs),
        "alternatives": base["alternatives"],
        "landmarks": records,
    }


#: Columns of the exterior-orientation CSV (one row per photo; angles in degrees).
EO_COLUMNS = (
    "photo", "status", "x", "y", "z", "omega", "phi", "kappa", "heading", "pitch", "roll",
    "true_heading", "std_x", "std_y", "std_z", "std_heading", "std_pitch", "std_roll",
    "rmse_px", "n_inliers", "reason",
)  # fmt: skip


def eo_record(photo: str, result: Any | None, reason: str = "") -> dict[str, Any]:
    """One row of the exterior-orientation CSV for a solved photo (or a failed one, with
    ``result=None`` and the reason)."""
    if result is None:
        return {"photo": photo, "status": "failed", "reason": reason}
    from .rotation import opk_from_hpr

    o, p, k = opk_from_hpr(result.heading_deg, result.pitch_deg, result.roll_deg)
    sd = result.std
    c = result.center
    return {
        "photo": photo,
        "status": "ok",
        "x": float(c[0]),
        "y": float(c[1]),
        "z": float(c[2]),
        "omega": o,
        "phi": p,
        "kappa": k,
        "heading": result.heading_deg,
        "pitch": result.pitch_deg,
        "roll": result.roll_deg,
        "true_heading": result.true_heading_deg,
        **{f"std_{key}": float(sd[key]) for key in ("x", "y", "z", "heading", "pitch", "roll")},
        "rmse_px": float(result.resection.rmse_px),
        "n_inliers": int(result.resection.n_inliers),
        "reason": reason,
    }


def write_eo_csv(path: str | Path, records: list[dict[str, Any]]) -> None:
    """Write exterior orientations (:data:`EO_COLUMNS`) as CSV, atomically."""
    with atomic_write(path) as fh:
        w = csv.DictWriter(fh, fieldnames=list(EO_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in records:
            w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in r.items()})


def footprints_geojson(items: list[tuple[str, Any]]) -> dict[str, Any]:
    """GeoJSON FeatureCollection (RFC 7946: WGS 84 longitude/latitude) of the solved photos:
    the footprint polygon and the camera position of each ``(photo, GeoregResult)``."""
    from pyproj import CRS

    from .geo.crs import transform_points

    wgs84 = CRS.from_epsg(4326)
    feats: list[dict[str, Any]] = []
    for photo, r in items:
        props = {
            "photo": photo,
            "z": float(r.center[2]),
            "heading_deg": r.heading_deg,
            "pitch_deg": r.pitch_deg,
            "roll_deg": r.roll_deg,
            "n_inliers": int(r.resection.n_inliers),
        }
        lon, lat = transform_points(r.crs, wgs84, [r.center[0]], [r.center[1]])
        feats.append(
            {
                "type": "Feature",
                "properties": {**props, "kind": "camera"},
                "geometry": {"type": "Point", "coordinates": [float(lon[0]), float(lat[0])]},
            }
        )
        if r.footprint is not None and len(r.footprint) >= 3:
            fx, fy = transform_points(r.crs, wgs84, r.footprint[:, 0], r.footprint[:, 1])
            ring = [[float(a), float(b)] for a, b in zip(fx, fy, strict=True)]
            ring.append(ring[0])
            feats.append(
                {
                    "type": "Feature",
                    "properties": {**props, "kind": "footprint"},
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                }
            )
    return {"type": "FeatureCollection", "features": feats}
