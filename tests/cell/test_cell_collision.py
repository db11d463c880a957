"""Self-collision on URDF collision shapes (pinocchio + coal), against hand-computed spheres."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import optdesign

from optdesign import load_example
from optdesign.cell import parse_constraints
from optdesign.errors import RobotFileError
from optdesign.models.urdf import urdf_model

pytest.importorskip("pinocchio")
pytest.importorskip("coal")

LINKS = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
RADII = [0.08, 0.07, 0.06, 0.05, 0.05, 0.04]


def _sphere_urdf(tmp_path):
    """ur5.urdf with one ball at the origin of each moving link's frame."""
    text = (Path(optdesign.__file__).resolve().parent / "data" / "robots" / "ur5.urdf").read_text()
    for link, r in zip(LINKS, RADII):
        text = text.replace(f'<link name="{link}"/>',
                            f'<link name="{link}"><collision><origin xyz="0 0 0"/>'
                            f'<geometry><sphere radius="{r}"/></geometry></collision></link>')
    path = tmp_path / "balls.urdf"
    path.write_text(text)
    return path


def test_ball_penetrations_equal_the_hand_computed_ones(tmp_path):
    urdf = _sphere_urdf(tmp_path)
    model = urdf_model(urdf, "base_link", "tool0")
    cell = parse_constraints({"self_collision": {"use_collision_geometry": True, "skip_adjacent": 1,
                                                 "urdf": urdf.name}},
                             model, "test", robot_file=tmp_path / "robot.toml")
    assert cell.self_collision.meshes.n_pairs == 10  # 6 balls, pairs two or more joints apart
    q = np.vstack([model.random_poses(300, 4), np.zeros((1, 6))])
    v = cell.violations(model, q)
    # the link frame origins are the arm points after each joint (the independent kinematics)
    P = np.asarray(model.joint_positions(q))[:, 1:7]
    r = np.array(RADII)
    expected = np.zeros(q.shape[0])
    for a in range(6):
        for b in range(a + 2, 6):
            over = r[a] + r[b] - np.linalg.norm(P[:, a] - P[:, b], axis=1)
            expected = np.maximum(expected, over)
    got = v.amounts[:, v.names.index("self_collision")]
    assert np.any(expected > 0) and np.any(expected == 0)
    assert np.allclose(got, expected, atol=1e-6)


def test_srdf_disables_pairs(tmp_path):
    urdf = _sphere_urdf(tmp_path)
    model = urdf_model(urdf, "base_link", "tool0")
    srdf = tmp_path / "balls.srdf"
    srdf.write_text('<robot name="ur5"><disable_collisions link1="shoulder_link" link2="forearm_link" '
                    'reason="test"/></robot>')
    tab = {"use_collision_geometry": True, "urdf": urdf.name}
    full = parse_constraints({"self_collision": tab}, model, "t", robot_file=tmp_path / "r.toml")
    less = parse_constraints({"self_collision": {**tab, "srdf": srdf.name}}, model, "t",
                             robot_file=tmp_path / "r.toml")
    assert less.self_collision.meshes.n_pairs == full.self_collision.meshes.n_pairs - 1
    labels = full.violations(model, np.zeros((1, 6))).labels[0]
    assert any("shoulder_link" in s and "forearm_link" in s for s in labels)
    assert not any("shoulder_link" in s and "forearm_link" in s
                   for s in less.violations(model, np.zeros((1, 6))).labels[0])


def test_shipped_urdf_cell():
    m = load_example("ur5-urdf-cell")
    sc = m.cell.self_collision
    assert sc.meshes is not None and sc.meshes.n_pairs > 10
    home = np.zeros((1, 6))
    v = m.cell.violations(m, home)
    assert v.amounts[0, v.names.index("self_collision")] == 0.0
    # elbow folded back: the wrist comes down onto the shoulder
    folded = np.array([[0.0, -np.pi / 2, np.radians(170), 0.0, 0.0, 0.0]])
    v = m.cell.violations(m, folded)
    assert v.amounts[0, v.names.index("self_collision")] > 0.0
    q = m.cell.sample_feasible(m, 20, np.random.default_rng(0))
    assert m.cell.feasible(m, q).all()


def test_missing_extra_is_one_line(monkeypatch):
    import optdesign.cell.collision as col

    monkeypatch.setattr(col, "collision_available", lambda: False)
    m = load_example("ur5-urdf")
    with pytest.raises(RobotFileError, match=re.escape("pip install 'optdesign-calib[collision]'")) as e:
        parse_constraints({"self_collision": {"use_collision_geometry": True}}, m, "t")
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("tab, match", [
    ({"use_collision_geometry": True}, "needs the URDF"),
    ({"use_collision_geometry": True, "urdf": "missing.urdf"}, "does not exist"),
    ({"use_collision_geometry": "yes"}, "true or false"),
])
def test_bad_collision_tables(tab, match, tmp_path):
    with pytest.raises(RobotFileError, match=match):
        parse_constraints({"self_collision": tab}, load_example("ur5-urdf"), "t",
                          robot_file=tmp_path / "r.toml")


def test_staged_feasibility_is_the_full_check() -> None:
    """Cell.feasible checks the URDF shapes only on the poses the cheap parts pass: same verdicts."""
    model = load_example("ur5-urdf-cell")
    rng = np.random.default_rng(8)
    q = np.concatenate([model.random_poses(300, rng), model.cell.sample_feasible(model, 40, rng)])
    ok = model.cell.feasible(model, q)
    np.testing.assert_array_equal(ok, model.cell.violations(model, q).feasible)
    assert ok.any() and not ok.all()


def test_a_malformed_srdf_is_reported_under_its_own_name(tmp_path):
    urdf = _sphere_urdf(tmp_path)
    model = urdf_model(urdf, "base_link", "tool0")
    (tmp_path / "broken.srdf").write_text('<robot name="ur5"><disable_collisions link1="shoulder_link"')
    tab = {"use_collision_geometry": True, "urdf": urdf.name, "srdf": "broken.srdf"}
    with pytest.raises(RobotFileError, match="broken.srdf") as e:
        parse_constraints({"self_collision": tab}, model, "t", robot_file=tmp_path / "r.toml")
    assert "balls.urdf" not in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("make", ["Sphere(0.1)", "Box(0.1, 0.2, 0.3)", "Cylinder(0.05, 0.4)", "Capsule(0.05, 0.4)",
                                  "Cone(0.1, 0.3)", "Ellipsoid(0.1, 0.2, 0.05)"])
def test_lowest_point_of_each_primitive_is_coal_s_halfspace_depth(make: str) -> None:
    """The closed-form support of :mod:`optdesign.cell.shapes` against coal's shape-halfspace contact."""
    import coal

    from optdesign.cell.shapes import support_function

    shape = eval("coal." + make)
    h = support_function(shape, make)
    rng = np.random.default_rng(0)
    half = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)  # the obstacle z <= 0
    req = coal.CollisionRequest()
    req.enable_contact = True
    checked = 0
    for _ in range(40):
        quat = rng.standard_normal(4)
        R = coal.Quaternion(*(quat / np.linalg.norm(quat))).matrix()
        t = np.array([0.0, 0.0, rng.uniform(-0.05, 0.05)])
        low = t[2] + h((R.T @ np.array([0.0, 0.0, 1.0]))[None, :])[0]  # lowest z of the placed shape
        res = coal.CollisionResult()
        if coal.collide(shape, coal.Transform3s(R, t), half, coal.Transform3s(), req, res):
            checked += 1
            assert -low == pytest.approx(-min(c.penetration_depth for c in res.getContacts()), abs=1e-9)
        else:
            assert low >= -1e-9
    assert checked > 10


def _cube_stl(path: Path, half: float) -> None:
    """An ASCII STL of the cube [-half, half]^3 (12 triangles)."""
    c = np.array([[x, y, z] for x in (-half, half) for y in (-half, half) for z in (-half, half)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    lines = ["solid cube"]
    for f in faces:
        lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {c[i][0]} {c[i][1]} {c[i][2]}" for i in f]
        lines += ["endloop", "endfacet"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


def _mesh_urdf(folder: Path) -> Path:
    """ur5.urdf with balls on the links and a package:// cube mesh on the forearm."""
    folder.mkdir(parents=True, exist_ok=True)
    urdf = _sphere_urdf(folder)
    text = urdf.read_text().replace(
        '<sphere radius="0.06"/></geometry></collision></link>',
        '<sphere radius="0.06"/></geometry></collision><collision><origin xyz="0.2 0 0"/><geometry>'
        '<mesh filename="package://mypkg/meshes/cube.stl"/></geometry></collision></link>', 1)
    assert "package://mypkg" in text
    urdf.write_text(text)
    return urdf


def _robot_toml(folder: Path, urdf: Path, extra: str = "") -> Path:
    path = folder / "robot.toml"
    path.write_text(f'[robot]\nname = "arm"\nkind = "urdf"\nurdf = "{urdf}"\nbase_link = "base_link"\n'
                    'tip_link = "tool0"\n[measurement]\nkind = "position"\nnoise_std_m = 5e-5\n'
                    'markers_m = [[0.05, 0.0, 0.03]]\n[parameters]\nbase = true\ntool = true\n'
                    'identifiable = true\n[[constraints.plane]]\nname = "floor"\npoint_m = [0, 0, 0]\n'
                    'normal = [0, 0, 1]\n[constraints.self_collision]\nuse_collision_geometry = true\n'
                    + extra)
    return path


def test_package_meshes_resolve_without_ros(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    _cube_stl(tmp_path / "root" / "mypkg" / "meshes" / "cube.stl", 0.05)
    # beside its package: found through the URDF's parents
    urdf = _mesh_urdf(tmp_path / "root" / "mypkg" / "urdf")
    model = optdesign.load_robot(_robot_toml(tmp_path, urdf))
    meshes = model.cell.self_collision.meshes
    cube = meshes.shape_names.index("forearm_link_1")
    # the floor against the cube: its lowest corner (the cube's eight corners placed by the
    # forearm's frame, which is the arm point after the elbow in the model's own kinematics)
    q = model.random_poses(50, np.random.default_rng(2))
    R, t = meshes.placements(model, q)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.05
    low = (np.einsum("mij,kj->mki", R[:, cube], corners) + t[:, cube, None, :])[..., 2].min(axis=1)
    got = meshes.plane_gaps(model, q, np.zeros(3), np.array([0.0, 0.0, 1.0]))[:, cube]
    np.testing.assert_allclose(got, low, rtol=0, atol=1e-7)  # STL vertices are float32
    assert (low < 0).any() and (low > 0).any()
    # elsewhere: one line naming the mesh; found again with package_dirs
    other = _mesh_urdf(tmp_path / "elsewhere")
    with pytest.raises(RobotFileError, match="package://mypkg/meshes/cube.stl") as e:
        optdesign.load_robot(_robot_toml(tmp_path, other))
    assert "\n" not in str(e.value) and "package_dirs" in str(e.value)
    again = optdesign.load_robot(_robot_toml(tmp_path, other, 'package_dirs = ["root"]\n'))
    assert "forearm_link_1" in again.cell.self_collision.meshes.shape_names
    with pytest.raises(RobotFileError, match="package_dirs folder .*nowhere does not exist"):
        optdesign.load_robot(_robot_toml(tmp_path, other, 'package_dirs = ["nowhere"]\n'))
