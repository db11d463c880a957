"""The measuring cell: distances against brute force, hand-built poses, parsing, sampling."""

from __future__ import annotations

import math
import re
import textwrap

from pathlib import Path

import numpy as np
import pytest

import optdesign

from optdesign import load_example, load_robot
from optdesign.cell import Cell, Plane, cell_report, parse_constraints
from optdesign.cell.geometry import point_segment_distance, segment_segment_distance
from optdesign.errors import InvalidInputError, RobotFileError
from optdesign.models import PlanarModel

RNG = np.random.default_rng(11)
ROBOTS = Path(optdesign.__file__).resolve().parent / "data" / "robots"


def _shipped(name):
    return ROBOTS / name


def _dense(a, b, k=801):
    t = np.linspace(0.0, 1.0, k)[:, None]
    return a[None] + t * (b - a)[None]


def _brute_segseg(p1, q1, p2, q2, k=801):
    A, B = _dense(p1, q1, k), _dense(p2, q2, k)
    d2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    return math.sqrt(d2.min())


# -- geometry ----------------------------------------------------------------------------------------
def test_segment_distance_matches_dense_sampling():
    cases = RNG.normal(size=(60, 4, 3))
    cases[:10, 1] = cases[:10, 0]                       # first segment a point
    cases[10:20, 3] = cases[10:20, 2]                   # second segment a point
    cases[20:30, 3] = cases[20:30, 2] + (cases[20:30, 1] - cases[20:30, 0]) * 0.7  # parallel
    cases[30:35, 2:] = cases[30:35, :2] + 0.3           # parallel, shifted copies
    d = segment_segment_distance(cases[:, 0], cases[:, 1], cases[:, 2], cases[:, 3])
    for c, dk in zip(cases, d):
        brute = _brute_segseg(*c)
        step = (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[3] - c[2])) / 800
        assert dk <= brute + 1e-12
        assert brute - dk <= step + 1e-12


def test_segment_distance_hand_cases():
    o, x, y, z = np.zeros(3), np.eye(3)[0], np.eye(3)[1], np.eye(3)[2]
    # crossing at right angles, one unit apart
    assert segment_segment_distance(-x, x, -y + z, y + z) == pytest.approx(1.0)
    # collinear, separated by a gap of 1
    assert segment_segment_distance(o, x, 2 * x, 3 * x) == pytest.approx(1.0)
    # parallel overlapping, 0.5 apart
    assert segment_segment_distance(o, 2 * x, x + 0.5 * y, 3 * x + 0.5 * y) == pytest.approx(0.5)
    # end point to interior: (1, 1) to the x axis segment
    assert segment_segment_distance(o, 2 * x, x + y, x + 3 * y) == pytest.approx(1.0)
    assert point_segment_distance(x + y, o, 2 * x) == pytest.approx(1.0)
    assert point_segment_distance(3 * x + y, o, 2 * x) == pytest.approx(math.sqrt(2))


# -- hand-built planar cells -------------------------------------------------------------------------
def _planar(n=2):
    return PlanarModel([1.0] * n, [-math.pi] * n, [math.pi] * n, 1e-4, name="arm")


def _cell(model, table):
    return parse_constraints(table, model, "test [constraints]")


def test_plane_box_range_incidence_margin_by_hand():
    m = _planar()
    cell = _cell(m, {
        "joint_margin_deg": 10, "link_radius_m": 0.1,
        "plane": [{"name": "floor", "point_m": [0, -0.5, 0], "normal": [0, 2, 0], "clearance_m": 0.05}],
        "marker_box": {"min_m": [0, -1, -1], "max_m": [1.5, 1, 1]},
        "tracker": {"position_m": [3, 0, 0], "range_m": [1.5, 5], "max_incidence_deg": 30,
                    "marker_axis": [1, 0, 0]},
    })
    q = np.array([[-math.pi / 2, 0.0], [0.0, 0.0], [0.0, math.pi / 2], [math.radians(175), 0.0]])
    v = cell.violations(m, q)
    col = {n: v.amounts[:, j] for j, n in enumerate(v.names)}
    # straight down: the tip at y = -2, 1.5 below the plane, plus radius and clearance
    assert col["floor"][0] == pytest.approx(1.65)
    assert v.where(0, v.names.index("floor")) == "q2-tip"
    assert col["floor"][1] == 0.0
    # stretched along x: the tip at x = 2, 0.5 beyond the box and 1 from the tracker
    assert col["marker_box"][1] == pytest.approx(0.5)
    assert col["tracker_range"][1] == pytest.approx(0.5)
    assert col["incidence"][1] == 0.0
    # elbow up: the reflector axis (0, 1) against the direction (2, -1) to the tracker
    expected = math.acos(-1 / math.sqrt(5)) - math.radians(30)
    assert col["incidence"][2] == pytest.approx(expected)
    assert col["joint_margin q1"][3] == pytest.approx(math.radians(5))
    assert v.feasible.tolist() == [False, False, False, False]
    assert "floor by 1.65e+03 mm (q2-tip)" in v.describe(0)


def test_line_of_sight_and_self_collision_by_hand():
    m = _planar(2)
    cell = _cell(m, {"link_radius_m": [0.1, 0.2],
                     "tracker": {"position_m": [1, -2, 0], "line_of_sight": True}})
    v = cell.violations(m, np.array([[0.0, math.pi / 2], [0.0, -math.pi / 2]]))
    los = v.amounts[:, v.names.index("line_of_sight")]
    # the beam from (1, -2) to the tip (1, 1) grazes the first link's end (1, 0)
    assert los[0] == pytest.approx(0.1)
    assert los[1] == 0.0  # tip at (1, -1): the beam stays below the first link
    m3 = _planar(3)
    cell3 = _cell(m3, {"link_radius_m": 0.45, "self_collision": {"skip_adjacent": 1}})
    folded = [0.0, 3 * math.pi / 4, 3 * math.pi / 4]
    v3 = cell3.violations(m3, np.array([folded, [0.0, math.pi / 2, math.pi / 2], [0.0, 0.0, 0.0]]))
    sc = v3.amounts[:, v3.names.index("self_collision")]
    assert sc[0] == pytest.approx(0.9)   # link 3 crosses link 1: radii 0.45 + 0.45
    assert sc[1] == 0.0 and sc[2] == 0.0  # one unit apart (square, stretched) > 0.9
    assert v3.where(0, v3.names.index("self_collision")) == "base-q2 and q3-tip"
    rep = cell_report(m3.with_setup(cell=cell3), np.array([folded]))
    assert not rep.feasible and rep.to_dict()["violations"][0]["constraint"] == "self_collision"


# -- the shipped cell against an independent computation ---------------------------------------------
def test_ur5_cell_matches_dense_capsule_sampling():
    m = load_example("ur5-cell")
    cell = m.cell
    assert isinstance(cell, Cell)
    q = m.random_poses(40, 3)
    v = cell.violations(m, q)
    P = np.asarray(m.joint_positions(q))[:, cell.skeleton.keep]
    r = cell.link_radius
    table = cell.planes[0]
    for k in range(q.shape[0]):
        # table: lowest capsule surface over densely sampled axis points of the moving segments
        low = min(_dense(P[k, s], P[k, s + 1])[:, 2].min() - r[s]
                  for s in range(len(r)) if cell.skeleton.moving[s])
        assert v.amounts[k, v.names.index("table")] == pytest.approx(max(0.0, table.clearance - low), abs=1e-3)
        # self-collision: capsule pairs two or more apart
        worst = 0.0
        for i in range(len(r)):
            for j in range(i + 3, len(r)):
                d = _brute_segseg(P[k, i], P[k, i + 1], P[k, j], P[k, j + 1], k=201)
                worst = max(worst, r[i] + r[j] - d)
        assert v.amounts[k, v.names.index("self_collision")] == pytest.approx(worst, abs=5e-3)
        mk = m.measure(q[k:k + 1])[0]
        dist = np.linalg.norm(cell.tracker.position - mk)
        assert v.amounts[k, v.names.index("tracker_range")] == pytest.approx(max(0.0, 1.0 - dist, dist - 15.0))



def test_tracker_range_violations_on_both_sides_of_the_range():
    """The shipped cell's tracker range (1-15 m) holds every pose, so its check above only sees
    zeros: here a range cut between the poses' distances, so that some poses are too near and
    some too far, against the distance computed by hand."""
    m = load_example("ur5-cell")
    q = m.random_poses(40, 3)
    mk = m.measure(q)
    pos = np.array([1.5, 0.0, 0.2])
    dist = np.linalg.norm(mk - pos, axis=1)
    near, far = np.quantile(dist, [0.25, 0.75])
    cell = _cell(m, {"tracker": {"position_m": pos.tolist(), "range_m": [float(near), float(far)]}})
    v = cell.violations(m, q)
    got = v.amounts[:, v.names.index("tracker_range")]
    want = np.maximum(0.0, np.maximum(near - dist, dist - far))
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert np.count_nonzero(dist < near) >= 5 and np.count_nonzero(dist > far) >= 5
    assert not cell.feasible(m, q[dist > far]).any() and not cell.feasible(m, q[dist < near]).any()

def test_ur5_cell_has_feasible_poses_and_samples_them():
    m = load_example("ur5-cell")
    q = m.cell.sample_feasible(m, 300, np.random.default_rng(0))
    assert q.shape == (300, 6)
    assert m.cell.feasible(m, q).all()
    lo, hi = m.cell.joint_bounds(m)
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    assert np.all(hi - lo < np.asarray(m.upper) - np.asarray(m.lower))
    # boundary poses are among them: some joints sit exactly on their margin-shrunk limits
    assert np.mean(np.isclose(q, lo) | np.isclose(q, hi)) > 0.02  # uniform draws: never
    again = m.cell.sample_feasible(m, 300, np.random.default_rng(0))
    assert np.array_equal(q, again)


def test_sampling_names_the_constraint_that_rejects_most():
    m = _planar()
    cell = _cell(m, {"marker_box": {"min_m": [5, 5, 5], "max_m": [6, 6, 6]},
                     "plane": [{"point_m": [0, -1.5, 0], "normal": [0, 1, 0]}]})
    with pytest.raises(InvalidInputError, match="marker_box.*rejected most") as e:
        cell.sample_feasible(m, 5, 0, max_draws=2000)
    assert "\n" not in str(e.value)


# -- parsing --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("table, match", [
    ({"joint_margins_deg": 5}, r"unknown key\(s\) joint_margins_deg in \[constraints\]; allowed: .*joint_margin_deg"),
    ({"plane": [{"point_m": [0, 0, 0], "normal": [0, 0, 0]}]}, "zero normal"),
    ({"plane": [{"point_m": [0, 0, 0], "normal": [0, 0, 1], "side": 1}]}, r"unknown key\(s\) side in \[constraints.plane\]"),
    ({"plane": [{"point_m": [0, 0, 0], "normal": [0, 0, 1], "applies_to": "tool"}]}, "applies_to"),
    ({"marker_box": {"min_m": [0, 0, 1], "max_m": [1, 1, 0]}}, "min_m is above max_m in z"),
    ({"joint_margin_deg": 200}, "wider than half its range"),
    ({"joint_margin_deg": [1, 2, 3]}, "3 entries but there are 2 joints"),
    ({"tracker": {"position_m": [1, 0, 0], "range_m": [5, 1]}}, "range_m.*nearest <= farthest"),
    ({"tracker": {"range_m": [1, 5]}}, "needs 'position_m'"),
    ({"tracker": {"position_m": [1, 0, 0], "marker_axis": [0, 0, 0]}}, "marker_axis"),
    ({"link_radius_m": [0.1, 0.1, 0.1]}, r"3 entries but there are 2 segments \(base-q2, q2-tip\)"),
    ({"link_radius_m": -0.1}, "link_radius_m' must be >= 0"),
    ({"self_collision": {"skip_adjacent": -1}}, "skip_adjacent"),
    ({"self_collision": {"srdf": "x.srdf"}}, "needs use_collision_geometry = true"),
    ({"self_collision": {"package_dirs": ["m"]}}, "'package_dirs' needs use_collision_geometry = true"),
    ({"box": [{"min_m": [0, 0, 0]}]}, "box 'box 1' needs 'max_m'"),
    ({"box": [{"min_m": [0, 0, 1], "max_m": [1, 1, 1]}]}, "min_m must be below max_m in z"),
    ({"box": [{"min_m": [0, 0, 0], "max_m": [1, 1, 1], "size": 1}]}, r"unknown key\(s\) size in \[constraints.box\]"),
    ({"cylinder": [{"base_m": [0, 0, 0], "radius_m": 0.1}]}, "needs 'length_m'"),
    ({"cylinder": [{"base_m": [0, 0, 0], "radius_m": 0, "length_m": 1}]}, "must be > 0"),
    ({"cylinder": [{"base_m": [0, 0, 0], "radius_m": 1, "length_m": 1, "axis": [0, 0, 0]}]}, "zero axis"),
    ({"plane": [{"name": "f", "point_m": [0, 0, 0], "normal": [0, 0, 1]}],
      "box": [{"name": "f", "min_m": [0, 0, 0], "max_m": [1, 1, 1]}]}, "named 'f'"),
    ({"tracker": {"position_m": [1, 0, 0], "incidence_margin_deg": 1}}, "needs max_incidence_deg"),
    ({"tracker": {"position_m": [1, 0, 0], "max_incidence_deg": 10, "incidence_margin_deg": 10}},
     "incidence_margin_deg' must be >= 0 and below"),
])
def test_bad_tables_are_one_line_errors(table, match):
    with pytest.raises(RobotFileError, match=match) as e:
        _cell(_planar(), table)
    assert "\n" not in str(e.value)


def test_robot_file_constraints_reach_the_model(tmp_path):
    base = _shipped("paper-2dof.toml").read_text()
    good = tmp_path / "arm.toml"
    good.write_text(base + textwrap.dedent("""
        [constraints]
        link_radius_m = 0.05
        [[constraints.plane]]
        point_m = [0.0, -0.2, 0.0]
        normal = [0.0, 1.0, 0.0]
        """))
    m = load_robot(good)
    assert m.cell is not None and m.cell.planes[0].name == "plane 1"
    assert load_example("paper-2dof").cell is None
    bad = tmp_path / "bad.toml"
    bad.write_text(base + "\n[constraints]\nfloor = 1\n")
    with pytest.raises(RobotFileError, match=r"bad.toml.*unknown key\(s\) floor"):
        load_robot(bad)


def test_setup_rides_on_copies_and_wrappers():
    m = load_example("ur5-cell")          # a base-parameter wrapper around a serial model
    assert m.full.cell is None and m.cell is not None
    bare = m.with_setup(cell=None)
    assert bare.cell is None and m.cell is not None       # a copy, the original unchanged
    inner = m.full.with_setup(cell=m.cell)
    from optdesign.models import identifiable_model

    wrapped = identifiable_model(inner)
    assert wrapped.cell is m.cell                          # a new wrapper keeps the full model's cell
    assert np.array_equal(bare.jacobian(np.zeros((1, 6))), m.jacobian(np.zeros((1, 6))))


@pytest.mark.parametrize("example", ["ur5-cell", "ur5-urdf", "puma560", "ur5-mdh"])
def test_one_pass_arm_points_equal_the_model_hook(example):
    from optdesign.cell.kinematics import _raw_points_and_rotation

    m = load_example(example)
    q = m.random_poses(30, 4)
    P, R = _raw_points_and_rotation(m, q)
    assert np.allclose(P, m.joint_positions(q), atol=1e-12)
    assert np.allclose(R, m.full.flange(q)[:, :3, :3], atol=1e-12)


def test_report_text_and_json():
    m = load_example("ur5-cell")
    good = m.cell.sample_feasible(m, 3, 1)
    bad = np.zeros((1, 6))  # the arm stretched out flat at shoulder height, bracket down
    rep = cell_report(m, np.vstack([good, bad]))
    d = rep.to_dict()
    assert d["feasible"] is False and d["feasible_poses"] == [True, True, True, False]
    assert d["violations"] and {v["pose"] for v in d["violations"]} == {4}
    v = m.cell.violations(m, bad)
    assert {e["constraint"] for e in d["violations"]} == set(v.counts())
    for e in d["violations"]:
        assert e["amount"] == pytest.approx(v.amounts[0, v.names.index(e["constraint"])])
        assert e["unit"] in ("m", "rad")
    lines = rep.lines()
    assert lines[0].startswith("cell: 1 of 4 poses violate") and lines[1].startswith("  pose 4: ")
    assert cell_report(m, good).lines() == ["cell: all 3 poses satisfy every constraint"]
    assert cell_report(load_example("ur5"), bad).to_dict() == {"feasible": True, "feasible_poses": None,
                                                               "violations": []}
    worst = v.worst()
    assert worst is not None and worst[2] == v.amounts.max()


def test_the_documented_format_loads(tmp_path):
    from optdesign.cell import CONSTRAINT_KEYS

    doc = (Path(__file__).resolve().parents[2] / "docs" / "cell.md").read_text()
    blocks = [b.split("```", 1)[0] for b in doc.split("```toml\n")[1:]]
    robot = _shipped("ur5.toml").read_text()
    path = tmp_path / "cell.toml"
    path.write_text(robot + "\n" + blocks[0])
    m = load_robot(path)
    assert [p.name for p in m.cell.planes] == ["floor"]
    assert m.cell.tracker.max_incidence == pytest.approx(math.radians(30 - 2))  # less the margin
    assert [(v.name, v.kind) for v in m.cell.keepouts] == [("fixture", "box"), ("tripod", "cylinder")]
    assert np.allclose(m.cell.joint_margin, math.radians(5))
    import tomllib

    documented = set(tomllib.loads(blocks[1])["constraints"]["self_collision"])
    assert documented <= CONSTRAINT_KEYS["self_collision"]


def test_cli_stops_on_a_bad_cell_with_one_line(tmp_path, capsys):
    from optdesign.cli import main

    robot = _shipped("paper-2dof.toml").read_text()
    path = tmp_path / "arm.toml"
    path.write_text(robot + '\n[constraints.marker_box]\nmin_m = [0, 0, 1]\nmax_m = [1, 1, 0]\n')
    code = main(["evaluate", str(path), "--plan", "paper-2dof-set1"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "min_m is above max_m" in err and "Traceback" not in err


@pytest.mark.parametrize("example", ["ur5-cell", "ur5-urdf-cell"])
def test_models_with_cells_pickle(example):
    import pickle

    if example == "ur5-urdf-cell":
        pytest.importorskip("pinocchio")
    m = load_example(example)
    q = m.random_poses(200, 8)
    v = m.cell.violations(m, q)
    m2 = pickle.loads(pickle.dumps(m))
    assert m2.cell is not None
    assert np.array_equal(m2.cell.violations(m2, q).amounts, v.amounts)


def test_require_feasible_names_the_first_bad_pose():
    m = load_example("ur5-cell")
    good = m.cell.sample_feasible(m, 4, 2)
    m.cell.require_feasible(m, good, "the candidates")  # no error
    q = np.vstack([good[:2], np.zeros((1, 6)), good[2:]])
    with pytest.raises(InvalidInputError, match=r"The candidates violate .*\(1 of 5 poses\); first pose 3: ") as e:
        m.cell.require_feasible(m, q, "the candidates")
    assert "\n" not in str(e.value)


def test_staged_feasible_equals_the_full_check():
    m = load_example("ur5-cell")
    q = np.vstack([m.random_poses(3000, 6), m.cell.sample_feasible(m, 100, 6)])
    full = m.cell.violations(m, q).feasible
    assert np.array_equal(m.cell.feasible(m, q), full)
    assert full.any() and not full.all()
    cheap, whole = m.cell.staged()
    assert whole is m.cell and cheap.self_collision is None and not cheap.tracker.line_of_sight
    assert np.all(cheap.feasible(m, q) >= full)  # dropping constraints only adds poses


def test_wrong_pose_shape_is_one_line():
    m = load_example("ur5-cell")
    with pytest.raises(InvalidInputError, match=r"must be an \(m, 6\) array; got shape \(2, 5\)"):
        m.cell.feasible(m, np.zeros((2, 5)))
    with pytest.raises(InvalidInputError, match="array of numbers"):
        m.cell.violations(m, [["a"] * 6])


def test_incidence_margin_keeps_the_poses_inside_the_limit():
    """incidence_margin_deg: the same poses as a limit smaller by the margin, none within it of the limit."""
    m = load_example("fanuc-lrmate200id-cell")
    t = m.cell.tracker
    assert t.max_incidence == pytest.approx(np.radians(45 - 2))
    q = m.cell.sample_feasible(m, 200, np.random.default_rng(0))
    from optdesign.cell.kinematics import arm_points, end_rotation

    P, _ = arm_points(m, q, m.cell.skeleton)
    v = t.position - P[:, -1]
    axis = end_rotation(m, q) @ t.marker_axis
    angle = np.degrees(np.arccos(np.einsum("mi,mi->m", axis, v) / np.linalg.norm(v, axis=1)))
    assert angle.max() <= 43 + 1e-6 and angle.max() > 40  # the margin holds, and the limit is reached


def test_keepout_distance_is_the_brute_force_minimum():
    """A box and a cylinder against segments: golden section equals dense sampling (convex along t)."""
    from optdesign.cell import KeepOut
    from optdesign.cell.keepout import segment_sdf_min

    rng = np.random.default_rng(3)
    a, b = rng.uniform(-1, 1, (400, 3)), rng.uniform(-1, 1, (400, 3))
    t = np.linspace(0, 1, 4001)
    for vol in (KeepOut("b", "box", lower=np.array([-0.2, -0.3, -0.1]), upper=np.array([0.3, 0.2, 0.4])),
                KeepOut("c", "cylinder", base=np.array([0.1, 0.0, -0.3]), axis=np.array([0.0, 0.6, 0.8]),
                        radius=0.25, length=0.5)):
        got = segment_sdf_min(vol, a, b)
        brute = vol.sdf(a[:, None] + t[None, :, None] * (b - a)[:, None]).min(axis=1)
        assert np.all(got <= brute + 1e-12)  # a true value of the distance along the segment ...
        assert np.allclose(got, brute, atol=5e-4)  # ... the smallest, to the sampling's resolution
        assert (got < 0).any() and (got > 0).any()
        screened = segment_sdf_min(vol, a, b, screen=0.1)
        assert np.array_equal(screened > 0.1, got > 0.1) and np.allclose(screened[got <= 0.1], got[got <= 0.1])


def test_no_feasible_pose_names_the_nearest_draw_s_constraint_segment_and_amount():
    import dataclasses

    m = load_example("fanuc-lrmate200id-cell")
    high = Plane("shelf", np.array([0.0, 0.0, 0.45]), np.array([0.0, 0.0, 1.0]), 0.0, "robot")
    cell = dataclasses.replace(m.cell, planes=(high,), keepouts=(), tracker=None, self_collision=None)
    with pytest.raises(InvalidInputError) as e:
        cell.sample_feasible(m, 5, 0, max_draws=3000)
    msg = str(e.value)
    got = re.search(r"the nearest draw violates shelf by ([0-9.]+) mm \(([^)]+)\)", msg)
    assert got and "\n" not in msg, msg
    # the column-J2 segment sits at 330 mm - radius 70 mm at every pose: 190 mm below the shelf at best
    assert got.group(2) in m.cell.skeleton.segment_names() and float(got.group(1)) >= 190 - 1e-6


def test_link_radii_by_segment_name():
    m = load_example("fanuc-lrmate200id-cell")
    seg = m.cell.skeleton.segment_names()
    table = {"plane": [{"point_m": [0, 0, 0.1], "normal": [0, 0, 1]}], "self_collision": {"skip_adjacent": 2}}
    cell = parse_constraints({**table, "link_radius_m": {"J1-column": 0.09, "column-J2": 0.07, "default": 0.04}},
                             m, "t")
    assert cell.link_radius.tolist() == [0.09, 0.07] + [0.04] * (len(seg) - 2)
    listed = parse_constraints({**table, "link_radius_m": [0.09, 0.07] + [0.04] * (len(seg) - 2)}, m, "t")
    q = m.random_poses(200, 1)
    v = cell.violations(m, q)
    assert np.array_equal(v.amounts, listed.violations(m, q).amounts) and not v.all_feasible
    assert parse_constraints({"link_radius_m": 0.05}, m, "t").violations(m, q).amounts.shape == (200, 0)
    with pytest.raises(RobotFileError, match="names no segment 'J9-J10'; the segments: J1-column, column-J2"):
        parse_constraints({"link_radius_m": {"J9-J10": 0.1, "default": 0.1}}, m, "t")
    with pytest.raises(RobotFileError, match="no radius for column-J2"):
        parse_constraints({"link_radius_m": {"J1-column": 0.1, "J2-J3": 0.1, "J3-J4": 0.1, "J4-J6": 0.1,
                                             "J6-flange": 0.1, "flange-marker": 0.1}}, m, "t")
