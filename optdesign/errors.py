"""The exception hierarchy of optdesign.

Every error a user can cause by bad input is an :class:`InvalidInputError`
(a ``ValueError``), so callers can catch one type; the CLI turns any
:class:`OptdesignError` into one line on stderr and exit code 2.
Non-convergence of a solver is *not* an exception: it is the ``status`` of
the result.
"""

from __future__ import annotations

__all__ = [
    "OptdesignError",
    "InvalidInputError",
    "RobotFileError",
    "PlanError",
    "NotIdentifiableError",
    "SolverError",
]


class OptdesignError(Exception):
    """Base class of every error raised on purpose by optdesign."""


class InvalidInputError(OptdesignError, ValueError):
    """A parameter, file or array given by the user is not acceptable."""


class RobotFileError(InvalidInputError):
    """A robot description (TOML, URDF, DH table) is missing or malformed."""


class PlanError(InvalidInputError):
    """A plan has the wrong shape, non-finite entries or poses outside the joint limits."""


class NotIdentifiableError(InvalidInputError):
    """The information matrix of a plan is singular: the parameters cannot all be identified."""


class SolverError(OptdesignError):
    """A solver backend is missing or failed in a way that leaves no usable result."""
