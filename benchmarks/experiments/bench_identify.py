"""Identification, compensation and the outlier test: speed (ratios to baselines) and error rates.

    python benchmarks/experiments/bench_identify.py [--runs 60] [--out DIR] [--overwrite]

* identify on 30 UR5 poses (device frame unknown), against ``simulate.identify`` (the
  Monte-Carlo study's LM with finite differences, device frame known) on the same data;
* compensate 10^4 UR5 targets, against one batched parameter Jacobian of the 10^4 poses;
* the outlier test (iterative data snooping, |studentised residual| > 5): false alarms on
  clean data and power against one blunder of 6, 8 and 12 noise std, the noise being the
  robot file's (so the test's noise model is right).

Writes DIR/identify.json (default benchmarks/experiments/results/).
"""

from __future__ import annotations

import _harness as H  # first: one BLAS thread, the checkout

import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def _median_time(fn, repeats: int = 5) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = H.parser(__doc__)
    ap.add_argument("--runs", type=int, default=60, help="runs per outlier case (default 60)")
    args = ap.parse_args()
    H.out_path(args, "identify.json")
    import dataclasses
    import tempfile
    from pathlib import Path

    import optdesign
    from optdesign._calibrated_file import write_calibrated
    from optdesign._synthetic_measurements import perturbed_robot
    from optdesign.io.examples import example_path
    from optdesign.simulate import identify as mc_identify

    model = optdesign.load_example("ur5")
    sigma = float(model.noise_std[0])
    truth = perturbed_robot(model, seed=0, noise_std_m=sigma)
    rng = np.random.default_rng(0)
    q = model.random_poses(30, rng)
    y = truth.measure(q, rng)
    D = truth.device
    y_robot = (y - D[:3, 3]) @ D[:3, :3]          # the baseline is told the device frame
    t_id = _median_time(lambda: optdesign.identify(model, (q, y)))
    t_mc = _median_time(lambda: mc_identify(model, q, y_robot))
    print(f"identify, 30 UR5 poses: {t_id * 1e3:.1f} ms; simulate.identify (frame known) "
          f"{t_mc * 1e3:.1f} ms; ratio {t_id / t_mc:.2f}")

    res = optdesign.identify(model, (q, truth.measure(q)))
    with tempfile.TemporaryDirectory() as tmp:
        cal = write_calibrated(res, example_path("ur5"), Path(tmp) / "cal.toml", nominal_name="ur5")
        calm = optdesign.load_robot(cal)
        qt = model.random_poses(10_000, np.random.default_rng(1))
        t_comp = _median_time(lambda: optdesign.compensate(cal, qt), repeats=3)
        t_jac = _median_time(lambda: calm.full.jacobian(qt), repeats=3)
        comp = optdesign.compensate(cal, qt)
    print(f"compensate, 10^4 targets: {t_comp:.3f} s ({comp.iterations} Newton steps, max error "
          f"{comp.error_m.max():.2g} m); one batched Jacobian {t_jac:.3f} s; ratio {t_comp / t_jac:.1f}")

    cases = {}
    for blunder in (0.0, 6.0, 8.0, 12.0):
        hits = alarms = 0
        for k in range(args.runs):
            r = np.random.default_rng(1000 + k)
            qq = model.random_poses(30, r)
            yy = truth.measure(qq, r)
            if blunder:
                yy[7, 1] += blunder * sigma
            out = optdesign.identify(model, (qq, yy)).outliers
            hits += any(o["pose"] == 8 and o["coordinate"] == "y" for o in out)
            alarms += sum(not (o["pose"] == 8 and o["coordinate"] == "y") for o in out)
        cases[f"{blunder:g} sigma"] = {"power": hits / args.runs if blunder else None,
                                       "false_alarms_per_coordinate": alarms / (args.runs * 90)}
        print(f"blunder {blunder:4.1f} sigma: power {hits / args.runs:.2f}, false alarms "
              f"{alarms} in {args.runs * 90} coordinates")
    H.write_json(args, "identify.json", {
        "identify_30_poses_s": t_id, "simulate_identify_s": t_mc, "identify_ratio": t_id / t_mc,
        "compensate_10k_s": t_comp, "jacobian_10k_s": t_jac, "compensate_ratio": t_comp / t_jac,
        "compensate_max_error_m": float(comp.error_m.max()), "outliers": cases, "runs": args.runs})


if __name__ == "__main__":
    main()
