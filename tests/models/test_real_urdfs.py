"""Real arm URDFs (example-robot-data) loaded by optdesign and checked against pinocchio.

For each arm, a robot file (``kind = "urdf"``, built in tmp_path like the shipped
ur5-urdf.toml) is loaded with optdesign's URDF loader, and the marker position at random
joint vectors is compared with pinocchio's forward kinematics of the same URDF
(``buildModelFromUrdf`` + ``forwardKinematics`` + ``updateFramePlacements``): the marker
point in the tip frame, expressed in the base frame, to 1e-9 m. Skipped when
example-robot-data or pinocchio is missing (``pip install example-robot-data pin``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from optdesign import load_robot  # noqa: E402
from optdesign.cli import main  # noqa: E402
from optdesign.models.identifiability import MarkerOnAxisWarning  # noqa: E402


def _robots_dir() -> Path | None:
    from importlib import metadata

    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        return None
    for f in files:
        s = str(f).replace("\\", "/")
        if s.endswith("share/example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"):
            return Path(f.locate()).parents[2]
    return None


ROBOTS = _robots_dir()
if ROBOTS is None:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

#: name -> (URDF under the robots dir, base link, tip link, expected xfail reason or None)
ARMS = {
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "base_link", "tool0", None),
    # Panda, Baxter and PR2 hold <mimic> joints (gripper fingers) off the arm's chain.
    "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp", None),
    "baxter": ("baxter_description/urdf/baxter.urdf", "base", "left_hand_link", None),
    "pr2": ("pr2_description/urdf/pr2.urdf", "torso_lift_link", "r_wrist_roll_link", None),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_link_base", "j2s6s200_end_effector", None),
    "z1": ("z1_description/urdf/z1.urdf", "link00", "link06", None),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_base", "link_eef", None),
}

MARKER = (0.05, 0.02, 0.03)
#: The arms' joint counts (the makers' data sheets).
DOF = {"ur10": 6, "panda": 7, "kinova": 6, "z1": 6, "xarm7": 7, "baxter": 7, "pr2": 7}


def _robot_file(tmp_path: Path, name: str, marker: tuple[float, float, float] | None = MARKER,
                identifiable: bool = False) -> Path:
    urdf, base, tip, _ = ARMS[name]
    mk = "" if marker is None else f"markers_m = [[{marker[0]}, {marker[1]}, {marker[2]}]]\n"
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[robot]\nname = "{name}"\nkind = "urdf"\nurdf = "{ROBOTS / urdf}"\n'
                    f'base_link = "{base}"\ntip_link = "{tip}"\n\n'
                    f'[measurement]\nkind = "position"\n{mk}noise_std_m = 5e-5\n\n'
                    f'[parameters]\nbase = true\ntool = true\nidentifiable = {str(identifiable).lower()}\n')
    return path


def _pinocchio_points(name: str, joint_names: tuple[str, ...], q: np.ndarray,
                      marker: np.ndarray) -> np.ndarray:
    urdf, base, tip, _ = ARMS[name]
    model = pin.buildModelFromUrdf(str(ROBOTS / urdf))
    data = model.createData()
    fb, ft = model.getFrameId(base), model.getFrameId(tip)
    assert fb < model.nframes and ft < model.nframes
    out = []
    for row in q:
        qp = pin.neutral(model)
        for jn, v in zip(joint_names, row):
            jid = model.getJointId(jn)
            j = model.joints[jid]
            if j.nq == 2:  # continuous joint: (cos, sin)
                qp[j.idx_q], qp[j.idx_q + 1] = np.cos(v), np.sin(v)
            else:
                qp[j.idx_q] = v
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        T = data.oMf[fb].inverse() * data.oMf[ft]
        out.append(T.rotation @ marker + T.translation)
    return np.array(out)


def _params(name: str):  # noqa: ANN202
    reason = ARMS[name][3]
    marks = [pytest.mark.xfail(strict=False, reason=reason)] if reason else []
    return pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize("name", [_params(n) for n in ARMS])
def test_marker_position_matches_pinocchio(name: str, tmp_path: Path) -> None:
    model = load_robot(_robot_file(tmp_path, name))
    assert model.n_joints == DOF[name]  # the arm's joints alone (mimic fingers left out)
    q = model.random_poses(12, np.random.default_rng(1))
    ours = model.measure(q)
    assert ours.shape == (12, 3)
    ref = _pinocchio_points(name, model.joint_names, q, np.array(MARKER))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # The comparison is not vacuous: the points move with the joints.
    assert np.ptp(ref, axis=0).max() > 0.1


def test_default_marker_on_the_last_axis_warns_what_is_lost(tmp_path: Path) -> None:
    with pytest.warns(MarkerOnAxisWarning) as rec:
        on_axis = load_robot(_robot_file(tmp_path, "kinova", marker=None, identifiable=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error", MarkerOnAxisWarning)  # an off-axis marker: no warning
        off_axis = load_robot(_robot_file(tmp_path, "kinova", identifiable=True))
    lost = off_axis.n_params - on_axis.n_params
    assert lost == 2  # 25 instead of 27 for this Jaco
    msg = str(rec[0].message)
    assert "\n" not in msg and "markers_m" in msg
    assert f"only {on_axis.n_params} of {off_axis.n_params}" in msg
    # The named parameters are lost: unidentifiable now, and with the marker off the axis they
    # raise the rank of the kept set by exactly their number (checked on the Jacobian's SVD).
    named = msg.split("identifiable (", 1)[1].split(" lost)", 1)[0].split(", ")
    assert len(named) == lost and set(named) <= set(on_axis.report.unidentifiable)
    full = off_axis.full
    q = full.random_poses(100, np.random.default_rng(7))
    J = (full.jacobian(q) / full.param_scales).reshape(-1, full.n_params)
    kept = list(on_axis.report.base_index)
    rank = lambda cols: int(np.sum((s := np.linalg.svd(J[:, cols], compute_uv=False)) > 1e-8 * s[0]))  # noqa: E731
    assert rank(kept) == on_axis.n_params
    assert rank(kept + [full.param_names.index(n) for n in named]) == off_axis.n_params


def test_cli_prints_the_marker_warning_as_one_line(tmp_path: Path, capsys) -> None:
    path = _robot_file(tmp_path, "kinova", marker=None, identifiable=True)
    code = main(["solve", str(path), "--method", "__no_such_method__"])
    _, err = capsys.readouterr()
    lines = err.splitlines()
    warning = [ln for ln in lines if "warning" in ln]
    assert len(warning) == 1 and warning[0].startswith("optdesign solve: warning: 'kinova'"), err
    assert "Traceback" not in err and code == 2  # the bad method is the one error line


def test_a_gripper_finger_as_tip_warns_naming_the_chains_joints(tmp_path: Path) -> None:
    from optdesign.models.urdf import GripperOnChainWarning

    path = _robot_file(tmp_path, "panda")
    text = path.read_text()
    path.write_text(text.replace('tip_link = "panda_hand_tcp"', 'tip_link = "panda_leftfinger"'))
    with pytest.warns(GripperOnChainWarning) as rec:
        model = load_robot(path)
    msg = str(rec[0].message)
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    assert model.n_joints == 8 and list(model.joint_names) == arm + ["panda_finger_joint1"]
    assert "holds 8 joints: " + ", ".join(arm) + ", panda_finger_joint1" in msg
    assert 'tip_link = "panda_hand"' in msg and "\n" not in msg
    # The suggested tip gives the arm alone, and no warning.
    path.write_text(text.replace('tip_link = "panda_hand_tcp"', 'tip_link = "panda_hand"'))
    with warnings.catch_warnings():
        warnings.simplefilter("error", GripperOnChainWarning)
        assert load_robot(path).joint_names == tuple(arm)


def test_the_wrist_turning_the_gripper_body_is_no_gripper_joint(tmp_path: Path) -> None:
    """SO-100: wrist_roll turns the link named 'gripper' (the gripper's body); only the jaw joint warns."""
    from optdesign.models.urdf import GripperOnChainWarning

    urdf = ROBOTS / "so_arm_description/urdf/so100.urdf"
    path = tmp_path / "so100.toml"
    base = (f'[robot]\nname = "so100"\nkind = "urdf"\nurdf = "{urdf}"\nbase_link = "base"\n'
            '[measurement]\nkind = "position"\nmarkers_m = [[0.0, 0.0, 0.05]]\nnoise_std_m = 5e-5\n'
            '[parameters]\nbase = true\ntool = true\nidentifiable = false\n')
    path.write_text(base.replace('base_link = "base"\n', 'base_link = "base"\ntip_link = "gripper"\n'))
    with warnings.catch_warnings():
        warnings.simplefilter("error", GripperOnChainWarning)
        assert load_robot(path).joint_names[-1] == "wrist_roll"
    path.write_text(base.replace('base_link = "base"\n', 'base_link = "base"\ntip_link = "jaw"\n'))
    with pytest.warns(GripperOnChainWarning, match='joint gripper moves the gripper link jaw: set tip_link = "gripper"'):
        load_robot(path)
