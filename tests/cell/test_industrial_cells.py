"""The shipped industrial cells (a1 != 0) and keep-out volumes, checked by an independent computation.

The check here is written from the DH tables in the robot files' comments (numpy forward
kinematics, not optdesign's), with distances by scipy's bounded minimisation (convex in
the segment parameter): the capsules from the mount up the first axis (the column), the
shoulder offset, then the DH frame origins; table and wall planes, the fixture box and the
tripod cylinder, the tracker's range, its incidence limit less the margin, line of sight
and capsule self-collision.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

import optdesign
from optdesign import load_example

#: name -> (a, alpha deg, d, theta offset deg), from the comments of the shipped files
DH = {
    "fanuc-lrmate200id-cell": ([0.050, 0.330, 0.035, 0, 0, 0], [-90, 0, -90, 90, -90, 0],
                               [0.330, 0, 0, 0.335, 0, 0.080], [0, -90, 0, 0, 0, 0]),
    "abb-irb1600-cell": ([0.150, 0.700, 0, 0, 0, 0], [-90, 0, -90, 90, -90, 0],
                         [0.4865, 0, 0, 0.600, 0, 0.065], [0, -90, 0, 0, 0, 0]),
}


def _frames(name: str, q: np.ndarray) -> list[np.ndarray]:
    a, alpha, d, off = DH[name]
    T = np.eye(4)
    out = [T]
    for i in range(6):
        th, al = q[i] + math.radians(off[i]), math.radians(alpha[i])
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st],
                          [0, sa, ca, d[i]], [0, 0, 0, 1]])
        out.append(T)
    return out


def _capsules(name: str, q: np.ndarray, marker: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """The capsule end points (the mount, the column top, the distinct frame origins, the marker)."""
    F = _frames(name, q)
    d1 = DH[name][2][0]
    pts = [np.zeros(3), np.array([0.0, 0.0, d1])]
    for T in F[1:]:
        if np.linalg.norm(T[:3, 3] - pts[-1]) > 1e-9:
            pts.append(T[:3, 3])
    pts.append(F[6][:3, :3] @ marker + F[6][:3, 3])
    return pts, F[6][:3, :3]


def _seg_dist_to(f, a: np.ndarray, b: np.ndarray) -> float:  # noqa: ANN001
    res = minimize_scalar(lambda t: f(a + t * (b - a)), bounds=(0.0, 1.0), method="bounded",
                          options={"xatol": 1e-10})
    return min(float(res.fun), f(a), f(b))


def _box_dist(lo: np.ndarray, hi: np.ndarray):  # noqa: ANN202
    def f(p: np.ndarray) -> float:
        out = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        inside = np.all((p > lo) & (p < hi))
        return -float(np.min(np.minimum(p - lo, hi - p))) if inside else float(np.linalg.norm(out))
    return f


def _cyl_dist(base: np.ndarray, axis: np.ndarray, radius: float, length: float):  # noqa: ANN202
    def f(p: np.ndarray) -> float:
        h = float((p - base) @ axis)
        r = float(np.linalg.norm(p - base - h * axis))
        dr, dh = r - radius, max(-h, h - length)
        return math.hypot(max(dr, 0.0), max(dh, 0.0)) + min(max(dr, dh), 0.0)
    return f


def _seg_seg(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    f = lambda x: float(np.sum((a + x[0] * (b - a) - c - x[1] * (d - c)) ** 2))  # noqa: E731
    # convex in (s, t): one local minimisation is the global one
    best = minimize(f, [0.5, 0.5], bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                    options={"ftol": 1e-15, "gtol": 1e-12}).fun
    return math.sqrt(max(float(best), 0.0))


def _violations(model, q: np.ndarray) -> list[str]:  # noqa: ANN001
    """The constraints pose ``q`` violates, by the independent computation (beyond 1e-6 m or rad)."""
    cell, name = model.cell, model.name
    marker = np.asarray(model.full.markers[0] if hasattr(model, "full") else model.markers[0], dtype=float)
    pts, R = _capsules(name, q, marker)
    r = np.asarray(cell.link_radius)
    assert len(pts) - 1 == r.size  # the same capsules as the robot file's comment names
    segs = list(range(1, len(pts) - 1))  # every capsule but the column moves
    bad = []
    lo, hi = cell.joint_bounds(model)
    if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        bad.append("joint_margin")
    for pl in cell.planes:
        for s in segs:
            if min((pts[s] - pl.point) @ pl.normal, (pts[s + 1] - pl.point) @ pl.normal) < r[s] + pl.clearance - 1e-6:
                bad.append(pl.name)
    for vol in cell.keepouts:
        f = _box_dist(vol.lower, vol.upper) if vol.kind == "box" else _cyl_dist(vol.base, vol.axis, vol.radius,
                                                                                   vol.length)
        for s in segs:
            if _seg_dist_to(f, pts[s], pts[s + 1]) < r[s] + vol.clearance - 1e-6:
                bad.append(vol.name)
    t = cell.tracker
    v = t.position - pts[-1]
    dist = float(np.linalg.norm(v))
    if not t.range_m[0] - 1e-6 <= dist <= t.range_m[1] + 1e-6:
        bad.append("tracker_range")
    limit = math.radians(45 - 2)  # max_incidence_deg less incidence_margin_deg, from the files
    if math.acos(np.clip((R @ t.marker_axis) @ v / dist, -1, 1)) > limit + 1e-6:
        bad.append("incidence")
    for s in range(len(pts) - 2):  # the bracket carries the marker
        if _seg_seg(pts[s], pts[s + 1], t.position, pts[-1]) < r[s] - 1e-6:
            bad.append("line_of_sight")
    for i in range(len(pts) - 1):
        for j in range(i + 3, len(pts) - 1):  # skip_adjacent = 2
            if _seg_seg(pts[i], pts[i + 1], pts[j], pts[j + 1]) < r[i] + r[j] - 1e-6:
                bad.append("self_collision")
    return sorted(set(bad))


@pytest.mark.parametrize("name", list(DH))
def test_the_cell_matches_the_independent_check(name: str) -> None:
    model = load_example(name)
    names = model.cell.skeleton.segment_names()
    assert names[0].endswith("-column") and names[1].startswith("column-")
    q = np.concatenate([model.random_poses(60, np.random.default_rng(5)),
                        model.cell.sample_feasible(model, 20, np.random.default_rng(6))])
    v = model.cell.violations(model, q)
    ours = [sorted({n if not n.startswith("joint_margin") else "joint_margin" for n, a in
                    zip(v.names, v.amounts[k]) if a > 0}) for k in range(len(q))]
    theirs = [_violations(model, row) for row in q]
    assert ours == theirs
    seen = {c for bad in theirs for c in bad}
    assert {"table", "fixture", "incidence", "self_collision"} <= seen  # not vacuous
    assert any(not bad for bad in theirs)


@pytest.mark.parametrize("name", list(DH))
def test_plans_in_the_industrial_cells_are_feasible(name: str) -> None:
    model = load_example(name)
    res = optdesign.design(model, 20, method="exchange", seed=0, n_candidates=500)
    assert res.plan.q.shape == (20, 6)
    assert [(k, _violations(model, row)) for k, row in enumerate(res.plan.q) if _violations(model, row)] == []


def test_the_column_stands_on_the_table_and_still_keeps_the_wrist_out() -> None:
    """a1 != 0 on a table at z = 0: feasible poses exist (the column is not checked against the
    table it stands on), and a pose folding the wrist into the column is a self-collision."""
    model = load_example("fanuc-lrmate200id-cell")
    seg = model.cell.skeleton.segment_names()
    assert not model.cell.skeleton.moving[0] and model.cell.skeleton.moving[1:].all()
    v = model.cell.violations(model, model.random_poses(2000, np.random.default_rng(0)))
    assert v.feasible.any()
    table = v.names.index("table")
    assert seg.index("J1-column") not in v.where_index[:, table]
    # the column is checked against the moving capsules: some poses bring the arm onto it
    sc = v.names.index("self_collision")
    onto = [k for k in range(v.n_poses) if v.where(k, sc).startswith("J1-column and ")]
    assert onto
