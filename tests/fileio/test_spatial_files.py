"""Robot files of the dh, mdh and urdf kinds: the shipped examples, evaluate, the CLI, bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.cli import main
from optdesign.errors import NotIdentifiableError, RobotFileError
from optdesign.models import BaseParameterModel, SerialModel
from optdesign.plan import Plan
from optdesign.io import example_path, load_example, load_robot

DATA = Path(str(example_path("ur5"))).parent
SPATIAL = ("puma560", "ur5", "ur5-mdh", "ur5-urdf")


def svd_rank(model, n=300, seed=21):
    q = model.random_poses(n, np.random.default_rng(seed))
    A = (model.weighted_jacobian(q) / model.param_scales).reshape(-1, model.n_params)
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0]))


@pytest.mark.parametrize("name", SPATIAL)
def test_shipped_robot_is_on_its_base_parameters(name):
    m = load_example(name)
    assert isinstance(m, BaseParameterModel) and isinstance(m.full, SerialModel)
    assert m.n_params == svd_rank(m.full) == svd_rank(m)
    assert m.n_joints == 6 and m.meas_names == ("x", "y", "z")
    assert np.allclose(m.noise_std, 5e-5)


def test_shipped_counts_and_same_arm():
    # one position marker: 27 for the complete UR5 descriptions (4R + 2P + 6 - 3), standard DH
    # 2 fewer for UR5 (parallel joints 2-3-4) and 1 fewer for the Puma 560 (parallel 2-3)
    counts = {n: load_example(n).n_params for n in SPATIAL}
    assert counts == {"ur5-urdf": 27, "ur5-mdh": 27, "ur5": 25, "puma560": 26}
    a, b, c = (load_example(n) for n in ("ur5", "ur5-urdf", "ur5-mdh"))
    q = a.random_poses(40, np.random.default_rng(0))
    assert np.allclose(a.measure(q), b.measure(q), atol=1e-12)
    assert np.allclose(a.measure(q), c.measure(q), atol=1e-12)


def test_puma_limits_are_corkes():
    m = load_example("puma560")
    assert np.allclose(np.degrees(m.lower), [-160, -45, -225, -110, -100, -266])
    assert np.allclose(np.degrees(m.upper), [160, 225, 45, 170, 100, 266])


@pytest.mark.parametrize("name", ["ur5", "puma560"])
def test_evaluate_random_plan(name):
    m = load_example(name)
    q = m.random_poses(30, np.random.default_rng(1))
    ev = optdesign.evaluate(m, Plan(q, m.joint_names), bounds=None)  # no computed bound
    assert ev.d_efficiency is None and ev.a_efficiency is None
    assert ev.params == m.param_names and np.all(np.isfinite(ev.std)) and np.isfinite(ev.log_det)
    # predicted std against a Monte-Carlo of least-squares identifications with the same noise
    rng = np.random.default_rng(2)
    Jw = m.weighted_jacobian(q).reshape(-1, m.n_params)
    runs = 4000
    est = np.linalg.lstsq(Jw, rng.normal(size=(Jw.shape[0], runs)), rcond=None)[0]
    # An empirical std of N normal draws is off by 1/sqrt(2N) relative (1.1 % here): every one of
    # the p ratios within 4 of those (measured worst 1.8 %), their mean within 3 / sqrt(p) of them
    ratio = est.std(axis=1) / ev.std
    se = 1 / np.sqrt(2 * runs)
    assert np.abs(ratio - 1).max() < 4 * se
    assert abs(ratio.mean() - 1) < 3 * se / np.sqrt(m.n_params)
    with pytest.raises(NotIdentifiableError):
        optdesign.evaluate(m.full, q)


def test_examples_command_lists_the_new_robots(capsys):
    assert main(["examples", "--json"]) == 0
    robots = json.loads(capsys.readouterr().out)["robots"]
    assert set(SPATIAL) <= set(robots)
    assert main(["examples"]) == 0
    out = capsys.readouterr().out
    assert "ur5-urdf" in out and "puma560" in out


def test_cli_evaluate_on_ur5(tmp_path, capsys):
    m = load_example("ur5")
    plan = tmp_path / "plan.csv"
    Plan(m.random_poses(20, np.random.default_rng(3)), m.joint_names, "ur5").to_csv(plan)
    assert main(["evaluate", str(DATA / "ur5.toml"), "--plan", str(plan), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["std"]) == 25
    # The relax method's certified bound for 20 poses (a random plan is far below it).
    assert 0 < res["d_efficiency"] < 1 and 0 < res["a_efficiency"] < 1


def test_toml_switches(tmp_path):
    text = (DATA / "ur5.toml").read_text()
    f = tmp_path / "r.toml"
    f.write_text(text.replace("identifiable = true", "identifiable = false"))
    m = load_robot(f)
    assert isinstance(m, SerialModel) and m.n_params == 6 + 24 + 3
    f.write_text(text.replace("identifiable = true", "identifiable = false").replace("base = true", "base = false")
                 .replace("tool = true", "tool = false"))
    assert load_robot(f).n_params == 24
    pose = text.replace('kind = "position"', 'kind = "pose"').replace("markers_m = [[0.05, 0.0, 0.03]]",
                                                                        "tool_xyz_m = [0, 0, 0.1]\nnoise_std_rad = 2e-5")
    f.write_text(pose)
    m = load_robot(f)
    assert m.meas_names == ("x", "y", "z", "rx", "ry", "rz") and m.n_params == 28
    assert np.allclose(m.noise_std, [5e-5] * 3 + [2e-5] * 3)
    # a prismatic joint takes joint_limits_m
    f.write_text(text.replace('alpha_deg = [90, 0, 0, 90, -90, 0]',
                              'alpha_deg = [90, 0, 0, 90, -90, 0]\njoint_types = ["revolute", "revolute", '
                              '"revolute", "revolute", "revolute", "prismatic"]\njoint_limits_m = [[0.0, 0.2]]')
                 .replace(", [-180, 180]]", "]"))
    m = load_robot(f)
    assert m.joint_types[-1] == "prismatic" and m.upper[-1] == 0.2


UR5_TOML = (DATA / "ur5.toml").read_text()
URDF_TOML = (DATA / "ur5-urdf.toml").read_text()
UR5_URDF = (DATA / "ur5.urdf").read_text()

BAD_DH = {
    "non-finite": (UR5_TOML.replace("d_m = [0.089159", "d_m = [nan"), "non-finite"),
    "lower > upper": (UR5_TOML.replace("[[-180, 180], [-180, 180]", "[[180, -180], [-180, 180]"),
                      "lower joint limit above upper"),
    "wrong length": (UR5_TOML.replace("a_m = [0.0, ", "a_m = ["), "d_m' must have 5"),
    "missing a_m": (UR5_TOML.replace("a_m =", "#"), "missing a_m"),
    "unknown key": (UR5_TOML.replace("d_m =", "dd_m ="), "unknown key"),
    "prismatic without limits": (UR5_TOML.replace(
        "alpha_deg = [90, 0, 0, 90, -90, 0]", 'alpha_deg = [90, 0, 0, 90, -90, 0]\njoint_types = '
        '["R", "R", "R", "R", "R", "P"]').replace(", [-180, 180]]", "]"), "need limits"),
    "bad measurement": (UR5_TOML.replace('kind = "position"', 'kind = "force"'), "position"),
    "bad marker": (UR5_TOML.replace("[[0.05, 0.0, 0.03]]", "[[0.05, 0.0]]"), "markers_m"),
    "negative noise": (UR5_TOML.replace("noise_std_m = 5e-5", "noise_std_m = -5e-5"), "noise_std_m"),
    "dbeta in standard DH": (UR5_TOML.replace("joint_names", "dbeta_joints = [3]\njoint_names"), "unknown key"),
    "bad switch": (UR5_TOML.replace("base = true", "base = 1"), "true or false"),
}
BAD_URDF = {
    "malformed XML": (URDF_TOML, UR5_URDF.replace("</robot>", ""), "well-formed"),
    "missing tip link": (URDF_TOML.replace('"tool0"', '"flange"'), UR5_URDF, "tip_link 'flange'"),
    "broken chain": (URDF_TOML.replace('"tool0"', '"base"').replace('"base_link"', '"wrist_1_link"'),
                     UR5_URDF, "no chain"),
    "no limits": (URDF_TOML, UR5_URDF.replace(
        '<limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>', "", 1),
        "no <limit"),
    "non-finite": (URDF_TOML, UR5_URDF.replace('xyz="0 0 0.39225"', 'xyz="0 0 inf"'), "non-finite"),
    "lower > upper": (URDF_TOML, UR5_URDF.replace(
        'lower="-3.141592653589793" upper="3.141592653589793" effort="28"',
        'lower="3.141592653589793" upper="-3.141592653589793" effort="28"', 1), "above upper"),
    "missing file": (URDF_TOML.replace('"ur5.urdf"', '"nothere.urdf"'), UR5_URDF, "cannot read"),
}


def _write(tmp_path, toml_text, urdf_text=None):
    f = tmp_path / "robot.toml"
    f.write_text(toml_text)
    if urdf_text is not None:
        (tmp_path / "ur5.urdf").write_text(urdf_text)
    plan = tmp_path / "plan.csv"
    Plan(np.zeros((30, 6))).to_csv(plan)
    return f, plan


@pytest.mark.parametrize("case", sorted(BAD_DH))
def test_bad_dh_file(tmp_path, capsys, case):
    text, match = BAD_DH[case]
    f, plan = _write(tmp_path, text)
    with pytest.raises(RobotFileError, match=match):
        load_robot(f)
    assert main(["evaluate", str(f), "--plan", str(plan)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("optdesign evaluate: error:")


@pytest.mark.parametrize("case", sorted(BAD_URDF))
def test_bad_urdf_file(tmp_path, capsys, case):
    text, urdf, match = BAD_URDF[case]
    f, plan = _write(tmp_path, text, urdf)
    with pytest.raises(RobotFileError, match=match):
        load_robot(f)
    assert main(["evaluate", str(f), "--plan", str(plan)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match.split()[0] in err


def test_urdf_file_pose_and_limit_override(tmp_path):
    import shutil

    shutil.copy(DATA / "ur5.urdf", tmp_path / "ur5.urdf")
    f = tmp_path / "r.toml"
    f.write_text(URDF_TOML.replace('kind = "position"', 'kind = "pose"')
                 .replace("markers_m = [[0.05, 0.0, 0.03]]", "tool_xyz_m = [0, 0, 0.1]")
                 .replace('tip_link = "tool0"', 'tip_link = "tool0"\njoint_limits_deg = ' + str([[-90, 90]] * 6)))
    m = load_robot(f)
    assert m.n_params == 30  # 4R + 2P + 6 for a complete 6R model with pose measurement
    assert np.allclose(m.lower, -np.pi / 2) and np.allclose(m.upper, np.pi / 2)
    assert m.joint_names[0] == "shoulder_pan_joint"


def test_models_pickle_without_their_casadi_cache():
    import pickle

    ca = pytest.importorskip("casadi")
    m = load_example("ur5-urdf")
    m.symbolic_jacobian(ca.SX.sym("q", 6))  # fills the cache
    m2 = pickle.loads(pickle.dumps(m))
    q = m.random_poses(3, np.random.default_rng(4))
    assert np.array_equal(m2.jacobian(q), m.jacobian(q))
    assert np.allclose(np.array(m2.symbolic_jacobian(ca.DM(q[0]))), m.jacobian(q[:1])[0], atol=1e-12)
