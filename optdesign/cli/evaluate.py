"""``optdesign evaluate``: the precision a plan gives on a robot."""

from __future__ import annotations

import argparse

from ._common import (add_json_argument, add_plan_argument, add_robot_arguments, print_json,
                      robot_from_args)

HELP = "evaluate a plan: std of every parameter (mm, mdeg), efficiencies, eq. (4) residual"
EXAMPLE = "optdesign evaluate --example paper-6dof --plan paper-6dof-eq10 --json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_arguments(p)
    add_plan_argument(p)
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from .._evaluate import evaluate  # the facade: a certified bound and the cell check
    from ..evaluation import format_evaluation
    from .._stations import format_station_report
    from ..io import load_plan

    model = robot_from_args(args)
    ev = evaluate(model, load_plan(args.plan))
    if args.json:
        print_json(ev.to_dict())   # with feasible / violations and the stations when there are some
    else:
        print(format_evaluation(ev))
        for line in format_station_report(ev.station_report):
            print(line)            # with a tracker noise model: poses and log det share per station
        for line in ([] if ev.cell is None else ev.cell.lines()):
            print(line)            # per pose, each violated constraint and by how much
    return 0
