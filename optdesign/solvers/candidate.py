"""The candidate-based registry methods ``exchange`` and ``relax``: thin callers of the pipeline.

Both build candidate poses from the model's joint box
(:func:`optdesign.candidates.make_candidates`), or take the user's own poses
(``candidates=array_or_Plan``), run :func:`optdesign.candidates.design_in_box` (the
relaxation with its KW bound certified over the box, the exact design over the candidates,
a local polish of the poses) or, on the user's poses, :func:`optdesign.candidates.design_on_blocks`
(the plan is chosen among them only), and evaluate the plan against the tightest of the
model's closed-form bound (Hadamard, planar models) and the relaxation bound.

* ``exchange`` -- Fedorov exchange from greedy and random starts.
* ``relax`` -- the rounded relaxation as one more start of the same exchange.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import criteria as C
from ..candidates import CandidateSettings, design_in_box, design_on_blocks, make_candidates
from ..errors import PlanError
from ..limits import check_limit
from ..models.base import model_fingerprint
from ..plan import Plan
from ..result import OPTIMAL, USER_LIMIT, Result, status_for
from .._station_choice import station_count
from .base import Method, Problem
from .feasibility import FEASIBLE_SOURCE, cell_candidates, joint_box

__all__ = ["CandidateMethod", "ExchangeMethod", "RelaxMethod", "OPTIONS"]

#: The options every candidate method accepts (their defaults are CandidateSettings').
#: ``candidates`` is either kind names (an alias of ``kinds``) or the user's own poses.
OPTIONS = ("n_candidates", "kinds", "starts", "polish", "polish_designs", "box_rounds",
           "box_starts", "kw_gap", "tol", "max_iter", "max_swaps", "pool_size", "relax_solver")


def _periodic_in(model: Any, lower: Any, upper: Any) -> np.ndarray:
    """Revolute joints whose box ``[lower, upper]`` spans a full turn (box searches do not stop
    at their limits); a cell's margin-shrunk box spans less, so its joints are not periodic.
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    rev = np.array([t == "revolute" for t in model.joint_types], dtype=bool)
    return rev & (hi - lo >= 2 * np.pi * (1 - 1e-12))


def _is_kinds(value: Any) -> bool:
    return isinstance(value, str) or (isinstance(value, (tuple, list)) and len(value) > 0
                                      and all(isinstance(v, str) for v in value))


def _feasible(model: Any) -> Any:
    """The model's measuring-cell filter ``q -> bool (m,)``, or None (no cell: every pose)."""
    cell = model.cell
    if cell is None:
        return None
    return lambda q: cell.feasible(model, q)


#: The bound's source when prior information is given (measured poses, tolerances).
AUGMENTATION_SOURCE = "augmentation (prior information fixed)"


def result_bounds(sel: C.Bounds, source: str, kind: str, problem: Problem, k: int) -> C.Bounds:
    """The bounds of a candidate method's result, with their kind.

    Over the joint box the relaxation (with ``M0`` fixed, the augmentation, when there is a
    prior) is proven, and tightened by the model's closed-form bound of the same problem;
    over sampled feasible poses of a cell it is an estimate, kept alone (the proven box
    bound is the facade's, see :func:`optdesign._design.finish`).
    """
    from dataclasses import replace

    if problem.prior is not None:
        source = AUGMENTATION_SOURCE if source == "relaxation" else f"{AUGMENTATION_SOURCE}, {source}"
    sel = replace(sel, source=source, sources={name: source for name in sel.sources}, kind=kind,
                  kinds={})
    if kind != C.PROVEN:
        return sel
    return C.tightest(problem.closed_form_bounds(k), sel)


def method_extras(prior: Any, crit: Any) -> dict[str, Any]:
    """``evaluate`` keywords for a method's result: its prior (M0) and a task criterion."""
    from ..prior import Prior

    extras: dict[str, Any] = {}
    if prior is not None:
        extras["prior"] = Prior(np.asarray(prior, dtype=float), None, "prior information")
    if isinstance(crit, C.LinearCriterion) and crit.W is not None:
        extras["task"] = crit
    return extras


def _jacobian_of(model: Any) -> Any:
    """The model's batched weighted Jacobian, with the exact derivatives of the per-pose
    kernels for the box searches (:func:`optdesign.candidates.box.fd_blocks`) when CasADi
    can build them for this model."""
    from ..candidates.box import BoxJacobian
    from ..kernels.pose import pose_derivatives

    return BoxJacobian(model.weighted_jacobian, pose_derivatives(model))


def _box_setup(model: Any, n_candidates: int, kinds: Any, rng: np.random.Generator
               ) -> tuple[Any, Any, Any, Any, Any, Any]:
    """(feasible filter, candidates, their blocks, box lower, upper, periodic joints)."""
    feasible = _feasible(model)
    cand_q = cell_candidates(model, n_candidates, rng)
    if cand_q is None:
        cand_q = make_candidates(model, n_candidates, kinds, rng, feasible=feasible).q
    lo, hi = joint_box(model)
    cand_q = np.array(cand_q)
    return (feasible, cand_q, np.asarray(model.weighted_jacobian(cand_q), dtype=float), lo, hi,
            _periodic_in(model, lo, hi))


def box_design(model: Any, k: int, crit: Any, st: CandidateSettings, rng: np.random.Generator,
               pipeline: str, prior: Any = None, where: str = "design") -> tuple[Any, str]:
    """The candidate pipeline over the model's joint box (or its cell's feasible poses).

    Returns the engine's outcome and the source of its bound (:func:`bound_kind` of it says
    whether it is proven). The one place that sets the
    candidates, box, periodic joints and feasibility up, so that ``evaluate``'s certified
    bound (:mod:`optdesign._certified_bounds`) is exactly the one ``relax`` reports. The
    relaxation is kept per model (its cell included) and candidates: a second method from the
    same seed, or another pose count, reuses it (the same numbers). With several tracker
    stations the design is over (pose, station) pairs (:func:`pair_design`): its bound is an
    estimate over the sampled pairs (the box search holds one station rule).
    """
    if station_count(model) > 1:
        out, _, _, source, _ = pair_design(model, k, crit, st, rng, pipeline, prior, where)
        return out, source
    feasible, cand_q, B, lo, hi, periodic = _box_setup(model, st.n_candidates, st.kinds, rng)
    out = design_in_box(_jacobian_of(model), lo, hi, cand_q, B, k, crit,
                        np.asarray(model.param_scales, dtype=float), st, rng, pipeline,
                        prior=prior, feasible=feasible, periodic=periodic,
                        where=where, memo=model_fingerprint(model))
    return out, ("relaxation" if feasible is None else FEASIBLE_SOURCE)


def box_relaxation(model: Any, k: int, crit: Any, st: CandidateSettings, rng: np.random.Generator,
                   prior: Any = None, where: str = "design") -> tuple[Any, str]:
    """The certified relaxation of :func:`box_design` alone (no exact design: a bound only).

    Returns the :class:`~optdesign.candidates.pipeline_box.BoxRelaxation` (its ``bounds(k)``
    are those :func:`box_design` reports, for any k without a prior) and the bound's source.
    """
    from ..candidates.pipeline_box import relax_in_box

    feasible, cand_q, B, lo, hi, periodic = _box_setup(model, st.n_candidates, st.kinds, rng)
    box = relax_in_box(_jacobian_of(model), lo, hi, cand_q, B, k, crit,
                       np.asarray(model.param_scales, dtype=float), st, prior=prior,
                       feasible=feasible, periodic=periodic, where=where,
                       memo=model_fingerprint(model))
    return box, ("relaxation" if feasible is None else FEASIBLE_SOURCE)


def bound_kind(source: str) -> str:
    """The kind of the bound :func:`box_design` names by ``source``: proven over the joint
    box, an estimate over the sampled feasible poses of a cell."""
    return C.ESTIMATE if source in (FEASIBLE_SOURCE, PAIR_SOURCE) else C.PROVEN


#: The bound's source over (pose, station) pairs of sampled candidates, and of the user's.
PAIR_SOURCE = "relaxation over (pose, station) pairs of the feasible poses (sampled)"
USER_PAIR_SOURCE = "relaxation over (pose, station) pairs of the given candidates"


def pair_design(model: Any, k: int, crit: Any, st: CandidateSettings, rng: np.random.Generator,
                pipeline: str, prior: Any, where: str, user_q: Any = None) -> tuple[Any, ...]:
    """The candidate pipeline over (pose, station) pairs, for a model with several stations.

    A candidate is a pose seen from one station that sees it (the cell with that station
    alone); its block is the pose's weighted Jacobian from that station. The plan is chosen
    among the pairs (no local polish of the poses), so the relaxation over the pairs bounds
    it: proven for the user's candidates, an estimate over sampled poses.

    Returns the engine's outcome, the poses, their stations (0-based), the bound's source
    and its kind.
    """
    from .._station_choice import feasible_per_station, station_blocks

    if user_q is None:
        cand_q = cell_candidates(model, st.n_candidates, rng)
        if cand_q is None:
            cand_q = make_candidates(model, st.n_candidates, st.kinds, rng).q
        else:   # the cell's sampler keeps the poses their nearest station sees: uniform
            # poses beside them, of which those only another station sees become pairs too
            lo, hi = joint_box(model)
            extra = rng.uniform(lo, hi, size=(st.n_candidates, lo.size))
            cand_q = np.concatenate([np.asarray(cand_q, dtype=float), extra])
    else:
        cand_q = np.asarray(user_q, dtype=float)
    ok = feasible_per_station(model, cand_q)
    pose_i, station_i = np.nonzero(ok)
    if not pose_i.size:
        raise PlanError(f"{where}: no candidate pose is seen by any tracker station.")
    B = station_blocks(model, cand_q)[pose_i, station_i]
    scales = np.asarray(model.param_scales, dtype=float)
    out = design_on_blocks(B, k, crit, scales, st, rng, pipeline, prior=prior, where=where)
    idx = np.asarray(out.indices)
    if user_q is None:
        return out, cand_q[pose_i[idx]], station_i[idx], PAIR_SOURCE, C.ESTIMATE
    return out, cand_q[pose_i[idx]], station_i[idx], USER_PAIR_SOURCE, C.PROVEN


class CandidateMethod(Method):
    """Design over candidate poses in the joint box; subclasses set ``name`` and ``pipeline``."""

    modules: tuple[str, ...] = ("scipy",)
    #: The pipeline of :mod:`optdesign.candidates.pipeline` (``"exchange"`` or ``"relax"``).
    pipeline: str = "relax"

    def solve(self, problem: Problem) -> Result:
        """Design ``problem.poses`` poses (default ``model.default_poses``).

        Options: those of :class:`~optdesign.candidates.CandidateSettings` named in
        :data:`OPTIONS`, and ``candidates``: kind names ("grid", "vertices", "random"), or
        an (N, n) array or :class:`~optdesign.plan.Plan` of poses to choose the plan among.
        """
        from ..evaluation import evaluate

        model, crit = problem.model, problem.criterion
        where = f"method {self.name!r}"
        options = dict(problem.options)
        user_q = None
        if "candidates" in options and not _is_kinds(options["candidates"]):
            user_q = self._user_poses(options.pop("candidates"), model, where)
            if model.cell is not None and station_count(model) < 2:   # several: pairs seen only
                model.cell.require_feasible(model, user_q, f"the candidate poses given to {where}")
        st = self.settings(options)
        k = model.default_poses if problem.poses is None else int(problem.poses)
        rng = np.random.default_rng(problem.seed)
        scales = np.asarray(model.param_scales, dtype=float)
        stations = None
        if station_count(model) > 1:
            out, poses, stations, source, kind = pair_design(model, k, crit, st, rng, self.pipeline,
                                                             problem.prior, where, user_q)
        elif user_q is None:
            out, source = box_design(model, k, crit, st, rng, self.pipeline, problem.prior, where)
            poses, kind = out.poses, bound_kind(source)
        else:
            out = design_on_blocks(model.weighted_jacobian(user_q), k, crit, scales, st, rng,
                                   self.pipeline, prior=problem.prior, where=where)
            # Proven for the problem asked: the plan is chosen among the given poses.
            poses, source, kind = user_q[out.indices], "relaxation over the given candidates", C.PROVEN
        bounds = result_bounds(out.bounds, source, kind, problem, k)
        plan = Plan(poses, model.joint_names, model.name, source=f"optdesign method {self.name}",
                    stations=stations)
        ev = evaluate(model, plan, bounds, **method_extras(problem.prior, crit))
        M = C.information_matrix(model.weighted_jacobian(plan.q, stations))
        if problem.prior is not None:
            M = M + problem.prior
        eff = crit.efficiency(crit.value(M, scales), bounds, model.n_params)
        status = status_for(eff, kind=bounds.kind_of(crit.name), hit_limit=out.hit_limit)
        said = bounds.sources.get(crit.name, bounds.source)
        if status == OPTIMAL:
            msg = f"The plan reaches the proven {said} bound: it is optimal."
        elif status == USER_LIMIT:
            msg = "An iteration cap stopped the exchange; the design is the best found."
        else:
            msg = (f"Converged; {crit.name}-efficiency {eff:.9f} against the {said} bound"
                   f"{'' if kind == C.PROVEN else ' (an estimate, not a proof)'}.")
        if "kw_gap" in out.info:
            over = "the joint box" if kind == C.PROVEN else "the sampled feasible poses of the cell"
            msg += (f" Relaxation bound certified to a KW gap of {out.info['kw_gap']:.1e} over "
                    f"{over} (local search).")
        info = dict(out.info)
        info.update(n_poses=k, select_efficiency=out.efficiency,
                    relaxation_bounds={"log_det_max": out.bounds.log_det_max,
                                       "a_min": out.bounds.a_min, "source": source, "kind": kind})
        return Result(plan=plan, status=status, message=msg, method=self.name,
                      criterion=crit.name, evaluation=ev, bounds=bounds, info=info)

    def settings(self, options: dict[str, Any]) -> CandidateSettings:
        """The method's settings from ``options`` (without user candidate poses)."""
        where = f"method {self.name!r}"
        st = CandidateSettings.from_options(options, where, allowed=OPTIONS,
                                            aliases={"candidates": "kinds"})
        check_limit(st.n_candidates, "MAX_CANDIDATES", "the 'n_candidates' option", where)
        return st

    def check_options(self, options: Any) -> None:
        """Validate ``options`` before the method runs (user candidate poses are checked then)."""
        opts = dict(options)
        if "candidates" in opts and not _is_kinds(opts["candidates"]):
            opts.pop("candidates")
        self.settings(opts)

    @staticmethod
    def _user_poses(value: Any, model: Any, where: str) -> np.ndarray:
        """The user's candidate poses (N, n), inside the joint limits (one-line error otherwise)."""
        q = value.q if isinstance(value, Plan) else value
        try:
            return model.check_plan(q, where=f"the 'candidates' option of {where}")
        except PlanError as e:
            raise PlanError(str(e).replace("The plan given to", "The poses given to")
                            .replace("of the plan given to", "of the poses given to")) from None


class ExchangeMethod(CandidateMethod):
    """Fedorov exchange over candidate poses (registry name ``"exchange"``)."""

    name = "exchange"
    pipeline = "exchange"


class RelaxMethod(CandidateMethod):
    """Relaxation + rounding + exchange from all starts (registry name ``"relax"``)."""

    name = "relax"
    pipeline = "relax"
