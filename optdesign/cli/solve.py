"""``optdesign solve``: design the measurement poses for a robot."""

from __future__ import annotations

import argparse
import sys

from ._common import add_json_argument, add_robot_arguments, print_json, robot_from_args

HELP = "design the measurement poses for a robot"
EXAMPLE = """optdesign solve --example paper-6dof --method auto --json
optdesign solve ROBOT.toml --poses 12 --criterion A --out plan.csv
optdesign solve --example paper-6dof --out plan.yaml     # FIGAROH calibration configurations"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_arguments(p)
    p.add_argument("--method", default="auto", help="design method (default auto; "
                   "see optdesign.available_methods())")
    p.add_argument("--criterion", default="D", choices=["D", "A"], help="optimality criterion (default D)")
    p.add_argument("--poses", metavar="M", help="number of poses (default: the method's choice)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="PLAN", help="write the plan to this file (.csv, .json, or .yaml for FIGAROH)")
    p.add_argument("--degrees", action="store_true", help="write CSV in degrees (_deg columns), JSON as q_deg")
    add_json_argument(p)


def parse_poses(text: str | None) -> int | None:
    from ..errors import InvalidInputError

    if text is None:
        return None
    try:
        return int(text)
    except ValueError:
        raise InvalidInputError(f"--poses must be an integer; got {text!r}.") from None


def write_plan(plan, path: str, degrees: bool = False) -> str:  # noqa: ANN001
    """Write ``plan`` to ``path`` (format by suffix: .csv, .json, .yaml); return the format."""
    from ..export import write_plan as _write

    return _write(plan, path, degrees=degrees)


def run(args: argparse.Namespace) -> int:
    from ..design import design
    from ..evaluation import format_evaluation
    from ..result import STATUSES

    if args.out:
        from ..export import check_plan_output

        check_plan_output(args.out, degrees=args.degrees)  # fail before solving, not after
    model = robot_from_args(args)
    res = design(model, poses=parse_poses(args.poses), method=args.method,
                 criterion=args.criterion, seed=args.seed)
    if args.out and res.plan is not None:
        write_plan(res.plan, args.out, args.degrees)
    if args.json:
        d = res.to_dict()
        if args.out and res.plan is not None:
            d["out"] = args.out
        print_json(d)
    else:
        print(f"method: {res.method}   status: {res.status} ({STATUSES.get(res.status, '')})")
        if res.message:
            print(f"message: {res.message}")
        print(f"solve time: {res.solve_time_s * 1e3:.1f} ms")
        if res.plan is not None:
            print(f"\nposes ({res.plan.n_poses}):")
            print(res.plan.format_table(model.joint_types))
            print()
        if res.evaluation is not None:
            print(format_evaluation(res.evaluation))
        if args.out:
            print(f"plan written to {args.out}")
    if not res.success:
        sys.stderr.write(f"optdesign solve: status {res.status}: {res.message}\n")
    return 0
