"""The report of one solved photo: PNG figures and an HTML page (``georeg solve --report DIR``,
and ``georeg flight --photo-reports``, one folder per photo linked from the flight report).

The figures show what the solve saw: the landmarks on the photo (inliers as circles, gross
errors as crosses, landmarks not matched as dots, the consensus' residual vectors magnified),
the correlation surface of a few landmarks (the photo correlated with the reference rendered
through the DEM at the solved pose: one sharp peak at the centre is a good match), and the
footprint over the ortho. The page adds the pose with its standard deviations, the solve's
figures and warnings, and a table of every landmark. Self-contained: no script, nothing
fetched; the figures are PNG files beside the page.

The figures need matplotlib (``pip install "georeg[plot]"``).
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .camera import Camera
from .errors import InputError

__all__ = ["write_photo_report", "REPORT_PAGE", "FIGURES"]

REPORT_PAGE = "index.html"
#: The figure files of a report, by what they show.
FIGURES = {
    "landmarks": "landmarks.png",
    "residuals": "residuals.png",
    "correlation": "correlation.png",
    "footprint": "footprint.png",
}
_N_SURFACES = 4  # landmarks whose correlation surface is drawn
_SEARCH_PX = 12  # half-width of a correlation surface (photo pixels)
_DPI = 100


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError('a photo report needs matplotlib: pip install "georeg[plot]"') from None
    return plt


def _landmarks(result: Any, camera: Camera) -> dict[str, NDArray[np.float64]]:
    """Photo positions of the inliers, gross errors and unmatched landmarks, and the
    inliers' residual vectors under the solved pose (observed minus projected, pixels: those
    of RESULT.json's ``residuals``)."""
    from .formats import _final_residuals

    res = result.resection
    good = [m for m in result.matches if m.ok]
    inl = np.asarray(res.inliers, dtype=bool).reshape(-1)
    uv = np.array([m.uv for m in good], dtype=float).reshape(-1, 2)
    missed = np.array([m.uv_pred for m in result.matches if not m.ok], dtype=float).reshape(-1, 2)
    resid = _final_residuals(result, good, camera).reshape(-1, 2) if good else np.zeros((0, 2))
    return {"inliers": uv[inl], "outliers": uv[~inl], "missed": missed,
            "residuals": resid[inl]}  # fmt: skip


def _shown(photo: NDArray[Any]) -> tuple[NDArray[Any], int]:
    """The photo decimated to at most about 1200 pixels wide for display, and the step."""
    step = max(1, int(math.ceil(max(photo.shape[:2]) / 1200)))
    return photo[::step, ::step], step


def _photo_axes(plt: Any, photo: NDArray[Any], title: str) -> tuple[Any, Any]:
    h, w = photo.shape[:2]
    fig, ax = plt.subplots(figsize=(9.0, 9.0 * h / w + 0.6), dpi=_DPI)
    shown, step = _shown(photo)
    ax.imshow(shown, cmap="gray", extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest")
    ax.set_title(title)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    return fig, ax


def _residual_scale(resid: NDArray[np.float64], width: int) -> float:
    """Magnification that draws the median residual as 4 % of the photo's width (a round
    number: 1, 2 or 5 times a power of ten)."""
    n = np.hypot(resid[:, 0], resid[:, 1]) if len(resid) else np.zeros(0)
    med = float(np.median(n)) if len(n) and np.median(n) > 0 else 1.0
    raw = 0.04 * width / med
    p = 10.0 ** math.floor(math.log10(raw))
    return max(m * p for m in (1.0, 2.0, 5.0) if m * p <= raw)


def _figure_landmarks(plt: Any, photo: NDArray[Any], lm: dict[str, Any], path: Path) -> None:
    fig, ax = _photo_axes(plt, photo, "landmarks on the photo")
    ms = lm["missed"]
    if len(ms):
        ax.plot(ms[:, 0], ms[:, 1], ".", color="#bbbbbb", ms=4, label=f"not matched ({len(ms)})")
    o = lm["outliers"]
    if len(o):
        ax.plot(o[:, 0], o[:, 1], "x", color="#ff3030", ms=8, mew=2,
                label=f"gross errors ({len(o)})")  # fmt: skip
    i = lm["inliers"]
    ax.plot(i[:, 0], i[:, 1], "o", mfc="none", mec="#30ff60", ms=9, mew=1.8,
            label=f"inliers ({len(i)})")  # fmt: skip
    ax.legend(loc="lower right", fontsize=9, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _figure_residuals(plt: Any, photo: NDArray[Any], lm: dict[str, Any], path: Path) -> float:
    fig, ax = _photo_axes(plt, photo, "")
    i, r = lm["inliers"], lm["residuals"]
    k = _residual_scale(r, photo.shape[1])
    if len(i):
        ax.quiver(i[:, 0], i[:, 1], k * r[:, 0], k * r[:, 1], angles="xy", scale_units="xy",
                  scale=1.0, color="#ffd000", width=0.003)  # fmt: skip
        ax.plot(i[:, 0], i[:, 1], "o", color="#30ff60", ms=3)
    n = np.hypot(r[:, 0], r[:, 1]) if len(r) else np.zeros(1)
    ax.set_title(
        f"residuals of the inliers x {k:g} (median {np.median(n):.2f} px, max {np.max(n):.2f} px)"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return k


def correlation_surfaces(
    photo: NDArray[Any],
    result: Any,
    camera: Camera,
    ortho: str | Path,
    dem: str | Path,
    n: int = _N_SURFACES,
    search_px: int = _SEARCH_PX,
) -> list[tuple[str, NDArray[np.float32]]]:
    """The normalized cross-correlation of the photo with the reference rendered at the
    solved pose around ``n`` inlier landmarks (the best by match score), over +-``search_px``
    pixels: ``(landmark id, (2 s + 1, 2 s + 1) surface)``, the centre being the landmark's
    matched position."""
    import cv2

    from .approx import ApproxPose
    from .features.prediction import render_templates
    from .pipeline import open_reference

    good = [m for m in result.matches if m.ok]
    inl = np.asarray(result.resection.inliers, dtype=bool).reshape(-1)
    picks = sorted((m for m, ok in zip(good, inl, strict=True) if ok), key=lambda m: -m.score)
    picks = picks[:n]
    if not picks:
        return []
    pose, wcrs = result.pose, result.working_crs
    h, p, r = pose.heading_pitch_roll()
    x, y, z = (float(v) for v in pose.center)
    near = ApproxPose(wcrs, x, y, z, h, p, r, 2.0, 2.0, 0.2)
    scene = open_reference(ortho, dem, camera, near, wcrs, pose)
    t = int(np.clip(result.template_px * 2 ** int(result.photo_level), 21, 61)) | 1
    half = (t - 1) / 2.0
    uv = np.array([m.uv for m in picks], dtype=float)
    pred = render_templates(scene, pose, camera, np.rint(uv) - half, (t, t))
    img = np.asarray(photo, dtype=np.float32)
    out = []
    for m, c, tpl, mask in zip(picks, np.rint(uv), pred.templates, pred.masks, strict=True):
        if mask.mean() < 0.8 or float(tpl[mask].std()) == 0.0:
            continue
        tpl = np.where(mask, tpl, tpl[mask].mean()).astype(np.float32)
        r0, c0 = int(c[1] - half - search_px), int(c[0] - half - search_px)
        r1, c1 = r0 + t + 2 * search_px, c0 + t + 2 * search_px
        if r0 < 0 or c0 < 0 or r1 > img.shape[0] or c1 > img.shape[1]:
            continue
        surface = cv2.matchTemplate(img[r0:r1, c0:c1], tpl, cv2.TM_CCOEFF_NORMED)
        out.append((m.landmark_id, surface.astype(np.float32)))
    return out


def _figure_correlation(
    plt: Any, surfaces: list[tuple[str, NDArray[np.float32]]], path: Path, search_px: int
) -> None:
    k = max(len(surfaces), 1)
    fig, axes = plt.subplots(1, k, figsize=(3.2 * k, 3.4), dpi=_DPI, squeeze=False)
    ext = (-search_px - 0.5, search_px + 0.5, search_px + 0.5, -search_px - 0.5)
    for ax, (ident, s) in zip(axes[0], surfaces, strict=False):
        im = ax.imshow(s, cmap="viridis", vmin=-1.0, vmax=1.0, extent=ext)
        rr, cc = np.unravel_index(int(np.argmax(s)), s.shape)
        ax.plot([cc - search_px], [rr - search_px], "r+", ms=12, mew=2)
        ax.set_title(f"landmark {ident}\npeak {float(s.max()):.2f}", fontsize=9)
        ax.set_xlabel("du (px)")
    axes[0][0].set_ylabel("dv (px)")
    if surfaces:
        fig.colorbar(im, ax=list(axes[0]), shrink=0.8, label="NCC")
    else:
        axes[0][0].text(0.5, 0.5, "no landmark far enough\nfrom the photo's edges",
                        ha="center", va="center", transform=axes[0][0].transAxes)  # fmt: skip
        axes[0][0].set_axis_off()
    fig.savefig(path)
    plt.close(fig)


def _figure_footprint(plt: Any, result: Any, ortho: str | Path, path: Path) -> None:
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.transform import Affine
    from rasterio.vrt import WarpedVRT

    from .geo.raster import gdal_name

    fp = np.asarray(result.footprint, dtype=float) if result.footprint is not None else None
    cx, cy = float(result.center[0]), float(result.center[1])
    pts = np.vstack([fp, [[cx, cy]]]) if fp is not None else np.array([[cx, cy]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.15 * max(float(np.max(hi - lo)), 1.0)
    b = (lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)
    fig, ax = plt.subplots(figsize=(7.5, 7.5), dpi=_DPI)
    # The ortho resampled onto a grid of at most 900 px a side over the footprint's box, in
    # the result's CRS (outside the ortho: 0).
    cell = max(b[2] - b[0], b[3] - b[1]) / 900.0
    w, h = max(1, int(round((b[2] - b[0]) / cell))), max(1, int(round((b[3] - b[1]) / cell)))
    grid = Affine(cell, 0.0, b[0], 0.0, -cell, b[3])
    with rasterio.open(gdal_name(ortho)) as src, WarpedVRT(
        src, crs=result.crs.to_wkt(), transform=grid, width=w, height=h,
        resampling=Resampling.average, src_nodata=src.nodata, nodata=0,
    ) as vrt:  # fmt: skip
        data = vrt.read(1)
    ax.imshow(data, cmap="gray", extent=(b[0], b[2], b[1], b[3]))
    if fp is not None:
        ring = np.vstack([fp, fp[:1]])
        ax.plot(ring[:, 0], ring[:, 1], "-", color="#30a0ff", lw=2, label="footprint")
    ax.plot([cx], [cy], "^", color="#ff3030", ms=10, label="camera")
    ax.set_xlim(b[0], b[2])
    ax.set_ylim(b[1], b[3])
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=9)
    ax.set_title(f"footprint over the ortho ({result.crs.name})", fontsize=10)
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.3em} h2{font-size:1.05em;margin-top:1.4em}
img{max-width:100%;border:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em;margin-top:.4em}
th,td{border:1px solid #ccc;padding:.2em .45em;text-align:right}
th{background:#eee} td.l{text-align:left}
tr.outlier td{background:#fdecea} tr.missed td{color:#777}
""".strip()


def _num(v: Any, digits: int) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return ""
    return f"{f:.{digits}f}" if math.isfinite(f) else ""


def _page(title: str, d: dict[str, Any], scale: float, n_surfaces: int, back: str | None) -> str:
    c, std = d["center"], d.get("std") or {}
    pose_rows = "".join(
        f"<tr><td class='l'>{label}</td><td>{_num(v, digits)}</td><td>{_num(std.get(k), 4)}"
        f"</td></tr>"
        for label, k, v, digits in (
            ("x (m)", "x", c["x"], 3), ("y (m)", "y", c["y"], 3), ("z (m)", "z", c["z"], 3),
            ("heading (deg)", "heading", d["heading_deg"], 5),
            ("pitch (deg)", "pitch", d["pitch_deg"], 5), ("roll (deg)", "roll", d["roll_deg"], 5),
        )
    )  # fmt: skip
    lm_rows = []
    for rec in d.get("landmarks", []):
        cls = "inlier" if rec.get("inlier") else ("outlier" if rec.get("matched") else "missed")
        lm_rows.append(
            f"<tr class='{cls}'><td class='l'>{html.escape(str(rec['id']))}</td>"
            f"<td>{_num(rec.get('u_px'), 2)}</td><td>{_num(rec.get('v_px'), 2)}</td>"
            f"<td>{_num(rec.get('score'), 3)}</td><td>{_num(rec.get('residual_px'), 3)}</td>"
            f"<td class='l'>{'inlier' if rec.get('inlier') else ''}</td>"
            f"<td class='l'>{html.escape(str(rec.get('reason', '')))}</td></tr>"
        )
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in d.get("warnings", []))
    crs = html.escape(str((d.get("crs") or {}).get("name", "")))
    nav = f'<p><a href="{html.escape(back)}">back to the flight report</a></p>' if back else ""
    surf = (
        f"{n_surfaces} landmarks: the photo correlated with the reference rendered at the solved "
        "pose, +-12 px around the match (centre); the red cross is the peak."
    )
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
            nav,
            f"<h1>{html.escape(title)}</h1>",
            f'<p class="summary">{d["n_inliers"]} inliers of {d["n_matched"]} matched '
            f"({d['n_landmarks']} landmarks), RMSE {_num(d.get('rmse_px'), 3)} px, "
            f"sigma0 {_num(d.get('sigma0'), 3)}; CRS {crs}.</p>",
            '<h2>Pose</h2><table id="pose"><thead><tr><th>parameter</th><th>value</th>'
            "<th>σ</th></tr></thead><tbody>" + pose_rows + "</tbody></table>",
            f'<ul class="warnings">{warnings}</ul>' if warnings else "",
            "<h2>Landmarks</h2>",
            f'<figure><img id="fig-landmarks" src="{FIGURES["landmarks"]}" alt="landmarks">'
            "<figcaption>Green circles: inliers; red crosses: gross errors; grey dots: "
            "landmarks not matched (at their predicted position).</figcaption></figure>",
            f'<figure><img id="fig-residuals" src="{FIGURES["residuals"]}" alt="residuals">'
            f"<figcaption>Residual vectors of the inliers, magnified {scale:g} times."
            "</figcaption></figure>",
            "<h2>Correlation surfaces</h2>",
            f'<figure><img id="fig-correlation" src="{FIGURES["correlation"]}" '
            f'alt="correlation surfaces"><figcaption>{surf}</figcaption></figure>',
            "<h2>Footprint</h2>",
            f'<figure><img id="fig-footprint" src="{FIGURES["footprint"]}" alt="footprint">'
            "<figcaption>The footprint (ray-cast through the DEM) and the camera over the ortho."
            "</figcaption></figure>",
            '<h2>All landmarks</h2><table id="landmarks"><thead><tr><th>id</th><th>u px</th>'
            "<th>v px</th><th>score</th><th>residual px</th><th>inlier</th><th>reason</th>"
            "</tr></thead><tbody>" + "".join(lm_rows) + "</tbody></table>",
            "</body></html>",
            "",
        ]
    )


def write_photo_report(
    out_dir: str | Path,
    photo: str | Path | NDArray[Any],
    result: Any,
    camera: Camera,
    ortho: str | Path,
    dem: str | Path,
    *,
    title: str | None = None,
    back_link: str | None = None,
) -> Path:
    """Write the report of one solved photo into ``out_dir`` (created): ``index.html`` and
    the figures of :data:`FIGURES`, each atomically.

    Parameters
    ----------
    out_dir : str or Path
    photo : path or (h, w) array
        The photo the result is of (a scan: its frame image).
    result : GeoregResult
    camera : Camera
        The camera of the solve (full resolution, with its size).
    ortho, dem : str or Path
        The reference rasters of the solve.
    title : str, optional
        Default: the photo's file name.
    back_link : str, optional
        Relative link to a page above (the flight report).

    Returns
    -------
    Path
        The page.

    Raises
    ------
    InputError
        matplotlib is not installed.
    """
    from ._atomic import atomic_path
    from .formats import atomic_write, georeg_result_to_dict
    from .photo import read_photo

    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    img = photo if isinstance(photo, np.ndarray) else read_photo(photo, camera)
    name = title or (Path(photo).name if not isinstance(photo, np.ndarray) else "photo")
    lm = _landmarks(result, camera)
    with atomic_path(out / FIGURES["landmarks"], suffix=".png") as tmp:
        _figure_landmarks(plt, img, lm, Path(tmp))
    with atomic_path(out / FIGURES["residuals"], suffix=".png") as tmp:
        scale = _figure_residuals(plt, img, lm, Path(tmp))
    surfaces = correlation_surfaces(img, result, camera, ortho, dem)
    with atomic_path(out / FIGURES["correlation"], suffix=".png") as tmp:
        _figure_correlation(plt, surfaces, Path(tmp), _SEARCH_PX)
    with atomic_path(out / FIGURES["footprint"], suffix=".png") as tmp:
        _figure_footprint(plt, result, ortho, Path(tmp))
    d = georeg_result_to_dict(result, camera=camera, rounding=False)
    page = out / REPORT_PAGE
    with atomic_write(page, "wb") as fh:
        fh.write(_page(f"georeg: {name}", d, scale, len(surfaces), back_link).encode("utf-8"))
    return page
