"""``optdesign bench``: run the benchmark suite (the same code as ``python benchmarks/run.py``)."""

from __future__ import annotations

import argparse
import sys

from ._common import add_json_argument, print_json

HELP = ("run the benchmark suite: Table 1, Fig. 1, limits ladder, scaling, spatial arms, peers, "
        "ordering, speed, cells, sequential")
EXAMPLE = """optdesign bench --quick
optdesign bench --only table1 --out /tmp/bench"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..bench import add_arguments as add

    add(p)
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from ..bench import failures, report_failures, resolve_out_dir, run_suite

    # Never the checkout's committed benchmarks/: a new folder here unless --out says otherwise
    # (a file given as --out is an InvalidInputError, one line and exit 2 through the CLI).
    out = resolve_out_dir(args.out)
    done = run_suite(quick=args.quick, only=args.only, out_dir=out, seed=args.seed, verbose=not args.json)
    report = out / "REPORT.md"
    if args.json:
        print_json({"report": str(report), "failed": failures(done),
                    "sections": {name: {"elapsed_s": d.get("elapsed_s"), "cpu_s": d.get("cpu_s"),
                                        "results": str(out / "results" / f"{name}.json")}
                                 for name, d in done.items() if "error" not in d}})
    else:
        sys.stderr.write(f"report: {report}\n")
    return report_failures(done)  # a failed section: one line each on stderr, exit 1
