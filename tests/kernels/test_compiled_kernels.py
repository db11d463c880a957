"""Compiled per-pose kernels of the NLP engine against CasADi's virtual machine.

The truth is the virtual machine's evaluation of the same CasADi functions: the compiled
library must give the same Jacobians, derivatives and Hessian contractions, and an engine on
it the same objective, gradient and Hessian. A damaged library is never used.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

pytest.importorskip("casadi")

from optdesign import criteria as C  # noqa: E402
from optdesign.formats import cache  # noqa: E402
from optdesign.formats import background  # noqa: E402
from optdesign.kernels import compiled  # noqa: E402
from optdesign.solvers.nlp.engine import Engine  # noqa: E402

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler")


@pytest.fixture
def arm():  # noqa: ANN201
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    return identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                       measurement=Measurement(noise_std_m=1e-4), name="arm3"))


@pytest.fixture
def folder(tmp_path, monkeypatch):  # noqa: ANN001, ANN201
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    monkeypatch.delenv(compiled.COMPILE_ENV, raising=False)
    monkeypatch.setattr(background, "_JOBS", {})
    return tmp_path


def _built_engine(arm, m: int = 5, crit=C.D) -> Engine:  # noqa: ANN001
    eng = Engine(arm, m, crit)
    if not eng.compiled:
        assert compiled.wait(120.0)
        eng = Engine(arm, m, crit)
    return eng


@needs_cc
def test_the_compiled_engine_equals_the_virtual_machine(arm, folder, monkeypatch) -> None:  # noqa: ANN001
    first = Engine(arm, 5, C.D)
    assert not first.compiled                    # nothing built yet: the VM serves, a build starts
    fast = _built_engine(arm)
    assert fast.compiled and list(folder.glob("kernels-*.so"))
    monkeypatch.setenv(compiled.COMPILE_ENV, "0")
    slow = Engine(arm, 5, C.D)
    assert not slow.compiled
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = arm.random_poses(5, rng).reshape(-1)
        a, b = fast.derivatives(x, 2), slow.derivatives(x, 2)
        assert a.value == pytest.approx(b.value, rel=1e-13, abs=0)
        np.testing.assert_allclose(a.grad, b.grad, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(a.hess, b.hess, rtol=1e-10, atol=1e-12)
        Ja, Da = fast.jacobians(x)
        Jb, Db = slow.jacobians(x)
        np.testing.assert_allclose(Ja, Jb, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(Da, Db, rtol=1e-12, atol=1e-14)


@needs_cc
def test_a_damaged_library_is_deleted_and_not_used(arm, folder) -> None:  # noqa: ANN001
    _built_engine(arm)
    lib = next(folder.glob("kernels-*.so"))
    lib.write_bytes(b"not a shared library")
    eng = Engine(arm, 5, C.D)
    assert not eng.compiled
    assert compiled.wait(120.0)                  # the damaged file went; a new build replaced it
    assert Engine(arm, 5, C.D).compiled


def test_nothing_is_compiled_when_turned_off(arm, folder, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv(compiled.COMPILE_ENV, "off")
    assert not Engine(arm, 4, C.D).compiled
    monkeypatch.setenv(compiled.COMPILE_ENV, "1")
    monkeypatch.setenv(cache.CACHE_ENV, "off")      # no disk cache: nowhere to keep a library
    assert not Engine(arm, 4, C.D).compiled
    monkeypatch.setenv(cache.CACHE_ENV, str(folder))
    monkeypatch.setenv("CC", "/nonexistent/cc")     # no compiler: the virtual machine serves
    assert not Engine(arm, 4, C.D).compiled
    assert background.jobs(compiled.JOB) == [] and not list(folder.glob("kernels-*"))


@needs_cc
def test_an_engine_moves_to_the_kernels_once_they_are_built(arm, folder) -> None:  # noqa: ANN001
    """The run that starts the build uses the kernels as soon as they are ready: the cached
    engine of that shape (and the IPOPT solver on it) is built again, with the same figures."""
    from optdesign.solvers.nlp.engine import clear_engines, get_engine
    from optdesign.solvers.nlp.ipopt import get_solver

    clear_engines()
    vm = get_engine(arm, 6, C.D)
    assert not vm.compiled and background.jobs(compiled.JOB)
    s_vm = get_solver(arm, 6, C.D)
    assert compiled.wait(120.0)
    fast = get_engine(arm, 6, C.D)
    assert fast.compiled and fast is not vm and get_engine(arm, 6, C.D) is fast
    assert get_solver(arm, 6, C.D) is not s_vm
    x = arm.random_poses(6, np.random.default_rng(1)).reshape(-1)
    np.testing.assert_allclose(fast.derivatives(x, 1).grad, vm.derivatives(x, 1).grad, rtol=1e-11)
    clear_engines()


@needs_cc
def test_compile_now_builds_the_quick_stage_first(arm, folder) -> None:  # noqa: ANN001
    """A screened search asks for the kernels now: the engine is compiled from its first call
    (the -O0 stage built before it returns), the -O2 stage follows in the background, and
    both give the virtual machine's figures."""
    import os

    from optdesign.solvers.nlp.engine import clear_engines, get_engine

    clear_engines()
    eng = get_engine(arm, 5, C.D, compile_now=True)
    assert eng.compiled and eng.kernel_stage == compiled.QUICK
    assert [p.name for p in folder.glob("kernels-*.so")] == [compiled.quick_path(eng.library).name]
    procs = background.jobs(compiled.JOB)
    assert len(procs) == 1                              # the -O2 stage, in the background
    # in a process group of its own (a Ctrl-C in the terminal does not reach it), in the same
    # session (so that its nice value is honoured under autogroup scheduling)
    if procs[0].poll() is None:
        try:
            assert os.getpgid(procs[0].pid) == procs[0].pid != os.getpgid(0)
            assert os.getsid(procs[0].pid) == os.getsid(0)
        except ProcessLookupError:                      # it finished in between
            pass
    assert compiled.wait(120.0)
    # the final library replaces the quick one on disk, and this process moves to it (a file
    # of another name: the loader would hand back the quick one under the same name)
    assert [p.name for p in folder.glob("kernels-*.so")] == [eng.library.name]
    later = get_engine(arm, 5, C.D)
    assert later is not eng and later.kernel_stage == compiled.FINAL
    assert get_engine(arm, 5, C.D) is later
    os.environ[compiled.COMPILE_ENV] = "0"
    try:
        vm = Engine(arm, 5, C.D)
    finally:
        del os.environ[compiled.COMPILE_ENV]
    x = arm.random_poses(5, np.random.default_rng(2)).reshape(-1)
    for e in (eng, later):
        np.testing.assert_allclose(e.derivatives(x, 2).hess, vm.derivatives(x, 2).hess, rtol=1e-10, atol=1e-12)
    clear_engines()


def test_compile_now_without_a_compiler_stays_on_the_virtual_machine(arm, folder, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert not Engine(arm, 4, C.D, compile_now=True).compiled
    assert background.jobs(compiled.JOB) == [] and not list(folder.glob("kernels-*"))
