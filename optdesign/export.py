"""Writing and reading plans in the formats calibration tools read: CSV, JSON, FIGAROH YAML.

The YAML format is the one FIGAROH reads its calibration configurations from
(``sample_configs_file``): a mapping with two keys, ::

    calibration_joint_names: [q1, q2, q3]
    calibration_joint_configurations:
    - [0.0, -2.0943951023931953, 0.0]
    - [0.0, 1.0471975511965979, 0.0]

joint positions in radians (metres for prismatic joints), one list per pose,
in the order of ``calibration_joint_names``. FIGAROH loads it with
``yaml.load(file, Loader=SafeLoader)`` and maps each name to a joint of its
model (see ``load_data_set`` in ``src/figaroh/optimal/base_optimal_calibration.py``
of github.com/thanhndv212/figaroh-plus; example files:
``examples/tiago_pro/data/optimal_configs.yaml`` of thanhndv212/figaroh-examples,
block style, and ``data/tiago/pre_experiment/tiago_calibration_configurations_2.yaml``
of thanhndv212/figaroh, flow style). optdesign writes exactly those two keys;
the robot name and the plan's source go into ``#`` comment lines, which
FIGAROH's loader ignores and :func:`plan_from_yaml` reads back.

Writing needs nothing beyond the standard library (PyYAML is used when it is
installed, and a small emitter producing the same text otherwise); reading
YAML needs PyYAML (``pip install 'optdesign-calib[yaml]'``).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidInputError, PlanError
from .plan import Plan, read_plan_text

__all__ = ["FORMATS", "format_for", "check_output_path", "check_plan_output", "write_plan", "plan_text", "read_plan",
           "plan_to_yaml", "plan_from_yaml", "YAML_NAMES_KEY", "YAML_CONFIGS_KEY"]

#: Key of the joint-name list in a FIGAROH calibration-configuration file.
YAML_NAMES_KEY = "calibration_joint_names"
#: Key of the list of poses (radians) in a FIGAROH calibration-configuration file.
YAML_CONFIGS_KEY = "calibration_joint_configurations"

#: Plan formats and the file suffixes that select them.
FORMATS: dict[str, tuple[str, ...]] = {
    "csv": (".csv",),
    "json": (".json",),
    "yaml": (".yaml", ".yml"),
}

_YAML_MISSING = "reading YAML plans needs PyYAML: pip install 'optdesign-calib[yaml]'"


def format_for(path: str | Path, fmt: str | None = None) -> str:
    """The plan format of ``path``: ``fmt`` when given, else from the file suffix.

    Parameters
    ----------
    path : str or Path
        Output or input file.
    fmt : {"csv", "json", "yaml"}, optional
        Explicit format; overrides the suffix.

    Returns
    -------
    str
        One of the keys of :data:`FORMATS`.

    Raises
    ------
    InvalidInputError
        Unknown ``fmt``, or no ``fmt`` and a suffix that names no format.
    """
    if fmt is not None:
        f = str(fmt).lower()
        if f == "yml":
            f = "yaml"
        if f not in FORMATS:
            raise InvalidInputError(f"unknown plan format {fmt!r}; choose one of {', '.join(FORMATS)}.")
        return f
    suffix = Path(str(path)).suffix.lower()
    for f, suffixes in FORMATS.items():
        if suffix in suffixes:
            return f
    raise InvalidInputError(f"cannot tell the plan format of {path} from its suffix {suffix or '(none)'}; "
                            f"use .csv, .json or .yaml (or give the format).")


def check_output_path(path: str | Path) -> Path:
    """Check, before any long computation, that ``path`` can be written.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Path

    Raises
    ------
    InvalidInputError
        The parent directory does not exist, or ``path`` is a directory.
    """
    p = Path(path)
    if p.is_dir():
        raise InvalidInputError(f"cannot write {path}: it is a directory.")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InvalidInputError(f"cannot write {path}: directory {parent} does not exist.")
    return p


def check_plan_output(path: str | Path, fmt: str | None = None, degrees: bool = False) -> str:
    """Check, before any long computation, that a plan can be written to ``path``.

    Parameters
    ----------
    path : str or Path
    fmt : {"csv", "json", "yaml"}, optional
        Default: from the suffix.
    degrees : bool
        Whether degrees were asked for (not possible in YAML).

    Returns
    -------
    str
        The format that :func:`write_plan` will write.

    Raises
    ------
    InvalidInputError
        Unknown format, degrees with YAML, or a path that cannot be written.
    """
    f = format_for(path, fmt)
    if degrees and f == "yaml":
        raise InvalidInputError(_NO_YAML_DEGREES)
    check_output_path(path)
    return f


_NO_YAML_DEGREES = "FIGAROH YAML holds radians only; drop --degrees (degrees are for CSV and JSON)."


# -- YAML (FIGAROH) ---------------------------------------------------------------------------
def _yaml_float(v: float) -> str:
    # PyYAML's float representer: repr (shortest text that round-trips), and a '.0' before
    # the exponent because YAML 1.1 resolvers only read '1.0e-05' as a float, not '1e-05'.
    if math.isnan(v):
        return ".nan"
    if math.isinf(v):
        return ".inf" if v > 0 else "-.inf"
    text = repr(float(v)).lower()
    if "." not in text and "e" in text:
        text = text.replace("e", ".0e", 1)
    return text


_PLAIN = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-./]*$")
# Words YAML 1.1 resolves to booleans or null: they must be quoted to stay strings.
_RESERVED = {"y", "yes", "n", "no", "true", "false", "on", "off", "null", "~"}


def _yaml_str(s: str) -> str:
    if _PLAIN.match(s) and s.lower() not in _RESERVED:
        return s
    # A JSON string (ASCII, \u escapes) is a valid YAML double-quoted scalar.
    return json.dumps(s, ensure_ascii=True)


def _emit_yaml(names: list[str], rows: list[list[float]]) -> str:
    """The same text as ``yaml.safe_dump(..., sort_keys=False, default_flow_style=None)``."""
    lines = [f"{YAML_NAMES_KEY}: [{', '.join(_yaml_str(n) for n in names)}]",
             f"{YAML_CONFIGS_KEY}:"]
    lines += [f"- [{', '.join(_yaml_float(v) for v in row)}]" for row in rows]
    return "\n".join(lines) + "\n"


def _header_comments(plan: Plan) -> str:
    out = ["# Calibration configurations for FIGAROH, written by optdesign: radians "
           "(metres for prismatic joints)."]
    for key in ("robot", "source"):
        val = " ".join(str(getattr(plan, key)).split())  # comments are one line each
        if val:
            out.append(f"# {key}: {val}")
    return "\n".join(out) + "\n"


def plan_to_yaml(plan: Plan, path: str | Path | None = None, use_pyyaml: bool | None = None) -> str:
    """Write a plan as a FIGAROH calibration-configuration YAML file; return the text.

    Parameters
    ----------
    plan : Plan
    path : str or Path, optional
        File to write (nothing is written when None).
    use_pyyaml : bool, optional
        Emit with PyYAML (True), with the built-in emitter (False), or with
        PyYAML when it is installed (None, the default). Both give the same text.

    Returns
    -------
    str
        The YAML text: ``calibration_joint_names`` (list of str) and
        ``calibration_joint_configurations`` (one list of floats per pose,
        radians), preceded by ``#`` comments naming the robot and source.
    """
    names = list(plan.joint_names)
    rows = [[float(v) for v in row] for row in plan.q]
    body = None
    if use_pyyaml is not False:
        try:
            import yaml
        except ImportError:
            if use_pyyaml:
                raise InvalidInputError("use_pyyaml=True needs PyYAML: pip install 'optdesign-calib[yaml]'") from None
        else:
            body = yaml.safe_dump({YAML_NAMES_KEY: names, YAML_CONFIGS_KEY: rows}, sort_keys=False,
                                  default_flow_style=None, width=math.inf, allow_unicode=False)
    if body is None:
        body = _emit_yaml(names, rows)
    text = _header_comments(plan) + body
    if path is not None:
        _write_text(path, text)
    return text


def plan_from_yaml(path: str | Path, text: str | None = None) -> Plan:
    """Read a plan from a FIGAROH calibration-configuration YAML file.

    Parameters
    ----------
    path : str or Path
        The file (also used in messages when ``text`` is given).
    text : str, optional
        The file's content, if already read.

    Returns
    -------
    Plan
        ``q`` in radians, ``joint_names`` from ``calibration_joint_names``;
        ``robot`` and ``source`` from the ``# robot:`` / ``# source:`` comments
        optdesign writes (source defaults to the file name).

    Raises
    ------
    PlanError
        The file is unreadable, not YAML, lacks the two keys, or holds rows of
        the wrong length or non-finite numbers.
    InvalidInputError
        PyYAML is not installed.
    """
    where = str(path)
    if text is None:
        text = read_plan_text(path)
    try:
        import yaml
    except ImportError:
        raise InvalidInputError(_YAML_MISSING) from None
    try:
        d = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise PlanError(f"Plan file {where} is not valid YAML{at}.") from None
    if not isinstance(d, dict) or YAML_CONFIGS_KEY not in d:
        raise PlanError(f"Plan file {where} must be a YAML mapping with keys {YAML_NAMES_KEY} and "
                        f"{YAML_CONFIGS_KEY} (FIGAROH's calibration configurations).")
    names = d.get(YAML_NAMES_KEY)
    if names is None:
        raise PlanError(f"Plan file {where} has no {YAML_NAMES_KEY} list.")
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise PlanError(f"Plan file {where}: {YAML_NAMES_KEY} must be a list of joint names (strings).")
    rows = d[YAML_CONFIGS_KEY]
    if not isinstance(rows, list) or not rows:
        raise PlanError(f"Plan file {where}: {YAML_CONFIGS_KEY} must be a non-empty list of poses.")
    for k, row in enumerate(rows, start=1):
        if not isinstance(row, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                for v in row):
            raise PlanError(f"Plan file {where}: configuration {k} must be a list of numbers.")
        if len(row) != len(names):
            raise PlanError(f"Plan file {where}: configuration {k} has {len(row)} values for "
                            f"{len(names)} joint names.")
    meta = {}
    for line in text.splitlines():
        s = line.strip()
        if not s.startswith("#"):
            if s:
                break  # metadata comments come before the data
            continue
        key, sep, val = s[1:].partition(":")
        if sep and key.strip() in ("robot", "source"):
            meta[key.strip()] = val.strip()
    try:
        return Plan(np.array(rows, dtype=float), tuple(names), robot=meta.get("robot", ""),
                    source=meta.get("source", where))
    except PlanError as e:
        raise PlanError(f"Plan file {where}: {e}") from None


# -- any format ---------------------------------------------------------------------------------
def _write_text(path: str | Path, text: str) -> None:
    check_output_path(path)
    try:
        Path(path).write_text(text)
    except OSError as e:
        raise InvalidInputError(f"cannot write {path}: {e.strerror or e}.") from None


def plan_text(plan: Plan, fmt: str, degrees: bool = False) -> str:
    """The text of ``plan`` in format ``fmt``, as :func:`write_plan` would write it.

    Parameters
    ----------
    plan : Plan
    fmt : {"csv", "json", "yaml"}
    degrees : bool
        CSV: ``_deg`` columns; JSON: ``q_deg``; not allowed for YAML.

    Returns
    -------
    str
    """
    fmt = format_for("", fmt)
    if fmt == "csv":
        return plan.to_csv(degrees=degrees)
    if fmt == "json":
        if degrees:
            d: dict[str, Any] = plan.to_dict()
            d["q_deg"] = np.degrees(plan.q).tolist()
            del d["q"]
            return json.dumps(d, indent=2) + "\n"
        return plan.to_json() + "\n"
    if degrees:
        raise InvalidInputError(_NO_YAML_DEGREES)
    return plan_to_yaml(plan)


def write_plan(plan: Plan, path: str | Path, fmt: str | None = None, degrees: bool = False) -> str:
    """Write ``plan`` to ``path`` in CSV, JSON or FIGAROH YAML; return the format written.

    Parameters
    ----------
    plan : Plan
    path : str or Path
        Output file; its parent directory must exist.
    fmt : {"csv", "json", "yaml"}, optional
        Default: from the suffix of ``path`` (``.csv``, ``.json``, ``.yaml``/``.yml``).
    degrees : bool
        CSV: ``_deg`` columns in degrees; JSON: a ``q_deg`` key instead of ``q``.
        Not allowed for YAML (FIGAROH reads radians).

    Returns
    -------
    str
        The format written.

    Raises
    ------
    InvalidInputError
        Unknown format, ``degrees`` with YAML, or a path that cannot be written.
    """
    f = check_plan_output(path, fmt, degrees)
    text = plan_text(plan, f, degrees)
    _write_text(path, text)
    return f


def read_plan(path: str | Path, fmt: str | None = None) -> Plan:
    """Read a plan from CSV, JSON or FIGAROH YAML (by suffix), or a shipped plan by name.

    Parameters
    ----------
    path : str or Path
    fmt : {"csv", "json", "yaml"}, optional
        Default: from the suffix; files with another suffix are read as CSV.

    Returns
    -------
    Plan

    Raises
    ------
    PlanError
        Missing, unreadable or malformed file.
    """
    if fmt is None:
        from .plan import load_plan

        return load_plan(path)  # by suffix, shipped plans by name, one message for missing files
    f = format_for(path, fmt)
    if f == "yaml":
        return plan_from_yaml(path)
    if f == "json":
        return Plan.from_json(path)
    return Plan.from_csv(path)
