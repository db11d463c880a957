"""URDF robot files as found in the wild: xacro sources, mimic joints off the chain."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from optdesign import RobotFileError, load_robot
from optdesign.models.urdf import urdf_model

PLAIN = """<?xml version="1.0"?>
<robot name="arm">
  <link name="world"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="world"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0.6" rpy="0.5 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2"/></joint>
</robot>"""

XACRO = """<?xml version="1.0"?>
<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="h" value="0.3"/>
  <xacro:macro name="rev" params="name parent child xyz rpy axis">
    <joint name="${name}" type="revolute"><parent link="${parent}"/><child link="${child}"/>
      <origin xyz="${xyz}" rpy="${rpy}"/><axis xyz="${axis}"/><limit lower="-2" upper="2"/></joint>
  </xacro:macro>
  <link name="world"/><link name="l1"/><link name="l2"/>
  <xacro:rev name="j1" parent="world" child="l1" xyz="0 0 ${h}" rpy="0 0 0" axis="0 0 1"/>
  <xacro:rev name="j2" parent="l1" child="l2" xyz="0.2 0 ${2*h}" rpy="0.5 0 0" axis="0 1 0"/>
</robot>"""

# PLAIN with a two-finger gripper at l2: the second finger mimics the first.
GRIPPER = PLAIN.replace("</robot>", """
  <link name="finger_l"/><link name="finger_r"/>
  <joint name="f_l" type="prismatic"><parent link="l2"/><child link="finger_l"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04"/></joint>
  <joint name="f_r" type="prismatic"><parent link="l2"/><child link="finger_r"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04"/><mimic joint="f_l" multiplier="1" offset="0"/></joint>
</robot>""")


def robot_file(tmp_path, urdf_name, text, tip="l2"):
    (tmp_path / urdf_name).write_text(text)
    p = tmp_path / "arm.toml"
    p.write_text(f'[robot]\nname = "arm"\nkind = "urdf"\nurdf = "{urdf_name}"\nbase_link = "world"\n'
                 f'tip_link = "{tip}"\n[measurement]\nkind = "pose"\n[parameters]\nidentifiable = false\n')
    return p


def same_robot(a, b):
    q = a.random_poses(7, np.random.default_rng(1))
    return (a.joint_names == b.joint_names and a.param_names == b.param_names
            and np.allclose(a.jacobian(q), b.jacobian(q), rtol=0, atol=1e-12))


def test_xacro_file_is_expanded_when_xacro_is_installed(tmp_path):
    pytest.importorskip("xacro")
    m = load_robot(robot_file(tmp_path, "arm.urdf.xacro", XACRO))
    assert same_robot(m, urdf_model(PLAIN, "world", "l2", measurement="pose", name="arm"))


@pytest.mark.parametrize("name", ["arm.urdf.xacro", "arm.xacro", "arm.urdf"])
def test_xacro_without_the_package_says_how_to_expand_it(tmp_path, monkeypatch, name):
    monkeypatch.setitem(sys.modules, "xacro", None)  # as if the package were not installed
    with pytest.raises(RobotFileError) as e:
        load_robot(robot_file(tmp_path, name, XACRO))  # by suffix, or by the namespace of a .urdf
    msg = str(e.value)
    out = "arm.expanded.urdf" if name == "arm.urdf" else "arm.urdf"  # never over the input
    assert f"xacro {name} > {out}" in msg and "optdesign-calib[xacro]" in msg and "\n" not in msg


def test_a_urdf_declaring_the_xacro_namespace_without_xacro_elements_is_plain(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "xacro", None)  # plain URDF needs no xacro
    plain = PLAIN.replace('<robot name="arm">', '<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">')
    assert plain != PLAIN
    m = load_robot(robot_file(tmp_path, "arm.urdf", plain))
    assert same_robot(m, urdf_model(PLAIN, "world", "l2", measurement="pose", name="arm"))


def test_example_robot_data_urdfs_declaring_xacro_load_without_it(tmp_path, monkeypatch):
    from importlib import metadata

    try:
        files = [f for f in metadata.files("example-robot-data") or [] if str(f).endswith(".urdf")]
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    declaring = [Path(str(f.locate())) for f in files if "xmlns:xacro" in Path(str(f.locate())).read_text()[:4096]]
    assert declaring
    monkeypatch.setitem(sys.modules, "xacro", None)
    from optdesign.io.urdf_files import read_urdf_text

    for path in declaring:  # each one is read as the plain URDF it is (the same text back)
        assert read_urdf_text(path, "t") == path.read_text()


def test_mimic_joint_off_the_chain_is_ignored(tmp_path):
    m = load_robot(robot_file(tmp_path, "g.urdf", GRIPPER))
    assert same_robot(m, urdf_model(PLAIN, "world", "l2", measurement="pose", name="arm"))


def test_mimic_joint_on_the_chain_is_a_one_line_error(tmp_path):
    with pytest.raises(RobotFileError, match="'f_r' .* mimics joint 'f_l'") as e:
        load_robot(robot_file(tmp_path, "g.urdf", GRIPPER, tip="finger_r"))
    assert "\n" not in str(e.value)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_endless_files_are_refused_after_a_bounded_read(tmp_path):
    # /dev/zero never ends: reading it whole took 1.6 GB; now the read stops at the stated limit.

    p = robot_file(tmp_path, "x.urdf", PLAIN)
    assert load_robot(p).n_joints == 2
    p.write_text(p.read_text().replace('urdf = "x.urdf"', 'urdf = "/dev/zero"'))
    with pytest.raises(RobotFileError, match="URDF file /dev/zero is larger than the limit .*MAX_ROBOT_FILE_BYTES"):
        load_robot(p)
    (tmp_path / "zero.toml").symlink_to("/dev/zero")
    with pytest.raises(RobotFileError, match="larger than the limit .*MAX_ROBOT_FILE_BYTES"):
        load_robot(tmp_path / "zero.toml")


def test_mimic_joint_on_the_chain_follows_its_leader():
    # j2 = 2 j1 + 0.1: one design variable; the kinematics are those of the free two-joint arm
    # evaluated at q2 = 2 q1 + 0.1, and j2 keeps its own placement parameters.
    coupled_text = PLAIN.replace('<limit lower="-2" upper="2"/></joint>\n</robot>',
                                 '<limit lower="-2" upper="2"/><mimic joint="j1" multiplier="2" offset="0.1"/>'
                                 '</joint>\n</robot>')
    assert coupled_text != PLAIN
    coupled = urdf_model(coupled_text, "world", "l2", measurement="pose")
    free = urdf_model(PLAIN, "world", "l2", measurement="pose")
    assert coupled.joint_names == ("j1",) and coupled.param_names == free.param_names
    q1 = np.random.default_rng(4).uniform(-2, 2, (9, 1))
    q = np.column_stack([q1, 2 * q1 + 0.1])
    assert np.allclose(coupled.measure(q1), free.measure(q), rtol=0, atol=1e-14)
    assert np.allclose(coupled.jacobian(q1), free.jacobian(q), rtol=0, atol=1e-14)
    ca = pytest.importorskip("casadi")
    qs = ca.SX.sym("q", 1)
    f = ca.Function("f", [qs], [coupled.symbolic_jacobian(qs)])
    assert np.allclose(np.array(f(q1[0])), free.jacobian(q[:1])[0], atol=1e-12)


def test_mimic_joint_limits_narrow_its_leader():
    # j2 = 2 j1 + 0.1 inside j2's [-1, 1.5]: j1 in [-0.55, 0.7] (and inside its own [-2, 2]).
    text = PLAIN.replace('<axis xyz="0 1 0"/><limit lower="-2" upper="2"/></joint>',
                         '<axis xyz="0 1 0"/><limit lower="-1" upper="1.5"/>'
                         '<mimic joint="j1" multiplier="2" offset="0.1"/></joint>')
    m = urdf_model(text, "world", "l2")
    assert np.allclose([m.lower[0], m.upper[0]], [-0.55, 0.7], rtol=0, atol=1e-15)
    q2 = 2 * m.random_poses(200, np.random.default_rng(2))[:, 0] + 0.1
    assert q2.min() >= -1 and q2.max() <= 1.5
    flipped = urdf_model(text.replace('multiplier="2"', 'multiplier="-2"'), "world", "l2")
    assert np.allclose([flipped.lower[0], flipped.upper[0]], [-0.7, 0.55], rtol=0, atol=1e-15)
    with pytest.raises(RobotFileError, match="no value of 'j1' keeps it inside"):
        urdf_model(text.replace('offset="0.1"', 'offset="9"'), "world", "l2")
