"""``optdesign bench``: run the benchmark suite (the same code as ``python benchmarks/run.py``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "run the benchmark suite: Table 1, Fig. 1, limits ladder, scaling, spatial arms, peers"
EXAMPLE = """optdesign bench --quick
optdesign bench --only table1 --out /tmp/bench"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..bench import add_arguments as add

    add(p)


def run(args: argparse.Namespace) -> int:
    from ..bench import default_out_dir, run_suite

    out = Path(args.out) if args.out else default_out_dir()
    run_suite(quick=args.quick, only=args.only, out_dir=out, seed=args.seed)
    sys.stderr.write(f"report: {out / 'REPORT.md'}\n")
    return 0
