"""The flight report: one self-contained HTML page (no script, no external resource) with maps
of the camera positions and footprints, coloured by status and by horizontal standard
deviation, and a table of every photo with its pose, standard deviations and status.

Written by :func:`georeg.flight.flight` as ``flight_report.html`` beside the per-photo results
(and rebuilt with the other flight files); byte-identical for the same results, like
``flight_summary.json``: it holds no time.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

__all__ = ["flight_report_html", "write_flight_report", "ReportPhoto"]

#: Fill colours by status (solved, failed at its approximate position, not yet run).
STATUS_COLOURS = {"done": "#2a9d3f", "failed": "#d62728", "no_approx": "#8c564b",
                  "pending": "#7f7f7f"}  # fmt: skip
STATUS_LABELS = {"done": "solved", "failed": "failed", "no_approx": "no approximate pose",
                 "pending": "not run yet"}  # fmt: skip

# A few stops of matplotlib's viridis (low sigma = dark blue, high = yellow).
_VIRIDIS = ((0.0, (68, 1, 84)), (0.25, (59, 82, 139)), (0.5, (33, 145, 140)),
            (0.75, (94, 201, 98)), (1.0, (253, 231, 37)))  # fmt: skip

_MAP_W = 480.0  # SVG user units of one map's width


class ReportPhoto:
    """One photo of the report.

    Parameters
    ----------
    photo : str
        File name.
    status : str
        ``done``, ``failed``, ``no_approx`` or ``pending``.
    reason : str
        Why it failed.
    result : dict or None
        Its RESULT.json when solved.
    features : list of dict
        Its GeoJSON features (camera point, footprint polygon; WGS 84 longitude, latitude).
    approx_lonlat : (float, float) or None
        Approximate position of a photo that was not solved, when known.
    link : str or None
        Relative link to the photo's report page, or its result file.
    """

    def __init__(
        self,
        photo: str,
        status: str,
        reason: str = "",
        result: dict[str, Any] | None = None,
        features: list[dict[str, Any]] | None = None,
        approx_lonlat: tuple[float, float] | None = None,
        link: str | None = None,
    ):
        self.photo, self.status, self.reason = photo, status, reason
        self.result, self.features = result, list(features or [])
        self.approx_lonlat, self.link = approx_lonlat, link

    @property
    def sigma_xy(self) -> float | None:
        """Horizontal standard deviation (m): sqrt(std_x² + std_y²) of a solved photo."""
        std = (self.result or {}).get("std") or {}
        try:
            return math.hypot(float(std["x"]), float(std["y"]))
        except (KeyError, TypeError, ValueError):
            return None


def _viridis(t: float) -> str:
    t = min(max(t, 0.0), 1.0)
    for (t0, c0), (t1, c1) in zip(_VIRIDIS, _VIRIDIS[1:], strict=False):
        if t <= t1:
            f = (t - t0) / (t1 - t0)
            r, g, b = (round(a + f * (b_ - a)) for a, b_ in zip(c0, c1, strict=True))
            return f"#{r:02x}{g:02x}{b:02x}"
    return "#fde725"


def _fmt(v: Any, digits: int) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return ""
    return f"{f:.{digits}f}" if math.isfinite(f) else ""


def _sig(v: Any) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return ""
    return f"{f:.3g}" if math.isfinite(f) else ""


class _Frame:
    """Longitude/latitude to SVG coordinates: a local equirectangular projection (longitudes
    shrunk by cos(latitude) at the centre), north up, the same scale on both axes."""

    def __init__(self, points: list[tuple[float, float]]):
        lons = [p[0] for p in points] or [0.0]
        lats = [p[1] for p in points] or [0.0]
        self.lat0 = (min(lats) + max(lats)) / 2
        self.k = math.cos(math.radians(self.lat0))
        xs = [lon * self.k for lon in lons]
        span = max(max(xs) - min(xs), max(lats) - min(lats), 1e-6)
        pad = 0.06 * span
        self.x0, self.y1 = min(xs) - pad, max(lats) + pad
        w = max(xs) - min(xs) + 2 * pad
        h = max(lats) - min(lats) + 2 * pad
        self.scale = _MAP_W / max(w, h)
        self.width, self.height = w * self.scale, h * self.scale
        # One kilometre in user units (for the scale bar): 1 deg of latitude = 111.32 km.
        self.km = self.scale / 111.32

    def xy(self, lon: float, lat: float) -> tuple[float, float]:
        return (lon * self.k - self.x0) * self.scale, (self.y1 - lat) * self.scale


def _geometry(photos: list[ReportPhoto]) -> list[tuple[float, float]]:
    pts: list[tuple[float, float]] = []
    for p in photos:
        for f in p.features:
            g = f.get("geometry") or {}
            if g.get("type") == "Point":
                pts.append(tuple(g["coordinates"][:2]))
            elif g.get("type") == "Polygon":
                pts.extend(tuple(c[:2]) for c in g["coordinates"][0])
        if p.approx_lonlat is not None:
            pts.append(p.approx_lonlat)
    return pts


def _map_svg(photos: list[ReportPhoto], frame: _Frame, colour_of: Any, title: str) -> str:
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="map" role="img" '
        f'aria-label="{html.escape(title)}" viewBox="0 0 {frame.width:.1f} {frame.height:.1f}" '
        f'width="{frame.width:.0f}" height="{frame.height:.0f}">',
        f'<rect width="{frame.width:.1f}" height="{frame.height:.1f}" fill="#f4f4f0"/>',
    ]
    for p in photos:
        colour = colour_of(p)
        name = html.escape(p.photo)
        for f in p.features:
            g = f.get("geometry") or {}
            if g.get("type") == "Polygon":
                ring = " ".join(
                    "{:.1f},{:.1f}".format(*frame.xy(c[0], c[1])) for c in g["coordinates"][0]
                )
                out.append(
                    f'<polygon class="footprint" data-photo="{name}" points="{ring}" '
                    f'fill="{colour}" fill-opacity="0.25" stroke="{colour}" stroke-width="1.2">'
                    f"<title>{name}</title></polygon>"
                )
        for f in p.features:
            g = f.get("geometry") or {}
            if g.get("type") == "Point":
                x, y = frame.xy(*g["coordinates"][:2])
                out.append(
                    f'<circle class="camera" data-photo="{name}" cx="{x:.1f}" cy="{y:.1f}" '
                    f'r="4" fill="{colour}" stroke="#000" stroke-width="0.8">'
                    f"<title>{name}</title></circle>"
                )
        if p.approx_lonlat is not None and not p.features:
            x, y = frame.xy(*p.approx_lonlat)
            out.append(
                f'<path class="approx" data-photo="{name}" d="M{x - 5:.1f},{y - 5:.1f}'
                f'L{x + 5:.1f},{y + 5:.1f}M{x - 5:.1f},{y + 5:.1f}L{x + 5:.1f},{y - 5:.1f}" '
                f'stroke="{colour}" stroke-width="2.5"><title>{name} '
                f"(approximate position)</title></path>"
            )
    # Scale bar: a round number of km (or m) near a fifth of the width.
    target_km = frame.width / 5 / frame.km if frame.km > 0 else 1.0
    step = 10 ** math.floor(math.log10(target_km))
    bar_km = max((m * step for m in (1, 2, 5) if m * step <= target_km), default=step)
    bar = bar_km * frame.km
    label = f"{bar_km:g} km" if bar_km >= 1 else f"{bar_km * 1000:g} m"
    y = frame.height - 12
    out.append(
        f'<g class="scalebar"><line x1="10" y1="{y:.1f}" x2="{10 + bar:.1f}" y2="{y:.1f}" '
        f'stroke="#000" stroke-width="2"/><text x="10" y="{y - 4:.1f}" font-size="11">{label}'
        f'</text><text x="{frame.width - 14:.1f}" y="18" font-size="13" text-anchor="middle">N'
        f"</text></g>"
    )
    out.append("</svg>")
    return "\n".join(out)


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.4em} h2{font-size:1.1em;margin-top:1.5em}
.maps{display:flex;flex-wrap:wrap;gap:1.5em}
figure{margin:0;max-width:490px} figcaption{font-size:.9em;margin-top:.3em}
.legend span{display:inline-block;width:.9em;height:.9em;margin:0 .3em 0 .8em;
  vertical-align:middle;border:1px solid #555}
table{border-collapse:collapse;font-size:.85em;margin-top:.5em}
th,td{border:1px solid #ccc;padding:.2em .45em;text-align:right} td.reason{max-width:30em}
th{background:#eee} td.photo,td.status,td.reason{text-align:left}
tr.failed td,tr.no_approx td{background:#fdecea} tr.pending td{color:#777}
""".strip()

_COLUMNS = ("photo", "status", "x", "y", "z", "heading", "pitch", "roll", "σ x", "σ y", "σ z",
            "σ heading", "σ pitch", "σ roll", "inliers", "rmse px", "reason")  # fmt: skip


def _row(p: ReportPhoto) -> str:
    d = p.result or {}
    c = d.get("center") or {}
    std = d.get("std") or {}
    name = html.escape(p.photo)
    photo = f'<a href="{html.escape(p.link)}">{name}</a>' if p.link else name
    cells = [
        f'<td class="photo">{photo}</td>',
        f'<td class="status">{html.escape(STATUS_LABELS.get(p.status, p.status))}</td>',
        *(f"<td>{_fmt(c.get(k), 2)}</td>" for k in ("x", "y", "z")),
        *(f"<td>{_fmt(d.get(k), 4)}</td>" for k in ("heading_deg", "pitch_deg", "roll_deg")),
        *(f"<td>{_sig(std.get(k))}</td>" for k in ("x", "y", "z", "heading", "pitch", "roll")),
        f"<td>{d.get('n_inliers', '') if p.status == 'done' else ''}</td>",
        f"<td>{_fmt(d.get('rmse_px'), 3) if p.status == 'done' else ''}</td>",
        f'<td class="reason">{html.escape(p.reason)}</td>',
    ]
    return f'<tr class="{html.escape(p.status)}" data-photo="{name}">' + "".join(cells) + "</tr>"


def flight_report_html(photos: list[ReportPhoto], title: str = "georeg flight report") -> str:
    """The report page of a flight.

    Parameters
    ----------
    photos : list of ReportPhoto
        Every photo of the flight, in flight order.
    title : str

    Returns
    -------
    str
        A complete HTML5 document (inline CSS and SVG only).
    """
    counts = {s: sum(p.status == s for p in photos) for s in STATUS_COLOURS}
    sig = [s for p in photos if p.status == "done" and (s := p.sigma_xy) is not None]
    lo, hi = (min(sig), max(sig)) if sig else (0.0, 0.0)

    def by_sigma(p: ReportPhoto) -> str:
        s = p.sigma_xy
        if p.status != "done" or s is None:
            return STATUS_COLOURS.get(p.status, "#7f7f7f")
        return _viridis(0.5 if hi <= lo else (s - lo) / (hi - lo))

    pts = _geometry(photos)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="counts">{len(photos)} photos: {counts["done"]} solved, '
        f"{counts['failed']} failed, {counts['no_approx']} without an approximate pose"
        + (f", {counts['pending']} not run yet" if counts["pending"] else "")
        + ".</p>",
    ]
    if pts:
        frame = _Frame(pts)
        legend = "".join(
            f'<span style="background:{STATUS_COLOURS[s]}"></span>{STATUS_LABELS[s]}'
            for s in ("done", "failed", "no_approx")
        )
        steps = "".join(f'<span style="background:{_viridis(t / 4)}"></span>' for t in range(5))
        parts += [
            '<h2>Camera positions and footprints</h2><div class="maps">',
            f'<figure id="map-status">{_map_svg(photos, frame, lambda p: STATUS_COLOURS.get(p.status, "#7f7f7f"), "by status")}'  # noqa: E501
            f'<figcaption class="legend">By status:{legend}. Unsolved photos are crosses at '
            "their approximate position.</figcaption></figure>",
            f'<figure id="map-sigma">{_map_svg(photos, frame, by_sigma, "by sigma")}'
            f'<figcaption class="legend">By horizontal σ (√(σx²+σy²)): {_sig(lo)} m'
            f"{steps} {_sig(hi)} m</figcaption></figure>",
            "</div>",
        ]
    else:
        parts.append('<p class="nomap">No photo has a position to map.</p>')
    parts += [
        "<h2>Photos</h2>",
        '<table id="photos"><thead><tr>'
        + "".join(f"<th>{html.escape(c)}</th>" for c in _COLUMNS)
        + "</tr></thead><tbody>",
        *(_row(p) for p in photos),
        "</tbody></table>",
        '<p class="notes">Positions in the results\' CRS (metres), angles in degrees '
        "(heading, pitch, roll: docs/conventions.md), σ the reported standard deviations; "
        "maps in WGS 84, north up. Each photo links to its report page (georeg flight "
        "--photo-reports), else to its RESULT.json.</p>",
        "</body></html>",
        "",
    ]
    return "\n".join(parts)


def write_flight_report(
    path: str | Path, photos: list[ReportPhoto], title: str = "georeg flight report"
) -> None:
    """Write :func:`flight_report_html` atomically.

    Parameters
    ----------
    path : str or Path
    photos : list of ReportPhoto
    title : str
    """
    from .formats import atomic_write

    with atomic_write(path, "wb") as fh:
        fh.write(flight_report_html(photos, title).encode("utf-8"))
