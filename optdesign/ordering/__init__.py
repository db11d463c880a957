"""The measuring run: order the poses of a plan for the least total time, with safe moves.

:func:`order_plan` takes a robot (its axis speeds and home pose from
:mod:`optdesign.motion`, its cell when it has one) and a plan, and returns an
:class:`OrderResult`: the plan in the order of least total time, each move
with its time and any via poses a safe move needed, and the time of the plan
as it was given. Small plans (up to :data:`~optdesign.ordering.tsp.EXACT_MAX`
poses) are ordered exactly (status ``optimal``); larger ones by LKH-3
(status ``converged``). A plan for which no safe order exists is returned with
status ``infeasible`` and a message saying why, never as an order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import Bool, Int, Str, validate_params
from .._validation import check_array, check_choice, check_int, readonly
from ..errors import InvalidInputError, PlanError
from ..limits import check_limit
from ..motion import Motion, check_home, motion_of, move_time
from ..plan import Plan
from .safe import MoveChecker, safety_of
from .tsp import EXACT_MAX, held_karp, lkh, route_cost

__all__ = ["order_plan", "OrderResult", "Move", "SOLVERS"]

#: ``solver=`` choices: "auto" (exact up to EXACT_MAX poses, else LKH), "exact", "lkh".
SOLVERS = ("auto", "exact", "lkh")
#: Above this many poses the exact programme would need too much memory and time.
_EXACT_HARD_MAX = 16


@dataclass(frozen=True, eq=False)
class Move:
    """One move of the run.

    Attributes
    ----------
    start, end : int
        Pose numbers in the *given* plan (0-based); -1 is the home pose.
    time_s : float
        Duration, via poses included.
    via : array (k, n)
        Poses passed through (not measured) because the straight move is not safe; empty when it is.
    """

    start: int
    end: int
    time_s: float
    via: NDArray[np.float64]

    @property
    def needs_via(self) -> bool:
        """Whether the straight move was unsafe and the move goes through via poses."""
        return self.via.shape[0] > 0


@dataclass(frozen=True, eq=False)
class OrderResult:
    """What :func:`order_plan` returns.

    Attributes
    ----------
    plan : Plan
        The poses in the run's order (the given plan when ``status`` is ``infeasible``).
    order : array (m,) of int
        ``plan.q == given.q[order]``.
    moves : tuple of Move
        Every move of the run, from home (if any) to the last pose or back home.
    status : {"optimal", "converged", "infeasible"}
        Proven least time (exact programme), the best LKH found, or no safe order.
    solver : str
        "held-karp", "lkh" or "none".
    move_time_s, measure_time_s, total_time_s : float
        Time moving, time at the poses (``measure_time_s`` per pose), their sum.
    designed_time_s : float
        Total time of the poses in the given order, with the same start, end and via rules.
    home : array (n,) or None
    open_path : bool
        Whether the run ends at its last pose rather than at home.
    message : str
    """

    plan: Plan
    order: NDArray[np.int64]
    moves: tuple[Move, ...]
    status: str
    solver: str
    move_time_s: float
    measure_time_s: float
    total_time_s: float
    designed_time_s: float
    home: NDArray[np.float64] | None
    open_path: bool
    message: str = ""
    joint_types: tuple[str, ...] = field(default=(), repr=False)
    motion: Motion | None = field(default=None, repr=False)

    @property
    def via_moves(self) -> tuple[Move, ...]:
        """The moves that needed via poses."""
        return tuple(m for m in self.moves if m.needs_via)

    @property
    def saved_fraction(self) -> float:
        """1 - total / designed time (the share of the run the ordering saves)."""
        d = self.designed_time_s
        return float(1.0 - self.total_time_s / d) if np.isfinite(d) and d > 0 else float("nan")

    def route(self) -> tuple[NDArray[np.float64], list[str], NDArray[np.float64]]:
        """Every pose the robot stops at, in order: poses (k, n), kinds ("home", "pose", "via"), arrival times (s).

        An arrival at a measured pose is followed by ``measure_time_s / m`` of dwell.
        """
        qs, kinds, times, _ = self._walk()
        return qs, kinds, times

    def route_poses(self) -> list[int | None]:
        """The number in the given plan (0-based) of each stop of :meth:`route`; None for home and via poses."""
        return self._walk()[3]

    def _walk(self) -> tuple[NDArray[np.float64], list[str], NDArray[np.float64], list[int | None]]:
        if not self.moves:
            return (self.plan.q.copy(), ["pose"] * self.plan.n_poses, np.zeros(self.plan.n_poses),
                    [int(i) for i in self.order])
        given = np.asarray(self.plan.q)[np.argsort(self.order)]  # back to the given numbering
        dwell = self.measure_time_s / max(self.plan.n_poses, 1)

        def pose(i: int) -> NDArray[np.float64]:
            return np.asarray(self.home) if i < 0 else given[i]

        first = self.moves[0].start
        qs, kinds, times, t = [pose(first)], ["home" if first < 0 else "pose"], [0.0], 0.0
        numbers: list[int | None] = [None if first < 0 else first]
        if first >= 0:
            t += dwell
        for mv in self.moves:
            legs = [qs[-1], *mv.via, pose(mv.end)]
            ends = ["via"] * len(mv.via) + ["home" if mv.end < 0 else "pose"]
            for a, b, kind in zip(legs[:-1], legs[1:], ends):
                # Leg by leg with the motion's times (they add up to the move's time).
                t += move_time(a, b, self.motion) if self.motion is not None else mv.time_s / len(ends)
                qs.append(np.asarray(b))
                kinds.append(kind)
                times.append(t)
            numbers += [None] * len(mv.via) + [None if mv.end < 0 else mv.end]
            if mv.end >= 0:
                t += dwell
        return np.array(qs), kinds, np.array(times), numbers

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, SI: times in s, poses in rad (m for prismatic joints)."""
        return {
            "status": self.status, "solver": self.solver, "message": self.message,
            "n_poses": self.plan.n_poses, "order": self.order.tolist(),
            "total_time_s": self.total_time_s, "move_time_s": self.move_time_s,
            "measure_time_s": self.measure_time_s, "designed_time_s": self.designed_time_s,
            "saved_fraction": self.saved_fraction, "open_path": self.open_path,
            "home": None if self.home is None else self.home.tolist(),
            "n_via_moves": len(self.via_moves),
            "motion": None if self.motion is None else self.motion.to_dict(),
            "moves": [{"from": m.start, "to": m.end, "time_s": m.time_s, "via": m.via.tolist()}
                      for m in self.moves],
            "plan": self.plan.to_dict(),
        }

    def format_table(self) -> str:
        """The run as text: one line per move (pose numbers 1-based, of the given plan), then the totals."""
        def name(i: int) -> str:
            return "home" if i < 0 else f"{i + 1}"

        lines = [f"status: {self.status} ({self.solver}){': ' + self.message if self.message else ''}"]
        if self.moves:
            lines.append("  move   from     to   time s  via")
            for k, m in enumerate(self.moves, start=1):
                via = f"{m.via.shape[0]} via pose(s)" if m.needs_via else ""
                lines.append(f"  {k:>4} {name(m.start):>6} {name(m.end):>6} {m.time_s:>8.3f}  {via}".rstrip())
        given = (f"as given: {self.designed_time_s:.3f} s" if np.isfinite(self.designed_time_s)
                 else "as given: no safe path found for one of its moves")
        lines.append(f"moving {self.move_time_s:.3f} s + measuring {self.measure_time_s:.3f} s = "
                     f"total {self.total_time_s:.3f} s ({given}"
                     + (f", {100 * self.saved_fraction:.1f}% saved)" if np.isfinite(self.saved_fraction) else ")"))
        if self.via_moves:
            lines.append(f"{len(self.via_moves)} move(s) go through via poses: the straight move is not safe.")
        return "\n".join(lines)


def _poses_of(model: Any, plan: Any) -> tuple[Plan, NDArray[np.float64]]:
    if isinstance(plan, Plan):
        if plan.robot and plan.robot != model.name:
            raise PlanError(f"The plan given to order_plan is for robot {plan.robot!r}, not {model.name!r}.")
        return plan, plan.check_for(model, "order_plan")
    q = model.check_plan(plan, "order_plan")
    return Plan(q, model.joint_names, robot=model.name, source="array"), q


def _infeasible(plan: Plan, q: NDArray[np.float64], motion: Motion, home: Any, open_path: bool,
                message: str, joint_types: tuple[str, ...]) -> OrderResult:
    m = q.shape[0]
    return OrderResult(plan, np.arange(m), (), "infeasible", "none", float("inf"), m * motion.measure_time_s,
                       float("inf"), float("inf"), home, open_path, message, joint_types, motion)


@validate_params({"open_path": Bool(), "seed": Int(0, None), "solver": Str(), "runs": Int(1, None)})
def order_plan(model: Any, plan: Any, *, home: Any = None, open_path: bool = False, seed: int = 0,
               motion: Motion | None = None, solver: str = "auto", runs: int = 10) -> OrderResult:
    """Order the poses of ``plan`` for the least total time of the measuring run.

    Parameters
    ----------
    model : KinematicModel
        The robot; its ``motion`` (axis speeds, home) and ``cell`` (safe moves) are used.
    plan : Plan or array (m, n)
        The poses, radians (metres for prismatic joints).
    home : array (n,), optional
        Start (and end) of the run, radians; default the motion's home pose. Without a
        home the run is an open path that starts and ends at poses.
    open_path : bool
        End at the last pose instead of returning home.
    seed : int
        Seed of the bounded search for via poses.
    motion : Motion, optional
        Axis speeds instead of the model's.
    solver : {"auto", "exact", "lkh"}
        Exact dynamic programme (up to 16 poses), LKH-3, or exact up to 12 poses then LKH-3.
    runs : int
        LKH runs (more: slower, rarely shorter).

    Returns
    -------
    OrderResult

    Raises
    ------
    InvalidInputError
        A plan for another robot or outside the limits, no axis speeds, a home pose outside
        the limits or the cell, a bad option.
    """
    from ..io import as_model

    model = as_model(model, "order_plan")  # a model, a robot file or an example name
    check_choice(solver, "solver", "order_plan", SOLVERS)
    seed = check_int(seed, "seed", "order_plan", 0)
    runs = check_int(runs, "runs", "order_plan", 1)
    given, q = _poses_of(model, plan)
    check_limit(q.shape[0], "MAX_ORDER_POSES", "the number of poses", "order_plan")
    mo = motion_of(model, motion)
    h = mo.home if home is None else check_array(home, "home", "order_plan").reshape(-1)
    if h is not None:
        if h.size != model.n_joints or not np.all(np.isfinite(h)):
            raise InvalidInputError(f"order_plan: the home pose must be {model.n_joints} finite numbers (rad).")
        check_home(model, h, "order_plan", safe=safety_of(model))
        h = readonly(h)
    m = q.shape[0]
    if solver == "exact" and m > _EXACT_HARD_MAX:
        raise InvalidInputError(f"order_plan: solver='exact' orders at most {_EXACT_HARD_MAX} poses; "
                                f"the plan has {m} (use 'auto' or 'lkh').")
    types = tuple(model.joint_types)
    if model.cell is not None:  # every pose must be measurable, not only safe
        from ..solvers.feasibility import feasible_rows  # each pose seen from its plan's station

        bad = np.flatnonzero(~feasible_rows(model, q, given.stations))
        if bad.size:
            return _infeasible(given, q, mo, h, open_path, "pose(s) " + ", ".join(str(k + 1) for k in bad[:10])
                               + " violate the cell's constraints: no safe order exists.", types)
    required = q if h is None else np.concatenate([h[None, :], q])
    checker = MoveChecker(model, required, mo, seed=seed)
    closed = h is not None and not open_path
    exact = solver == "exact" or (solver == "auto" and m <= EXACT_MAX) or m + (h is not None) < 3
    order, settled = _repaired_order(checker, h is not None, closed, exact, runs)
    moves = _moves(checker, order, h is not None, closed)
    off = 1 if h is not None else 0
    if checker.stuck:
        names = ", ".join(_name(i - off) for i in sorted(checker.stuck))
        return _infeasible(given, q, mo, h, open_path, f"no straight move out of {names} is safe (to any "
                           f"other pose or {checker.nodes.shape[0] - checker.R} via candidates): "
                           "no safe order found.", types)
    bad = [mv for mv in moves if not np.isfinite(mv.time_s)]
    if bad:
        return _infeasible(given, q, mo, h, open_path, f"no safe move from {_name(bad[0].start)} to "
                           f"{_name(bad[0].end)} was found (straight or through up to two via poses among "
                           f"{checker.nodes.shape[0] - 2} candidates), and no order avoids it.", types)
    meas = m * mo.measure_time_s
    move_t = float(sum(mv.time_s for mv in moves))
    designed = np.arange(m)
    checker.resolve(_edges(designed, h is not None, closed))
    designed_t = route_cost(checker.cost, designed, h is not None, closed) + meas
    src = f"{given.source} ordered" if given.source else "ordered"
    ordered = given.replace(q=q[order], source=src, robot=given.robot or model.name,  # checked for this robot
                            stations=None if given.stations is None else np.asarray(given.stations)[order])
    note = "" if settled else (f"stopped after {_MAX_REPAIRS} rounds of checking the moves an order uses; "
                               "every move of this run is checked, but a quicker order may exist.")
    return OrderResult(ordered, readonly(order), tuple(moves),
                       "optimal" if exact and settled else "converged", "held-karp" if exact else "lkh",
                       move_t, meas, move_t + meas, float(designed_t), h, bool(open_path), note, types, mo)


#: Rounds of order -> check the moves it uses -> order again, at most.
_MAX_REPAIRS = 50


def _repaired_order(checker: MoveChecker, home: bool, closed: bool, exact: bool,
                    runs: int) -> tuple[NDArray[np.int64], bool]:
    """Order on the current costs, check the moves the order uses, repeat until they are all checked.

    LKH runs a quick search per round while the checks change the costs (a round only has to
    find the moves to check), and ``runs`` full runs on costs that stopped changing: its order
    is final when every move it uses is checked.

    Unchecked costs are lower bounds (the straight move time), so with the exact solver the
    final order is the least-time order for the checked costs. Returns (order, settled):
    ``settled`` is False when the rounds ran out (the moves of the order are then checked,
    but the order was found on costs some of which it changed).
    """
    order = np.arange(checker.R - (1 if home else 0))
    # A quick LKH search while repairs may change the costs (some move unchecked), all ``runs`` on settled ones
    quick = not exact and runs > 1 and not checker.verified.all()
    for _ in range(_MAX_REPAIRS):
        if exact:
            order = held_karp(checker.cost, home, closed)[0]
        else:
            order = lkh(checker.cost, home, closed, runs=runs, quick=quick)[0]
        edges = [e for e in _edges(order, home, closed) if not checker.verified[e]]
        if not edges:
            if quick:  # settled on a one-run order: the full search on these costs decides
                quick = False
                continue
            return order, True
        checker.resolve(edges)
        quick = not exact and runs > 1
    checker.resolve(_edges(order, home, closed))
    return order, False


def _edges(order: NDArray[np.int64], home: bool, closed: bool) -> list[tuple[int, int]]:
    """The moves (node indices of the checker) of visiting the poses in ``order``."""
    off = 1 if home else 0
    nodes = [int(k) + off for k in order]
    if home:
        nodes = [0] + nodes + ([0] if closed else [])
    return list(zip(nodes[:-1], nodes[1:]))


def _name(i: int) -> str:
    return "home" if i < 0 else f"pose {i + 1}"


def _moves(checker: MoveChecker, order: NDArray[np.int64], home: bool, closed: bool) -> list[Move]:
    off = 1 if home else 0
    n = checker.nodes.shape[1]
    out = []
    for a, b in _edges(order, home, closed):
        via = checker.nodes[checker.via(a, b)] if not checker.direct_safe(a, b) else np.zeros((0, n))
        out.append(Move(a - off, b - off, float(checker.cost[a, b]), readonly(via)))
    return out
