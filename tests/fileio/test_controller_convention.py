"""Plans written in the controller's joint convention ([controller] joint_sign, controller_offset_deg)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import load_plan, load_robot
from optdesign.errors import PlanError, RobotFileError
from optdesign.io.controller import save_controller_plan

SHIPPED = Path(optdesign.__file__).resolve().parent / "data" / "robots"
TABLE = "\n[controller]\njoint_sign = [1, -1, -1, 1, -1, 1]\ncontroller_offset_deg = [0, 90, 0, 0, 0, 180]\n"


def _robot(tmp_path: Path, extra: str = TABLE) -> Path:
    path = tmp_path / "irb120.toml"
    path.write_text((SHIPPED / "irb120.toml").read_text() + extra)
    return path


def test_the_controller_csv_is_sign_times_q_plus_offset(tmp_path: Path) -> None:
    model = load_robot(_robot(tmp_path))
    plan = optdesign.Plan(q=model.random_poses(12, np.random.default_rng(0)), joint_names=model.joint_names)
    out = save_controller_plan(plan, model, tmp_path / "program.csv")
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# convention: controller") and "joint_sign" in lines[1]
    rows = list(csv.reader([ln for ln in lines if not ln.startswith("#")]))
    assert rows[0] == [f"{n}_controller_deg" for n in model.joint_names]
    got = np.array(rows[1:], dtype=float)
    sign, offset = np.array([1, -1, -1, 1, -1, 1]), np.array([0, 90, 0, 0, 0, 180])
    np.testing.assert_allclose(got, sign * np.degrees(plan.q) + offset, rtol=0, atol=1e-8)
    # round trip through the convention; its columns are not the model's joints (nor degrees of them)
    np.testing.assert_allclose(model.controller.from_controller(np.radians(got)), plan.q, atol=1e-10)
    try:
        back = load_plan(out)
    except PlanError:
        return
    assert set(back.joint_names).isdisjoint(model.joint_names)


@pytest.mark.parametrize("extra, match", [
    ("\n[controller]\njoint_sign = [1, 2, 1, 1, 1, 1]\n", "must be 1 or -1"),
    ("\n[controller]\njoint_sign = [1, 1]\n", "list of 6 numbers"),
    ("\n[controller]\noffset_deg = [0, 0, 0, 0, 0, 0]\n", r"unknown key\(s\) offset_deg in \[controller\]"),
    ("\n[controller]\ncontroller_offset_m = [0, 0, 0.1, 0, 0, 0]\n", "must be 0 for the revolute joints"),
])
def test_bad_controller_tables_are_one_line(tmp_path: Path, extra: str, match: str) -> None:
    with pytest.raises(RobotFileError, match=match) as e:
        load_robot(_robot(tmp_path, extra))
    assert "\n" not in str(e.value)
