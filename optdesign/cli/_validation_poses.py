"""``optdesign solve --validation N``: the held-out poses that estimate the accuracy best.

Kept out of :mod:`optdesign.cli.solve` so that command stays a thin caller: the options, their
checks before any work, and the validation design of the solved plan
(:func:`optdesign.design_validation` on the plan's covariance, measured poses and prior included).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["add_validation_arguments", "validation_path", "design_for", "format_validation"]


def add_validation_arguments(p: argparse.ArgumentParser) -> None:
    """The options of this module, added to ``solve``'s parser."""
    p.add_argument("--validation", type=int, metavar="N",
                   help="also design N validation poses (to measure after the calibration, held out of "
                        "the fit) that estimate the RMS error over --task (default the workspace) with "
                        "the least variance")
    p.add_argument("--validation-out", metavar="PLAN",
                   help="write the validation poses to this plan file (default with --out: "
                        "PLAN-validation.csv beside it)")


def validation_path(args: argparse.Namespace, counts: list[int | None]) -> str | None:
    """Check the validation options before any work; the file the poses go to (None: printed only)."""
    from ..errors import InvalidInputError
    from ._common import check_plan_file

    n = getattr(args, "validation", None)
    if n is None:
        if getattr(args, "validation_out", None) is not None:
            raise InvalidInputError("--validation-out needs --validation N (the number of validation poses).")
        return None
    if n < 1:
        raise InvalidInputError(f"--validation must be a number of poses >= 1; got {n}.")
    if len(counts) > 1:
        raise InvalidInputError("--validation takes one pose count, not a sweep.")
    out = args.validation_out
    if out is None and args.out:
        p = Path(args.out)
        out = str(p.with_name(f"{p.stem}-validation{p.suffix}"))
    if out is not None:
        if args.out and Path(out).resolve() == Path(args.out).resolve():
            raise InvalidInputError(f"--validation-out {out} is the plan's own --out file.")
        check_plan_file(out, args)
    return out


def design_for(res: Any, model: Any, args: argparse.Namespace) -> Any:
    """The validation design of the solved plan ``res`` (None without a plan or --validation)."""
    if getattr(args, "validation", None) is None or res.plan is None or res.evaluation is None:
        return None
    from .._validation_design import design_validation

    return design_validation(model, args.validation, covariance=res.evaluation.covariance,
                             task=getattr(args, "task", None), seed=args.seed)


def format_validation(v: Any, model: Any, out: str | None) -> str:
    """The validation poses and how well they estimate the accuracy, for the text report."""
    lines = [f"\nvalidation poses ({v.plan.n_poses}, among {v.candidates_source}):",
             v.plan.format_table(model.joint_types),
             f"  expected RMS task error after calibration: {v.task_rms_m * 1e3:.4g} mm; its estimate from "
             f"these poses: std {v.std_rms_m * 1e3:.3g} mm (from {v.plan.n_poses} random candidates: "
             f"{v.random_std_rms_m * 1e3:.3g} mm)"]
    if out:
        lines.append(f"validation poses written to {out}")
    return "\n".join(lines)
