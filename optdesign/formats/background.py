"""Background jobs that fill the on-disk cache: one way to start, find, wait for and stop them.

Two kinds of work take seconds and serve later runs: compiling a robot's per-pose kernels
(:mod:`optdesign.kernels.compiled`) and the tight relaxation of its joint box
(:mod:`optdesign.solvers.relax_cache`). Both run as a detached, niced process that writes
its result into the cache folder (:mod:`.cache`), announced by a marker file beside it so
that another process does not start the same job while it runs. :func:`claim` takes the
marker, :func:`launch` starts the process, :func:`wait` and :func:`stop` act on the jobs this
process started (of one kind, or all).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any, Hashable, Iterable, Sequence

__all__ = ["BACKGROUND", "claim", "launch", "running", "jobs", "wait", "wait_all", "stop"]

#: ``subprocess.Popen`` options of a process that fills the cache in the background: a process
#: group of its own, so that a Ctrl-C in the terminal (sent to the foreground group) stops the
#: design and not it. Not a session of its own: under Linux's autogroup scheduling (the
#: default of most desktop distributions) a new session is a new scheduling group with a fair
#: share of the machine of its own, so its ``nice`` no longer made it yield to the design
#: (measured on 2 cores: a niced background build took a core's share from a first run).
BACKGROUND: dict[str, Any] = {"process_group": 0}

#: The jobs this process started: (kind, key) -> its process.
_JOBS: dict[tuple[str, Hashable], subprocess.Popen] = {}


def running(kind: str, key: Hashable) -> subprocess.Popen | None:
    """The process of this process's job ``(kind, key)`` while it runs, else None."""
    proc = _JOBS.get((kind, key))
    return proc if proc is not None and proc.poll() is None else None


def claim(marker: Path, stale_s: float) -> bool:
    """Take the job's marker file; False when another process's job holds it (a marker younger
    than ``stale_s`` seconds: a job older than that is taken to have died). Raises OSError
    when the folder cannot be written."""
    if marker.is_file() and time.time() - marker.stat().st_mtime < stale_s:
        return False
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(str(os.getpid()))
    return True


def launch(kind: str, key: Hashable, argv: Sequence[str], env: dict[str, str] | None = None) -> bool:
    """Start ``argv`` niced, detached from the terminal's Ctrl-C (:data:`BACKGROUND`), with no
    input or output, as this process's job ``(kind, key)``; whether it started."""
    cmd = (["nice", "-n", "10"] if shutil.which("nice") else []) + list(argv)
    try:
        _JOBS[(kind, key)] = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                              stderr=subprocess.DEVNULL, env=env, **BACKGROUND)
    except OSError:
        return False
    return True


def jobs(kind: str | None = None) -> list[subprocess.Popen]:
    """The processes of the jobs this process started (of ``kind``, or all), running or not."""
    return [p for (k, _), p in _JOBS.items() if kind is None or k == kind]


def wait_all(processes: Iterable[Any], timeout: float) -> bool:
    """Wait for background processes (``subprocess.Popen``); whether all finished within
    ``timeout`` s."""
    end = time.monotonic() + timeout
    for proc in list(processes):
        try:
            proc.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            return False
    return True


def wait(kind: str | None = None, timeout: float = 120.0) -> bool:
    """Wait for the jobs this process started (of ``kind``, or all); whether all finished."""
    return wait_all(jobs(kind), timeout)


def stop(kind: str | None = None) -> None:
    """Stop the jobs this process started (of ``kind``, or all) that still run.

    Each runs in a process group of its own (a shell and its compiler, or a Python process),
    so the group is signalled: nothing of it is left writing.
    """
    import signal

    for proc in jobs(kind):
        if proc.poll() is not None:
            continue
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except (OSError, AttributeError):  # no process groups here: the process itself
            proc.terminate()
        try:
            proc.wait(timeout=10)
        except Exception:  # noqa: BLE001 - a later wait covers it
            pass
