"""The work limits: the one place that says how large an input optdesign accepts.

Every size a user gives (a file, a count, a range) is checked against a limit
here *before* any work starts, so that no input can make the program run out
of memory or run for hours without saying so first. A limit that is hit
raises a one-line :class:`~optdesign.errors.InvalidInputError` (through
:func:`check_limit` or :func:`read_text_capped`) saying what was too large,
how large it was and what the limit is, and naming the constant here.

Each limit sits far above what a calibration needs (tens to a few hundred
poses, thousands of candidates, robots of up to a dozen joints), and far
below what would exhaust a workstation (the measurements behind each value are
in its docstring). They are module constants: a user who really needs more can
raise one (``optdesign.limits.MAX_POSES = ...``) and take the cost knowingly.
The functions look the value up by name at call time, so such a change holds
everywhere.

This module imports nothing heavy (the standard library only).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from .errors import InvalidInputError

__all__ = ["MAX_ROBOT_FILE_BYTES", "MAX_JOINTS", "MAX_POSES", "MAX_SWEEP_COUNTS", "MAX_CANDIDATES",
           "MAX_IDENTIFIABLE_POSES", "MAX_PLOT_GRID", "MAX_PLOT_SAMPLES", "MAX_SIMULATE_RUNS",
           "MAX_SIMULATE_WORKSPACE", "MAX_JOBS", "MAX_ORDER_POSES", "MAX_PLAN_ROWS", "MAX_PLAN_FILE_BYTES", "MAX_LENGTH_M", "MIN_NOISE_STD_M", "MIN_PRIOR_STD", "MAX_PRIOR_STD",
           "MIN_AXIS_SPEED", "LIMITS", "check_limit", "check_range",
           "read_text_capped"]

MAX_ROBOT_FILE_BYTES: int = 16 * 2**20
"""Largest robot file (TOML or URDF) read, bytes: 16 MiB.

The largest real robot description checked (PR2's URDF of example-robot-data,
a whole mobile manipulator with every collision primitive) is below 1 MiB;
meshes live in separate files that are never read. Without a cap,
``urdf = "/dev/zero"`` read 1.6 GB before failing.
"""

MAX_JOINTS: int = 24
"""Most joints (links) of a robot model: 24.

Serial arms have up to 7 joints, planar research chains a dozen (the
pattern search stops at 12). Beyond the patterns, the NLP designer's problem
grows with the joint count times the parameter count: measured with
``design(method="auto")`` on planar chains, 24 links peak at 0.42 GB of
resident memory (230 s), 36 links passed 0.62 GB and were still solving
after 7 minutes, and the 60-link chain went past 4.6 GB. 24 keeps every
designer well under 2 GB and its time in minutes.
"""

MAX_POSES: int = 10_000
"""Most poses of a designed plan: 10,000.

A calibration measures every pose; practice uses tens to a few hundred. The
pattern search's reachability table and the designers' problems grow with
the count: ``--poses 1000000000`` hung in the reachability loop.
"""

MAX_SWEEP_COUNTS: int = 200
"""Most pose counts of one ``--poses A..B`` sweep: 200.

Each count is one full design; 200 designs are already hours for a spatial
arm. ``--poses 6..1000000000`` built a list of 10^9 counts (3 GB) before the
first solve.
"""

MAX_CANDIDATES: int = 200_000
"""Most candidate poses of the candidate-based designers: 200,000.

Each candidate holds its pose and its Jacobian block (about 1 kB for a
6-joint spatial arm), so 200,000 candidates take about 200 MB; the exchange
and relaxation solvers' work grows with the count too. ``n_candidates = 1e9``
allocated 3 GB.
"""

MAX_IDENTIFIABLE_POSES: int = 100_000
"""Most random poses of the identifiability (rank) test of a robot file: 100,000.

The rank of the stacked Jacobian settles with a few hundred poses (the
default is 200); the stacked matrix of 100,000 poses of a 6-joint arm is
about 100 MB. ``identifiable_poses = 100000000`` took 3 GB.
"""

MAX_PLOT_GRID: int = 1000
"""Most cells per axis of an accuracy map: 1000.

A picture written at the default size shows fewer than 500 distinct cells per
axis; the map holds grid^2 values. ``plot --grid 100000`` asked for 74.5 GiB.
"""

MAX_PLOT_SAMPLES: int = 10_000_000
"""Most poses sampled for an accuracy map: 10 million.

Sampled in chunks, so memory stays bounded, but the time grows with the
count (about a minute per 10 million poses of a 6-joint arm); the default is
200,000.
"""

MAX_SIMULATE_RUNS: int = 100_000
"""Most Monte-Carlo calibrations of one ``simulate``: 100,000.

The standard error of an empirical std ratio is ``1/sqrt(2(N-1))``: 0.2 % at
100,000 runs, far below any use; each run is a nonlinear least-squares solve
(milliseconds to a second), so more runs only cost hours.
"""

MAX_SIMULATE_WORKSPACE: int = 1_000_000
"""Most workspace poses on which ``simulate`` measures the position error: 1 million.

Every run measures the robot at each of them; the default is 2000.
"""

MAX_JOBS: int = 64
"""Most worker processes of one ``simulate``: 64.

Each worker is a Python process with numpy and optdesign loaded (about 60 MB resident), so 64
take about 4 GB; workers beyond the cores only share them. ``--jobs 100000`` with
``--runs 100000`` started one process per 50-run chunk (2,000) before the first result.
"""

MAX_ORDER_POSES: int = 2000
"""Most poses of a plan put in order (``optdesign order``, ``order_plan``): 2,000.

The order works on the full matrix of move times between the poses (the moves a cell makes
unsafe are found on it), which grows with the square of the count, and LKH's search faster
still: a UR5 plan of 2,000 poses takes 12 s and 0.5 GB, 1,000 poses 2.7 s; 20,000 poses
reached 23 GB before this limit. A measuring run has tens to a few hundred poses.
"""

MAX_PLAN_ROWS: int = 100_000
"""Most rows (poses) of a plan read from a file or given to ``evaluate``: 100,000.

Ten times :data:`MAX_POSES`, so any designed plan can be read back and two
plans merged; a 10^6-row YAML plan took over 60 s to parse.
"""

MAX_PLAN_FILE_BYTES: int = 64 * 2**20
"""Largest plan file read, bytes: 64 MiB.

A plan of :data:`MAX_PLAN_ROWS` poses of a 7-joint arm at full double
precision is about 20 MB as CSV, more as YAML.
"""

# -- scale limits: numbers no robot has, which overflow the information matrix -----------------
MAX_LENGTH_M: float = 1e6
"""Largest length (link length, offset, marker position) of a robot model, metres: 1000 km.

No robot comes near; the information matrix sums squares of lengths over noise
stds, so 1e308 m links overflowed it (a LinAlgError traceback) instead of
failing in one line.
"""

MIN_NOISE_STD_M: float = 1e-15
"""Smallest measurement noise std, metres: a femtometre.

Far below any instrument (laser trackers resolve micrometres); the weights
are ``1/std``, so 1e-320 m overflowed them.
"""

MIN_PRIOR_STD: float = 1e-15
"""Smallest prior std of a parameter (m or rad): 1e-15, as :data:`MIN_NOISE_STD_M`.

The prior's information is ``1/std^2``: a std of 1e-300 squared to zero and the
covariance could not be inverted (a LinAlgError traceback). A parameter known to a
femtometre is known; leave it out of the model instead.
"""

MAX_PRIOR_STD: float = 1e6
"""Largest prior std of a parameter (m or rad): 1e6, as :data:`MAX_LENGTH_M`.

An unknown parameter is one without a prior; 1e300 squared overflows the covariance.
"""

MIN_AXIS_SPEED: float = 1e-6
"""Smallest axis speed (rad/s or m/s; and acceleration, per s^2) of a measuring run: 1e-6.

A radian takes 12 days at this speed; 1e-308 deg/s overflowed every move time to inf,
which the ordering then reported as a collision.
"""

#: Limit name -> a short phrase for the message (what the count measures).
LIMITS: dict[str, str] = {
    "MAX_ROBOT_FILE_BYTES": "bytes",
    "MAX_JOINTS": "joints",
    "MAX_POSES": "poses",
    "MAX_SWEEP_COUNTS": "pose counts in one sweep",
    "MAX_CANDIDATES": "candidate poses",
    "MAX_IDENTIFIABLE_POSES": "poses of the identifiability test",
    "MAX_PLOT_GRID": "cells per axis",
    "MAX_PLOT_SAMPLES": "sampled poses",
    "MAX_SIMULATE_RUNS": "runs",
    "MAX_SIMULATE_WORKSPACE": "workspace poses",
    "MAX_JOBS": "worker processes",
    "MAX_ORDER_POSES": "poses to order",
    "MAX_PLAN_ROWS": "rows",
    "MAX_PLAN_FILE_BYTES": "bytes",
}


def _limit(limit_name: str) -> int:
    if limit_name not in LIMITS:
        # A caller's typo is a bug in optdesign, not bad input.
        raise KeyError(f"unknown work limit {limit_name!r}; one of {', '.join(LIMITS)}")
    return int(getattr(sys.modules[__name__], limit_name))


def check_limit(value: Any, limit_name: str, what: str, where: str,
                error: type[InvalidInputError] = InvalidInputError) -> Any:
    """Return ``value``, or raise when it is over the named limit.

    Parameters
    ----------
    value : int or float
        The size asked for (a count, a length, a number of bytes).
    limit_name : str
        Name of a constant of this module, e.g. ``"MAX_POSES"``.
    what : str
        What ``value`` counts, as the user gave it, e.g. ``"the 'poses' parameter"``
        or ``"--grid"``.
    where : str
        The function, command or file it came from, e.g. ``"design"``.
    error : type
        The error raised (an :class:`InvalidInputError` subclass, e.g. ``PlanError``).

    Returns
    -------
    The unchanged ``value``.

    Raises
    ------
    InvalidInputError
        ``value > limit``, in one line: where, what, the value, the limit and its name.
    """
    limit = _limit(limit_name)
    try:
        over = value > limit
    except TypeError:
        return value  # not a number: the caller's own type check says so
    if over:
        shown = f"{value:,}" if isinstance(value, int) else f"{value:g}"
        raise error(f"{where}: {what} is {shown}, over the limit of {limit:,} "
                    f"{LIMITS[limit_name]} (optdesign.limits.{limit_name}).")
    return value


def check_range(values: Any, what: str, where: str, *, low: str | None = None, high: str | None = None,
                magnitude: bool = False, error: type[InvalidInputError] = InvalidInputError) -> Any:
    """Return ``values``, or raise when one is below the limit named ``low`` or above ``high``.

    For the scale limits (floats: :data:`MAX_LENGTH_M`, :data:`MIN_PRIOR_STD`, ...), which keep
    the numbers of a problem inside what float64 can square and invert. ``magnitude``
    compares absolute values (coordinates, offsets). The values must already be finite.

    Raises
    ------
    InvalidInputError
        In one line: where, what, the first value out of range, the limit and its name.
    """
    import numpy as np

    arr = np.abs(np.asarray(values, dtype=float)) if magnitude else np.asarray(values, dtype=float)
    mod = sys.modules[__name__]
    for name, bad, side in ((low, lambda a, v: a < v, "below"), (high, lambda a, v: a > v, "above")):
        if name is None:
            continue
        limit = float(getattr(mod, name))
        out = bad(arr, limit)
        if np.any(out):
            v = float(np.asarray(values, dtype=float).reshape(-1)[np.flatnonzero(np.ravel(out))[0]])
            raise error(f"{where}: {what} is {v:g}, {side} the limit of {limit:g} "
                        f"(optdesign.limits.{name}).")
    return values


def read_text_capped(path: str | os.PathLike[str], limit_name: str, what: str, where: str,
                     error: type[InvalidInputError] = InvalidInputError) -> str:
    """The text of ``path``, read with a size cap (never more than the limit + 1 bytes).

    Works for files whose size the file system does not tell (devices, pipes,
    ``/dev/zero``): the cap holds on the bytes actually read.

    Parameters
    ----------
    path : str or PathLike
    limit_name : str
        A byte limit of this module (``"MAX_ROBOT_FILE_BYTES"``, ``"MAX_PLAN_FILE_BYTES"``).
    what, where : str
        As :func:`check_limit` (``what`` e.g. ``"robot file 'x.urdf'"``).
    error : type
        The :class:`InvalidInputError` subclass raised (e.g. ``RobotFileError``, ``PlanError``).

    Returns
    -------
    str
        The file's text (UTF-8).

    Raises
    ------
    InvalidInputError
        The file is larger than the limit, is not UTF-8 text, or cannot be read.
    """
    limit = _limit(limit_name)
    p = Path(path)
    try:
        with p.open("rb") as f:
            data = f.read(limit + 1)
    except OSError as e:
        raise error(f"{where}: cannot read {what}: {e.strerror or e}.") from None
    if len(data) > limit:
        raise error(f"{where}: {what} is larger than the limit of {limit:,} bytes "
                                f"(optdesign.limits.{limit_name}).")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{where}: {what} is not a text file (not UTF-8 at byte {e.start}).") from None
