"""IPOPT through CasADi callbacks: the problem, its two start profiles, statuses, the cache.

The objective, its gradient and the Hessian of the Lagrangian are computed in numpy by the
:class:`~.engine.Engine` and handed to IPOPT through :class:`BufferedCallback` (CasADi
callbacks that read and write CasADi's buffers in place), so IPOPT runs exact-Hessian Newton
steps with no automatic differentiation of the objective. Extra constraints
(``constraints(Q) -> (g, lbg, ubg)`` on the symbolic (m, n) plan) are ordinary CasADi
expressions: CasADi differentiates them and their part of the Lagrangian's Hessian is added
to the engine's.

Stopping: :class:`StopCallback` is IPOPT's iteration callback. It asks IPOPT to stop (status
``User_Requested_Stop``) when the run's deadline has passed or when Ctrl-C was pressed; while
IPOPT runs (:func:`optdesign._interrupt.quiet`), Ctrl-C only sets a flag (a
KeyboardInterrupt raised inside a CasADi callback is swallowed by CasADi, which then runs to
the end); KeyboardInterrupt is raised once IPOPT has returned.

This module imports casadi: it is imported only when a run starts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..._interrupt import STOP
from ...criteria import Criterion
from ...models import KinematicModel
from ...result import CONVERGED, USER_LIMIT
from .engine import Engine, ShapeCache, get_engine

__all__ = ["IPOPT_STATUS", "PROFILES", "BufferedCallback", "StopCallback", "Solver",
           "build_solver", "get_solver"]

Array = NDArray[np.float64]
#: ``constraints(Q) -> (g, lbg, ubg)`` on the symbolic (m, n) plan.
Constraints = Callable[[Any], tuple[Any, Any, Any]]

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
PROFILES: dict[str, dict[str, Any]] = {
    "cold": {},
    "warm": {"mu_init": 1e-5, "bound_push": 1e-8, "bound_frac": 1e-8,
             "warm_start_init_point": "yes", "warm_start_bound_push": 1e-8,
             "warm_start_bound_frac": 1e-8, "warm_start_mult_bound_push": 1e-8},
}

_NONE = np.zeros(0)


class BufferedCallback(ca.Callback):
    """A CasADi function computed in numpy, reading and writing CasADi's buffers in place.

    No DM conversion: it costs more than the criterion itself for a dense Hessian.

    Parameters
    ----------
    name : str
    ins, outs : list of (name, Sparsity)
    fn : callable ``fn(x, arg, res)``
        ``x`` is the first input as a numpy view, ``arg`` the raw input buffers, ``res`` the
        outputs as numpy views (an output CasADi does not need is an empty array).
    jacobian : callable ``name -> Function``, optional
        The Jacobian of the (scalar) output, when CasADi asks for it.
    """

    def __init__(self, name: str, ins: list[tuple[str, Any]], outs: list[tuple[str, Any]],
                 fn: Callable[[Array, Any, list[Array]], None],
                 jacobian: Callable[[str], Any] | None = None) -> None:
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
        outs = [_NONE if r is None else np.frombuffer(r, dtype=np.float64) for r in res]
        try:
            self._fn(x, arg, outs)
        except KeyboardInterrupt:
            # Only when our SIGINT handler is not installed (another thread, a user handler
            # that raises): CasADi would swallow the exception, so remember it instead.
            STOP.set()
            for o in outs:
                o[:] = np.nan
        return 0

    # CasADi's IPOPT interface also differentiates f (for the final multipliers):
    # hand it the same exact gradient.
    def has_jacobian(self) -> bool:
        return self._jac_factory is not None

    def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> Any:
        self._jac = self._jac_factory(name)
        return self._jac


class StopCallback(ca.Callback):
    """IPOPT's iteration callback: a nonzero return asks IPOPT to stop (``User_Requested_Stop``).

    It stops when Ctrl-C was pressed (:data:`optdesign._interrupt.STOP`, set by the SIGINT
    handler or by a callback that caught KeyboardInterrupt) or when ``deadline`` (a
    ``time.perf_counter()`` value, set before each run) has passed.
    """

    def __init__(self, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.deadline: float | None = None
        self.construct("optdesign_nlp_stop", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> Any:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: Any, res: Any) -> int:
        try:
            late = self.deadline is not None and time.perf_counter() > self.deadline
        except KeyboardInterrupt:
            STOP.set()
            late = False
        np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if (STOP.is_set() or late) else 0.0
        return 0


@dataclass
class Solver:
    """One IPOPT instance (built once per shape and profile) and the callbacks it holds."""

    engine: Engine
    nlpsol: Any
    stop: StopCallback
    lbg: Array = field(default_factory=lambda: np.zeros(0))
    ubg: Array = field(default_factory=lambda: np.zeros(0))
    g: Any = None                                   # Function x -> g (None: no constraints)
    keep: list[Any] = field(default_factory=list)   # CasADi needs the Python callbacks alive


def _objective_callbacks(engine: Engine, hessian: bool) -> tuple[Any, Any, Any]:
    """f (with its Jacobian), grad_f and (when ``hessian``) the objective's Hessian callbacks."""
    N = engine.m * engine.n
    col_sp, row_sp = ca.Sparsity.dense(N, 1), ca.Sparsity.dense(1, N)
    empty, scalar = ca.Sparsity.dense(0, 1), ca.Sparsity.dense(1, 1)
    # Column-major nonzeros of the upper triangle = row-major lower triangle of the transpose,
    # as flat indices into the (row-major) Hessian: entry (i, j), i >= j, of H^T is H[j, i].
    rows, cols = np.tril_indices(N)
    tri = cols * N + rows

    def put_grad(d: Any, out: Array) -> None:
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
        if d.hess is None:
            res[0][:] = np.nan
        else:
            np.multiply(np.take(d.hess, tri), lam, out=res[0])

    f_cb = BufferedCallback("optdesign_nlp_f", [("x", col_sp)], [("f", scalar)], f_fn,
                            jacobian=lambda name: BufferedCallback(
                                name, [("x", col_sp), ("out_f", scalar)], [("jac_f_x", row_sp)],
                                jac_fn))
    g_cb = BufferedCallback("optdesign_nlp_grad_f", [("x", col_sp), ("p", empty)],
                            [("f", scalar), ("grad_f_x", col_sp)], grad_fn)
    h_cb = None
    if hessian:
        h_cb = BufferedCallback("optdesign_nlp_hess_l", [("x", col_sp), ("p", empty),
                                                         ("lam_f", scalar), ("lam_g", empty)],
                                [("triu_hess_gamma_x_x", ca.Sparsity.upper(N))], hess_fn)
    return f_cb, g_cb, h_cb


def build_solver(engine: Engine, profile: str, hessian: str, tol: float, max_iter: int,
                 constraints: Constraints | None = None) -> Solver:
    """The IPOPT problem over the m n joint angles of ``engine``'s shape."""
    N, m, n = engine.m * engine.n, engine.m, engine.n
    f_cb, g_cb, h_cb = _objective_callbacks(engine, hessian == "exact")
    x = ca.MX.sym("x", N)
    nlp: dict[str, Any] = {"x": x, "f": f_cb(x)}
    g_fn, lbg, ubg = None, np.zeros(0), np.zeros(0)
    rows = getattr(constraints, "per_pose", None)
    h_g = None
    if rows is not None:            # the same rows per pose: assembled here, block by block
        g_vm, g, jac, h_g, lbg, ubg = _pose_rows(rows()[0], x, m, n, constraints)
        g_fn = ca.Function("optdesign_nlp_g", [x], [g])
        nlp["g"] = g_vm
    elif constraints is not None:
        # Row-major (m, n) plan from the flat x (CasADi reshapes column-major).
        g, lbg, ubg = constraints(ca.reshape(x, n, m).T)
        g = ca.vec(ca.MX(g))
        lbg = np.broadcast_to(np.asarray(lbg, dtype=float).reshape(-1), (g.numel(),)).copy()
        ubg = np.broadcast_to(np.asarray(ubg, dtype=float).reshape(-1), (g.numel(),)).copy()
        nlp["g"] = g
        g_fn = ca.Function("optdesign_nlp_g", [x], [g])
    stop = StopCallback(N, int(lbg.size))
    ipopt: dict[str, Any] = {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                             "acceptable_tol": max(1e-7, tol), "bound_relax_factor": 0.0,
                             "honor_original_bounds": "yes"}
    ipopt.update(PROFILES[profile])
    opts: dict[str, Any] = {"print_time": False, "grad_f": g_cb, "ipopt": ipopt,
                            "iteration_callback": stop}
    if rows is not None:
        opts["jac_g"] = ca.Function("optdesign_nlp_jac_g", [x, ca.MX.sym("p", 0, 1)], [g, jac],
                                    ["x", "p"], ["g", "jac_g_x"])
    keep: list[Any] = [f_cb, g_cb, stop]
    if h_cb is not None:
        keep.append(h_cb)
        opts["hess_lag"] = h_cb if g_fn is None else _hess_with_constraints(h_cb, x, nlp["g"], h_g)
        keep.append(opts["hess_lag"])
    else:
        ipopt["hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("optdesign_nlp", "ipopt", nlp, opts)
    return Solver(engine, solver, stop, lbg, ubg, g_fn, keep)


def _pose_rows(funcs: list[Any], x: Any, m: int, n: int, rows: Any) -> tuple[Any, ...]:
    """(g by the virtual machine, g, its Jacobian, ``lam_g -> triu Hessian of lam_g . g``, lbg,
    ubg) of the plan x from
    the per-pose functions ``funcs`` (rows, their Jacobian, their Hessian's upper triangle):
    pose j's rows are rows j k .. j k + k - 1 of g and depend on x[j n .. j n + n - 1] only,
    so the Jacobian and the Hessian are block diagonal (each block with its own sparsity)."""
    G, JG, HG = funcs
    Q = ca.reshape(x, n, m)                      # column j: pose j (x is the row-major plan)
    k = int(G.size1_out(0))
    g = ca.vec(G.map(m)(Q))
    jac = ca.diagcat(*ca.horzsplit(JG.map(m)(Q), n))

    def hess(lam_g: Any) -> Any:
        return ca.diagcat(*ca.horzsplit(HG.map(m)(Q, ca.reshape(lam_g, k, m)), n))

    # The problem's own g stays the virtual machine's function of the rows (nlpsol derives
    # its multipliers' gradients from it; a compiled function has no derivatives); IPOPT's
    # iterations call g, its Jacobian and the Hessian through the functions above.
    g_vm = ca.vec(rows.fn.map(m)(Q))
    return g_vm, g, jac, hess, np.tile(rows.lbg, m), np.tile(rows.ubg, m)


def _hess_with_constraints(h_cb: Any, x: Any, g: Any, h_rows: Any = None) -> Any:
    """The Lagrangian's Hessian: the engine's (objective) plus that of ``lam_g . g``: CasADi's,
    or ``h_rows(lam_g)`` when the rows come per pose (:func:`_pose_rows`)."""
    p = ca.MX.sym("p", 0, 1)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.numel())
    h_obj = h_cb(x, p, lam_f, ca.MX(0, 1))
    h_g = ca.triu(ca.hessian(ca.dot(lam_g, g), x)[0]) if h_rows is None else h_rows(lam_g)
    return ca.Function("optdesign_nlp_hess_l_g", [x, p, lam_f, lam_g], [h_obj + h_g],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


_SOLVERS = ShapeCache()


def get_solver(model: KinematicModel, m: int, criterion: Criterion, profile: str = "cold",
               hessian: str = "exact", tol: float = 1e-10, max_iter: int = 300, *,
               prior: Array | None = None, constraints: Constraints | None = None) -> Solver:
    """The IPOPT solver for this shape, built on first use and reused afterwards."""
    from ...criteria import get

    criterion = get(criterion)
    engine = get_engine(model, m, criterion, prior)
    # Rows compiled since the last build (CellRows.per_pose) make a new solver, as new kernels do.
    rows_stage = constraints.per_pose()[1] if hasattr(constraints, "per_pose") else None
    key = ("solver", id(model), m, criterion, engine.kernel_stage, profile, hessian, float(tol), int(max_iter),
           None if prior is None else np.asarray(prior, dtype=float).tobytes(), constraints, rows_stage)
    return _SOLVERS.get(key, model,
                        lambda: build_solver(engine, profile, hessian, tol, max_iter, constraints))
