"""Pairs screened by bounding spheres before coal's exact query: the same verdict and the same
amounts, bit for bit, as asking coal about every pair, on real URDF shapes."""

from __future__ import annotations

import numpy as np
import pytest

import optdesign.cell.collision as collision
from optdesign import load_robot
from optdesign.io.robot_files import load_example

from .test_cell_real_geometry import _robot_file


def _model(name, tmp_path):  # noqa: ANN001, ANN202
    return load_example(name) if name == "ur5-urdf-cell" else load_robot(_robot_file(tmp_path, name))


@pytest.mark.parametrize("name", ["ur5-urdf-cell", "ur10", "z1"])
def test_screened_check_equals_every_pair_asked(name, tmp_path, monkeypatch):
    model = _model(name, tmp_path)
    meshes = model.cell.self_collision.meshes
    rng = np.random.default_rng(8)
    q = np.vstack([model.random_poses(300, rng), model.cell.sample_feasible(model, 40, rng)])
    asked = []
    cls = type(meshes)
    real = cls._screened
    monkeypatch.setattr(cls, "_screened", staticmethod(lambda st, tf: asked.append(r := real(st, tf)) or r))
    v = model.cell.violations(model, q)
    ok = model.cell.feasible(model, q)
    hit = meshes.collides(model, q)
    monkeypatch.setattr(collision, "SCREEN", False)
    v0 = model.cell.violations(model, q)
    np.testing.assert_array_equal(v.amounts, v0.amounts)
    np.testing.assert_array_equal(v.where_index, v0.where_index)
    np.testing.assert_array_equal(ok, model.cell.feasible(model, q))
    np.testing.assert_array_equal(hit, meshes.collides(model, q))
    # not vacuous: self-collisions occur, and the screen spared coal most of the pairs
    assert hit.any() and (~hit).any()
    n_asked = sum(len(a) for a in asked)
    assert n_asked < 0.8 * len(asked) * meshes.n_pairs
