"""The direct L-BFGS-B driver against scipy.optimize.minimize (the same routine: the same iterates)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from optdesign import _lbfgsb
from optdesign._lbfgsb import lbfgsb


def _quartic(A: np.ndarray):
    def f(x):
        return float(0.5 * x @ A @ x + np.sum(np.cos(3 * x)) + 0.1 * np.sum(x ** 4)), \
            A @ x - 3 * np.sin(3 * x) + 0.4 * x ** 3
    return f


CASES = [
    ("unbounded", None),
    ("boxed", [(-0.5, 0.5)] * 12),
    ("mixed", [(-0.3, None)] * 4 + [(None, 0.2)] * 4 + [(None, None)] * 2 + [(0.1, 0.1), (-np.inf, np.inf)]),
]


@pytest.mark.parametrize("name,bounds", CASES)
@pytest.mark.parametrize("maxiter", [3, 500])
def test_same_iterates_as_minimize(name, bounds, maxiter):
    rng = np.random.default_rng(len(name) + maxiter)
    A = rng.standard_normal((12, 12))
    f = _quartic(A @ A.T + 0.1 * np.eye(12))
    x0 = rng.standard_normal(12)
    calls = []

    def logged(x):
        calls.append(x.copy())
        return f(x)

    lo = hi = None
    if bounds is not None:
        lo = np.array([-np.inf if b[0] is None else b[0] for b in bounds])
        hi = np.array([np.inf if b[1] is None else b[1] for b in bounds])
    got = lbfgsb(logged, x0, lo, hi, maxiter=maxiter, gtol=1e-9)
    mine, calls = calls, []
    ref = minimize(logged, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": maxiter, "gtol": 1e-9})
    assert np.array_equal(got.x, ref.x)
    assert got.fun == ref.fun and got.nit == ref.nit and got.status == ref.status
    # the objective saw the same points (minimize evaluates x0 once more up front, cached after)
    assert len(mine) >= 2 and all(np.array_equal(a, b) for a, b in zip(mine, calls))
    if bounds is not None:
        assert np.all(got.x >= lo) and np.all(got.x <= hi)
    assert (got.status == 1) == (maxiter == 3)


def test_falls_back_to_minimize_when_the_routine_differs(monkeypatch):
    """Another scipy's routine (the check fails): minimize serves, with its own result."""
    monkeypatch.setattr(_lbfgsb, "_DIRECT_OK", None)
    monkeypatch.setattr(_lbfgsb, "_direct", lambda *a, **k: (_ for _ in ()).throw(TypeError("x")))
    assert _lbfgsb._check_direct() is False
    f = _quartic(np.eye(5) * 2.0)
    got = lbfgsb(f, np.ones(5), -1.0, 1.0)              # scalar limits broadcast
    ref = minimize(f, np.ones(5), jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * 5)
    assert _lbfgsb._DIRECT_OK is False
    assert np.array_equal(got.x, ref.x) and got.nit == ref.nit


def test_check_passes_on_this_scipy():
    """On the scipy the project installs, the fast path is the one taken."""
    assert _lbfgsb._check_direct() is True
