"""What is known before the new poses are measured: measured poses and prior tolerances.

Both enter the design as prior information ``M0`` (p, p), SI units, on the model's
parameters (the identifiable base parameters for spatial arms), so that every method
optimises the total information ``M0 + M(new)``:

* poses already measured give ``M0 = sum_k B_k^T B_k`` (their Fisher information);
* tolerances give a Gaussian prior with covariance ``Sigma0`` and ``M0 = Sigma0^-1``
  (Bayesian D/A-optimality). For a model on base parameters ``b = K x``, a prior on the
  full parameters x maps to ``Cov(b) = K Sigma0 K^T``.

Units at the edges only: a ``[prior]`` table in the robot file takes ``length_std_m`` or
``length_std_mm``, ``angle_std_rad`` or ``angle_std_deg``, and per-parameter values in
``[prior.std_m]`` (lengths) and ``[prior.std_deg]`` (angles).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from . import criteria as C
from ._validation import readonly
from .errors import InvalidInputError, RobotFileError
from .models import KinematicModel

__all__ = ["Prior", "prior_from_std", "prior_from_measured", "combine", "parse_prior"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Prior:
    """Prior information on a model's parameters.

    Attributes
    ----------
    information : ndarray (p, p)
        ``M0``, SI units (1/m^2, 1/rad^2 and mixed), on ``model.param_names``.
    std : ndarray (p,) or None
        The prior std of each parameter (m or rad) when the prior comes from tolerances
        (None for measured poses alone: their information may be singular).
    source : str
        In words: ``"tolerances"``, ``"10 measured poses"``, or both joined by ``" + "``.
    n_measured : int
        Poses already measured that it holds.
    """

    information: Array
    std: Array | None
    source: str
    n_measured: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "information", readonly(self.information))
        if self.std is not None:
            object.__setattr__(self, "std", readonly(self.std))

    @property
    def n_params(self) -> int:
        """Number of parameters p."""
        return int(self.information.shape[0])

    def rank(self) -> int:
        """Numerical rank of ``M0`` (p when the prior alone identifies every parameter)."""
        w = np.linalg.eigvalsh(self.information)
        return int(np.sum(w > 1e-10 * max(float(w.max()), 1e-300)))


def _full_and_combination(model: KinematicModel) -> tuple[KinematicModel, Array | None]:
    full = getattr(model, "full", None)
    report = getattr(model, "report", None)
    if full is None or report is None:
        return model, None
    return full, np.asarray(report.combination, dtype=float)


def prior_from_std(model: KinematicModel, std: Any, where: str = "design") -> Prior:
    """A Gaussian prior from tolerances.

    Parameters
    ----------
    model : KinematicModel
    std : mapping or array
        A mapping with ``"length"`` (m) and/or ``"angle"`` (rad) for every parameter of that
        kind, and/or parameter names (of the full parameter set for spatial arms) -> std in
        SI; names override kinds. Or an array with one std per full parameter, SI. Every
        parameter must receive a std.
    where : str
        The function named in error messages.

    Raises
    ------
    InvalidInputError
        Unknown names, a parameter without a std, a non-positive or non-finite std.
    """
    full, K = _full_and_combination(model)
    names, kinds = tuple(full.param_names), tuple(full.param_kinds)
    if isinstance(std, Mapping):
        values = np.full(len(names), np.nan)
        unknown = [k for k in std if k not in ("length", "angle") and k not in names]
        if unknown:
            raise InvalidInputError(
                f"The 'prior_std' parameter of {where} names unknown parameter(s) "
                f"{', '.join(map(repr, unknown))}; the parameters of {model.name!r} are "
                f"{', '.join(names)} (or use 'length' / 'angle' for a whole kind).")
        for i, (n, kd) in enumerate(zip(names, kinds)):
            if n in std:
                values[i] = _positive(std[n], f"prior_std[{n!r}]", where)
            elif kd in std:
                values[i] = _positive(std[kd], f"prior_std[{kd!r}]", where)
        missing = [n for n, v in zip(names, values) if np.isnan(v)]
        if missing:
            raise InvalidInputError(
                f"The 'prior_std' parameter of {where} gives no std for {', '.join(missing[:4])}"
                f"{' ...' if len(missing) > 4 else ''}; give 'length' and 'angle' or every name.")
    else:
        try:
            values = np.asarray(std, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError(f"The 'prior_std' parameter of {where} must be a mapping or an "
                                    f"array of numbers. Got {type(std).__name__} instead.") from None
        if values.size != len(names):
            raise InvalidInputError(f"The 'prior_std' parameter of {where} must have {len(names)} "
                                    f"entries (one per parameter of {model.name!r}); got {values.size}.")
        for n, v in zip(names, values):
            _positive(v, f"prior_std[{n!r}]", where)
    cov_full = np.diag(values ** 2)
    cov = cov_full if K is None else K @ cov_full @ K.T
    info = np.linalg.inv(cov)
    return Prior(0.5 * (info + info.T), np.sqrt(np.diag(cov)), "tolerances")


def _positive(v: Any, name: str, where: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        x = np.nan
    if isinstance(v, bool) or not np.isfinite(x) or x <= 0:
        raise InvalidInputError(f"The '{name}' parameter of {where} must be a finite number > 0. "
                                f"Got {v!r} instead.")
    from .limits import check_range

    # 1/std^2 must stay a float: 1e-300 squared to 0 and the covariance was singular
    return float(check_range(x, f"the '{name}' parameter", where, low="MIN_PRIOR_STD", high="MAX_PRIOR_STD"))


def prior_from_measured(model: KinematicModel, q: Any, where: str = "design") -> Prior:
    """The information of poses already measured (checked against the model's limits)."""
    plan_q = q.check_for(model, where) if hasattr(q, "check_for") else model.check_plan(q, where)
    M0 = C.information_matrix(model.weighted_jacobian(plan_q))
    m = int(plan_q.shape[0])
    return Prior(M0, None, f"{m} measured pose{'s' if m != 1 else ''}", n_measured=m)


def combine(*priors: Prior | None) -> Prior | None:
    """The sum of several priors' information (None when none is given)."""
    ps = [p for p in priors if p is not None]
    if not ps:
        return None
    if len({p.n_params for p in ps}) != 1:
        raise InvalidInputError("Priors to combine must be on the same parameters.")
    info = sum((p.information for p in ps), np.zeros_like(ps[0].information))
    stds = [p.std for p in ps if p.std is not None]
    return Prior(info, stds[0] if len(stds) == 1 and len(ps) == 1 else None,
                 " + ".join(p.source for p in ps), sum(p.n_measured for p in ps))


_PRIOR_KEYS = ("length_std_m", "length_std_mm", "angle_std_rad", "angle_std_deg", "std_m",
               "std_deg")


def parse_prior(table: Any, model: KinematicModel, where: str) -> Prior:
    """The ``[prior]`` table of a robot file (see the module docstring)."""
    if not isinstance(table, Mapping):
        raise RobotFileError(f"{where} must be a table.")
    unknown = sorted(set(table) - set(_PRIOR_KEYS))
    if unknown:
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: "
                             f"{', '.join(_PRIOR_KEYS)}.")
    for a, b in (("length_std_m", "length_std_mm"), ("angle_std_rad", "angle_std_deg")):
        if a in table and b in table:
            raise RobotFileError(f"{where}: give {a} or {b}, not both.")
    spec: dict[str, float] = {}
    try:
        if "length_std_m" in table:
            spec["length"] = _positive(table["length_std_m"], "length_std_m", where)
        if "length_std_mm" in table:
            spec["length"] = _positive(table["length_std_mm"], "length_std_mm", where) * 1e-3
        if "angle_std_rad" in table:
            spec["angle"] = _positive(table["angle_std_rad"], "angle_std_rad", where)
        if "angle_std_deg" in table:
            spec["angle"] = np.radians(_positive(table["angle_std_deg"], "angle_std_deg", where))
        full, _ = _full_and_combination(model)
        kind_of = dict(zip(full.param_names, full.param_kinds))
        for key, factor, kind in (("std_m", 1.0, "length"), ("std_deg", np.pi / 180, "angle")):
            sub = table.get(key, {})
            if not isinstance(sub, Mapping):
                raise RobotFileError(f"{where}: {key} must be a table of parameter names.")
            for name, v in sub.items():
                if name in kind_of and kind_of[name] != kind:
                    raise RobotFileError(f"{where}: {name} is {'an angle' if kind == 'length' else 'a length'} parameter; give it "
                                         f"under {'std_deg' if kind == 'length' else 'std_m'}.")
                spec[name] = _positive(v, f"{key}.{name}", where) * factor
        return prior_from_std(model, spec, where)
    except RobotFileError:
        raise
    except InvalidInputError as e:
        raise RobotFileError(str(e)) from None
