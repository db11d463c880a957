"""The I/O layer: set-up tables and their registry, table checks, atomic writes, units at the edges."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import InvalidInputError, Plan, PlanError, RobotFileError, load_example, load_robot
from optdesign.io import atomic_write, load_plan, robot_files, save_plan
from optdesign.formats.plan_formats import write_csv, write_json
from optdesign.models import identifiable_model

PLANAR = """
[robot]
name = "r"
kind = "planar"
link_lengths_m = [1.0, 0.5]
joint_limits_deg = [[-90, 90], [0, 180]]
[measurement]
noise_std_m = 2e-4
"""

# A stand-in for optdesign.cell: records what the loader hands it.
SETUP_MODULE = '''
CALLS = []

class Cell(tuple):
    def feasible(self, model, q):
        return [True] * len(q)


def parse_constraints(table, model, where):
    CALLS.append((dict(table), model.name, where))
    return Cell(("cell", table["z_min_m"]))

def parse_motion(table, model, where):
    return ("motion", table["speed"])
'''


# -- contract 1: the set-up carried by the model ---------------------------------------------------
class _Cell:
    """The least a cell offers (``feasible``); named so that a test can tell two apart."""

    def __init__(self, name: str) -> None:
        self.name = name

    def feasible(self, model, q):  # noqa: ANN001, ANN201
        return np.ones(len(np.atleast_2d(q)), bool)

    def __eq__(self, other: object) -> bool:
        return other == self.name if isinstance(other, str) else NotImplemented

    __hash__ = None  # type: ignore[assignment]


def test_with_setup_copies_and_keeps_the_kinematics():
    m = load_example("paper-2dof")
    c = m.with_setup(cell=_Cell("C"))
    assert (c.cell, c.motion, m.cell, m.motion) == ("C", None, None, None) and type(c) is type(m)
    both = c.with_setup(motion="M")  # an argument not given is kept
    assert (both.cell, both.motion) == ("C", "M")
    assert both.with_setup(cell=None).cell is None
    q = m.random_poses(5, 1)
    assert np.array_equal(both.jacobian(q), m.jacobian(q))


def test_base_parameter_model_keeps_and_forwards_the_setup():
    full = load_example("ur5").full.with_setup(cell=_Cell("C"), motion="M")
    wrapped = identifiable_model(full)
    assert (wrapped.cell, wrapped.motion) == ("C", "M")      # from the wrapped model
    over = wrapped.with_setup(cell=_Cell("C2"))
    assert (over.cell, over.motion, wrapped.cell) == ("C2", "M", "C")
    q = full.random_poses(4, 2)
    assert np.array_equal(over.jacobian(q), wrapped.jacobian(q))


# -- contract 2: optional tables, parsed only when present --------------------------------------------
@pytest.fixture
def setup_module(tmp_path, monkeypatch):
    (tmp_path / "fake_setup_mod.py").write_text(SETUP_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(robot_files.EXTRA_TABLES, "constraints", "fake_setup_mod:parse_constraints")
    monkeypatch.setitem(robot_files.EXTRA_TABLES, "motion", "fake_setup_mod:parse_motion")
    yield
    sys.modules.pop("fake_setup_mod", None)


def test_extra_tables_are_parsed_and_attached(tmp_path, setup_module):
    p = tmp_path / "r.toml"
    p.write_text(PLANAR)
    assert load_robot(p).cell is None and "fake_setup_mod" not in sys.modules  # no table: no import
    p.write_text(PLANAR + "[constraints]\nz_min_m = 0.1\n[motion]\nspeed = 2.0\n")
    m = load_robot(p)
    assert (m.cell, m.motion) == (("cell", 0.1), ("motion", 2.0))
    calls = sys.modules["fake_setup_mod"].CALLS
    assert calls == [({"z_min_m": 0.1}, "r", f"{p} [constraints]")]


def test_extra_tables_reach_identifiable_spatial_models(tmp_path, setup_module):
    # the shipped file's own [motion] table is not the fake module's format: leave it out
    text = (Path(str(optdesign.io.example_path("ur5")))).read_text().split("\n[motion]")[0]
    p = tmp_path / "ur5.toml"
    p.write_text(text)
    plain = load_robot(p)
    p.write_text(text + "\n[constraints]\nz_min_m = 0.2\n")
    m = load_robot(p)
    assert plain.cell is None and m.cell == ("cell", 0.2) and m.n_params == plain.n_params


def test_extra_table_without_its_module_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(robot_files.EXTRA_TABLES, "constraints", "no_such_optdesign_mod:parse_constraints")
    p = tmp_path / "r.toml"
    p.write_text(PLANAR + "[constraints]\nz_min_m = 0.1\n")
    with pytest.raises(RobotFileError, match=r"\[constraints\] table needs the module no_such_optdesign_mod") as e:
        load_robot(p)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("extra,fragment", [
    ("[measurment]\nnoise_std_m = 1e-3\n", "unknown table(s) [measurment]"),
    ("[parameters]\nbase = false\n", "unknown table(s) [parameters] for kind 'planar'"),
    ("", None),
])
def test_unknown_top_level_tables_are_errors_listing_the_allowed(tmp_path, extra, fragment):
    p = tmp_path / "r.toml"
    p.write_text(PLANAR.replace("[measurement]\nnoise_std_m = 2e-4\n", extra))
    if fragment is None:
        assert load_robot(p).noise_std_m == 1e-4
        return
    with pytest.raises(RobotFileError) as e:
        load_robot(p)
    msg = str(e.value)
    assert fragment in msg and "[robot], [measurement]" in msg and "[constraints]" in msg and "\n" not in msg


def test_misspelt_table_of_a_spatial_robot_is_an_error(tmp_path):
    text = Path(str(optdesign.io.example_path("ur5"))).read_text().replace("[parameters]", "[parameter]")
    assert "[parameter]" in text
    p = tmp_path / "ur5.toml"
    p.write_text(text)
    with pytest.raises(RobotFileError, match=r"unknown table\(s\) \[parameter\].*\[parameters\]"):
        load_robot(p)


# -- units at the edges ------------------------------------------------------------------------------
def test_degrees_under_a_rad_key_are_refused_with_the_deg_key_named(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text(PLANAR.replace("joint_limits_deg = [[-90, 90], [0, 180]]",
                                "joint_limits_rad = [[-3.1, 3.1], [-170, 170]]"))
    with pytest.raises(RobotFileError, match=r"joint 2 .*joint_limits_deg") as e:
        load_robot(p)
    assert "\n" not in str(e.value)
    # two full turns either way is a real (multi-turn) joint and stays allowed
    p.write_text(PLANAR.replace("joint_limits_deg = [[-90, 90], [0, 180]]",
                                f"joint_limits_rad = [[-3.1, 3.1], [{-4 * math.pi}, {4 * math.pi}]]"))
    assert load_robot(p).upper[1] == pytest.approx(4 * math.pi)


def test_degree_columns_are_rounded_and_radians_kept_in_full(tmp_path):
    q = np.array([[-np.pi / 2 + 1e-13, 0.3], [np.radians(12.3456789012), -0.0]])
    plan = Plan(q, ("a", "b"))
    rows = write_csv(plan, degrees=True).splitlines()
    assert rows[1].split(",")[0] == "-90.0"              # not -90.00000000000593
    assert rows[2].split(",") == ["12.345678901", "0.0"]  # 1e-9 deg; -0.0 written 0.0
    assert float(write_csv(plan).splitlines()[1].split(",")[0]) == q[0, 0]  # radians: every digit
    assert '"q_deg"' in write_json(plan, degrees=True) and "-90.0," in write_json(plan, degrees=True)
    save_plan(plan, tmp_path / "p.csv", degrees=True)
    # the rounding is at most half a nano-degree
    assert np.max(np.abs(load_plan(tmp_path / "p.csv").q - q)) <= np.radians(0.5e-9) + 1e-15


# -- atomic writes ------------------------------------------------------------------------------------
def test_atomic_write_failure_keeps_the_old_file_and_leaves_no_partial_one(tmp_path):
    target = tmp_path / "plan.csv"
    target.write_text("old\n")

    def half_written(tmp: Path) -> None:
        tmp.write_text("partial")
        raise RuntimeError("drawing failed")

    with pytest.raises(RuntimeError):
        atomic_write(target, half_written)
    assert target.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["plan.csv"]


def test_save_plan_failure_at_rename_is_one_line_and_harmless(tmp_path, monkeypatch):
    target = tmp_path / "plan.json"
    target.write_text("old\n")

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(InvalidInputError, match="cannot write .*No space left") as e:
        save_plan(load_plan("paper-6dof-eq10"), target)
    assert "\n" not in str(e.value)
    assert target.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["plan.json"]


def test_every_plan_writer_replaces_the_file_whole(tmp_path):
    plan = load_plan("paper-6dof-eq10")
    for name, write in (("a.csv", plan.to_csv), ("a.json", plan.to_json), ("a.yaml", plan.to_yaml)):
        pytest.importorskip("yaml") if name.endswith("yaml") else None
        target = tmp_path / name
        target.write_text("x" * 100_000)  # longer than the plan: a non-truncating write would leave a tail
        write(target)
        assert np.array_equal(load_plan(target).q, plan.q)
    assert sorted(os.listdir(tmp_path)) == ["a.csv", "a.json", "a.yaml"]


def test_new_files_get_the_usual_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        atomic_write(tmp_path / "n.txt", "x")
    finally:
        os.umask(umask)
    assert (tmp_path / "n.txt").stat().st_mode & 0o777 == 0o644


# -- big YAML plans ---------------------------------------------------------------------------------
def test_yaml_plans_are_read_with_the_c_loader_when_present(tmp_path, monkeypatch):
    yaml = pytest.importorskip("yaml")
    if not hasattr(yaml, "CSafeLoader"):
        pytest.skip("PyYAML built without libyaml")
    used = []

    class Recording(yaml.CSafeLoader):  # type: ignore[name-defined, misc]
        def __init__(self, stream):
            used.append(True)
            super().__init__(stream)

    monkeypatch.setattr(yaml, "CSafeLoader", Recording)
    plan = load_plan("paper-6dof-eq10")
    plan.to_yaml(tmp_path / "p.yaml")
    assert np.array_equal(load_plan(tmp_path / "p.yaml").q, plan.q) and used == [True]


def test_load_robot_and_load_plan_reject_non_paths_in_one_line():
    with pytest.raises(RobotFileError, match="The 'path' parameter of load_robot must be a path"):
        load_robot(3)  # type: ignore[arg-type]
    with pytest.raises(optdesign.PlanError, match="The 'path' parameter of load_plan must be a path"):
        load_plan(None)  # type: ignore[arg-type]


def test_big_yaml_plans_read_and_write_the_same_numbers_as_pyyaml(tmp_path):
    yaml = pytest.importorskip("yaml")
    from optdesign.formats.plan_yaml import write_yaml

    q = np.random.default_rng(5).uniform(-4, 4, (2500, 3))  # past the size where PyYAML is skipped
    q[0] = [1e-5, -0.0, 1e16]
    q[1] = [5e-324, -1.7976931348623157e308, 0.1 + 0.2]
    q[2] = [3, -2, 0]
    plan = Plan(q, ("a", "b", "c"), robot="r")
    text = plan.to_yaml(tmp_path / "p.yaml")
    assert text == write_yaml(plan, use_pyyaml=True)            # the built-in emitter's text is PyYAML's
    back = load_plan(tmp_path / "p.yaml")
    truth = np.array(yaml.safe_load(text)["calibration_joint_configurations"], dtype=float)
    assert back.q.tobytes() == q.tobytes() == truth.tobytes() and back.robot == "r"
    # a row the direct reader does not take (a YAML 1.1 octal, a nan) goes through the parser
    for odd in ("[010, 1.0, 2.0]", "[.nan, 1.0, 2.0]"):
        (tmp_path / "odd.yaml").write_text(text.replace("[3.0, -2.0, 0.0]", odd))
        if "nan" in odd:
            with pytest.raises(optdesign.PlanError, match="finite"):
                load_plan(tmp_path / "odd.yaml")
        else:
            assert load_plan(tmp_path / "odd.yaml").q[2, 0] == yaml.safe_load("[010]")[0] == 8


def _yaml_styles(q: np.ndarray) -> dict[str, str]:
    """One plan in the layouts FIGAROH files use, none of them the one optdesign writes."""
    names = "calibration_joint_names: [a, b, c]\n"
    rows = [", ".join(repr(float(v)) for v in r) for r in q]
    return {
        "indented flow rows": names + "calibration_joint_configurations:\n" + "".join(f"  - [{r}]\n" for r in rows),
        "block scalars": names + "calibration_joint_configurations:\n"
        + "".join("- " + "\n  ".join(f"- {float(v)!r}" for v in r) + "\n" for r in q),
        "all flow": names + "calibration_joint_configurations: [" + ", ".join(f"[{r}]" for r in rows) + "]\n",
        "names last": "calibration_joint_configurations:\n" + "".join(f"- [{r}]\n" for r in rows) + names,
    }


@pytest.mark.parametrize("style", list(_yaml_styles(np.zeros((1, 3)))))
def test_yaml_row_limit_holds_before_the_parser(tmp_path, monkeypatch, style):
    # The parser costs ~0.1 ms and 3 kB a pose (300,000 short poses took 32 CPU s and 0.9 GB
    # before the row check refused them): a file over the limit must not reach it.
    yaml = pytest.importorskip("yaml")
    from optdesign import limits

    monkeypatch.setattr(limits, "MAX_PLAN_ROWS", 40)
    q = np.random.default_rng(3).uniform(-3, 3, (41, 3))
    path = tmp_path / "p.yaml"
    path.write_text(_yaml_styles(q[:40])[style])
    assert np.array_equal(load_plan(path).q, q[:40])  # at the limit: read, same numbers
    path.write_text(_yaml_styles(q)[style])
    parsed = []
    monkeypatch.setattr(yaml, "load", lambda *a, **k: parsed.append(1) or {})
    with pytest.raises(PlanError, match="number of poses .*is 41, over the limit of 40 rows .*MAX_PLAN_ROWS"):
        load_plan(path)
    assert len(parsed) <= 1  # at most the short head before the poses, never the whole file


def test_csv_row_limit_holds_before_the_rows_are_split(tmp_path, monkeypatch):
    # 5 million short rows (60 MB, under the file-size limit) took 27 CPU s and 2.8 GB in the
    # CSV split before the row check refused them: the count comes first now.
    from optdesign import limits
    from optdesign.formats import plan_formats

    monkeypatch.setattr(limits, "MAX_PLAN_ROWS", 40)
    q = np.random.default_rng(4).uniform(-3, 3, (41, 2))
    body = lambda rows: "# robot: r\n\nq1,q2\n" + "".join(f"{float(a)!r},{float(b)!r}\n\n# note\n" for a, b in rows)  # noqa: E731
    path = tmp_path / "p.csv"
    path.write_text(body(q[:40]))  # 40 poses among 80 blank and comment lines: read
    assert np.array_equal(load_plan(path).q, q[:40])
    path.write_text(body(q))
    monkeypatch.setattr(plan_formats.csv, "reader", lambda *a, **k: pytest.fail("rows were split"))
    with pytest.raises(PlanError, match="number of poses is 41, over the limit of 40 rows .*MAX_PLAN_ROWS"):
        load_plan(path)


def test_a_concurrent_reader_sees_only_whole_plans(tmp_path):
    # Before the writes went through a temporary file and a rename, a reader saw empty or
    # torn files in 155,654 of 156,313 reads. The truth: every read is one of the plans written.
    import threading

    small = Plan(np.random.default_rng(6).uniform(-1, 1, (300, 3)), ("a", "b", "c"))
    big = Plan(np.random.default_rng(7).uniform(-1, 1, (600, 3)), ("a", "b", "c"))
    target = tmp_path / "plan.csv"
    small.to_csv(target)
    whole = {target.read_text()}
    big.to_csv(target)
    whole.add(target.read_text())
    stop, seen, reads = threading.Event(), set(), [0]

    def reader() -> None:
        while not stop.is_set() or reads[0] < 50:
            seen.add(target.read_text())
            reads[0] += 1

    th = threading.Thread(target=reader)
    th.start()
    try:
        for i in range(40):
            (small if i % 2 else big).to_csv(target)
    finally:
        stop.set()
        th.join()
    assert reads[0] >= 50 and seen <= whole, (reads[0], len(seen - whole))


def test_atomic_write_all_puts_back_every_file_it_replaced_when_a_later_one_fails(tmp_path, monkeypatch):
    from optdesign.formats.files import atomic_write_all

    old, new, third = tmp_path / "old.csv", tmp_path / "new.csv", tmp_path / "third.csv"
    old.write_text("old\n")
    real = os.replace

    def replace(src, dst):
        if Path(dst) == third:
            raise OSError(5, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(InvalidInputError, match="cannot write .*third.csv: Input/output error"):
        atomic_write_all([(old, "1\n"), (new, "2\n"), (third, "3\n")])
    assert old.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["old.csv"]
    monkeypatch.setattr(os, "replace", real)
    atomic_write_all([(old, "1\n"), (new, "2\n"), (third, "3\n")])
    assert [p.read_text() for p in (old, new, third)] == ["1\n", "2\n", "3\n"]
