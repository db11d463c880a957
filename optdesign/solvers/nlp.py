"""The nonlinear-program designer: CasADi + IPOPT over the m x n joint angles.

The decision variables are the joint angles of the m poses, kept inside the
joint limits by IPOPT's bounds (not constraints). The objective is

* D: ``-log det M(q) / p``, with ``M(q) = sum_k Jw(q_k)^T Jw(q_k)``;
* A: ``log trace(S M(q)^-1 S)``, ``S = diag(param_scales)``.

Both are scale-free (the first is minus the log D-efficiency up to a constant),
so one tolerance fits every robot. ``M`` is never handed to CasADi as a
symbolic matrix: automatic differentiation through a symbolic Cholesky factor
costs about 2 ms per Hessian for the paper's 6-link robot, and a symbolic
``det`` never finishes. Instead CasADi differentiates the model's *per-pose*
weighted Jacobian twice (a small expression in n symbols, evaluated for all
poses by one mapped call), and :mod:`._derivatives` assembles the exact
gradient and dense Hessian of the criterion with a Cholesky factor in numpy
(about 0.5 ms for the same robot). IPOPT receives them through CasADi
callbacks (``grad_f`` and ``hess_lag``), so it runs its exact-Hessian Newton
steps with no automatic differentiation of the objective at all.

Joints that do not move the information matrix (the planar chain's first
joint; in general any joint whose motion rotates the measurement rigidly) are
detected numerically and fixed, which removes the flat directions IPOPT would
otherwise have to regularise. Revolute joints whose limits span a full turn
are left unbounded (M is 2 pi-periodic in them) and wrapped back into the
limits afterwards: as bounds, their limits are walls at which IPOPT stops
short of better plans just across them. A start whose information matrix is
singular is moved slightly (seeded) so that IPOPT can start at all.

The solver is built once per problem shape (model, m, criterion, IPOPT
profile) and reused over starts and calls.

Seeds: user plans (option ``initial``), the pattern plan and Rule-2 plan,
plans of other registry methods (option ``seed_methods``), then ``n_starts``
seeded random starts. The best plan over all starts is returned, certified
against the tightest bounds available (Hadamard for planar chains, the
relaxation's bounds when it ran, bounds passed in option ``bounds``).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..criteria import Bounds, a_value, information_matrix, log_det
from ..errors import InvalidInputError, OptdesignError
from ..evaluation import evaluate
from ..models import KinematicModel
from ..plan import Plan
from ..result import CONVERGED, OPTIMAL, SOLVER_ERROR, USER_LIMIT, Result
from . import Method, Problem
from ._common import (as_start, call_method, criterion_value, default_pose_count, is_better,
                      model_bounds, reaches_bound, tightest_bounds)
from ._derivatives import CriterionDerivatives, criterion_derivatives

__all__ = ["NLPMethod", "IPOPT_STATUS", "polish", "Start", "RunRecord", "periodic_joints"]

Array = NDArray[np.float64]

#: IPOPT return status -> the shared status vocabulary (anything else is a solver error).
IPOPT_STATUS: dict[str, str] = {
    "Solve_Succeeded": CONVERGED,
    "Solved_To_Acceptable_Level": CONVERGED,
    # IPOPT's own "nonfatal" ends: the iterate no longer moves within machine precision.
    "Search_Direction_Becomes_Too_Small": CONVERGED,
    "Feasible_Point_Found": CONVERGED,
    "Maximum_Iterations_Exceeded": USER_LIMIT,
    "Maximum_CpuTime_Exceeded": USER_LIMIT,
    "Maximum_WallTime_Exceeded": USER_LIMIT,
    "User_Requested_Stop": USER_LIMIT,
}

#: IPOPT settings of the two profiles. "cold" starts from a random or rough plan;
#: "warm" polishes a good seed (often with joints at their limits): a small barrier
#: parameter and bound push keep IPOPT from first pulling the seed into the interior.
_PROFILES: dict[str, dict[str, Any]] = {
    "cold": {},
    "warm": {"mu_init": 1e-5, "bound_push": 1e-8, "bound_frac": 1e-8,
             "warm_start_init_point": "yes", "warm_start_bound_push": 1e-8,
             "warm_start_bound_frac": 1e-8, "warm_start_mult_bound_push": 1e-8},
}

_DEFAULTS: dict[str, Any] = {
    "n_starts": 10,
    "initial": None,
    "seed_methods": ("pattern",),
    "bounds": None,
    "max_iter": 300,
    "tol": 1e-10,
    "max_time": None,
    "hessian": "exact",
    "profile": None,
    "stop_at_bound": True,
}


# -- the numeric engine: criterion, gradient and Hessian of plans of m poses ---------------------
class _Engine:
    """Exact criterion derivatives for plans of ``m`` poses of ``model`` (one per shape).

    CasADi evaluates the weighted Jacobian of every pose and its first and
    second derivatives with respect to that pose's joints in one mapped call
    writing straight into numpy buffers; :func:`criterion_derivatives` does the
    rest. Columns of J are scaled so that M has a unit diagonal at a reference
    plan, which keeps the Cholesky factor well conditioned.
    """

    def __init__(self, model: KinematicModel, m: int, criterion: str) -> None:
        import casadi as ca

        self.model, self.m, self.criterion = model, m, criterion
        n, r, p = model.n_joints, model.n_meas, model.n_params
        self.n, self.r, self.p = n, r, p
        q = ca.SX.sym("q", n)
        jw = model.symbolic_weighted_jacobian(q)
        vj = ca.vec(jw)
        dj = ca.jacobian(vj, q)
        d2j = ca.jacobian(ca.vec(dj), q)
        one = ca.Function("pose_jacobians", [q], [ca.densify(vj), ca.densify(ca.vec(dj)),
                                                  ca.densify(ca.vec(d2j))])
        # Column-major (n, m) input == row-major (m, n) plan, so x is passed as is; the
        # mapped functions write straight into numpy arrays through CasADi buffers.
        self._x = np.zeros(n * m)
        self._maps = []
        for f in (ca.Function("pose_jacobian", [q], [ca.densify(vj)]), one):
            fm = f.map(m)
            buf, ev = fm.buffer()
            outs = [np.zeros(fm.nnz_out(i)) for i in range(fm.n_out())]
            buf.set_arg(0, memoryview(self._x))
            for i, o in enumerate(outs):
                buf.set_res(i, memoryview(o))
            self._maps.append((fm, buf, ev, outs))
        self.scale = np.ones(p)
        ref = model.random_poses(m, np.random.default_rng(0)).reshape(-1)
        J, _, _ = self.jacobians(ref, derivatives=False)
        dm = np.einsum("kri,kri->i", J, J)
        self.scale = np.where(dm > 0, 1.0 / np.sqrt(np.where(dm > 0, dm, 1.0)), 1.0)
        self.weights = (np.asarray(model.param_scales, dtype=float) * self.scale) ** 2
        self.free_joints = self._free_joints()
        self._last_x: Array | None = None
        self._last: CriterionDerivatives | None = None
        self._last_order = -1
        self.n_evals = 0

    def jacobians(self, x: Array, derivatives: bool = True) -> tuple[Array, Array | None, Array | None]:
        """Scaled J (m, r, p), D (m, n, r, p) and H (m, n, n, r, p) at the flat plan ``x``.

        With ``derivatives=False`` only J is computed (D and H are None).
        """
        m, n, r, p = self.m, self.n, self.r, self.p
        self._x[:] = x
        _, _, ev, outs = self._maps[1 if derivatives else 0]
        ev()
        c = self.scale
        J = outs[0].reshape(m, p, r).transpose(0, 2, 1) * c
        if not derivatives:
            return J, None, None
        D = outs[1].reshape(m, n, p, r).transpose(0, 1, 3, 2) * c
        H = outs[2].reshape(m, n, n, p, r).transpose(0, 2, 1, 4, 3) * c
        return J, D, H

    def _free_joints(self) -> NDArray[np.bool_]:
        """Joints whose motion leaves M unchanged at two random plans (fixed in the NLP)."""
        free = np.ones(self.n, dtype=bool)
        rng = np.random.default_rng(1)
        for _ in range(2):
            J, D, _ = self.jacobians(self.model.random_poses(self.m, rng).reshape(-1))
            dM = np.einsum("karp,krq->kapq", D, J)
            dM = dM + dM.transpose(0, 1, 3, 2)
            size = np.abs(dM).max(axis=(0, 2, 3))
            free &= size <= 1e-10 * max(1.0, float(np.abs(np.einsum("kri,krj->ij", J, J)).max()))
        return free

    def derivatives(self, x: Array, order: int) -> CriterionDerivatives:
        """Criterion (to minimise) and its derivatives up to ``order`` at ``x``; cached for the last x."""
        if self._last_x is not None and self._last_order >= order and np.array_equal(x, self._last_x):
            assert self._last is not None
            return self._last
        J, D, H = self.jacobians(x, derivatives=order > 0)
        res = criterion_derivatives(J, D, H, self.criterion, self.weights, order)
        self._last_x, self._last, self._last_order = x.copy(), res, order
        self.n_evals += 1
        return res


# -- IPOPT through CasADi callbacks --------------------------------------------------------------
@dataclass
class _Solver:
    """One IPOPT instance (built once per shape and profile) and the callbacks it holds."""

    engine: _Engine
    nlpsol: Any
    keep: list[Any] = field(default_factory=list)   # CasADi needs the Python callbacks alive


def _build_solver(engine: _Engine, profile: str, hessian: str, tol: float, max_iter: int) -> _Solver:
    import casadi as ca

    N = engine.m * engine.n
    col_sp = ca.Sparsity.dense(N, 1)
    row_sp = ca.Sparsity.dense(1, N)
    empty = ca.Sparsity.dense(0, 1)
    scalar = ca.Sparsity.dense(1, 1)
    hess_sp = ca.Sparsity.upper(N)
    # Column-major nonzeros of the upper triangle = row-major lower triangle of the transpose.
    tri = np.tril_indices(N)

    class _Buffered(ca.Callback):
        """A CasADi function computed in numpy, reading and writing CasADi's buffers in place
        (no DM conversion: it costs more than the criterion itself for a dense Hessian)."""

        def __init__(self, name: str, ins: list[tuple[str, Any]], outs: list[tuple[str, Any]],
                     fn: Any, jacobian: Any = None) -> None:
            ca.Callback.__init__(self)
            self._ins, self._outs, self._fn, self._jac_factory = ins, outs, fn, jacobian
            self._jac: Any = None
            self.construct(name, {})

        def get_n_in(self) -> int:
            return len(self._ins)

        def get_n_out(self) -> int:
            return len(self._outs)

        def get_name_in(self, i: int) -> str:
            return self._ins[i][0]

        def get_name_out(self, i: int) -> str:
            return self._outs[i][0]

        def get_sparsity_in(self, i: int) -> Any:
            return self._ins[i][1]

        def get_sparsity_out(self, i: int) -> Any:
            return self._outs[i][1]

        def has_eval_buffer(self) -> bool:
            return True

        def eval_buffer(self, arg: Any, res: Any) -> int:
            x = np.frombuffer(arg[0], dtype=np.float64)
            # An output CasADi does not need arrives as None: give the function an empty array.
            self._fn(x, arg, [_NONE if r is None else np.frombuffer(r, dtype=np.float64) for r in res])
            return 0

        # CasADi's IPOPT interface also differentiates f (for the final multipliers):
        # hand it the same exact gradient.
        def has_jacobian(self) -> bool:
            return self._jac_factory is not None

        def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> Any:
            self._jac = self._jac_factory(name)
            return self._jac

    def put_grad(d: CriterionDerivatives, out: Array) -> None:
        if out.size:
            out[:] = np.nan if d.grad is None else d.grad

    def f_fn(x: Array, arg: Any, res: list[Array]) -> None:
        if res[0].size:
            res[0][0] = engine.derivatives(x, 0).value

    def jac_fn(x: Array, arg: Any, res: list[Array]) -> None:
        put_grad(engine.derivatives(x, 1), res[0])

    def grad_fn(x: Array, arg: Any, res: list[Array]) -> None:
        d = engine.derivatives(x, 1)
        if res[0].size:
            res[0][0] = d.value
        if res[1].size:
            put_grad(d, res[1])

    def hess_fn(x: Array, arg: Any, res: list[Array]) -> None:
        if not res[0].size:
            return
        d = engine.derivatives(x, 2)
        lam = float(np.frombuffer(arg[2], dtype=np.float64)[0])
        res[0][:] = np.nan if d.hess is None else lam * d.hess.T[tri]

    f_cb = _Buffered("optdesign_nlp_f", [("x", col_sp)], [("f", scalar)], f_fn,
                     jacobian=lambda name: _Buffered(name, [("x", col_sp), ("out_f", scalar)],
                                                     [("jac_f_x", row_sp)], jac_fn))
    g_cb = _Buffered("optdesign_nlp_grad_f", [("x", col_sp), ("p", empty)],
                     [("f", scalar), ("grad_f_x", col_sp)], grad_fn)
    x = ca.MX.sym("x", N)
    ipopt: dict[str, Any] = {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                             "acceptable_tol": max(1e-7, tol), "bound_relax_factor": 0.0,
                             "honor_original_bounds": "yes"}
    ipopt.update(_PROFILES[profile])
    opts: dict[str, Any] = {"print_time": False, "grad_f": g_cb, "ipopt": ipopt}
    keep: list[Any] = [f_cb, g_cb]
    if hessian == "exact":
        h_cb = _Buffered("optdesign_nlp_hess_l", [("x", col_sp), ("p", empty), ("lam_f", scalar),
                                                  ("lam_g", empty)],
                         [("triu_hess_gamma_x_x", hess_sp)], hess_fn)
        opts["hess_lag"] = h_cb
        keep.append(h_cb)
    else:
        ipopt["hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("optdesign_nlp", "ipopt", {"x": x, "f": f_cb(x)}, opts)
    return _Solver(engine, solver, keep)


_NONE = np.zeros(0)

#: Built solvers, most recently used last. The key holds id(model), and the value holds
#: the model itself so that the id cannot be reused while the entry lives.
_CACHE: "OrderedDict[tuple[Any, ...], tuple[KinematicModel, Any]]" = OrderedDict()
_CACHE_SIZE = 16


def _cached(key: tuple[Any, ...], model: KinematicModel, build: Any) -> Any:
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is model:
        _CACHE.move_to_end(key)
        return hit[1]
    value = build()
    _CACHE[key] = (model, value)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def get_engine(model: KinematicModel, m: int, criterion: str) -> _Engine:
    """The numeric engine (criterion derivatives) of this shape, built once."""
    return _cached(("engine", id(model), m, criterion), model, lambda: _Engine(model, m, criterion))


def get_solver(model: KinematicModel, m: int, criterion: str, profile: str = "cold",
               hessian: str = "exact", tol: float = 1e-10, max_iter: int = 300) -> _Solver:
    """The IPOPT solver for this shape, built on first use and reused afterwards."""
    engine = get_engine(model, m, criterion)
    return _cached(("solver", id(model), m, criterion, profile, hessian, float(tol), int(max_iter)),
                   model, lambda: _build_solver(engine, profile, hessian, tol, max_iter))


# -- runs ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Start:
    """A starting plan for the NLP, with where it came from."""

    q: Array
    label: str
    profile: str = "cold"


@dataclass(frozen=True)
class RunRecord:
    """The outcome of one IPOPT run."""

    label: str
    q: Array
    value: float            # to maximise: log det (D) or -A (A)
    log_det: float
    a_value: float
    ipopt_status: str
    status: str
    iterations: int
    seconds: float
    seed_value: float

    def summary(self) -> dict[str, Any]:
        return {"label": self.label, "ipopt_status": self.ipopt_status, "status": self.status,
                "iterations": self.iterations, "seconds": round(self.seconds, 6),
                "log_det": self.log_det, "a_value": self.a_value}


def _criteria(model: KinematicModel, q: Array) -> tuple[float, float]:
    M = information_matrix(model.weighted_jacobian(q))
    return log_det(M), a_value(M, model.param_scales)


def periodic_joints(model: KinematicModel) -> NDArray[np.bool_]:
    """Revolute joints whose limits span a full turn: M is 2 pi-periodic in them.

    Their limits are no constraint on what the plan can reach, but as IPOPT
    bounds they are walls: a run that drifts to -180 deg cannot continue to
    +179 deg, and it stops at a worse local optimum (plans of the candidate
    methods often sit exactly there). So the NLP leaves these joints unbounded
    and wraps the result back into the limits.
    """
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    rev = np.array([t == "revolute" for t in model.joint_types])
    return rev & (hi - lo >= 2 * np.pi * (1 - 1e-12))


def _nonsingular_start(eng: _Engine, q: Array, tries: int = 4) -> Array:
    """``q``, or ``q`` moved slightly when its information matrix is singular.

    IPOPT cannot start where the objective is infinite (a seed with repeated
    poses, or with links folded onto each other in every pose). A perturbation of
    1e-3 of each joint's range (seeded, so runs stay deterministic) restores full
    rank without leaving the seed's basin.
    """
    if np.isfinite(eng.derivatives(q.reshape(-1), 0).value):
        return q
    model = eng.model
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    rng = np.random.default_rng(0)
    for i in range(tries):
        step = 1e-3 * 10.0 ** i * np.minimum(hi - lo, 2 * np.pi)
        cand = np.clip(q + step * rng.standard_normal(q.shape), lo, hi)
        if np.isfinite(eng.derivatives(cand.reshape(-1), 0).value):
            return cand
    return q


def _run(solver: _Solver, start: Start, criterion: str) -> RunRecord:
    """One IPOPT run from ``start``; the result is brought into the limits and re-evaluated."""
    model, eng = solver.engine.model, solver.engine
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    q0 = _nonsingular_start(eng, np.clip(np.asarray(start.q, dtype=float), lo, hi))
    lbx, ubx = np.tile(lo, eng.m), np.tile(hi, eng.m)
    x0 = q0.reshape(-1)
    wrap = periodic_joints(model) & ~eng.free_joints
    per = np.tile(wrap, eng.m)
    lbx[per], ubx[per] = -np.inf, np.inf
    fixed = np.tile(eng.free_joints, eng.m)
    lbx[fixed] = ubx[fixed] = x0[fixed]
    ld0, a0 = _criteria(model, q0)
    t0 = time.perf_counter()
    try:
        out = solver.nlpsol(x0=x0, lbx=lbx, ubx=ubx)
        stats = solver.nlpsol.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", -1))
        q = np.asarray(out["x"], dtype=float).reshape(eng.m, eng.n)
        q[:, wrap] = lo[wrap] + np.mod(q[:, wrap] - lo[wrap], 2 * np.pi)
        q = np.clip(q, lo, hi)
    except RuntimeError as e:   # CasADi raises when a callback or IPOPT itself fails hard
        ipopt_status, iters, q = f"error: {str(e).splitlines()[0][:200]}", -1, q0
    seconds = time.perf_counter() - t0
    ld, a = _criteria(model, q)
    return RunRecord(start.label, q, criterion_value(ld, a, criterion), ld, a, ipopt_status,
                     IPOPT_STATUS.get(ipopt_status, SOLVER_ERROR), iters, seconds,
                     criterion_value(ld0, a0, criterion))


def _at_bound(model: KinematicModel, start: Start, criterion: str,
              bounds: Bounds | None) -> RunRecord | None:
    """A record for a start that already reaches the bound (IPOPT could only move it away)."""
    q = np.asarray(start.q, dtype=float)
    if bounds is None or np.any(q < model.lower) or np.any(q > model.upper):
        return None
    ld, a = _criteria(model, q)
    if not reaches_bound(ld, a, bounds, criterion, model.n_params):
        return None
    v = criterion_value(ld, a, criterion)
    return RunRecord(start.label, q, v, ld, a, "not run: the start reaches the bound", CONVERGED,
                     0, 0.0, v)


def polish(model: KinematicModel, starts: list[Start], criterion: str = "D", *,
           tol: float = 1e-10, max_iter: int = 300, hessian: str = "exact",
           bounds: Bounds | None = None, stop_at_bound: bool = True,
           deadline: float | None = None) -> tuple[list[RunRecord], bool]:
    """Run IPOPT from each start (all with the same number of poses).

    Parameters
    ----------
    model : KinematicModel
    starts : list of Start
        Plans (m, n) to start from; each is clipped into the joint limits.
    criterion : {"D", "A"}
    tol, max_iter, hessian
        IPOPT tolerance, iteration limit, and ``"exact"`` (default) or
        ``"limited-memory"`` Hessian.
    bounds : Bounds, optional
        With ``stop_at_bound``, stop as soon as a run reaches this bound.
    deadline : float, optional
        ``time.perf_counter()`` value after which no new run is started.

    Returns
    -------
    runs : list of RunRecord
    stopped_by_time : bool
        True when the deadline left some starts unrun.
    """
    runs: list[RunRecord] = []
    p = model.n_params
    for i, st in enumerate(starts):
        if deadline is not None and time.perf_counter() > deadline:
            return runs, True
        solver = get_solver(model, st.q.shape[0], criterion, st.profile, hessian, tol, max_iter)
        rec = _at_bound(model, st, criterion, bounds) if stop_at_bound else None
        rec = rec or _run(solver, st, criterion)
        runs.append(rec)
        if stop_at_bound and reaches_bound(rec.log_det, rec.a_value, bounds, criterion, p):
            break
    return runs, False


# -- the method ----------------------------------------------------------------------------------
def _as_initial(value: Any, model: KinematicModel, m: int) -> list[tuple[str, Array]]:
    """User seeds: a plan/array, a list of them, or a dict label -> plan/array."""
    if value is None:
        return []
    items: list[tuple[str, Any]]
    if isinstance(value, dict):
        items = [(str(k), v) for k, v in value.items()]
    elif isinstance(value, Plan) or (isinstance(value, np.ndarray) and value.ndim == 2):
        items = [("initial", value)]
    elif isinstance(value, (list, tuple)) and value and (
            isinstance(value[0], Plan) or np.ndim(getattr(value[0], "q", value[0])) == 2):
        items = [(f"initial[{i}]", v) for i, v in enumerate(value)]
    else:
        items = [("initial", value)]
    out = []
    for label, v in items:
        q = model.check_plan(getattr(v, "q", v), "the nlp method's 'initial' option",
                             tol=np.inf)
        start = as_start(q, model, m)
        if start is not None:
            out.append((label, start))
    return out


def pattern_seeds(model: KinematicModel, m: int | None, criterion: str, seed: int | None
                  ) -> tuple[list[tuple[str, Array]], Any, float, int | None]:
    """Seeds from the geometric patterns, when that module is in this build.

    Returns ``(seeds, pattern_result, seconds, natural_count)``; ``pattern_result``
    has ``.status``, ``.plan`` and ``.rule2_plan`` (or is a registry Result).
    """
    t0 = time.perf_counter()
    res: Any = None
    try:
        from ..patterns import pattern_plan  # type: ignore[attr-defined]
    except ImportError:
        pattern_plan = None
    if pattern_plan is not None:
        try:
            res = pattern_plan(model, poses=m)
        except (OptdesignError, ValueError, NotImplementedError):
            res = None     # e.g. not a planar chain: no pattern, and no seed from it
    else:
        res, _, _ = call_method("pattern", model, m, criterion, seed)
    seeds: list[tuple[str, Array]] = []
    count = None
    if res is not None:
        for label, plan in (("pattern", getattr(res, "plan", None)),
                            ("rule2", getattr(res, "rule2_plan", None))):
            if plan is None:
                continue
            q = getattr(plan, "q", plan)
            count = count or int(np.shape(q)[0])
            if m is None:
                continue
            s = as_start(q, model, m)
            if s is not None and not any(np.array_equal(s, t) for _, t in seeds):
                seeds.append((label, s))
    return seeds, res, time.perf_counter() - t0, count


def result_from_runs(model: KinematicModel, runs: list[RunRecord], criterion: str,
                     bounds: Bounds | None, method: str, t_start: float,
                     info: dict[str, Any], stopped_by_time: bool = False,
                     extra_candidates: list[tuple[str, Array, str]] | None = None) -> Result:
    """The best of the runs (and of ``extra_candidates``: label, plan, status) as a Result."""
    p = model.n_params
    cands: list[tuple[float, str, Array, str, str]] = []   # value, label, q, status, ipopt
    for r in runs:
        cands.append((r.value, r.label, r.q, r.status, r.ipopt_status))
    for label, q, status in extra_candidates or []:
        ld, a = _criteria(model, q)
        cands.append((criterion_value(ld, a, criterion), label, q, status, "-"))
    finite = [c for c in cands if np.isfinite(c[0])]
    elapsed = time.perf_counter() - t_start
    info = dict(info)
    info["runs"] = [r.summary() for r in runs]
    info["n_runs"] = len(runs)
    if not finite:
        return Result(None, SOLVER_ERROR, "IPOPT produced no plan with a non-singular information "
                      "matrix from any start.", method, criterion, None, bounds, elapsed, info)
    best = finite[0]
    for c in finite[1:]:
        if is_better(c[0], best[0]):
            best = c
    value, label, q, status, ipopt_status = best
    ev = evaluate(model, Plan(q, model.joint_names, model.name, method), bounds)
    info.update(best_start=label, ipopt_status=ipopt_status)
    if reaches_bound(ev.log_det, ev.a_value, bounds, criterion, p):
        status = OPTIMAL
        msg = (f"Reaches the certified {bounds.source if bounds else ''} bound: provably "
               f"{criterion}-optimal (best of {len(runs)} IPOPT run(s), from {label}).")
    elif stopped_by_time:
        status = USER_LIMIT
        msg = f"Stopped by the time limit after {len(runs)} run(s); best plan so far (from {label})."
    elif status == CONVERGED:
        eff = ev.d_efficiency if criterion == "D" else ev.a_efficiency
        cert = "no bound known" if eff is None else f"{criterion}-efficiency {eff:.6f} against the " \
                                                    f"{bounds.source if bounds else ''} bound"
        msg = f"Converged (local optimum; best of {len(runs)} IPOPT run(s), from {label}); {cert}."
    elif status == USER_LIMIT:
        msg = f"IPOPT stopped at its iteration limit ({ipopt_status}); best plan so far (from {label})."
    else:
        msg = f"IPOPT failed ({ipopt_status}) on the best start ({label}); the plan is not to be trusted."
    return Result(Plan(q, model.joint_names, model.name, method), status, msg, method, criterion,
                  ev, bounds, elapsed, info)


class NLPMethod(Method):
    """CasADi/IPOPT over the joint angles of all poses, multistart, best plan certified.

    Without ``poses``, the pattern's natural count is used when the pattern
    module gives one, else ``2 ceil(p / r)`` (as the candidate methods do).

    Options (``design(..., method="nlp", **options)``)
    -----------------------------------------------------
    n_starts : int, default 10
        Random starts (uniform inside the limits, from ``seed``).
    initial : plan, array (m, n), list or dict of them
        Extra starts, run first (e.g. the plan of another method).
    seed_methods : tuple of str, default ("pattern",)
        Registry methods whose plans seed the NLP: ``"pattern"`` (pattern and
        Rule-2 plans), ``"relax"``, ``"exchange"``; those not in this build
        are skipped. Their certified bounds tighten the certificate.
    bounds : Bounds, optional
        A certified bound to measure against (combined with the model's own).
    max_iter : int, default 300
    tol : float, default 1e-10
        IPOPT tolerance on the scale-free objective.
    max_time : float, optional
        Seconds; no new start is run after this (status ``user_limit``).
    hessian : {"exact", "limited-memory"}
    profile : {"cold", "warm"}, optional
        IPOPT start profile for seeds (default: "warm" for method seeds and
        ``initial`` plans, "cold" for random starts).
    stop_at_bound : bool, default True
        Stop the multistart once a plan reaches the certified bound.
    """

    name = "nlp"
    modules = ("casadi",)

    def solve(self, problem: Problem) -> Result:
        t_start = time.perf_counter()
        model, criterion = problem.model, problem.criterion
        opts = problem.merged_options(_DEFAULTS, 'nlp')
        _check_options(opts)
        seed_methods = tuple(opts["seed_methods"] or ())
        info: dict[str, Any] = {"sub_methods": {}}
        m = problem.poses
        pattern = []
        if "pattern" in seed_methods:
            pattern, pat_res, secs, count = pattern_seeds(model, m, criterion, problem.seed)
            if m is None and count is not None:
                m = count
                pattern, _, _, _ = pattern_seeds(model, m, criterion, problem.seed)
            info["sub_methods"]["pattern"] = {"seconds": secs,
                                              "status": getattr(pat_res, "status", None)}
        if m is None:
            m = default_pose_count(model)
        check_pose_count(model, m)
        tol, max_iter, hessian = float(opts["tol"]), int(opts["max_iter"]), str(opts["hessian"])
        stop = bool(opts["stop_at_bound"])
        deadline = None if opts["max_time"] is None else t_start + float(opts["max_time"])
        seed_profile = opts["profile"] or "warm"
        bounds = tightest_bounds(model_bounds(model, m), opts["bounds"])
        seeds = _as_initial(opts["initial"], model, m) + pattern
        runs: list[RunRecord] = []
        stopped = False

        def run(batch: list[Start]) -> bool:
            """Run a batch; True when the multistart is over (bound reached or out of time)."""
            nonlocal stopped
            new, stopped = polish(model, batch, criterion, tol=tol, max_iter=max_iter,
                                  hessian=hessian, bounds=bounds, stop_at_bound=stop,
                                  deadline=deadline)
            runs.extend(new)
            return stopped or (stop and any(reaches_bound(r.log_det, r.a_value, bounds, criterion,
                                                          model.n_params) for r in new))

        # Cheap seeds first: when one of them reaches the bound, nothing else needs to run.
        done = run([Start(q, label, seed_profile) for label, q in seeds])
        for name in seed_methods:
            if done or name == "pattern":
                continue
            res, secs, err = call_method(name, model, m, criterion, problem.seed)
            info["sub_methods"][name] = {"seconds": secs, "error": err,
                                         "status": None if res is None else res.status}
            if res is None:
                continue
            bounds = tightest_bounds(bounds, res.bounds)
            for label, q in method_seeds(name, res, model, m):
                seeds.append((label, q))
                done = run([Start(q, label, seed_profile)])
        if not done:
            rng = np.random.default_rng(problem.seed)
            run([Start(model.random_poses(m, rng), f"random[{i}]", opts["profile"] or "cold")
                 for i in range(int(opts["n_starts"]))])
        if not runs and not seeds:
            raise InvalidInputError("The nlp method has no start: give n_starts >= 1 or an 'initial' plan.")
        info["n_seeds"] = len(seeds)
        # A seed is a plan too: polishing must never return something worse than it.
        extra = [(f"{label} (unpolished)", q, CONVERGED) for label, q in seeds]
        return result_from_runs(model, runs, criterion, bounds, self.name, t_start, info,
                                stopped, extra)


def check_pose_count(model: KinematicModel, m: int) -> None:
    """Raise NotIdentifiableError when m poses cannot identify the model's parameters."""
    if m * model.n_meas < model.n_params:
        from ..errors import NotIdentifiableError

        raise NotIdentifiableError(
            f"{m} pose(s) give {m * model.n_meas} measurements for {model.n_params} parameters of "
            f"{model.name!r}: at least {-(-model.n_params // model.n_meas)} poses are needed.")


def method_seeds(name: str, res: Result, model: KinematicModel, m: int) -> list[tuple[str, Array]]:
    """Starts from another method's result: its plan, and support points it lists in ``info``."""
    out: list[tuple[str, Array]] = []
    if res.plan is not None:
        s = as_start(res.plan.q, model, m)
        if s is not None:
            out.append((name, s))
    # A relaxation may report its support points; with at least m of them, the m heaviest
    # are a start of their own (distinct from the rounded plan, which may repeat points).
    for key in ("support_q", "support"):
        sup = res.info.get(key) if isinstance(res.info, dict) else None
        if sup is None:
            continue
        sup_q = getattr(sup, "q", sup)
        try:
            arr = np.asarray(sup_q, dtype=float)
        except (TypeError, ValueError):
            break
        if arr.ndim == 2 and arr.shape[0] >= m:
            s = as_start(arr[:m], model, m)
            if s is not None and not any(np.array_equal(s, t) for _, t in out):
                out.append((f"{name}:support", s))
        break
    return out


def _check_options(opts: dict[str, Any]) -> None:
    from .._validation import check_int, check_positive

    check_int(opts["n_starts"], "n_starts", "the nlp method", minimum=0)
    check_int(opts["max_iter"], "max_iter", "the nlp method", minimum=1)
    check_positive(opts["tol"], "tol", "the nlp method")
    if opts["max_time"] is not None:
        check_positive(opts["max_time"], "max_time", "the nlp method")
    if opts["hessian"] not in ("exact", "limited-memory"):
        raise InvalidInputError(f"The 'hessian' parameter of the nlp method must be 'exact' or "
                                f"'limited-memory'. Got {opts['hessian']!r} instead.")
    if opts["profile"] not in (None, "cold", "warm"):
        raise InvalidInputError(f"The 'profile' parameter of the nlp method must be 'cold' or 'warm'. "
                                f"Got {opts['profile']!r} instead.")
    if opts["bounds"] is not None and not isinstance(opts["bounds"], Bounds):
        raise InvalidInputError("The 'bounds' parameter of the nlp method must be an optdesign.Bounds.")
    sm = opts["seed_methods"]
    if sm is not None and (isinstance(sm, str) or not all(isinstance(s, str) for s in sm)):
        raise InvalidInputError(f"The 'seed_methods' parameter of the nlp method must be a tuple of "
                                f"method names. Got {sm!r} instead.")


