"""``optdesign order``: the order of a plan's poses for the shortest measuring run, with safe moves."""

from __future__ import annotations

import argparse
import sys

from ._common import PLAN_HELP, add_json_argument, add_plan_file_arguments, print_json

HELP = "order a plan's poses for the shortest measuring run (axis speeds, home, safe moves)"
EXAMPLE = """optdesign order plan.csv --example ur5 --out ordered.csv
optdesign order plan.csv --robot my-arm.toml --open --json --plot route.png
optdesign order plan.csv --example ur5-cell --out ordered.yaml --route run.csv"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``optdesign order`` to ``p``."""
    p.add_argument("plan", metavar="PLAN", help=PLAN_HELP)
    p.add_argument("--robot", metavar="ROBOT.toml",
                   help="robot file with a [motion] table (axis speeds, home pose)")
    p.add_argument("--example", metavar="NAME", help="a shipped example robot instead of a file")
    p.add_argument("--out", metavar="OUT", help="the ordered plan: .csv, .json or FIGAROH .yaml (by suffix)")
    p.add_argument("--route", metavar="ROUTE.csv",
                   help="the whole run as CSV: every stop in order (home, measured poses, via poses), "
                        "its arrival time and joint values")
    p.add_argument("--degrees", action="store_true",
                   help="--out CSV/JSON and --route in degrees (_deg columns, q_deg)")
    add_plan_file_arguments(p)
    p.add_argument("--open", action="store_true", help="end at the last pose instead of returning home")
    p.add_argument("--solver", choices=["auto", "exact", "lkh"], default="auto",
                   help="exact dynamic programme, LKH-3, or exact up to 12 poses then LKH-3 (default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the via-pose search (default 0)")
    p.add_argument("--plot", metavar="FIG", help="joint traces over the run: .png, .svg or .pdf (needs matplotlib)")
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    """Run ``optdesign order``; return the exit code (errors are raised as OptdesignError)."""
    from ..errors import InvalidInputError
    from ..ordering import order_plan
    from ..io import load_plan
    from ..io import load_example, load_robot

    if args.out:
        from ._common import check_plan_file

        check_plan_file(args.out, args)  # a bad output path fails before any work
    if args.route:
        from ..ordering.route_file import check_route_output

        check_route_output(args.route)
    if args.plot:
        from ..plot import _check_out

        _check_out(args.plot)
    if args.robot and args.example:
        raise InvalidInputError("give --robot FILE or --example NAME, not both.")
    if not (args.robot or args.example):
        raise InvalidInputError("no robot given: pass --robot ROBOT.toml or --example NAME.")
    model = load_example(args.example) if args.example else load_robot(args.robot)
    plan = load_plan(args.plan)
    res = order_plan(model, plan, open_path=args.open, seed=args.seed, solver=args.solver)
    if res.status == "infeasible":
        if args.json:
            print_json(res.to_dict())
        raise InvalidInputError(f"no safe order: {res.message}")
    written = write_run_files(res, model, args, out=args.out, route=args.route, plot=args.plot)
    if args.json:
        print_json({**res.to_dict(), "robot": model.name, **written})
        return 0
    print(res.format_table())
    for what, d in written.items():
        label = {"out": "ordered plan", "route": "route (every stop, via poses included)", "plot": "route picture"}
        sys.stdout.write(f"{label[what]} written to {d['path']}\n")
    return 0


def write_run_files(res, model, args, *, out=None, route=None, plot=None):  # noqa: ANN001, ANN201
    """Write the ordered plan, the route and the route's picture that were asked for, all or
    none (a failure of one leaves every file as it was); return what was written, by option."""
    from ..formats.files import atomic_write_all
    from ._common import check_plan_file, plan_file_items

    items, written = [], {}
    degrees = bool(args.degrees)
    if out:
        items += plan_file_items(res.plan, out, model, args)
        written["out"] = {"path": out, "format": check_plan_file(out, args)}
    if route:
        from ..ordering.route_file import check_route_output, route_csv

        items.append((check_route_output(route), route_csv(res, degrees)))
        written["route"] = {"path": str(route)}
    if plot:
        from ..ordering.plot import plot_route
        from ..plot import _check_out, picture_writer

        path = _check_out(plot)
        items.append((path, picture_writer(plot_route(res).figure, path)))
        written["plot"] = {"path": str(plot)}
    atomic_write_all(items)
    return written
