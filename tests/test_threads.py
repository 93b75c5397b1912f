"""BLAS thread limits of the solve (georeg._threads)."""

from __future__ import annotations

import json
import os
import subprocess
import sys


def test_single_threaded_blas_also_limits_scipys_own_blas_loaded_later() -> None:
    # scipy ships an OpenBLAS of its own beside numpy's. A limit set up before scipy.linalg
    # was imported left scipy's threads spinning: a 244 x 244 REML step of the adjustment took
    # 165 ms instead of 10 on a busy 2-core machine. A fresh interpreter, with two BLAS
    # threads by default, so that the limit is visible on any machine.
    code = (
        "import json, sys\n"
        "from threadpoolctl import threadpool_info\n"
        "from georeg._threads import single_threaded_blas\n"
        "assert 'scipy.linalg' not in sys.modules\n"
        "@single_threaded_blas\n"
        "def inside():\n"
        "    from scipy.linalg import lapack  # as the adjustment does, lazily\n"
        "    return [(d['filepath'], d['num_threads']) for d in threadpool_info()\n"
        "            if d['user_api'] == 'blas']\n"
        "print(json.dumps(inside()))\n"
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    libs = json.loads(r.stdout)
    assert any("scipy" in path for path, _ in libs), libs
    assert all(n == 1 for _, n in libs), libs
