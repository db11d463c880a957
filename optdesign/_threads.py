"""One BLAS thread for optdesign's numerics.

Every dense product in optdesign is small (p ~ 10-50 parameters, Newton systems of a few
hundred), where BLAS threads only add overhead; on a busy or shared machine (or under
pytest-xdist) they spin against other processes and made the same calls 10-100x slower
(measured on 2 cores: ``design("paper-6dof", method="relax", criterion="A")`` took 19 s
with default OpenBLAS threading and 1.8 s with one thread). The facades (design, select)
run under :func:`single_blas_thread`; the user's own code keeps its setting.
"""

from __future__ import annotations

import functools
from contextlib import contextmanager
from typing import Any, Callable, Iterator, TypeVar

__all__ = ["single_blas_thread", "with_single_blas_thread"]

F = TypeVar("F", bound=Callable[..., Any])


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the enclosed block numerics with one BLAS thread (threadpoolctl, when installed).

    Every product here is small (p ~ 10-50, Newton systems of a few hundred), where BLAS
    threads only add overhead; on a busy or shared machine (or under pytest-xdist) they
    spin against other processes and made the same calls 10-100x slower (measured on
    2 cores). Without threadpoolctl this does nothing.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional speed-up
        yield
        return
    # threadpoolctl limits the BLAS libraries loaded when the block starts; scipy ships its
    # own OpenBLAS, loaded on first use, so load it now or it would keep its threads.
    import scipy.linalg  # noqa: F401

    with threadpool_limits(1, user_api="blas"):
        yield


def with_single_blas_thread(fn: F) -> F:
    """Decorator form of :func:`single_blas_thread`."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with single_blas_thread():
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]
