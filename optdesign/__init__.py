"""optdesign: optimal measurement poses for the geometric calibration of serial robots.

Quick start::

    import optdesign
    res = optdesign.design("paper-6dof")          # a shipped example robot
    print(res.status, res.evaluation.d_efficiency)
    res.plan.to_csv("plan.csv")

``import optdesign`` imports numpy only; casadi and cvxpy are imported by the
methods that need them, when they run.
"""

from __future__ import annotations

from .criteria import Bounds
from ._design import design
from ._fewest import fewest_poses
from .errors import (InvalidInputError, NotIdentifiableError, OptdesignError, PlanError,
                     RobotFileError, SolverError)
from ._evaluate import evaluate
from .compensate import CompensateResult, compensate
from .identify import IdentifyResult, identify
from ._validation_design import ValidationDesign, design_validation
from .evaluation import Evaluation
from .models import KinematicModel, PlanarModel
from .io import list_examples, load_example, load_plan, load_robot
from .motion import Motion
from .ordering import OrderResult, order_plan
from .plan import Plan
from .result import STATUSES, Result
from ._select import SelectResult, base_parameters, select, select_continuous
from .solvers import available_methods

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "design",
    "fewest_poses",
    "evaluate",
    "identify",
    "IdentifyResult",
    "design_validation",
    "ValidationDesign",
    "compensate",
    "CompensateResult",
    "select",
    "base_parameters",
    "select_continuous",
    "order_plan",
    "OrderResult",
    "Motion",
    "SelectResult",
    "available_methods",
    "Result",
    "STATUSES",
    "Evaluation",
    "Bounds",
    "Plan",
    "load_plan",
    "load_robot",
    "load_example",
    "list_examples",
    "KinematicModel",
    "PlanarModel",
    "OptdesignError",
    "InvalidInputError",
    "RobotFileError",
    "PlanError",
    "NotIdentifiableError",
    "SolverError",
]
