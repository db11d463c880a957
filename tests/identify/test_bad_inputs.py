"""Every bad input of identify and compensate, generated from a good file: one line, exit 2, no output.

Each column of a good measurement file and of a good targets file is in turn dropped, renamed
and given a NaN; beside those, the cases that are not one column's: no data, another robot's
file, too few poses, a rank too low, Cartesian targets out of reach.
"""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign._calibrated_file import write_calibrated
from optdesign._synthetic_measurements import perturbed_robot
from optdesign.cli import main
from optdesign.formats.measurements import measurements_csv
from optdesign.io.examples import example_path

UR5 = optdesign.load_example("ur5")
JOINTS = list(UR5.joint_names)
TRUTH = perturbed_robot(UR5, seed=0)


def _measurements(n: int = 30, seed: int = 0) -> str:
    q = UR5.random_poses(n, np.random.default_rng(seed))
    return measurements_csv(JOINTS, q, TRUTH.measure(q), robot="ur5")


def _targets(cartesian: bool = True, shift: float = 0.0) -> str:
    q = UR5.random_poses(5, np.random.default_rng(1))
    p = UR5.measure(q) + np.array([shift, 0.0, 0.0])
    head = JOINTS + (["x_m", "y_m", "z_m"] if cartesian else [])
    rows = [",".join(repr(float(v)) for v in (np.r_[qi, pi] if cartesian else qi)) for qi, pi in zip(q, p)]
    return "# robot: ur5\n" + ",".join(head) + "\n" + "\n".join(rows) + "\n"


def _mutate(text: str, column: str, how: str) -> str:
    """``text`` (a CSV with ``#`` lines) with ``column`` dropped, renamed or NaN in its second row."""
    lines = text.splitlines()
    meta = [ln for ln in lines if ln.startswith("#")]
    head, *rows = [ln.split(",") for ln in lines if not ln.startswith("#")]
    i = head.index(column)
    if how == "drop":
        head, rows = head[:i] + head[i + 1:], [r[:i] + r[i + 1:] for r in rows]
    elif how == "rename":
        head = head[:i] + [column + "_typo"] + head[i + 1:]
    else:
        rows[1] = rows[1][:i] + ["nan"] + rows[1][i + 1:]
    return "\n".join(meta + [",".join(r) for r in [head] + rows]) + "\n"


def _expected(kind: str, column: str, how: str) -> str:
    joint = column in JOINTS
    if how == "nan":
        return "non-finite"
    if how == "rename":
        return f"unknown column(s) {column}_typo"
    if joint:
        return "missing joint column(s)"
    return "missing measured column(s)" if kind == "identify" else "need all of x_m, y_m, z_m"


GENERATED = [(kind, col, how) for kind in ("identify", "compensate") for col in JOINTS + ["x_m", "y_m", "z_m"]
             for how in ("drop", "rename", "nan")]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    q = UR5.random_poses(40, np.random.default_rng(8))
    res = optdesign.identify(UR5, (q, TRUTH.measure(q)))
    return write_calibrated(res, example_path("ur5"), folder / "cal.toml", nominal_name="ur5")


def _run(kind: str, text: str, tmp_path, calibrated, capsys, extra=()):
    src = tmp_path / "in.csv"
    src.write_text(text)
    out = tmp_path / ("cal.toml" if kind == "identify" else "c.csv")
    out.write_text("keep\n")
    argv = (["identify", "--example", "ur5", "--measurements", str(src), "--out", str(out)] if kind == "identify"
            else ["compensate", str(calibrated), "--targets", str(src), "--out", str(out)])
    code = main(argv + list(extra))
    err = capsys.readouterr().err
    assert out.read_text() == "keep\n"
    return code, err


@pytest.mark.parametrize("kind, column, how", GENERATED, ids=[f"{k}-{c}-{h}" for k, c, h in GENERATED])
def test_each_column_dropped_renamed_or_nan(kind, column, how, tmp_path, calibrated, capsys):
    good = _measurements() if kind == "identify" else _targets()
    code, err = _run(kind, _mutate(good, column, how), tmp_path, calibrated, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert _expected(kind, column, how) in err, err


OTHER = [
    ("identify", lambda: "\n".join(_measurements().splitlines()[:2]) + "\n", "no data rows"),
    ("identify", lambda: _measurements().replace("# robot: ur5", "# robot: irb120"), "of robot 'irb120'"),
    ("identify", lambda: _measurements(8), "measure at least"),
    ("identify", lambda: _measurements(30).replace(",x_m", ",x_m,x_m", 1), "appears twice"),
    ("compensate", lambda: _targets().replace("# robot: ur5", "# robot: irb120"), "of robot 'irb120'"),
    ("compensate", lambda: "\n".join(_targets().splitlines()[:2]) + "\n", "no targets"),
    ("compensate", lambda: _targets(shift=2.0), "out of reach"),
    ("compensate", lambda: _targets().replace("\n", "\nx,", 2).replace("# robot: ur5\nx,", "# robot: ur5\n", 1),
     "values for"),
]


@pytest.mark.parametrize("kind, make, what", OTHER, ids=[f"{k}-{w}" for k, _, w in OTHER])
def test_other_bad_inputs(kind, make, what, tmp_path, calibrated, capsys):
    code, err = _run(kind, make(), tmp_path, calibrated, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and what in err, err


def test_validate_file_of_another_robot(tmp_path, calibrated, capsys):
    held = tmp_path / "held.csv"
    held.write_text(_measurements(10, 5).replace("# robot: ur5", "# robot: puma560"))
    code, err = _run("identify", _measurements(), tmp_path, calibrated, capsys, ["--validate", str(held)])
    assert code == 2 and "of robot 'puma560'" in err and len(err.strip().splitlines()) == 1, err
