"""The bounds a plan's efficiencies are measured against: one function for design and evaluate.

:func:`report_bounds` picks, for one problem (model with its cell, pose count m, prior
information ``M0``, criterion), the bounds a plan is reported against, so that
``design(...)`` and ``evaluate(robot, plan, ...)`` state the same efficiencies:

* **proven** bounds (no plan of the problem does better): the model's closed form (Hadamard
  for planar chains, in its augmentation form with ``M0``), a method's relaxation over the
  joint box with its KW certificate (with ``M0`` fixed under a prior), and, when none is
  known, the bound ``design(model, m, method="relax", seed=0)`` certifies
  (:func:`certified_bounds`, over the joint box, the measuring cell ignored);
* in a measuring cell, an **estimate** besides: the relaxation over sampled feasible poses of
  the cell, widened with the plan's own poses when the plan beats it
  (:func:`optdesign.solvers.feasibility.widened_estimate`), so that no efficiency against
  it exceeds 1. The proven box bound is then reported too: the efficiency against it is a
  true lower estimate of the plan's quality.

The best bounds known for a problem are kept (in memory, and on disk with
:mod:`optdesign.formats.cache`), keyed by the problem's scope
(:func:`optdesign.solvers.base.bound_scope`): a later ``evaluate`` of the plan finds the
bound its design reported. The rule for the proven bounds is one: the tightest of those
known for the scope (the closed form, the design's, a method's, the cached certificate),
never a looser one. A design's bound may be a method's looser first-run relaxation (``auto``
at a low effort states its KW gap): ``evaluate`` of any other plan of the problem computes
the certificate (stated KW gap 1e-4) and reports against the tighter of the two, and so does
every design and evaluate of that scope after it; ``evaluate`` of the design's own plan uses
what the design used (the certificate only if it was known then or since), so that its
numbers equal the design's.

The certified relaxation takes seconds for a 6-joint arm, so it is cached the same way:
keyed by a fingerprint of the model (its weighted Jacobian at fixed probe poses, which holds
the kinematics and the noise, its joint limits, parameters and measuring cell), the pose
count and the prior (the user's cache folder, or the folder the environment variable
``OPTDESIGN_CACHE_DIR`` names; never inside the package).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import criteria as C
from .formats import cache
from .formats.cache import CACHE_ENV
from .models import KinematicModel
from .models.base import model_fingerprint as fingerprint

__all__ = ["certified_bounds", "feasible_estimate", "report_bounds", "keep_relax_certificate",
           "model_fingerprint", "CACHE_ENV", "SEED"]

#: The seed of the candidates, as ``design(..., method="relax", seed=SEED)``.
SEED = 0
#: Version of the cached figures: bump when the certificate's computation changes.
_VERSION = 2

_MEMORY: dict[str, C.Bounds] = {}
#: The bounds last reported per problem scope: (proven, estimate, the plan's digest).
_KNOWN: dict[str, tuple[C.Bounds | None, C.Bounds | None, str]] = {}


def model_fingerprint(model: KinematicModel, m: int, *extra: Any) -> str:
    """A hex digest naming ``model``'s kinematics, noise, limits, parameters and cell, and ``m``."""
    return fingerprint(model, int(m), _VERSION, *extra)


def _digest(a: Any) -> str:
    import hashlib

    if a is None:
        return "-"
    return hashlib.sha256(np.ascontiguousarray(np.round(np.asarray(a, dtype=float), 12))
                          .tobytes()).hexdigest()[:16]


def _plan_digest(q: Any) -> str:
    """A digest of the plan's poses whatever their order (an ordered plan is the same plan)."""
    rows = np.round(np.atleast_2d(np.asarray(q, dtype=float)), 12) + 0.0   # -0.0 -> 0.0
    return _digest(rows[np.lexsort(rows.T[::-1])])


def _relax_crit(criterion: Any) -> C.Criterion:
    """The criterion the certifying relaxation runs for: a task criterion's own (its bound
    needs its W), else D (its run reports the A figures too)."""
    return criterion if getattr(criterion, "W", None) is not None else C.D


def _relax_bounds(model: KinematicModel, m: int, prior: Any = None, criterion: Any = None
                  ) -> C.Bounds:
    """The bounds ``design(model, m, method="relax", seed=SEED)`` reports, with ``prior`` fixed."""
    from .candidates import CandidateSettings
    from .solvers.candidate import bound_kind, box_design

    # The bounds are fixed before the exact design and its polish: skip the polish.
    st_fast = CandidateSettings.from_options({"polish": False}, "evaluate")
    out, source = box_design(model, m, _relax_crit(criterion), st_fast,
                             np.random.default_rng(SEED), "relax", prior=prior, where="evaluate")
    kind = bound_kind(source)
    if prior is not None:
        source = "augmentation (prior information fixed)" if source == "relaxation" else \
            f"augmentation (prior information fixed), {source}"
    return C.Bounds(out.bounds.log_det_max, out.bounds.a_min, source, dict(out.bounds.linear_min),
                    kind=kind)


def _to_json(b: C.Bounds | None) -> dict[str, Any] | None:
    if b is None:
        return None
    return {"log_det_max": b.log_det_max, "a_min": b.a_min, "source": b.source,
            "linear_min": dict(b.linear_min), "sources": dict(b.sources), "kinds": dict(b.kinds)}


def _from_json(d: Any) -> C.Bounds | None:
    try:
        if d is None:
            return None
        kinds = {str(k): str(v) for k, v in d["kinds"].items()}
        return C.Bounds(float(d["log_det_max"]), float(d["a_min"]), str(d["source"]),
                        {str(k): float(v) for k, v in d["linear_min"].items()},
                        {str(k): str(v) for k, v in d["sources"].items()},
                        C.ESTIMATE if C.ESTIMATE in kinds.values() else C.PROVEN, kinds)
    except (KeyError, TypeError, ValueError, AttributeError):
        return None  # a foreign cache file: compute again


def _cached(key: str, compute: Any) -> C.Bounds | None:
    """The bound stored under ``key``, else ``compute()`` (stored); None when ``compute`` is."""
    if key not in _MEMORY:
        b = _from_json(cache.read("bounds", key))
        if b is None:
            if compute is None:
                return None
            b = compute()
            cache.write("bounds", key, _to_json(b) or {})
        _MEMORY[key] = b
    return _MEMORY[key]


def certified_bounds(model: KinematicModel, m: int, prior: Any = None,
                     criterion: Any = None, cached_only: bool = False) -> C.Bounds | None:
    """Proven bounds for every plan of ``m`` poses of ``model`` with prior information
    ``prior`` (M0, (p, p)), over the joint box (the measuring cell ignored; cached).

    The model's closed-form bounds when it has them (planar chains) and the criterion needs
    no relaxation, else the relaxation bound of ``relax``; None when no bound can be
    computed (too few poses), or, with ``cached_only``, when it is not known yet.
    """
    from .evaluation import default_bounds

    closed = default_bounds(model, m, prior)
    needs_w = getattr(criterion, "W", None) is not None
    if closed is not None and not needs_w:
        return closed
    if prior is None and m * model.n_meas < model.n_params:
        return None
    box = model if model.cell is None else model.with_setup(cell=None)
    return C.tightest(closed, _cached(_certificate_key(box, m, prior, criterion), None if cached_only
                                      else (lambda: _relax_bounds(box, m, prior, criterion))))


def _certificate_key(box: KinematicModel, m: int, prior: Any, criterion: Any) -> str:
    return model_fingerprint(box, m, _digest(prior), _digest(getattr(criterion, "W", None)))


#: The options of ``relax`` that leave its bounds as the certificate's (it skips the polish).
_SAME_BOUNDS = frozenset({"polish"})


def keep_relax_certificate(model: KinematicModel, m: int, prior: Any, criterion: Any, seed: Any,
                           options: dict[str, Any], bounds: C.Bounds | None) -> None:
    """Keep the bounds of a ``design(..., method="relax")`` run as this problem's certificate
    when that run is the certificate's own computation (seed :data:`SEED`, the default
    settings, over the joint box, the criterion the certificate runs for): the same numbers,
    not computed twice."""
    if (bounds is None or model.cell is not None or seed != SEED or not set(options) <= _SAME_BOUNDS
            or _relax_crit(criterion) is not criterion):
        return
    proven = bounds.only(C.PROVEN)
    if proven is None or proven.value("D") is None or proven.value("A") is None:
        return
    key = _certificate_key(model, m, prior, criterion)
    if key not in _MEMORY:
        b = C.Bounds(proven.log_det_max, proven.a_min, proven.source, dict(proven.linear_min),
                     kind=C.PROVEN)
        _MEMORY[key] = b
        cache.write("bounds", key, _to_json(b) or {})


def feasible_estimate(model: KinematicModel, m: int, prior: Any = None,
                      criterion: Any = None) -> C.Bounds | None:
    """The estimate over sampled feasible poses of the model's cell (seed :data:`SEED`, cached),
    as ``relax`` computes it; None without a cell or when it cannot be computed."""
    from .errors import OptdesignError

    if model.cell is None:
        return None
    key = model_fingerprint(model, m, "cell", _digest(prior), _digest(getattr(criterion, "W", None)))
    try:
        b = _cached(key, lambda: _relax_bounds(model, m, prior, criterion))
    except OptdesignError:
        return None        # too few feasible poses to relax over: the plan's own widen it
    if b is None:
        return None
    return b if b.kind == C.ESTIMATE else C.Bounds(b.log_det_max, b.a_min, b.source,
                                                    dict(b.linear_min), kind=C.ESTIMATE)


def _criteria(criterion: Any) -> tuple[C.Criterion, ...]:
    return (C.D, C.A) if getattr(criterion, "W", None) is None else (C.D, C.A, criterion)


def report_bounds(model: KinematicModel, q: Any, prior: Any = None, criterion: Any = None,
                  found: C.Bounds | None = None, *, known: bool = False, remember: bool = False,
                  compute: bool = True) -> tuple[C.Bounds | None, C.Bounds | None]:
    """``(bounds, box_bounds)`` plan ``q`` of this problem is reported against.

    Parameters
    ----------
    model : KinematicModel
        With its measuring cell, if any.
    q : array (m, n)
        The plan (its poses widen a cell's estimate when they beat it).
    prior : ndarray (p, p), optional
        ``M0``.
    criterion : Criterion, optional
        The problem's criterion (a task criterion's bound needs its W).
    found : Bounds, optional
        Bounds a method computed for this problem (proven components and estimates).
    known : bool
        Start from the bounds last reported for this problem (``evaluate``: the bounds of
        the design that produced the plan). For any plan but that design's own, the
        certificate is added as well (computed when ``compute`` and not cached): a design's
        bound may be looser.
    remember : bool
        Keep the bounds reported as those of this problem (``design``).
    compute : bool
        Compute the certified bound over the box when it is needed (no proven bound known,
        or ``known`` for another plan than the design's; seconds for a spatial arm); else
        only a cached one is used. A cached certificate is always used: the proven bounds
        are the tightest known. In a cell the estimate is always computed (an efficiency
        against it needs it).

    Returns
    -------
    bounds : Bounds or None
        Without a cell, the tightest proven bounds known; in a cell, the estimate over the
        feasible poses (widened with the plan's poses when they beat it).
    box_bounds : Bounds or None
        In a cell, the tightest proven bounds over the joint box; None without a cell.
    """
    from .evaluation import default_bounds
    from .solvers.base import bound_scope
    from .solvers.feasibility import widened_estimate

    q = np.atleast_2d(np.asarray(q, dtype=float))
    m = q.shape[0]
    scope = bound_scope(model, m, prior, criterion)
    digest = _plan_digest(q)
    last = (_KNOWN.get(scope) or _read_known(scope)) if known else (None, None, "")
    proven = C.tightest(default_bounds(model, m, prior), last[0],
                        None if found is None else found.only(C.PROVEN))
    name = getattr(criterion, "name", "D")
    missing = (proven is None or proven.value(name) is None
               or (name in ("D", "A") and proven.value("A" if name == "D" else "D") is None))
    # The certificate is computed when no bound is known, and by evaluate for any plan but
    # the design's own (the design's bound may be looser); a cached one is always used.
    certify = missing or (known and digest != last[2])
    from .errors import OptdesignError

    try:
        proven = C.tightest(proven, certified_bounds(model, m, prior, criterion,
                                                     cached_only=not (compute and certify)))
    except OptdesignError:
        pass            # no relaxation for this problem (e.g. too few candidates): no bound
    estimate = None
    if model.cell is not None:
        estimate = C.widest(last[1], None if found is None else found.only(C.ESTIMATE))
        if estimate is None:
            estimate = feasible_estimate(model, m, prior, criterion)
        estimate = widened_estimate(model, q, estimate, _criteria(criterion), prior)
    if remember:
        _KNOWN.pop(scope, None)
        _KNOWN[scope] = (proven, estimate, digest)
        while len(_KNOWN) > 256:
            _KNOWN.pop(next(iter(_KNOWN)))
        cache.write("problem-bounds", scope, {"proven": _to_json(proven),
                                              "estimate": _to_json(estimate), "plan": digest})
    scoped = [None if b is None else C.Bounds(b.log_det_max, b.a_min, b.source, dict(b.linear_min),
                                              dict(b.sources), b.kind, dict(b.kinds), scope)
              for b in (proven, estimate)]
    return (scoped[1], scoped[0]) if model.cell is not None else (scoped[0], None)


def _read_known(scope: str) -> tuple[C.Bounds | None, C.Bounds | None, str]:
    d = cache.read("problem-bounds", scope) or {}
    return _from_json(d.get("proven")), _from_json(d.get("estimate")), str(d.get("plan", ""))


def _clear_memory() -> None:
    """Forget the in-memory caches (tests)."""
    _MEMORY.clear()
    _KNOWN.clear()
