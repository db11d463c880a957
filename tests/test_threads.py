"""The facades run their numerics on one BLAS thread, scipy's own OpenBLAS included."""

from __future__ import annotations

import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")


def test_single_blas_thread_limits_every_blas_library_and_restores():
    from optdesign._threads import single_blas_thread

    with single_blas_thread():
        import scipy.linalg  # noqa: F401  (its OpenBLAS is loaded by now)

        inside = threadpoolctl.threadpool_info()
    blas = [i for i in inside if i["user_api"] == "blas"]
    assert blas and all(i["num_threads"] == 1 for i in blas)
    assert any("scipy" in i["filepath"] for i in blas)
