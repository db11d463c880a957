"""Plan files a spreadsheet or Python's csv module reads as they are (--plain) and at a readable
precision (--rounded) that changes no verdict."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.cli import main


def test_a_plain_csv_is_header_and_rows_and_its_sidecar_keeps_the_robot(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.csv"
    assert main(["solve", "--example", "ur5", "--poses", "12", "--method", "exchange", "--out", str(out),
                 "--plain", "--json"]) == 0
    designed = np.array(json.loads(capsys.readouterr().out)["q"])
    rows = list(csv.reader(out.read_text().splitlines()))
    assert rows[0] == list(optdesign.load_example("ur5").joint_names) and len(rows) == 13
    assert np.array_equal(np.array(rows[1:], dtype=float), designed)  # exact: repr round-trips
    side = json.loads((tmp_path / "p.meta.json").read_text())
    assert side["robot"] == "ur5" and side["units"] == "rad"
    plan = optdesign.load_plan(out)
    assert plan.robot == "ur5"  # so a plan for another robot is still caught
    assert main(["evaluate", "--example", "puma560", "--plan", str(out)]) == 2
    assert "(a plan of robot 'ur5')" in capsys.readouterr().err


def test_plain_is_refused_for_other_formats_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "--example", "ur5", "--out", str(tmp_path / "p.json"), "--plain"]) == 2
    err = capsys.readouterr().err
    assert "--plain is for CSV" in err and err.count("\n") == 1 and not list(tmp_path.iterdir())


@pytest.mark.parametrize("robot, degrees", [("ur5-cell", False), ("ur5-cell", True), ("paper-6dof", True)])
def test_rounded_plans_keep_every_verdict_and_the_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                          robot: str, degrees: bool) -> None:
    out = tmp_path / "p.csv"
    argv = ["solve", "--example", robot, "--poses", "12", "--method", "exchange", "--seed", "0", "--json",
            "--out", str(out), "--rounded"] + (["--degrees"] if degrees else [])
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    values = np.array([r for r in csv.reader(l for l in out.read_text().splitlines() if not l.startswith("#"))][1:],
                      dtype=float)
    step = 1e-3 if degrees else 1e-6
    assert np.allclose(values / step, np.round(values / step), atol=1e-6)  # the precision written
    model = optdesign.load_example(robot)
    plan = optdesign.load_plan(out)
    q = plan.check_for(model)  # inside the joint limits (never rounded across one)
    assert np.all(q >= model.lower - 1e-12) and np.all(q <= model.upper + 1e-12)
    assert np.max(np.abs(q - np.array(d["q"]))) <= (np.radians(step) if degrees else step)
    ev = optdesign.evaluate(model, plan)
    if model.cell is not None:
        assert bool(np.all(model.cell.feasible(model, q)))
    assert ev.d_efficiency == pytest.approx(d["d_efficiency"], rel=1e-5)
    std = np.array(list(d["std"].values()) if isinstance(d["std"], dict) else d["std"])
    assert np.allclose(ev.std, std, rtol=1e-4)


def test_rounding_never_crosses_a_joint_limit() -> None:
    model = optdesign.load_example("paper-6dof")  # limits such as -140 deg are not on the 1e-6 rad grid
    q = np.vstack([model.lower, model.upper])
    for degrees in (False, True):
        r = optdesign.Plan(q, model.joint_names).rounded(model, degrees).q
        assert np.all(r >= model.lower - 1e-9) and np.all(r <= model.upper + 1e-9)
    assert np.any(np.round(model.lower, 6) < model.lower)  # the plain rounding would have crossed
