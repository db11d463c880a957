"""The measuring cell in every method: NLP constraints, joint box, and the exact final check.

Every result of :func:`optdesign.design` passes through :func:`enforce_cell` (called once, in
the facade): the plan is checked exactly with ``cell.violations``; a plan with violating poses
is repaired (each violating pose exchanged against feasible poses drawn from the cell, the
feasible poses kept), and a plan that cannot be repaired is never returned as
``optimal``/``converged``. The NLP gets the cell's smooth, conservative constraint rows
(:func:`cell_constraints`) and the margin-shrunk joint box (:func:`joint_box`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .._station_choice import nearest_stations, station_count, violations_at
from ..models import CheckedCell
from ..result import CONVERGED, INFEASIBLE, OPTIMAL, SOLVER_ERROR, USER_LIMIT, Result

__all__ = ["joint_box", "cell_constraints", "CellRows", "feasible_rows", "repair", "enforce_cell",
           "widened_estimate", "REPAIR_CANDIDATES"]

Array = NDArray[np.float64]

#: Feasible poses drawn to replace the violating poses of a plan.
REPAIR_CANDIDATES = 2000

# One CellRows per (cell, model): the NLP's solver cache keys on the constraints callable,
# so the same callable must come back for the same cell.
_CACHE: dict[tuple[int, int], tuple[Any, Any, "CellRows | None"]] = {}


def joint_box(model: Any) -> tuple[Array, Array]:
    """The joint box a plan of ``model`` must stay in: the limits, shrunk by the cell's margins."""
    cell = model.cell
    if cell is None or not hasattr(cell, "joint_bounds"):
        return np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    lo, hi = cell.joint_bounds(model)
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


class CellRows:
    """``rows(Q) -> (g, lbg, ubg)`` on the symbolic (m, n) plan: the cell's smooth rows of one
    pose applied to every pose (the NLP's ``constraints``), with the same rows per pose for
    an NLP that assembles them itself (:meth:`per_pose`).

    :meth:`per_pose` gives three functions of one pose: the rows ``g(q)``, their Jacobian
    ``dg/dq`` (its sparsity CasADi's) and the upper triangle of the Hessian of ``lam . g``;
    compiled like the engine's pose kernels (:mod:`optdesign.kernels.compiled`: generated C, built once
    per robot + cell in the background, checked against the virtual machine when loaded),
    the virtual machine's until the library is ready.
    """

    def __init__(self, model: Any, fn: Any, lbg: Array, ubg: Array) -> None:
        self.model, self.fn, self.lbg, self.ubg = model, fn, lbg, ubg
        self._rows: tuple[list[Any], str | None] | None = None
        self._path: Any = None

    def __call__(self, Q: Any) -> tuple[Any, Array, Array]:
        import casadi as ca

        m = int(Q.shape[0])
        G = self.fn.map(m)(Q.T)                 # (k, m): pose j in column j
        return ca.reshape(G, -1, 1), np.tile(self.lbg, m), np.tile(self.ubg, m)

    def _functions(self) -> list[Any]:
        import casadi as ca

        n = int(self.fn.size1_in(0))
        q, lam = ca.SX.sym("q", n), ca.SX.sym("lam", self.lbg.size)
        g = self.fn(q)
        return [ca.Function("cell_g", [q], [g]),
                ca.Function("cell_jac_g", [q], [ca.jacobian(g, q)]),
                ca.Function("cell_hess_g", [q, lam], [ca.triu(ca.hessian(ca.dot(lam, g), q)[0])])]

    def per_pose(self) -> tuple[list[Any], str | None]:
        """([g, dg/dq, triu Hessian of lam . g] of one pose, the compiled stage or None)."""
        from ..kernels import compiled

        if self._rows is None:
            funcs = self._functions()
            self._path = compiled.library_path(self.model, [f.name() for f in funcs],
                                               repr(self.model.cell))
            self._rows = compiled.kernels(self.model, funcs, path=self._path)
        elif compiled.kernels_ready(self._path, self._rows[1]):
            self._rows = compiled.kernels(self.model, self._functions(), path=self._path,
                                          build=False)
        return self._rows


def cell_constraints(model: Any) -> "CellRows | None":
    """``constraints(Q) -> (g, lbg, ubg)`` on the symbolic (m, n) plan, from the cell's smooth
    rows of one pose applied to every pose (a :class:`CellRows`); None when the model has no
    cell (or no rows)."""
    cell = model.cell
    if cell is None or not hasattr(cell, "constraint_function"):
        return None
    key = (id(cell), id(model))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is cell and hit[1] is model:
        return hit[2]
    fn, lbg, ubg = cell.constraint_function(model)
    lbg, ubg = np.asarray(lbg, dtype=float).reshape(-1), np.asarray(ubg, dtype=float).reshape(-1)
    out = None if lbg.size == 0 else CellRows(model, fn, lbg, ubg)
    _CACHE[key] = (cell, model, out)           # keeps both alive: the ids stay theirs
    return out


#: The certificate's source in words when a cell restricts the poses.
FEASIBLE_SOURCE = "relaxation over the feasible poses of the cell (sampled + local search)"


def cell_candidates(model: Any, n: int, rng: Any) -> Array | None:
    """``n`` candidate poses drawn feasible from the model's cell (uniform, at and near the
    margin-shrunk limits, vertices: see :mod:`optdesign.cell.sampling`); None without a cell."""
    cell = model.cell
    if cell is None or not hasattr(cell, "sample_feasible"):
        return None     # a cell offering only ``feasible``: the candidates are filtered
    return np.asarray(cell.sample_feasible(model, int(n), rng), dtype=float)


def random_start(model: Any, m: int, rng: np.random.Generator) -> Array:
    """A random NLP start of m poses: feasible poses of the cell when there is one (IPOPT
    from an infeasible start spends its iterations on feasibility), else ``random_poses``."""
    q = cell_candidates(model, m, rng)
    return model.random_poses(m, rng) if q is None else q


def feasible_rows(model: Any, q: Array, stations: Any = None) -> NDArray[np.bool_]:
    """True for each pose of ``q`` the model's cell accepts (all True without a cell), each
    seen from its tracker station ``stations`` names (default the nearest)."""
    cell = model.cell
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if cell is None:
        return np.ones(q.shape[0], dtype=bool)
    if stations is not None:
        from .._station_choice import feasible_at

        return feasible_at(model, q, stations)
    return np.asarray(cell.feasible(model, q), dtype=bool).reshape(-1)


def cell_verdict(model: Any, q: Any, stations: Any = None) -> str | None:
    """None when plan ``q`` satisfies the model's cell (or there is none / no plan); else one
    sentence naming the violated constraints and the first violating pose."""
    cell = model.cell
    if cell is None or q is None:
        return None
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if not isinstance(cell, CheckedCell):         # a cell offering only ``feasible``
        bad = np.flatnonzero(~feasible_rows(model, q))
        return None if not bad.size else \
            f"{bad.size} of {q.shape[0]} poses of the plan violate the measuring cell; first pose {bad[0] + 1}"
    if stations is not None:
        from .._station_choice import violations_at

        v = violations_at(model, q, stations)
    else:
        v = cell.violations(model, q)
    if v.all_feasible:
        return None
    bad = np.flatnonzero(~v.feasible)
    counts = ", ".join(f"{k} ({n} poses)" for k, n in v.counts().items())
    return (f"{bad.size} of {v.n_poses} poses of the plan violate the measuring cell: {counts}; "
            f"first {v.describe(int(bad[0]))}")


def _feasible_draws(model: Any, cell: Any, n: int, gen: np.random.Generator) -> Array:
    """``n`` feasible poses: the cell's sampler, or uniform draws filtered by ``feasible``."""
    from ..errors import InvalidInputError

    if hasattr(cell, "sample_feasible"):
        return np.asarray(cell.sample_feasible(model, n, gen), dtype=float)
    lo, hi = joint_box(model)
    q = gen.uniform(lo, hi, size=(50 * n, lo.size))
    q = q[feasible_rows(model, q)][:n]
    if not q.shape[0]:
        raise InvalidInputError("No feasible pose found in the measuring cell.")
    return q


def _scores(crit: Any, base: Array, Mc: Array, scales: Array) -> Array:
    """Score (larger is better, -inf singular) of ``base + Mc[c]`` for every candidate c."""
    stack = base[None] + Mc
    if crit.name == "D":                       # batched: the ranking of log det M
        sign, ld = np.linalg.slogdet(stack)
        return np.where(sign > 0, ld, -np.inf)
    return np.array([crit.score(crit.value(M, scales)) for M in stack])


def repair(model: Any, q: Array, bad: NDArray[np.int64], crit: Any, rng: Any = None,
           n_candidates: int = REPAIR_CANDIDATES, prior: Any = None) -> Array:
    """``q`` with its poses ``bad`` replaced by feasible poses drawn from the cell.

    Each bad slot is filled greedily (the candidate that gives the best criterion with the
    other poses), then every replaced slot is exchanged again until no swap improves: a
    Fedorov exchange restricted to the replaced poses, against feasible candidates only.

    Raises
    ------
    InvalidInputError
        The cell yields too few feasible poses (from ``cell.sample_feasible``).
    """
    cell = model.cell
    gen = np.random.default_rng(rng)
    cand = _feasible_draws(model, cell, n_candidates, gen)
    Jc = np.asarray(model.weighted_jacobian(cand), dtype=float)
    Mc = np.einsum("kri,krj->kij", Jc, Jc)
    q = np.array(q, dtype=float)
    Jq = np.asarray(model.weighted_jacobian(q), dtype=float)
    Mq = np.einsum("kri,krj->kij", Jq, Jq)
    scales = np.asarray(model.param_scales, dtype=float)
    good = np.setdiff1d(np.arange(q.shape[0]), bad)
    M_rest = Mq[good].sum(axis=0)
    if prior is not None:                      # the exchange improves M0 + M(new)
        M_rest = M_rest + np.asarray(prior, dtype=float)
    p = M_rest.shape[0]
    # While the kept poses alone are singular, a small ridge lets the greedy fill compare.
    ridge = 1e-9 * max(1.0, float(np.trace(Mq.sum(axis=0)))) / p * np.eye(p)
    chosen: list[int] = []
    for _ in bad:
        base = M_rest + ridge + sum((Mc[c] for c in chosen), np.zeros((p, p)))
        chosen.append(int(np.argmax(_scores(crit, base, Mc, scales))))
    for _sweep in range(5):
        changed = False
        for s in range(len(chosen)):
            base = M_rest + sum((Mc[c] for t, c in enumerate(chosen) if t != s), np.zeros((p, p)))
            sc = _scores(crit, base, Mc, scales)
            b = int(np.argmax(sc))
            if b != chosen[s] and sc[b] > sc[chosen[s]] + 1e-12 * max(1.0, abs(sc[b])):
                chosen[s], changed = b, True
        if not changed:
            break
    q[bad] = cand[chosen]
    return q


def enforce_cell(problem: Any, res: Result) -> Result:
    """``res`` when its plan satisfies the model's cell; else the repaired plan, or no plan.

    The one exact check every method's result passes (see the module docstring). A plan
    that violates the cell is never returned as a plan: it is repaired against feasible
    poses of the cell (by ``problem``'s criterion, with its prior), or dropped (status
    ``infeasible``, the message names the violated constraints). The status of a repaired
    plan is decided by the facade's evaluation (:func:`optdesign._design.finish`).
    """
    model = problem.model
    cell = model.cell
    if cell is None or res.plan is None:
        return res
    from ..errors import InvalidInputError, OptdesignError

    q = np.asarray(res.plan.q, dtype=float)
    st = res.plan.stations if station_count(model) > 1 else None
    ok = feasible_rows(model, q, st)
    info = dict(res.info)
    if ok.all():
        info["cell"] = {"feasible": True, "repaired_poses": []}
        return replace(res, info=info)
    bad = np.flatnonzero(~ok)
    said = str(cell_verdict(model, q, st))
    counts = ((cell.violations(model, q) if st is None else violations_at(model, q, st)).counts()
              if isinstance(cell, CheckedCell) else {})
    info["cell"] = {"feasible": False, "violated": counts, "repaired_poses": []}
    if res.status not in (OPTIMAL, CONVERGED, USER_LIMIT):
        # Not a plan to repair (a Rule-2 seed, a pattern that ignores the cell): no plan.
        msg = res.message if "measuring cell" in res.message else f"{said}. {res.message}"
        return replace(res, plan=None, evaluation=None, info=info,
                       status=SOLVER_ERROR if res.status == SOLVER_ERROR else INFEASIBLE,
                       message=f"{msg} No plan is returned.")
    try:
        q2 = repair(model, q, bad, problem.criterion, rng=problem.seed, prior=problem.prior)
    except (InvalidInputError, OptdesignError) as e:
        status = INFEASIBLE if isinstance(e, InvalidInputError) else SOLVER_ERROR
        return replace(res, plan=None, evaluation=None, status=status, info=info,
                       message=f"{said}. No repair: {e} No plan is returned.")
    if st is not None:       # the repair's poses were drawn feasible from their nearest station
        st = np.array(st)
        st[bad] = nearest_stations(model, q2[bad])
    if not feasible_rows(model, q2, st).all():      # cannot happen: candidates are checked exactly
        return replace(res, plan=None, evaluation=None, status=SOLVER_ERROR, info=info,
                       message=f"{said}. The repair failed; no plan is returned.")
    info["cell"].update(feasible=True, repaired_poses=[int(b) + 1 for b in bad])
    plan = res.plan.replace(q=q2, source=f"{res.plan.source} (cell repair)", stations=st)
    # Not proven optimal any more until the facade's evaluation says so.
    status = CONVERGED if res.status == OPTIMAL else res.status
    return replace(res, plan=plan, evaluation=None, info=info, status=status,
                   message=f"{said}. Repaired: those poses were exchanged against "
                           f"{REPAIR_CANDIDATES} feasible poses of the cell.")


#: Feasible poses drawn beside the plan's for the widened estimate: the plan's own poses
#: already put it at the plan's value, and the larger of the old and new figures is kept
#: (measured on ur5-cell, 20 poses: 2000 poses cost 1.8 s, 500 cost 0.45 s).
EXTEND_CANDIDATES = 500
#: The seed of those poses: fixed, so that ``evaluate`` widens an estimate as ``design`` did.
EXTEND_SEED = 0

#: How the bound's source reads once the plan's poses have joined the sampled feasible poses.
EXTENDED_SOURCE = f"{FEASIBLE_SOURCE}, with the plan's poses"


def widened_estimate(model: Any, q: Array, b: Any, criteria: tuple[Any, ...],
                     prior: Any = None) -> Any:
    """The estimate ``b`` over sampled feasible poses, widened when plan ``q`` beats it.

    That estimate is the relaxation over the feasible poses found; the NLP, which moves
    along the cell's constraint boundaries, can find better poses than the sampling did, and
    the plan then "beats the bound" (an efficiency above 1, a bound that bounds nothing). The
    relaxation over the cell's candidates (fixed seed :data:`EXTEND_SEED`) *and the plan's
    poses*, with the prior fixed, is at least the plan's value, so the efficiency against it
    is at most 1; each criterion keeps the larger of the two figures (both estimate the
    optimum over the feasible set from below). The same plan always gives the same figure.
    """
    from .. import criteria as C
    from ..candidates import normalise
    from ..candidates.certificate import bounds_for, figures
    from ..candidates.relax import relax

    q = np.atleast_2d(np.asarray(q, dtype=float))
    k, p = q.shape[0], model.n_params
    M = C.information_matrix(model.weighted_jacobian(q))
    if prior is not None:
        M = M + prior
    scales = np.asarray(model.param_scales, dtype=float)
    beaten = [c for c in criteria if c.efficiency(c.value(M, scales), b, p) is None
              or c.efficiency(c.value(M, scales), b, p) > 1.0 + 1e-12]
    if not beaten:
        return b
    cand = cell_candidates(model, EXTEND_CANDIDATES, np.random.default_rng(EXTEND_SEED))
    q_c = q if cand is None else np.vstack([cand, q])
    Bn, scale = normalise(np.asarray(model.weighted_jacobian(q_c), dtype=float))
    P0 = None if prior is None else scale.information(prior) / k
    fig = {c: figures(Bn, relax(Bn, c, scales, tol=1e-7, prior=P0).weights, c, scales, prior=P0)
           for c in beaten}
    source = EXTENDED_SOURCE if prior is None else f"augmentation (prior information fixed), {EXTENDED_SOURCE}"
    new = scale.bounds(bounds_for(fig, p, k), source)
    return C.widest(b, C.Bounds(new.log_det_max, new.a_min, source, new.linear_min,
                                kind=C.ESTIMATE, scope=None if b is None else b.scope))


def is_user_poses(value: Any) -> bool:
    """True when a ``candidates`` option holds poses (an array or a Plan), not kind names."""
    if value is None or isinstance(value, str):
        return False
    if isinstance(value, (tuple, list)) and value and all(isinstance(v, str) for v in value):
        return False
    return True
