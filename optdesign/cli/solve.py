"""``optdesign solve``: design the measurement poses for a robot."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ._common import add_json_argument, add_plan_file_arguments, add_robot_arguments, print_json, robot_from_args
from ._sequential import add_sequential_arguments, design_kwargs, run_target, wants_target
from ._validation_poses import add_validation_arguments, design_for, format_validation, validation_path

HELP = "design the measurement poses for a robot"
EXAMPLE = """optdesign solve --example paper-6dof --method auto --json
optdesign solve ROBOT.toml --poses 12 --criterion A --out plan.csv
optdesign solve --example ur5 --poses 12..30:6 --out plan.csv   # a sweep: plan-m12.csv, plan-m18.csv, ...
optdesign solve --example paper-6dof --out plan.yaml     # FIGAROH calibration configurations
optdesign solve --example ur5 --poses 40 --criterion A --max-iter 3000 --time-budget 120
optdesign solve --example irb120 --measured done.csv --poses 8      # 8 poses that complement done.csv
optdesign solve --example ur5 --criterion I --task task.csv --poses 20
optdesign solve --example paper-6dof --target-std-mm 0.03 --max-poses 40   # fewest poses
optdesign solve --example ur5 --poses 20 --validation 8 --out plan.csv   # + plan-validation.csv

exit codes: 0 a plan was produced (read its status), 1 no plan was produced (status infeasible
or solver_error; --out is left as it was), 2 bad input, 130 interrupted (Ctrl-C; nothing written)"""

#: Exit code of a solve that produced no plan (``infeasible``, or a solver error with no plan).
EXIT_NO_PLAN = 1

#: The CLI knobs -> the options of each method that has them. ``--time-budget`` is auto's
#: budget (no step starts and no NLP run continues past it, but its certificate and one local
#: search always run, so there is a plan to return); for nlp, its hard limit. ``--max-iter`` is IPOPT's iteration limit (nlp, auto's polish) or the
#: relaxation's (exchange, relax). ``--effort`` is auto's effort level.
KNOBS: dict[str, dict[str, tuple[str, ...]]] = {
    "time_budget": {"auto": ("time_budget",), "nlp": ("max_time",)},
    "effort": {"auto": ("effort",)},
    "max_iter": {"auto": ("max_iter",), "nlp": ("max_iter",), "exchange": ("max_iter",),
                 "relax": ("max_iter",)},
}


def _effort(text: str) -> int | str:
    """``--effort``: an int level or a level's name (auto checks the value)."""
    return int(text) if text.strip().lstrip("-").isdigit() else text


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_arguments(p)
    p.add_argument("--method", default="auto", help="design method (default auto; "
                   "see optdesign.available_methods())")
    p.add_argument("--criterion", default="D", choices=["D", "A", "I"],
                   help="optimality criterion (default D; I: the RMS position error at --task poses)")
    p.add_argument("--poses", metavar="M", help="number of poses (default: the method's choice); "
                   "a sweep as A..B (every count), A..B:STEP or a list 12,20,30")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--time-budget", type=float, metavar="SECONDS",
                   help="stop searching after this many seconds and return the best plan so far "
                   "(> 0; status user_limit; methods auto and nlp)")
    p.add_argument("--effort", type=_effort, metavar="LEVEL",
                   help="how much auto searches: 0-3 or fast, default, thorough, exhaustive "
                   "(default 1); with a seed it alone decides the plan, --time-budget only caps it")
    p.add_argument("--max-iter", type=int, metavar="N",
                   help="iteration limit of the method's solver (IPOPT for auto and nlp, the "
                   "relaxation for exchange and relax); a run stopped by it says user_limit")
    p.add_argument("--candidates", metavar="POSES",
                   help="choose the plan among these poses only (a plan file: same columns as a plan)")
    p.add_argument("--out", metavar="PLAN", help="write the plan to this file (.csv, .json, or .yaml for FIGAROH)")
    p.add_argument("--degrees", action="store_true", help="write CSV in degrees (_deg columns), JSON as q_deg")
    add_plan_file_arguments(p)
    p.add_argument("--order", action="store_true",
                   help="put the poses in the order of the shortest safe measuring run (needs axis "
                        "speeds: a [motion] table, or a URDF's <limit velocity>; see optdesign order)")
    p.add_argument("--route", metavar="ROUTE.csv",
                   help="with --order: the whole run as CSV (every stop in order, via poses included)")
    p.add_argument("--stations", type=int, metavar="K",
                   help="place K tracker stations among --station-candidates jointly with the poses "
                        "(a robot with noise_model = \"tracker\")")
    p.add_argument("--station-candidates", metavar="SPOTS.csv",
                   help="candidate tracker spots for --stations: CSV with header x_m,y_m,z_m")
    add_sequential_arguments(p)
    add_validation_arguments(p)
    add_json_argument(p)


def parse_poses(text: str | None, command: str = "solve") -> list[int | None]:
    """``--poses``: nothing, one count, a range ``A..B`` / ``A..B:STEP``, or a list ``A,B,C``."""
    from ..errors import InvalidInputError

    if text is None:
        return [None]
    msg = (f"--poses must be an integer, a range A..B or A..B:STEP, or a list A,B,C of integers; "
           f"got {text!r}.")
    try:
        if ".." not in text:
            listed = [int(v) for v in text.split(",")]
        else:
            span, _, step = text.partition(":")
            a, _, b = span.partition("..")
            lo, hi, st = int(a), int(b), int(step) if step else 1
    except ValueError:
        raise InvalidInputError(msg) from None
    if ".." not in text:
        return _bounded(listed, len(listed), text, command)
    if lo > hi or st < 1:
        raise InvalidInputError(f"--poses range {text!r} must go up (A <= B) by a step >= 1.")
    counts = range(lo, hi + 1, st)  # a lazy range: its length is checked before any list is built
    return list(_bounded(counts, len(counts), text, command))


def _bounded(counts, n: int, text: str, command: str):  # noqa: ANN001, ANN202
    """``counts`` if the sweep and its largest count are within the work limits (optdesign.limits)."""
    from ..limits import check_limit

    check_limit(n, "MAX_SWEEP_COUNTS", f"the number of pose counts in --poses {text!r}", command)
    which = "the pose count" if n == 1 else "the largest pose count"
    check_limit(max(counts), "MAX_POSES", f"{which} in --poses {text!r}", command)
    return counts


def parse_count(text: str | None, command: str = "solve") -> int | None:
    """``--poses`` of a command that takes one count (or none)."""
    from ..errors import InvalidInputError

    counts = parse_poses(text, command)
    if len(counts) != 1:
        raise InvalidInputError(f"--poses takes one integer here; got {text!r}.")
    return counts[0]


def sweep_path(path: str, m: int) -> str:
    """``plan.csv`` -> ``plan-m12.csv``: one file per pose count of a sweep."""
    from pathlib import Path

    p = Path(path)
    return str(p.with_name(f"{p.stem}-m{m}{p.suffix}"))


def run(args: argparse.Namespace) -> int:
    counts = parse_poses(args.poses)
    if args.out is not None:  # '' too: an empty name is refused, not silently ignored
        from ._common import check_plan_file

        check_plan_file(args.out, args)  # fail before solving, not after
    if args.route is not None:
        from ..errors import InvalidInputError
        from ..ordering.route_file import check_route_output

        if not args.order:
            raise InvalidInputError("--route needs --order (the route is the ordered measuring run).")
        check_route_output(args.route)
    args.validation_file = validation_path(args, counts)
    if args.validation is not None and wants_target(args):
        from ..errors import InvalidInputError

        raise InvalidInputError("--validation takes a plan of one pose count, not a --target-* search.")
    model = robot_from_args(args)
    if args.order:
        from ..motion import check_home, motion_of
        from ..ordering.safe import safety_of

        from ..limits import check_limit

        if counts[0] is not None:  # the plan must be orderable before it is designed
            check_limit(counts[0], "MAX_ORDER_POSES", "the pose count of --order", "solve")
        mo = motion_of(model, where="solve --order")  # no axis speeds: one line before any work
        if mo.home is not None:  # ... nor a home pose in collision with the cell
            check_home(model, mo.home, "solve --order", safe=safety_of(model))
    placement = None
    if getattr(args, "stations", None) is not None or getattr(args, "station_candidates", None) is not None:
        model, placement = _placed(args, counts)
    if wants_target(args):
        return run_target(args, model, knob_options(args))
    if len(counts) > 1:
        from .._design import check_pose_count

        if args.order:
            from ..errors import InvalidInputError

            raise InvalidInputError("--order takes one pose count, not a sweep.")

        for m in counts:  # every count before the first solve: no half-written sweep
            if getattr(args, "measured", None) is None:   # measured poses lower the minimum
                check_pose_count(model, m)
        return _run_sweep(args, model, counts)
    return _run_one(args, model, counts[0], placement)


def _placed(args: argparse.Namespace, counts: list[int | None]):  # noqa: ANN202
    """``--stations K --station-candidates SPOTS``: the robot with its tracker at the chosen
    spots, and the placement (its design is the one reported)."""
    from .._station_placement import place_stations
    from ..errors import InvalidInputError

    if args.stations is None or args.station_candidates is None:
        raise InvalidInputError("--stations K and --station-candidates SPOTS.csv go together.")
    if len(counts) > 1 or args.order or wants_target(args):
        raise InvalidInputError("--stations takes one pose count, without --order or a target.")
    opts = knob_options(args)
    robot = args.robot or args.example
    if getattr(args, "candidates", None) is not None:
        opts["candidates"] = read_candidates(robot_from_args(args), args.candidates)
    pl = place_stations(robot, args.stations, args.station_candidates, counts[0], method=args.method,
                        criterion=args.criterion, seed=args.seed, **design_kwargs(args), **opts)
    return pl.model, pl


def knob_options(args: argparse.Namespace) -> dict[str, object]:
    """The method options that ``--time-budget``, ``--max-iter`` and ``--effort`` stand for (see :data:`KNOBS`)."""
    from ..errors import InvalidInputError

    opts: dict[str, object] = {}
    for knob, flag in (("time_budget", "--time-budget"), ("max_iter", "--max-iter"),
                       ("effort", "--effort")):
        value = getattr(args, knob, None)
        if value is None:
            continue
        if knob == "time_budget" and not value > 0:  # nan too; inf is refused by the methods
            raise InvalidInputError(f"--time-budget must be a number of seconds > 0; got {value}.")
        names = KNOBS[knob].get(args.method)
        if names is None:
            have = ", ".join(KNOBS[knob])
            raise InvalidInputError(f"{flag} does not apply to method {args.method!r}; "
                                    f"it applies to {have}.")
        opts.update({name: value for name in names})
    return opts


def _solve(args: argparse.Namespace, model, poses: int | None):  # noqa: ANN001, ANN202
    from .._design import design

    opts = knob_options(args)
    if getattr(args, "candidates", None) is not None:
        opts["candidates"] = read_candidates(model, args.candidates)
    return design(model, poses=poses, method=args.method, criterion=args.criterion, seed=args.seed,
                  **design_kwargs(args), **opts)


def _run_one(args: argparse.Namespace, model, poses: int | None, placement=None) -> int:  # noqa: ANN001
    from ..formats.files import atomic_write_all
    from ._common import plan_file_items

    # Ctrl-C raises KeyboardInterrupt: nothing is written
    res = _solve(args, model, poses) if placement is None else placement.result
    ordering = None
    if args.order and res.plan is not None:
        res, ordering = _ordered(res, model)
        if ordering is None:
            return EXIT_NO_PLAN
    valid = design_for(res, model, args)
    items = [] if valid is None or not args.validation_file else \
        plan_file_items(valid.plan, args.validation_file, model, args)
    if ordering is not None:
        from .order import write_run_files

        write_run_files(ordering, model, args, out=args.out, route=args.route)
    elif args.out and res.plan is not None:
        items = plan_file_items(res.plan, args.out, model, args) + items   # all or none
    atomic_write_all(items)
    if args.json:
        _print_json(args, res, valid, ordering, placement)
    else:
        _print_text(args, model, res, valid, ordering, placement)
    if res.plan is None:
        kept = f" Nothing written to {args.out}." if args.out else ""
        sys.stderr.write(f"optdesign solve: no plan (status {res.status}): "
                         f"{res.message.rstrip('.')}.{kept}\n")
        return EXIT_NO_PLAN
    if not res.success:
        sys.stderr.write(f"optdesign solve: status {res.status}: {res.message}\n")
    return 0


def _print_json(args: argparse.Namespace, res, valid, ordering, placement) -> None:  # noqa: ANN001
    """The ``--json`` output of one solve: the result, the validation poses, the files written."""
    d = res.to_dict()
    if valid is not None:
        d["validation"] = {**valid.to_dict(), "out": args.validation_file}
    if args.out and res.plan is not None:
        d["out"] = args.out
    if args.route and ordering is not None:
        d["route"] = args.route
    if placement is not None:
        d["placement"] = placement.to_dict()
    print_json(d)


def _print_text(args: argparse.Namespace, model, res, valid, ordering, placement) -> None:  # noqa: ANN001
    """The text output of one solve: status, poses, evaluation, stations, validation, run."""
    from .._stations import format_station_report
    from ..evaluation import format_evaluation
    from ..result import STATUSES

    for line in ([] if placement is None else placement.lines()):
        print(line)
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
        for line in format_station_report(res.evaluation.station_report):
            print(line)      # with a tracker noise model: poses and log det share per station
    if valid is not None:
        print(format_validation(valid, model, args.validation_file))
    if ordering is not None:
        print("\nmeasuring run (--order):")
        print(ordering.format_table())
    if args.out and res.plan is not None:
        print(f"plan written to {args.out}")
    if args.route and ordering is not None:
        print(f"route (every stop, via poses included) written to {args.route}")


def _ordered(res, model):  # noqa: ANN001, ANN202
    """The result with its plan in the order of the shortest safe measuring run (``--order``).

    Returns ``(result, ordering)``; ``ordering`` is None (and one line is on stderr) when no
    safe order exists, so that nothing is written.
    """
    from dataclasses import replace

    from ..ordering import order_plan

    ordering = order_plan(model, res.plan)
    if ordering.status == "infeasible":
        sys.stderr.write(f"optdesign solve: no safe order for the plan: {ordering.message} "
                         "Nothing written.\n")
        return res, None
    ev = res.evaluation
    info = {**res.info, "order": ordering.to_dict()}
    st = None if ev is None or ev.stations is None else tuple(int(ev.stations[k]) for k in ordering.order)
    return replace(res, plan=ordering.plan,
                   evaluation=None if ev is None else replace(ev, q=ordering.plan.q, stations=st),
                   info=info), ordering


def _run_sweep(args: argparse.Namespace, model, counts: list[int]) -> int:  # noqa: ANN001
    """One design per pose count: how precision and efficiency grow with what a user affords."""
    import numpy as np

    from .._progress import Progress
    from ..evaluation import format_std
    from ..formats.files import atomic_write_all
    from ._common import plan_file_items

    rows, results = [], []
    with Progress(len(counts), "solve") as bar:
        for m in counts:
            rows.append((m, _solve(args, model, m)))
            bar.update()
    # Written once every count is solved, all or none: Ctrl-C during the sweep, or a file that
    # cannot be written, leaves no file changed.
    items = []
    for m, res in rows:
        if args.out and res.plan is not None:
            items += plan_file_items(res.plan, sweep_path(args.out, m), model, args)
    atomic_write_all(items)
    for m, res in rows:
        out = sweep_path(args.out, m) if args.out and res.plan is not None else None
        d = res.to_dict()
        d["out"] = out
        results.append(d)
    missing = [m for m, res in rows if res.plan is None]
    if missing:
        sys.stderr.write(f"optdesign solve: no plan for {len(missing)} pose count(s): "
                         f"{', '.join(map(str, missing))}\n")
    code = EXIT_NO_PLAN if missing else 0
    if args.json:
        print_json({"robot": model.name, "method": args.method, "criterion": args.criterion,
                    "poses": counts, "results": results})
        return code
    kinds = np.array(model.param_kinds)
    print(f"robot {model.name!r}, method {args.method}, criterion {args.criterion}: "
          f"{len(counts)} pose counts")
    print(f"  {'poses':>5}  {'status':<11} {'D-eff':>8} {'A-eff':>8}  {'bound':<10} "
          f"{'worst length std':>16} {'worst angle std':>16} {'time s':>7}")

    def worst(ev, kind: str) -> str:  # noqa: ANN001
        if ev is None or not np.any(kinds == kind):
            return "-"
        return " ".join(format_std(float(ev.std[kinds == kind].max()), kind))

    def eff(v: float | None) -> str:
        return "-" if v is None else f"{v:.4f}"

    for m, res in rows:
        ev = res.evaluation
        print(f"  {m:>5}  {res.status:<11} {eff(ev and ev.d_efficiency):>8} {eff(ev and ev.a_efficiency):>8}  "
              f"{(ev.bounds.source if ev is not None and ev.bounds is not None else '-'):<10} "
              f"{worst(ev, 'length'):>16} {worst(ev, 'angle'):>16} {res.solve_time_s:>7.2f}")
    if args.out:
        print(f"plans written to {sweep_path(args.out, counts[0])} ... {sweep_path(args.out, counts[-1])}")
    return code


def read_candidates(model: Any, path: Any) -> Any:
    """The user's candidate poses from a plan file, checked: columns match the joints, every
    pose inside the limits and the cell (one-line error naming the first bad pose)."""
    from ..io import load_plan

    where = f"the candidate file {str(path)!r}"
    plan = load_plan(path)
    q = plan.check_for(model, where=where)
    from .._station_choice import station_count

    cell = model.cell
    # with several tracker stations a candidate is a pose with each station that sees it
    if cell is not None and hasattr(cell, "require_feasible") and station_count(model) < 2:
        cell.require_feasible(model, q, f"the poses of {where}")
    return plan.replace(q=q)

