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
the kinematics and the noise, its joint limits, parameters and measuring cell) and the prior
(the user's cache folder, or the folder the environment variable ``OPTDESIGN_CACHE_DIR``
names; never inside the package). Without a prior the relaxation does not depend on the pose
count (its weights sum to one): it is kept once, for one pose, and restated for every count,
as :mod:`optdesign.solvers.relax_cache` does for ``auto``; with a prior, per pose count.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import criteria as C
from .formats import cache
from .formats.cache import CACHE_ENV
from .models import KinematicModel
from .models.base import model_fingerprint as fingerprint

__all__ = ["certified_bounds", "feasible_estimate", "report_bounds", "keep_relax_certificate",
           "model_fingerprint", "CACHE_ENV", "SEED", "PendingBoxBound", "BOX_WAIT_S"]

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
    """The bounds ``design(model, m, method="relax", seed=SEED)`` reports, with ``prior`` fixed.

    Its certified relaxation alone: the exact design and its polish that follow in ``relax``
    do not change them.
    """
    from .candidates import CandidateSettings
    from .solvers.candidate import bound_kind, box_relaxation

    st_fast = CandidateSettings.from_options({"polish": False}, "evaluate")
    box, source = box_relaxation(model, m, _relax_crit(criterion), st_fast,
                                 np.random.default_rng(SEED), prior=prior, where="evaluate")
    b = box.bounds(m)
    kind = bound_kind(source)
    if prior is not None:
        source = "augmentation (prior information fixed)" if source == "relaxation" else \
            f"augmentation (prior information fixed), {source}"
    return C.Bounds(b.log_det_max, b.a_min, source, dict(b.linear_min), kind=kind)


def _restated(b: C.Bounds, k0: float, k: float, p: int) -> C.Bounds:
    """Bounds ``b`` of every plan of ``k0`` poses restated for ``k`` poses, without a prior:
    the relaxation's weights sum to one, so k poses scale its information by k (D: ``+ p log
    (k / k0)``, A and linear criteria: ``* k0 / k``)."""
    r = k0 / float(k)
    return C.Bounds(b.log_det_max + p * math.log(k / k0), b.a_min * r, b.source,
                    {n: v * r for n, v in b.linear_min.items()}, dict(b.sources), b.kind,
                    dict(b.kinds))


def _bound_key(model: KinematicModel, m: int, prior: Any, criterion: Any, *extra: Any
               ) -> tuple[str, bool]:
    """(the cache key of :func:`_bounds_for`'s figures, whether they are kept for one pose)."""
    w = _digest(getattr(criterion, "W", None))
    if prior is not None:
        return model_fingerprint(model, m, *extra, _digest(prior), w), False
    return model_fingerprint(model, 1, *extra, "per pose", w), True


def _bounds_for(model: KinematicModel, m: int, prior: Any, criterion: Any, *extra: Any,
                cached_only: bool = False) -> C.Bounds | None:
    """The relaxation bounds of :func:`_relax_bounds` for m poses, cached.

    Without a prior they are kept once per model (its cell included) and criterion, for one
    pose (:func:`_restated`), and restated for every m: a sweep over pose counts, or a design
    and the ``evaluate`` of a plan of another size, relax once. With a prior (measured poses,
    tolerances) the bound depends on m through ``M0 / m``: kept per m.
    """
    key, per_pose = _bound_key(model, m, prior, criterion, *extra)
    if not per_pose:
        return _cached(key, None if cached_only else
                       (lambda: _relax_bounds(model, m, prior, criterion)))
    b = _cached(key, None if cached_only else
                (lambda: _restated(_relax_bounds(model, m, None, criterion), m, 1, model.n_params)))
    return None if b is None else _restated(b, 1, m, model.n_params)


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
    return C.tightest(closed, _bounds_for(box, m, prior, criterion, cached_only=cached_only))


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
    key, per_pose = _bound_key(model, m, prior, criterion)
    if key not in _MEMORY:
        b = C.Bounds(proven.log_det_max, proven.a_min, proven.source, dict(proven.linear_min),
                     kind=C.PROVEN)
        if per_pose:      # kept as the bound of one pose, restated for every m
            b = _restated(b, m, 1, model.n_params)
        _MEMORY[key] = b
        cache.write("bounds", key, _to_json(b) or {})


def feasible_estimate(model: KinematicModel, m: int, prior: Any = None,
                      criterion: Any = None) -> C.Bounds | None:
    """The estimate over sampled feasible poses of the model's cell (seed :data:`SEED`, cached),
    as ``relax`` computes it; None without a cell or when it cannot be computed."""
    from .errors import OptdesignError

    if model.cell is None:
        return None
    try:
        b = _bounds_for(model, m, prior, criterion, "cell")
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


#: Longest wait (s), at the end of a design in a cell, for the proven box bound computed
#: beside it (:class:`PendingBoxBound`); then the result reports the estimate alone and says so.
BOX_WAIT_S = 300.0


def _box_main(conn: Any, model: KinematicModel, m: int, prior: Any, criterion: Any) -> None:
    """The forked process: the proven box bound's cached figures, sent back (and stored on disk)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the caller stops it (Ctrl-C reaches both)
    try:
        box = model if model.cell is None else model.with_setup(cell=None)
        _compile_now(box)
        certified_bounds(model, m, prior, criterion)
        key, _ = _bound_key(box, m, prior, criterion)
        conn.send(("ok", key, _MEMORY.get(key)))
    except BaseException:  # noqa: BLE001 - the caller computes it itself and sees the error
        conn.send(("failed", None, None))
    finally:
        conn.close()


def _compile_now(model: KinematicModel) -> None:
    """The robot's pose kernels, compiled here (their quick stage, about a second) unless on
    disk or being built: the box bound's local searches call them thousands of times, several
    times faster compiled than in CasADi's virtual machine. Nothing when CasADi is missing."""
    try:
        from .kernels import compiled
        from .kernels.pose import pose_functions

        compiled.kernels(model, pose_functions(model), now=True)
    except (ImportError, AttributeError, NotImplementedError):
        pass


class PendingBoxBound:
    """The proven box bound of a design in a cell (:func:`certified_bounds`), computed in a
    forked process on a spare core while the design searches (Linux, two or more cores;
    otherwise nothing starts and :func:`report_bounds` computes it when asked, as before).

    :meth:`wait` puts the result where :func:`certified_bounds` finds it; it returns False
    when the process did not finish within its time limit (the bound is then not known).
    """

    def __init__(self, model: KinematicModel, m: int, prior: Any, criterion: Any) -> None:
        import warnings

        from .solvers.relax_cache import _spare_core

        self._proc, self._conn = None, None
        if not _spare_core() or certified_bounds(model, m, prior, criterion, cached_only=True) \
                is not None or (prior is None and m * model.n_meas < model.n_params):
            return
        import multiprocessing as mp

        fork = mp.get_context("fork")
        self._conn, child = fork.Pipe(duplex=False)
        try:
            self._proc = fork.Process(target=_box_main, args=(child, model, m, prior, criterion),
                                      daemon=True, name="optdesign-box-bound")
            with warnings.catch_warnings():
                # As for the relaxation beside auto's search (solvers.relax_cache): the threads
                # of this process are BLAS pools, restarted around the fork.
                warnings.filterwarnings("ignore", r".*multi-threaded.*fork", DeprecationWarning)
                self._proc.start()
        except OSError:                  # no process to be had: computed when asked
            self._proc = None
        finally:
            child.close()

    @property
    def alongside(self) -> bool:
        """Whether a process computes the bound beside the caller."""
        return self._proc is not None

    def wait(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` s (default :data:`BOX_WAIT_S`) and keep what the process
        sent; False when it was still computing (it is then stopped)."""
        if self._proc is None:
            return True
        got = None
        try:
            if self._conn.poll(BOX_WAIT_S if timeout is None else max(0.0, float(timeout))):
                got = self._conn.recv()
        except (EOFError, OSError):      # the process died: computed when asked
            got = ("failed", None, None)
        finally:
            self.cancel(wait=got is not None)
        if got is None:
            return False
        if got[0] == "ok" and got[2] is not None:
            _MEMORY[got[1]] = got[2]
        return True

    def cancel(self, wait: bool = False) -> None:
        """Stop the process (if any) and release it; ``wait``: let it exit by itself first."""
        if self._proc is not None:
            if wait:
                self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join()
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
