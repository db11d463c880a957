"""Pictures in a measuring cell: poses numbered in small multiples with the lines of sight, the map
only over the feasible workspace, and a missing matplotlib said in one line before any work."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.cli import main


@pytest.fixture(scope="module")
def cell_plan():
    model = optdesign.load_example("ur5-cell")
    return model, optdesign.design(model, 30, method="exchange", seed=0).plan


def test_many_poses_are_small_multiples_each_numbered_with_lines_of_sight(cell_plan, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from optdesign.plot import POSES_PER_PANEL, plot_poses

    model, plan = cell_plan
    pic = plot_poses(model, plan, out=tmp_path / "p.png")
    axes = [ax for ax in pic.figure.axes if hasattr(ax, "get_zlim")]
    assert pic.data["panels"] == len(axes) == -(-plan.n_poses // POSES_PER_PANEL)
    numbers = sorted(int(t.get_text()) for ax in axes for t in ax.texts if t.get_text().strip().isdigit())
    assert numbers == list(range(1, plan.n_poses + 1))  # every pose once, as in the plan
    tracker = np.asarray(model.cell.tracker_position, dtype=float)
    markers = model.measure(plan.q).reshape(plan.n_poses, -1, 3)
    for i, ax in enumerate(axes):
        sight = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
        group = markers[i * POSES_PER_PANEL:(i + 1) * POSES_PER_PANEL].reshape(-1, 3)
        assert len(sight) == group.shape[0]
        for ln, p in zip(sight, group):  # from the tracker to that pose's marker
            xs, ys, zs = ln.get_data_3d()
            assert np.allclose([xs[0], ys[0], zs[0]], tracker) and np.allclose([xs[1], ys[1], zs[1]], p)
    assert (tmp_path / "p.png").stat().st_size > 0


def test_the_map_covers_the_feasible_workspace_only(cell_plan) -> None:
    from optdesign.plot import accuracy_map

    model, plan = cell_plan
    amap = accuracy_map(model, plan, grid=40, samples=20_000, seed=3)
    # independently: the same draws, kept where the cell accepts them, binned
    q = model.random_poses(20_000, np.random.default_rng(3))
    ok = np.asarray(model.cell.feasible(model, q), dtype=bool)
    p = model.measure(q[ok])
    e = amap.x_edges
    ix = np.clip(np.searchsorted(e, p[:, 0], side="right") - 1, 0, e.size - 2)
    iy = np.clip(np.searchsorted(e, p[:, 1], side="right") - 1, 0, e.size - 2)
    hit = np.zeros_like(amap.rho, dtype=bool)
    hit[iy, ix] = True
    assert np.array_equal(~np.isnan(amap.rho), hit)
    assert amap.feasible_fraction == pytest.approx(ok.mean())
    # the marker box starts at x = -0.2 m: nothing is mapped behind it (the wall at -0.35 m)
    centres = 0.5 * (e[:-1] + e[1:])
    assert np.all(np.isnan(amap.rho[:, centres < -0.2 - (e[1] - e[0])]))
    assert not np.all(model.cell.feasible(model, model.random_poses(2000, 0)))  # the cell does cut


def test_a_missing_matplotlib_is_one_line_before_any_work(monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    import optdesign.plot as plot

    monkeypatch.setitem(sys.modules, "matplotlib", None)

    def no_work(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the map was computed")

    monkeypatch.setattr(plot, "accuracy_map", no_work)
    code = main(["plot", "map", "--example", "paper-2dof", "--plan", "paper-2dof-set1", "--out",
                 str(tmp_path / "m.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "pip install 'optdesign-calib[plot]'" in err
    assert not (tmp_path / "m.png").exists()
