"""evaluate gives every robot a certified bound: the one the relax method certifies, cached.

A spatial or URDF plan used to print ``D-efficiency: n/a (no bound known)``. The facade now
computes the bound ``design(model, m, method="relax", seed=0)`` reports (the same number, so
two plan files are measured against one bound), once per robot and pose count.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import optdesign
from optdesign import _certified_bounds as CB
from optdesign import criteria as C
from optdesign import design, load_example
from optdesign.cli import main
from optdesign.errors import InvalidInputError
from optdesign.evaluation import evaluate as evaluate_values
from optdesign.plan import Plan

M = 20  # one pose count for every test here: the bound is computed once per process


@pytest.fixture(scope="module")
def ur5_relax():  # noqa: ANN201
    model = load_example("ur5")
    return model, design(model, M, method="relax", seed=0)


def test_the_bound_is_the_one_relax_certifies(ur5_relax) -> None:
    model, res = ur5_relax
    ev = optdesign.evaluate(model, res.plan)
    assert ev.bounds.log_det_max == res.bounds.log_det_max and ev.bounds.a_min == res.bounds.a_min
    assert ev.bounds.source == res.bounds.source == "relaxation"
    # Efficiencies follow from the bound by their definitions.
    p = model.n_params
    assert ev.d_efficiency == pytest.approx(np.exp((ev.log_det - res.bounds.log_det_max) / p), rel=1e-12)
    assert ev.a_efficiency == pytest.approx(res.bounds.a_min / ev.a_value, rel=1e-12)
    assert ev.d_efficiency == pytest.approx(res.evaluation.d_efficiency, rel=1e-12)


def test_two_plans_are_compared_against_one_bound(ur5_relax) -> None:
    model, res = ur5_relax
    other = Plan(model.random_poses(M, np.random.default_rng(5)), model.joint_names, model.name)
    a, b = optdesign.evaluate(model, res.plan), optdesign.evaluate(model, other)
    assert a.bounds.log_det_max == b.bounds.log_det_max
    assert b.d_efficiency < a.d_efficiency <= 1 + 1e-9  # the designed plan beats a random one
    # The value layer stays bound-free for spatial arms (the solvers use it).
    assert evaluate_values(model, other).d_efficiency is None
    assert optdesign.evaluate(model, other, bounds=None).d_efficiency is None


def test_the_cache_is_keyed_by_kinematics_noise_limits_and_count(ur5_relax, monkeypatch) -> None:
    model, res = ur5_relax
    optdesign.evaluate(model, res.plan)  # computed (or cached) once
    calls = []
    monkeypatch.setattr(CB, "_relax_bounds", lambda mdl, m, *a: calls.append(m) or C.Bounds(1.0, 1.0, "x"))
    optdesign.evaluate(load_example("ur5"), res.plan)  # a fresh load of the same robot: cached
    assert calls == []
    key = CB.model_fingerprint(model, M)
    assert key == CB.model_fingerprint(load_example("ur5"), M)
    assert key != CB.model_fingerprint(model, M + 1)
    noisier = optdesign.load_robot(_variant(model, "noise_std_m = 5e-5", "noise_std_m = 6e-5"))
    narrower = optdesign.load_robot(_variant(model, "[-180, 180]]", "[-170, 170]]"))
    assert len({key, CB.model_fingerprint(noisier, M), CB.model_fingerprint(narrower, M)}) == 3


def _variant(model, old: str, new: str) -> str:  # noqa: ANN001
    import tempfile

    from optdesign.io import example_path

    text = example_path("ur5").read_text()
    assert old in text
    path = f"{tempfile.mkdtemp()}/ur5.toml"
    with open(path, "w") as f:
        f.write(text.replace(old, new))
    return path


def test_bad_bounds_argument_is_one_line() -> None:
    with pytest.raises(InvalidInputError, match="'bounds' parameter of evaluate"):
        optdesign.evaluate("paper-6dof", "paper-6dof-eq10", bounds="tight")
    with pytest.raises(InvalidInputError, match="'bounds' parameter of evaluate"):
        optdesign.evaluate("paper-6dof", "paper-6dof-eq10", bounds=3)


def test_cli_evaluate_prints_both_efficiencies_with_the_source(ur5_relax, tmp_path, capsys) -> None:
    model, res = ur5_relax
    path = tmp_path / "plan.csv"
    res.plan.to_csv(path)
    assert main(["evaluate", "--example", "ur5", "--plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "n/a" not in out and "relaxation bound" in out
    assert f"{res.evaluation.d_efficiency:.6f}" in out


def test_disk_cache_under_the_users_folder(ur5_relax, tmp_path, monkeypatch) -> None:
    model, res = ur5_relax
    monkeypatch.setenv(CB.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(CB, "_MEMORY", {})  # a new process: nothing in memory
    monkeypatch.setattr(CB, "_KNOWN", {})   # (nor the bounds its designs reported)
    monkeypatch.setattr(CB, "_relax_bounds", lambda mdl, m, *a: C.Bounds(600.0, 1e-9, "relaxation"))
    assert optdesign.evaluate(model, res.plan).bounds.log_det_max == pytest.approx(600.0, abs=1e-9)
    files = list((tmp_path / "cache").glob("bounds-*.json"))
    # Kept for one pose (without a prior every pose count restates it): 600 - p log M.
    per_pose = json.loads(files[0].read_text())["log_det_max"]
    assert len(files) == 1 and per_pose == pytest.approx(600.0 - model.n_params * np.log(M), abs=1e-9)
    monkeypatch.setattr(CB, "_MEMORY", {})  # another new process: only the disk remembers
    monkeypatch.setattr(CB, "_KNOWN", {})
    monkeypatch.setattr(CB, "_relax_bounds", lambda mdl, m, *a: pytest.fail("recomputed"))
    assert optdesign.evaluate(model, res.plan).bounds.log_det_max == pytest.approx(600.0, abs=1e-9)
    files[0].write_text("{not json")  # a damaged cache file is computed again, not trusted
    monkeypatch.setattr(CB, "_MEMORY", {})
    monkeypatch.setattr(CB, "_KNOWN", {})
    monkeypatch.setattr(CB, "_relax_bounds", lambda mdl, m, *a: C.Bounds(601.0, 1e-9, "relaxation"))
    assert optdesign.evaluate(model, res.plan).bounds.log_det_max == pytest.approx(601.0, abs=1e-9)
    # never inside the package
    import pathlib
    assert not list(pathlib.Path(optdesign.__file__).parent.rglob("bounds-*.json"))


def test_evaluate_reports_against_the_tightest_known_bound_never_a_design_s_looser_one(monkeypatch) -> None:
    """A design's bound may be a coarse relaxation (valid, loose). evaluate of another plan
    of the same problem takes the tighter certificate; the design's own plan keeps the
    design's numbers; every design and evaluate of the problem after it use the tighter one."""
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    meas = Measurement("position", markers=[[0.05, 0.0, 0.03]], noise_std_m=5e-5)
    model = identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0, 0], [0.3, 0, 0],
                                        measurement=meas, name="dh3"))
    m = model.min_poses + 2
    monkeypatch.setattr(CB, "_MEMORY", {})
    monkeypatch.setattr(CB, "_KNOWN", {})
    coarse = {"method": "relax", "n_candidates": 60, "starts": 1, "box_rounds": 0, "polish": False}
    # A valid bound of this problem, tighter than the coarse relaxation's: the certificate here.
    tight = design(model, m, method="exchange", n_candidates=60, starts=1, polish=False, seed=0).bounds
    calls = []
    monkeypatch.setattr(CB, "_relax_bounds", lambda *a: calls.append(1) or C.Bounds(
        tight.log_det_max, tight.a_min, "relaxation"))
    monkeypatch.setattr(CB, "_KNOWN", {})
    loose = design(model, m, seed=0, **coarse)
    assert loose.bounds.log_det_max > tight.log_det_max + 1.0 and loose.bounds.a_min < tight.a_min
    own = optdesign.evaluate(model, loose.plan)          # the design's own plan: its numbers
    assert own.d_efficiency == loose.evaluation.d_efficiency and calls == []
    other = model.random_poses(m, np.random.default_rng(1))
    ev = optdesign.evaluate(model, other)                # another plan: the certificate
    assert calls == [1]
    assert (ev.bounds.log_det_max, ev.bounds.a_min) == (tight.log_det_max, tight.a_min)
    assert ev.d_efficiency == pytest.approx(np.exp((ev.log_det - tight.log_det_max) / model.n_params),
                                            rel=1e-12)
    # known now: the design's plan, and a new design of the problem, are measured against it
    assert optdesign.evaluate(model, loose.plan).bounds.log_det_max == tight.log_det_max
    again = design(model, m, seed=0, **coarse)
    assert again.bounds.log_det_max == tight.log_det_max and calls == [1]
    assert optdesign.evaluate(model, again.plan).d_efficiency == again.evaluation.d_efficiency
