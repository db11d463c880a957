"""Monte-Carlo calibration: does a plan deliver the precision its covariance promises?

One run of the simulation

1. draws true parameter deviations (Gaussian, one std per parameter kind:
   1 mm for lengths and 0.1 deg for angles by default),
2. measures the robot with those deviations at the plan's poses,
   ``y = model.measure(q, true) + noise`` with Gaussian noise of std
   ``model.noise_std`` per measured row (with a pose-dependent noise model, the
   covariance R_k of each pose, ``model.whitening``),
3. identifies the parameters by nonlinear least squares on the full model
   (``scipy.optimize.least_squares``, Levenberg-Marquardt, with a central
   finite-difference Jacobian of ``model.measure`` at the current estimate:
   ``model.jacobian`` is only valid at the nominal robot),
4. records the estimation error and the position error the identified model
   leaves over a sample of the workspace.

Repeating it N times gives the empirical std of each parameter error, which
:func:`simulate` puts beside the std predicted by the information matrix
(:func:`optdesign.evaluation.evaluate`), and the empirical RMS positioning
error after calibration beside the predicted one (the seed paper's rho,
:func:`optdesign.evaluation.position_error_rms`).

Runs are split into fixed chunks, each with its own seed from
``numpy.random.SeedSequence(seed).spawn``, so the results depend on ``seed``
only, not on how many worker processes share the chunks.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ._validation import Callable as _CallableC
from ._validation import Instance, Int, NoneOr, validate_params
from ._validation import check_int, readonly
from .errors import InvalidInputError
from .limits import check_limit
from .evaluation import evaluate, position_error_rms
from .models import KinematicModel, finite_difference_jacobian
from .plan import Plan

__all__ = ["SimulationResult", "simulate", "identify", "format_simulation", "decimal_aligned", "DEFAULT_DEVIATION_STD", "CHUNK_RUNS"]

#: Default std of the true parameter deviations per parameter kind, SI (1 mm, 0.1 deg).
DEFAULT_DEVIATION_STD: dict[str, float] = {"length": 1e-3, "angle": math.radians(0.1)}

#: Runs per chunk. Fixed (not derived from the worker count) so results do not depend on n_jobs.
CHUNK_RUNS = 50

#: Finite-difference step for the Jacobian at the current estimate (m or rad).
_FD_STEP = 1e-6


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of a Monte-Carlo calibration simulation. All values in SI units (m, rad).

    Attributes
    ----------
    robot : str
    params, param_kinds : tuple of str
    runs : int
        Number of simulated calibrations N.
    seed : int
    deviation_std : ndarray (p,)
        Std of the true parameter deviations drawn in each run.
    predicted_std : ndarray (p,)
        Std of each parameter estimate predicted from the information matrix.
    empirical_std : ndarray (p,)
        Std over the runs of each estimation error (``ddof=1``).
    ratio : ndarray (p,)
        ``empirical_std / predicted_std``; 1 when the linearised covariance is right.
    bias : ndarray (p,)
        Mean estimation error over the runs.
    ratio_se : float
        Standard error of each ratio when the errors are normal, ``1/sqrt(2(N-1))``.
    errors : ndarray (N, p)
        Estimation error of every run (``estimate - true``).
    workspace_q : ndarray (W, n)
        The workspace sample the position errors are measured on.
    rho_predicted : ndarray (W,)
        Predicted RMS position error after calibration at each workspace pose.
    rho_empirical : ndarray (W,)
        Empirical RMS over the runs of ``|measure(q, estimate) - measure(q, true)|``.
    rho_predicted_max, rho_empirical_max : float
        Maximum of each map over the workspace sample.
    rho_predicted_mean, rho_empirical_mean : float
        RMS of each map over the workspace sample.
    max_iterations : int
        Most solver function evaluations any run needed.
    n_unconverged : int
        Runs whose least-squares solve stopped without meeting its tolerances.
    n_jobs : int
        Worker processes used.
    elapsed_s : float
        Wall-clock time of the simulation.
    """

    robot: str
    params: tuple[str, ...]
    param_kinds: tuple[str, ...]
    runs: int
    seed: int
    deviation_std: NDArray[np.float64]
    predicted_std: NDArray[np.float64]
    empirical_std: NDArray[np.float64]
    ratio: NDArray[np.float64]
    bias: NDArray[np.float64]
    ratio_se: float
    errors: NDArray[np.float64]
    workspace_q: NDArray[np.float64]
    rho_predicted: NDArray[np.float64]
    rho_empirical: NDArray[np.float64]
    rho_predicted_max: float
    rho_empirical_max: float
    rho_predicted_mean: float
    rho_empirical_mean: float
    max_iterations: int
    n_unconverged: int
    n_jobs: int
    elapsed_s: float

    @property
    def max_ratio_deviation(self) -> float:
        """Largest ``|ratio - 1|`` over the parameters."""
        return float(np.max(np.abs(self.ratio - 1.0)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, SI units; per-parameter values map parameter name -> value.

        The per-run errors and the workspace maps are left out (they are large);
        their summaries (max, mean) are included.
        """
        def per_param(a: NDArray[np.float64]) -> dict[str, float]:
            return {n: float(v) for n, v in zip(self.params, a)}

        return {
            "robot": self.robot,
            "params": list(self.params),
            "param_kinds": list(self.param_kinds),
            "runs": self.runs,
            "seed": self.seed,
            "deviation_std": per_param(self.deviation_std),
            "predicted_std": per_param(self.predicted_std),
            "empirical_std": per_param(self.empirical_std),
            "ratio": per_param(self.ratio),
            "bias": per_param(self.bias),
            "ratio_se": self.ratio_se,
            "max_ratio_deviation": self.max_ratio_deviation,
            "n_workspace": int(self.workspace_q.shape[0]),
            "rho_predicted_max_m": self.rho_predicted_max,
            "rho_empirical_max_m": self.rho_empirical_max,
            "rho_predicted_mean_m": self.rho_predicted_mean,
            "rho_empirical_mean_m": self.rho_empirical_mean,
            "max_iterations": self.max_iterations,
            "n_unconverged": self.n_unconverged,
            "n_jobs": self.n_jobs,
            "elapsed_s": self.elapsed_s,
        }


# -- identification -------------------------------------------------------------------------
def _fd_jacobian(model: KinematicModel, q: NDArray[np.float64], x: NDArray[np.float64],
                 w: NDArray[np.float64], W: NDArray[np.float64] | None = None,
                 stations: Any = None) -> NDArray[np.float64]:
    """Weighted Jacobian (m*r, p) of ``measure(q, x)`` at ``x``, by central differences.

    One pair of ``measure`` calls per parameter, each vectorised over the poses;
    the protocol's ``jacobian`` cannot serve here, it holds at the nominal robot only.
    ``W`` (m, r, r), when given, whitens each pose's rows instead of the per-row ``w``.
    """
    J = finite_difference_jacobian(model, q, x, _FD_STEP, stations=stations)
    if W is not None:
        return np.matmul(W, J).reshape(-1, x.size)
    return (J * w[None, :, None]).reshape(-1, x.size)


def identify(model: KinematicModel, q: NDArray[np.float64], y: NDArray[np.float64],
             x0: NDArray[np.float64] | None = None, xtol: float = 1e-12,
             max_nfev: int = 200, stations: Any = None) -> tuple[NDArray[np.float64], int, bool]:
    """Identify the parameter deviations from measurements by nonlinear least squares.

    Minimises ``sum(((measure(q, x) - y) / noise_std)**2)`` over ``x`` with
    Levenberg-Marquardt on the full nonlinear model; with a pose-dependent noise model
    (``model.whitening``) the residual of pose k is ``R_k^{-1/2} (measure - y)``, R_k taken
    at the nominal robot.

    Parameters
    ----------
    model : KinematicModel
    q : array (m, n)
        Poses, radians.
    y : array (m, r)
        Measurements, SI units.
    x0 : array (p,), optional
        Starting point; default the nominal robot (zeros).
    xtol : float
        Relative step tolerance of the solver.
    max_nfev : int
        Most residual evaluations.
    stations : sequence of int, optional
        Each pose's tracker station (0-based) with several stations (default the nearest).

    Returns
    -------
    x : ndarray (p,)
        Estimated parameter deviations.
    nfev : int
        Residual evaluations used.
    converged : bool
        Whether the solver met a tolerance (rather than the evaluation limit).
    """
    from scipy.optimize import least_squares

    w = 1.0 / np.asarray(model.noise_std, dtype=float)
    W, kw = model.whitening(q, stations), ({} if stations is None else {"stations": stations})
    x0 = np.zeros(model.n_params) if x0 is None else np.asarray(x0, dtype=float)

    def resid(x: NDArray[np.float64]) -> NDArray[np.float64]:
        if W is not None:
            return np.einsum("mij,mj->mi", W, model.measure(q, x, **kw) - y).reshape(-1)
        return ((model.measure(q, x) - y) * w).reshape(-1)

    def jac(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return _fd_jacobian(model, q, x, w, W, stations)

    # xtol 1e-12: a relative step of 1e-12 is far below any noise level, and tighter tolerances only
    # add Jacobian evaluations (2p measure calls each) without moving the estimate.
    sol = least_squares(resid, x0, jac=jac, method="lm", xtol=xtol, ftol=1e-12, gtol=1e-12,
                        max_nfev=max_nfev, x_scale="jac")
    return sol.x, int(sol.nfev), bool(sol.status > 0)


# -- one chunk of runs (module level so worker processes can import it) ----------------------
def _run_chunk(model: KinematicModel, q: NDArray[np.float64], dev_std: NDArray[np.float64],
               workspace_q: NDArray[np.float64], n_runs: int,
               seed_seq: np.random.SeedSequence, stations: Any = None) -> tuple[Any, Any, int, int]:
    """Simulate ``n_runs`` calibrations; return (errors (n_runs, p), sum of squared position errors (W,),
    max nfev, unconverged count). ``stations``: each pose's tracker station (default the nearest)."""
    rng = np.random.default_rng(seed_seq)
    p = model.n_params
    noise = np.asarray(model.noise_std, dtype=float)
    W = model.whitening(q, stations)  # pose-dependent noise: draws R_k^{1/2} z = W_k^{-1} z
    kw = {} if stations is None else {"stations": stations}
    errors = np.empty((n_runs, p))
    sq = np.zeros(workspace_q.shape[0])
    worst_nfev, bad = 0, 0
    for k in range(n_runs):
        true = rng.standard_normal(p) * dev_std
        z = rng.standard_normal((q.shape[0], noise.size))
        y = model.measure(q, true, **kw) + (z * noise if W is None else np.linalg.solve(W, z[..., None])[..., 0])
        est, nfev, ok = identify(model, q, y, stations=stations)
        errors[k] = est - true
        robot = ~model.nuisance_mask  # the robot's position error: station frames left out
        d = model.measure(workspace_q, est * robot) - model.measure(workspace_q, true * robot)
        sq += np.einsum("wr,wr->w", d, d)
        worst_nfev = max(worst_nfev, nfev)
        bad += not ok
    return errors, sq, worst_nfev, bad


# -- the public entry point --------------------------------------------------------------------
def _deviation_vector(model: KinematicModel,
                      deviation_std: Mapping[str, float] | NDArray[np.float64] | None) -> NDArray[np.float64]:
    where = "simulate"
    if deviation_std is None:
        deviation_std = DEFAULT_DEVIATION_STD
    if isinstance(deviation_std, Mapping):
        std = dict(DEFAULT_DEVIATION_STD)
        for kind, v in deviation_std.items():
            if kind not in DEFAULT_DEVIATION_STD:
                raise InvalidInputError(f"The 'deviation_std' parameter of {where} has unknown parameter "
                                        f"kind {kind!r}; use 'length' (m) and 'angle' (rad).")
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not np.isfinite(v) \
                    or v < 0:
                raise InvalidInputError(f"The 'deviation_std' parameter of {where} must map each kind to a "
                                        f"finite number >= 0. Got {kind}={v!r} instead.")
            std[kind] = float(v)
        return np.array([std[k] for k in model.param_kinds])
    arr = np.array(deviation_std, dtype=float).reshape(-1)
    if arr.size != model.n_params or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InvalidInputError(f"The 'deviation_std' parameter of {where} must be a mapping kind -> std "
                                f"or {model.n_params} finite numbers >= 0.")
    return arr


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it stops the workers), not each worker's."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Drop the queued chunks and end the worker processes now, without waiting for their chunks."""
    stop = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if stop is not None:
        stop()
        return
    # Before shutdown, which forgets the processes; the pool has no public way to end them before 3.14.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=1.0)
    # Wait for the pool's manager thread, which notices the ended workers at once: left
    # running, it closes its wake-up pipe under the interpreter's exit handler, which then
    # prints a traceback (OSError: Bad file descriptor) after the one-line message.
    pool.shutdown(wait=True, cancel_futures=True)


def _default_jobs(n_chunks: int) -> int:
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, n_chunks))


# long: checks, chunking, the process pool with its Ctrl-C handling, and the summary, in order
@validate_params({"model": Instance(KinematicModel, what="a KinematicModel"),
                  "runs": Int(1, None), "seed": Int(0, None),
                  "n_jobs": NoneOr(Int(1, None)), "progress": NoneOr(_CallableC())})
def simulate(model: KinematicModel, plan: Plan | NDArray[np.float64], runs: int = 1000, seed: int = 0,
             n_jobs: int | None = None,
             deviation_std: Mapping[str, float] | NDArray[np.float64] | None = None,
             workspace: int | NDArray[np.float64] = 2000,
             progress: Callable[[int, int], None] | None = None) -> SimulationResult:
    """Simulate ``runs`` calibrations of ``model`` with the poses of ``plan``.

    Parameters
    ----------
    model : KinematicModel
    plan : Plan or array (m, n)
        Measurement poses, radians; must lie inside the joint limits and
        identify every parameter.
    runs : int
        Number of simulated calibrations N (>= 2).
    seed : int
        Seed of every random draw; same seed, same result, whatever ``n_jobs``.
    n_jobs : int, optional
        Worker processes (default: one per available CPU, at most one per chunk of
        :data:`CHUNK_RUNS` runs); 1 runs everything in this process.
    deviation_std : mapping or array, optional
        Std of the true parameter deviations: ``{"length": m, "angle": rad}``
        (missing kinds keep :data:`DEFAULT_DEVIATION_STD`: 1 mm, 0.1 deg) or one
        value per parameter.
    workspace : int or array (W, n)
        Workspace poses where the position error after calibration is measured,
        or how many to draw uniformly inside the joint limits (seeded by ``seed``).
    progress : callable, optional
        Called as ``progress(runs_done, runs)`` after each chunk.

    Returns
    -------
    SimulationResult

    Raises
    ------
    PlanError
        The plan has the wrong shape or leaves the joint limits.
    NotIdentifiableError
        The plan cannot identify every parameter (too few poses, singular information).
    InvalidInputError
        A bad ``runs``, ``seed``, ``n_jobs``, ``deviation_std`` or ``workspace``.
    """
    where = "simulate"
    runs = check_limit(check_int(runs, "runs", where, minimum=2), "MAX_SIMULATE_RUNS", "the 'runs' parameter",
                       where)
    seed = check_int(seed, "seed", where, minimum=0)
    if n_jobs is not None:
        n_jobs = check_limit(check_int(n_jobs, "n_jobs", where, minimum=1), "MAX_JOBS",
                             "the 'n_jobs' parameter", where)
    ev = evaluate(model, plan, where="simulate")  # checks limits, shape and identifiability
    q = ev.q
    dev = _deviation_vector(model, deviation_std)

    root = np.random.SeedSequence(seed)
    ws_seq, chunk_root = root.spawn(2)
    if isinstance(workspace, (int, np.integer)) and not isinstance(workspace, bool):
        n_ws = check_limit(check_int(workspace, "workspace", where, minimum=1), "MAX_SIMULATE_WORKSPACE",
                           "the 'workspace' parameter", where)
        wq = model.random_poses(n_ws, np.random.default_rng(ws_seq))
    else:
        wq = model.check_plan(workspace, "simulate (workspace)", tol=np.inf)

    rho_pred = position_error_rms(model, ev.covariance, wq)

    sizes = [CHUNK_RUNS] * (runs // CHUNK_RUNS) + ([runs % CHUNK_RUNS] if runs % CHUNK_RUNS else [])
    seqs = chunk_root.spawn(len(sizes))
    jobs = _default_jobs(len(sizes)) if n_jobs is None else min(n_jobs, len(sizes))

    t0 = time.perf_counter()
    outs: list[Any] = [None] * len(sizes)
    done = 0
    if jobs == 1:
        for i, (size, s) in enumerate(zip(sizes, seqs)):
            outs[i] = _run_chunk(model, q, dev, wq, size, s, ev.stations)
            done += size
            if progress:
                progress(done, runs)
    else:
        pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
        try:
            futs = [pool.submit(_run_chunk, model, q, dev, wq, n, s, ev.stations) for n, s in zip(sizes, seqs)]
            for i, f in enumerate(futs):
                outs[i] = f.result()
                done += sizes[i]
                if progress:
                    progress(done, runs)
        except BaseException:
            # Ctrl-C (or any failure): the pool's own exit would wait for every queued chunk.
            _stop_pool(pool)
            raise
        pool.shutdown()
    elapsed = time.perf_counter() - t0

    errors = np.concatenate([o[0] for o in outs], axis=0)
    sq = np.zeros(wq.shape[0])
    for o in outs:  # fixed chunk order: the sum does not depend on the worker count
        sq += o[1]
    rho_emp = np.sqrt(sq / runs)
    emp = errors.std(axis=0, ddof=1)
    pred = np.asarray(ev.std, dtype=float)
    return SimulationResult(
        robot=model.name,
        params=model.param_names,
        param_kinds=model.param_kinds,
        runs=runs,
        seed=seed,
        deviation_std=readonly(dev),
        predicted_std=readonly(pred),
        empirical_std=readonly(emp),
        ratio=readonly(emp / pred),
        bias=readonly(errors.mean(axis=0)),
        ratio_se=float(1.0 / math.sqrt(2.0 * (runs - 1))),
        errors=readonly(errors),
        workspace_q=readonly(wq),
        rho_predicted=readonly(rho_pred),
        rho_empirical=readonly(rho_emp),
        rho_predicted_max=float(rho_pred.max()),
        rho_empirical_max=float(rho_emp.max()),
        rho_predicted_mean=float(np.sqrt(np.mean(rho_pred ** 2))),
        rho_empirical_mean=float(np.sqrt(np.mean(rho_emp ** 2))),
        max_iterations=max(o[2] for o in outs),
        n_unconverged=sum(o[3] for o in outs),
        n_jobs=jobs,
        elapsed_s=elapsed,
    )


def decimal_aligned(numbers: list[str]) -> list[str]:
    """Pad number strings so that their decimal points share one column (all the same width).

    ``["0.00798", "13.4", "1.02"]`` -> ``[" 0.00798", "13.4    ", " 1.02   "]``: numbers of
    three significant digits differ in their digits after the point, so right-aligning them
    alone leaves the points (and the magnitudes) out of line.
    """
    parts = [(t.split(".", 1) + [""])[:2] if "." in t else [t, None] for t in numbers]
    left = max((len(a) for a, _ in parts), default=0)
    right = max((len(b) + 1 for _, b in parts if b is not None), default=0)
    return [a.rjust(left) + ("." + b if b is not None else "").ljust(right) for a, b in parts]


def format_simulation(res: SimulationResult, title: str | None = None) -> str:
    """A readable table: predicted vs empirical std (mm, mdeg), their ratio, and rho."""
    from .evaluation import format_std

    lines = [title or f"Monte-Carlo calibration of {res.robot!r}: {res.runs} runs, seed {res.seed}", ""]
    w = max(len(n) for n in (*res.params, "parameter"))  # the header is a column too
    shown = [(format_std(float(sp), k), format_std(float(se), k)[0])
             for k, sp, se in zip(res.param_kinds, res.predicted_std, res.empirical_std)]
    pred = decimal_aligned([a for (a, _), _ in shown])
    emp = decimal_aligned([b for _, b in shown])
    wp, we = max(len("predicted"), *map(len, pred)), max(len("empirical"), *map(len, emp))
    lines.append(f"  {'parameter':<{w}}  {'predicted':>{wp}}  {'empirical':>{we}}  {'ratio':>6}  unit")
    for name, ((_, unit), _), a, b, r in zip(res.params, shown, pred, emp, res.ratio):
        lines.append(f"  {name:<{w}}  {a:>{wp}}  {b:>{we}}  {r:6.3f}  {unit}")
    lines.append("")
    lines.append(f"  ratio: empirical/predicted std; its standard error for normal errors is "
                 f"{res.ratio_se:.3f} (1/sqrt(2(N-1)))")
    lines.append(f"  max |ratio - 1|:   {res.max_ratio_deviation:.3f}")
    n_ws = res.workspace_q.shape[0]
    lines.append(f"  position error after calibration over {n_ws} workspace poses (rho, RMS):")
    lines.append(f"    predicted  max {res.rho_predicted_max * 1e3:.4f} mm   mean {res.rho_predicted_mean * 1e3:.4f} mm")
    lines.append(f"    empirical  max {res.rho_empirical_max * 1e3:.4f} mm   mean {res.rho_empirical_mean * 1e3:.4f} mm")
    if res.n_unconverged:
        lines.append(f"  warning: {res.n_unconverged} run(s) stopped before the solver's tolerances")
    lines.append(f"  time: {res.elapsed_s:.2f} s on {res.n_jobs} process(es)")
    return "\n".join(lines)

