"""``optdesign export``: convert a plan to CSV, JSON or the YAML FIGAROH reads."""

from __future__ import annotations

import argparse
import sys

from ._common import add_json_argument, add_plan_file_arguments, print_json

HELP = "write a plan as CSV, JSON or FIGAROH YAML (calibration_joint_configurations)"
EXAMPLE = """optdesign export paper-6dof-eq10 --to plan.yaml
optdesign export plan.csv --to plan_deg.csv --degrees
optdesign export plan.yaml --format csv --to -      # to stdout"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``optdesign export`` to ``p``."""
    p.add_argument("plan", metavar="PLAN", help="plan file (.csv, .json, .yaml) or a shipped plan name")
    p.add_argument("--to", required=True, metavar="OUT",
                   help="output file; its suffix (.csv, .json, .yaml) picks the format; '-' for stdout")
    p.add_argument("--format", choices=["csv", "json", "yaml"], help="format (overrides the suffix)")
    p.add_argument("--degrees", action="store_true",
                   help="CSV: _deg columns in degrees; JSON: q_deg (YAML is always radians)")
    p.add_argument("--robot", metavar="ROBOT.toml", dest="robot",
                   help="check the plan against this robot (joint count, names, limits) first")
    p.add_argument("--example", metavar="NAME", help="check against a shipped example robot instead")
    add_plan_file_arguments(p)
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    """Run ``optdesign export``; return the exit code (errors are raised as OptdesignError)."""
    from ..errors import InvalidInputError
    from ..io import check_plan_output, plan_text, save_plan as write_plan
    from ..io import load_plan

    to_stdout = args.to == "-"
    if to_stdout:
        if args.format is None:
            raise InvalidInputError("--to - (stdout) needs --format csv|json|yaml.")
        if args.json:
            raise InvalidInputError("--to - writes the plan on stdout; it cannot be combined with --json.")
    else:
        check_plan_output(args.to, args.format, args.degrees)
        if args.format is None:
            from ._common import check_plan_file

            check_plan_file(args.to, args)
    if args.rounded and not (args.robot or args.example):
        raise InvalidInputError("--rounded needs the robot (--robot or --example): it never rounds across "
                                "a joint limit or out of the cell.")
    if (args.plain or args.rounded) and (to_stdout or args.format is not None):
        raise InvalidInputError("--plain and --rounded take the format from the --to file's suffix; "
                                "drop --format.")
    model = None
    plan = load_plan(args.plan)
    if args.robot or args.example:
        from ._common import robot_from_args

        model = robot_from_args(args)
        plan.check_for(model, "export")  # columns, finite values, joint limits, names
        if not plan.robot:
            plan = plan.replace(robot=model.name)
    if to_stdout:
        sys.stdout.write(plan_text(plan, args.format, args.degrees))
        return 0
    if args.plain or args.rounded:
        from ..formats.files import atomic_write_all
        from ._common import check_plan_file, plan_file_items

        fmt = check_plan_file(args.to, args)
        atomic_write_all(plan_file_items(plan, args.to, model, args))
    else:
        fmt = write_plan(plan, args.to, args.format, args.degrees)
    if args.json:
        print_json({"out": args.to, "format": fmt, "degrees": bool(args.degrees),
                    "n_poses": plan.n_poses, "joint_names": list(plan.joint_names),
                    "robot": plan.robot, "source": plan.source})
    else:
        print(f"{plan.n_poses} poses x {plan.n_joints} joints written to {args.to} ({fmt})")
    return 0
