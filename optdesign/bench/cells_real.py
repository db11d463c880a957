"""Real-URDF cells: plans for example-robot-data arms on a floor, checked by pinocchio + coal alone.

For each arm (UR10, Z1, Panda, Kinova, xArm7) a robot file puts it on a floor plane at its
base (clearance 0.02 m) with ``use_collision_geometry = true`` and its SRDF; a D plan of
``m`` poses is designed, timed, and its poses checked by an independent computation
(pinocchio's kinematics, coal's collision queries with fresh requests: the SRDF-filtered
pairs on bodies neither equal nor parent and child, every shape the arm moves but those on a
first body turning about the floor's normal against a coal ``Halfspace``, the joint origins,
the tip and the marker against the floor). A row: arm, poses, status, D-efficiency against
the design's bound, seconds (and the multiple of the baseline), violating poses.

The section ``cells_real`` of the suite (:func:`run`, :func:`markdown`): every arm at 20
poses; a quick run skips it (a design on real meshes takes minutes), saying so in its report.
Without example-robot-data or pinocchio + coal the section says what is missing.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NAME", "TITLE", "ARMS", "run", "markdown", "run_rows", "markdown_rows", "independent_violations"]

NAME = "cells_real"
TITLE = "Real-URDF cells: example-robot-data arms on a floor, plans checked by pinocchio + coal alone"

#: arm -> (URDF, SRDF, base link, tip link) under example-robot-data's robots folder
ARMS = {
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "ur_description/srdf/ur5.srdf", "base_link", "tool0"),
    "z1": ("z1_description/urdf/z1.urdf", "z1_description/srdf/z1.srdf", "link00", "link06"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf", "panda_link0",
              "panda_hand_tcp"),
    "kinova": ("kinova_description/robots/kinova.urdf", "kinova_description/srdf/kinova.srdf",
               "j2s6s200_link_base", "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "xarm_description/srdf/xarm7.srdf", "link_base", "link_eef"),
}
MARKER = (0.05, 0.02, 0.03)
CLEARANCE = 0.02


def _share() -> Path | None:
    from importlib import metadata

    try:
        share = Path(str(metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
    except metadata.PackageNotFoundError:
        return None
    return share if (share / "example-robot-data" / "robots").is_dir() else None


def _robot_file(folder: Path, robots: Path, arm: str) -> Path:
    urdf, srdf, base, tip = ARMS[arm]
    path = folder / f"{arm}-floor.toml"
    path.write_text(
        f'[robot]\nname = "{arm}-floor"\nkind = "urdf"\nurdf = "{robots / urdf}"\nbase_link = "{base}"\n'
        f'tip_link = "{tip}"\n\n[measurement]\nkind = "position"\nmarkers_m = [{list(MARKER)}]\n'
        'noise_std_m = 5e-5\n\n[parameters]\nbase = true\ntool = true\nidentifiable = true\n\n'
        f'[[constraints.plane]]\nname = "floor"\npoint_m = [0, 0, 0]\nnormal = [0, 0, 1]\n'
        f'clearance_m = {CLEARANCE}\n\n[constraints.self_collision]\nuse_collision_geometry = true\n'
        f'skip_adjacent = 1\nsrdf = "{robots / srdf}"\n')
    return path


# long: the whole independent check in one place (pinocchio + coal, nothing of optdesign's cell)
def independent_violations(arm: str, joint_names: tuple[str, ...], q: Any, robots: Path, share: Path) -> int:
    """Number of poses of ``q`` (m, n) that collide or come within the clearance of the floor."""
    import coal
    import pinocchio as pin

    urdf, srdf, base, tip = ARMS[arm]
    model = pin.buildModelFromUrdf(str(robots / urdf))
    geom = pin.buildGeomFromUrdf(model, str(robots / urdf), pin.GeometryType.COLLISION, package_dirs=[str(share)])
    data, gdata = model.createData(), pin.GeometryData(geom)
    geom.addAllCollisionPairs()
    pin.removeCollisionPairs(model, geom, str(robots / srdf))
    par, objs = model.parents, geom.geometryObjects
    body = [o.parentJoint for o in objs]
    pairs = [(int(c.first), int(c.second)) for c in geom.collisionPairs  # not on one body, nor parent and child
             if body[c.first] != body[c.second] and par[body[c.first]] != body[c.second]
             and par[body[c.second]] != body[c.first]]
    jids = [model.getJointId(n) for n in joint_names]
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    world = data.oMf[model.getFrameId(base)]  # the robot's base frame is the cell's
    n = world.rotation @ np.array([0.0, 0.0, 1.0])
    floor = coal.Halfspace(n, float(n @ world.translation + CLEARANCE))
    first_up = abs(abs(data.oMi[jids[0]].rotation[:, 2] @ n) - 1.0) < 1e-9  # the arms' first axes are z
    shapes = [k for k, o in enumerate(objs) if (movers := [j for j in jids if j in list(model.supports[o.parentJoint])])
              and not (movers == [jids[0]] and first_up)]
    req, deep = coal.CollisionRequest(), coal.CollisionRequest()
    deep.enable_contact, deep.num_max_contacts = True, 10 ** 6
    bad = 0
    for row in np.atleast_2d(np.asarray(q, dtype=float)):
        x = pin.neutral(model)
        for jid, v in zip(jids, row):
            j = model.joints[jid]
            x[j.idx_q:j.idx_q + j.nq] = [np.cos(v), np.sin(v)] if j.nq == 2 else [v]
        pin.forwardKinematics(model, data, x)
        pin.updateFramePlacements(model, data)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        tf = [coal.Transform3s(gdata.oMg[k].rotation, gdata.oMg[k].translation) for k in range(len(objs))]
        hit = any(coal.collide(objs[a].geometry, tf[a], objs[b].geometry, tf[b], req, coal.CollisionResult())
                  for a, b in pairs)
        hit = hit or any(coal.collide(objs[k].geometry, tf[k], floor, coal.Transform3s(), deep,
                                      coal.CollisionResult()) for k in shapes)
        ft = data.oMf[model.getFrameId(tip)]
        pts = [data.oMi[j].translation for j in jids] + [ft.translation, ft.act(np.asarray(MARKER))]
        hit = hit or min(float(n @ p) for p in pts) < floor.d - 1e-6
        bad += int(hit)
    return bad


def run_rows(ctx: Any, arms: tuple[str, ...] = ("ur10", "z1"), m: int = 20, folder: Path | None = None,
             ) -> list[dict[str, Any]]:
    """One row per arm (see the module docstring); empty when example-robot-data or pinocchio is missing."""
    import importlib.util
    import tempfile

    from .. import criteria as C
    from .._design import design
    from ..io import load_robot

    share = _share()
    if share is None or importlib.util.find_spec("pinocchio") is None:
        return []
    robots = share / "example-robot-data" / "robots"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(tmp) if folder is None else folder
        for arm in arms:
            model = load_robot(_robot_file(where, robots, arm))
            t0 = time.perf_counter()
            res = design(model, m, method="exchange", seed=0)
            secs = time.perf_counter() - t0
            d_eff = None
            if res.evaluation is not None and res.bounds is not None:
                d_eff = C.D.efficiency(res.evaluation.log_det, res.bounds, model.n_params)
            rows.append({"arm": arm, "m": m, "status": res.status, "d_eff": d_eff, "seconds": secs,
                         "x_baseline": ctx.ratio(secs) if ctx is not None else None,
                         "violating": independent_violations(arm, model.joint_names, res.plan.q, robots, share)})
    return rows


def markdown_rows(rows: list[dict[str, Any]]) -> str:
    """The rows as a markdown table."""
    from .common import fmt, md_table

    return md_table(["arm (floor cell)", "poses", "status", "D-eff", "s", "x baseline", "violating poses"],
                    [[r["arm"], r["m"], r["status"], fmt(r["d_eff"], ".4f"), fmt(r["seconds"], ".2f"),
                      fmt(r["x_baseline"], ".0f"), r["violating"]] for r in rows])


def run(ctx: Any) -> dict[str, Any]:
    """The section's data: a row per arm of :data:`ARMS` (20 poses), none in a quick run."""
    import importlib.util

    out: dict[str, Any] = {"name": NAME, "rows": [], "skipped": []}
    if ctx.quick:
        out["skipped"].append("every arm: a quick run (a design on the real meshes takes minutes)")
        return out
    missing = [m for m in ("pinocchio", "coal") if importlib.util.find_spec(m) is None]
    if missing or _share() is None:
        out["skipped"].append("every arm: needs " + ", ".join(missing + ([] if _share() else ["example-robot-data"])))
        return out
    for arm in ARMS:
        ctx.log(f"  cells_real: {arm}")
        out["rows"] += run_rows(ctx, arms=(arm,))
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    """The section's report: the skipped parts, then the table."""
    lines = [f"- skipped {s}" for s in d["skipped"]]
    if d["rows"]:
        lines += ["", "D plans by `exchange` (seed 0) in a floor cell (clearance 0.02 m, "
                  "`use_collision_geometry`, the arm's SRDF); violating poses: by pinocchio + coal alone "
                  "(must be 0).", "", markdown_rows(d["rows"])]
    return "\n".join(lines).strip() + "\n"
