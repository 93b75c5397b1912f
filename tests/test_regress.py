"""`georeg regress`: the suites, the report folder (read by real consumers: csv, json, headless
Chromium) and `--compare` both ways (a deliberately degraded run is flagged; an unchanged run
and a run of the same code with another seed are not)."""

from __future__ import annotations

import csv
import html
import json
import math
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from georeg import regress
from georeg.cli import main
from georeg.problems import aerial_problem
from georeg.regression_suites import PAPER_IVE_STD, PAPER_TABLE1, SUITES

#: Plots of a full report: IV.C, Table 1, IV.E (2), breakdown, danger cylinder, image suites.
N_PLOTS = 7
#: The committed baseline of the CI subset (tests/data/regress_baseline/README.md).
BASELINE = Path(__file__).parent / "data" / "regress_baseline"
CI_SUBSET = ("--suite", "table1", "--suite", "ive", "--trials", "16", "--seed", "0")


def _run(out: Path, *args: str) -> int:
    return main(["regress", "--quick", "--no-progress", "--out", str(out), *args])


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One quick run of every suite, shared by the report tests."""
    out = tmp_path_factory.mktemp("regress") / "base"
    assert _run(out) == 0
    return out


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The comparison baseline: table1 (10 problems per setting) and ive, seed 0."""
    out = tmp_path_factory.mktemp("regress") / "baseline"
    assert _run(out, "--suite", "table1", "--suite", "ive", "--trials", "10") == 0
    return out


# -- the pruning heuristic --------------------------------------------------------------------


def test_ls_pruning_removes_large_gross_errors_and_stops():
    p = aerial_problem(20, 1.0, seed=5)
    img = p.image.copy()
    bad = np.array([3, 11])
    img[bad] += np.array([[60.0, -40.0], [-45.0, 70.0]])
    inlier = np.ones(20, dtype=bool)
    inlier[bad] = False
    p = replace(p, image=img, inlier=inlier)
    start = replace(p.pose, center=np.asarray(p.pose.center) + np.array([20.0, -15.0, 10.0]))
    for scale in ("prior", "fit"):
        pr = regress.ls_pruning(p.world, p.image, p.camera, start, sigma_px=p.sigma_px, scale=scale)
        # Both gross errors deleted first, then the heuristic stopped at a consistent datum.
        assert not pr.kept[bad].any()
        assert {j for j, _ in pr.tested[:2]} == set(bad.tolist())
        assert pr.tested[-1][1] <= regress.PRUNE_SIGMAS
        dc, dr = p.pose_error(pr.pose)
        assert dc < 5.0 and dr < 0.5
        if scale == "prior":  # the known 1 px: no good datum is 3 sigma off here
            assert pr.deletions == 2 and pr.kept.sum() == 18


def test_ls_pruning_deletes_nothing_on_clean_data():
    p = aerial_problem(20, 1.0, seed=8)
    pr = regress.ls_pruning(p.world, p.image, p.camera, p.pose, sigma_px=p.sigma_px)
    assert pr.deletions == 0 and pr.kept.all()


def test_pose_coverage_is_the_chi_square_region_of_the_covariance():
    """The one helper both the solver-level and the image-level suites score with: d' C^-1 d
    against chi-square(6). Errors drawn from N(0, C) fall in the 95 % region at a rate within
    3.5 binomial standard errors of 0.95, and their cdf values are uniform."""
    from scipy.stats import chi2, kstest

    assert regress._CHI2_95_6 == chi2.ppf(0.95, 6)
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T + 0.1 * np.eye(6)  # correlated, well conditioned
    chol = np.linalg.cholesky(cov)
    n = 4000
    scores = [regress.pose_coverage(chol @ rng.normal(size=6), cov) for _ in range(n)]
    k = sum(bool(s["covered95"]) for s in scores)
    assert abs(k / n - 0.95) < 3.5 * math.sqrt(0.95 * 0.05 / n)
    assert kstest([s["pose_cdf"] for s in scores], "uniform").pvalue > 1e-3
    # On the boundary's either side, and a singular covariance covers nothing.
    d = chol @ np.ones(6)
    q = float(d @ np.linalg.solve(cov, d))
    for f, inside in ((0.999, True), (1.001, False)):
        s = regress.pose_coverage(d * math.sqrt(f * regress._CHI2_95_6 / q), cov)
        assert s["covered95"] is inside and s["chi2_pose"] == pytest.approx(f * regress._CHI2_95_6)
    s = regress.pose_coverage(d, np.zeros((6, 6)))
    assert s["chi2_pose"] == math.inf and s["covered95"] is False


# -- the report --------------------------------------------------------------------------------


def test_report_folder_files_and_raw_results(quick_report: Path):
    for name in ("report.html", "report.md", "records.csv", "records.json"):
        assert (quick_report / name).is_file(), name
    # JSON: strict (no NaN tokens), the per-trial records with their meta.
    doc = json.loads(
        (quick_report / "records.json").read_text(),
        parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"),
    )
    recs = doc["records"]
    assert set(doc["meta"]["suites"]) == set(SUITES)
    assert {r["suite"] for r in recs} == set(SUITES)
    # CSV: the same records, one row each.
    with open(quick_report / "records.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(recs)
    assert {"suite", "method", "seed", "success", "center_err_m", "triples"} <= set(rows[0])
    for r, j in zip(rows, recs, strict=True):
        assert r["suite"] == j["suite"] and int(r["seed"]) == j["seed"]
    # Counts are consistent with the truth-derived flags.
    for r in recs:
        if r.get("exact"):
            assert r["gross_kept"] == 0 and r["good_dropped"] == 0 and r["n_final"] == r["n_good"]
            assert r["precision"] == 1.0 and r["recall"] == 1.0
        # (The danger suite's resect success is relative: err <= 3 reported std.)
        if r["success"] and r["suite"] != "danger":
            assert r["center_err_m"] < regress.CENTER_TOL_M
        elif r["success"] and r["method"] == "resect":
            assert r["center_err_m"] <= 3.0 * r["std_center_m"]
    # Both IV.C methods ran on the same problems.
    ivc = [r for r in recs if r["suite"] == "ivc"]
    n_layouts = len(SUITES["ivc"].params["layouts"])
    by = {m: [r["seed"] for r in ivc if r["method"] == m] for m in regress.IVC_METHODS}
    assert by["ls_pruning"] == by["ls_pruning_prior"] == by["resect"]
    assert len(by["resect"]) == n_layouts * SUITES["ivc"].quick
    assert all(r["n_gross"] == 5 and r["m"] == 20 for r in ivc)
    ive = [r for r in recs if r["suite"] == "ive"]
    assert all(r["n_gross"] == 3 and r["m"] == 25 for r in ive)


def test_report_shows_the_papers_numbers_beside_ours(quick_report: Path):
    md = (quick_report / "report.md").read_text()
    for title in ("Section IV.C", "Table 1", "Section IV.E", "breakdown"):
        assert title in md
    # Every row of the paper's Table 1 is in the side-by-side table.
    for w, rows in PAPER_TABLE1.items():
        for row in rows:
            assert re.search(rf"\| {w:g} \| " + r" \| ".join(map(str, row)) + r" \|", md), row
    # The paper's IV.E standard deviations, one row per axis with ours beside them.
    for ax, v in PAPER_IVE_STD.items():
        line = next(x for x in md.splitlines() if x.startswith(f"| {ax} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[2]) == pytest.approx(v)
        assert math.isfinite(float(cells[3])) and float(cells[3]) > 0
    # The Markdown references its PNGs, which exist and are PNGs.
    pngs = re.findall(r"!\[[^]]*\]\(([^)]+\.png)\)", md)
    assert len(pngs) == N_PLOTS
    for name in pngs:
        assert (quick_report / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _dom(browser: str, page: Path) -> str:
    """The DOM of ``page`` after headless Chromium loaded it and ran its script."""
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--virtual-time-budget=5000",
        "--dump-dom",
        page.resolve().as_uri(),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True).stdout


def _images_loaded(browser: str, page: Path) -> tuple[int, int]:
    """(decoded, total) images of ``page`` as headless Chromium reports them."""
    dom = _dom(browser, page)
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert m, "the page did not finish loading (no data-images-loaded on <body>)"
    return int(m.group(1)), int(m.group(2))


def test_html_report_renders_in_headless_chromium(quick_report: Path, tmp_path: Path):
    browser = _chromium()
    if browser is None:
        pytest.skip("chromium not installed (apt-get install -y chromium)")
    page = quick_report / "report.html"
    text = page.read_text()
    # Self-contained: every image is a data URI, nothing refers to another file or the web.
    assert not re.search(r"""(src|href)=['"](?!data:)""", text)
    ok, total = _images_loaded(browser, page)
    assert total == text.count("<img") == N_PLOTS
    assert ok == total
    # Chromium parsed every section (one <h2> per suite) and every table of the Markdown
    # report into the page.
    md = (quick_report / "report.md").read_text()
    sections = re.findall(r"^## (.+)$", md, flags=re.M)
    dom = _dom(browser, page)
    h2 = [html.unescape(h) for h in re.findall(r"<h2>(.*?)</h2>", dom)]
    assert h2 == sections and len(h2) == len(SUITES)
    assert dom.count("<table>") == md.count("\n|---") > len(SUITES)
    # A page cut short (a report written half) loses sections and fails this check.
    cut = tmp_path / "cut.html"
    cut.write_text(text[: text.index("<h2>", text.index("<h2>") + 1)])
    assert len(re.findall(r"<h2>(.*?)</h2>", _dom(browser, cut))) == 1
    # The check catches a broken page: one image with a corrupt payload does not decode.
    broken = tmp_path / "broken.html"
    broken.write_text(text.replace("data:image/png;base64,iVBOR", "data:image/png;base64,AAAA", 1))
    ok_b, total_b = _images_loaded(browser, broken)
    assert total_b == N_PLOTS and ok_b == N_PLOTS - 1
    shot = tmp_path / "shot.png"
    subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1200,2000",
         f"--screenshot={shot}", page.resolve().as_uri()],
        capture_output=True, timeout=120, check=True,
    )  # fmt: skip
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- compare -----------------------------------------------------------------------------------


def test_compare_passes_the_same_code_rerun_and_another_seed(baseline: Path, tmp_path: Path):
    # The same code and seed on the shared suite: paired tests, every difference zero.
    same = _run(tmp_path / "same", "--suite", "ive", "--trials", "10", "--compare", str(baseline))
    assert same == 0
    doc = json.loads((tmp_path / "same" / "comparison.json").read_text())
    assert doc["regressed"] == 0 and all(t["p"] == 1.0 for t in doc["tests"])
    assert all("paired" in t["test"] for t in doc["tests"])
    other = _run(
        tmp_path / "seed1",
        "--suite", "table1", "--suite", "ive", "--trials", "6", "--seed", "1",
        "--compare", str(baseline),
    )  # fmt: skip
    assert other == 0
    doc = json.loads((tmp_path / "seed1" / "comparison.json").read_text())
    assert doc["regressed"] == 0 and len(doc["tests"]) > 10
    # Different seeds are different problems: the unpaired tests were used.
    assert {t["test"] for t in doc["tests"]} <= {"Fisher exact", "Mann-Whitney U"}


def test_compare_flags_fewer_ransac_trials(baseline: Path, tmp_path: Path, capsys):
    # Deliberately degraded: RANSAC may draw one triple only (labelled in the report).
    out = tmp_path / "degraded"
    code = _run(
        out, "--suite", "table1", "--trials", "10", "--set", "max_trials=1",
        "--compare", str(baseline),
    )  # fmt: skip
    assert code == regress.EXIT_REGRESSION
    assert "WORSE table1/resect" in capsys.readouterr().out
    assert "DELIBERATE PARAMETER OVERRIDES" in (out / "report.md").read_text()
    doc = json.loads((out / "comparison.json").read_text())
    worse = [t for t in doc["tests"] if t["worse"]]
    assert any(t["figure"] == "success" for t in worse)


def test_compare_flags_higher_noise(baseline: Path, tmp_path: Path):
    # Deliberately degraded: twice the image noise makes every pose error larger.
    out = tmp_path / "noisy"
    code = _run(
        out, "--suite", "ive", "--trials", "10", "--set", "noise_px=2", "--compare", str(baseline),
    )  # fmt: skip
    assert code == regress.EXIT_REGRESSION
    doc = json.loads((out / "comparison.json").read_text())
    assert any(t["worse"] and t["figure"].startswith("center_err_m") for t in doc["tests"])


def test_bad_options_are_usage_errors(tmp_path: Path, capsys):
    assert _run(tmp_path / "x", "--suite", "nope") == 2
    assert "unknown suite" in capsys.readouterr().err
    assert _run(tmp_path / "x", "--set", "bogus=1") == 2
    assert _run(tmp_path / "x", "--set", "noequals") == 2
    assert main(["regress", "--out", str(tmp_path / "y"), "--compare", str(tmp_path)]) == 2


@pytest.mark.parametrize(
    "setting, message",
    [
        ("noise_px=abc", "--set noise_px: not a number: 'abc'"),
        ("m=abc", "--set m: not a number: 'abc'"),
        ("m=2.5", "--set m must be a whole number, got '2.5'"),
        ("ws=0.8,x", "--set ws: not a number: 'x'"),
        ("ws=0.8,1.5", "each of ws must be in [0, 1], got 1.5 (--set ws=0.8,1.5)"),
        ("peers=maybe", "--set peers: not true or false: 'maybe'"),
        ("noise_px=-1", "noise_px must be >= 0, got -1 (--set noise_px=-1)"),
        (
            "m=3",
            "ivc: m = 3 landmarks is fewer than the n_gross = 5 gross errors among them "
            "(--set m=3); give m >= n_gross",
        ),
    ],
)
def test_bad_set_values_are_one_line_errors(
    setting: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A --set value that is not of the parameter's type, or makes no problem, is bad input
    (exit 2, one line naming the key and value), found before any trial runs."""
    suites = ["--suite", "ivc", "--suite", "table1", "--suite", "breakdown", "--trials", "2"]
    code = _run(tmp_path / "rg", *suites, "--set", setting)
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("georeg: error: "), err
    assert message in err, err
    assert "internal error" not in err and not (tmp_path / "rg").exists()


def test_set_values_of_the_right_type_are_parsed():
    assert regress._coerce("2", 1.0, "noise_px") == 2.0
    assert regress._coerce("3", 20, "m") == 3
    assert regress._coerce("0.5,0.25", (0.8, 0.6), "ws") == (0.5, 0.25)
    assert regress._coerce("none", None, "max_trials") is None
    assert regress._coerce("7", None, "max_trials") == 7
    assert regress._coerce("off", True, "peers") is False


# -- the CI subset against the committed baseline ---------------------------------------------


def test_ci_subset_against_committed_baseline(tmp_path: Path):
    """The short seeded subset, rerun and `--compare`d with the baseline committed in
    tests/data/: it fails when success or accuracy fell below it beyond its noise."""
    base = regress.load(BASELINE)
    # The baseline must be of today's suite definitions, else the comparison means nothing.
    for name, meta in base["meta"]["suites"].items():
        params = regress.run([name], trials=1, mode="quick")["meta"]["suites"][name]["params"]
        assert meta["params"] == params, f"{name}: suite changed, regenerate {BASELINE}"
    out = tmp_path / "ci"
    assert _run(out, *CI_SUBSET, "--compare", str(BASELINE)) == 0
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["regressed"] == 0
    figures = {t["figure"] for t in doc["tests"]}
    assert {"success", "exact", "covered95", "center_err_m (median)"} <= figures
    # Same seeds: paired tests; no trial lost its success.
    assert all("paired" in t["test"] for t in doc["tests"])
    new = regress.load(out)
    key = {(r["suite"], r["group"], r["seed"]): r for r in base["records"]}
    for r in new["records"]:
        if key[(r["suite"], r["group"], r["seed"])]["success"]:
            assert r["success"], (r["suite"], r["group"], r["seed"])


def test_ci_subset_flags_a_degraded_run_against_the_committed_baseline(tmp_path: Path):
    # Deliberately degraded: a single RANSAC triple (success falls) and twice the noise
    # (pose errors grow); both must be flagged against the committed baseline.
    out = tmp_path / "bad"
    code = _run(out, *CI_SUBSET, "--set", "max_trials=1", "--set", "noise_px=2",
                "--compare", str(BASELINE))  # fmt: skip
    assert code == regress.EXIT_REGRESSION
    worse = [t for t in json.loads((out / "comparison.json").read_text())["tests"] if t["worse"]]
    assert any(t["suite"] == "table1" and t["figure"] == "success" for t in worse)
    assert any(t["suite"] == "ive" and t["figure"].startswith("center_err_m") for t in worse)


def test_paired_compare_treats_rounding_differences_as_ties():
    base = regress.load(BASELINE)
    new = json.loads(json.dumps(base))  # a copy
    for r in new["records"]:
        if isinstance(r.get("center_err_m"), float):
            r["center_err_m"] *= 1.0 + 1e-9  # every trial "worse" by rounding only
    cmp = regress.compare(base, new)
    assert not cmp.regressed
    for r in new["records"]:
        if isinstance(r.get("center_err_m"), float):
            r["center_err_m"] *= 1.05  # every trial 5 % worse: a real change
    assert any(t.figure.startswith("center_err_m") for t in regress.compare(base, new).regressed)


# -- Table 1 against the stopping theory --------------------------------------------------------


def test_resect_rule_trials_is_k_G_in_batches():
    # k_G = ceil(log(0.01) / log(1 - w^3)): 7 at w = 0.8 (inside the first batch of 8) and
    # 19 at w = 0.6 (8 + 11); 1 at w = 1 (still the first batch).
    assert regress.resect_rule_trials(0.8) == 8
    assert regress.resect_rule_trials(0.6) == 19
    assert regress.resect_rule_trials(1.0) == 8


@pytest.mark.parametrize("w", [0.8, 0.6])
def test_first_all_good_triple_follows_the_stopping_theory(w: float):
    """Over seeded problems the first all-good triple (uniform draws, and resect's spread
    sampler) has mean E(k) = w^-3 within 3.5 standard errors SD(k) / sqrt(n); the paper's count
    (until a consensus >= t) is never below it and has mean E(k) / q."""
    from georeg.robust.theory import expected_trials, trials_sd

    n = 120
    first, spread, seq, drawn, failed = [], [], [], 0, 0
    for s in range(n):
        p = aerial_problem(30, w, seed=1000 + s, view="nadir" if s % 2 else "oblique")
        sc = regress.sequential_count(p, s)
        assert sc.triples >= sc.first_good >= 1
        first.append(sc.first_good)
        spread.append(sc.first_good_spread)
        seq.append(sc.triples)
        drawn += sc.good_drawn
        failed += sc.good_no_pose + sc.good_short
    ek, se = expected_trials(w, 3), trials_sd(w, 3) / math.sqrt(n)
    assert abs(np.mean(first) - ek) < 3.5 * se
    assert abs(np.mean(spread) - ek) < 3.5 * se
    q = (drawn - failed) / drawn
    assert 0.3 < q <= 1.0
    # E(k) / q, with the spread of the paper's count (a geometric of rate w^3 q) for its error.
    b = w**3 * q
    assert abs(np.mean(seq) - ek / q) < 3.5 * math.sqrt(1 - b) / b / math.sqrt(n)
    # The paper's printed triples (single problems, Table 1) lie within that law's spread:
    # none is beyond its 99.5 % quantile, P(k >= k_paper) = (1 - b)^(k_paper - 1) > 0.005.
    for good, consensus, triples, positions in PAPER_TABLE1[w]:
        assert consensus <= good and positions >= triples >= 1
        assert (1 - b) ** (triples - 1) > 0.005, (w, triples, b)


def test_table1_report_puts_theory_beside_the_counts(quick_report: Path):
    md = (quick_report / "report.md").read_text()
    assert "first all-good triple, uniform draws" in md and "E(k) / q" in md
    recs = regress.load(quick_report)["records"]
    t1 = [r for r in recs if r["suite"] == "table1"]
    assert all(r["first_good_seq"] >= 1 and r["triples_seq"] >= r["first_good_seq"] for r in t1)
    # resect's own counts are its stopping rule (k_G in batches), not E(k).
    for w in (0.8, 0.6):
        tw = [r["triples"] for r in t1 if r["w"] == w]
        assert np.median(tw) == regress.resect_rule_trials(w)


# -- Section IV.E: the paper's standard deviations, and calibration ----------------------------


@pytest.fixture(scope="module")
def ive_default() -> list[dict]:
    """The IV.E suite of a default run (its 500 seeded problems, seed 0)."""
    n = SUITES["ive"].trials
    assert n >= 500
    return regress.run(["ive"], mode="default")["records"]


def test_ive_std_within_a_factor_of_2_of_the_papers(ive_default: list[dict]):
    """The issue's target: where the geometry matches, our median reported std is within a
    factor of 2 of the paper's final std. X is left out: the paper's X std (0.1 ft) is 64
    times smaller than its Y std, which a camera looking straight down at landmarks spread
    over the photo cannot give (X and Y are symmetric there, as our std are: within 10 %)."""
    from georeg.regression_suites import FEET

    assert all(r["returned"] for r in ive_default)
    med = {ax: float(np.median([r[f"std_{ax}"] for r in ive_default])) for ax in PAPER_IVE_STD}
    for ax in ("x", "y", "z"):
        med[ax] /= FEET  # ours in metres, the paper's in feet
    for ax, paper in PAPER_IVE_STD.items():
        if ax != "x":
            assert 0.5 <= med[ax] / paper <= 2.0, (ax, med[ax], paper)
    assert abs(med["x"] / med["y"] - 1.0) < 0.1


def test_ive_sigmas_are_calibrated_over_500_trials(ive_default: list[dict]):
    """Coverage of the 95 % region of the reported 6x6 covariance in 93-97 % (the issue's
    range, about 2 binomial standard errors at n = 500), and error over sigma of unit spread
    per axis: resect scales its covariance by max(sigma0^2, 1), so the expected std of z is
    sqrt(E[1 / max(chi2_nu / nu, 1)]) (nu = 2 n_inliers - 6), within 3.5 standard errors
    (1 / sqrt(2 n) relative) of it."""
    from scipy.integrate import quad
    from scipy.stats import chi2

    n = len(ive_default)
    cov = sum(bool(r["covered95"]) for r in ive_default) / n
    assert 0.93 <= cov <= 0.97, cov
    nus = [2 * r["n_good"] - 6 for r in ive_default]
    e = {nu: quad(lambda x, nu=nu: chi2.pdf(x, nu) / max(x / nu, 1.0), 0, 10 * nu, points=[nu])[0]
         for nu in set(nus)}  # fmt: skip
    expected = math.sqrt(np.mean([e[nu] for nu in nus]))
    for ax in PAPER_IVE_STD:
        sd = float(np.std([r[f"z_{ax}"] for r in ive_default]))
        assert abs(sd - expected) < 3.5 * expected / math.sqrt(2 * n), (ax, sd, expected)


# -- the danger cylinder ------------------------------------------------------------------------


def test_danger_fig5_and_cylinder_conditioning():
    from georeg.regress_danger import run_danger

    recs = run_danger(
        4, 0, ratios=(0.0, 0.9, 0.95, 0.99, 1.01, 1.05), height_m=1000.0, radius_m=400.0,
        focal_px=1000.0, noise_px=1.0, circle_ratios=(1.0,), circle_m=12, circle_gross=2,
    )  # fmt: skip
    fig5 = {r["method"]: r for r in recs if r["group"] == "fig5"}
    # The paper's Figure 5: four solutions, all of them found by the complete solvers.
    for m in ("lambda-twist", "fischler-bolles", "iterative"):
        assert fig5[m]["n_solutions"] == 4 and fig5[m]["paper_solutions_found"] == 4, m
    # Kneip's solver misses the two that share its intermediate angle (documented in p3p).
    assert fig5["kneip"]["paper_solutions_found"] < 4
    cyl = [r for r in recs if r["group"] == "cylinder" and r["method"] == "lambda-twist"]

    def ratio(key: str, near: float, far: float) -> float:
        """Median over the triangles of key(near) / key(far)."""
        by = {(r["trial"], r["ratio"]): r[key] for r in cyl}
        return float(np.median([by[(t, near)] / by[(t, far)] for t in range(4)]))

    def med(key: str, s: float) -> float:
        return float(np.median([r[key] for r in cyl if r["ratio"] == s]))

    # Near the cylinder the true solution's companion approaches linearly in |s - 1| and the
    # first-order std grows like 1 / |s - 1|: a fifth of the distance, five times the std (to
    # first order; the bounds leave room for the second-order terms at s = 0.95 and 1.05).
    # (Outside the cylinder another solution can be nearer than the merging one, so the
    # companion is only followed inside.)
    assert 0.15 < ratio("companion_m", 0.99, 0.95) < 0.3
    for near, far in ((0.99, 0.95), (1.01, 1.05)):
        assert 3.5 < ratio("std_per_px_m", near, far) < 6.5
    assert med("std_per_px_m", 0.9) > 3 * med("std_per_px_m", 0.0)
    # The exact rays always give back the true pose.
    assert all(r["err_exact_m"] < 1e-3 for r in cyl)
    # The whole problem is not ambiguous (12 landmarks on the circle, camera on the
    # cylinder): resect returns a pose and its reported std matches the first-order one.
    for r in (r for r in recs if r["method"] == "resect"):
        assert r["returned"], r["error"]
        assert 0.5 < r["std_center_m"] / r["std_per_px_m"] < 2.0


def test_image_suite_base_photo_is_solved_and_scored(quick_report: Path):
    recs = [r for r in regress.load(quick_report)["records"] if r["suite"] == "image"]
    assert [r["group"] for r in recs] == ["base: base"]
    r = recs[0]
    assert r["valid_fraction"] > 0.99
    assert r["returned"] and r["success"], r["error"]
    # The truth is the rendered pose; the error must be within the reported uncertainty
    # (4 sigma: one photo, six axes).
    assert all(abs(r[f"z_{a}"]) < 4.0 for a in ("x", "y", "z", "heading", "pitch", "roll"))


def test_image_options_defaults_are_the_suites_parameters():
    from dataclasses import asdict

    from georeg.regress_image import ImageOptions

    assert asdict(ImageOptions()) == SUITES["image"].params


@pytest.mark.shared_data
def test_image_suite_renders_the_shared_scene_when_present(tmp_path: Path):
    """With ../shared/data present the image suite also renders its Swellendam scene (the NGI
    tile in EPSG:4326 over SRTM in UTM 33S, solved in UTM 34S) and scores the photo against
    the pose it was rendered from; the bundled scene's records are unchanged by it."""
    from georeg import regress_image as ri

    if ri.shared_data_dir() is None:
        pytest.skip("../shared/data not present")
    kw = {"levels": "base", "size_px": (600, 400), "supersample": 2}
    recs = ri.run_image(1, 0, shared=True, **kw)
    assert [r["group"] for r in recs] == ["base: base", "swellendam base: base"]
    sample = ri.run_image(1, 0, shared=False, **kw)
    strip = ("runtime_s", "render_s")
    assert [{k: v for k, v in r.items() if k not in strip} for r in sample] == [
        {k: v for k, v in recs[0].items() if k not in strip}
    ]
    r = recs[1]
    assert r["scene"] == "swellendam" and r["valid_fraction"] > 0.99
    assert r["returned"] and r["success"], r["error"]
    # Within the reported uncertainty (4 sigma: one photo, six axes).
    assert all(abs(r[f"z_{a}"]) < 4.0 for a in ("x", "y", "z", "heading", "pitch", "roll"))
    # Its section names the scene.
    sec = ri.section_image(recs)
    assert any("swellendam" in t for t in sec.text)


def test_docs_page_plots_and_screenshot_exist():
    """docs/regress.md shows the report's plots and a Chromium screenshot of report.html; every
    image it links is there, a PNG, and the screenshot stays small (< 500 kB)."""
    docs = Path(__file__).resolve().parents[1] / "docs"
    md = (docs / "regress.md").read_text()
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", md)
    assert "regress/report.png" in links and len(links) >= N_PLOTS + 1
    for link in links:
        data = (docs / link).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", link
    assert (docs / "regress" / "report.png").stat().st_size < 500_000
