"""A laser tracker's noise: the plan designed for it against the plan designed for isotropic noise.

The cell is the shipped ``ur5-cell`` with ``[measurement] noise_model = "tracker"`` (a current
tracker: 10 um + 0.3 um/m along the line of sight, 15 um + 6 um/m across it, from the cell's
tracker). Two D plans of the same size, both ``auto`` with the same seed: one designed under
the tracker model, one under isotropic noise (the file's ``noise_std_m``). Both are evaluated
under the tracker model: D-efficiency against the bound certified for the tracker model, and
the worst std of the scaled parameters (angles times their lever arm). Then the same cell
with a second tracker station (:data:`SECOND_STATION`), the second station's 6 frame
parameters identified too: the design chooses each pose's station (among those that see it),
and the same poses measured each from its nearest station are the baseline of that choice.
The quick variant designs 12 poses by ``exchange`` over a few hundred candidates.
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


#: The quick variant's cell: a 3-joint arm on a table, the tracker in front, its beam within
#: 45 degrees of the reflector's axis (the cell's tracker settings of ``ur5-cell``, scaled).
QUICK_CELL = """
[robot]
name = "arm3-cell"
kind = "dh"
a_m = [0.0, 0.4, 0.3]
alpha_deg = [90, 0, 0]
d_m = [0.3, 0.0, 0.0]
[measurement]
markers_m = [[0.05, 0.0, 0.03]]
noise_std_m = 1.5e-5
[constraints]
joint_margin_deg = 5
link_radius_m = 0.03
[[constraints.plane]]
name = "table"
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
applies_to = "robot"
[constraints.tracker]
position_m = [1.6, 0.0, 0.5]
range_m = [0.5, 15.0]
max_incidence_deg = 60
marker_axis = [0.0, 0.0, 1.0]
line_of_sight = true
"""
#: The quick variant's second station, left of the arm.
QUICK_SECOND_STATION = (0.0, 1.6, 0.5)


def cell_config(noise: str = "tracker", stations: int = 1, quick: bool = False) -> tuple[dict[str, Any], Path]:
    """The parsed ``ur5-cell`` file (or the quick variant's :data:`QUICK_CELL`) with the tracker
    noise (or its isotropic noise), and its folder."""
    from ..io.examples import example_path

    path = Path(example_path("ur5-cell"))
    cfg = tomllib.loads(QUICK_CELL if quick else path.read_text())
    if noise == "tracker":
        meas = cfg["measurement"]
        meas.pop("noise_std_m", None)
        meas.update(noise_model="tracker", distance_std_m=list(DISTANCE_STD_M),
                    transverse_std_m=list(TRANSVERSE_STD_M))
        if stations == 2:
            first = cfg["constraints"].pop("tracker")
            second = dict(first, position_m=list(QUICK_SECOND_STATION if quick else SECOND_STATION))
            cfg["constraints"]["tracker"] = [first, second]
    return cfg, path.parent


def _model(noise: str = "tracker", stations: int = 1, quick: bool = False) -> Any:
    from ..io.robot_files import robot_from_dict

    cfg, folder = cell_config(noise, stations, quick)
    return robot_from_dict(cfg, folder, f"{cfg['robot']['name']} ({noise}, {stations} station(s))")


def _worst_scaled_std(model: Any, plan: Any) -> float:
    """Largest std of the robot's scaled parameters (the station frames' left out), m."""
    from ..evaluation import evaluate

    ev = evaluate(model, plan)
    robot = np.array([not n.startswith("station") for n in model.param_names])
    return float(np.max((np.asarray(ev.std) * np.asarray(model.param_scales))[robot]))


def _feasible_fraction(model: Any, ctx: Context, n: int = 2000) -> float:
    """Fraction of uniform random poses the cell accepts from at least one station."""
    from .._station_choice import feasible_per_station

    q = model.random_poses(n, np.random.default_rng(ctx.seed + 7))
    return float(feasible_per_station(model, q).any(axis=1).mean())


def _row(label: str, model: Any, res: Any, bounds: Any, secs: float, ctx: Context) -> dict[str, Any]:
    from ..evaluation import evaluate

    ev = evaluate(model, res.plan.q)
    return {"plan": label, "status": res.status, "seconds": secs, "x_baseline": ctx.ratio(secs),
            "log_det": ev.log_det, "d_eff": C.D.efficiency(ev.log_det, bounds, model.n_params),
            "worst_std_um": 1e6 * _worst_scaled_std(model, res.plan),
            "feasible": bool(model.cell.feasible(model, res.plan.q).all())}


def _design(model: Any, m: int, ctx: Context) -> tuple[Any, float]:
    from .._design import design

    t0 = time.perf_counter()
    if ctx.quick:
        res = design(model, m, method="exchange", seed=ctx.seed, n_candidates=QUICK_CANDIDATES)
    else:
        res = design(model, m, method="auto", seed=ctx.seed, effort=0)
    return res, time.perf_counter() - t0


#: Candidate poses of the quick variant's exchange designs.
QUICK_CANDIDATES = 300


def _chosen_vs_nearest(model: Any, res: Any, bounds: Any) -> list[dict[str, Any]]:
    """The two-station plan with its chosen stations, and its poses each from the nearest."""
    from ..evaluation import evaluate

    rows = []
    for label, plan in (("chosen", res.plan), ("nearest", res.plan.replace(stations=None))):
        ev = evaluate(model, plan, bounds)
        rows.append({"stations": label, "log_det": ev.log_det,
                     "d_eff": C.D.efficiency(ev.log_det, bounds, model.n_params),
                     "worst_std_um": 1e6 * _worst_scaled_std(model, plan),
                     "feasible": bool(_feasible_at(model, plan).all())})
    return rows


def _feasible_at(model: Any, plan: Any) -> Any:
    from .._station_choice import feasible_at, nearest_stations

    st = plan.stations if plan.stations is not None else nearest_stations(model, plan.q)
    return feasible_at(model, plan.q, st)


def run(ctx: Context) -> dict[str, Any]:
    m = 12 if ctx.quick else 24
    trk, iso = _model("tracker", quick=ctx.quick), _model("isotropic", quick=ctx.quick)
    ctx.log(f"  tracker: m = {m}, tracker-aware plan")
    res_t, s_t = _design(trk, m, ctx)
    ctx.log("  tracker: isotropic plan")
    res_i, s_i = _design(iso, m, ctx)
    bounds = res_t.bounds
    rows = [_row("tracker-aware", trk, res_t, bounds, s_t, ctx),
            _row("isotropic", trk, res_i, bounds, s_i, ctx)]
    out: dict[str, Any] = {"name": NAME, "robot": trk.name.split(" (")[0], "m": m, "p": trk.n_params, "rows": rows,
                           "bound_source": None if bounds is None else bounds.source,
                           "stations": []}
    try:
        two = _model("tracker", 2, ctx.quick)
    except Exception as e:  # noqa: BLE001 - a robot file without stations support: say so in the report
        out["stations_skipped"] = str(e)
        return out
    ctx.log("  tracker: two stations")
    res_2, s_2 = _design(two, m, ctx)
    for k, (model, res, secs) in enumerate(((trk, res_t, s_t), (two, res_2, s_2)), start=1):
        out["stations"].append({"stations": k, "p": model.n_params, "status": res.status, "seconds": secs,
                                "feasible_fraction": _feasible_fraction(model, ctx),
                                "log_det": res.evaluation.log_det,
                                "worst_std_um": 1e6 * _worst_scaled_std(model, res.plan),
                                "per_station": res.evaluation.station_report or []})
    out["choice"] = _chosen_vs_nearest(two, res_2, res_2.bounds)
    out["choice_bound_source"] = None if res_2.bounds is None else res_2.bounds.source
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    rows = [[r["plan"], r["status"], fmt(r["d_eff"], ".4f"), fmt(r["worst_std_um"], ".2f"),
             fmt(r["seconds"], ".1f"), r["feasible"]] for r in d["rows"]]
    lines = [f"{d.get('robot', 'ur5-cell')}, {d['m']} poses, p = {d['p']}, both plans evaluated under the tracker noise; "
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
    if d.get("choice"):
        crows = [[r["stations"], fmt(r["log_det"], ".2f"), fmt(r["d_eff"], ".4f"), fmt(r["worst_std_um"], ".2f"),
                  r["feasible"]] for r in d["choice"]]
        lines += ["", "The two-station plan's poses with the stations the design chose, and each from its "
                  f"nearest station (D-efficiency against the {d.get('choice_bound_source') or 'reported'} "
                  "bound of the two-station problem; feasible: every pose seen from its station):", "",
                  md_table(["stations", "log det", "D eff", "worst std (um)", "feasible"], crows)]
    if d.get("stations_skipped"):
        lines += ["", f"Two stations skipped: {d['stations_skipped']}"]
    return "\n".join(lines)
