"""``optdesign identify`` on files: the shipped example, outliers, several markers, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign._synthetic_measurements import EXAMPLES, perturbed_robot, write_examples
from optdesign.cli import main
from optdesign.formats.measurements import measurements_csv
from optdesign.models import Measurement
from optdesign.models.dh import dh_model
from optdesign.models.identifiability import identifiable_model

DATA = Path(optdesign.__file__).parent / "data" / "measurements"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_shipped_measurements_regenerate_identically(tmp_path):
    for p in write_examples(tmp_path):
        assert p.read_text() == (DATA / p.name).read_text(), p.name
    assert sorted(p.stem for p in DATA.glob("*.csv")) == sorted(EXAMPLES)


def test_identify_the_shipped_example_then_design_more_poses_at_the_identified_geometry(tmp_path, capsys,
                                                                                      monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "identify", "ur5", "--measurements", "ur5-measured", "--validate",
                         "ur5-held-out", "--out", "cal.toml", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["status"] == "converged" and d["n_poses"] == 30 and d["calibrated_file"] == "cal.toml"
    v = d["validation"]
    assert v["after_rms_m"] < 5e-5 < 1e-3 < v["before_rms_m"]   # 20 um noise; mm errors before
    # the identified deviations are the truth's base parameters within a few std
    truth = perturbed_robot(optdesign.load_example("ur5"), seed=0)
    model = optdesign.load_example("ur5")
    true_base = dict(zip(model.param_names, model.base_params(truth.params)))
    for name, val in d["params"].items():
        if name in true_base and not name.startswith("dtheta_1"):
            assert abs(val - true_base[name]) < 5 * d["std_aposteriori"][name] + 1e-9, name
    code, out, err = run(capsys, "solve", "cal.toml", "--measured", str(DATA / "ur5-measured.csv"),
                         "--poses", "5", "--method", "exchange", "--seed", "0")
    assert code == 0, err
    assert "poses (5)" in out


def test_an_outlier_is_flagged_with_its_pose_and_a_robust_loss_resists_it(tmp_path, capsys):
    model = optdesign.load_example("ur5")
    truth = perturbed_robot(model, seed=5)
    rng = np.random.default_rng(6)
    q = model.random_poses(30, rng)
    y = truth.measure(q, rng)
    y[7, 1] += 2e-3   # a 2 mm blunder on pose 8
    meas = tmp_path / "m.csv"
    meas.write_text(measurements_csv(model.joint_names, q, y, robot="ur5"))
    code, out, err = run(capsys, "identify", "--example", "ur5", "--measurements", str(meas), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [o["pose"] for o in d["outliers"]] == [8] and d["outliers"][0]["coordinate"] == "y"
    q_h = model.random_poses(100, rng)
    y_h = truth.measure(q_h)
    plain = optdesign.identify(model, (q, y))
    robust = optdesign.identify(model, (q, y), loss="soft_l1", f_scale=3.0)
    err_plain = np.sqrt(np.mean((plain.predict(q_h) - y_h) ** 2))
    err_robust = np.sqrt(np.mean((robust.predict(q_h) - y_h) ** 2))
    assert err_robust < 0.7 * err_plain


def test_several_markers_with_unseen_ones_and_the_file_as_a_plan(tmp_path):
    full = dh_model([0.3, 0.25, 0.1], [np.pi / 2, 0, np.pi / 2], [0.2, 0.0, 0.05], name="arm3",
                    measurement=Measurement(markers=[[0.05, 0.02, 0.03], [-0.04, 0.05, 0.0]],
                                            noise_std_m=2e-5))
    model = identifiable_model(full)
    truth = perturbed_robot(model, seed=1)
    rng = np.random.default_rng(2)
    q = model.random_poses(20, rng)
    y = truth.measure(q)
    y[3, 3:] = np.nan          # marker 2 hidden at pose 4
    path = tmp_path / "m.csv"
    path.write_text(measurements_csv(model.joint_names, q, y, robot="arm3"))
    res = optdesign.identify(model, path)
    assert res.n_poses == 20 and res.n_coordinates == 20 * 6 - 3
    assert res.residual_max_m < 1e-9
    plan = optdesign.load_plan(path)   # a measurement file reads as the plan of its poses
    assert plan.n_poses == 20 and np.allclose(plan.q, q, atol=0, rtol=1e-15)


def _meas(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "meas.csv"
    p.write_text(text)
    return p


UR5_HEAD = "shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3"


def _good_rows(n: int, seed: int = 0) -> str:
    model = optdesign.load_example("ur5")
    q = model.random_poses(n, np.random.default_rng(seed))
    return measurements_csv(model.joint_names, q, perturbed_robot(model, 0).measure(q), robot="ur5")


def _scaled(text: str, k: float) -> str:
    """The same file with the measured positions multiplied by ``k`` (millimetres under x_m)."""
    lines = text.splitlines()
    out = []
    for line in lines:
        if line.startswith("#") or line.startswith("shoulder"):
            out.append(line)
            continue
        v = line.split(",")
        out.append(",".join(v[:6] + [repr(float(x) * k) for x in v[6:]]))
    return "\n".join(out) + "\n"


def _two_joints_rows(n: int) -> str:
    """Real UR5 measurements where only the first two joints move: too little to identify the rest."""
    model = optdesign.load_example("ur5")
    q = np.zeros((n, 6))
    q[:, :2] = np.random.default_rng(1).uniform(-2, 2, (n, 2))
    return measurements_csv(model.joint_names, q, perturbed_robot(model, 0).measure(q), robot="ur5")


def _other_robot_rows(n: int) -> str:
    """Puma 560 measurements under the UR5's joint names (no robot line)."""
    puma = optdesign.load_example("puma560")
    q = puma.random_poses(n, np.random.default_rng(0))
    ur5 = optdesign.load_example("ur5")
    return measurements_csv(ur5.joint_names, q, puma.measure(q)[:, :3] + 1.0)


@pytest.mark.parametrize("make, what", [
    (lambda: _good_rows(30).replace("x_m", "x_mm"), "unknown column(s) x_mm"),
    (lambda: _good_rows(30).replace("wrist_3,", "tool_roll,", 1), "unknown column(s) tool_roll"),
    (lambda: _good_rows(30).replace("# robot: ur5", "# robot: puma560"), "of robot 'puma560'"),
    (lambda: UR5_HEAD + ",x_m,y_m,z_m\n" + "0,0,0,0,0,0,nan,0,0\n" * 3, "non-finite"),
    (lambda: _good_rows(8), "measure at least"),
    (lambda: _two_joints_rows(40), "identify only"),
    (lambda: UR5_HEAD + ",x_m,y_m\n0,0,0,0,0,0,1,2\n", "missing measured column"),
    (lambda: _scaled(_good_rows(30), 1000.0), "in other units than metres"),
    (lambda: _other_robot_rows(30), "of another robot"),
    (lambda: UR5_HEAD + ",marker,x_m,y_m,z_m\n0,0,0,0,0,0,2,1,2,3\n", "marker 2 is not one of 1..1"),
    (lambda: UR5_HEAD + ",x_m,y_m,z_m,rx_rad,ry_rad,rz_rad\n0,0,0,0,0,0,1,2,3,0,0,0\n", "pose measurement"),
])
def test_bad_measurements_exit_2_in_one_line_and_leave_the_output(tmp_path, capsys, make, what):
    meas = _meas(tmp_path, make())
    out = tmp_path / "cal.toml"
    out.write_text("keep\n")
    code, _, err = run(capsys, "identify", "--example", "ur5", "--measurements", str(meas), "--out", str(out))
    assert code == 2, err
    assert what in err and len(err.strip().splitlines()) == 1, err
    assert out.read_text() == "keep\n"


def test_api_bad_input_raises_invalid_input_error(tmp_path):
    meas = _meas(tmp_path, _good_rows(30).replace("z_m", "h_m"))
    with pytest.raises(optdesign.InvalidInputError, match=r"unknown column\(s\) h_m"):
        optdesign.identify("ur5", meas)
    with pytest.raises(optdesign.InvalidInputError, match="loss"):
        optdesign.identify("ur5", meas, loss="l3")
    with pytest.raises(optdesign.InvalidInputError, match="does not exist"):
        optdesign.identify("ur5", tmp_path / "nowhere.csv")
    with pytest.raises(optdesign.InvalidInputError, match="coincide"):   # one pose 20 times
        optdesign.identify("paper-6dof", (np.zeros((20, 6)), np.zeros((20, 2))))


def test_urdf_robots_are_written_back_as_a_corrected_urdf(tmp_path, capsys):
    from optdesign.io.calibration import calibration_of, device_matrix

    model = optdesign.load_example("ur5-urdf")
    truth = perturbed_robot(model, seed=2)
    q = model.random_poses(40, np.random.default_rng(0))
    y = truth.measure(q, np.random.default_rng(1))
    meas = _meas(tmp_path, measurements_csv(model.joint_names, q, y, robot=model.name))
    out = tmp_path / "cal.toml"
    code, _, err = run(capsys, "identify", "--example", "ur5-urdf", "--measurements", str(meas), "--out", str(out))
    assert code == 0, err
    assert (tmp_path / "cal.urdf").is_file()
    cal = optdesign.load_robot(out)
    D = device_matrix(calibration_of(out))
    res = optdesign.identify(model, meas)
    assert np.max(np.abs(cal.measure(q) @ D[:3, :3].T + D[:3, 3] - res.predict(q))) < 1e-9
