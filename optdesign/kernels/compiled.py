"""Compiled per-pose kernels: CasADi's generated C, built once per robot.

The NLP engine (:mod:`optdesign.solvers.nlp.engine`) evaluates, for every pose, the weighted Jacobian, its first
derivatives and a contraction of its second derivatives through CasADi functions, which
CasADi's virtual machine runs. The same functions generated as C and compiled (``cc -O2``)
give the same numbers to the last bit and run 7-17x faster (UR5 and IRB 120, 12-40 poses),
which is most of a screening run of ``auto`` and a good part of an IPOPT iteration.

Compiling takes seconds, so it is done once per robot, in the background, into the on-disk
cache (:mod:`optdesign.formats.cache`): a run uses the library an earlier run built, and
otherwise starts the build and uses the virtual machine until the build's first stage
(``-O0``, about half a second) is ready, when
:func:`~optdesign.solvers.nlp.engine.get_engine` moves to it (a
screened search, which evaluates the kernels thousands of times, waits for that stage
instead); the second stage (``-O2``) replaces it for the runs that follow. A
library is checked against the virtual machine when it is loaded; one that disagrees (or
does not load) is deleted and not used. The build is a background job of
:mod:`optdesign.formats.background` (kind :data:`JOB`).

No kernels are compiled when the disk cache is off, when ``OPTDESIGN_COMPILE`` is ``0`` or
``off``, or when no C compiler is found (``CC``, else ``cc`` or ``gcc`` on the path).
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..formats import background, cache
from ..models import KinematicModel
from ..models.base import model_fingerprint

__all__ = ["COMPILE_ENV", "FINAL", "QUICK", "JOB", "kernels", "kernels_ready", "wait", "library_path",
           "quick_path"]

#: The environment variable that turns compiling off (``0``, ``off``, ``no``, ``false``).
COMPILE_ENV = "OPTDESIGN_COMPILE"
#: The stages of a build: the quick ``-O0`` library, then the final ``-O2`` one (its J and
#: dJ/dq kernel ~20 % faster than at ``-O1`` on UR5 and IRB 120, the same numbers to the bit).
QUICK, FINAL = "-O0", "-O2"
#: Version of the generated kernels: bump when the engine's functions change.
_VERSION = 3
#: A build younger than this (seconds) is taken to be still running in another process.
_BUILD_STALE_S = 300.0
#: Longest wait (seconds) for a build's quick stage asked for now (about a second is usual).
_NOW_TIMEOUT_S = 30.0
#: The kind of the background jobs that build kernels (keyed by the library's path).
JOB = "kernels"


def _compiler() -> str | None:
    if os.environ.get(COMPILE_ENV, "").strip().lower() in ("0", "off", "no", "false", "none"):
        return None
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc.split()[0]) and cc
    return shutil.which("cc") or shutil.which("gcc")


def library_path(model: KinematicModel, names: Sequence[str], *extra: Any) -> Path | None:
    """Where the compiled kernels of ``model`` live (None: the disk cache is off): the
    ``-O2`` library; the quick ``-O0`` one, until it is built, is :func:`quick_path` of it.

    Keyed by the robot without its measuring cell (the pose kernels do not depend on it: one
    library serves the robot in every cell, and its box bound); kernels that depend on the
    cell name it in ``extra``."""
    folder = cache.cache_dir()
    if folder is None:
        return None
    import casadi as ca

    if getattr(model, "cell", None) is not None and hasattr(model, "with_setup"):
        model = model.with_setup(cell=None)
    key = model_fingerprint(model, "kernels", tuple(names), *extra, _VERSION, ca.__version__)
    return folder / f"kernels-{key}.so"


def quick_path(path: Path) -> Path:
    """The quick stage's library beside the final one. A file name of its own: a process
    that loaded it loads the final library later as a new one (the dynamic loader hands back
    the library already loaded under a name, whatever the file under that name is now)."""
    return path.with_name(f"{path.stem}.quick.so")


def _stages(path: Path) -> tuple[tuple[Path, str], ...]:
    return ((path, FINAL), (quick_path(path), QUICK))


def kernels(model: KinematicModel, functions: Sequence[Any], now: bool = False,
            path: Path | None = None, build: bool = True) -> tuple[list[Any], str | None]:
    """The compiled forms of ``functions`` (CasADi functions of one pose), or the functions
    themselves; (functions, the stage compiled: :data:`FINAL`, :data:`QUICK` or None). Starts
    a background build when none exists; ``now``: its quick first stage (``-O0``) is built
    here first, for a caller about to spend more than that in the virtual machine (a screened
    search: thousands of evaluations). ``path``: :func:`library_path` when known; ``build``:
    whether a missing library may be built at all."""
    functions = list(functions)
    if _compiler() is None:
        return functions, None
    path = path or library_path(model, [f.name() for f in functions])
    if path is None:
        return functions, None
    hit = _load_best(path, functions)
    if hit is None and build:
        _start_build(path, functions, now)
        if now:
            hit = _load_best(path, functions)
    return hit or (functions, None)


def _load_best(path: Path, functions: list[Any]) -> tuple[list[Any], str] | None:
    """The best stage on disk that loads: (its functions, the stage), or None."""
    for lib, stage in _stages(path):
        if lib.is_file():
            loaded = _load(lib, functions)
            if loaded is not None:
                return loaded, stage
    return None


def kernels_ready(path: Path | None, stage: str | None) -> bool:
    """Whether a library better than ``stage`` (None: the virtual machine) is on disk at
    ``path`` (:func:`library_path`), so that an engine may be built again on it; from a build
    of this process or another's."""
    if path is None or stage == FINAL or _compiler() is None:
        return False
    return path.is_file() or (stage is None and quick_path(path).is_file())


def _symbol(f: Any) -> str:
    return f"optdesign_{f.name()}"


def _load(path: Path, functions: list[Any]) -> list[Any] | None:
    """The library's functions when each equals its virtual-machine form at a test input."""
    import casadi as ca

    try:
        out = [ca.external(_symbol(f), str(path)) for f in functions]
        rng = np.random.default_rng(0)
        for f, g in zip(functions, out):
            args = [rng.uniform(-2.0, 2.0, f.size_in(i)) for i in range(f.n_in())]
            for a, b in zip(f.call(args), g.call(args)):
                a, b = np.asarray(a), np.asarray(b)
                if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(a).max())):
                    raise ValueError("the compiled kernel disagrees with CasADi's")
        return out
    except Exception:  # noqa: BLE001 - a damaged, foreign or stale library: never used
        try:
            path.unlink()
        except OSError:
            pass
        return None


def _start_build(path: Path, functions: list[Any], now: bool = False) -> None:
    """Generate the C source and compile it in a detached background process (``now``: its
    ``-O0`` stage here, the ``-O2`` one in the background)."""
    import casadi as ca

    proc = background.running(JOB, path)
    if proc is not None:
        if now:                                   # this process's build: wait for its first stage
            end = time.monotonic() + _NOW_TIMEOUT_S
            while (not any(lib.is_file() for lib, _ in _stages(path)) and proc.poll() is None
                   and time.monotonic() < end):
                time.sleep(0.01)
        return
    marker = path.with_suffix(".building")
    try:
        if not background.claim(marker, _BUILD_STALE_S):
            return                                # another process is building it
        # CodeGenerator wants an identifier for a name: no dots or dashes.
        stem = f"build_{path.stem.replace('-', '_')}_{os.getpid()}"
        cg = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for f in functions:
            sym = [ca.SX.sym(f"x{i}", f.sparsity_in(i)) for i in range(f.n_in())]
            cg.add(ca.Function(_symbol(f), sym, f.call(sym)))
        cg.generate(str(path.parent) + os.sep)
    except Exception:  # noqa: BLE001 - the cache is an optimisation: the VM serves
        try:
            marker.unlink()
        except OSError:
            pass
        return
    src, tmp = path.parent / f"{stem}.c", path.parent / f"{stem}.so"
    q = shlex.quote
    # Two builds: -O0 is ready in about half a second (7x the virtual machine), in time for
    # the run that started it; -O2 (~20x) then replaces it for the runs after.
    cc, tmp0, fast = _compiler(), path.parent / f"{stem}_0.so", quick_path(path)
    quick = f"{cc} -O0 -shared -fPIC -o {q(str(tmp0))} {q(str(src))} && mv -f {q(str(tmp0))} {q(str(fast))}; "
    if now and _run_now(quick, tmp0) and fast.is_file():
        quick = ""
    # The quick library goes once the final one is there (a process using it keeps its copy).
    cmd = (quick + f"{cc} {FINAL} -shared -fPIC -o {q(str(tmp))} {q(str(src))} && mv -f {q(str(tmp))} {q(str(path))}"
           f" && rm -f {q(str(fast))}; rm -f {q(str(src))} {q(str(tmp))} {q(str(tmp0))} {q(str(marker))}")
    # A process group of its own (background.BACKGROUND): a Ctrl-C in the terminal stops the
    # design, not the build, which finishes (or fails, leaving nothing) after this process
    # has exited.
    background.launch(JOB, path, ["sh", "-c", cmd])


def _run_now(cmd: str, leftover: Path) -> bool:
    """Run a build stage here (its shell command); whether it ran to its end."""
    try:
        subprocess.run(["sh", "-c", cmd], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=_NOW_TIMEOUT_S, check=False)
        return True
    except (OSError, subprocess.TimeoutExpired):
        return False                              # the background build tries again
    finally:
        try:
            leftover.unlink()
        except OSError:
            pass


def wait(timeout: float = 120.0) -> bool:
    """Wait for the builds this process started; whether all finished in ``timeout`` s."""
    return background.wait(JOB, timeout)
