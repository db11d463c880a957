"""A laser tracker's noise: the plan designed for it against the plan designed for isotropic noise.

The cell is the shipped ``ur5-cell`` with ``[measurement] noise_model = "tracker"`` (a current
tracker: 10 um + 0.3 um/m along the line of sight, 15 um + 6 um/m across it, from the cell's
tracker). Two D plans of the same size, both ``auto`` with the same seed: one designed under
the tracker model, one under isotropic noise (the file's ``noise_std_m``). Both are evaluated
under the tracker model: D-efficiency against the bound certified for the tracker model, and
the worst std of the scaled parameters (angles times their lever arm). Then the same cell
with a second tracker station (:data:`SECOND_STATION`), each pose measured from its nearest
station, the second station's 6 frame parameters identified too.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .. import criteria as C
from .common import Context, fmt, md_table

NAME = "tracker"
TITLE = "Laser tracker noise: tracker-aware vs isotropic plan, one vs two stations"
DISTANCE_STD_M = (1e-5, 3e-7)
TRANSVERSE_STD_M = (1.5e-5, 6e-6)
#: A second station, left of the robot (the cell's tracker stands in front, at x = 2.5 m).
SECOND_STATION = (0.6, 2.2, 0.4)


def cell_config(noise: str = "tracker", stations: int = 1) -> tuple[dict[str, Any], Path]:
    """The parsed ``ur5-cell`` file with the tracker noise (or its isotropic noise), and its folder."""
    from ..io.examples import example_path

    path = Path(example_path("ur5-cell"))
    cfg = tomllib.loads(path.read_text())
    if noise == "tracker":
        meas = cfg["measurement"]
        meas.pop("noise_std_m", None)
        meas.update(noise_model="tracker", distance_std_m=list(DISTANCE_STD_M),
                    transverse_std_m=list(TRANSVERSE_STD_M))
        if stations == 2:
            first = cfg["constraints"].pop("tracker")
            second = dict(first, position_m=list(SECOND_STATION))
            cfg["constraints"]["tracker"] = [first, second]
    return cfg, path.parent


def _model(noise: str = "tracker", stations: int = 1) -> Any:
    from ..io.robot_files import robot_from_dict

    cfg, folder = cell_config(noise, stations)
    return robot_from_dict(cfg, folder, f"ur5-cell ({noise}, {stations} station(s))")


def _worst_scaled_std(model: Any, q: Any) -> float:
    """Largest std of the robot's scaled parameters (the station frames' left out), m."""
    from ..evaluation import evaluate

    ev = evaluate(model, q)
    robot = np.array([not n.startswith("station") for n in model.param_names])
    return float(np.max((np.asarray(ev.std) * np.asarray(model.param_scales))[robot]))


def _feasible_fraction(model: Any, ctx: Context, n: int = 2000) -> float:
    """Fraction of uniform random poses the cell accepts (each seen from its nearest station)."""
    q = model.random_poses(n, np.random.default_rng(ctx.seed + 7))
    return float(model.cell.feasible(model, q).mean())


def _row(label: str, model: Any, res: Any, bounds: Any, secs: float, ctx: Context) -> dict[str, Any]:
    from ..evaluation import evaluate

    ev = evaluate(model, res.plan.q)
    return {"plan": label, "status": res.status, "seconds": secs, "x_baseline": ctx.ratio(secs),
            "log_det": ev.log_det, "d_eff": C.D.efficiency(ev.log_det, bounds, model.n_params),
            "worst_std_um": 1e6 * _worst_scaled_std(model, res.plan.q),
            "feasible": bool(model.cell.feasible(model, res.plan.q).all())}


def _design(model: Any, m: int, ctx: Context) -> tuple[Any, float]:
    from .._design import design

    t0 = time.perf_counter()
    res = design(model, m, method="auto", seed=ctx.seed, effort=0)
    return res, time.perf_counter() - t0


def run(ctx: Context) -> dict[str, Any]:
    m = 16 if ctx.quick else 24
    trk, iso = _model("tracker"), _model("isotropic")
    ctx.log(f"  tracker: m = {m}, tracker-aware plan")
    res_t, s_t = _design(trk, m, ctx)
    ctx.log("  tracker: isotropic plan")
    res_i, s_i = _design(iso, m, ctx)
    bounds = res_t.bounds
    rows = [_row("tracker-aware", trk, res_t, bounds, s_t, ctx),
            _row("isotropic", trk, res_i, bounds, s_i, ctx)]
    out: dict[str, Any] = {"name": NAME, "m": m, "p": trk.n_params, "rows": rows,
                           "bound_source": None if bounds is None else bounds.source,
                           "stations": []}
    try:
        two = _model("tracker", 2)
    except Exception as e:  # noqa: BLE001 - a robot file without stations support: say so in the report
        out["stations_skipped"] = str(e)
        return out
    ctx.log("  tracker: two stations")
    res_2, s_2 = _design(two, m, ctx)
    for k, (model, res, secs) in enumerate(((trk, res_t, s_t), (two, res_2, s_2)), start=1):
        out["stations"].append({"stations": k, "p": model.n_params, "status": res.status, "seconds": secs,
                                "feasible_fraction": _feasible_fraction(model, ctx),
                                "log_det": res.evaluation.log_det,
                                "worst_std_um": 1e6 * _worst_scaled_std(model, res.plan.q),
                                "per_station": _per_station(model, res.plan.q)})
    return out


def _per_station(model: Any, q: Any) -> list[dict[str, Any]]:
    from .._stations import station_report

    return station_report(model, q) or []


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    rows = [[r["plan"], r["status"], fmt(r["d_eff"], ".4f"), fmt(r["worst_std_um"], ".2f"),
             fmt(r["seconds"], ".1f"), r["feasible"]] for r in d["rows"]]
    lines = [f"ur5-cell, {d['m']} poses, p = {d['p']}, both plans evaluated under the tracker noise; "
             f"D-efficiency against the {d.get('bound_source') or 'certified'} bound of the tracker model; "
             "worst std of the scaled parameters (angles times their lever arm).", "",
             md_table(["plan", "status", "D eff (tracker)", "worst std (um)", "s", "feasible"], rows)]
    if d.get("stations"):
        srows = [[s["stations"], s["p"], s["status"], fmt(s["feasible_fraction"], ".3f"),
                  fmt(s["log_det"], ".2f"), fmt(s["worst_std_um"], ".2f"),
                  " / ".join(str(r["poses"]) for r in s["per_station"]),
                  " / ".join(fmt(r["log_det_contribution"], ".2f") for r in s["per_station"]),
                  fmt(s["seconds"], ".1f")] for s in d["stations"]]
        lines += ["", "One vs two stations (tracker-aware plans; the second station adds its 6 frame "
                  "parameters, so the log dets are of different parameter sets; worst std over the "
                  "robot's parameters; log det share: what the station's poses add, inf when the others "
                  "alone do not identify the parameters):", "",
                  md_table(["stations", "p", "status", "feasible (random poses)", "log det",
                            "worst std (um)", "poses per station",
                            "log det share per station", "s"], srows)]
    elif d.get("stations_skipped"):
        lines += ["", f"Two stations skipped: {d['stations_skipped']}"]
    return "\n".join(lines)
