"""Every declared parameter of the public functions and every method option rejects a bad value in one line.

The values come from the declarations themselves (``Constraint.invalid_examples()``), in the
manner of scikit-learn's ``test_public_functions.py``: a function decorated with
``validate_params`` and every ``Settings`` dataclass of the package are covered as soon as they
are declared. Which public functions are declared yet, and the three option crashes of issue 10,
run strictly.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign._validation import Settings
from optdesign.errors import InvalidInputError


def _paper2():
    return optdesign.load_example("paper-2dof")


def _valid_calls():
    """One valid call per public function: (function, args, kwargs); the bad value replaces one argument."""
    import optdesign.plot as plot
    from optdesign.simulate import simulate

    m = _paper2()
    q = m.random_poses(4, np.random.default_rng(0))
    blocks = np.random.default_rng(1).normal(size=(10, 2, 3))
    robot_file = Path(optdesign.__file__).parent / "data" / "robots"
    robot_file = next(iter(sorted(robot_file.glob("*.toml"))))
    return {
        "design": (optdesign.design, ("paper-2dof", 4), {}),
        "select": (optdesign.select, (blocks, 3), {}),
        "select_continuous": (optdesign.select_continuous, (m.weighted_jacobian, m.lower, m.upper, 3), {}),
        "evaluate": (optdesign.evaluate, (m, q), {}),
        "simulate": (simulate, (m, q), {"runs": 2}),
        "load_robot": (optdesign.load_robot, (robot_file,), {}),
        "load_example": (optdesign.load_example, ("paper-2dof",), {}),
        "load_plan": (optdesign.load_plan, ("paper-6dof-eq10",), {}),
        "plot_poses": (plot.plot_poses, (m, q), {}),
        "plot_std": (plot.plot_std, (m, q), {}),
        "plot_accuracy_map": (plot.plot_accuracy_map, (m, q), {}),
        "order_plan": (optdesign.order_plan, (m, q), {}),
        "fewest_poses": (optdesign.fewest_poses, ("paper-2dof", 2e-4), {"method": "exchange", "max_poses": 8}),
    }


PUBLIC = ("design", "select", "select_continuous", "evaluate", "simulate", "load_robot", "load_example",
          "load_plan", "plot_poses", "plot_std", "plot_accuracy_map", "order_plan", "fewest_poses")

#: The share of the public functions' parameters (``optdesign.__all__``, ``*args`` and
#: ``**options`` aside) declared with ``validate_params``; it may only rise.
DECLARED_SHARE = 0.65


def _bad_calls():
    """(id, function, args, kwargs, parameter) for every bad value of every declared parameter."""
    import inspect

    out = []
    for name, (fn, args, kwargs) in _valid_calls().items():
        for param, constraint in getattr(fn, "__optdesign_constraints__", {}).items():
            for i, bad in enumerate(constraint.invalid_examples()):
                bound = inspect.signature(fn).bind(*args, **kwargs)
                bound.arguments[param] = bad
                out.append((f"{name}-{param}-{i}", fn, bound.args, bound.kwargs, param))
    return out


def test_every_declared_public_parameter_rejects_its_bad_values_in_one_line():
    cases = _bad_calls()
    assert len(cases) > 50  # every public function declares its parameters
    for case_id, fn, args, kwargs, param in cases:
        with pytest.raises(InvalidInputError) as info:
            fn(*args, **kwargs)
        msg = str(info.value)
        assert "\n" not in msg and f"'{param}'" in msg, (case_id, msg)


def test_most_public_parameters_are_declared():
    import inspect

    declared = total = 0
    for name in optdesign.__all__:
        fn = getattr(optdesign, name)
        if not inspect.isfunction(fn):
            continue
        spec = getattr(fn, "__optdesign_constraints__", {})
        params = [p for p, v in inspect.signature(fn).parameters.items()
                  if v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)]
        total += len(params)
        declared += sum(p in spec for p in params)
    assert total > 60 and declared / total >= DECLARED_SHARE, (declared, total)


@pytest.mark.parametrize("name", PUBLIC)
def test_public_function_is_declared(name):
    fn = _valid_calls()[name][0]
    assert getattr(fn, "__optdesign_constraints__", None), f"{name} declares no parameter constraints"


def _settings_classes() -> list[type[Settings]]:
    for info in pkgutil.walk_packages(optdesign.__path__, "optdesign."):
        if info.name != "optdesign.__main__":  # importing it would run the command line
            importlib.import_module(info.name)
    found, todo = [], list(Settings.__subclasses__())
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo.extend(cls.__subclasses__())
    return [c for c in found if c.__module__.startswith("optdesign.")]


def test_every_settings_option_rejects_its_bad_values_in_one_line():
    classes = _settings_classes()
    names = {c.__name__ for c in classes}
    assert {"CandidateSettings", "NLPSettings", "AutoSettings"} <= names, names
    for cls in classes:
        assert cls.from_options({}, where="test") == cls()  # the defaults satisfy the declarations
        for field in cls.field_names():
            for bad in cls.CONSTRAINTS[field].invalid_examples():
                with pytest.raises(InvalidInputError) as info:
                    cls.from_options({field: bad}, where=f"method {cls.__name__!r}")
                msg = str(info.value)
                assert "\n" not in msg and f"'{field}'" in msg, (cls.__name__, field, msg)
        with pytest.raises(InvalidInputError, match="allowed: "):
            cls.from_options({"no_such_option": 1}, where="test")


@pytest.mark.parametrize("option, value", [("box_rounds", -1), ("tol", "x"), ("candidates", "grd"),
                                           ("candidates", ("grid", "vertex"))])
def test_the_three_option_crashes_of_issue_10_are_one_line_errors_naming_the_option(option, value):
    with pytest.raises(InvalidInputError) as info:
        optdesign.design("paper-2dof", 4, method="exchange", **{option: value})
    msg = str(info.value)
    assert "\n" not in msg and f"'{option}'" in msg and "exchange" in msg


def test_one_kind_name_is_accepted_as_that_kind():
    """``candidates="grid"`` names one candidate kind: the same design as ``candidates=("grid",)``."""
    one = optdesign.design("paper-2dof", 4, method="exchange", candidates="grid", seed=0)
    tup = optdesign.design("paper-2dof", 4, method="exchange", candidates=("grid",), seed=0)
    np.testing.assert_array_equal(one.plan.q, tup.plan.q)
