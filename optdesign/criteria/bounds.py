"""Certified bounds on what any plan of m poses can reach, and how they combine.

A bound is valid on its own, so the componentwise tightest of several valid bounds is valid
too (:func:`tightest`). ``source`` has one format everywhere: the name of the source when
every component comes from one (``"hadamard"``, ``"relaxation"``), else
``"D: relaxation; A: hadamard"`` with a clause per criterion.

Every component has a declared kind: :data:`PROVEN` (a closed form, a relaxation over the
joint box certified by its KW gap, the augmentation with ``M0`` fixed: no plan does better)
or :data:`ESTIMATE` (a relaxation over sampled feasible poses of a measuring cell: an
estimate of the optimum from below, never a proof). Only a proven component can make a plan
``optimal``; estimates combine by the widest (:func:`widest`), proven bounds by the tightest.
``scope`` names the problem a bound was computed for (pose count, prior, criterion, cell),
so that a bound is only ever used for that problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Bounds", "tightest", "widest", "hadamard_bounds", "d_efficiency", "a_efficiency",
           "OPTIMAL_TOL", "is_optimal", "PROVEN", "ESTIMATE"]

#: A bound no plan of the problem can beat.
PROVEN = "proven"
#: An estimate of the optimum from below (relaxation over sampled feasible poses): a plan
#: may beat it, so it proves nothing.
ESTIMATE = "estimate"

#: A plan whose efficiency against a certified bound is at least ``1 - OPTIMAL_TOL`` is
#: reported ``optimal``: the bound proves no plan is better by more than this. The one
#: optimality tolerance of the package.
OPTIMAL_TOL = 1e-8


def is_optimal(efficiency: float | None, tol: float = OPTIMAL_TOL) -> bool:
    """True when ``efficiency`` (against a certified bound) proves optimality to ``tol``."""
    return efficiency is not None and bool(np.isfinite(efficiency)) and efficiency >= 1.0 - tol


@dataclass(frozen=True)
class Bounds:
    """Certified bounds for plans of ``m`` poses.

    Attributes
    ----------
    log_det_max : float
        No plan of m poses has ``log det M`` above this (``inf``: no bound known).
    a_min : float
        No plan of m poses has an A-value (m^2) below this (``0``: no bound known).
    source : str
        Where the bound comes from, in the one format of :func:`tightest`.
    linear_min : dict
        Lower bounds of further linear criteria (``trace(W M^-1)``), by criterion name
        (e.g. the task-pose criterion ``"I"``), m^2.
    sources : dict
        The source of each component, by criterion name (``{"D": "hadamard", ...}``).
    kind : {"proven", "estimate"}
        The kind of every component not named in ``kinds``.
    kinds : dict
        The kind of each component, by criterion name.
    scope : str or None
        The problem the bound was computed for (:func:`optdesign.solvers.base.bound_scope`);
        None: not stated (a bound the caller vouches for).
    """

    log_det_max: float = math.inf
    a_min: float = 0.0
    source: str = ""
    linear_min: dict[str, float] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    kind: str = PROVEN
    kinds: dict[str, str] = field(default_factory=dict)
    scope: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in (PROVEN, ESTIMATE):
            raise ValueError(f"bound kind must be {PROVEN!r} or {ESTIMATE!r}, not {self.kind!r}")
        if not self.sources and self.source:
            srcs = {}
            if np.isfinite(self.log_det_max):
                srcs["D"] = self.source
            if self.a_min > 0:
                srcs["A"] = self.source
            for name in self.linear_min:
                srcs[name] = self.source
            object.__setattr__(self, "sources", srcs)
        names = [n for n in ("D", "A", *self.linear_min) if self.value(n) is not None]
        object.__setattr__(self, "kinds", {n: self.kinds.get(n, self.kind) for n in names})

    def kind_of(self, name: str) -> str | None:
        """The kind of criterion ``name``'s component (None when there is none)."""
        return self.kinds.get(name) if self.value(name) is not None else None

    def only(self, kind: str) -> "Bounds | None":
        """The components of ``kind`` only (None when there is none)."""
        keep = [n for n, k in self.kinds.items() if k == kind]
        if not keep:
            return None
        return Bounds(self.log_det_max if "D" in keep else math.inf,
                      self.a_min if "A" in keep else 0.0,
                      _source_text({n: self.sources.get(n, self.source) for n in keep}),
                      {n: v for n, v in self.linear_min.items() if n in keep},
                      {n: self.sources.get(n, self.source) for n in keep}, kind,
                      {n: kind for n in keep}, self.scope)

    def value(self, name: str) -> float | None:
        """The bound for criterion ``name`` (None when none is known)."""
        if name == "D":
            return float(self.log_det_max) if np.isfinite(self.log_det_max) else None
        v = self.a_min if name == "A" else self.linear_min.get(name, 0.0)
        return float(v) if v > 0 and np.isfinite(v) else None


def _source_text(sources: dict[str, str]) -> str:
    names = set(sources.values())
    if len(names) == 1:
        return next(iter(names))
    return "; ".join(f"{k}: {v}" for k, v in sources.items())


def _combine(bounds: tuple[Bounds | None, ...], tight: bool) -> Bounds | None:
    """Per component, the tightest (``tight``) or the widest of the bounds that have it."""
    valid = [b for b in bounds if b is not None]
    if not valid:
        return None
    best: dict[str, tuple[float, str, str]] = {}      # name -> (value, source, kind)
    for b in valid:
        for name in ("D", "A", *b.linear_min):
            v = b.value(name)
            if v is None:
                continue
            score = -v if name == "D" else v          # larger score: tighter bound
            old = best.get(name)
            if old is None or (score > old[0] if tight else score < old[0]):
                best[name] = (score, b.sources.get(name, b.source), b.kinds.get(name, b.kind))
    value = {n: (-sc if n == "D" else sc) for n, (sc, _, _) in best.items()}
    sources = {n: src for n, (_, src, _) in best.items()}
    kinds = {n: k for n, (_, _, k) in best.items()}
    scopes = {b.scope for b in valid}
    return Bounds(value.get("D", math.inf), value.get("A", 0.0),
                  _source_text(sources) if sources else valid[0].source,
                  {n: v for n, v in value.items() if n not in ("D", "A")}, sources,
                  valid[0].kind if not kinds else (PROVEN if set(kinds.values()) == {PROVEN}
                                                   else ESTIMATE),
                  kinds, scopes.pop() if len(scopes) == 1 else None)


def tightest(*bounds: Bounds | None) -> Bounds | None:
    """The componentwise tightest of several certified bounds (None when none is given).

    The least ``log_det_max`` and the greatest lower bound of each linear criterion; the
    result's ``source`` names where each component came from, ``kinds`` its kind. Give it
    bounds of one problem; an estimate among proven bounds makes its component an estimate.
    """
    return _combine(bounds, tight=True)


def widest(*bounds: Bounds | None) -> Bounds | None:
    """The componentwise widest of several estimates of one problem (None when none is given).

    Each estimate is the optimum over some feasible poses found: the largest is the best
    estimate of the optimum over the whole feasible set.
    """
    return _combine(bounds, tight=False)


def hadamard_bounds(diag_per_pose: NDArray[np.float64] | None, m: int,
                    scales: NDArray[np.float64],
                    prior: NDArray[np.float64] | None = None) -> Bounds | None:
    """Closed-form bounds for models whose information diagonal does not depend on the poses.

    With ``diag(M) = m d`` for every plan, Hadamard's inequality gives
    ``det M <= prod(m d)``, and ``(M^-1)_ii >= 1 / M_ii`` gives
    ``trace(S M^-1 S) >= sum s_i^2 / (m d_i)``; both hold with equality exactly
    when M is diagonal (eq. 4 of the seed paper for the planar chain). With prior
    information ``M0`` (the augmentation form) both hold for ``M0 + M`` with
    ``diag(M0) + m d`` in place of ``m d``: the inequalities hold for every positive
    definite matrix.
    """
    if diag_per_pose is None:
        return None
    d = m * np.asarray(diag_per_pose, dtype=float)
    source = "hadamard"
    if prior is not None:
        d = d + np.diag(np.asarray(prior, dtype=float))
        source = "hadamard (with the prior information)"
    s = np.asarray(scales, dtype=float)
    with np.errstate(divide="ignore"):
        return Bounds(float(np.sum(np.log(d))), float(np.sum(s ** 2 / d)), source)


def d_efficiency(logdet: float, logdet_max: float, p: int) -> float:
    """``(det M / det_max)^(1/p)``, in [0, 1] when the bound is valid."""
    if not np.isfinite(logdet):
        return 0.0
    return float(np.exp((logdet - logdet_max) / p))


def a_efficiency(a: float, a_min: float) -> float:
    """``A_min / A``, in [0, 1] when the bound is valid."""
    if not np.isfinite(a) or a <= 0:
        return 0.0
    return float(a_min / a)
