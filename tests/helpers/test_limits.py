"""The work limits (optdesign.limits): every size a user gives is checked before any work.

Each over-limit case ends in one InvalidInputError line that names the value, the limit and
the constant; the CLI makes it one stderr line and exit code 2. The limits are made
small with ``monkeypatch`` where the real limit would make the old, unbounded code path
expensive, so that the expected failures stay cheap.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from optdesign import design, load_example, load_plan, load_robot
from optdesign import limits
from optdesign.cli import main
from optdesign.errors import InvalidInputError
from optdesign.limits import LIMITS, check_limit, read_text_capped

def one_line_cli_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    try:
        code = main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


# -- the helpers --------------------------------------------------------------------------------
def test_every_limit_is_a_documented_positive_int() -> None:
    src = open(limits.__file__).read()
    for name in LIMITS:
        value = getattr(limits, name)
        assert isinstance(value, int) and value > 0
        assert f'{name}: int = ' in src and name in limits.__all__
        # The docstring right under the constant gives the reason (a measured cost or a use).
        after = src.split(f"{name}: int = ", 1)[1].splitlines()[1]
        assert after.startswith('"""'), name


def test_check_limit_passes_at_the_limit_and_fails_one_above() -> None:
    assert check_limit(limits.MAX_POSES, "MAX_POSES", "the 'poses' parameter", "design") == limits.MAX_POSES
    with pytest.raises(InvalidInputError) as e:
        check_limit(limits.MAX_POSES + 1, "MAX_POSES", "the 'poses' parameter", "design")
    msg = str(e.value)
    assert "\n" not in msg
    assert f"{limits.MAX_POSES + 1:,}" in msg and f"{limits.MAX_POSES:,}" in msg
    assert msg.startswith("design: the 'poses' parameter") and "MAX_POSES" in msg


def test_check_limit_reads_the_limit_at_call_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "MAX_PLOT_GRID", 10)
    with pytest.raises(InvalidInputError, match="limit of 10 "):
        check_limit(11, "MAX_PLOT_GRID", "--grid", "plot")


def test_read_text_capped_stops_reading_dev_zero() -> None:
    # /dev/zero has no size; without the cap the read only ends when memory does.
    with pytest.raises(InvalidInputError, match="MAX_ROBOT_FILE_BYTES") as e:
        read_text_capped("/dev/zero", "MAX_ROBOT_FILE_BYTES", "robot file '/dev/zero'", "load_robot")
    assert "\n" not in str(e.value)


def test_read_text_capped_reads_a_file_at_the_limit(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "MAX_PLAN_FILE_BYTES", 8)
    (tmp_path / "a").write_text("12345678")
    (tmp_path / "b").write_text("123456789")
    assert read_text_capped(tmp_path / "a", "MAX_PLAN_FILE_BYTES", "plan", "load_plan") == "12345678"
    with pytest.raises(InvalidInputError, match="larger than the limit of 8 bytes"):
        read_text_capped(tmp_path / "b", "MAX_PLAN_FILE_BYTES", "plan", "load_plan")


# -- the sites applied here ---------------------------------------------------------------------
def test_accuracy_map_grid_is_bounded(paper6, paper6_plan) -> None:
    from optdesign.plot import accuracy_map

    with pytest.raises(InvalidInputError, match="MAX_PLOT_GRID"):
        accuracy_map(paper6, paper6_plan, grid=100_000)


def test_cli_plot_grid_is_bounded(tmp_path, capsys) -> None:
    err = one_line_cli_error(["plot", "map", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--grid", "100000", "--out", str(tmp_path / "m.png")], capsys)
    assert "100,000" in err and "MAX_PLOT_GRID" in err
    assert not (tmp_path / "m.png").exists()


def test_simulate_runs_are_bounded(paper6, paper6_plan) -> None:
    from optdesign.simulate import simulate

    with pytest.raises(InvalidInputError, match="MAX_SIMULATE_RUNS"):
        simulate(paper6, paper6_plan, runs=limits.MAX_SIMULATE_RUNS + 1)
    with pytest.raises(InvalidInputError, match="MAX_SIMULATE_WORKSPACE"):
        simulate(paper6, paper6_plan, runs=2, workspace=limits.MAX_SIMULATE_WORKSPACE + 1)


def test_cli_simulate_runs_are_bounded(capsys) -> None:
    err = one_line_cli_error(["simulate", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--runs", "1000000000"], capsys)
    assert "MAX_SIMULATE_RUNS" in err and "--runs" in err  # the CLI's own check, before any loading
    err = one_line_cli_error(["simulate", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--workspace", "1000000000"], capsys)
    assert "MAX_SIMULATE_WORKSPACE" in err and "--workspace" in err


def test_pattern_plan_pose_count_is_bounded_before_the_reachability_loop() -> None:
    from optdesign.patterns import pattern_plan

    # 10^9 used to spin in the reachability loop (a 10^9-bit integer grown count by count).
    with pytest.raises(InvalidInputError, match="MAX_POSES"):
        pattern_plan(load_example("paper-6dof"), 1_000_000_000)
    with pytest.raises(InvalidInputError, match="MAX_POSES"):
        pattern_plan(load_example("paper-6dof"), reach_limit=1_000_000_000)


def test_cli_pattern_pose_count_is_bounded(capsys) -> None:
    err = one_line_cli_error(["pattern", "--example", "paper-6dof", "--poses", "1000000000"], capsys)
    assert "MAX_POSES" in err and err.startswith("optdesign pattern: error: pattern: ") and "solve" not in err


@pytest.mark.parametrize("poses, limit", [("6..1000000000", "MAX_SWEEP_COUNTS"),
                                          ("6..1000000000:1000", "MAX_SWEEP_COUNTS"),
                                          ("1000000000", "MAX_POSES"),
                                          ("12,20,1000000", "MAX_POSES")])
def test_cli_solve_pose_sweeps_are_bounded(poses: str, limit: str, capsys) -> None:
    err = one_line_cli_error(["solve", "--example", "paper-2dof", "--poses", poses], capsys)
    assert limit in err


def test_cli_solve_small_sweep_still_parses() -> None:
    from optdesign.cli.solve import parse_poses

    assert parse_poses("6..12:3") == [6, 9, 12]
    assert parse_poses("4,5") == [4, 5]
    assert len(parse_poses(f"1..{limits.MAX_SWEEP_COUNTS}")) == limits.MAX_SWEEP_COUNTS


# -- the sites in the robot files, plans and candidate designers ---------------------------------
def _planar_file(tmp_path, n: int, extra: str = "") -> str:
    path = tmp_path / f"p{n}.toml"
    path.write_text(textwrap.dedent(f"""\
        [robot]
        name = "p{n}"
        kind = "planar"
        link_lengths_m = {[0.3] * n}
        """) + extra)
    return str(path)


def test_robot_toml_file_size_is_bounded(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_ROBOT_FILE_BYTES", 100)
    path = _planar_file(tmp_path, 2, "# " + "x" * 200 + "\n")
    with pytest.raises(InvalidInputError, match="MAX_ROBOT_FILE_BYTES"):
        load_robot(path)


def test_urdf_file_size_is_bounded(tmp_path, monkeypatch) -> None:
    from optdesign.io import example_path

    monkeypatch.setattr(limits, "MAX_ROBOT_FILE_BYTES", 1000)  # the shipped ur5.urdf is larger
    toml = example_path("ur5-urdf").read_text()
    urdf = example_path("ur5-urdf").with_name("ur5.urdf")
    path = tmp_path / "r.toml"
    path.write_text(toml.replace('"ur5.urdf"', repr(str(urdf)).replace("'", '"')))
    with pytest.raises(InvalidInputError, match="MAX_ROBOT_FILE_BYTES"):
        load_robot(path)


def test_planar_link_count_is_bounded(tmp_path, capsys) -> None:
    # 60 links made auto build an IPOPT problem past 4.6 GB.
    with pytest.raises(InvalidInputError, match="MAX_JOINTS"):
        load_robot(_planar_file(tmp_path, 60))
    err = one_line_cli_error(["solve", _planar_file(tmp_path, limits.MAX_JOINTS + 1)], capsys)
    assert f"is {limits.MAX_JOINTS + 1}, over the limit of {limits.MAX_JOINTS}" in err


def test_serial_joint_count_is_bounded(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_JOINTS", 5)
    with pytest.raises(InvalidInputError, match="MAX_JOINTS"):
        load_example("ur5")  # 6 joints


def test_a_robot_of_max_joints_links_loads(tmp_path) -> None:
    model = load_robot(_planar_file(tmp_path, limits.MAX_JOINTS))
    assert model.n_joints == limits.MAX_JOINTS


def test_identifiable_poses_is_bounded(tmp_path, monkeypatch) -> None:
    from optdesign.io import example_path

    monkeypatch.setattr(limits, "MAX_IDENTIFIABLE_POSES", 300)
    text = example_path("ur5").read_text()
    assert text.count("[parameters]\n") == 1
    path = tmp_path / "ur5.toml"
    path.write_text(text.replace("[parameters]\n", "[parameters]\nidentifiable_poses = 301\n"))
    with pytest.raises(InvalidInputError, match="MAX_IDENTIFIABLE_POSES"):
        load_robot(path)


def test_n_candidates_is_bounded(monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_CANDIDATES", 100)
    with pytest.raises(InvalidInputError, match="^method 'exchange': the 'n_candidates' option .*MAX_CANDIDATES"):
        design(load_example("paper-2dof"), poses=4, method="exchange", n_candidates=101)
    from optdesign import select_continuous

    # named after the public function, not the internal pose generator
    with pytest.raises(InvalidInputError, match="^select_continuous: the 'n_candidates' parameter .*MAX_CANDIDATES"):
        select_continuous(lambda q: np.ones((len(np.atleast_2d(q)), 1, 2)), [-1], [1], 3, n_candidates=101)


def test_design_pose_count_is_bounded(monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_POSES", 50)
    with pytest.raises(InvalidInputError, match="MAX_POSES"):
        design(load_example("ur5"), poses=51, method="exchange")


def test_plan_rows_are_bounded(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_PLAN_ROWS", 5)
    path = tmp_path / "plan.csv"
    np.savetxt(path, np.zeros((6, 2)), delimiter=",", header="q1,q2", comments="")
    with pytest.raises(InvalidInputError, match="MAX_PLAN_ROWS"):
        load_plan(path)


def test_plan_file_size_is_bounded(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_PLAN_FILE_BYTES", 20)
    path = tmp_path / "plan.csv"
    np.savetxt(path, np.zeros((6, 2)), delimiter=",", header="q1,q2", comments="")
    with pytest.raises(InvalidInputError, match="MAX_PLAN_FILE_BYTES"):
        load_plan(path)


def test_simulate_worker_count_is_bounded(paper6, paper6_plan, capsys) -> None:
    from optdesign.simulate import simulate

    # --jobs 100000 --runs 100000 started a process for each of the 2,000 chunks.
    with pytest.raises(InvalidInputError, match="'n_jobs' parameter is 65, over the limit of 64 .*MAX_JOBS"):
        simulate(paper6, paper6_plan, runs=2, n_jobs=limits.MAX_JOBS + 1)
    err = one_line_cli_error(["simulate", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--jobs", "100000"], capsys)
    assert "MAX_JOBS" in err and "--jobs" in err


def test_target_search_pose_count_is_bounded(monkeypatch, capsys) -> None:
    # --max-poses 100000000 let the search design ever larger plans (thousands of poses) first.
    from optdesign import fewest_poses

    monkeypatch.setattr(limits, "MAX_POSES", 50)
    with pytest.raises(InvalidInputError, match="'max_poses' parameter is 51, over the limit of 50 .*MAX_POSES"):
        fewest_poses("paper-2dof", 2e-4, method="exchange", max_poses=51)
    err = one_line_cli_error(["solve", "--example", "ur5", "--target-std-mm", "0.01", "--max-poses", "51"], capsys)
    assert "--max-poses" in err and "MAX_POSES" in err
