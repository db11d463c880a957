"""Arguments and output helpers shared by the commands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from ..errors import InvalidInputError
from ..models import KinematicModel


def add_robot_arguments(p: argparse.ArgumentParser) -> None:
    """``ROBOT`` (a TOML file) or ``--example NAME``."""
    p.add_argument("robot", nargs="?", metavar="ROBOT.toml", help="robot description file (TOML)")
    p.add_argument("--example", metavar="NAME", help="a shipped example robot instead of a file "
                   "(see 'optdesign examples')")


#: What ``--plan`` accepts, for every command that reads plans.
PLAN_HELP = ("plan file (.csv, .json or FIGAROH .yaml; radians, or degrees in _deg columns / q_deg) "
             "or a shipped plan name")


def add_plan_argument(p: argparse.ArgumentParser) -> None:
    """``--plan PLAN``: the plan to evaluate or simulate."""
    p.add_argument("--plan", required=True, metavar="PLAN", help=PLAN_HELP)


def add_json_argument(p: argparse.ArgumentParser) -> None:
    """``--json``: the command's result as one JSON object on stdout."""
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def robot_from_args(args: argparse.Namespace) -> KinematicModel:
    from ..io import load_example, load_robot

    if args.robot and args.example:
        raise InvalidInputError("give a robot file or --example NAME, not both.")
    if args.example:
        return load_example(args.example)
    if not args.robot:
        raise InvalidInputError("no robot given: pass ROBOT.toml or --example NAME.")
    return load_robot(args.robot)


def _clean(x: Any) -> Any:
    # JSON has no inf/nan: emit null, never an invalid token.
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


#: The warnings shown during the command (one line each), listed under ``"warnings"`` by print_json.
WARNINGS: list[str] = []


def print_json(obj: dict[str, Any]) -> None:
    """``obj`` as one JSON object on stdout, with the command's ``warnings`` (a list, maybe empty)."""
    out = {**obj, "warnings": list(obj.get("warnings", [])) + [w for w in WARNINGS if w not in obj.get("warnings", [])]}
    sys.stdout.write(json.dumps(_clean(out), indent=2, allow_nan=False) + "\n")


def add_plan_file_arguments(p: argparse.ArgumentParser) -> None:
    """``--plain`` and ``--rounded``: how a written plan file looks (see :func:`plan_file_items`)."""
    p.add_argument("--plain", action="store_true",
                   help="CSV: the header and rows only (no '#' lines); the robot and source go to "
                        "PLAN.meta.json beside it, which load_plan reads")
    p.add_argument("--rounded", action="store_true",
                   help="round the poses to 1e-6 rad (0.001 deg with --degrees), never across a joint "
                        "limit or out of the cell (default: the exact values, which reproduce every figure)")


def check_plan_file(out: str, args: argparse.Namespace) -> str:
    """Check, before any work, that the plan file ``out`` (and its sidecar) can be written; the format."""
    from ..io import check_plan_output

    fmt = check_plan_output(out, None, getattr(args, "degrees", False))
    if getattr(args, "plain", False):
        from ..formats.files import check_output_path
        from ..formats.plan_formats import sidecar_path

        if fmt != "csv":
            raise InvalidInputError(f"--plain is for CSV plans; {out} is {fmt.upper()}.")
        check_output_path(sidecar_path(out))
    return fmt


def plan_file_items(plan: Any, out: str, model: Any, args: argparse.Namespace) -> list[tuple[str, str]]:
    """The files of one written plan, for ``atomic_write_all``: the plan and, with ``--plain``,
    its sidecar JSON."""
    from ..formats.plan_formats import plan_text, sidecar_path, sidecar_text, write_csv

    degrees = bool(getattr(args, "degrees", False))
    fmt = check_plan_file(out, args)
    if not plan.robot and model is not None:
        plan = plan.replace(robot=model.name)
    if getattr(args, "rounded", False) and model is not None:
        plan = plan.rounded(model, degrees)
    if getattr(args, "plain", False):
        return [(out, write_csv(plan, degrees, plain=True)), (str(sidecar_path(out)), sidecar_text(plan, degrees))]
    return [(out, plan_text(plan, fmt, degrees))]
