"""``optdesign examples``: list the shipped robots and plans."""

from __future__ import annotations

import argparse

from ._common import add_json_argument, print_json

HELP = "list the shipped example robots and plans"
EXAMPLE = "optdesign examples --json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from ..robots import list_examples, load_example

    ex = list_examples()
    if args.json:
        print_json(ex)
        return 0
    print("robots (use with --example NAME):")
    for name in ex["robots"]:
        m = load_example(name)
        print(f"  {name:<16} {type(m).__name__}, {m.n_joints} joints, {m.n_params} parameters")
    print("plans (use with --plan NAME):")
    for name in ex["plans"]:
        print(f"  {name}")
    return 0
