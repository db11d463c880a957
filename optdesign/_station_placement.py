"""Where to put the tracker: K stations out of candidate spots, chosen jointly with the poses.

``solve --stations K --station-candidates spots.csv`` (and :func:`place_stations`): each set of
K spots is a measuring set-up, the robot file's tracker (its ``[[constraints.tracker]]``
settings: range, incidence, line of sight; or ``[measurement] tracker_position_m``) placed at
those spots; its value is the criterion of the plan :func:`optdesign.design` gives for it
(poses and each pose's station chosen inside). The sets are searched greedily (one spot
added at a time, the best) and then by exchange (a chosen spot against an unchosen one, while
one improves), every set's design computed once.

The spots file is CSV with a header ``x_m, y_m, z_m`` (metres, the measurement frame), one
spot per row.
"""

from __future__ import annotations

import copy
import itertools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .result import Result

__all__ = ["Placement", "place_stations", "read_spots", "model_with_stations", "MAX_SPOTS"]

#: Candidate spots at most: the exchange designs a plan per visited set of spots.
MAX_SPOTS = 30
#: Exchange rounds at most (each tries every swap of a chosen spot for an unchosen one).
MAX_ROUNDS = 10


@dataclass(frozen=True, eq=False)
class Placement:
    """The chosen tracker spots and the design made with them.

    Attributes
    ----------
    spots : tuple of int
        The chosen spots (0-based rows of the spots file), in station order.
    positions : ndarray (K, 3)
        Their positions, m.
    result : Result
        The design for the chosen set-up (its plan names each pose's station).
    model : KinematicModel
        The robot with its tracker at the chosen spots.
    values : dict
        The criterion's score (log det M for D, -A for A) of every set of spots designed.
    """

    spots: tuple[int, ...]
    positions: NDArray[np.float64]
    result: Result
    model: Any
    values: dict[tuple[int, ...], float] = field(default_factory=dict)

    @property
    def n_designs(self) -> int:
        """Sets of spots designed (of the C(L, K) possible)."""
        return len(self.values)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the chosen spots (1-based), positions, designs made."""
        return {"spots": [s + 1 for s in self.spots], "positions_m": self.positions.tolist(),
                "n_designs": self.n_designs, "score": self.values.get(tuple(sorted(self.spots)))}

    def lines(self) -> list[str]:
        """Text lines for the terminal."""
        out = [f"tracker stations placed: spots {', '.join(str(s + 1) for s in self.spots)} of the candidates "
               f"({self.n_designs} sets of spots designed)"]
        for k, (s, p) in enumerate(zip(self.spots, self.positions), start=1):
            out.append(f"  station {k}: spot {s + 1} at {', '.join(f'{v:.4g}' for v in p)} m")
        return out


def read_spots(path: str | Path) -> NDArray[np.float64]:
    """Candidate tracker spots (L, 3), m, from a CSV with header ``x_m, y_m, z_m``."""
    import csv

    from .limits import read_text_capped

    text = read_text_capped(path, "MAX_PLAN_FILE_BYTES", f"spots file {path}", "solve", InvalidInputError)
    rows = [r for r in csv.reader(line for line in text.splitlines() if line.strip() and
                                  not line.lstrip().startswith("#"))]
    if not rows or [h.strip() for h in rows[0]] != ["x_m", "y_m", "z_m"]:
        raise InvalidInputError(f"Spots file {path} must start with the header x_m,y_m,z_m.")
    try:
        spots = np.array([[float(v) for v in r] for r in rows[1:]], dtype=float)
    except ValueError:
        raise InvalidInputError(f"Spots file {path}: every spot must be 3 numbers (m).") from None
    if spots.ndim != 2 or spots.shape[0] == 0 or spots.shape[1] != 3 or not np.all(np.isfinite(spots)):
        raise InvalidInputError(f"Spots file {path} must hold rows of 3 finite numbers x_m, y_m, z_m.")
    return spots


def _config(robot: Any) -> tuple[dict[str, Any], Path]:
    from .io.examples import example_path

    p = Path(str(robot))
    if not p.is_file():
        ex = example_path(str(robot))
        if ex is None:
            raise InvalidInputError(f"Station placement needs a robot file or an example name; got {robot!r}.")
        p = ex
    try:
        return tomllib.loads(p.read_text()), p.parent
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise InvalidInputError(f"Robot file {p} cannot be read: {e}.") from None


def model_with_stations(robot: Any, positions: Any) -> Any:
    """The robot of file (or example) ``robot`` with its tracker at ``positions`` (K, 3), m."""
    from .io.robot_files import robot_from_dict

    cfg, folder = _config(robot)
    cfg = copy.deepcopy(cfg)
    pos = [list(map(float, p)) for p in np.asarray(positions, dtype=float).reshape(-1, 3)]
    meas = cfg.get("measurement", {})
    if meas.get("noise_model") != "tracker":
        raise InvalidInputError("Station placement needs [measurement] noise_model = \"tracker\".")
    trk = cfg.get("constraints", {}).get("tracker")
    if trk is not None:
        first = dict(trk[0] if isinstance(trk, list) else trk)
        cfg["constraints"]["tracker"] = [dict(first, position_m=p) for p in pos]
    else:
        meas["tracker_position_m"] = pos
    return robot_from_dict(cfg, folder, f"robot {robot} (tracker at {len(pos)} spot(s))")


def _score(res: Result, criterion: str) -> float:
    ev = res.evaluation
    if ev is None:
        return -np.inf
    return float(ev.log_det) if criterion == "D" else -float(ev.a_value)


# long: checks, the greedy growth and the exchange, each a few lines, in order
def place_stations(robot: Any, k: int, spots: Any, poses: int | None = None, method: str = "exchange",
                   criterion: str = "D", seed: int = 0, **options: Any) -> Placement:
    """Choose ``k`` tracker spots out of ``spots`` jointly with the poses.

    Parameters
    ----------
    robot : path or str
        A robot file (or example name) with ``noise_model = "tracker"``.
    k : int
        Stations to place, 1 <= k <= number of spots.
    spots : array (L, 3) or path
        Candidate positions, m (or a spots CSV, :func:`read_spots`); L <= :data:`MAX_SPOTS`.
    poses, method, criterion, seed, options
        As for :func:`optdesign.design` (``"D"`` or ``"A"``), for every set of spots.

    Returns
    -------
    Placement
    """
    from ._design import design

    S = read_spots(spots) if isinstance(spots, (str, Path)) else np.asarray(spots, dtype=float)
    if S.ndim != 2 or S.shape[1] != 3 or not np.all(np.isfinite(S)):
        raise InvalidInputError("The candidate spots must be an (L, 3) array of finite positions (m).")
    L = S.shape[0]
    if L > MAX_SPOTS:
        raise InvalidInputError(f"At most {MAX_SPOTS} candidate spots; got {L}.")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= L:
        raise InvalidInputError(f"--stations must be a whole number from 1 to the {L} candidate spots; got {k!r}.")
    if criterion not in ("D", "A"):
        raise InvalidInputError(f"Station placement compares D or A designs; got criterion {criterion!r}.")
    values: dict[tuple[int, ...], float] = {}
    runs: dict[tuple[int, ...], tuple[Any, Result]] = {}

    def value(sub: Any) -> float:
        key = tuple(sorted(int(s) for s in sub))
        if key not in values:
            model = model_with_stations(robot, S[list(key)])
            res = design(model, poses, method=method, criterion=criterion, seed=seed, **options)
            runs[key], values[key] = (model, res), _score(res, criterion)
        return values[key]

    chosen: list[int] = []
    for _ in range(int(k)):                                  # greedy: the best spot to add
        rest = [j for j in range(L) if j not in chosen]
        chosen.append(max(rest, key=lambda j: value(chosen + [j])))
    for _ in range(MAX_ROUNDS):                              # exchange: a chosen for an unchosen
        cur = value(chosen)
        swaps = [(i, j) for i, j in itertools.product(range(len(chosen)), range(L)) if j not in chosen]
        best = max(swaps, key=lambda ij: value(chosen[:ij[0]] + [ij[1]] + chosen[ij[0] + 1:]), default=None)
        if best is None:
            break
        trial = chosen[:best[0]] + [best[1]] + chosen[best[0] + 1:]
        if not value(trial) > cur + 1e-9 * max(1.0, abs(cur)):
            break
        chosen = trial
    key = tuple(sorted(chosen))
    model, res = runs[key]
    return Placement(key, S[list(key)].copy(), res, model, dict(values))
