"""`optdesign solve` exit codes and files: no plan -> exit 1, Ctrl-C -> exit 130, the knobs.

Truths: the exit code, stderr line count and the bytes of a pre-existing ``--out`` file.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optdesign.cli import main

ROOT = Path(__file__).resolve().parents[2]


def run(capsys, *argv):  # noqa: ANN001, ANN002, ANN201
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_no_plan_exits_1_and_leaves_out_untouched(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "plan.csv"
    out.write_text("an older plan\n")
    # 13 poses: no construction of the paper reaches that count -> status infeasible, no plan.
    code, stdout, err = run(capsys, "solve", "--example", "paper-6dof", "--method", "pattern",
                            "--poses", "13", "--out", str(out))
    assert code == 1
    assert "infeasible" in stdout
    assert len(err.strip().splitlines()) == 1 and "no plan" in err and str(out) in err
    assert out.read_text() == "an older plan\n"


def test_sweep_with_a_count_without_plan_exits_1(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    code, stdout, err = run(capsys, "solve", "--example", "paper-6dof", "--method", "pattern",
                            "--poses", "12,13", "--out", str(tmp_path / "p.csv"), "--json")
    assert code == 1
    d = json.loads(stdout)
    assert [r["out"] is None for r in d["results"]] == [False, True]
    assert (tmp_path / "p-m12.csv").exists() and not (tmp_path / "p-m13.csv").exists()
    assert "13" in err.strip().splitlines()[-1]


def test_knobs_become_method_options(monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # noqa: ANN001
    seen: list[dict] = []
    mod = sys.modules["optdesign._design"]
    real = mod.design

    def spy(*args, **kw):  # noqa: ANN002, ANN003, ANN202
        seen.append(kw)
        return real(*args, **{k: v for k, v in kw.items() if k in ("poses", "method", "criterion", "seed")},
                    **({"n_starts": 1} if kw.get("method") == "nlp" else {}),
                    **{k: v for k, v in kw.items() if k in ("max_iter", "max_time")})

    monkeypatch.setattr(mod, "design", spy)
    code, stdout, _ = run(capsys, "solve", "--example", "paper-2dof", "--method", "nlp",
                          "--poses", "3", "--max-iter", "1", "--time-budget", "30", "--json")
    assert seen[0]["max_iter"] == 1 and seen[0]["max_time"] == 30.0
    assert code == 0
    code, _, _ = run(capsys, "solve", "--example", "paper-2dof", "--method", "auto",
                     "--poses", "2", "--time-budget", "7", "--effort", "thorough")
    # auto: the budget, not a hard limit (which could stop it before its first local search)
    assert seen[1]["time_budget"] == 7.0 and "max_time" not in seen[1]
    assert seen[1]["effort"] == "thorough"
    code, _, _ = run(capsys, "solve", "--example", "paper-2dof", "--poses", "2", "--effort", "2")
    assert seen[2]["effort"] == 2


def test_iteration_cap_says_user_limit(capsys) -> None:  # noqa: ANN001
    # ur5: no pattern seed, so every run is an IPOPT run stopped after 1 iteration.
    code, stdout, _ = run(capsys, "solve", "--example", "ur5", "--method", "nlp", "--poses", "10",
                          "--max-iter", "1", "--json")
    assert code == 0
    d = json.loads(stdout)
    assert d["status"] == "user_limit"
    assert all(r["ipopt_status"] == "Maximum_Iterations_Exceeded" for r in d["info"]["runs"])


@pytest.mark.parametrize("argv", [["--method", "pattern", "--max-iter", "3"],
                                  ["--method", "exchange", "--time-budget", "3"],
                                  ["--method", "nlp", "--effort", "1"], ["--effort", "9"]])
def test_knob_a_method_does_not_have_is_one_line(argv: list[str], capsys) -> None:  # noqa: ANN001
    code, _, err = run(capsys, "solve", "--example", "paper-2dof", *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert ("does not apply" in err) or ("'effort'" in err)


def _catches_sigint(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGINT (Linux: the SigCgt mask of /proc)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            caught = next(int(line.split()[1], 16) for line in f if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return True     # no /proc (not Linux): rely on the sleep alone
    return bool(caught & (1 << (signal.SIGINT - 1)))


def _solving(pid: int) -> bool:
    """Whether process ``pid`` has loaded IPOPT (Linux: its memory map), i.e. is past its
    start-up imports, where a Ctrl-C still ends in Python's own KeyboardInterrupt traceback."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return "ipopt" in f.read()
    except OSError:
        return True     # no /proc (not Linux): rely on the sleep alone


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_exits_130_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    out.write_text("an older plan\n")
    # Minutes of IPOPT work (10 starts, 40 poses, A): the signal arrives long before the end.
    cmd = [sys.executable, "-m", "optdesign", "solve", "--example", "ur5", "--poses", "40",
           "--method", "nlp", "--criterion", "A", "--max-iter", "100000", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # The default SIGINT disposition a terminal gives the command (a suite started in the
    # background by a shell would hand its children an ignored SIGINT).
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env, cwd=tmp_path,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # Wait until Python has installed its SIGINT handler and the command is past its start-up
    # imports (IPOPT loaded; a loaded machine stretches them past any fixed sleep, and a Ctrl-C
    # during them ends in Python's own traceback), then until the design is under way.
    deadline = time.monotonic() + 60
    while not (_catches_sigint(child.pid) and _solving(child.pid)) and time.monotonic() < deadline \
            and child.poll() is None:
        time.sleep(0.05)
    time.sleep(2.0)
    assert child.poll() is None, child.communicate()
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=60)
    assert child.returncode == 130
    assert stderr.strip().splitlines() == ["optdesign: interrupted"]
    assert stdout == ""
    assert out.read_text() == "an older plan\n"


def test_help_states_the_exit_codes(capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as e:
        main(["solve", "--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "1 no plan was produced" in out and "130 interrupted" in out
    assert "--time-budget SECONDS" in out and "--max-iter N" in out


def test_solve_order_writes_the_plan_in_the_order_of_the_shortest_run(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """--order: the written plan holds the same poses as the designed one, in order_plan's order."""
    import numpy as np

    from optdesign import load_example, load_plan, order_plan

    plain, ordered = tmp_path / "plain.csv", tmp_path / "ordered.csv"
    code, _, _ = run(capsys, "solve", "--example", "ur5", "--poses", "12", "--method", "exchange",
                     "--out", str(plain))
    assert code == 0
    code, stdout, _ = run(capsys, "solve", "--example", "ur5", "--poses", "12", "--method", "exchange",
                          "--order", "--out", str(ordered), "--json")
    assert code == 0
    a, b = load_plan(plain).q, load_plan(ordered).q
    want = order_plan(load_example("ur5"), load_plan(plain))
    np.testing.assert_allclose(b, want.plan.q)
    assert sorted(map(tuple, np.round(a, 12))) == sorted(map(tuple, np.round(b, 12)))
    assert json.loads(stdout)["info"]["order"]["total_time_s"] == pytest.approx(want.total_time_s)


def test_solve_order_without_axis_speeds_fails_before_work(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "p.csv"
    code, _, err = run(capsys, "solve", "--example", "paper-6dof", "--order", "--out", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "axis speeds" in err
    assert not out.exists()


@pytest.mark.parametrize("method", ["auto", "nlp"])
@pytest.mark.parametrize("budget", ["0", "-1", "nan"])
def test_a_time_budget_is_positive_for_every_method(tmp_path: Path, capsys, method: str, budget: str) -> None:  # noqa: ANN001
    code, _, err = run(capsys, "solve", "--example", "paper-2dof", "--method", method, "--time-budget", budget)
    assert code == 2 and err.count("\n") == 1 and "--time-budget must be" in err


@pytest.mark.parametrize("method", ["auto", "nlp"])
def test_the_api_refuses_a_zero_budget_for_every_method(method: str) -> None:
    import optdesign

    name = {"auto": "time_budget", "nlp": "max_time"}[method]
    with pytest.raises(optdesign.InvalidInputError, match=name):
        optdesign.design("paper-2dof", poses=4, method=method, **{name: 0})


def test_a_tiny_budget_is_user_limit_never_a_complaint_about_starts(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "p.csv"
    out.write_text("old\n")
    code, stdout, err = run(capsys, "solve", "--example", "ur5", "--poses", "12", "--method", "nlp",
                            "--time-budget", "1e-9", "--out", str(out), "--json")
    d = json.loads(stdout)
    assert code == 1 and d["status"] == "user_limit" and "time limit" in d["message"]
    assert "n_starts" not in err and out.read_text() == "old\n"
    code, stdout, _ = run(capsys, "solve", "--example", "ur5", "--poses", "12", "--method", "auto",
                          "--time-budget", "1e-9", "--json")
    d = json.loads(stdout)
    assert code == 0 and d["status"] == "user_limit" and d["n_poses"] == 12
