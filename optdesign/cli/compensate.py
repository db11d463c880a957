"""``optdesign compensate``: joint values under the calibrated robot that reach the nominal targets."""

from __future__ import annotations

import argparse

from ._common import add_json_argument, print_json

HELP = ("compensate targets: joint values under the calibrated robot that reach what the nominal "
        "robot would reach (nominal joint values, or Cartesian x_m, y_m, z_m with their nominal joints)")
EXAMPLE = """optdesign compensate calibrated.toml --targets targets.csv --out corrected.csv
optdesign compensate calibrated.toml --nominal ur5.toml --targets targets.csv --out corrected.csv --json"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("robot", metavar="CALIBRATED.toml", help="calibrated robot file (optdesign identify --out)")
    p.add_argument("--targets", required=True, metavar="CSV",
                   help="nominal joint values (plan columns), optionally x_m, y_m, z_m Cartesian targets")
    p.add_argument("--out", required=True, metavar="CSV", help="the compensated joint values (a plan CSV)")
    p.add_argument("--nominal", metavar="ROBOT", help="the nominal robot (default: the one the file names)")
    p.add_argument("--marker", type=int, default=1, metavar="K", help="the marker that is the tool point (default 1)")
    p.add_argument("--degrees", action="store_true", help="write _deg columns")
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..compensate import compensate
    from ..formats.plan_formats import check_plan_output
    from ..io import save_plan
    from ..plan import Plan

    check_plan_output(args.out, None, args.degrees)
    res = compensate(Path(args.robot), Path(args.targets), nominal=args.nominal, marker=args.marker)
    plan = Plan(res.q, res.joint_names, robot=res.robot, source=f"optdesign compensate {args.targets}")
    save_plan(plan, args.out, degrees=args.degrees)
    if args.json:
        d = res.to_dict()
        d["out"] = args.out
        print_json(d)
    else:
        print(f"status: {res.status}: {res.converged} of {res.q.shape[0]} targets reached "
              f"(max error {float(res.error_m.max()) * 1e3:.3g} mm) in {res.iterations} Newton steps, "
              f"{res.elapsed_s:.3f} s")
        print(f"  largest joint correction: {float(abs(res.q - res.q_nominal).max()):.6g} (rad or m)")
        print(f"  written: {args.out}")
    return 0 if res.status == "converged" else 1
