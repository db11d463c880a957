"""Checks of user input, made once at the boundary, with messages of one shape.

Messages read like: ``The 'poses' parameter of design must be an int >= 2. Got 1 instead.``
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError


def _fail(name: str, where: str, expected: str, got: Any, exc: type[Exception]) -> None:
    raise exc(f"The '{name}' parameter of {where} must be {expected}. Got {got!r} instead.")


def check_int(value: Any, name: str, where: str, minimum: int | None = None,
              exc: type[Exception] = InvalidInputError) -> int:
    """Return ``value`` as an int, or raise if it is not an integer >= ``minimum``."""
    expected = "an int" + (f" >= {minimum}" if minimum is not None else "")
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        _fail(name, where, expected, value, exc)
    if minimum is not None and value < minimum:
        _fail(name, where, expected, value, exc)
    return int(value)


def check_positive(value: Any, name: str, where: str,
                   exc: type[Exception] = InvalidInputError) -> float:
    """Return ``value`` as a float, or raise if it is not a finite number > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        _fail(name, where, "a finite number > 0", value, exc)
    if isinstance(value, bool) or not np.isfinite(v) or v <= 0:
        _fail(name, where, "a finite number > 0", value, exc)
    return v


def check_array(value: Any, name: str, where: str, *, ndim: int | None = None,
                shape: tuple[int | None, ...] | None = None,
                exc: type[Exception] = InvalidInputError) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of the given rank/shape, or raise."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise exc(f"The '{name}' parameter of {where} must be an array of numbers.") from None
    if ndim is not None and arr.ndim != ndim:
        raise exc(f"The '{name}' parameter of {where} must be a {ndim}-D array of numbers; "
                  f"got shape {arr.shape}.")
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise exc(f"The '{name}' parameter of {where} must have shape {want}; got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise exc(f"The '{name}' parameter of {where} must hold finite numbers only; "
                  f"found {int(np.sum(~np.isfinite(arr)))} non-finite value(s).")
    return arr


def check_choice(value: Any, name: str, where: str, choices: tuple[str, ...],
                 exc: type[Exception] = InvalidInputError) -> str:
    """Return ``value`` if it is one of ``choices``, or raise."""
    if value not in choices:
        _fail(name, where, "one of " + ", ".join(repr(c) for c in choices), value, exc)
    return str(value)


def readonly(arr: NDArray[Any]) -> NDArray[Any]:
    """Return a read-only copy of ``arr`` (values, not state)."""
    out = np.array(arr, copy=True)
    out.setflags(write=False)
    return out
