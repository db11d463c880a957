"""Loading robot files: the kind registry, the optional set-up tables, the shipped examples.

A robot file (TOML) names its ``kind`` in ``[robot]``; the builder of that kind
(:mod:`optdesign.io.robot_kinds`) reads ``[robot]``, ``[measurement]`` and
``[parameters]``. Optional set-up tables (``[constraints]``, ``[motion]``) are parsed
by the module :data:`EXTRA_TABLES` names, imported only when the file has the table,
and attached to the model with :meth:`~optdesign.models.KinematicModel.with_setup`.
Any other top-level table is an error that lists the allowed ones.
"""

from __future__ import annotations

import importlib
import importlib.util
import tomllib
from pathlib import Path
from typing import Any, Callable

from .._validation import Str, StrPath, validate_params
from ..errors import RobotFileError
from ..limits import read_text_capped
from ..models import KinematicModel
from .examples import example_path, list_examples
from .robot_kinds import KIND_TABLES
from ..formats.robot_toml import table

__all__ = ["load_robot", "load_example", "robot_from_dict", "register_kind", "known_kinds",
           "EXTRA_TABLES", "INFO_TABLES", "SETUP_FIELDS"]

Builder = Callable[[dict[str, Any], Path, str], KinematicModel]
#: Builders registered at run time (:func:`register_kind`), by kind.
_BUILDERS: dict[str, Builder] = {}
#: The shipped kinds: kind -> "module:function", imported on first use.
_LAZY_KINDS: dict[str, str] = {
    "planar": "optdesign.io.robot_kinds:build_planar",
    "dh": "optdesign.io.robot_kinds:build_dh",
    "mdh": "optdesign.io.robot_kinds:build_mdh",
    "urdf": "optdesign.io.robot_kinds:build_urdf",
}
#: Optional top-level tables: name -> "module:parse_NAME", called as
#: ``parse_NAME(table, model, where)`` only when the file holds the table.
EXTRA_TABLES: dict[str, str] = {
    "constraints": "optdesign.cell:parse_constraints",
    "motion": "optdesign.motion:parse_motion",
    "prior": "optdesign.prior:parse_prior",
    "controller": "optdesign.io.controller:parse_controller",
}
#: Tables that record where a file's values came from: name -> "module:check_NAME", called as
#: ``check_NAME(table, where)``; they do not change the model.
INFO_TABLES: dict[str, str] = {"calibration": "optdesign.io.calibration:check_calibration"}
#: The :meth:`KinematicModel.with_setup` argument each optional table fills.
SETUP_FIELDS: dict[str, str] = {"constraints": "cell", "motion": "motion", "prior": "prior",
                                "controller": "controller"}


def register_kind(kind: str, tables: tuple[str, ...] = ("robot", "measurement", "parameters")
                  ) -> Callable[[Builder], Builder]:
    """Decorator registering the builder of one robot ``kind`` and the tables it reads."""
    def deco(fn: Builder) -> Builder:
        _BUILDERS[kind] = fn
        KIND_TABLES[kind] = tuple(tables)
        return fn
    return deco


def known_kinds() -> list[str]:
    """The robot kinds this installation can build."""
    return sorted(set(_BUILDERS) | set(_LAZY_KINDS))


def _resolve(spec: str) -> Any:
    mod, _, fn = spec.partition(":")
    return getattr(importlib.import_module(mod), fn)


def _builder(kind: Any, where: str) -> Builder:
    if isinstance(kind, str) and kind in _BUILDERS:
        return _BUILDERS[kind]
    if isinstance(kind, str) and kind in _LAZY_KINDS:
        return _resolve(_LAZY_KINDS[kind])  # type: ignore[no-any-return]
    raise RobotFileError(f"{where}: unknown robot kind {kind!r}; known kinds: {', '.join(known_kinds())}.")


def _check_tables(cfg: dict[str, Any], kind: str, where: str) -> None:
    allowed = (list(KIND_TABLES.get(kind, ("robot", "measurement", "parameters"))) + list(EXTRA_TABLES)
               + list(INFO_TABLES))
    unknown = sorted(k for k in cfg if k not in allowed)
    if unknown:
        what = "table(s)" if all(isinstance(cfg[k], dict) for k in unknown) else "top-level key(s)"
        raise RobotFileError(f"{where}: unknown {what} {', '.join(f'[{k}]' for k in unknown)} "
                             f"for kind {kind!r}; allowed tables: "
                             f"{', '.join(f'[{k}]' for k in allowed)}.")


def _setup(cfg: dict[str, Any], model: KinematicModel, where: str) -> KinematicModel:
    """Parse the optional set-up tables the file holds and attach them to ``model``."""
    found: dict[str, Any] = {}
    for name, spec in EXTRA_TABLES.items():
        if name not in cfg:
            continue
        tab = table(cfg, name, where)
        mod = spec.partition(":")[0]
        if importlib.util.find_spec(mod) is None:
            raise RobotFileError(f"{where}: a [{name}] table needs the module {mod}, which this "
                                 "installation of optdesign does not have.")
        found[SETUP_FIELDS.get(name, name)] = _resolve(spec)(tab, model, f"{where} [{name}]")
    return model.with_setup(**found) if found else model


def robot_from_dict(cfg: dict[str, Any], base_dir: str | Path = ".", where: str = "robot") -> KinematicModel:
    """Build a model from parsed TOML tables (``[robot]``, ``[measurement]``, ...)."""
    if not isinstance(cfg, dict):
        raise RobotFileError(f"{where}: a robot description must be a mapping of tables.")
    robot = table(cfg, "robot", where)
    kind = robot.get("kind")
    if kind is None:
        raise RobotFileError(f"{where}: missing 'kind' in [robot] (one of {', '.join(known_kinds())}).")
    builder = _builder(kind, where)
    _check_tables(cfg, kind, where)
    for name, spec in INFO_TABLES.items():
        if name in cfg:
            _resolve(spec)(table(cfg, name, where), where)
    return _setup(cfg, builder(cfg, Path(base_dir), where), where)


def _read_toml(p: Path) -> dict[str, Any]:
    # The size cap is optdesign.limits.MAX_ROBOT_FILE_BYTES (the one place limits are stated).
    text = read_text_capped(p, "MAX_ROBOT_FILE_BYTES", f"robot file {p}", "load_robot", RobotFileError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RobotFileError(f"Robot file {p} is not valid TOML: {e}.") from None


@validate_params({"path": StrPath()}, exc=RobotFileError)
def load_robot(path: str | Path) -> KinematicModel:
    """Load a robot from a TOML file, or a shipped example by name (see :func:`list_examples`)."""
    if not isinstance(path, (str, Path)):
        raise RobotFileError(f"load_robot needs a robot file path or an example name; got "
                             f"{type(path).__name__}.")
    p = Path(path)
    if not p.exists():
        shipped = example_path(str(path))
        if shipped is None:
            raise RobotFileError(f"Robot file {path} does not exist (and no shipped example has that "
                                 f"name; known: {', '.join(list_examples()['robots'])}).")
        p = shipped
    return robot_from_dict(_read_toml(p), p.parent, str(p))


@validate_params({"name": Str()}, exc=RobotFileError)
def load_example(name: str) -> KinematicModel:
    """Load the shipped example robot ``name``."""
    p = example_path(name) if isinstance(name, str) else None
    if p is None:
        raise RobotFileError(f"No shipped example robot {name!r}; known: {', '.join(list_examples()['robots'])}.")
    return load_robot(p)
