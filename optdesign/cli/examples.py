"""``optdesign examples``: list the shipped robots and plans."""

from __future__ import annotations

import argparse

from ..errors import RobotFileError
from ._common import add_json_argument, print_json

HELP = "list the shipped example robots and plans, and where their files are"
EXAMPLE = "optdesign examples --json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_json_argument(p)


def describe(model) -> str:  # noqa: ANN001
    """One line: kind, joints, measured coordinates, identifiable parameters."""
    full = getattr(model, "full", model)
    kind = type(full).__name__.replace("Model", "").lower() or "model"
    params = f"{model.n_params} parameters"
    if full is not model:
        params = f"{model.n_params} identifiable of {full.n_params} parameters"
    meas = ",".join(model.meas_names)
    cell = ", in a measuring cell" if model.cell is not None else ""
    return f"{kind}, {model.n_joints} joints, measures ({meas}), {params}{cell}"


def run(args: argparse.Namespace) -> int:
    from ..io import list_examples, load_example

    from ..io import example_path, example_plan_path

    ex = list_examples()
    files = {name: str(example_path(name)) for name in ex["robots"]}
    plans = {name: str(example_plan_path(name)) for name in ex["plans"]}
    if args.json:
        print_json({**ex, "robot_files": files, "plan_files": plans})
        return 0
    folder = str(example_path(ex["robots"][0]).parent) if ex["robots"] else "-"
    print(f"robot files: {folder}/NAME.toml (copy one to start your own robot file; its keys: "
          "docs/robot-files.md)")
    print("robots (use with --example NAME):")
    for name in ex["robots"]:
        try:
            text = describe(load_example(name))
        except RobotFileError as e:  # an example needing an optional extra (the collision shapes)
            text = f"(cannot load here: {str(e).rsplit(': ', 1)[-1]})"
        print(f"  {name:<16} {text}")
    folder = str(example_plan_path(ex["plans"][0]).parent) if ex["plans"] else "-"
    print(f"plans (use with --plan NAME; files: {folder}/NAME.csv):")
    for name in ex["plans"]:
        print(f"  {name}")
    print("measurements (use with identify --measurements NAME, or as a plan):")
    for name in ex["measurements"]:
        print(f"  {name}")
    return 0
