"""``optdesign solve --measured / --criterion I --task / --target-*`` (issue 12), CLI edges."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.cli import main


def run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("seq")
    m2, m6 = optdesign.load_example("paper-2dof"), optdesign.load_example("paper-6dof")
    rng = np.random.default_rng(0)
    out = {}
    for name, model, k in (("done", m2, 2), ("task", m2, 5), ("other", m6, 2)):
        p = d / f"{name}.csv"
        optdesign.io.save_plan(optdesign.Plan(model.random_poses(k, rng), model.joint_names,
                                              model.name), p)
        out[name] = str(p)
    far = d / "far.csv"
    far.write_text("q1,q2\n10.0,0.0\n")
    out["far"] = str(far)
    empty = d / "empty.csv"
    empty.write_text("q1,q2\n")
    out["empty"] = str(empty)
    return out


def test_measured_json_is_the_total_information(files, capsys):
    code, out, _ = run(["solve", "--example", "paper-2dof", "--measured", files["done"],
                        "--poses", "1", "--method", "exchange", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    model = optdesign.load_example("paper-2dof")
    q0 = optdesign.load_plan(files["done"]).q
    M = C.information_matrix(model.weighted_jacobian(np.vstack([q0, np.array(d["q"])])))
    assert d["n_poses"] == 1
    assert d["log_det"] == pytest.approx(C.log_det(M), rel=1e-9)
    assert d["prior_source"] == "2 measured poses"
    assert d["bound_source"] == "augmentation (prior information fixed)"


def test_criterion_i_reports_task_rms(files, capsys):
    code, out, _ = run(["solve", "--example", "paper-2dof", "--criterion", "I", "--task",
                        files["task"], "--poses", "3", "--method", "exchange"], capsys)
    assert code == 0 and "RMS task error" in out


def test_target_sweep_text_and_not_reached(capsys):
    code, out, _ = run(["solve", "--example", "paper-6dof", "--target-std-mm", "0.026",
                        "--max-poses", "40"], capsys)
    assert code == 0
    assert "15 poses meet the target; 14 do not." in out
    code, out, err = run(["solve", "--example", "paper-6dof", "--target-std-mm", "0.001",
                          "--max-poses", "12", "--method", "exchange"], capsys)
    assert code == 1 and len(err.splitlines()) == 1 and "No plan of up to 12 poses" in err


@pytest.mark.parametrize("extra", [
    ["--measured", "other"], ["--measured", "far"], ["--measured", "empty"],
    ["--criterion", "I", "--task", "empty"], ["--target-std-mm", "0"],
    ["--target-std-mdeg", "-2"], ["--target-rms-mm", "nan"],
])
def test_bad_input_one_line_exit_2(extra, files, capsys):
    argv = ["solve", "--example", "paper-2dof", "--method", "exchange"]
    argv += [files.get(a, a) for a in extra]
    if not any(a.startswith("--target") for a in extra):
        argv += ["--poses", "2"]
    code, out, err = run(argv, capsys)
    assert code == 2 and out == "", err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_d_plan_reports_its_rms_error_over_the_task_poses(files, capsys):
    from optdesign.evaluation import position_error_rms

    code, out, _ = run(["solve", "--example", "paper-2dof", "--task", files["task"], "--poses", "3",
                        "--method", "exchange", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    model = optdesign.load_example("paper-2dof")
    M = C.information_matrix(model.weighted_jacobian(np.array(d["q"])))
    rho = position_error_rms(model, np.linalg.inv(M), optdesign.load_plan(files["task"]).q)
    assert d["criterion"] == "D"
    assert d["task_rms_m"] == pytest.approx(float(np.sqrt(np.mean(rho ** 2))), rel=1e-9)


@pytest.mark.parametrize("table", [
    "length_std_mm = 0.5\nangle_std_deg = 0.1\n[prior.std_m]\nnope = 0.001",
    "length_std_mm = 0\nangle_std_deg = 0.1", "length_std_mm = nan\nangle_std_deg = 0.1",
    "length_std_mm = 0.5\nangle_std_deg = -inf", "length_std_mm = 0.5"])
def test_bad_prior_table_one_line_exit_2(table, tmp_path, capsys):
    src = optdesign.io.examples.example_path("paper-2dof").read_text()
    robot = tmp_path / "r.toml"
    robot.write_text(f"{src}\n[prior]\n{table}\n")
    code, out, err = run(["solve", str(robot), "--method", "exchange", "--poses", "2"], capsys)
    assert code == 2 and out == "", err
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "[prior]" in err
