"""The options of the ``auto`` method (:class:`AutoSettings`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..._validation import AnyOf, Bool, Constraint, Instance, Int, NoneOr, Options, Real, Settings, Subset
from ...plan import Plan
from ..leaves import LEAF_METHODS
from .screened import STAGES
from .state import EFFORT_NAMES

__all__ = ["AutoSettings", "WHERE"]

#: How auto's messages name it.
WHERE = "method 'auto'"


@dataclass(frozen=True)
class AutoSettings(Settings):
    """Options of the ``auto`` method, with their defaults (the only ones).

    Attributes
    ----------
    methods : tuple of str, default ("exchange", "relax")
        Candidate methods whose plans seed the NLP.
    effort : int in 0..3 or {"fast", "default", "thorough", "exhaustive"}, default 1
        How much search, which alone decides the plan for a given seed (the time budget
        only caps it). Without joints narrower than pi: the stages of :data:`~.screened.STAGES` run
        (random starts, then restarts from perturbed winners, screened by L-BFGS-B, the best
        polished by IPOPT), and the relaxation that certifies the bound is refined as
        :data:`~.screened.BOUND_OPTIONS` says (a looser bound is stated with its KW gap). Under Rule 2:
        the default number of wide-joint variants (0, 1, 2, 4), and the same stages after
        the candidate methods, their best plan the first seed (:func:`~.screened.refine`).
    n_variants : int, optional
        Per seed, NLP starts that keep the seed's narrow joints (range < pi) and redraw its
        wide ones: see :func:`~optdesign.solvers.seeds.wide_joint_variants` (default by
        ``effort``).
    n_starts : int, optional
        Extra random NLP starts after the seeded polish (default: 0 under Rule 2, 2 when no
        joint that moves M is narrower than pi; at least 1 when nothing else ran).
    time_budget : float or None, default None
        A cap, seconds: no new step of the search starts after it (the certificate of the
        asked criterion and one local search always run). A result the cap cut short has
        status ``user_limit``. None: the effort decides alone.
    max_time : float, optional
        Hard limit, seconds: no new NLP run starts after this and a running one is stopped
        (status ``user_limit``).
    max_iter, tol
        IPOPT settings of the polish.
    initial : Plan or array (m, n), optional
        A plan to start from (e.g. the last plan of a fewest-poses sweep): cut or repeated
        to m poses and polished first, like the pattern's seeds.
    cross_criterion : bool, default True
        For A, also seed the NLP with the first candidate method's D-optimal plan (the
        candidate-method pipeline; the screened search does not use it).
    exchange_options, relax_options : dict, optional
        Passed to those methods (default: :func:`~.methods.default_sub_options`).
    """

    CONSTRAINTS: ClassVar[dict[str, Constraint]] = {
        "methods": NoneOr(Subset(tuple(LEAF_METHODS), min_size=0)),
        "n_starts": NoneOr(Int(0, None)),
        "n_variants": NoneOr(Int(0, None)),
        "effort": AnyOf(Int(0, len(STAGES) - 1), Options(*EFFORT_NAMES)),
        "max_time": NoneOr(Real(0, None, closed="neither")),
        "time_budget": NoneOr(Real(0, None, closed="neither")),
        "max_iter": Int(1, None),
        "tol": Real(0, None, closed="neither"),
        "cross_criterion": Bool(),
        "exchange_options": NoneOr(Instance(dict, what="a dict of options")),
        "relax_options": NoneOr(Instance(dict, what="a dict of options")),
        "initial": NoneOr(Instance(Plan, np.ndarray, list, tuple, dict,
                                   what="a plan, an (m, n) array, or a list or dict of them")),
    }

    methods: tuple[str, ...] = ("exchange", "relax")
    n_starts: int | None = None
    n_variants: int | None = None
    effort: int | str = 1
    max_time: float | None = None
    time_budget: float | None = None
    max_iter: int = 300
    tol: float = 1e-10
    cross_criterion: bool = True
    exchange_options: dict[str, Any] | None = None
    relax_options: dict[str, Any] | None = None
    initial: Any = None
