"""The approximate design over a model's joint box, per unit weight, computed once per process.

Without prior information the continuous relaxation does not depend on the pose count: its
weights sum to one and k poses only scale M by k. So one relaxation (with its KW certificate
over the box) serves every pose count: the D bound for k poses is ``p log k + log det M(w*)``
plus the certificate's slack, the A bound is ``value / k``. :func:`relaxation_design` keeps it
per (model, criterion, effort settings), in memory and in the on-disk cache
(:mod:`optdesign.formats.cache`: a later run on the same robot reads it), and restates its
bounds for the k asked.

The relaxation is that of ``relax`` (:func:`optdesign.solvers.candidate.box_design`, fixed
seed ``SEED``), with the settings of the effort level: the loose ones give a valid but looser
bound, stated with its KW gap over the box.

A tight relaxation (the highest effort's settings, seconds more) can be computed once per
robot in a detached background process (:func:`start_background`, a job of
:mod:`optdesign.formats.background` of kind :data:`JOB`) into the disk cache, where
:func:`cached_relaxation` finds it for the runs that follow.

:func:`relaxation_alongside` starts the relaxation a run needs on a spare core (a forked
process on Linux, when this process has two or more cores), so that
a first run on a robot computes its bound while it searches instead of before; the same
function, the same seed, the same numbers, in the time of the longer of the two.
"""

from __future__ import annotations

import math
import os
import pickle
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..criteria import Bounds, Criterion
from ..formats import background, cache
from ..models import KinematicModel
from ..models.base import model_fingerprint

__all__ = ["Relaxation", "relaxation_design", "cached_relaxation", "relaxation_alongside",
           "PendingRelaxation", "start_background", "wait", "clear_cache", "SEED", "JOB"]

#: The seed of the candidates (the relaxation does not depend on the user's seed).
SEED = 0
#: Version of the stored relaxations: bump when their computation changes.
_VERSION = 1
_MEMORY: dict[str, "Relaxation"] = {}
#: A background computation younger than this (seconds) is taken to be still running.
_BUILD_STALE_S = 900.0
#: Longest wait (s) for a relaxation computed beside the search; then it is computed here.
_WAIT_S = 900.0
#: The kind of the background jobs that compute a tight relaxation (keyed by its cache key).
JOB = "relaxation"


@dataclass(frozen=True)
class Relaxation:
    """The approximate design for ``k0`` poses and its certified bounds (any k: :meth:`bounds_for`)."""

    k0: int
    bounds_k0: Bounds
    kw_gap: float           # KW efficiency gap over the box of the certificate
    seconds: float
    n_params: int

    def bounds_for(self, k: int) -> Bounds:
        """The certified bounds for every plan of k poses."""
        b, r = self.bounds_k0, self.k0 / float(k)
        return replace(b, log_det_max=b.log_det_max + self.n_params * math.log(k / self.k0),
                       a_min=b.a_min * r, linear_min={n: v * r for n, v in b.linear_min.items()})


def _key(model: KinematicModel, criterion: Criterion, options: dict[str, Any]) -> str:
    return model_fingerprint(model, criterion.name, repr(sorted(options.items())), _VERSION)


def _to_json(rel: Relaxation) -> dict[str, Any]:
    b = rel.bounds_k0
    return {"k0": rel.k0, "kw_gap": rel.kw_gap, "seconds": rel.seconds, "n_params": rel.n_params,
            "log_det_max": b.log_det_max, "a_min": b.a_min, "source": b.source,
            "linear_min": dict(b.linear_min), "sources": dict(b.sources)}


def _from_json(d: dict[str, Any] | None, n_params: int) -> Relaxation | None:
    """The stored relaxation, or None when there is none or it is not one of this model's."""
    try:
        if d is None or int(d["n_params"]) != n_params:
            return None
        b = Bounds(float(d["log_det_max"]), float(d["a_min"]), str(d["source"]),
                   {str(k): float(v) for k, v in d["linear_min"].items()},
                   {str(k): str(v) for k, v in d["sources"].items()})
        return Relaxation(int(d["k0"]), b, float(d["kw_gap"]), float(d["seconds"]), n_params)
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def relaxation_design(model: KinematicModel, k: int, criterion: Criterion,
                      options: dict[str, Any]) -> tuple[Relaxation, bool]:
    """The relaxation for ``criterion`` with candidate ``options``; (it, whether it was cached).

    ``k`` is only used when nothing is cached (the relaxation is computed as for k poses).
    """
    import time

    from ..candidates import CandidateSettings
    from .candidate import box_design

    hit = cached_relaxation(model, criterion, options)
    if hit is not None:
        return hit, True
    key = _key(model, criterion, options)
    t0 = time.perf_counter()
    st = CandidateSettings.from_options({"polish": False, **options}, "method 'auto'")
    out, source = box_design(model, k, criterion, st, np.random.default_rng(SEED), "relax",
                             where="method 'auto'")
    b = replace(out.bounds, source=source, sources={n: source for n in out.bounds.sources})
    rel = Relaxation(int(k), b, float(out.info.get("kw_gap", np.nan)), time.perf_counter() - t0,
                     model.n_params)
    _remember(key, rel)
    cache.write("relaxation", key, _to_json(rel))
    return rel, False


def _remember(key: str, rel: Relaxation) -> None:
    if len(_MEMORY) > 16:
        _MEMORY.clear()
    _MEMORY[key] = rel


def _spare_core() -> bool:
    """Whether a forked process can run beside this one: two or more cores for this process,
    the ``fork`` start method, and this process not a daemon (which may not have children)."""
    import multiprocessing as mp

    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    # Linux only: fork is the start method there, and its BLAS (OpenBLAS) is fork-safe; on
    # macOS a forked child of a process that used system frameworks may crash.
    return (cores >= 2 and sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()
            and not mp.current_process().daemon)


def _alongside_main(conn: Any, model: KinematicModel, k: int, criterion: Criterion,
                    options: dict[str, Any]) -> None:
    """The forked process: the relaxation, sent back (and stored in the disk cache)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller stops it (Ctrl-C reaches both)
    try:
        conn.send(("ok", relaxation_design(model, k, criterion, options)[0]))
    except BaseException:  # noqa: BLE001 - the caller computes it itself and sees the error
        conn.send(("failed", None))
    finally:
        conn.close()


class PendingRelaxation:
    """A relaxation computed beside the caller's work (or when asked for, without a spare
    core): :meth:`result` waits for it; :meth:`cancel` stops it."""

    def __init__(self, model: KinematicModel, k: int, criterion: Criterion,
                 options: dict[str, Any], hit: Relaxation | None) -> None:
        self._args = (model, int(k), criterion, dict(options))
        self._hit, self._proc, self._conn = hit, None, None
        if hit is None and _spare_core():
            import multiprocessing as mp

            fork = mp.get_context("fork")
            self._conn, child = fork.Pipe(duplex=False)
            try:
                self._proc = fork.Process(target=_alongside_main, args=(child, *self._args),
                                          daemon=True, name="optdesign-relaxation")
                with warnings.catch_warnings():
                    # Python >= 3.12 warns on any fork of a process with threads; the threads
                    # here are BLAS pools, which OpenBLAS shuts down and restarts around a fork
                    # (pthread_atfork), and the child runs only this package's numerics. A
                    # child that hung anyway is given up after _WAIT_S (result()).
                    warnings.filterwarnings("ignore", r".*multi-threaded.*fork", DeprecationWarning)
                    self._proc.start()
            except OSError:                     # no process to be had: computed when asked
                self._proc = None
            finally:
                child.close()

    @property
    def alongside(self) -> bool:
        """Whether a process computes it beside the caller."""
        return self._proc is not None

    def result(self) -> tuple[Relaxation, bool]:
        """(the relaxation, whether it came from a cache); computed here if the process failed."""
        if self._hit is not None:
            return self._hit, True
        got = None
        if self._proc is not None:
            try:
                got = self._conn.recv() if self._conn.poll(_WAIT_S) else None
            except (EOFError, OSError):         # the process died: compute it here
                got = None
            finally:
                self.cancel(wait=got is not None)
        if got is not None and got[0] == "ok":
            model, _, criterion, options = self._args
            _remember(_key(model, criterion, options), got[1])
            self._hit = got[1]
            return got[1], False
        return relaxation_design(*self._args)

    def cancel(self, wait: bool = False) -> None:
        """Stop the process (if any) and release it; ``wait``: let it exit by itself first
        (it has sent its result and stored it)."""
        if self._proc is not None:
            if wait:
                self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join()
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None


def relaxation_alongside(model: KinematicModel, k: int, criterion: Criterion,
                         options: dict[str, Any]) -> PendingRelaxation:
    """:func:`relaxation_design` started beside the caller's work: from the cache at once, else
    in a forked process on a spare core, else (one core, no ``fork``) when asked for."""
    return PendingRelaxation(model, k, criterion, options, cached_relaxation(model, criterion, options))


def cached_relaxation(model: KinematicModel, criterion: Criterion,
                      options: dict[str, Any]) -> Relaxation | None:
    """The relaxation with these options if this process or the disk cache has it (no work)."""
    key = _key(model, criterion, options)
    hit = _MEMORY.get(key) or _from_json(cache.read("relaxation", key), model.n_params)
    if hit is not None:
        _MEMORY[key] = hit
    return hit


def start_background(model: KinematicModel, k: int, criterion: Criterion, options: dict[str, Any]) -> bool:
    """Compute the relaxation with ``options`` in a detached, niced process that stores it in
    the disk cache; whether one was started. Nothing starts when the cache is off, when it is
    stored already, or when another process is computing it (a fresh marker file)."""
    folder = cache.cache_dir()
    key = _key(model, criterion, options)
    if folder is None or background.running(JOB, key) is not None or cached_relaxation(
            model, criterion, options) is not None:
        return False
    marker, job = folder / f"relaxation-{key}.building", folder / f"relaxation-{key}.job"
    try:
        if not background.claim(marker, _BUILD_STALE_S):
            return False                  # another process is computing it
        job.write_bytes(pickle.dumps((model, int(k), criterion.name, dict(options))))
        cmd = [sys.executable, "-m", "optdesign.solvers.relax_cache", str(job), str(marker)]
        # The child imports this very package, installed or not (a checkout on sys.path).
        root = str(Path(__file__).resolve().parents[2])
        path = os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONPATH": path}
        # A process group of its own: a Ctrl-C in the terminal stops the design, not this
        # (background.BACKGROUND: why not a session of its own).
        if background.launch(JOB, key, cmd, env=env):
            return True
        raise OSError("the background process did not start")
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        for f in (marker, job):  # an optimisation only: the design goes on without it
            try:
                f.unlink()
            except OSError:
                pass
        return False


def wait(timeout: float = 300.0) -> bool:
    """Wait for the background computations this process started; whether all finished."""
    return background.wait(JOB, timeout)


def _background_main(job: str, marker: str) -> None:
    """The background process: compute the relaxation of the job file into the disk cache."""
    from ..criteria import get

    try:
        model, k, name, options = pickle.loads(Path(job).read_bytes())
        relaxation_design(model, k, get(name, "method 'auto'"), options)
    finally:
        for f in (job, marker):
            try:
                os.unlink(f)
            except OSError:
                pass


def clear_cache() -> None:
    """Forget every relaxation kept in memory (tests; the disk cache is left as it is)."""
    _MEMORY.clear()


if __name__ == "__main__":
    _background_main(sys.argv[1], sys.argv[2])
