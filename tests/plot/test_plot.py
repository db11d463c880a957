"""Pictures: files that open, non-blank, and numbers that agree with independent computations."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from optdesign import InvalidInputError, KinematicModel, Plan, load_example, load_plan
from optdesign.models import finite_difference_jacobian
from optdesign.plot import (accuracy_map, joint_space_rho, plot_accuracy_map, plot_poses, plot_std,
                            pose_polylines)

mpimg = pytest.importorskip("matplotlib.image")

SIGMA = 1e-4  # noise of the shipped paper robots, metres


def rho_by_finite_differences(model: KinematicModel, plan_q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """rho(q) from scratch: Jacobians by central differences of measure(), C = (sum J^T J / s^2)^-1."""
    h = 1e-7

    def jac(qq: np.ndarray) -> np.ndarray:
        return finite_difference_jacobian(model, qq, h=h)  # (m, r, p)

    J = jac(plan_q) / SIGMA
    cov = np.linalg.inv(np.einsum("kri,krj->ij", J, J))
    Jq = jac(q)
    return np.sqrt(np.einsum("kri,ij,krj->k", Jq, cov, Jq))


def image_stats(path: Path) -> tuple[tuple[int, ...], float, int]:
    img = mpimg.imread(path)
    rgb = img[..., :3].reshape(-1, 3)
    return img.shape, float(rgb.var()), len(np.unique(np.round(rgb * 255).astype(int), axis=0))


def test_map_png_shows_the_rho_range_found_by_brute_force(tmp_path: Path) -> None:
    model = load_example("paper-2dof")
    plan = Plan(np.array([[0.0, 0.3], [0.0, 2.0], [0.0, -1.0]]))  # not optimal: rho varies
    out = tmp_path / "map.png"
    pic = plot_accuracy_map(model, plan, out, grid=60, samples=40_000)
    shape, var, colours = image_stats(out)
    assert shape[0] > 200 and shape[1] > 200
    assert var > 0 and colours > 20
    # rho does not depend on q1; a cell at radius r holds the poses q2 and -q2: its value is
    # the larger of the two. Brute force over q2 in [0, pi]:
    q2 = np.linspace(0, np.pi, 2001)
    both = [rho_by_finite_differences(model, plan.q, np.column_stack([np.zeros_like(q2), s * q2]))
            for s in (1, -1)]
    worst = np.maximum(*both) * 1e3
    lo, hi = pic.data["color_range_mm"]
    assert hi == pytest.approx(worst.max(), rel=1e-3)
    assert lo == pytest.approx(worst.min(), rel=0.02)  # the outermost cells are only partly reached
    clim = pic.figure.axes[0].images[0].get_clim()
    assert clim == pytest.approx((lo, hi))


def test_map_of_optimal_plans_is_flat_at_the_closed_form_value() -> None:
    # When eq. (4) holds, C = diag(s^2/m, s^2/(m l_i^2)) and each column of J has norm 1 or l_i,
    # so rho^2 = 2 n s^2 / m everywhere. Paper-2dof, q2 = +-90 deg: 0.1414 mm, the paper's
    # "0.14 mm" for Set #2 in Fig. 1. Paper-6dof, plan (10): 0.1 mm.
    m2 = load_example("paper-2dof")
    amap = accuracy_map(m2, Plan(np.array([[0.0, np.pi / 2], [0.0, -np.pi / 2]])), grid=30, samples=5000)
    assert amap.rho_min == pytest.approx(SIGMA * np.sqrt(2) , rel=1e-9)
    assert amap.rho_max == pytest.approx(SIGMA * np.sqrt(2), rel=1e-9)
    m6 = load_example("paper-6dof")
    amap6 = accuracy_map(m6, load_plan("paper-6dof-eq10"), grid=30, samples=5000)
    assert amap6.rho_max == pytest.approx(SIGMA, rel=1e-9)
    # the sampled points fill the planar reach and never leave it
    reached = np.isfinite(amap6.rho)
    assert reached.mean() > 0.3
    yy, xx = np.meshgrid(0.5 * (amap6.y_edges[1:] + amap6.y_edges[:-1]),
                         0.5 * (amap6.x_edges[1:] + amap6.x_edges[:-1]), indexing="ij")
    cell = amap6.x_edges[1] - amap6.x_edges[0]
    assert np.all(np.hypot(xx, yy)[reached] <= m6.link_lengths.sum() + cell)


def test_joint_space_rho_matches_finite_differences() -> None:
    model = load_example("paper-2dof")
    plan = Plan(np.array([[0.0, 0.3], [0.0, 2.0], [0.0, -1.0]]))
    (q2,), rho = joint_space_rho(model, plan, points=37)
    ref = rho_by_finite_differences(model, plan.q, np.column_stack([np.full_like(q2, 0.7), q2]))  # any q1
    assert np.allclose(rho, ref, rtol=1e-6)


def test_map_svg_and_joint_space_curve(tmp_path: Path) -> None:
    model = load_example("paper-2dof")
    plans = [Plan(np.array([[0.0, 0.3], [0.0, 2.0], [0.0, -1.0]])),
             Plan(np.array([[0.0, np.pi / 2], [0.0, -np.pi / 2]]))]
    out = tmp_path / "curve.svg"
    pic = plot_accuracy_map(model, plans, out, labels=["bad", "optimal"], space="joint")
    text = out.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    ax = pic.figure.axes[0]
    assert [ln.get_label() for ln in ax.get_lines()] == ["bad", "optimal"]
    assert np.allclose(ax.get_lines()[1].get_ydata(), np.sqrt(2) * SIGMA * 1e3)
    assert pic.data["plans"][1]["rho_max_mm"] == pytest.approx(np.sqrt(2) * 0.1)


def test_pose_silhouettes_end_at_the_measured_points(tmp_path: Path) -> None:
    model = load_example("paper-6dof")
    plan = load_plan("paper-6dof-eq10")
    lines = pose_polylines(model, plan.q)
    assert lines.shape == (12, 7, 2)
    assert np.array_equal(lines, model.joint_positions(plan.q))  # the model's hook, as for serial arms
    assert np.allclose(lines[:, -1], model.measure(plan.q))
    seg = np.linalg.norm(np.diff(lines, axis=1), axis=-1)
    assert np.allclose(seg, model.link_lengths)
    out = tmp_path / "poses.png"
    pic = plot_poses(model, plan, out, labels=["eq. (10)"])
    assert pic.data["view"] == "silhouettes"
    shape, var, colours = image_stats(out)
    assert var > 0 and colours > 10


class Point3(KinematicModel):
    """A non-planar model measuring a 3-D point, linear in its 3 parameters (offsets of x, y, z)."""

    name = "point3"
    joint_names = ("a", "b")
    joint_types = ("revolute", "prismatic")
    param_names = ("dx", "dy", "dz")
    param_kinds = ("length",) * 3
    meas_names = ("x", "y", "z")
    lower = np.array([-np.pi, 0.0])
    upper = np.array([np.pi, 1.0])
    param_scales = np.ones(3)
    noise_std = np.full(3, 1e-4)

    def measure(self, q, params=None):  # noqa: ANN001, ANN201
        q = np.atleast_2d(q)
        d = np.zeros(3) if params is None else np.asarray(params)
        return np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0]), q[:, 1]]) + d

    def jacobian(self, q):  # noqa: ANN001, ANN201
        return np.broadcast_to(np.eye(3), (np.atleast_2d(q).shape[0], 3, 3)).copy()

    def symbolic_jacobian(self, q):  # noqa: ANN001, ANN201
        raise NotImplementedError


def test_non_planar_models_fall_back_to_measured_points(tmp_path: Path) -> None:
    model = Point3()
    plan = Plan(np.array([[0.0, 0.2], [1.0, 0.5], [2.0, 0.9]]), model.joint_names)
    pic = plot_poses(model, plan, tmp_path / "p3.png")
    assert pic.data["view"] == "measured_points"
    assert pic.figure.axes[0].name == "3d"
    amap = accuracy_map(model, plan, grid=10, samples=1000)  # top view over (x, y)
    assert amap.rho_max == pytest.approx(1e-4 * np.sqrt(3 / 3), rel=1e-9)  # J = I, C = s^2/3 I


def test_std_bars_have_the_heights_of_table_1(tmp_path: Path) -> None:
    model = load_example("paper-6dof")
    plans = [load_plan("paper-6dof-eq10"), Plan(model.random_poses(12, 5))]
    out = tmp_path / "std.png"
    pic = plot_std(model, plans, out, labels=["proposed", "random"])
    ax_len, ax_ang = pic.figure.axes[:2]
    # Horizontal bars (one row per parameter): the std is each bar's width.
    heights = np.array([b.get_width() for b in ax_len.patches])[:6]
    assert np.allclose(heights, SIGMA / np.sqrt(12) * 1e3)  # 0.0289 mm
    mdeg = np.array([b.get_width() for b in ax_ang.patches])[:6]
    assert np.allclose(mdeg, np.degrees(SIGMA / (np.sqrt(12) * model.link_lengths)) * 1e3)
    assert np.round(mdeg, 2).tolist() == [1.18, 1.50, 1.65, 2.07, 2.76, 4.13]  # Table 1
    assert set(pic.data["plans"][1]["std_mm"]) == {f"dl_{i}" for i in range(1, 7)}
    shape, var, colours = image_stats(out)
    assert var > 0 and colours > 10


def test_bad_outputs_and_missing_matplotlib(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model = load_example("paper-2dof")
    plan = Plan(np.array([[0.0, np.pi / 2], [0.0, -np.pi / 2]]))
    with pytest.raises(InvalidInputError, match="suffix"):
        plot_std(model, plan, tmp_path / "x.txt")
    with pytest.raises(InvalidInputError, match="does not exist"):
        plot_std(model, plan, tmp_path / "no" / "x.png")
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)  # import fails as if not installed
    with pytest.raises(InvalidInputError, match=r"pip install 'optdesign-calib\[plot\]'"):
        plot_std(model, plan, tmp_path / "x.png")


# -- readable pictures ------------------------------------------------------------------------------
def _saved_region(fig, path: Path):  # noqa: ANN001, ANN202
    """The figure region (inches) the PNG holds: the whole canvas, or the tight box plus padding."""
    from matplotlib.transforms import Bbox

    h, w = mpimg.imread(path).shape[:2]
    dpi = 110
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()  # the figure was drawn without pyplot
    fig.draw(renderer)
    tight = fig.get_tightbbox(renderer).padded(0.12)
    for region in (fig.bbox_inches, tight):
        if abs(region.width * dpi - w) <= 2 and abs(region.height * dpi - h) <= 2:
            return Bbox(region), renderer
    raise AssertionError(f"the PNG ({w} x {h}) is neither the canvas nor the tight box")


def _inside(ext, region, dpi: float) -> bool:  # noqa: ANN001
    x0, y0, x1, y1 = (v / dpi for v in (ext.x0, ext.y0, ext.x1, ext.y1))
    return region.x0 - 1e-3 <= x0 and x1 <= region.x1 + 1e-3 and region.y0 - 1e-3 <= y0 and y1 <= region.y1 + 1e-3


def test_poses_3d_labels_are_inside_the_picture_and_poses_are_numbered(tmp_path: Path) -> None:
    model = load_example("ur5")
    plan = Plan(model.random_poses(40, 3), model.joint_names)
    out = tmp_path / "poses.png"
    pic = plot_poses(model, plan, out)
    ax = pic.figure.axes[0]
    region, renderer = _saved_region(pic.figure, out)
    for label in (ax.xaxis.label, ax.yaxis.label, ax.zaxis.label, ax.title):
        assert _inside(label.get_window_extent(renderer), region, pic.figure.dpi), label.get_text()
    # Each pose's number sits at its measured point (the model's own forward kinematics).
    numbers = {t.get_text().strip(): np.array(t.get_position_3d()) for a in pic.figure.axes
               if hasattr(a, "get_zlim") for t in a.texts}  # 40 poses: small multiples of 10
    tips = model.measure(plan.q)
    assert set(numbers) == {str(j + 1) for j in range(40)}
    for j in range(40):
        assert np.allclose(numbers[str(j + 1)], tips[j])
    # The base plane z = 0 is drawn under the poses.
    floors = [c for c in ax.collections if c.get_label() == "base plane z = 0"]
    assert len(floors) == 1


def test_poses_3d_draws_the_cell(tmp_path: Path) -> None:
    import copy
    from types import SimpleNamespace

    model = load_example("ur5")
    cell = SimpleNamespace(planes=[(np.array([0.0, 0.0, -0.3]), np.array([0.0, 0.0, 1.0]))],
                           marker_box=(np.array([-0.5, -0.5, -0.2]), np.array([0.5, 0.5, 0.7])),
                           tracker_position=np.array([1.5, 0.5, 0.3]),
                           feasible=lambda model, q: np.ones(len(np.atleast_2d(q)), bool))
    if hasattr(model, "with_setup"):
        with_cell = model.with_setup(cell=cell)
    else:  # before the setup contract is merged: the attribute the picture reads
        with_cell = copy.copy(model)
        object.__setattr__(with_cell, "cell", cell)
    plan = Plan(model.random_poses(10, 3), model.joint_names)
    pic = plot_poses(with_cell, plan, tmp_path / "cell.png")
    assert pic.data["cell"] is True
    ax = pic.figure.axes[0]
    labels = [t.get_text() for t in ax.get_legend().texts]
    assert {"cell planes", "marker box", "tracker"} <= set(labels)
    plane = next(c for c in ax.collections if c.get_label() == "cell planes")
    # The plane patch lies in the plane (z = -0.3).
    verts = np.asarray(plane._vec[:3].T if hasattr(plane, "_vec") else [])
    if verts.size:
        assert np.allclose(verts[:, 2], -0.3)
    tracker = next(ln for ln in ax.lines if ln.get_label() == "tracker")
    assert np.allclose(np.ravel(tracker.get_data_3d()), [1.5, 0.5, 0.3])
    assert plot_poses(model, plan).data["cell"] is False


def test_std_of_many_parameters_is_laid_out_vertically(tmp_path: Path) -> None:
    model = load_example("ur5")  # 25 identifiable parameters
    plans = [Plan(model.random_poses(40, 1), model.joint_names), Plan(model.random_poses(30, 2), model.joint_names)]
    out = tmp_path / "std.png"
    pic = plot_std(model, plans, out)
    h, w = mpimg.imread(out).shape[:2]
    assert w <= 1000 and h > w  # a page's width, growing down (was 3366 x 440 for 26 parameters)
    region, renderer = _saved_region(pic.figure, out)
    for ax in pic.figure.axes:
        for t in [*ax.get_yticklabels(), ax.xaxis.label, ax.title]:
            assert _inside(t.get_window_extent(renderer), region, pic.figure.dpi), t.get_text()
        names = [t.get_text() for t in ax.get_yticklabels()]
        kind = "length" if ax.get_xlabel().endswith("[mm]") else "angle"
        assert names == [n for n, k in zip(model.param_names, model.param_kinds) if k == kind]


def test_a_failed_picture_write_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.figure import Figure

    model = load_example("paper-2dof")
    plan = Plan(np.array([[0.0, np.pi / 2], [0.0, -np.pi / 2]]))
    out = tmp_path / "std.png"
    out.write_bytes(b"the old picture")

    def broken(self, fname, **kwargs):  # noqa: ANN001, ANN202
        Path(fname).write_bytes(b"half a pic")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(InvalidInputError, match="No space left"):
        plot_std(model, plan, out)
    assert out.read_bytes() == b"the old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["std.png"]  # no temporary file left
    monkeypatch.undo()
    out.chmod(0o640)
    plot_std(model, plan, out)
    assert mpimg.imread(out).shape[0] > 100  # a good write replaces it
    assert out.stat().st_mode & 0o777 == 0o640  # and keeps the file's permissions


def test_poses_3d_draws_the_keepouts_where_they_are(tmp_path: Path) -> None:
    """The fixture box and the tripod cylinder of the FANUC cell: the box's lines are its 12 edges
    (each along one axis, the corners its min/max); the cylinder's lines lie on its surface, from
    one end's plane to the other's."""
    model = load_example("fanuc-lrmate200id-cell")
    vols = {v.name: v for v in model.cell.keepouts}
    assert {v.kind for v in vols.values()} == {"box", "cylinder"}
    plan = Plan(model.cell.sample_feasible(model, 12, np.random.default_rng(0)), model.joint_names)
    ax = plot_poses(model, plan, tmp_path / "cell.png").figure.axes[0]
    assert "keep-out volumes" in [t.get_text() for t in ax.get_legend().texts]
    for name, vol in vols.items():
        lines = [np.array(ln.get_data_3d()).T for ln in ax.lines if ln.get_gid() == f"keepout:{name}"]
        assert lines, name
        pts = np.concatenate(lines)
        if vol.kind == "box":
            assert len(lines) == 12
            assert np.allclose(pts.min(axis=0), vol.lower) and np.allclose(pts.max(axis=0), vol.upper)
            for seg in lines:  # an edge: two corners differing in one coordinate
                assert np.count_nonzero(~np.isclose(seg[0], seg[1])) == 1
                assert np.all(np.isclose(seg, vol.lower) | np.isclose(seg, vol.upper))
        else:
            h = (pts - vol.base) @ vol.axis
            radial = np.linalg.norm(pts - vol.base - h[:, None] * vol.axis, axis=1)
            np.testing.assert_allclose(radial, vol.radius, atol=1e-9)
            assert np.allclose(h.min(), 0.0) and np.allclose(h.max(), vol.length)
            assert np.all(np.isclose(h, 0.0) | np.isclose(h, vol.length))  # circles at the ends, sides end there
