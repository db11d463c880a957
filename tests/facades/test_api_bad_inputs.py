"""The README's promise for the API: bad input is one InvalidInputError line, never another type.

Every public function of ``optdesign.__all__`` (and the value constructors ``Plan`` and
``PlanarModel``) is called from a valid baseline with one argument at a time replaced by a
generic bad value (None, a string, a negative number, NaN). Each call either works (the
value was acceptable there) or raises InvalidInputError with a one-line message; a
TypeError, AttributeError, LinAlgError, KeyError... would be a broken promise.
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

import optdesign
from optdesign.errors import InvalidInputError
from optdesign.models import PlanarModel

BAD = [None, "nonsense", -1, float("nan")]


def _jac(q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    return np.stack([np.cos(q[:, 0]), np.sin(q[:, 1]), np.ones(len(q))], axis=-1)[:, None, :]


def _baselines() -> dict:
    blocks = np.random.default_rng(0).standard_normal((30, 1, 3))
    return {
        "design": (("paper-2dof", 4), {"method": "exchange", "seed": 0}),
        "evaluate": (("paper-6dof", "paper-6dof-eq10"), {}),
        "select": ((blocks, 4), {"seed": 0}),
        "base_parameters": ((blocks,), {}),
        "select_continuous": ((_jac, [-1, -1], [1, 1], 4), {"n_candidates": 50, "polish": False, "seed": 0}),
        "order_plan": (("paper-6dof", optdesign.load_plan("paper-6dof-eq10")), {}),
        "load_plan": (("paper-6dof-eq10",), {}),
        "load_robot": (("paper-2dof",), {}),
        "load_example": (("paper-2dof",), {}),
        "fewest_poses": (("paper-2dof", 2e-4), {"method": "exchange", "max_poses": 8, "seed": 0}),
        "available_methods": ((), {}),
        "list_examples": ((), {}),
        "identify": (("ur5", "ur5-measured"), {}),
        "compensate": ((optdesign.load_example("ur5"), np.zeros((3, 6))), {"nominal": "ur5"}),
        "design_validation": (("paper-2dof", 2, optdesign.load_example("paper-2dof").random_poses(6, 0)),
                              {"n_candidates": 40}),
        "Plan": ((np.zeros((3, 2)),), {}),
        "PlanarModel": (([0.3, 0.2], [-1, -1], [1, 1], 1e-4), {}),
    }


def test_every_public_function_has_a_baseline() -> None:
    # A public function added without a baseline here would escape the check below.
    functions = {n for n in optdesign.__all__
                 if inspect.isfunction(getattr(optdesign, n)) or inspect.isbuiltin(getattr(optdesign, n))}
    assert functions and functions <= set(_baselines())


def _cases() -> list:
    out = []
    for name, (args, kwargs) in _baselines().items():
        sig = inspect.signature(getattr(optdesign, name))
        params = [p for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        for i, p in enumerate(params):
            if p.name == "where":  # the caller's label for messages, not user input
                continue
            for bad in BAD:
                out.append(pytest.param(name, i, p.name, bad, id=f"{name}-{p.name}-{bad!r}"))
    return out


@pytest.mark.parametrize("name, index, param, bad", _cases())
def test_bad_argument_is_one_invalid_input_line(name: str, index: int, param: str, bad) -> None:  # noqa: ANN001
    args, kwargs = _baselines()[name]
    args = list(args)
    if index < len(args):
        args[index] = bad
    else:
        kwargs = {**kwargs, param: bad}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            getattr(optdesign, name)(*args, **kwargs)
        except InvalidInputError as e:
            assert str(e) and "\n" not in str(e)


@pytest.mark.parametrize("make", [
    lambda: optdesign.Plan(np.zeros((2, 2)), robot=-1),
    lambda: optdesign.Plan(np.zeros((2, 2)), robot=float("nan")),
    lambda: optdesign.Plan(np.zeros((2, 2)), source=3),
    lambda: PlanarModel([1.0, 1.0], [-1.0, -1.0], [1.0, 1.0], 1e-4, name=float("nan")),
    lambda: PlanarModel([1.0, 1.0], [-1.0, -1.0], [1.0, 1.0], 1e-4, name=7),
])
def test_names_that_are_not_strings_are_one_invalid_input_line(make) -> None:  # noqa: ANN001
    with pytest.raises(optdesign.InvalidInputError, match="must be a string") as info:
        make()
    assert "\n" not in str(info.value)
