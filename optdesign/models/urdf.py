"""Serial chains from URDF files (standard library XML parser; pinocchio not needed).

The chain runs from ``base_link`` to ``tip_link`` through the joints of the
URDF tree. Each joint contributes its placement ``origin`` (``Trans(xyz)
Rz(yaw) Ry(pitch) Rx(roll)``) and, for a movable joint, its motion about /
along ``axis`` (revolute and continuous: rotation by q; prismatic: translation
by q). Fixed joints are folded into constant transforms.

Error parameters: for movable joint j (numbered 1.. along the chain) the six
``dx_j, dy_j, dz_j, drx_j, dry_j, drz_j`` displace the joint placement in the
joint frame (after ``origin``, before the motion), i.e. to first order
``origin -> origin * exp6((dx, dy, dz, drx, dry, drz))``, the joint placement
variation of pinocchio's kinematic regressor (linear part first). This set is
complete but redundant (4 of the 6 are needed per revolute axis, 2 per
prismatic one); :func:`optdesign.models.identifiability.identifiable_model`
reduces it to the identifiable base parameters.

Joint limits: revolute and prismatic joints must have ``<limit lower upper>``;
continuous joints default to [-180, 180] deg. Floating and planar joints are
not serial-chain joints and are rejected.

Mimic joints: one off the chain (a gripper's second finger) is ignored; one on the
chain moves by ``multiplier * q_leader + offset`` and is not a design variable (its
placement parameters stay); its leader must be an independent joint of the chain, whose
limits are narrowed so that the mimic joint stays inside its own.

The robot-file keys of ``kind = "urdf"`` are read by :mod:`optdesign.io.robot_kinds`.
"""

from __future__ import annotations

import math
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from .measurement import Measurement, as_measurement
from .base import KinematicModel
from .chain_builder import ChainBuilder
from .spatial import Op, SerialModel, perturbation_ops, rpy_matrix

__all__ = ["UrdfJoint", "parse_urdf_chain", "movable_joints", "chain_model", "urdf_model"]

_MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the chain, as read from the URDF."""

    name: str
    type: str
    parent: str
    child: str
    origin: NDArray[np.float64]
    axis: NDArray[np.float64]
    lower: float
    upper: float
    mimic: str | None = None  # the leader joint of a <mimic> joint
    multiplier: float = 1.0   # of the leader's value (mimic joints)
    mimic_offset: float = 0.0
    #: ``<limit velocity>`` (rad/s or m/s), NaN when the URDF gives none.
    velocity: float = math.nan


def _floats(text: str | None, n: int, what: str, where: str) -> NDArray[np.float64]:
    if text is None:
        return np.zeros(n)
    parts = text.split()
    try:
        vals = np.array([float(p) for p in parts])
    except ValueError:
        raise RobotFileError(f"{where}: {what} must be {n} numbers; got {text!r}.") from None
    if vals.size != n:
        raise RobotFileError(f"{where}: {what} must be {n} numbers; got {text!r}.")
    if not np.all(np.isfinite(vals)):
        raise RobotFileError(f"{where}: {what} holds non-finite numbers ({text!r}).")
    return vals


def _float_attr(el: ET.Element, key: str, what: str, where: str, default: float | None) -> float:
    text = el.get(key)
    if text is None:
        if default is None:
            raise RobotFileError(f"{where}: {what} has no '{key}' attribute.")
        return default
    return float(_floats(text, 1, f"{what} '{key}'", where)[0])


def _parse_joint(el: ET.Element, where: str) -> UrdfJoint:
    name = el.get("name")
    if not name:
        raise RobotFileError(f"{where}: a <joint> has no name.")
    what = f"joint {name!r}"
    jtype = el.get("type")
    if jtype not in _MOVABLE + ("fixed",):
        raise RobotFileError(f"{where}: {what} has type {jtype!r}; a serial chain supports revolute, "
                             "continuous, prismatic and fixed joints.")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or not parent.get("link") or child is None or not child.get("link"):
        raise RobotFileError(f"{where}: {what} needs <parent link=...> and <child link=...>.")
    mimic_el = el.find("mimic")
    mimic, mult, moff = None, 1.0, 0.0
    if mimic_el is not None and jtype != "fixed":
        mimic = mimic_el.get("joint")
        if not mimic:
            raise RobotFileError(f"{where}: {what} has a <mimic> without a joint attribute.")
        mult = _float_attr(mimic_el, "multiplier", f"{what} mimic", where, 1.0)
        moff = _float_attr(mimic_el, "offset", f"{what} mimic", where, 0.0)
    org = el.find("origin")
    xyz = _floats(None if org is None else org.get("xyz"), 3, f"{what} origin xyz", where)
    rpy = _floats(None if org is None else org.get("rpy"), 3, f"{what} origin rpy", where)
    ax_el = el.find("axis")
    axis = np.array([1.0, 0.0, 0.0]) if ax_el is None else _floats(ax_el.get("xyz"), 3, f"{what} axis", where)
    nrm = float(np.linalg.norm(axis))
    if jtype != "fixed" and nrm < 1e-9:
        raise RobotFileError(f"{where}: {what} has a zero axis.")
    axis = axis / nrm if nrm > 0 else axis
    lo, hi = -math.pi, math.pi
    lim = el.find("limit")
    if jtype in ("revolute", "prismatic"):
        if lim is None:
            raise RobotFileError(f"{where}: {what} ({jtype}) has no <limit lower=... upper=...>; "
                                 "joint limits are needed to choose poses.")
        lo = _float_attr(lim, "lower", f"{what} limit", where, 0.0)
        hi = _float_attr(lim, "upper", f"{what} limit", where, 0.0)
        if lo > hi:
            raise RobotFileError(f"{where}: {what} has lower limit {lo:g} above upper limit {hi:g}.")
        if lo == hi:
            raise RobotFileError(f"{where}: {what} has equal lower and upper limits ({lo:g}); "
                                 "declare it fixed or give its range.")
    vel = math.nan
    if lim is not None and lim.get("velocity") is not None:
        vel = _float_attr(lim, "velocity", f"{what} limit", where, None)
    return UrdfJoint(name, jtype, parent.get("link", ""), child.get("link", ""),
                     rpy_matrix(xyz, rpy), axis, lo, hi, mimic, mult, moff, vel)


def _chain_ends(links: list[str], joints: list[UrdfJoint], by_child: dict[str, UrdfJoint],
                base_link: str | None, tip_link: str | None, where: str) -> tuple[str, str]:
    """``base_link`` and ``tip_link``, checked; by default the root and the only leaf of the tree."""
    link_set = set(links)
    roots = [ln for ln in links if ln not in by_child]
    if base_link is None:
        if len(roots) != 1:
            raise RobotFileError(f"{where}: the URDF has {len(roots)} root links ({', '.join(roots)}); "
                                 "name base_link.")
        base_link = roots[0]
    if tip_link is None:
        parents = {j.parent for j in joints}
        leaves = [ln for ln in links if ln not in parents]
        if len(leaves) != 1:
            raise RobotFileError(f"{where}: the URDF tree has {len(leaves)} leaf links "
                                 f"({', '.join(leaves)}); name tip_link.")
        tip_link = leaves[0]
    for key, ln in (("base_link", base_link), ("tip_link", tip_link)):
        if ln not in link_set:
            raise RobotFileError(f"{where}: {key} {ln!r} is not a link of the URDF "
                                 f"(links: {', '.join(links)}).")
    return base_link, tip_link


def _with_urdf_speeds(model: KinematicModel, movable: list[UrdfJoint]) -> KinematicModel:
    """The model keeping the URDF's ``<limit velocity>`` as ``joint_velocity_limits`` (rad/s, m/s).

    Only when every movable joint gives a speed > 0. :mod:`optdesign.motion` takes them as
    the default axis speeds (a robot file's [motion] table may override them); a plain
    attribute, so that the models need not know the motion layer.
    """
    v = np.array([j.velocity for j in movable])
    if np.all(np.isfinite(v)) and np.all(v > 0):
        v.setflags(write=False)
        object.__setattr__(model, "joint_velocity_limits", v)
    return model


def parse_urdf_chain(text: str, base_link: str | None, tip_link: str | None,
                     where: str = "urdf") -> tuple[str, list[UrdfJoint]]:
    """The robot name and the joints from ``base_link`` to ``tip_link``, in chain order.

    ``base_link`` defaults to the root of the tree; ``tip_link`` to its only leaf
    (an error when the tree branches). Raises RobotFileError with a one-line message.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise RobotFileError(f"{where}: not well-formed XML ({e}).") from None
    if root.tag != "robot":
        raise RobotFileError(f"{where}: the root element is <{root.tag}>, not <robot>.")
    links = [el.get("name") for el in root.findall("link")]
    if any(not n for n in links):
        raise RobotFileError(f"{where}: a <link> has no name.")
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise RobotFileError(f"{where}: duplicate link name(s) {', '.join(dup)}.")
    link_set = set(links)
    joints = [_parse_joint(el, where) for el in root.findall("joint")]
    by_child: dict[str, UrdfJoint] = {}
    names = set()
    for j in joints:
        if j.name in names:
            raise RobotFileError(f"{where}: duplicate joint name {j.name!r}.")
        names.add(j.name)
        for ln in (j.parent, j.child):
            if ln not in link_set:
                raise RobotFileError(f"{where}: joint {j.name!r} refers to link {ln!r}, which is not defined.")
        if j.child in by_child:
            raise RobotFileError(f"{where}: link {j.child!r} is the child of two joints "
                                 f"({by_child[j.child].name!r} and {j.name!r}).")
        by_child[j.child] = j
    if not links:
        raise RobotFileError(f"{where}: the URDF has no links.")
    base_link, tip_link = _chain_ends(links, joints, by_child, base_link, tip_link, where)
    chain: list[UrdfJoint] = []
    link = tip_link
    while link != base_link:
        j = by_child.get(link)
        if j is None:
            raise RobotFileError(f"{where}: no chain from base_link {base_link!r} to tip_link "
                                 f"{tip_link!r} (walking up from the tip stops at link {link!r}).")
        chain.append(j)
        link = j.parent
        if len(chain) > len(joints):
            raise RobotFileError(f"{where}: the joints form a loop above link {tip_link!r}.")
    chain.reverse()
    # A mimic joint off the chain (a gripper's second finger) does not move the chain: ignored.
    # On the chain it follows its leader, which must then be an independent joint of the chain.
    independent = {j.name for j in chain if j.type in _MOVABLE and j.mimic is None}
    for j in chain:
        if j.mimic is not None and j.mimic not in independent:
            raise RobotFileError(f"{where}: joint {j.name!r} on the chain from {base_link!r} to {tip_link!r} "
                                 f"mimics joint {j.mimic!r}, which is not an independent movable joint "
                                 "of that chain.")
    _warn_gripper_on_chain(chain, base_link, tip_link)
    return str(root.get("name") or "urdf"), chain


class GripperOnChainWarning(UserWarning):
    """The chain's tip is reached through a gripper's finger or jaw joint: it counts as an arm joint."""


#: Link names of a gripper's moving parts (a tip beyond one of them adds its joint to the arm).
#: Not "gripper": that is the gripper's body, which the wrist turns (the arm's own last link).
_GRIPPER_LINK = re.compile(r"finger|jaw|knuckle|claw", re.IGNORECASE)


def _warn_gripper_on_chain(chain: list[UrdfJoint], base_link: str, tip_link: str) -> None:
    """Warn, naming the chain's joints, when a movable joint of the chain moves a gripper link."""
    movable = [j for j in chain if j.type in _MOVABLE and j.mimic is None]
    grip = next((j for j in movable if _GRIPPER_LINK.search(j.child)), None)
    if grip is None:
        return
    warnings.warn(f"the chain from {base_link} to {tip_link} holds {len(movable)} joints: "
                  f"{', '.join(j.name for j in movable)}; joint {grip.name} moves the gripper link "
                  f"{grip.child}: set tip_link = \"{grip.parent}\" for the arm alone.",
                  GripperOnChainWarning, stacklevel=3)


def _chain_ops(chain: list[UrdfJoint], base: Any, base_params: bool,
               where: str) -> tuple[ChainBuilder, list[UrdfJoint]]:
    """The ops of ``chain`` and its design joints (movable, not mimic) in order.

    Every movable joint, a mimic one too, gets its 6 placement parameters (it is a joint of
    the arm); a mimic joint moves by ``multiplier * q_leader + offset`` (one design variable).
    """
    if not any(j.type in _MOVABLE for j in chain):
        ends = f" from {chain[0].parent!r} to {chain[-1].child!r}" if chain else ""
        raise RobotFileError(f"{where}: the chain{ends} has no movable joint.")
    cb = ChainBuilder()
    cb.frame(np.eye(4) if base is None else np.asarray(base, dtype=float), "base" if base_params else None)
    movable = movable_joints(chain)
    index = {j.name: k for k, j in enumerate(movable)}
    n_physical = 0
    for j in chain:
        cb.frame(j.origin, None)
        if j.type == "fixed":
            continue
        n_physical += 1
        first = len(cb.names)
        for s in ("dx", "dy", "dz", "drx", "dry", "drz"):
            cb.param(f"{s}_{n_physical}", "angle" if s.startswith("dr") else "length")
        for op in perturbation_ops(first):
            cb.add(op)
        kind = "trans" if j.type == "prismatic" else "rot"
        if j.mimic is None:
            cb.add(Op(kind, j.axis, joint=index[j.name]))
        else:
            cb.add(Op(kind, j.axis, offset=j.mimic_offset, joint=index[j.mimic], joint_scale=j.multiplier))
    return cb, movable


def movable_joints(chain: list[UrdfJoint]) -> list[UrdfJoint]:
    """The design joints of ``chain``: those that move (revolute, continuous, prismatic) and mimic
    no other, in chain order (the columns of a plan)."""
    return [j for j in chain if j.type in _MOVABLE and j.mimic is None]


def _mimic_limits(chain: list[UrdfJoint], movable: list[UrdfJoint], lo: NDArray[np.float64],
                  hi: NDArray[np.float64], where: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The leaders' limits narrowed so that every mimic joint with a ``<limit>`` stays inside it.

    A mimic joint moves by ``multiplier * q_leader + offset``: the leader may only go where
    that value is inside the mimic joint's own limits (continuous joints have none).
    """
    index = {j.name: k for k, j in enumerate(movable)}
    lo, hi = lo.copy(), hi.copy()
    for j in chain:
        if j.mimic is None or j.type == "continuous" or j.multiplier == 0:
            continue
        k = index[j.mimic]
        a, b = sorted(((j.lower - j.mimic_offset) / j.multiplier, (j.upper - j.mimic_offset) / j.multiplier))
        lo[k], hi[k] = max(lo[k], a), min(hi[k], b)
        if lo[k] >= hi[k]:
            raise RobotFileError(f"{where}: joint {j.name!r} mimics {j.mimic!r} but no value of {j.mimic!r} "
                                 f"keeps it inside its limits [{j.lower:g}, {j.upper:g}].")
    return lo, hi


def chain_model(chain: list[UrdfJoint], measurement: Measurement | str = "position", *, name: str,
                lower: Any = None, upper: Any = None, description: str = "",
                where: str = "urdf") -> SerialModel:
    """The serial model of a parsed chain (see :func:`parse_urdf_chain`).

    ``lower``/``upper`` override the URDF joint limits (one entry per movable joint).
    """
    meas = as_measurement(measurement)
    cb, movable = _chain_ops(chain, meas.base, meas.base_params, where)
    lo = np.array([j.lower for j in movable]) if lower is None else np.asarray(lower, dtype=float)
    hi = np.array([j.upper for j in movable]) if upper is None else np.asarray(upper, dtype=float)
    if lower is None and upper is None:
        lo, hi = _mimic_limits(chain, movable, lo, hi, where)
    model = cb.finish(name=name, joint_names=[j.name for j in movable],
                      joint_types=["prismatic" if j.type == "prismatic" else "revolute" for j in movable],
                      lower=lo, upper=hi, measurement=meas, description=description)
    return _with_urdf_speeds(model, movable)  # type: ignore[return-value]


def urdf_model(source: str | Path, base_link: str | None = None, tip_link: str | None = None, *,
               measurement: Measurement | str = "position", name: str | None = None,
               lower: Any = None, upper: Any = None, description: str = "") -> SerialModel:
    """A serial model from a URDF file (path) or URDF text (a string starting with ``<``).

    Parameters
    ----------
    source : str or Path
        A URDF file, or URDF text.
    base_link, tip_link : str, optional
        The ends of the chain (defaults: the root link and the only leaf).
    measurement : Measurement or {"position", "pose"}
        As for :func:`optdesign.models.dh.dh_model`.
    name : str, optional
        Default: the URDF's robot name.
    lower, upper : array (n,), optional
        Override the URDF joint limits.
    description : str
    """
    if isinstance(source, Path) or not str(source).lstrip().startswith("<"):
        path = Path(source)
        from ..limits import read_text_capped

        text = read_text_capped(path, "MAX_ROBOT_FILE_BYTES", f"URDF file {path}", "urdf_model", RobotFileError)
        where = str(path)
    else:
        text, where = str(source), "urdf"
    rname, chain = parse_urdf_chain(text, base_link, tip_link, where)
    return chain_model(chain, measurement, name=name or rname, lower=lower, upper=upper,
                       description=description, where=where)
