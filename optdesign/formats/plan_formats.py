"""Plan files: the formats calibration tools read (CSV, JSON, FIGAROH YAML), each a reader and a writer.

:data:`FORMATS` maps a format name to its file suffixes, its writer (plan -> text) and its
reader (text -> plan). Nothing here imports :mod:`optdesign.plan`: writers read a plan's
``q``, ``joint_names``, ``robot`` and ``source``; readers build the plan with the class
they are given (``make``), so the Plan value type can delegate its ``to_csv`` and
``from_csv`` here without an import cycle.

CSV layout: optional ``# key: value`` metadata lines (``robot``, ``source``), then a
header of joint names, then one row per pose, radians. A last ``station`` column (whole
numbers from 1) names the tracker station measuring each pose, for robots with several
stations; a plan without it is measured from each pose's nearest station. A header whose names all end in
``_deg`` means degrees (written with ``degrees=True``, rounded to 1e-9 deg so that
-pi/2 + 1e-13 is written -90.0, not -90.00000000000593). A measurement file
(:mod:`optdesign.formats.measurements`) reads as the plan of its measured poses.

JSON: ``{"robot", "source", "joint_names", "q"}`` (radians), or ``q_deg`` instead of ``q``.

The YAML format is FIGAROH's calibration configurations (:mod:`optdesign.io.plan_yaml`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from .. import limits
from ..errors import InvalidInputError, PlanError
from .files import atomic_write, check_output_path
from .measurements import plan_rows
from .plan_yaml import NO_YAML_DEGREES, YAML_CONFIGS_KEY, YAML_NAMES_KEY, read_yaml, write_yaml

__all__ = ["FORMATS", "Format", "format_for", "check_plan_output", "plan_text", "write_plan", "read_plan",
           "read_plan_text", "plan_to_dict", "plan_from_dict", "write_csv", "read_csv", "write_json",
           "read_json", "write_yaml", "read_yaml", "build", "sidecar_path", "sidecar_text", "YAML_NAMES_KEY", "YAML_CONFIGS_KEY", "DEGREE_DECIMALS"]


class PlanLike(Protocol):
    """What a writer reads of a plan (:class:`optdesign.plan.Plan` has it)."""

    q: NDArray[np.float64]
    joint_names: tuple[str, ...]
    robot: str
    source: str


P = TypeVar("P")
#: Builds a plan: ``make(q, joint_names, robot=..., source=...)``, e.g. the Plan class.
Make = Callable[..., P]

#: Decimals of the degree values written (1e-9 deg = 1.7e-11 rad, far below any joint's
#: precision; radians are written in full).
DEGREE_DECIMALS = 9



def _degrees(q: NDArray[np.float64]) -> NDArray[np.float64]:
    # + 0.0 turns -0.0 into 0.0
    return np.round(np.degrees(q), DEGREE_DECIMALS) + 0.0


def read_plan_text(path: str | Path) -> str:
    """The text of a plan file; :class:`PlanError` (one line) when it cannot be read as text."""
    from ..limits import read_text_capped

    # Capped at optdesign.limits.MAX_PLAN_FILE_BYTES before any parsing.
    return read_text_capped(path, "MAX_PLAN_FILE_BYTES", f"plan file {path}", "load_plan", PlanError)


#: The plan column naming each pose's tracker station (from 1).
STATION_COLUMN = "station"


def build(make: Make[P], q: Any, names: Any, where: str, meta: dict[str, str], stations: Any = None) -> P:
    try:
        if stations is None:  # a user's make (a Plan-like class) need not know stations
            return make(q, names, robot=meta.get("robot", ""), source=meta.get("source", where))
        return make(q, names, robot=meta.get("robot", ""), source=meta.get("source", where),
                    stations=stations)
    except PlanError as e:
        raise PlanError(f"Plan file {where}: {e}") from None


# -- CSV ---------------------------------------------------------------------------------------------
def write_csv(plan: PlanLike, degrees: bool = False, plain: bool = False) -> str:
    """The plan as CSV text (radians, or degrees with ``_deg`` column names).

    ``plain``: the header and the rows only, without the ``# robot:`` / ``# source:`` lines
    (which Python's csv module and some spreadsheets read as data); :func:`sidecar_text`
    holds them instead.
    """
    buf = io.StringIO()
    if plan.robot and not plain:
        buf.write(f"# robot: {plan.robot}\n")
    if plan.source and not plain:
        buf.write(f"# source: {plan.source}\n")
    w = csv.writer(buf, lineterminator="\n")
    st = getattr(plan, "stations", None)
    head = [f"{n}_deg" for n in plan.joint_names] if degrees else list(plan.joint_names)
    w.writerow(head + ([STATION_COLUMN] if st is not None else []))
    vals = _degrees(plan.q) if degrees else plan.q
    for k, row in enumerate(vals):
        w.writerow([repr(float(v)) for v in row] + ([str(int(st[k]) + 1)] if st is not None else []))
    return buf.getvalue()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_DATA_LINE = re.compile(r"^[ \t]*[^#\s]", re.M)


def _csv_rows(text: str, where: str) -> tuple[dict[str, str], list[list[str]]]:
    """The ``# key: value`` metadata and the rows (header first) of CSV text."""
    text = text.removeprefix("\ufeff")  # the byte-order mark spreadsheet programs put first
    if text.count("\n") > limits.MAX_PLAN_ROWS + 1:
        # Refused before the split: 5 million short rows took 27 CPU s and 2.8 GB in it.
        rows = sum(1 for _ in _DATA_LINE.finditer(text)) - 1  # lines neither blank nor '#'
        limits.check_limit(rows, "MAX_PLAN_ROWS", "the number of poses", f"Plan file {where}", PlanError)
    meta: dict[str, str] = {}
    lines = []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            key, _, val = s[1:].partition(":")
            meta[key.strip()] = val.strip()
        else:
            lines.append(s)
    if not lines:
        raise PlanError(f"Plan file {where} has no header line of joint names.")
    # Spreadsheets in many locales separate with ';' (the comma being the decimal mark there).
    delimiter = ";" if ";" in lines[0] and "," not in lines[0] else ","
    return meta, list(csv.reader(lines, delimiter=delimiter))


def read_csv(text: str, where: str, make: Make[P]) -> P:
    """A plan from CSV text (written by :func:`write_csv`, or any CSV with a joint-name header)."""
    meta, rows = _csv_rows(text, where)
    header = [h.strip() for h in rows[0]]
    if all(_is_number(h) for h in header):
        raise PlanError(f"Plan file {where} must start with a header of joint names; "
                        f"its first line is numbers.")
    body = rows[1:]
    stations = None
    if STATION_COLUMN in header:
        header, body, stations = _station_column(header, body, where)
    # A measurement file is a plan too: its joint columns, one row per measured pose.
    header, body = plan_rows(header, body)
    data = []
    for i, r in enumerate(body, start=2):
        if len(r) != len(header):
            raise PlanError(f"Plan file {where}, data row {i - 1}: {len(r)} values for "
                            f"{len(header)} columns.")
        try:
            data.append([float(v) for v in r])
        except ValueError:
            raise PlanError(f"Plan file {where}, data row {i - 1}: not a number in {r}.") from None
    if not data:
        raise PlanError(f"Plan file {where} has no poses.")
    q = np.array(data)
    if all(h.endswith("_deg") for h in header):
        header = [h[:-4] for h in header]
        q = np.radians(q)
    elif any(h.endswith("_deg") for h in header):
        raise PlanError(f"Plan file {where} mixes degree (_deg) and radian columns.")
    return build(make, q, tuple(header), where, meta, stations)


def _station_column(header: list[str], body: list[list[str]], where: str
                    ) -> tuple[list[str], list[list[str]], list[int]]:
    """The header and rows without the ``station`` column, and the stations (0-based)."""
    c = header.index(STATION_COLUMN)
    stations = []
    for i, r in enumerate(body, start=1):
        if len(r) != len(header):
            raise PlanError(f"Plan file {where}, data row {i}: {len(r)} values for {len(header)} columns.")
        v = r[c].strip()
        if not v.isdigit() or int(v) < 1:
            raise PlanError(f"Plan file {where}, data row {i}: station {v!r} must be a whole number from 1.")
        stations.append(int(v) - 1)
    keep = [i for i in range(len(header)) if i != c]
    return [header[i] for i in keep], [[r[i] for i in keep] for r in body], stations


# -- JSON --------------------------------------------------------------------------------------------
def plan_to_dict(plan: PlanLike, degrees: bool = False) -> dict[str, Any]:
    """A JSON-ready dict: ``robot``, ``source``, ``joint_names``, ``q`` (radians) or ``q_deg``."""
    d: dict[str, Any] = {"robot": plan.robot, "source": plan.source, "joint_names": list(plan.joint_names)}
    if degrees:
        d["q_deg"] = _degrees(plan.q).tolist()
    else:
        d["q"] = np.asarray(plan.q).tolist()
    st = getattr(plan, "stations", None)
    if st is not None:
        d[STATION_COLUMN] = [int(v) + 1 for v in st]
    return d


def plan_from_dict(d: dict[str, Any], where: str, make: Make[P]) -> P:
    """A plan from a dict with ``q`` (radians) or ``q_deg``."""
    if "q" in d:
        q = d["q"]
    elif "q_deg" in d:
        try:
            q = np.radians(np.array(d["q_deg"], dtype=float))
        except (TypeError, ValueError):
            raise PlanError(f"{where}: 'q_deg' must be a list of lists of numbers.") from None
    else:
        raise PlanError(f"{where}: a JSON plan needs a 'q' key (radians) or 'q_deg'.")
    kw: dict[str, Any] = {}
    if d.get(STATION_COLUMN) is not None:
        st = d[STATION_COLUMN]
        if not isinstance(st, list) or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1
                                               for v in st):
            raise PlanError(f"{where}: '{STATION_COLUMN}' must be a list of whole numbers from 1.")
        kw["stations"] = [v - 1 for v in st]
    try:
        return make(q, d.get("joint_names", ()), robot=str(d.get("robot", "")),
                    source=str(d.get("source", where)), **kw)
    except PlanError as e:
        raise PlanError(f"{where}: {e}") from None


def write_json(plan: PlanLike, degrees: bool = False) -> str:
    """The plan as JSON text (ends with a newline)."""
    return json.dumps(plan_to_dict(plan, degrees), indent=2) + "\n"


def read_json(text: str, where: str, make: Make[P]) -> P:
    """A plan from JSON text (also accepts ``optdesign solve --json`` output)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanError(f"Plan file {where} is not valid JSON: {e.msg} (line {e.lineno}).") from None
    if not isinstance(d, dict):
        raise PlanError(f"Plan file {where} must hold a JSON object.")
    return plan_from_dict(d, where, make)


# -- the registry and the checked writer -----------------------------------------------------------
@dataclass(frozen=True)
class Format:
    """One plan format: the suffixes that select it, its writer and its reader."""

    suffixes: tuple[str, ...]
    write: Callable[..., str]   # (plan, degrees=False) -> text
    read: Callable[..., Any]    # (text, where, make) -> plan


#: Plan formats by name.
FORMATS: dict[str, Format] = {
    "csv": Format((".csv",), write_csv, read_csv),
    "json": Format((".json",), write_json, read_json),
    "yaml": Format((".yaml", ".yml"), write_yaml, read_yaml),
}


def format_for(path: str | Path, fmt: str | None = None, default: str | None = None) -> str:
    """The plan format of ``path``: ``fmt`` when given, else from the file suffix.

    Parameters
    ----------
    path : str or Path
    fmt : {"csv", "json", "yaml"}, optional
        Explicit format; overrides the suffix.
    default : str, optional
        The format of a suffix that names none (else that is an error).

    Raises
    ------
    InvalidInputError
        Unknown ``fmt``, or no ``fmt`` and a suffix that names no format (and no default).
    """
    if fmt is not None:
        f = str(fmt).lower()
        if f == "yml":
            f = "yaml"
        if f not in FORMATS:
            raise InvalidInputError(f"unknown plan format {fmt!r}; choose one of {', '.join(FORMATS)}.")
        return f
    suffix = Path(str(path)).suffix.lower()
    for f, spec in FORMATS.items():
        if suffix in spec.suffixes:
            return f
    if default is not None:
        return default
    raise InvalidInputError(f"cannot tell the plan format of {path} from its suffix {suffix or '(none)'}; "
                            f"use .csv, .json or .yaml (or give the format).")


def check_plan_output(path: str | Path, fmt: str | None = None, degrees: bool = False) -> str:
    """Check, before any long computation, that a plan can be written to ``path``; return the format.

    Raises InvalidInputError for an unknown format, degrees with YAML, or a path that
    cannot be written.
    """
    f = format_for(path, fmt)
    if degrees and f == "yaml":
        raise InvalidInputError(NO_YAML_DEGREES)
    check_output_path(path)
    return f


def plan_text(plan: PlanLike, fmt: str, degrees: bool = False) -> str:
    """The text of ``plan`` in format ``fmt`` (CSV ``_deg`` columns / JSON ``q_deg`` when ``degrees``)."""
    return FORMATS[format_for("", fmt)].write(plan, degrees=degrees)


def write_plan(plan: PlanLike, path: str | Path, fmt: str | None = None, degrees: bool = False) -> str:
    """Write ``plan`` to ``path`` (checked, atomically); return the format written.

    ``fmt`` defaults to the suffix of ``path``; ``degrees`` gives CSV ``_deg`` columns or
    a JSON ``q_deg`` key, and is refused for YAML (FIGAROH reads radians).
    """
    f = check_plan_output(path, fmt, degrees)
    atomic_write(path, plan_text(plan, f, degrees))
    return f


def sidecar_path(path: str | Path) -> Path:
    """Where the metadata of a plain CSV plan go: ``plan.csv`` -> ``plan.meta.json``."""
    return Path(path).with_suffix(".meta.json")


def sidecar_text(plan: PlanLike, degrees: bool = False) -> str:
    """The JSON beside a plain CSV plan: what its ``#`` lines would have said, and its units."""
    return json.dumps({"robot": plan.robot, "source": plan.source, "joint_names": list(plan.joint_names),
                       "units": "deg" if degrees else "rad"}, indent=2) + "\n"


def _with_sidecar(path: str | Path, text: str) -> str:
    """A plain CSV's text with the ``#`` lines of its sidecar JSON, if it has one and no own."""
    side = sidecar_path(path)
    if re.search(r"^\s*#", text, re.M) or not side.is_file():
        return text
    try:
        meta = json.loads(read_plan_text(side))
    except (PlanError, json.JSONDecodeError):
        raise PlanError(f"Plan file {path}: its metadata file {side.name} is not valid JSON.") from None
    if not isinstance(meta, dict):
        raise PlanError(f"Plan file {path}: its metadata file {side.name} must hold a JSON object.")
    lines = "".join(f"# {k}: {' '.join(str(meta[k]).split())}\n" for k in ("robot", "source") if meta.get(k))
    return lines + text


def read_plan(path: str | Path, make: Make[P], fmt: str | None = None, text: str | None = None) -> P:
    """Read the plan file ``path`` (format by ``fmt``, else by suffix; other suffixes are CSV).

    A CSV without ``#`` lines takes its robot and source from the sidecar JSON
    (:func:`sidecar_path`) when there is one.
    """
    f = format_for(path, fmt, default="csv")
    if text is None:
        text = read_plan_text(path)
        if f == "csv":
            text = _with_sidecar(path, text)
    return FORMATS[f].read(text, str(path), make)  # type: ignore[no-any-return]
