"""The facades run their numerics on one BLAS thread, scipy's own OpenBLAS included."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("threadpoolctl")

SCRIPT = """
import json, threadpoolctl
import optdesign
from optdesign._threads import single_blas_thread
with single_blas_thread():
    import scipy.linalg
    inside = threadpoolctl.threadpool_info()
after = threadpoolctl.threadpool_info()
print(json.dumps({"inside": [i["num_threads"] for i in inside if i["user_api"] == "blas"],
                  "after": [i["num_threads"] for i in after if i["user_api"] == "blas"],
                  "scipy": any("scipy" in i["filepath"] for i in inside)}))
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs 2 cores to tell one thread from many")
def test_single_blas_thread_limits_every_blas_library_and_restores():
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                         check=True, cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    d = json.loads(out.stdout)
    assert d["scipy"]
    assert d["inside"] and all(n == 1 for n in d["inside"])
    assert max(d["after"]) > 1          # restored afterwards: the user's setting is untouched
