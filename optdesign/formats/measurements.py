"""Measurement files: the poses a plan gave and what the measuring device saw at each.

CSV layout: optional ``# key: value`` metadata lines (``robot``, ``source``), a header, one row
per measured point. The joint columns are those of a plan CSV (the robot's joint names or
``q1..qn``, radians, or all of them ending in ``_deg``, degrees); the measured columns are

``x_m, y_m, z_m``
    The measured position of a marker (or of the tool frame), metres, in the device's frame;
    ``x_m, y_m`` for a planar chain (its plane's coordinates).
``marker``
    Which marker a row measures, 1..k (a robot with several markers; default 1). Rows with the
    same joint values are one pose; a marker not seen at a pose simply has no row.
``rx_rad, ry_rad, rz_rad``
    Pose measurement: the tool frame's orientation in the device's frame as a rotation vector.

A measurement file is also a plan (:func:`plan_rows`): its joint columns, one row per pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError

__all__ = ["MEASURED_COLUMNS", "POSITION_COLUMNS", "ROTATION_COLUMNS", "MeasurementTable",
           "parse_measurements", "plan_rows", "as_table", "measurements_csv"]

POSITION_COLUMNS = ("x_m", "y_m", "z_m")
ROTATION_COLUMNS = ("rx_rad", "ry_rad", "rz_rad")
#: Every column of a measurement file that is not a joint.
MEASURED_COLUMNS = ("marker",) + POSITION_COLUMNS + ROTATION_COLUMNS


@dataclass(frozen=True)
class MeasurementTable:
    """The rows of a measurement file, grouped by pose (SI units).

    Attributes
    ----------
    q : ndarray (m, n)
        The distinct poses, in the order they first appear, radians (m for prismatic joints).
    y : ndarray (m, r)
        The measured rows of each pose in the model's order (``x1, y1, z1, x2, ...`` for
        markers, ``x, y, z, rx, ry, rz`` for a pose); NaN where a marker was not measured.
    row_pose : ndarray (N,)
        The pose (0-based) of every data row of the file.
    source : str
        The file (or ``"arrays"``).
    """

    q: NDArray[np.float64]
    y: NDArray[np.float64]
    row_pose: NDArray[np.int64]
    source: str


def _joint_columns(header: list[str], joint_names: Sequence[str], where: str) -> tuple[list[int], bool]:
    """Indices of the n joint columns in the model's joint order, and whether they are degrees."""
    names = [h for h in header if h not in MEASURED_COLUMNS]
    deg = bool(names) and all(h.endswith("_deg") for h in names)
    if not deg and any(h.endswith("_deg") for h in names):
        raise InvalidInputError(f"Measurement file {where} mixes degree (_deg) and radian joint columns.")
    bare = [h[:-4] if deg else h for h in names]
    n = len(joint_names)
    for choice in (list(joint_names), [f"q{i + 1}" for i in range(n)]):
        if set(bare) == set(choice) and len(bare) == n:
            idx = [header.index(names[bare.index(j)]) for j in choice]
            return idx, deg
    unknown = [h for h, b in zip(names, bare) if b not in joint_names and b not in
               {f"q{i + 1}" for i in range(n)}]
    if unknown:
        raise InvalidInputError(
            f"Measurement file {where}: unknown column(s) {', '.join(unknown)}; expected the joints "
            f"{', '.join(joint_names)} (or q1..q{n}, radians or _deg) and {', '.join(MEASURED_COLUMNS)}.")
    missing = [j for j in joint_names if j not in bare] if set(bare) <= set(joint_names) else \
        [f"q{i + 1}" for i in range(n) if f"q{i + 1}" not in bare]
    raise InvalidInputError(f"Measurement file {where}: missing joint column(s) {', '.join(missing)} "
                            f"(the robot has {n} joints).")


def _numbers(rows: list[list[str]], ncol: int, where: str) -> NDArray[np.float64]:
    data = np.empty((len(rows), ncol))
    for i, r in enumerate(rows):
        if len(r) != ncol:
            raise InvalidInputError(f"Measurement file {where}, data row {i + 1}: {len(r)} values for "
                                    f"{ncol} columns.")
        try:
            data[i] = [float(v) for v in r]
        except ValueError:
            raise InvalidInputError(f"Measurement file {where}, data row {i + 1}: not a number in "
                                    f"{r}.") from None
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        raise InvalidInputError(f"Measurement file {where}, data row {bad[0][0] + 1}: a non-finite "
                                "value (NaN or inf); remove the row or give a number.")
    return data


# long: the column checks and the grouping of rows into poses read best in one place
def parse_measurements(header: list[str], rows: list[list[str]], joint_names: Sequence[str],
                       kind: str, n_markers: int, where: str) -> MeasurementTable:
    """A :class:`MeasurementTable` from the header and data rows of a measurement CSV.

    Parameters
    ----------
    header, rows : list
        The CSV's header and data rows (strings).
    joint_names : sequence of str
        The robot's joint names (the order of ``q``).
    kind : {"position", "pose", "planar"}
        What the robot's measurement is (``planar``: the (x, y) of a planar chain's end).
    n_markers : int
        Markers of a position measurement (1 for a pose).
    where : str
        The file, for messages.

    Raises
    ------
    InvalidInputError
        Unknown or missing columns, non-numbers, non-finite values, a bad marker index, a marker
        measured twice at one pose (one line naming the row).
    """
    header = [h.strip() for h in header]
    if len(set(header)) != len(header):
        raise InvalidInputError(f"Measurement file {where}: a column name appears twice in {header}.")
    has_rot = [c in header for c in ROTATION_COLUMNS]
    if kind == "pose" and not all(has_rot):
        raise InvalidInputError(f"Measurement file {where}: the robot measures the tool pose; add the "
                                f"columns {', '.join(ROTATION_COLUMNS)} (a rotation vector, radians).")
    if kind != "pose" and any(has_rot):
        raise InvalidInputError(f"Measurement file {where}: {', '.join(ROTATION_COLUMNS)} are for a pose "
                                "measurement; this robot measures marker positions.")
    if kind == "pose" and "marker" in header:
        raise InvalidInputError(f"Measurement file {where}: a pose measurement has no 'marker' column.")
    if not rows:
        raise InvalidInputError(f"Measurement file {where} has no data rows.")
    jidx, deg = _joint_columns(header, joint_names, where)
    pos = POSITION_COLUMNS[:2] if kind == "planar" else POSITION_COLUMNS
    if kind == "planar" and "z_m" in header:
        raise InvalidInputError(f"Measurement file {where}: a planar chain measures x_m, y_m in its plane; "
                                "it has no z_m column.")
    missing = [c for c in pos if c not in header]
    if missing:
        raise InvalidInputError(f"Measurement file {where}: missing measured column(s) {', '.join(missing)} "
                                "(the measured position, metres).")
    data = _numbers(rows, len(header), where)
    q_rows = data[:, jidx]
    if deg:
        q_rows = np.radians(q_rows)
    if "marker" in header:
        mk = data[:, header.index("marker")]
        bad = np.flatnonzero((mk != np.round(mk)) | (mk < 1) | (mk > n_markers))
        if bad.size:
            raise InvalidInputError(f"Measurement file {where}, data row {bad[0] + 1}: marker "
                                    f"{mk[bad[0]]:g} is not one of 1..{n_markers}.")
        marker = mk.astype(int) - 1
    elif n_markers > 1:
        raise InvalidInputError(f"Measurement file {where}: the robot has {n_markers} markers; add a "
                                "'marker' column (1..k) saying which one each row measures.")
    else:
        marker = np.zeros(len(rows), dtype=int)
    _, first, inverse = np.unique(q_rows, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)                  # poses in the order they first appear
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    row_pose = rank[np.asarray(inverse).reshape(-1)]
    m = order.size
    cols = list(pos) + (list(ROTATION_COLUMNS) if kind == "pose" else [])
    vals = data[:, [header.index(c) for c in cols]]
    d = len(pos)
    width = d * n_markers if kind != "pose" else 6
    y = np.full((m, width), np.nan)
    seen = np.zeros((m, max(n_markers, 1)), dtype=bool)
    for i, (k, j) in enumerate(zip(row_pose, marker)):
        if seen[k, j]:
            raise InvalidInputError(f"Measurement file {where}, data row {i + 1}: marker {j + 1} is "
                                    f"measured twice at pose {k + 1} (rows with equal joint values are one pose).")
        seen[k, j] = True
        if kind == "pose":
            y[k] = vals[i]
        else:
            y[k, d * j:d * j + d] = vals[i]
    return MeasurementTable(q=q_rows[np.sort(first)], y=y, row_pose=row_pose.astype(np.int64),
                            source=where)


def plan_rows(header: list[str], rows: list[list[str]]) -> tuple[list[str], list[list[str]]]:
    """The joint columns of a measurement file as plan rows: one row per distinct pose.

    A file without measured columns is returned as it is (a plain plan).
    """
    keep = [i for i, h in enumerate(header) if h.strip() not in MEASURED_COLUMNS]
    if len(keep) == len(header):
        return header, rows
    seen: set[tuple[str, ...]] = set()
    out: list[list[str]] = []
    for r in rows:
        if len(r) != len(header):
            out.append(r)  # the plan reader names the row and its column count
            continue
        key = tuple(r[i].strip() for i in keep)
        if key not in seen:
            seen.add(key)
            out.append(list(key))
    return [header[i] for i in keep], out


def as_table(q: Any, y: Any, n_joints: int, width: int) -> MeasurementTable:
    """A :class:`MeasurementTable` from arrays ``q`` (m, n) and ``y`` (m, r); NaN marks an unseen marker."""
    try:
        qa = np.array(q, dtype=float)
        ya = np.array(y, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("identify: measurements (q, y) must be arrays of numbers.") from None
    if qa.ndim != 2 or qa.shape[1] != n_joints or ya.shape != (qa.shape[0], width):
        raise InvalidInputError(f"identify: measurements (q, y) must be arrays ({'m'}, {n_joints}) and "
                                f"(m, {width}); got {qa.shape} and {ya.shape}.")
    if not np.all(np.isfinite(qa)):
        raise InvalidInputError("identify: the poses q hold non-finite values.")
    if np.any(np.isinf(ya)):
        raise InvalidInputError("identify: the measurements y hold infinite values.")
    return MeasurementTable(q=qa, y=ya, row_pose=np.arange(qa.shape[0]), source="arrays")


def measurements_csv(joint_names: Sequence[str], q: Any, y: Any, kind: str = "position",
                     robot: str = "", source: str = "") -> str:
    """CSV text of measurements (the layout :func:`parse_measurements` reads; full precision).

    ``y`` is (m, r) in the model's row order; NaN rows of a marker are left out.
    """
    import csv
    import io

    qa, ya = np.asarray(q, dtype=float), np.asarray(y, dtype=float)
    buf = io.StringIO()
    if robot:
        buf.write(f"# robot: {robot}\n")
    if source:
        buf.write(f"# source: {source}\n")
    w = csv.writer(buf, lineterminator="\n")
    d = 2 if kind == "planar" else 3
    k = 1 if kind == "pose" else ya.shape[1] // d
    cols = list(POSITION_COLUMNS[:d]) + (list(ROTATION_COLUMNS) if kind == "pose" else [])
    w.writerow(list(joint_names) + (["marker"] if k > 1 else []) + cols)
    for qi, yi in zip(qa, ya):
        blocks = [yi] if kind == "pose" else [yi[d * j:d * j + d] for j in range(k)]
        for j, b in enumerate(blocks):
            if np.all(np.isfinite(b)):
                w.writerow([repr(float(v)) for v in qi] + ([str(j + 1)] if k > 1 else [])
                           + [repr(float(v)) for v in b])
    return buf.getvalue()
