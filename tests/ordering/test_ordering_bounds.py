"""Ordering's work is bounded: a pose-count limit before any matrix, and LKH stoppable by Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import limits
from optdesign.cli import main
from optdesign.ordering import tsp


def test_the_pose_count_is_checked_before_any_matrix(monkeypatch: pytest.MonkeyPatch) -> None:
    ur5 = optdesign.load_example("ur5")
    q = ur5.random_poses(limits.MAX_ORDER_POSES + 1, np.random.default_rng(0))

    def no_matrix(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the move-time matrix was built")

    import optdesign.ordering as ordering

    monkeypatch.setattr(ordering, "MoveChecker", no_matrix)
    with pytest.raises(optdesign.InvalidInputError, match=r"2,001, over the limit of 2,000 .*MAX_ORDER_POSES") as e:
        optdesign.order_plan(ur5, q)
    assert "\n" not in str(e.value)


def test_cli_order_and_solve_order_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(limits, "MAX_ORDER_POSES", 10)
    ur5 = optdesign.load_example("ur5")
    optdesign.Plan(ur5.random_poses(11, np.random.default_rng(0)), ur5.joint_names, robot="ur5").to_csv(tmp_path / "p.csv")
    for argv in (["order", str(tmp_path / "p.csv"), "--example", "ur5"],
                 ["solve", "--example", "ur5", "--poses", "11", "--order"]):
        t = time.perf_counter()
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "MAX_ORDER_POSES" in err, err
        assert time.perf_counter() - t < 5  # refused before the design, not after it


def test_lkh_in_a_child_process_gives_the_tour_of_lkh_here() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1000, size=(tsp.CHILD_FROM + 5, 2))
    Mi = np.rint(np.linalg.norm(pts[:, None] - pts[None], axis=2)).astype(np.int64)
    assert tsp._in_child(Mi, 1, True) == tsp._tour(Mi, 1, True)
    order, cost = tsp.lkh(Mi.astype(float), home=True, closed=True)
    assert sorted(order.tolist()) == list(range(Mi.shape[0] - 1))


SCRIPT = textwrap.dedent("""
    import sys, numpy as np, optdesign
    import optdesign.ordering.tsp as tsp
    from optdesign.cli import main
    tsp.QUICK_ABOVE = 10**9          # LKH's full search: about 25 s at 400 poses
    ur5 = optdesign.load_example("ur5")
    optdesign.Plan(ur5.random_poses(400, np.random.default_rng(0)), ur5.joint_names,
                   robot="ur5").to_csv(sys.argv[1])
    print("ready", flush=True)
    sys.exit(main(["order", sys.argv[1], "--example", "ur5", "--out", sys.argv[2]]))
""")


def test_ctrl_c_during_lkh_ends_the_run_within_a_second(tmp_path: Path) -> None:
    out = tmp_path / "o.csv"
    out.write_text("old\n")
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path / "p.csv"), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OPTDESIGN_CACHE_DIR": "off"},
                            # a test worker may run with SIGINT ignored, which a child inherits
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(2.0)  # the move times take milliseconds: LKH is running by now
    assert proc.poll() is None
    t = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    waited = time.perf_counter() - t
    assert proc.returncode == 130 and err.strip() == "optdesign: interrupted", err
    assert waited < 1.5, waited
    assert out.read_text() == "old\n"
