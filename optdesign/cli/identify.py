"""``optdesign identify``: the robot's geometry from measurements (and the calibrated robot file)."""

from __future__ import annotations

import argparse

from ._common import add_json_argument, add_robot_arguments, print_json, robot_from_args

HELP = ("identify the geometric parameters from measured poses (the design's model, noise and base "
        "parameters); write the calibrated robot file")
EXAMPLE = """optdesign identify --example ur5 --measurements meas.csv --out calibrated.toml
optdesign identify ur5.toml --measurements meas.csv --validate held.csv --loss soft_l1 --json"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_arguments(p)
    p.add_argument("--measurements", required=True, metavar="CSV",
                   help="measured poses: the plan's joint columns, x_m, y_m, z_m (marker: 'marker' 1..k; "
                        "pose: rx_rad, ry_rad, rz_rad), in the device's frame")
    p.add_argument("--out", metavar="TOML", help="write the calibrated robot file (same kind, identified values)")
    p.add_argument("--validate", metavar="CSV", help="held-out measurements: error before and after")
    p.add_argument("--loss", default="linear", choices=("linear", "soft_l1", "huber", "cauchy", "arctan"),
                   help="loss of the fit (default linear: Levenberg-Marquardt; others robust)")
    p.add_argument("--f-scale", type=float, default=3.0, metavar="K",
                   help="inlier scale of a robust loss, in noise std (default 3)")
    p.add_argument("--outlier-threshold", type=float, default=5.0, metavar="T",
                   help="flag |studentised residual| above T (default 5)")
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .._calibrated_file import write_calibrated
    from ..formats.files import check_output_path
    from ..identify import format_identify, identify
    from ..io.examples import example_path

    model = robot_from_args(args)
    if args.out:
        from .._calibrated_file import check_writable_kind

        check_writable_kind(model)
        check_output_path(args.out)  # before the fit: a path that cannot be written fails at once
    res = identify(model, Path(args.measurements), loss=args.loss, f_scale=args.f_scale,
                   validate=None if args.validate is None else Path(args.validate),
                   outlier_threshold=args.outlier_threshold)
    written = None
    if args.out:
        name = args.example or (None if Path(args.robot).exists() else args.robot)
        path = example_path(name) if name else Path(args.robot)
        written = write_calibrated(res, path, args.out, nominal_name=name)
    if args.json:
        d = res.to_dict()
        d["calibrated_file"] = None if written is None else str(written)
        print_json(d)
    else:
        print(format_identify(res))
        if written is not None:
            print(f"  calibrated robot file: {written}")
    return 0
