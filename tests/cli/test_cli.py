"""The command line: --json output checked against the library and the paper, and bad input
ending with exit code 2 and exactly one line on stderr, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import list_examples, load_example, load_plan
from optdesign.cli import COMMANDS, main

SIGMA = 1e-4
ROOT = Path(__file__).resolve().parents[2]


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse (--help, usage errors)
        code = int(e.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, out: str, err: str) -> None:
    assert code == 2
    assert out == ""
    assert len(err.splitlines()) == 1 and err.endswith("\n"), err
    assert "Traceback" not in err and "error" in err


# -- every command ------------------------------------------------------------------------------
@pytest.mark.parametrize("command", list(COMMANDS))
def test_help_of_every_command_shows_an_example(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run([command, "--help"], capsys)
    assert code == 0
    assert "example:" in out and f"optdesign {command}" in out.split("example:")[1]
    assert "--json" in out


def test_no_command_and_unknown_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert_one_line_error(*run([], capsys))
    assert_one_line_error(*run(["bogus"], capsys))


# -- examples -----------------------------------------------------------------------------------
def test_examples_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(["examples", "--json"], capsys)
    assert code == 0 and err == ""
    d = json.loads(out)
    assert {k: d[k] for k in list_examples()} == list_examples()   # robots, plans, measurements
    assert {"paper-2dof", "paper-6dof"} <= set(d["robots"]) and "paper-6dof-eq10" in d["plans"]
    for name in d["robots"]:  # where the files are, for a user who starts from one
        assert optdesign.load_robot(d["robot_files"][name]).name == optdesign.load_example(name).name
    assert optdesign.load_plan(d["plan_files"]["paper-6dof-eq10"]).n_poses == 12


def test_examples_text_says_where_the_robot_files_are(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["examples"], capsys)
    folder = out.splitlines()[0].split(": ", 1)[1].split("/NAME.toml")[0]
    assert code == 0 and (Path(folder) / "ur5.toml").is_file()


def test_examples_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert_one_line_error(*run(["examples", "--nope"], capsys))


# -- evaluate -----------------------------------------------------------------------------------
def test_evaluate_json_gives_table_1(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(["evaluate", "--example", "paper-6dof", "--plan", "paper-6dof-eq10", "--json"], capsys)
    assert code == 0 and err == ""
    d = json.loads(out)
    lengths = load_example("paper-6dof").link_lengths
    for i in range(6):
        assert d["std"][f"dl_{i + 1}"] == pytest.approx(SIGMA / np.sqrt(12), rel=1e-12)
        assert d["std"][f"dth_{i + 1}"] == pytest.approx(SIGMA / (np.sqrt(12) * lengths[i]), rel=1e-12)
    assert d["d_efficiency"] == pytest.approx(1.0, abs=1e-12)
    assert d["n_poses"] == 12 and d["q"] == load_plan("paper-6dof-eq10").q.tolist()


# -- bad input, for the commands that read robots and plans -------------------------------------
@pytest.fixture
def odd(tmp_path: Path) -> dict[str, str]:
    files = {
        "dir": tmp_path / "adir",
        "empty": tmp_path / "empty.toml",
        "binary": tmp_path / "binary.toml",
        "binplan": tmp_path / "binary.csv",
        "cols": tmp_path / "cols.csv",
        "outside": tmp_path / "outside.csv",
        "nan": tmp_path / "nan.csv",
        "inf": tmp_path / "inf.csv",
        "yaml_rows": tmp_path / "rows.yaml",
    }
    files["dir"].mkdir()
    files["empty"].write_text("")
    files["binary"].write_bytes(bytes(range(256)) * 8)
    files["binplan"].write_bytes(bytes(range(256)) * 8)
    head = "q1,q2,q3,q4,q5,q6\n"
    files["cols"].write_text("q1,q2\n0,0\n0,1\n")
    files["outside"].write_text(head + "3.0,0,0,0,0,0\n")
    files["nan"].write_text(head + "-0.5,0,0,0,0.5,nan\n")
    files["inf"].write_text(head + "-0.5,0,0,0,0.5,inf\n")
    files["yaml_rows"].write_text("calibration_joint_names: [q1, q2]\ncalibration_joint_configurations: [[0, 1], [2]]\n")
    out = {k: str(v) for k, v in files.items()}
    out["missing_dir_png"] = str(tmp_path / "missing" / "fig.png")
    out["missing_dir_csv"] = str(tmp_path / "missing" / "plan.csv")
    return out


BAD = {
    "directory as robot": (["evaluate", "{dir}", "--plan", "paper-6dof-eq10"], "directory"),
    "empty robot file": (["evaluate", "{empty}", "--plan", "paper-6dof-eq10"], "missing [robot]"),
    "binary robot file": (["evaluate", "{binary}", "--plan", "paper-6dof-eq10"], "not a text file"),
    "binary plan": (["evaluate", "--example", "paper-6dof", "--plan", "{binplan}"], "not a text file"),
    "wrong column count": (["evaluate", "--example", "paper-6dof", "--plan", "{cols}"], "6 columns"),
    "outside limits": (["evaluate", "--example", "paper-6dof", "--plan", "{outside}"], "outside the joint limits"),
    "nan in csv": (["evaluate", "--example", "paper-6dof", "--plan", "{nan}"], "finite"),
    "inf in csv": (["evaluate", "--example", "paper-6dof", "--plan", "{inf}"], "finite"),
    "yaml row length": (["evaluate", "--example", "paper-6dof", "--plan", "{yaml_rows}"], "configuration 2"),
    "unknown method": (["solve", "--example", "paper-6dof", "--method", "no-such-method"], "method"),
    "poses 0": (["solve", "--example", "paper-6dof", "--poses", "0"], "poses"),
    "poses 1": (["solve", "--example", "paper-6dof", "--poses", "1"], ">= 6"),
    "poses not a number": (["solve", "--example", "paper-6dof", "--poses", "many"], "poses"),
    "solve out into missing dir": (["solve", "--example", "paper-6dof", "--out", "{missing_dir_csv}"],
                                   "does not exist"),
    "robot file and example": (["solve", "{empty}", "--example", "paper-6dof"], "not both"),
    "no robot": (["evaluate", "--plan", "paper-6dof-eq10"], "no robot"),
    "unknown example": (["evaluate", "--example", "nope", "--plan", "paper-6dof-eq10"], "No shipped example"),
    "export missing dir": (["export", "paper-6dof-eq10", "--to", "{missing_dir_csv}"], "does not exist"),
    "export yaml in degrees": (["export", "paper-6dof-eq10", "--to", "{dir}/p.yaml", "--degrees"], "radians"),
    "export unknown suffix": (["export", "paper-6dof-eq10", "--to", "{dir}/p.txt"], "suffix"),
    "export wrong robot": (["export", "paper-6dof-eq10", "--to", "{dir}/p.csv", "--example", "paper-2dof"],
                           "2 columns"),
    "export stdout without format": (["export", "paper-6dof-eq10", "--to", "-"], "--format"),
    "plot missing dir": (["plot", "map", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                          "--out", "{missing_dir_png}"], "does not exist"),
    "plot unknown kind": (["plot", "pie", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                           "--out", "{dir}/f.png"], "invalid choice"),
    "plot bad suffix": (["plot", "std", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                         "--out", "{dir}/f.txt"], "suffix"),
    "plot joint map of 6 links": (["plot", "map", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                                   "--space", "joint", "--out", "{dir}/f.png"], "2 or 3 joints"),
    "plot too few samples": (["plot", "map", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--samples", "3", "--out", "{dir}/f.png"], "--samples"),
    "plot labels mismatch": (["plot", "std", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                              "--label", "a", "--label", "b", "--out", "{dir}/f.png"], "label"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_line_and_exit_2(case: str, odd: dict[str, str],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    argv, words = BAD[case]
    code, out, err = run([a.format(**odd) for a in argv], capsys)
    assert_one_line_error(code, out, err)
    assert words.lower() in err.lower()


# -- solve (with a stand-in method: the real ones are other modules) ---------------------------------
FAKE = '''
from optdesign.evaluation import evaluate
from optdesign.io import load_plan
from optdesign.result import Result
from optdesign.solvers import Method


class Fake(Method):
    name = "fake"

    def solve(self, problem):
        plan = load_plan("paper-6dof-eq10").replace(source="fake")
        return Result(plan, "optimal", "the paper's plan", "fake", problem.criterion,
                      evaluate(problem.model, plan))
'''


@pytest.fixture
def fake_method(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    from optdesign import solvers

    (tmp_path / "optdesign_fake_method.py").write_text(FAKE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(solvers.METHODS, "fake", "optdesign_fake_method:Fake")
    return "fake"


def test_solve_json_and_figaroh_yaml_out(fake_method: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out_yaml = tmp_path / "plan.yaml"
    code, out, err = run(["solve", "--example", "paper-6dof", "--method", fake_method,
                          "--out", str(out_yaml), "--json"], capsys)
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d["status"] == "optimal" and d["method"] == "fake" and d["out"] == str(out_yaml)
    assert d["std"]["dl_3"] == pytest.approx(SIGMA / np.sqrt(12), rel=1e-12)
    yaml = pytest.importorskip("yaml")
    f = yaml.safe_load(out_yaml.read_text())
    assert f["calibration_joint_names"] == ["q1", "q2", "q3", "q4", "q5", "q6"]
    assert np.array_equal(f["calibration_joint_configurations"], load_plan("paper-6dof-eq10").q)
    assert np.array_equal(d["q"], f["calibration_joint_configurations"])


# -- export ---------------------------------------------------------------------------------------
def test_export_json_and_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("yaml")
    plan = load_plan("paper-6dof-eq10")
    y = tmp_path / "p.yaml"
    code, out, err = run(["export", "paper-6dof-eq10", "--to", str(y), "--example", "paper-6dof", "--json"],
                         capsys)
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d == {"out": str(y), "format": "yaml", "degrees": False, "n_poses": 12,
                 "joint_names": list(plan.joint_names), "robot": "paper-6dof", "source": plan.source,
                 "warnings": []}
    c = tmp_path / "p.csv"
    code, out, _ = run(["export", str(y), "--to", str(c), "--degrees", "--json"], capsys)
    assert code == 0 and json.loads(out)["format"] == "csv"
    assert np.allclose(load_plan(c).q, plan.q, rtol=0, atol=1e-14)
    code, out, _ = run(["export", str(y), "--to", "-", "--format", "json"], capsys)
    assert code == 0 and np.array_equal(json.loads(out)["q"], plan.q)


# -- plot -----------------------------------------------------------------------------------------
def test_plot_json_reports_the_file_and_rho(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    fig = tmp_path / "map.png"
    code, out, err = run(["plot", "map", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                          "--samples", "4000", "--grid", "30", "--out", str(fig), "--json"], capsys)
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d["out"] == [str(fig)] and d["kind"] == "map"
    # plan (10) satisfies eq. (4): rho = sigma * sqrt(2n/m) = 0.1 mm over the whole workspace
    assert d["plans"][0]["rho_max_mm"] == pytest.approx(0.1, rel=1e-9)
    assert d["plans"][0]["label"] == "paper-6dof-eq10"
    img = imread(fig)
    assert img.shape[0] > 100 and img[..., :3].var() > 0
    svg = tmp_path / "std.svg"
    code, out, _ = run(["plot", "std", "--example", "paper-6dof", "--plan", "paper-6dof-eq10",
                        "--label", "proposed", "--out", str(svg), "--json"], capsys)
    assert code == 0
    std = json.loads(out)["plans"][0]["std_mm"]
    assert std["dl_1"] == pytest.approx(SIGMA / np.sqrt(12) * 1e3)
    assert "<svg" in svg.read_text()


# -- the real entry point -----------------------------------------------------------------------------
def test_python_dash_m_entry_point(tmp_path: Path) -> None:
    def sub(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "optdesign", *args], capture_output=True, text=True,
                              cwd=ROOT, timeout=60)

    ok = sub("evaluate", "--example", "paper-2dof", "--plan", str(_two_pose_plan(tmp_path)), "--json")
    assert ok.returncode == 0, ok.stderr
    d = json.loads(ok.stdout)
    assert d["std"]["dl_1"] == pytest.approx(SIGMA / np.sqrt(2))
    bad = sub("evaluate", "--example", "paper-2dof", "--plan", str(tmp_path))
    assert bad.returncode == 2 and bad.stdout == ""
    assert len(bad.stderr.splitlines()) == 1 and "Traceback" not in bad.stderr


def _two_pose_plan(tmp_path: Path) -> Path:
    p = tmp_path / "two.csv"
    p.write_text("q1,q2\n0.0,1.5707963267948966\n0.0,-1.5707963267948966\n")
    return p


@pytest.mark.parametrize("argv", [["evaluate", "--help"], ["simulate", "--help"], ["plot", "map", "--help"]])
def test_plan_help_names_every_format_they_read(argv: list[str], tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # --plan reads CSV, JSON and FIGAROH YAML (radians or degrees); the help says so.
    code, out, _ = run(argv, capsys)
    assert code == 0
    flat = " ".join(out.split())
    assert all(word in flat for word in (".csv", ".json", ".yaml", "_deg", "q_deg"))
    # and evaluate really reads a YAML plan and a degree JSON plan
    plan = load_plan("paper-6dof-eq10")
    plan.to_yaml(tmp_path / "p.yaml")
    from optdesign.io import save_plan as write_plan

    write_plan(plan, tmp_path / "p.json", degrees=True)
    for f in ("p.yaml", "p.json"):
        code, out, _ = run(["evaluate", "--example", "paper-6dof", "--plan", str(tmp_path / f), "--json"], capsys)
        assert code == 0 and json.loads(out)["d_efficiency"] == pytest.approx(1.0, abs=1e-12)
