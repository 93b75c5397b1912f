"""``georeg regress`` on a real ``dask.distributed`` cluster (threads, for speed): trials run as
futures, in chunks, and give the records of a run in one process -- every trial is seeded by
its suite's seed and its index -- and the same report; a chunk lost on the cluster is rerun in
the client."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from georeg import regress
from georeg.cli import main

pytest.importorskip("dask.distributed", reason="georeg[dask] is not installed")

#: Cheap suites whose runners nest their loops differently (per setting, then trial; per trial,
#: then setting; a trial-independent record once per run), a few trials each.
SUITES = ["ivc", "table1", "ive", "danger"]
TRIALS = 4


def _records_bytes(folder: Path) -> bytes:
    """records.json without the one wall-clock field (``runtime_s``) and the run's meta."""
    doc = json.loads((folder / "records.json").read_text())
    recs = [{k: v for k, v in r.items() if k != "runtime_s"} for r in doc["records"]]
    return json.dumps(recs, sort_keys=True).encode()


def _strip(res: dict) -> str:
    """In-memory records without ``runtime_s``, as canonical JSON text."""
    recs = [{k: v for k, v in r.items() if k != "runtime_s"} for r in res["records"]]
    return json.dumps(recs, sort_keys=True)


@pytest.fixture(scope="module")
def local_records() -> str:
    return _strip(regress.run(SUITES, trials=TRIALS, mode="quick"))


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as c:
        yield c


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("regress") / "local"
    args = [a for s in SUITES for a in ("--suite", s)]
    assert main(["regress", "--quick", "--no-progress", "--trials", str(TRIALS), *args,
                 "--out", str(out)]) == 0  # fmt: skip
    return out


def test_cli_on_a_scheduler_writes_the_records_of_a_local_run(cluster, local_run, tmp_path):
    out = tmp_path / "dask"
    args = [a for s in SUITES for a in ("--suite", s)]
    rc = main(["regress", "--quick", "--no-progress", "--trials", str(TRIALS), *args,
               "--scheduler", cluster.scheduler_address, "--out", str(out)])  # fmt: skip
    assert rc == 0
    assert _records_bytes(out) == _records_bytes(local_run)
    meta = json.loads((out / "records.json").read_text())["meta"]
    assert meta["dask"]["scheduler"] == cluster.scheduler_address
    assert meta["dask"]["chunks"] >= len(SUITES) and meta["dask"]["rerun_here"] == []
    # The same report files; report.md differs only in the lines naming times and Dask.
    for name in ("report.html", "report.md", "records.csv"):
        assert (out / name).is_file()
    md_local = (local_run / "report.md").read_text()
    md_dask = (out / "report.md").read_text()
    assert "Dask futures" in md_dask and "Dask futures" not in md_local
    for title in ("Section IV.C", "Table 1", "Section IV.E"):
        assert title in md_dask


@pytest.mark.parametrize("chunk", [1, 3])
def test_any_chunking_gives_byte_identical_records(cluster, local_records, chunk):
    res = regress.run(
        SUITES, trials=TRIALS, mode="quick", scheduler=cluster.scheduler_address, chunk=chunk
    )
    # Chunks of 1 trial: one future per trial; of 3: a partial last chunk.
    per_suite = -(-TRIALS // chunk)
    assert res["meta"]["dask"]["chunks"] == per_suite * len(SUITES)
    assert _strip(res).encode() == local_records.encode()
    # Trial numbers and seeds: trial i of a suite is seeded by the suite seed and i.
    for r in res["records"]:
        if r["suite"] == "ivc":
            assert r["seed"] == regress._suite_seed("ivc", 0) + r["trial"]


def test_progress_counts_every_trial_of_every_suite(cluster):
    seen: dict[str, list[tuple[int, int]]] = {}
    regress.run(
        ["ivc", "ive"],
        trials=3,
        mode="quick",
        scheduler=cluster.scheduler_address,
        chunk=1,
        progress=lambda s, d, t: seen.setdefault(s, []).append((d, t)),
    )
    for s in ("ivc", "ive"):
        assert [d for d, _ in seen[s]] == [1, 2, 3] and {t for _, t in seen[s]} == {3}


def test_a_chunk_lost_on_the_cluster_is_rerun_here(cluster, local_records, monkeypatch):
    """A chunk whose future fails (here: it raises on the worker) is rerun in this process, is
    named in the meta, and the records are still those of the local run."""
    from dask.distributed import get_worker

    real = regress.run_chunk

    def flaky(runner, start, count, seed, params):
        try:
            get_worker()
        except ValueError:  # not on a worker: the client's rerun
            return real(runner, start, count, seed, params)
        if runner == "ive" and start == 0:
            raise RuntimeError("worker lost (simulated)")
        return real(runner, start, count, seed, params)

    monkeypatch.setattr(regress, "run_chunk", flaky)
    res = regress.run(SUITES, trials=TRIALS, mode="quick", scheduler=cluster.scheduler_address)
    lost = res["meta"]["dask"]["rerun_here"]
    assert len(lost) == 1 and lost[0].startswith("ive[0:") and "simulated" in lost[0]
    assert _strip(res) == local_records


def test_workers_without_dask_or_bad_values_are_input_errors():
    with pytest.raises(regress.InputError, match="workers"):
        regress.run(["ivc"], trials=1, workers=0)
    with pytest.raises(regress.InputError, match="chunk"):
        regress.run(["ivc"], trials=1, workers=2, chunk=0)
