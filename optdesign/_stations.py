"""What each tracker station contributes to a plan: its poses, how many pass the cell, its log det.

With several tracker stations (``[[constraints.tracker]]`` and ``noise_model = "tracker"``),
each pose is measured from the station its plan names (the design chooses it,
:func:`optdesign._station_choice.choose_stations`), or from the station nearest to its marker
when the plan names none (:meth:`~optdesign.models.noise.TrackerNoise.assign`).
:func:`station_report` says, per station, how many poses of a plan it measures, the fraction
of them the cell's exact check passes from that station, and its contribution to log det M:
the log det of the whole plan minus that of the plan without the station's poses (``inf``
when the others alone do not identify the parameters).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import criteria as C

__all__ = ["station_report", "format_station_report"]


def station_report(model: Any, q: Any, stations: Any = None) -> list[dict[str, Any]] | None:
    """Per station: ``station`` (1-based), ``position_m``, ``poses``, ``feasible_fraction``
    (None without a cell, nan without poses) and ``log_det_contribution``; None for a model
    without a tracker noise model. ``stations`` (0-based, one per pose): the plan's; default
    each pose's nearest."""
    from ._station_choice import feasible_at, nearest_stations

    noise = getattr(model, "noise_model", None)
    if noise is None:
        return None
    q = np.atleast_2d(np.asarray(q, dtype=float))
    s = nearest_stations(model, q) if stations is None else noise.check_stations(stations, q.shape[0])
    B = model.weighted_jacobian(q, s)
    ld = C.log_det(C.information_matrix(B))
    cell = model.cell
    ok = None if cell is None else feasible_at(model, q, s)
    out = []
    for k in range(noise.n_stations):
        on = s == k
        rest = C.log_det(C.information_matrix(B[~on])) if (~on).any() else -np.inf
        out.append({"station": k + 1, "position_m": noise.stations[k].tolist(), "poses": int(on.sum()),
                    "feasible_fraction": None if ok is None else
                    (float(ok[on].mean()) if on.any() else float("nan")),
                    "log_det_contribution": float(ld - rest) if np.isfinite(rest) else float("inf")})
    return out


def format_station_report(rows: list[dict[str, Any]] | None) -> list[str]:
    """Lines of :func:`station_report` for the terminal (none without a tracker noise model)."""
    if not rows:
        return []
    lines = ["", "  tracker stations:",
             f"  {'station':>7}  {'position (m)':<22}  {'poses':>5}  {'feasible':>8}  {'log det share':>13}"]
    for r in rows:
        pos = ", ".join(f"{v:.3g}" for v in r["position_m"])
        feas = "-" if r["feasible_fraction"] is None else f"{r['feasible_fraction']:.3f}"
        lines.append(f"  {r['station']:>7}  {pos:<22}  {r['poses']:>5}  {feas:>8}  "
                     f"{r['log_det_contribution']:>13.4f}")
    return lines
