"""The cell's smooth rows assembled per pose for IPOPT, and compiled, against CasADi's own.

The truths: CasADi's automatic differentiation of the whole plan's rows (the symbolic
expression the NLP used before, ``rows(Q)``), central differences of the rows, and the
virtual machine's evaluation of the same per-pose functions (the compiled library must give
the same numbers, to 1e-12, with the same sparsity).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from optdesign.cell import parse_constraints  # noqa: E402
from optdesign.formats import cache  # noqa: E402
from optdesign.io import load_example  # noqa: E402
from optdesign.solvers.feasibility import cell_constraints, joint_box  # noqa: E402
from optdesign.kernels import compiled  # noqa: E402
from optdesign.solvers.nlp.ipopt import _pose_rows  # noqa: E402

M = 3


def _numbers(rows, funcs, x0, lam0):  # noqa: ANN001, ANN202
    """(g, Jacobian, triu Hessian of lam . g) of the plan x0 by the per-pose assembly and by
    CasADi's differentiation of the whole plan's rows."""
    n = rows.fn.size1_in(0)
    x, lam = ca.MX.sym("x", M * n), ca.MX.sym("lam", M * rows.lbg.size)
    g_vm, g, jac, hess, lbg, ubg = _pose_rows(funcs, x, M, n, rows)
    g_old, lbg_old, _ = rows(ca.reshape(x, n, M).T)
    g_old = ca.vec(ca.MX(g_old))
    new = ca.Function("new", [x, lam], [g, g_vm, jac, hess(lam)])
    old = ca.Function("old", [x, lam], [g_old, ca.jacobian(g_old, x),
                                        ca.triu(ca.hessian(ca.dot(lam, g_old), x)[0])])
    assert np.array_equal(lbg, lbg_old)
    return [np.asarray(ca.densify(v)) for v in new(x0, lam0)], \
        [np.asarray(ca.densify(v)) for v in old(x0, lam0)], jac.sparsity()


def _close(a, b) -> bool:  # noqa: ANN001
    return np.allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(b).max())))


def test_per_pose_rows_equal_casadi_on_the_whole_plan_and_central_differences() -> None:
    model = load_example("ur5-cell")
    rows = cell_constraints(model)
    lo, hi = joint_box(model)
    rng = np.random.default_rng(1)
    q = rng.uniform(lo, hi, size=(M, lo.size))
    x0, lam0 = q.reshape(-1), rng.normal(size=M * rows.lbg.size)
    (g, g_vm, J, H), (g_o, J_o, H_o), sp = _numbers(rows, rows._functions(), x0, lam0)
    assert _close(g, g_o) and _close(g_vm, g_o) and _close(J, J_o) and _close(H, H_o)
    # pose j's rows depend on pose j only: the Jacobian is block diagonal in its sparsity
    k, n = rows.lbg.size, lo.size
    rr, cc = np.nonzero(np.asarray(ca.DM(sp, 1)))
    assert np.array_equal(rr // k, cc // n)
    h = 1e-6
    fd = np.stack([(np.asarray(rows.fn(q[1] + h * e)) - np.asarray(rows.fn(q[1] - h * e))).ravel() / (2 * h)
                   for e in np.eye(n)], axis=1)
    assert np.allclose(J[k:2 * k, n:2 * n], fd, atol=1e-5 * max(1.0, np.abs(fd).max()))


@pytest.mark.slow          # a compile of a few seconds
@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no C compiler")
def test_compiled_rows_equal_the_virtual_machine(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    monkeypatch.delenv(compiled.COMPILE_ENV, raising=False)
    monkeypatch.setattr(compiled, "_BUILDS", {})
    arm = load_example("puma560")
    model = arm.with_setup(cell=parse_constraints(
        {"link_radius_m": 0.05, "plane": [{"name": "floor", "point_m": [0, 0, -0.3], "normal": [0, 0, 1]}],
         "tracker": {"position_m": [2.0, 0, 0.5], "range_m": [0.5, 4.0], "max_incidence_deg": 60,
                     "marker_axis": [1, 0, 0]}}, arm, "test [constraints]"))
    rows = cell_constraints(model)
    vm = rows._functions()
    funcs, stage = compiled.kernels(model, vm, now=True)
    assert stage == compiled.QUICK
    assert all(f.class_name() == "External" for f in funcs)
    for f, c in zip(vm, funcs):
        for i in range(f.n_out()):
            assert f.sparsity_out(i) == c.sparsity_out(i)
    lo, hi = joint_box(model)
    rng = np.random.default_rng(2)
    x0 = rng.uniform(lo, hi, size=(M, lo.size)).reshape(-1)
    lam0 = rng.normal(size=M * rows.lbg.size)
    (g, _, J, H), (g_o, J_o, H_o), _ = _numbers(rows, funcs, x0, lam0)
    assert _close(g, g_o) and _close(J, J_o) and _close(H, H_o)
    compiled.wait()
