"""What ``georeg flight --ortho-dir DIR --photo-reports`` and ``georeg solve --report DIR``
write, read back by their consumers: the orthophotos by GDAL as COGs (and equal to ``georeg
ortho``'s), ``mosaic.vrt`` by GDAL, the per-photo report pages by headless Chromium; a rerun
solves again a done photo whose orthophoto is missing."""

from __future__ import annotations

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from georeg import flight
from georeg.sample_flight import make_sample_flight

pytest.importorskip("matplotlib", reason="the photo reports need matplotlib (georeg[plot])")
rasterio = pytest.importorskip("rasterio")

SAMPLE = Path(__file__).resolve().parents[1] / "sample_imagery"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
RES = 2.0  # orthophoto cell (m): one grid for both photos, so the mosaic needs no resampling
STEMS = ("photo_000", "photo_001")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    base = tmp_path_factory.mktemp("products")
    f = make_sample_flight(base / "photos", 2, scale=0.5, seed=13, sample_dir=SAMPLE)
    out, od = base / "out", base / "orthos"
    s = flight(base / "photos", f["ortho"], f["dem"], f["camera"], out, ortho_dir=od,
               ortho_resolution=RES, photo_reports=True)  # fmt: skip
    assert s.exit_status == 0, s.photos
    return base, out, od, f


def test_orthophotos_are_cogs_equal_to_georeg_ortho(flown):
    from georeg.cli import main

    base, out, od, f = flown
    assert sorted(p.name for p in od.iterdir()) == sorted(
        [f"{s}.ortho.tif" for s in STEMS] + ["mosaic.vrt"]
    )
    for stem in STEMS:
        cog = od / f"{stem}.ortho.tif"
        with rasterio.open(cog) as ds:
            # GDAL reads the file as a COG: its layout, tiles, compression, overviews, nodata.
            assert ds.tags(ns="IMAGE_STRUCTURE")["LAYOUT"] == "COG"
            assert ds.profile["tiled"] and ds.block_shapes[0] == (256, 256)
            assert ds.compression.name.lower() == "deflate"
            assert ds.overviews(1), "no internal overviews"
            assert ds.nodata == 0
            assert ds.res == pytest.approx((RES, RES))
            data, transform, crs = ds.read(), ds.transform, ds.crs
        mine = base / f"{stem}_ortho_cli.tif"
        rc = main(["ortho", str(base / "photos" / f"{stem}.jpg"), "--dem", str(f["dem"]),
                   "--camera", str(f["camera"]), "--pose-json", str(out / f"{stem}.result.json"),
                   "--resolution", str(RES), "--out", str(mine)])  # fmt: skip
        assert rc == 0
        with rasterio.open(mine) as ds:
            assert ds.transform == transform and ds.crs == crs
            assert np.array_equal(ds.read(), data)
        assert (data > 0).mean() > 0.5  # the photo covers most of its grid


def test_mosaic_vrt_is_read_by_gdal_as_the_orthophotos(flown):
    from rasterio.windows import from_bounds

    _, _, od, _ = flown
    with rasterio.open(od / "mosaic.vrt") as vrt:
        mosaic = vrt.read(1)
        vt, vcrs, vb = vrt.transform, vrt.crs, vrt.bounds
        assert vrt.res == pytest.approx((RES, RES)) and vrt.nodata == 0
    srcs = []
    for stem in STEMS:
        with rasterio.open(od / f"{stem}.ortho.tif") as ds:
            assert ds.crs == vcrs
            b = ds.bounds
            assert vb.left <= b.left and vb.right >= b.right
            assert vb.bottom <= b.bottom and vb.top >= b.top
            w = from_bounds(*b, transform=vt).round_offsets().round_lengths()
            srcs.append((w, ds.read(1)))
    # Each cell of the mosaic is the last ortho that sees it, else the one before, else nodata.
    want = np.zeros_like(mosaic)
    for w, a in srcs:
        view = want[w.row_off : w.row_off + w.height, w.col_off : w.col_off + w.width]
        view[a > 0] = a[a > 0]
    assert np.array_equal(mosaic, want)
    assert (mosaic > 0).sum() > max((a > 0).sum() for _, a in srcs)  # both photos in it


class _Dom(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: dict[str, list[dict[str, str | None]]] = {}
        self.cells: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        self.tags.setdefault(tag, []).append(dict(attrs))
        if tag == "td":
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self.cells.append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _chromium(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--allow-file-access-from-files", *args],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip


def _check_page(page: Path, result: dict, tmp_path: Path) -> None:
    """The page as headless Chromium renders it: its figures (PNG files that exist and
    decode), the pose of RESULT.json, every landmark, and a screenshot that is not blank."""
    from PIL import Image

    html = page.read_text(encoding="utf-8")
    assert "<script" not in html and "http://" not in html and "https://" not in html
    proc = _chromium("--dump-dom", page.as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = _Dom()
    dom.feed(proc.stdout)
    imgs = {a["id"]: a["src"] for a in dom.tags["img"]}
    assert set(imgs) == {"fig-landmarks", "fig-residuals", "fig-correlation", "fig-footprint"}
    for src in imgs.values():
        with Image.open(page.parent / src) as im:
            im.load()
            assert min(im.size) > 200
            assert np.asarray(im.convert("L")).std() > 5  # a figure, not an empty canvas
    cells = dom.cells
    assert float(cells[cells.index("x (m)") + 1]) == pytest.approx(result["center"]["x"], abs=1e-3)
    assert float(cells[cells.index("heading (deg)") + 1]) == pytest.approx(
        result["heading_deg"], abs=1e-5
    )
    assert float(cells[cells.index("x (m)") + 2]) == pytest.approx(result["std"]["x"], rel=1e-3)
    ids = {r["id"] for r in result["landmarks"]}
    assert ids <= set(cells)
    assert cells.count("inlier") == result["n_inliers"]
    png = tmp_path / f"{page.parent.name}.png"
    proc = _chromium("--window-size=1100,1400", f"--screenshot={png}", page.as_uri())
    assert proc.returncode == 0 and png.is_file(), proc.stderr[-2000:]
    shot = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert shot.std() > 20  # the landmark figure fills most of the first screen


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_photo_reports_render_in_headless_chromium_and_are_linked(flown, tmp_path):
    _, out, _, _ = flown
    report = (out / "flight_report.html").read_text(encoding="utf-8")
    for stem in STEMS:
        page = out / f"{stem}.report" / "index.html"
        assert f'href="{stem}.report/index.html"' in report
        assert 'href="../flight_report.html"' in page.read_text(encoding="utf-8")
        _check_page(page, json.loads((out / f"{stem}.result.json").read_text()), tmp_path)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_solve_report_renders_in_headless_chromium(flown, tmp_path):
    from georeg.cli import main

    base, _, _, f = flown
    photo = base / "photos" / "photo_001.jpg"
    rep, res = tmp_path / "rep", tmp_path / "r.json"
    rc = main(["solve", str(photo), "--ortho", str(f["ortho"]), "--dem", str(f["dem"]),
               "--camera", str(f["camera"]), "--approx", str(photo.with_suffix(".approx.json")),
               "--quiet", "--out", str(res), "--report", str(rep)])  # fmt: skip
    assert rc == 0
    _check_page(rep / "index.html", json.loads(res.read_text()), tmp_path)


def test_solve_report_in_a_missing_folder_is_exit_2(flown, tmp_path, capsys):
    from georeg.cli import main

    base, _, _, f = flown
    photo = base / "photos" / "photo_000.jpg"
    rc = main(["solve", str(photo), "--ortho", str(f["ortho"]), "--dem", str(f["dem"]),
               "--camera", str(f["camera"]), "--approx", str(photo.with_suffix(".approx.json")),
               "--report", str(tmp_path / "no" / "such")])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]


def test_rerun_solves_again_a_photo_whose_orthophoto_is_missing(flown):
    base, out, od, f = flown
    (od / "photo_001.ortho.tif").unlink()
    s = flight(base / "photos", f["ortho"], f["dem"], f["camera"], out, ortho_dir=od,
               ortho_resolution=RES, photo_reports=True)  # fmt: skip
    assert {p["photo"]: p["status"] for p in s.photos} == {
        "photo_000.jpg": "skipped",
        "photo_001.jpg": "done",
    }
    assert (od / "photo_001.ortho.tif").is_file()
    assert not [p for p in od.iterdir() if p.name.startswith(".")]  # no temporary left
