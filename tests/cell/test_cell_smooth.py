"""Smooth (CasADi) cell constraints against the exact numpy check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optdesign import load_example
from optdesign.cell import parse_constraints
from optdesign.cell.smooth import constraint_rows, sphere_chain
from optdesign.models import PlanarModel

ca = pytest.importorskip("casadi")


def _smooth(model, cell):
    q = ca.SX.sym("q", model.n_joints)
    g, lbg, ubg = cell.symbolic_constraints(model, q)
    names = [r[0] for r in constraint_rows(cell, model, q)]
    return ca.Function("g", [q], [g]), lbg, ubg, names, q, g


def _eval(fn, Q):
    return np.array(fn.map(Q.shape[0])(Q.T)).T.reshape(Q.shape[0], -1)


# the industrial cells hold more balls (thicker capsules, keep-out volumes): a little more conservative
@pytest.mark.parametrize("example, accepted", [("ur5-cell", 0.9), ("fanuc-lrmate200id-cell", 0.8),
                                               ("abb-irb1600-cell", 0.8)])
def test_smooth_feasible_implies_exact_feasible(example, accepted):
    m = load_example(example)
    fn, lbg, ubg, names, _, _ = _smooth(m, m.cell)
    lo, hi = m.cell.joint_bounds(m)
    gen = np.random.default_rng(5)
    Q = np.vstack([gen.uniform(lo, hi, (3000, 6)), m.cell.sample_feasible(m, 600, gen)])
    G = _eval(fn, Q)
    smooth_ok = np.all((G >= lbg - 1e-9) & (G <= ubg + 1e-9), axis=1)
    exact = m.cell.violations(m, Q)
    assert not np.any(smooth_ok & ~exact.feasible)
    # not uselessly conservative: most exactly feasible poses are accepted
    assert smooth_ok[exact.feasible].mean() > accepted
    # the keep-out rows (sphere chains) are conservative volume by volume
    for vol in m.cell.keepouts:
        rows = np.array([k == vol.name for k in names])
        ok = np.all(G[:, rows] >= lbg[rows] - 1e-9, axis=1)
        assert not np.any(ok & (exact.amounts[:, exact.names.index(vol.name)] > 0)), vol.name
    # the rows that are exact (planes on capsule ends, box, range, incidence) agree with the
    # exact check constraint by constraint
    for name in [n for n in ("table", "wall", "marker_box", "tracker_range", "incidence") if n in exact.names]:
        rows = np.array([k == name for k in names])
        bad = np.any((G[:, rows] < lbg[rows] - 1e-6) | (G[:, rows] > ubg[rows] + 1e-6), axis=1)
        assert np.array_equal(bad, exact.amounts[:, exact.names.index(name)] > 0), name


def test_exact_rows_equal_the_violation_amounts():
    m = load_example("ur5-cell")
    fn, lbg, ubg, names, _, _ = _smooth(m, m.cell)
    Q = m.random_poses(500, 2)
    G = _eval(fn, Q)
    v = m.cell.violations(m, Q)
    for name in ("table", "wall"):
        rows = np.array([k == name for k in names])
        assert np.allclose(np.maximum(-G[:, rows].min(axis=1), 0.0), v.amounts[:, v.names.index(name)])
    box = np.array([k == "marker_box" for k in names])
    over = np.maximum(np.maximum(lbg[box] - G[:, box], G[:, box] - ubg[box]), 0).max(axis=1)
    assert np.allclose(over, v.amounts[:, v.names.index("marker_box")])


def test_smooth_rows_have_the_finite_difference_gradient():
    m = load_example("ur5-cell")
    fn, _, _, _, q, g = _smooth(m, m.cell)
    jac = ca.Function("J", [q], [ca.jacobian(g, q)])
    x = m.cell.sample_feasible(m, 3, np.random.default_rng(1))
    h = 1e-6
    for xk in x:
        J = np.array(jac(xk))
        fd = np.column_stack([(np.array(fn(xk + h * e)) - np.array(fn(xk - h * e))).ravel() / (2 * h)
                              for e in np.eye(6)])
        assert np.allclose(J, fd, atol=1e-5)


def test_planar_cell_smooth_against_exact():
    m = PlanarModel([1.0, 0.8, 0.6], [-2.5] * 3, [2.5] * 3, 1e-4, name="arm3")
    cell = parse_constraints({
        "link_radius_m": 0.08,
        "plane": [{"name": "floor", "point_m": [0, -0.6, 0], "normal": [0, 1, 0], "clearance_m": 0.02}],
        "tracker": {"position_m": [3, 1, 0], "range_m": [0.5, 4], "max_incidence_deg": 60,
                    "marker_axis": [1, 0, 0], "line_of_sight": True},
        "self_collision": {"skip_adjacent": 1}}, m, "test")
    fn, lbg, ubg, _, _, _ = _smooth(m, cell)
    Q = m.random_poses(4000, 3)
    G = _eval(fn, Q)
    ok = np.all((G >= lbg - 1e-9) & (G <= ubg + 1e-9), axis=1)
    ex = cell.feasible(m, Q)
    assert ok.any() and not np.any(ok & ~ex)
    assert ok[ex].mean() > 0.8


def test_sphere_chain_covers_the_capsule():
    # every point of a capsule's surface is inside some ball of the chain
    L, r = 0.43, 0.05
    count, R = sphere_chain(L, r, 1.1)
    assert R <= 1.1 * r + 1e-12
    centres = np.linspace(0, L, count)
    x = np.linspace(-r, L + r, 4001)
    # the capsule's radius at x along the axis (the end caps are half balls)
    rad = np.where(x < 0, np.sqrt(np.maximum(r * r - x * x, 0)),
                   np.where(x > L, np.sqrt(np.maximum(r * r - (x - L) ** 2, 0)), r))
    covered = np.min((x[:, None] - centres[None]) ** 2 + rad[:, None] ** 2, axis=1) <= R * R + 1e-15
    assert covered.all()
    assert sphere_chain(1.0, 0.0, 1.1) == (0, 0.0)
    with pytest.raises(ValueError):
        constraint_rows(load_example("ur5-cell").cell, load_example("ur5-cell"), ca.SX.sym("q", 6), 1.0)
    assert math.isfinite(R)


@pytest.mark.parametrize("example", ["ur5", "ur5-urdf", "ur5-mdh", "puma560", "paper-6dof"])
def test_symbolic_joint_positions_equal_the_numpy_points(example):
    m = load_example(example)
    q = ca.SX.sym("q", m.n_joints)
    fn = ca.Function("P", [q], [m.symbolic_joint_positions(q)])
    Q = m.random_poses(5, 9)
    P = np.asarray(m.joint_positions(Q))
    for k in range(5):
        assert np.allclose(np.array(fn(Q[k])).T, P[k], atol=1e-12)


def test_ipopt_with_the_smooth_rows_returns_an_exactly_feasible_optimum():
    # push the marker as low as the cell allows: the optimum sits on active constraints
    m = load_example("ur5-cell")
    fn, lbg, ubg = m.cell.constraint_function(m)
    q = ca.SX.sym("q", 6)
    marker_z = m.symbolic_joint_positions(q)[2, -1]
    lo, hi = m.cell.joint_bounds(m)
    solver = ca.nlpsol("s", "ipopt", {"x": q, "f": marker_z, "g": fn(q)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10})
    starts = m.cell.sample_feasible(m, 200, np.random.default_rng(3))
    best_sampled = m.measure(starts)[:, 2].min()
    sols = []
    for x0 in starts[np.argsort(m.measure(starts)[:, 2])[:3]]:
        sol = solver(x0=x0, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
        if solver.stats()["success"]:
            sols.append(np.array(sol["x"]).ravel())
    assert sols
    x = np.array(sols)
    z = m.measure(x)[:, 2]
    assert m.cell.feasible(m, x).all()  # within FEASIBILITY_TOL, as IPOPT leaves active rows
    assert z.min() < best_sampled - 1e-3
    assert z.min() >= m.cell.marker_box.lower[2] - 1e-6
