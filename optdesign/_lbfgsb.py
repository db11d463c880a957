"""L-BFGS-B without the per-iteration bookkeeping of ``scipy.optimize.minimize``.

The screened search of ``auto`` and the box searches of the relaxation run thousands of short
L-BFGS-B iterations on objectives that cost 50-100 us each; ``minimize``'s wrapper (the
scalar-function object's copies and equality tests, a result object per iteration) costs
about as much again. :func:`lbfgsb` drives scipy's own L-BFGS-B routine, the one
``minimize(method="L-BFGS-B")`` runs, directly: same routine, same calls, so the same iterates
to the last bit. The driver relies on the routine's interface of scipy >= 1.15, which is not
public: once per process it is checked against ``minimize`` on a small bounded problem, and
``minimize`` itself serves when the check fails (another scipy) -- slower, never different.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["LbfgsbResult", "lbfgsb"]

Array = NDArray[np.float64]
Objective = Callable[[Array], tuple[float, Array]]

#: Whether the direct driver matched ``minimize`` (None: not checked yet in this process).
_DIRECT_OK: bool | None = None


@dataclass(frozen=True)
class LbfgsbResult:
    """Where L-BFGS-B stopped: ``x``, its value ``fun``, iterations ``nit``, evaluations
    ``nfev`` and ``status`` (0 converged, 1 iteration or evaluation limit, 2 stopped otherwise,
    as ``scipy.optimize.OptimizeResult.status``)."""

    x: Array
    fun: float
    nit: int
    nfev: int
    status: int


def _limits(lower: Array | None, upper: Array | None, n: int) -> tuple[Array, Array]:
    """Lower and upper limits as (n,) float arrays, infinite where there is none."""
    lo = np.full(n, -np.inf) if lower is None else np.broadcast_to(np.asarray(lower, dtype=float), (n,))
    hi = np.full(n, np.inf) if upper is None else np.broadcast_to(np.asarray(upper, dtype=float), (n,))
    return lo, hi


def _direct(fun: Objective, x0: Array, lo: Array, hi: Array, maxiter: int, maxfun: int,
            ftol: float, gtol: float, maxcor: int, maxls: int) -> LbfgsbResult:
    """``scipy.optimize._lbfgsb_py._minimize_lbfgsb``'s loop with ``fun`` called as it is."""
    from scipy.optimize import _lbfgsb  # the routine minimize runs (scipy >= 1.15 interface)

    n = x0.size
    nbd = np.zeros(n, np.int32)
    low, up = np.zeros(n), np.zeros(n)
    has_lo, has_hi = np.isfinite(lo), np.isfinite(hi)
    low[has_lo], up[has_hi] = lo[has_lo], hi[has_hi]
    # 0 unbounded, 1 lower only, 2 both, 3 upper only (the routine's codes)
    nbd[has_lo & ~has_hi], nbd[has_lo & has_hi], nbd[~has_lo & has_hi] = 1, 2, 3
    x = np.clip(np.array(x0, dtype=np.float64), lo, hi)
    f, g = np.array(0.0), np.zeros(n)   # the routine's first request is f and g at x0
    nfev = 0
    m = int(maxcor)
    wa = np.zeros(2 * m * n + 5 * n + 11 * m * m + 8 * m, np.float64)
    iwa = np.zeros(3 * n, np.int32)
    task, ln_task = np.zeros(2, np.int32), np.zeros(2, np.int32)
    lsave, isave, dsave = np.zeros(4, np.int32), np.zeros(44, np.int32), np.zeros(29, np.float64)
    factr = ftol / np.finfo(float).eps
    nit = 0
    while True:
        _lbfgsb.setulb(m, x, low, up, nbd, f, g, factr, gtol, wa, iwa, task, lsave, isave, dsave,
                       maxls, ln_task)
        if task[0] == 3:                  # f and g wanted at x
            f, g = fun(x.copy())
            f, g = float(f), np.array(g, dtype=np.float64).reshape(n)
            nfev += 1
        elif task[0] == 1:                # a new iterate
            nit += 1
            if nit >= maxiter:
                task[0], task[1] = 5, 504
            elif nfev > maxfun:
                task[0], task[1] = 5, 502
        else:
            break
    status = 0 if task[0] == 4 else 1 if (nfev > maxfun or nit >= maxiter) else 2
    return LbfgsbResult(x, f, nit, nfev, status)


def _via_minimize(fun: Objective, x0: Array, lo: Array, hi: Array, maxiter: int, maxfun: int,
                  ftol: float, gtol: float, maxcor: int, maxls: int) -> LbfgsbResult:
    from scipy.optimize import Bounds, minimize

    res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=Bounds(lo, hi),
                   options={"maxiter": maxiter, "maxfun": maxfun, "ftol": ftol, "gtol": gtol,
                            "maxcor": maxcor, "maxls": maxls})
    return LbfgsbResult(np.asarray(res.x, dtype=float), float(res.fun), int(res.nit), int(res.nfev),
                        int(res.status))


def _check_direct() -> bool:
    """Whether the direct driver gives minimize's iterates on a bounded Rosenbrock problem
    (the routine's interface is that of this scipy)."""
    def rosen(x: Array) -> tuple[float, Array]:
        a, b = x[:-1], x[1:]
        f = float(np.sum(100.0 * (b - a * a) ** 2 + (1.0 - a) ** 2))
        g = np.zeros_like(x)
        g[:-1] = -400.0 * a * (b - a * a) - 2.0 * (1.0 - a)
        g[1:] += 200.0 * (b - a * a)
        return f, g

    x0 = np.array([-1.2, 1.0, 0.3, -0.5, 2.0])
    inf = np.inf
    lo, hi = np.array([-2.0, -inf, -1.0, -inf, 0.5]), np.array([2.0, 1.5, inf, inf, 0.9])
    args = (60, 15000, 2.220446049250313e-09, 1e-7, 10, 20)
    try:
        a = _direct(rosen, x0, lo, hi, *args)
    except Exception:  # noqa: BLE001 - another scipy's routine: use minimize
        return False
    b = _via_minimize(rosen, x0, lo, hi, *args)
    return bool(np.array_equal(a.x, b.x) and a.fun == b.fun and a.nit == b.nit and a.status == b.status)


def lbfgsb(fun: Objective, x0: Array, lower: Array | None = None, upper: Array | None = None,
           *, maxiter: int = 15000, maxfun: int = 15000, ftol: float = 2.220446049250313e-09,
           gtol: float = 1e-5, maxcor: int = 10, maxls: int = 20) -> LbfgsbResult:
    """Minimise ``fun`` (x -> (value, gradient)) from ``x0`` within ``lower <= x <= upper``
    (arrays or scalars, infinite entries or None: no limit) by L-BFGS-B.

    Options and result are those of ``scipy.optimize.minimize(fun, x0, jac=True,
    method="L-BFGS-B", bounds=Bounds(lower, upper), options=...)``, with the same iterates.
    """
    global _DIRECT_OK
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    lo, hi = _limits(lower, upper, x0.size)
    if _DIRECT_OK is None:
        _DIRECT_OK = _check_direct()
    run = _direct if _DIRECT_OK else _via_minimize
    return run(fun, x0, lo, hi, int(maxiter), int(maxfun), float(ftol), float(gtol), int(maxcor),
               int(maxls))
