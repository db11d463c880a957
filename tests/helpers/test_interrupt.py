"""Ctrl-C in ``optdesign simulate`` with worker processes: stop now, one line, exit 130.

The command runs in a subprocess with far more runs than can finish; SIGINT goes to the
command alone (``kill -INT``) or to its whole process group (a terminal's Ctrl-C, which the
workers receive too). What must hold: exit code 130, exactly one stderr line and no
traceback (the workers print nothing), nothing on stdout, and the worker processes are gone
when the command has exited (before the fix the pool's exit waited for every queued chunk,
and the workers outlived it). The timeouts only guard the suite against a hang.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads worker pids from /proc")

ARGV = [sys.executable, "-m", "optdesign", "simulate", "--example", "paper-6dof", "--plan",
        "paper-6dof-eq10", "--runs", "100000", "--jobs", "2"]


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("target", ["command", "process group"])
def test_sigint_stops_simulate_workers_and_exits_130(target: str) -> None:
    env = dict(os.environ, OPTDESIGN_NO_PROGRESS="1")
    # A child inherits an ignored SIGINT (pytest-xdist workers ignore it), and Python then never
    # raises KeyboardInterrupt: give the command the default disposition a shell gives it.
    proc = subprocess.Popen(ARGV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            workers = _children(proc.pid)
        assert len(workers) == 2, "the worker processes did not start"
        time.sleep(0.5)  # the workers are inside their first chunk
        if target == "command":
            proc.send_signal(signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert out == ""
        assert len(err.splitlines()) == 1 and "Traceback" not in err and "interrupt" in err, err
        time.sleep(0.2)
        assert not [w for w in workers if _alive(w)], "worker processes outlived the command"
    finally:
        for pid in [proc.pid, *workers]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.communicate()
