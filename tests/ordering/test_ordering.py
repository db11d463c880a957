"""Ordering the measuring run: exact DP vs brute force, LKH-3 vs the DP and vs NN + 2-opt, safe moves."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import optdesign
from optdesign.bench.ordering import nearest_neighbour_2opt
from optdesign.errors import InvalidInputError, PlanError
from optdesign.motion import Motion, move_time, time_matrix
from optdesign.ordering import order_plan
from optdesign.ordering.safe import _samples, check_step_m, lever_arms
from optdesign.ordering.tsp import held_karp, lkh, route_cost

VARIANTS = [(True, True), (True, False), (False, False)]  # (home, closed)


def _matrix(model: optdesign.KinematicModel, m: int, seed: int, home: bool) -> np.ndarray:
    q = model.random_poses(m + home, np.random.default_rng(seed))
    return time_matrix(q, model.motion)


def _brute(C: np.ndarray, home: bool, closed: bool) -> float:
    P = C.shape[0] - home
    return min(route_cost(C, np.array(p), home, closed) for p in itertools.permutations(range(P)))


@pytest.mark.parametrize("home, closed", VARIANTS)
@pytest.mark.parametrize("m", [1, 2, 3, 5, 7])
def test_held_karp_is_the_brute_force_optimum(m: int, home: bool, closed: bool) -> None:
    ur5 = optdesign.load_example("ur5")
    for seed in range(3):
        C = _matrix(ur5, m, seed, home)
        order, cost = held_karp(C, home, closed)
        assert sorted(order.tolist()) == list(range(m))
        assert cost == pytest.approx(route_cost(C, order, home, closed), abs=1e-12)
        assert cost == pytest.approx(_brute(C, home, closed), abs=1e-12)


@pytest.mark.parametrize("home, closed", VARIANTS)
@pytest.mark.parametrize("robot", ["ur5", "puma560"])
def test_lkh_within_one_percent_of_the_exact_optimum(robot: str, home: bool, closed: bool) -> None:
    model = optdesign.load_example(robot)
    for m, seed in [(4, 0), (8, 1), (10, 2), (12, 3), (12, 4)]:
        C = _matrix(model, m, seed, home)
        _, exact = held_karp(C, home, closed)
        order, heur = lkh(C, home, closed)
        assert sorted(order.tolist()) == list(range(m))
        assert heur == pytest.approx(route_cost(C, order, home, closed))
        assert heur <= 1.01 * exact + 1e-12


@pytest.mark.parametrize("home, closed", VARIANTS)
def test_lkh_never_worse_than_nearest_neighbour_and_2opt(home: bool, closed: bool) -> None:
    model = optdesign.load_example("puma560")
    for m, seed in [(20, 0), (30, 1), (45, 2)]:
        C = _matrix(model, m, seed, home)
        nn = nearest_neighbour_2opt(C, home, closed)
        assert sorted(nn.tolist()) == list(range(m))
        _, heur = lkh(C, home, closed)
        assert heur <= route_cost(C, nn, home, closed) + 1e-9


def test_order_plan_result_adds_up() -> None:
    ur5 = optdesign.load_example("ur5")
    mo = ur5.motion
    q = ur5.random_poses(9, 5)
    res = order_plan(ur5, optdesign.Plan(q, ur5.joint_names, robot="ur5"))
    assert res.status == "optimal" and res.solver == "held-karp"
    assert np.array_equal(res.plan.q, q[res.order]) and sorted(res.order.tolist()) == list(range(9))
    # The moves, by hand: home -> poses in order -> home, at the shipped speeds.
    path = [mo.home, *q[res.order], mo.home]
    times = [move_time(a, b, mo) for a, b in zip(path[:-1], path[1:])]
    assert [m.time_s for m in res.moves] == pytest.approx(times)
    assert res.moves[0].start == -1 and res.moves[-1].end == -1
    assert res.total_time_s == pytest.approx(sum(times) + 9 * mo.measure_time_s)
    given = [mo.home, *q, mo.home]
    designed = sum(move_time(a, b, mo) for a, b in zip(given[:-1], given[1:])) + 9 * mo.measure_time_s
    assert res.designed_time_s == pytest.approx(designed)
    # Optimal: no order of the 9 poses is quicker (brute force over 9! would be slow: check 2000 random ones).
    rng = np.random.default_rng(0)
    for _ in range(2000):
        p = rng.permutation(9)
        walk = [mo.home, *q[p], mo.home]
        assert sum(move_time(a, b, mo) for a, b in zip(walk[:-1], walk[1:])) >= sum(times) - 1e-9
    _, _, arrive = res.route()
    assert arrive[-1] == pytest.approx(res.total_time_s)


def test_open_runs() -> None:
    ur5 = optdesign.load_example("ur5")
    q = ur5.random_poses(6, 1)
    closed = order_plan(ur5, q)
    opened = order_plan(ur5, q, open_path=True)
    assert opened.moves[0].start == -1 and opened.moves[-1].end >= 0 and len(opened.moves) == 6
    assert opened.total_time_s <= closed.total_time_s
    free = order_plan(ur5.with_setup(motion=ur5.motion.replace(home=None)), q)
    assert len(free.moves) == 5 and free.home is None
    mo = ur5.motion
    best = min(sum(move_time(a, b, mo) for a, b in zip(q[list(p)][:-1], q[list(p)][1:]))
               for p in itertools.permutations(range(6)))
    assert free.move_time_s == pytest.approx(best)


def test_lkh_path_for_larger_plans() -> None:
    puma = optdesign.load_example("puma560")
    q = puma.random_poses(30, 2)
    res = order_plan(puma, q)
    assert res.status == "converged" and res.solver == "lkh"
    assert np.array_equal(res.plan.q, q[res.order])
    assert res.total_time_s <= res.designed_time_s


def test_bad_input() -> None:
    ur5 = optdesign.load_example("ur5")
    q = ur5.random_poses(4, 0)
    with pytest.raises(PlanError, match="for robot 'puma560'"):
        order_plan(ur5, optdesign.Plan(q, ur5.joint_names, robot="puma560"))
    with pytest.raises(PlanError, match="columns"):
        order_plan(ur5, q[:, :3])
    with pytest.raises(InvalidInputError, match="no axis speeds"):
        order_plan(ur5.with_setup(motion=None), q)
    with pytest.raises(InvalidInputError, match="home pose is outside the joint limits"):
        order_plan(ur5, q, home=[4.0, 0, 0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="solver"):
        order_plan(ur5, q, solver="fast")


# -- safe moves, with a cell of our own: a box of joint space is forbidden ---------------------------
class BoxCell:
    """Forbids the open box lo < q < hi of joint space (the cell interface: feasible(model, q))."""

    def __init__(self, lo: list[float], hi: list[float], radius: float = 0.01) -> None:
        self.lo, self.hi, self.link_radius_m = np.array(lo), np.array(hi), radius

    def feasible(self, model: object, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        return ~np.all((q > self.lo) & (q < self.hi), axis=1)


def _crosses(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether segment a-b enters the open box (slab method, exact)."""
    t0, t1 = 0.0, 1.0
    for x, y, l, h in zip(a, b, lo, hi):
        d = y - x
        if abs(d) < 1e-15:
            if not (l < x < h):
                return False
            continue
        ta, tb = sorted(((l - x) / d, (h - x) / d))
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 < t1


def _arm(cell: BoxCell, home: list[float] | None = None) -> optdesign.KinematicModel:
    m = optdesign.load_example("paper-2dof")
    return m.with_setup(cell=cell, motion=Motion(max_velocity=[1.0, 0.5], home=home))


def test_unsafe_moves_get_via_poses_and_the_route_avoids_the_box() -> None:
    cell = BoxCell([-0.4, -0.4], [0.4, 0.4])
    model = _arm(cell, home=[-1.0, -1.0])
    # Poses around the box: several straight moves between them cross it.
    q = np.array([[1.0, 1.0], [0.0, 0.9], [1.0, 0.0], [-0.9, 0.0], [0.0, -0.9], [0.9, -0.9]])
    res = order_plan(model, q)
    assert res.status == "optimal"
    qs, kinds, _ = res.route()
    for a, b in zip(qs[:-1], qs[1:]):  # every leg, sampled far finer than the checker does
        s = np.linspace(0, 1, 4001)[:, None]
        assert cell.feasible(model, a + s * (b - a)).all()
    given = np.concatenate([[model.motion.home], q])
    for mv in res.moves:
        a, b = given[mv.start + 1], given[mv.end + 1]
        assert mv.needs_via == _crosses(a, b, cell.lo, cell.hi)
    # The designed order home -> 1 -> ... crosses the box at once: its via poses cost time.
    assert _crosses(model.motion.home, q[0], cell.lo, cell.hi)
    assert res.designed_time_s > res.total_time_s


def test_a_move_forced_through_the_box_gets_a_via() -> None:
    cell = BoxCell([-0.3, -0.3], [0.3, 0.3])
    model = _arm(cell, home=[-1.0, -1.0])
    res = order_plan(model, np.array([[1.0, 1.0]]))  # home -> (1, 1) -> home: both cross the box
    assert [m.needs_via for m in res.moves] == [True, True]
    straight = 2 * move_time([-1.0, -1.0], [1.0, 1.0], model.motion)
    assert res.move_time_s > straight
    assert "2 move(s) go through via poses" in res.format_table()


def test_no_safe_order_is_a_status_not_an_order() -> None:
    wall = BoxCell([-0.2, -4.0], [0.2, 4.0])  # q1 cannot cross zero at any q2
    model = _arm(wall, home=None)
    res = order_plan(model, np.array([[-1.0, 0.0], [1.0, 0.5], [-1.5, 1.0]]))
    assert res.status == "infeasible" and "no safe" in res.message and not np.isfinite(res.total_time_s)
    inside = order_plan(_arm(BoxCell([-0.5, -0.5], [0.5, 0.5])), np.array([[-1.0, 0.0], [0.1, 0.1]]))
    assert inside.status == "infeasible" and "pose(s) 2" in inside.message
    with pytest.raises(InvalidInputError, match="home pose violates"):
        order_plan(_arm(BoxCell([-0.5, -0.5], [0.5, 0.5])), np.array([[-1.0, 0.0]]), home=[0.0, 0.0])


def test_thin_obstacles_are_not_missed() -> None:
    # An obstacle thinner in joint space than a coarse sampling would see.
    model = _arm(BoxCell([0.49, -4.0], [0.51, 0.5], radius=0.02), home=None)
    res = order_plan(model, np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert res.moves[0].needs_via


def test_samples_bound_the_travel_of_every_arm_point() -> None:
    ur5 = optdesign.load_example("ur5")
    lev = lever_arms(ur5)
    step = 0.05
    rng = np.random.default_rng(3)
    a, b = ur5.random_poses(6, rng), ur5.random_poses(6, rng)
    counts = _samples(b - a, lev, step)
    for qa, qb, k in zip(a, b, counts):
        s = np.linspace(0, 1, 20 * (k + 1) + 1)[:, None]
        pts = ur5.joint_positions(qa + s * (qb - qa))
        # Between two check samples (k + 1 intervals), no arm point travels more than the step.
        travel = np.linalg.norm(np.diff(pts, axis=0), axis=2)  # (20 (k + 1), points)
        per_interval = np.add.reduceat(travel, np.arange(0, travel.shape[0], 20), axis=0)
        assert per_interval.max() <= step


def test_the_fixed_step_checks_exactly_its_grid() -> None:
    """segments_safe (a coarse pass, then the rest) says what checking every sample t / n says."""
    from optdesign.ordering.safe import safety_of, segments_safe

    model = optdesign.load_example("ur5-cell")
    safe, lev, step = safety_of(model), lever_arms(model), check_step_m(model)
    rng = np.random.default_rng(5)
    feas = model.cell.sample_feasible(model, 40, rng)
    qa = np.concatenate([feas[:30], model.random_poses(10, rng)])
    qb = np.concatenate([feas[10:40], model.random_poses(10, rng)])
    n = _samples(qb - qa, lev, step) + 1
    each = np.array([safe(model, a + (np.arange(1, k) / k)[:, None] * (b - a)).all() if k > 1 else True
                     for a, b, k in zip(qa, qb, n)])
    assert each.any() and not each.all()
    np.testing.assert_array_equal(segments_safe(model, safe, qa, qb, lev, step), each)


def test_check_step_from_the_capsule_radius() -> None:
    m = _arm(BoxCell([0, 0], [0.1, 0.1], radius=0.04))
    assert check_step_m(m) == pytest.approx(0.02)
    assert check_step_m(optdesign.load_example("ur5")) > 0


def test_order_plan_is_reexported() -> None:
    assert optdesign.order_plan is order_plan


def test_joint_traces_visit_every_pose_within_the_axis_limits() -> None:
    from optdesign.ordering.plot import joint_traces

    puma = optdesign.load_example("puma560")
    res = order_plan(puma, puma.random_poses(5, 4))
    t, q = joint_traces(res, samples_per_move=400)
    mo = puma.motion
    assert np.allclose(q[0], mo.home) and np.allclose(q[-1], mo.home)
    assert t[-1] == pytest.approx(res.total_time_s)
    for pose in res.plan.q:  # the robot stands at each pose for measure_time_s
        at = np.flatnonzero(np.all(np.isclose(q, pose), axis=1))
        assert at.size >= 2 and t[at].max() - t[at].min() == pytest.approx(mo.measure_time_s)
    dt = np.diff(t)
    moving = dt > 0
    vel = np.abs(np.diff(q, axis=0)[moving]) / dt[moving][:, None]
    assert np.all(vel <= mo.max_velocity * (1 + 1e-6))


def test_route_picture(tmp_path) -> None:  # noqa: ANN001
    pytest.importorskip("matplotlib")
    from optdesign.ordering.plot import plot_route

    ur5 = optdesign.load_example("ur5")
    res = order_plan(ur5, optdesign.Plan(ur5.random_poses(4, 0), ur5.joint_names))  # a plan naming no robot
    pic = plot_route(res, tmp_path / "r.svg")
    assert pic.path.stat().st_size > 0 and len(pic.data["arrival_s"]) == 4
    assert pic.data["arrival_s"] == sorted(pic.data["arrival_s"])
    assert pic.data["pose_numbers"] == [int(k) + 1 for k in res.order] and pic.data["robot"] == "ur5"
    text = (tmp_path / "r.svg").read_text()
    assert "ur5: 4 poses" in text  # the title names the robot the plan was ordered for


def test_moves_ignore_the_measurement_only_parts_of_a_cell() -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Cell:
        """Collision: the box |q| < 0.2; measuring: the marker region |q1| > 0.5 (a non-convex set)."""

        marker_box: object = "on"
        link_radius_m: float = 0.01

        def feasible(self, model: object, q: np.ndarray) -> np.ndarray:
            q = np.atleast_2d(q)
            ok = ~np.all(np.abs(q) < 0.2, axis=1)
            return ok & (np.abs(q[:, 0]) > 0.5) if self.marker_box is not None else ok

    model = _arm(Cell(), home=None)  # type: ignore[arg-type]
    res = order_plan(model, np.array([[-1.0, 1.0], [1.0, 1.0]]))  # the move passes q1 = 0, off the marker region
    assert res.status == "optimal" and not res.moves[0].needs_via
    res = order_plan(model, np.array([[-1.0, 0.0], [1.0, 0.0]]))  # ... but not through the collision box
    assert res.moves[0].needs_via
    assert order_plan(model, np.array([[-1.0, 0.0], [0.3, 1.0]])).status == "infeasible"  # not measurable


def test_with_the_shipped_cell_every_leg_is_safe() -> None:
    from optdesign.cell import Cell
    from optdesign.ordering.safe import safety_of

    model = optdesign.load_example("ur5-cell")  # carries its own [motion] table
    assert isinstance(model.cell, Cell) and model.motion.home is not None
    q = model.cell.sample_feasible(model, 6, np.random.default_rng(12))
    res = order_plan(model, q)
    assert res.status == "optimal"
    assert res.via_moves  # this draw has a straight move that is not safe (found in the designed order or the run)
    safe = safety_of(model)
    qs, kinds, _ = res.route()
    assert kinds.count("via") == sum(m.via.shape[0] for m in res.moves)
    s = np.linspace(0, 1, 3000)[:, None]
    for a, b in zip(qs[:-1], qs[1:]):  # every leg, sampled far finer than the 5 mm of the checks
        assert safe(model, a + s * (b - a)).all()
    for mv in res.via_moves:  # ... and the straight move each via replaces is indeed unsafe
        given = np.concatenate([model.motion.home[None, :], q])
        a, b = given[mv.start + 1], given[mv.end + 1]
        assert not safe(model, a + s * (b - a)).all()


def test_repair_rounds_that_run_out_say_so(monkeypatch: pytest.MonkeyPatch) -> None:
    import optdesign.ordering as ordering

    cell = BoxCell([-0.4, -0.4], [0.4, 0.4])
    model = _arm(cell, home=[-1.0, -1.0])
    q = np.array([[1.0, 1.0], [0.0, 0.9], [1.0, 0.0], [-0.9, 0.0], [0.0, -0.9], [0.9, -0.9]])
    assert order_plan(model, q).status == "optimal"
    monkeypatch.setattr(ordering, "_MAX_REPAIRS", 1)  # one round: the order was found on unchecked costs
    res = order_plan(model, q)
    assert res.status == "converged" and "stopped after 1 rounds" in res.message
    qs, _, _ = res.route()
    s = np.linspace(0, 1, 4001)[:, None]
    for a, b in zip(qs[:-1], qs[1:]):  # still a safe run
        assert cell.feasible(model, a + s * (b - a)).all()


def test_without_elkai_large_plans_fail_in_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:  # noqa: ANN001
    import sys

    from optdesign.cli import main
    from optdesign.errors import SolverError

    puma = optdesign.load_example("puma560")
    q = puma.random_poses(14, 0)
    monkeypatch.setitem(sys.modules, "elkai", None)  # import elkai raises ImportError
    assert order_plan(puma, q[:12]).status == "optimal"  # the exact programme needs no elkai
    with pytest.raises(SolverError, match="needs elkai: pip install elkai"):
        order_plan(puma, q)
    optdesign.Plan(q, puma.joint_names, robot="puma560").to_csv(tmp_path / "p.csv")
    assert main(["order", str(tmp_path / "p.csv"), "--example", "puma560"]) == 2


def test_benchmark_table_takes_a_designed_order_without_a_safe_run() -> None:
    from optdesign.bench.ordering import markdown

    row = {"robot": "ur5-cell", "m": 30, "plan": "design(exchange)", "status": "converged", "designed_s": None,
           "ordered_s": 85.7, "nn2opt_s": 85.9, "measure_s": 60.0, "order_time_s": 17.2, "nn2opt_time_s": 16.0,
           "via_moves": 4}
    table = markdown({"rows": [row, {**row, "m": 20, "designed_s": 100.0}], "skipped": []}, 1e-3)
    lines = [ln for ln in table.splitlines() if ln.startswith("| ur5-cell")]
    assert "| n/a |" in lines[0] and "| 14.3 |" in lines[1]  # 1 - 85.7 / 100


@pytest.mark.parametrize("home, closed", VARIANTS)
def test_quick_lkh_orders_every_pose(home: bool, closed: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The short search of the repair rounds: a valid order, near the full search's; the public
    elkai call (one run) when its solver is not exposed."""
    import optdesign.ordering.tsp as tsp

    C = _matrix(optdesign.load_example("ur5"), 40, 3, home)
    _, full = lkh(C, home, closed)
    order, cost = lkh(C, home, closed, quick=True)
    assert sorted(order.tolist()) == list(range(40))
    assert cost == pytest.approx(route_cost(C, order, home, closed)) and full <= cost <= 1.05 * full
    monkeypatch.setattr(tsp, "_solve_quick", lambda Mi: None)
    order, cost = lkh(C, home, closed, quick=True)
    assert sorted(order.tolist()) == list(range(40)) and full <= cost <= 1.05 * full


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_order_with_via_poses_is_the_brute_force_optimum(seed: int) -> None:
    """With unsafe moves, the exact order is the least-time order over every permutation of the
    safe move times (each move checked and detoured through via poses, all of them resolved
    here, not lazily): brute force over 6! orders on the same checker's times."""
    from optdesign.ordering.safe import MoveChecker

    cell = BoxCell([-0.4, -0.4], [0.4, 0.4])
    model = _arm(cell, home=[-1.0, -1.0])
    rng = np.random.default_rng(seed)
    q = []
    while len(q) < 6:  # poses around the box: many straight moves between them cross it
        x = rng.uniform([-1.5, -1.5], [1.5, 1.5])
        if cell.feasible(model, x)[0]:
            q.append(x)
    q = np.array(q)
    res = order_plan(model, q, seed=seed)
    assert res.status == "optimal"
    nodes = np.concatenate([model.motion.home[None, :], q])
    checker = MoveChecker(model, nodes, model.motion, seed=seed)
    checker.resolve([(i, j) for i in range(7) for j in range(i + 1, 7)])
    assert np.any(checker.cost > checker.T + 1e-9)  # the case has moves that need detours
    best = min(route_cost(checker.cost, np.array(p), True, True) for p in itertools.permutations(range(6)))
    assert res.move_time_s == pytest.approx(best, rel=1e-12)
    assert route_cost(checker.cost, np.asarray(res.order), True, True) == pytest.approx(best, rel=1e-12)
