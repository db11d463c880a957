"""Backend API for other calibration tools: pick k measurements, with a certificate.

:func:`select` chooses k of N candidate blocks (weighted Jacobians or regressor rows,
(N, r, p)); :func:`select_continuous` chooses k poses in a box given only a Jacobian
callable. Neither needs a robot model. Both validate their inputs, run the candidate
pipeline (:mod:`optdesign.candidates.pipeline`) and wrap its outcome in a
:class:`SelectResult` with the exact design, the approximate-design weights of the
relaxation, and a certified bound on what *any* k-point design can reach
(Kiefer-Wolfowitz, see :mod:`optdesign.candidates.certificate`).

Examples
--------
>>> import numpy as np, optdesign
>>> rng = np.random.default_rng(0)
>>> blocks = rng.normal(size=(200, 2, 6))
>>> res = optdesign.select(blocks, k=5, seed=0)
>>> res.indices.shape, res.status in ("optimal", "converged")
((5,), True)
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ._validation import Bool as _Bool, Callable as _CallableC
from ._validation import Array as _ArrayC, Int as _IntC, NoneOr as _NoneOr, Str as _Str, validate_params
from . import criteria as C
from ._interrupt import stop_on_ctrl_c
from .limits import check_limit
from ._select_blocks import base_parameters, check_blocks, unscaled
from ._threads import with_single_blas_thread
from ._validation import check_array, check_choice, check_int, readonly
from .candidates import (CandidateSettings, EngineOutcome, box_poses, design_in_box,
                         design_on_blocks)
from .candidates import apply_feasible
from .candidates.box import batched_jacobian
from .errors import InvalidInputError
from .evaluation import finite_blocks
from .result import CONVERGED, OPTIMAL, USER_LIMIT, status_for

__all__ = ["SelectResult", "select", "select_continuous", "SELECT_METHODS", "base_parameters"]

#: ``"exchange"``: Fedorov exchange from greedy and random starts; ``"relax"``: the rounded
#: relaxation as one more start of the same exchange (the same names as :func:`design`'s
#: methods); ``"auto"``: an alias of ``"relax"``.
SELECT_METHODS = ("auto", "relax", "exchange")

#: Default ``max_time`` of :func:`select_continuous`, seconds (a slow Jacobian callable ran
#: for over 600 s without one).
DEFAULT_MAX_TIME = 300.0

#: The settings :func:`select` accepts (the box ones belong to :func:`select_continuous`).
_BLOCK_SETTINGS = ("starts", "relax_solver", "tol", "max_iter", "max_swaps", "pool_size")

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SelectResult:
    """What :func:`select` and :func:`select_continuous` return. All arrays are read-only.

    The field names are :class:`optdesign.Result`'s where they mean the same
    (``status``, ``message``, ``solve_time_s``, ``info``).

    Attributes
    ----------
    indices : ndarray (k,) of int
        The chosen candidates, sorted (distinct). For :func:`select_continuous`,
        indices into :attr:`candidates` of the design *before* the local polish.
    weights : ndarray (N,)
        The approximate design (relaxation), ``w >= 0``, ``sum w = 1``.
    criterion : str
        ``"D"`` or ``"A"``.
    value : float
        Criterion of the exact design (prior included): ``log det M`` (D) or
        ``trace(S M^-1 S)`` (A), in the units of the blocks.
    bounds : Bounds
        Certified bounds for every k-point design from the candidates (or the box).
    efficiency : float
        Efficiency of the design against :attr:`bounds`; 1 means proven optimal.
    status : str
        ``"optimal"``, ``"converged"`` or ``"user_limit"`` (see :func:`optdesign.result.status_for`).
    message : str
    method : str
    solve_time_s : float
        Wall-clock time, seconds.
    poses : ndarray (k, n) or None
        The poses (:func:`select_continuous` only); also :attr:`x`.
    candidates : ndarray (N, n) or None
        The candidate poses (:func:`select_continuous` only).
    info : dict
        Details: ``n_candidates``, ``support`` (indices with w > 0), ``relax_gap``
        (KW gap of the weights), ``relax_iterations``, ``swaps``, ``start_values``,
        ``bound`` (the figures behind the bounds), ...
    """

    indices: NDArray[np.int64]
    weights: Array
    criterion: str
    value: float
    bounds: C.Bounds
    efficiency: float
    status: str
    message: str
    method: str
    solve_time_s: float
    poses: Array | None = None
    candidates: Array | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("indices", "weights", "poses", "candidates"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, readonly(v))

    @property
    def k(self) -> int:
        """Number of points chosen."""
        return int(self.indices.size)

    @property
    def time_s(self) -> float:
        """Older name of :attr:`solve_time_s`."""
        return self.solve_time_s

    @property
    def x(self) -> Array | None:
        """The poses (k, n), as :attr:`optdesign.Result.x` (None for :func:`select`)."""
        return self.poses

    @property
    def success(self) -> bool:
        """True when the design is usable as an answer (``optimal`` or ``converged``)."""
        return self.status in (OPTIMAL, CONVERGED)

    def __repr__(self) -> str:
        # The weights hold one entry per candidate (10^5 of them): show the figures instead.
        return (f"SelectResult(k={self.k}, criterion={self.criterion!r}, status={self.status!r}, "
                f"efficiency={self.efficiency:.6f}, indices={self.indices.tolist()}, "
                f"support={int(np.count_nonzero(self.weights > 0))} of {self.weights.size}, "
                f"method={self.method!r}, solve_time_s={self.solve_time_s:.3f})")


# -- validation --------------------------------------------------------------------------------
def _check_overflow(B: Array, what: str, where: str) -> None:
    """One line when the information matrix of ``B`` would overflow (blocks scaled by 1e200
    used to end in "rank 0"): the test of :func:`optdesign.evaluation.finite_blocks`."""
    try:
        finite_blocks(B, what, where)
    except InvalidInputError:
        big = float(np.max(np.abs(B)))
        raise InvalidInputError(f"{what} of {where} reaches {big:.3g}: the sums of its squares "
                                "(the information matrix) overflow; rescale it.") from None


class _OutOfTime(BaseException):
    """Raised by the checked ``jac_fn`` once ``max_time`` has passed (caught in select_continuous).

    A BaseException, like KeyboardInterrupt, so that the ``except Exception`` of the callers
    between (the batched-form detection) let it through."""


def _checked_jac_fn(jac_fn: Callable[[Array], Array], where: str,
                    deadline: float) -> tuple[Callable[[Array], Array], list[int]]:
    """``jac_fn`` wrapped: its output must be real, finite, not overflowing and of one shape,
    and no call starts after ``deadline`` (perf_counter seconds). Returns it and a call counter."""
    seen: list[Any] = [None]
    calls = [0]

    def fn(q: Array) -> Array:
        if time.perf_counter() > deadline:
            raise _OutOfTime
        calls[0] += 1
        try:
            out = np.asarray(jac_fn(q))
        except (InvalidInputError, _OutOfTime):
            raise
        if np.iscomplexobj(out):
            raise InvalidInputError(f"The 'jac_fn' parameter of {where} returned complex values; "
                                    "it must return real numbers.")
        try:
            out = np.asarray(out, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"The 'jac_fn' parameter of {where} must return an array of "
                                    "numbers.") from None
        # The shape of one pose's block, for one pose (n,) or a batch (m, n).
        shape = out.shape[1:] if np.ndim(q) == 2 and out.ndim >= 2 else out.shape
        shape = shape[1:] if len(shape) == 3 and shape[0] == 1 else shape
        if seen[0] is None:
            seen[0] = shape
        elif shape != seen[0]:
            raise InvalidInputError(f"The 'jac_fn' parameter of {where} changed its output shape "
                                    f"from {seen[0]} to {shape} between calls.")
        if not np.all(np.isfinite(out)):
            raise InvalidInputError(f"The 'jac_fn' parameter of {where} returned "
                                    f"{int(np.sum(~np.isfinite(out)))} non-finite value(s) (NaN or "
                                    f"inf) at a pose inside the box.")
        _check_overflow(out, "The output of 'jac_fn'", where)
        return out

    return fn, calls


def _check_common(k: Any, criterion: Any, scales: Any, method: Any, seed: Any, p: int,
                  where: str) -> tuple[int, C.Criterion, Array, str, int | None]:
    k = check_int(k, "k", where, minimum=1)
    crit = C.get(criterion, where)
    if scales is None:
        sc = np.ones(p)
    else:
        sc = check_array(scales, "scales", where, shape=(p,))
        if np.any(sc <= 0):
            raise InvalidInputError(f"The 'scales' parameter of {where} must hold numbers > 0. "
                                    f"Got {sc.tolist()} instead.")
    meth = check_choice(method, "method", where, SELECT_METHODS)
    if seed is not None:
        seed = check_int(seed, "seed", where, minimum=0)
    return k, crit, sc, meth, seed


def _check_prior(prior: Any, fixed: Any, B: Array, where: str) -> tuple[Array | None, Any]:
    """The prior information (p, p) plus the information of the ``fixed`` candidates."""
    N, r, p = B.shape
    M0 = None
    if prior is not None:
        M0 = check_array(prior, "prior_information", where, shape=(p, p))
        if not np.allclose(M0, M0.T, rtol=1e-10, atol=0.0) or \
                np.linalg.eigvalsh(0.5 * (M0 + M0.T))[0] < -1e-10 * max(np.abs(M0).max(), 1e-300):
            raise InvalidInputError(f"The 'prior_information' parameter of {where} must be a "
                                    f"symmetric positive semi-definite ({p}, {p}) matrix.")
        M0 = 0.5 * (M0 + M0.T)
    idx = None
    if fixed is not None:
        try:
            idx = np.asarray(fixed).reshape(-1)
        except (TypeError, ValueError):
            idx = None
        if idx is None or not np.issubdtype(idx.dtype, np.integer) or idx.size == 0 or \
                np.any(idx < 0) or np.any(idx >= N) or np.unique(idx).size != idx.size:
            raise InvalidInputError(f"The 'fixed' parameter of {where} must be distinct candidate "
                                    f"indices in [0, {N}). Got {fixed!r} instead.")
        Mf = C.information_matrix(B[idx])
        M0 = Mf if M0 is None else M0 + Mf
    return M0, idx


def _wrap(o: EngineOutcome, crit: C.Criterion, meth: str, t0: float) -> SelectResult:
    status = status_for(o.efficiency, hit_limit=o.hit_limit)
    if status == OPTIMAL:
        msg = "The design reaches the relaxation bound: it is optimal."
    elif status == USER_LIMIT:
        msg = "An iteration cap stopped the exchange; the design is the best found."
    else:
        msg = (f"Converged; efficiency {o.efficiency:.6f} against the relaxation bound (the exact "
               f"optimum lies between the two).")
    eff = 0.0 if o.efficiency is None else float(o.efficiency)
    return SelectResult(indices=o.indices, weights=o.relax.weights, criterion=crit.name,
                        value=o.value, bounds=o.bounds, efficiency=eff, status=status,
                        message=msg, method=meth, solve_time_s=time.perf_counter() - t0,
                        poses=o.poses, candidates=o.candidates, info=o.info)


def _check_callable(f: Any, name: str, where: str, optional: bool = True) -> None:
    if not callable(f) and not (optional and f is None):
        raise InvalidInputError(f"The '{name}' parameter of {where} must be callable. "
                                f"Got {type(f).__name__} instead.")


def _engine_method(meth: str) -> str:
    return "relax" if meth == "auto" else meth


@stop_on_ctrl_c()
@validate_params({"k": _IntC(1, None), "criterion": _Str(), "method": _Str(),
                  "scales": _NoneOr(_ArrayC(ndim=1)), "seed": _NoneOr(_IntC(0, None)),
                  "prior_information": _NoneOr(_ArrayC(ndim=2)), "reduce": _Bool()})
@with_single_blas_thread
def select(blocks: Array | Sequence[Array], k: int, criterion: str = "D",
           scales: Array | None = None, method: str = "relax", seed: int | None = None, *,
           prior_information: Array | None = None, fixed: Sequence[int] | None = None,
           reduce: bool = False, **settings: Any) -> SelectResult:
    """Choose k of N candidate blocks for a D- or A-optimal design, with a certificate.

    Parameters
    ----------
    blocks : array (N, r, p), or list of N arrays (r, p)
        Weighted Jacobians (rows divided by their noise std) or regressor rows
        of the candidates; a 2-D (N, p) array means one row per candidate.
    k : int
        Number of distinct (new) candidates to choose (``k * r >= p`` without a prior).
    criterion : {"D", "A"}
        D: maximise ``log det M``; A: minimise ``trace(S M^-1 S)``,
        ``M = M0 + sum_chosen B_i^T B_i``.
    scales : array (p,), optional
        ``S = diag(scales)`` of the A-criterion (ones by default).
    method : {"relax", "exchange", "auto"}
        ``"exchange"``: Fedorov exchange from ``starts`` greedy/random starts;
        ``"relax"``: the rounded relaxation (Pukelsheim-Rieder) plus the same starts;
        ``"auto"``: the same as ``"relax"``.
    seed : int, optional
        Seed of the random starts; the same seed gives the same result.
    prior_information : array (p, p), optional
        Information already known (e.g. of a plan measured before), in the blocks' units:
        the design augments it, and k may then be below ``ceil(p / r)``.
    fixed : sequence of int, optional
        Candidates already chosen: their information joins the prior and they are not
        chosen again.
    reduce : bool
        Design on the base parameters of the blocks (:func:`optdesign.base_parameters`: the
        columns the candidates can identify, by pivoted QR) instead of refusing
        rank-deficient blocks; ``scales`` and ``prior_information`` are restricted to the
        same columns, and ``info["base_index"]`` lists them.
    **settings
        ``starts`` (8), ``relax_solver`` ("numpy" or "cvxpy"), ``tol`` (1e-7, the target KW
        gap of the relaxation; the bound is valid for any gap), ``max_iter`` (2000),
        ``max_swaps`` (1000), ``pool_size`` (2000): see
        :class:`~optdesign.candidates.CandidateSettings`.

    Returns
    -------
    SelectResult
        ``bounds`` hold for *every* choice of k candidates (repeats allowed):
        ``log det M <= bounds.log_det_max`` and ``trace(S M^-1 S) >= bounds.a_min``.

    Raises
    ------
    InvalidInputError
        A malformed argument (one-line message naming it).
    NotIdentifiableError
        Too few poses, or the candidates together cannot identify all parameters.
    """
    t0 = time.perf_counter()
    where = "select"
    B, e = check_blocks(blocks, where)
    N, r, p = B.shape
    k, crit, sc, meth, seed = _check_common(k, criterion, scales, method, seed, p, where)
    base = None
    if reduce:
        base = base_parameters(B)
        B, sc, p = B[..., base.index], sc[base.index], base.rank
        if prior_information is not None:
            prior_information = check_array(prior_information, "prior_information", where,
                                            ndim=2)[np.ix_(base.index, base.index)]
    st = CandidateSettings.from_options(settings, where, allowed=_BLOCK_SETTINGS, word="parameter")
    M0, idx = _check_prior(None if prior_information is None else
                           np.ldexp(check_array(prior_information, "prior_information", where), -2 * e),
                           fixed, B, where)
    out = design_on_blocks(B, k, crit, sc, st, np.random.default_rng(seed), _engine_method(meth),
                           prior=M0, exclude=idx, where=where)
    out = unscaled(out, e, crit, p, where)
    if base is not None:
        out.info["base_index"] = base.index
    if idx is not None:
        out.info["fixed"] = idx
    return _wrap(out, crit, meth, t0)


@stop_on_ctrl_c()
@validate_params({"jac_fn": _CallableC(), "lower": _ArrayC(ndim=1), "upper": _ArrayC(ndim=1),
                  "k": _IntC(1, None), "criterion": _Str(), "method": _Str(),
                  "scales": _NoneOr(_ArrayC(ndim=1)), "seed": _NoneOr(_IntC(0, None)),
                  "prior_information": _NoneOr(_ArrayC(ndim=2)),
                  "feasible": _NoneOr(_CallableC())})
@with_single_blas_thread
def select_continuous(jac_fn: Callable[[Array], Array], lower: Array, upper: Array, k: int,
                      criterion: str = "D", scales: Array | None = None, method: str = "relax",
                      seed: int | None = None, *, candidates: Array | None = None,
                      prior_information: Array | None = None,
                      max_time: float | None = DEFAULT_MAX_TIME,
                      feasible: Callable[[Array], Any] | None = None,
                      **settings: Any) -> SelectResult:
    """Choose k poses in a box for a D- or A-optimal design, given only a Jacobian callable.

    Candidates (grid, limit vertices and random poses in the box, plus any given) are
    scored by the relaxation; the Kiefer-Wolfowitz sensitivity is then maximised over the
    *box* by L-BFGS-B from the best candidates, and any pose beating the candidates joins
    them and the relaxation is solved again (up to ``box_rounds`` times). The exact design
    comes from rounding and exchange over the candidates, then (``polish=True``) all k poses
    are optimised together by L-BFGS-B inside the box.

    The bound is certified over the box *to the accuracy of the local search*: it holds if
    the largest sensitivity in the box is at one of the local maxima found (or at a
    candidate). A missed global maximum of the sensitivity would make the bound too low.

    Parameters
    ----------
    jac_fn : callable
        ``f(q)``: (n,) -> (r, p), or batched (m, n) -> (m, r, p) (detected);
        the weighted Jacobian (rows divided by their noise std).
    lower, upper : array (n,)
        The box.
    k : int
        Number of poses.
    criterion, scales, method, seed, prior_information
        As in :func:`select`.
    candidates : array (m, n), optional
        Extra candidate poses (e.g. a known good plan).
    max_time : float or None
        Seconds after which no new ``jac_fn`` call starts (300 by default; None: no limit;
        a slow callable has no other limit). When it runs out after the candidates' blocks are known, the result is the
        best design over the candidates with status ``"user_limit"``, and its bound holds
        over the candidates only; before, a one-line InvalidInputError says so.
    feasible : callable, optional
        ``f(q) -> bool (m,)`` for poses (m, n): the poses allowed (e.g. those of a measuring
        cell). Candidates it rejects are dropped; box maxima and polished poses join only
        when it accepts them, so every pose returned satisfies it.
    **settings
        Those of :func:`select` and ``n_candidates`` (2000), ``kinds`` ("grid", "vertices",
        "random"), ``box_rounds`` (6), ``box_starts`` (8), ``polish`` (True),
        ``polish_designs`` (3): see :class:`~optdesign.candidates.CandidateSettings`.

    Returns
    -------
    SelectResult
        With ``poses`` (k, n) and ``candidates`` (N, n).
    """
    t0 = time.perf_counter()
    where = "select_continuous"
    _check_callable(jac_fn, "jac_fn", where, optional=False)
    lo = check_array(lower, "lower", where, ndim=1)
    hi = check_array(upper, "upper", where, shape=(lo.size,))
    if np.any(lo > hi):
        j = int(np.flatnonzero(lo > hi)[0])
        raise InvalidInputError(f"The 'lower' parameter of {where} must be <= 'upper'; "
                                f"coordinate {j} has {lo[j]} > {hi[j]}.")
    st = CandidateSettings.from_options(settings, where, word="parameter")
    check_limit(st.n_candidates, "MAX_CANDIDATES", "the 'n_candidates' parameter", where)
    _check_callable(feasible, "feasible", where)
    limit = np.inf if max_time is None else float(check_array(max_time, "max_time", where, ndim=0))
    if not limit > 0:
        raise InvalidInputError(f"The 'max_time' parameter of {where} must be a number of seconds "
                                f"> 0. Got {max_time!r} instead.")
    checked, calls = _checked_jac_fn(jac_fn, where, t0 + limit)
    try:
        jac, r, p = batched_jacobian(checked, lo, hi, where)
        k, crit, sc, meth, seed = _check_common(k, criterion, scales, method, seed, p, where)
        M0 = None
        if prior_information is not None:
            M0, _ = _check_prior(prior_information, None, np.zeros((1, r, p)), where)
        rng = np.random.default_rng(seed)
        q_c, _ = box_poses(lo, hi, st.n_candidates, st.kinds, rng)
        if candidates is not None:
            extra = check_array(candidates, "candidates", where, shape=(None, lo.size))
            q_c = np.concatenate([np.clip(extra, lo, hi), q_c])
        if feasible is not None:
            q_c = q_c[apply_feasible(feasible, q_c, where)]
        B_c = jac(q_c)
    except _OutOfTime:
        raise InvalidInputError(f"{where}: max_time of {limit:g} s ran out after {calls[0]} jac_fn "
                                "call(s), before the candidates' blocks were known; raise max_time "
                                "or lower n_candidates.") from None
    try:
        out = design_in_box(jac, lo, hi, q_c, B_c, k, crit, sc, st, rng, _engine_method(meth),
                            prior=M0, feasible=feasible, where=where)
    except _OutOfTime:
        # No jac_fn call left: the best design over the candidates whose blocks are known.
        out = dataclasses.replace(design_on_blocks(B_c, k, crit, sc, st, rng, _engine_method(meth),
                                                   prior=M0, where=where), hit_limit=True)
        res = _wrap(out, crit, meth, t0)
        object.__setattr__(res, "poses", readonly(q_c[out.indices]))
        object.__setattr__(res, "candidates", readonly(q_c))
        object.__setattr__(res, "message", f"max_time of {limit:g} s ran out after {calls[0]} jac_fn "
                           "call(s): the design is the best over the candidates, and its bound "
                           "holds over the candidates only (not the box).")
        res.info["max_time_hit"] = True
        return res
    return _wrap(out, crit, meth, t0)

