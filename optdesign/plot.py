"""Pictures of plans: the accuracy map over the workspace, the poses, the std per parameter.

matplotlib is an optional dependency (``pip install 'optdesign-calib[plot]'``),
imported inside the functions that draw, so ``import optdesign`` and
``import optdesign.plot`` stay cheap. Figures are built with
:class:`matplotlib.figure.Figure` directly, never through ``pyplot``: no GUI
backend is touched, so drawing works the same with or without a display (the
Agg renderer writes PNG, the SVG renderer SVG, chosen by the file suffix).

The numbers behind each picture are computed by plain numpy functions
(:func:`accuracy_map`, :func:`joint_space_rho`, :func:`pose_polylines`),
usable and testable without matplotlib.

- ``map``: the seed paper's Fig. 1. ``rho(q)`` (:func:`optdesign.evaluation.position_error_rms`,
  the RMS position error left after calibrating with the plan) over the
  workspace: poses are sampled inside the joint limits and each cell of a
  Cartesian grid shows the largest rho of the poses whose measured point
  falls in it. For a planar chain rho does not depend on q1 (a rotation of the
  whole arm rotates the Jacobian's rows and leaves ``trace(J C J^T)``
  unchanged), which the sampler exploits.
- ``poses``: the arm silhouettes of a plan (planar chains in 2-D, serial arms in
  3-D), or the measured points for models that do not give their joint positions.
- ``std``: the predicted std of every parameter, several plans side by side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ._validation import Bool, Instance, Int, NoneOr, StrPath, validate_params
from ._plot_numbers import AccuracyMap, accuracy_map, joint_space_rho, plan_covariance, pose_polylines
from .errors import InvalidInputError
from .evaluation import evaluate
from .models import KinematicModel, PlanarModel
from .plan import Plan

__all__ = ["Picture", "AccuracyMap", "accuracy_map", "joint_space_rho", "plan_covariance",
           "pose_polylines", "plot_accuracy_map", "plot_poses", "plot_std", "PLOT_KINDS",
           "MATPLOTLIB_MISSING", "require_matplotlib", "picture_writer"]

MATPLOTLIB_MISSING = "plotting needs matplotlib: pip install 'optdesign-calib[plot]'"
#: The kinds of picture, as named on the command line.
PLOT_KINDS = ("map", "poses", "std")
_SUFFIXES = (".png", ".svg", ".pdf")


@dataclass(frozen=True)
class Picture:
    """A drawn figure and the figures (numbers) it shows.

    Attributes
    ----------
    kind : str
        ``"map"``, ``"poses"`` or ``"std"``.
    figure : matplotlib.figure.Figure
        The figure (save it again, or change it).
    path : Path or None
        Where it was written (None if not written).
    data : dict
        JSON-ready numbers shown by the figure (e.g. ``rho_max_mm`` per plan).
    """

    kind: str
    figure: Any
    path: Path | None
    data: dict[str, Any] = field(default_factory=dict)


# -- drawing ------------------------------------------------------------------------------------
def require_matplotlib() -> None:
    """Raise the one-line hint :data:`MATPLOTLIB_MISSING` when matplotlib cannot be imported.

    Called first by every drawing function and by the commands' checks of ``--plot`` / ``--out``,
    so that a missing matplotlib is said before any work (an accuracy map can take a minute).
    """
    import importlib.util

    try:
        found = importlib.util.find_spec("matplotlib") is not None
    except (ImportError, ValueError):  # a module entry set to None, a broken install
        found = False
    if not found:
        raise InvalidInputError(MATPLOTLIB_MISSING)


def _check_out(out: str | Path | None) -> Path | None:
    require_matplotlib()
    if out is None:
        return None
    from .formats.files import check_output_path

    p = check_output_path(out)
    if p.suffix.lower() not in _SUFFIXES:
        raise InvalidInputError(f"cannot tell the picture format of {out} from its suffix "
                                f"{p.suffix or '(none)'}; use {', '.join(_SUFFIXES)}.")
    return p


def _figure(width: float, height: float) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise InvalidInputError(MATPLOTLIB_MISSING) from None
    return Figure(figsize=(width, height), layout="constrained")


def picture_writer(fig: Any, path: Path) -> Any:
    """The function that renders ``fig`` into the file it is given, in the format of ``path``'s
    suffix (for :func:`optdesign.formats.files.atomic_write` and ``atomic_write_all``).
    ``bbox_inches="tight"`` keeps every label inside the picture (3-D axis labels escape
    constrained layout)."""
    fmt = path.suffix.lower().lstrip(".")
    meta = {"Software": "optdesign"} if fmt == "png" else None
    return lambda tmp: fig.savefig(tmp, format=fmt, dpi=110, bbox_inches="tight",
                                   pad_inches=0.12, metadata=meta)


def _save(fig: Any, path: Path | None) -> None:
    """Write ``fig`` to ``path`` atomically: a temporary file in the same folder, then a rename.

    A failed write (a full disk, an error while rendering) leaves any existing picture intact
    and no partial file; a reader never sees a half-written one.
    """
    if path is None:
        return
    from .formats.files import atomic_write

    atomic_write(path, picture_writer(fig, path))


def _plans(plans: Plan | NDArray[np.float64] | Sequence[Any]) -> list[Plan]:
    if isinstance(plans, Plan):
        return [plans]
    if isinstance(plans, np.ndarray):
        return [Plan(plans)]
    out = [p if isinstance(p, Plan) else Plan(np.asarray(p, dtype=float)) for p in plans]
    if not out:
        raise InvalidInputError("no plan given to plot.")
    return out


def _labels(plans: list[Plan], labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [p.source or f"plan {i + 1}" for i, p in enumerate(plans)]
    labels = [str(s) for s in labels]
    if len(labels) != len(plans):
        raise InvalidInputError(f"{len(labels)} label(s) for {len(plans)} plan(s).")
    return labels


def _short(label: str, width: int = 40) -> str:
    return label if len(label) <= width else label[: width - 3] + "..."


# long: argument checks, the two spaces and the figure layout of the public function, top to bottom
@validate_params({"model": Instance(KinematicModel, what="a KinematicModel"),
                  "out": NoneOr(StrPath()), "samples": Int(1, None), "seed": NoneOr(Int(0, None)),
                  "progress": NoneOr(Bool())})
def plot_accuracy_map(model: KinematicModel, plans: Plan | Sequence[Plan], out: str | Path | None = None,
                      labels: Sequence[str] | None = None, space: str = "cartesian", grid: int = 100,
                      samples: int = 200_000, seed: int | None = 0,
                      progress: bool | None = None) -> Picture:
    """Draw rho, the RMS position error after calibration, over the workspace (the paper's Fig. 1).

    One panel per plan, one colour scale (mm) shared by all panels, the
    plan's measured points marked.

    Parameters
    ----------
    model : KinematicModel
    plans : Plan or sequence of Plan
    out : str or Path, optional
        ``.png``, ``.svg`` or ``.pdf`` file to write.
    labels : sequence of str, optional
        Panel titles (default: each plan's source).
    space : {"cartesian", "joint"}
        Cartesian map (any model with two measured coordinates), or rho over
        the joints it depends on (planar, 2 or 3 joints: a curve rho(q2) for 2
        links, a map rho(q2, q3) for 3).
    grid, samples, seed, progress
        As :func:`accuracy_map`.

    Returns
    -------
    Picture
        ``data``: ``color_range_mm`` [min, max] of the colour scale, and per plan
        ``rho_max_mm`` and ``rho_min_mm``.
    """
    path = _check_out(out)
    plans_ = _plans(plans)
    labels_ = _labels(plans_, labels)
    if space not in ("cartesian", "joint"):
        raise InvalidInputError(f"The 'space' parameter of plot_accuracy_map must be one of 'cartesian', "
                                f"'joint'. Got {space!r} instead.")
    k = len(plans_)
    per_plan = []
    if space == "joint":
        results = [joint_space_rho(model, p) for p in plans_]
        fig = _figure(5.0 * (1 if model.n_joints == 2 else k) + 1.0, 4.0)
        if model.n_joints == 2:
            ax = fig.add_subplot(1, 1, 1)
            for (axes, rho), lab in zip(results, labels_):
                ax.plot(np.degrees(axes[0]), rho * 1e3, label=_short(lab))
            ax.set_xlabel(f"{model.joint_names[1]} [deg]")
            ax.set_ylabel(r"$\rho$ [mm]")
            ax.set_title(f"{model.name}: RMS position error after calibration")
            ax.grid(True, alpha=0.3)
            ax.legend()
            lo = min(float(r.min()) for _, r in results) * 1e3
            hi = max(float(r.max()) for _, r in results) * 1e3
        else:
            lo = min(float(r.min()) for _, r in results) * 1e3
            hi = max(float(r.max()) for _, r in results) * 1e3
            axs = [fig.add_subplot(1, k, i + 1) for i in range(k)]
            im = None
            for ax, (axes, rho), lab in zip(axs, results, labels_):
                ext = [*np.degrees(axes[0][[0, -1]]), *np.degrees(axes[1][[0, -1]])]
                im = ax.imshow(rho * 1e3, origin="lower", extent=ext, aspect="auto", vmin=lo, vmax=hi,
                               cmap="viridis")
                ax.set_xlabel(f"{model.joint_names[1]} [deg]")
                ax.set_ylabel(f"{model.joint_names[2]} [deg]")
                ax.set_title(_short(lab))
            fig.colorbar(im, ax=axs, label=r"$\rho$ [mm]")
        for (_, rho), lab in zip(results, labels_):
            per_plan.append({"label": lab, "rho_max_mm": float(rho.max()) * 1e3,
                             "rho_min_mm": float(rho.min()) * 1e3})
    else:
        maps = [accuracy_map(model, p, grid=grid, samples=samples, seed=seed, progress=progress)
                for p in plans_]
        lo = min(m.rho_min for m in maps) * 1e3
        hi = max(m.rho_max for m in maps) * 1e3
        fig = _figure(4.2 * k + 1.2, 4.2)
        axs = [fig.add_subplot(1, k, i + 1) for i in range(k)]
        im = None
        for ax, amap, plan, lab in zip(axs, maps, plans_, labels_):
            ext = [amap.x_edges[0], amap.x_edges[-1], amap.y_edges[0], amap.y_edges[-1]]
            im = ax.imshow(amap.rho * 1e3, origin="lower", extent=ext, vmin=lo, vmax=hi, cmap="viridis",
                           interpolation="nearest")
            pts = model.measure(plan.q)
            ax.plot(pts[:, 0], pts[:, 1], "o", ms=4, mfc="white", mec="black", mew=0.8,
                    label="measurement poses")
            ax.set_aspect("equal")
            ax.set_xlabel(f"{amap.axis_names[0]} [m]")
            ax.set_ylabel(f"{amap.axis_names[1]} [m]")
            where = "" if model.cell is None else \
                f", feasible workspace ({amap.feasible_fraction:.0%} of the samples)"
            ax.set_title(f"{_short(lab)}\nmax $\\rho$ = {amap.rho_max * 1e3:.3g} mm{where}", fontsize=10)
            per_plan.append({"label": lab, "rho_max_mm": amap.rho_max * 1e3, "rho_min_mm": amap.rho_min * 1e3,
                             "n_samples": amap.n_samples, "feasible_fraction": amap.feasible_fraction})
        fig.colorbar(im, ax=axs, label=r"$\rho$ [mm] (worst pose in each cell)")
        axs[0].legend(loc="lower left", fontsize=8)
    _save(fig, path)
    return Picture("map", fig, path, {"space": space, "color_range_mm": [lo, hi], "plans": per_plan})


@validate_params({"model": Instance(KinematicModel, what="a KinematicModel"),
                  "out": NoneOr(StrPath())})
def plot_poses(model: KinematicModel, plans: Plan | Sequence[Plan], out: str | Path | None = None,
               labels: Sequence[str] | None = None) -> Picture:
    """Draw the poses of each plan: arm silhouettes for planar chains, measured points otherwise.

    Planar chains: one polyline per pose from the base through every joint
    (dots) to the measured point (cross), the reach circle dashed. Models with
    a ``joint_positions`` hook are drawn the same way in 3-D, over the base
    plane (z = 0) and, when the model carries a measuring cell (``model.cell``),
    its planes, marker box and tracker (see :mod:`optdesign._plot_scene` for
    the attributes read). Other models fall back to the measured points
    ``model.measure(q)`` in 3-D (2-D if only two coordinates are measured).
    Every measured point carries its pose's number (1-based, the plan's row).

    Parameters
    ----------
    model : KinematicModel
    plans : Plan or sequence of Plan
    out : str or Path, optional
        ``.png``, ``.svg`` or ``.pdf`` file to write.
    labels : sequence of str, optional

    Returns
    -------
    Picture
        ``data``: ``view`` (``"silhouettes"`` or ``"measured_points"``), ``cell`` (whether a
        cell was drawn) and ``n_poses`` per plan.
    """
    path = _check_out(out)
    plans_ = _plans(plans)
    labels_ = _labels(plans_, labels)
    for p in plans_:
        evaluate(model, p, where="plot")  # shape, limits, names: the usual messages
    lines = [pose_polylines(model, p.q) for p in plans_]
    view = "silhouettes" if all(ln is not None for ln in lines) else "measured_points"
    dims = lines[0].shape[2] if view == "silhouettes" else min(3, model.n_meas)
    cell = model.cell if dims == 3 else None
    panels = _pose_panels(plans_, labels_, lines)
    k = len(panels)
    cols = k if len(plans_) > 1 else min(k, 3)
    rows = -(-k // cols)
    side = 6.0 if dims == 3 else 4.8
    fig = _figure(side * cols, side * rows)
    for i, (plan, lab, ln, first) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d" if dims == 3 else None)
        _draw_plan_poses(ax, model, plan, ln, view, dims, cell, first)
        names = list(model.meas_names[:dims]) if view == "measured_points" else ["x", "y", "z"][:dims]
        ax.set_xlabel(f"{names[0]} [m]")
        ax.set_ylabel(f"{names[1]} [m]")
        if dims == 3:
            ax.set_zlabel(f"{names[2]} [m]")
        else:
            ax.set_aspect("equal")
            ax.grid(True, alpha=0.3)
        what = "poses" if view == "silhouettes" else "measured points (the model gives no joint positions)"
        span = f"poses {first + 1}-{first + plan.n_poses} of {lab and _short(lab)}" if k > len(plans_) else \
            f"{_short(lab)}\n{plan.n_poses} {what}"
        ax.set_title(f"{span}, numbered as in the plan", fontsize=10)
    _save(fig, path)
    return Picture("poses", fig, path, {"view": view, "cell": cell is not None, "panels": k,
                                        "plans": [{"label": lab, "n_poses": p.n_poses}
                                                  for p, lab in zip(plans_, labels_)]})


#: Most poses drawn in one panel of a single plan's poses picture; more are split into small
#: multiples of this many (30 silhouettes in one view overlap beyond reading).
POSES_PER_PANEL = 10


def _pose_panels(plans: list[Plan], labels: list[str], lines: list[Any]) -> list[tuple[Plan, str, Any, int]]:
    """(plan, label, polylines, first pose index) per panel: one per plan, or a single plan's
    poses in groups of :data:`POSES_PER_PANEL`."""
    if len(plans) > 1 or plans[0].n_poses <= POSES_PER_PANEL:
        return [(p, lab, ln, 0) for p, lab, ln in zip(plans, labels, lines)]
    plan, lab, ln = plans[0], labels[0], lines[0]
    out = []
    for a in range(0, plan.n_poses, POSES_PER_PANEL):
        b = min(a + POSES_PER_PANEL, plan.n_poses)
        st = None if plan.stations is None else plan.stations[a:b]
        out.append((plan.replace(q=plan.q[a:b], stations=st), lab, None if ln is None else ln[a:b], a))
    return out


def _draw_plan_poses(ax: Any, model: KinematicModel, plan: Plan, ln: NDArray[np.float64] | None,
                     view: str, dims: int, cell: Any, first: int = 0) -> None:
    """One panel of :func:`plot_poses`: silhouettes or points, numbers (from ``first + 1``),
    floor and cell, and the lines of sight from the tracker to the measured points."""
    from ._plot_scene import draw_cell, draw_floor, draw_sight_lines, label_poses, pose_colours, set_equal_3d

    colours = pose_colours(plan.n_poses)
    if view == "silhouettes":
        alpha, lw = (0.85, 1.4) if plan.n_poses <= 12 else (0.55, 0.9)  # many poses: lighter lines
        for j, pts in enumerate(ln):
            ax.plot(*pts.T, "-", color=colours[j], lw=lw, alpha=alpha)
            ax.plot(*pts[1:-1].T, "o", color=colours[j], ms=2.5, alpha=alpha)
            ax.plot(*pts[-1:].T, "x", color=colours[j], ms=6, mew=1.5)
        tips = ln[:, -1, :]
        allpts = ln.reshape(-1, dims)
        ax.plot(*np.zeros((dims, 1)), "ks", ms=6, label="base")
        if isinstance(model, PlanarModel):
            t = np.linspace(0, 2 * np.pi, 361)
            r = float(np.sum(model.link_lengths))
            ax.plot(r * np.cos(t), r * np.sin(t), "--", color="0.6", lw=0.8)
    else:
        tips = model.measure(plan.q)[:, :dims]
        allpts = np.vstack([tips, np.zeros((1, dims))])
        ax.scatter(*tips.T, c=colours, s=18)
    label_poses(ax, tips, colours, first)
    if dims == 3:
        draw_floor(ax, allpts)
        extra = draw_cell(ax, cell, allpts) if cell is not None else []
        if cell is not None:
            draw_sight_lines(ax, cell, model.measure(plan.q).reshape(plan.n_poses, -1, 3))
        set_equal_3d(ax, np.vstack([allpts, np.zeros((1, 3)), *extra]))
        ax.view_init(elev=22, azim=-60)
        if cell is not None:
            ax.legend(loc="upper left", fontsize=7)


@validate_params({"model": Instance(KinematicModel, what="a KinematicModel"),
                  "out": NoneOr(StrPath())})
def plot_std(model: KinematicModel, plans: Plan | Sequence[Plan], out: str | Path | None = None,
             labels: Sequence[str] | None = None, prior: Any = None) -> Picture:
    """Horizontal bar chart of the predicted std of every parameter, one bar per plan.

    With ``prior`` (:class:`optdesign.prior.Prior`: measured poses, tolerances) the plans'
    bars are the posterior std (prior and plan together) and a grey hatched bar above them
    shows the prior std: before and after augmentation side by side.

    One row per parameter, in the model's order (grouped by joint), lengths in
    mm (upper panel) and angles in mdeg (lower panel), from
    :func:`optdesign.evaluate`. The picture grows in height with the parameter
    count and keeps a page's width, so 26 parameters read at a normal size.

    Parameters
    ----------
    model : KinematicModel
    plans : Plan or sequence of Plan
    out : str or Path, optional
        ``.png``, ``.svg`` or ``.pdf`` file to write.
    labels : sequence of str, optional
    prior : Prior, optional

    Returns
    -------
    Picture
        ``data["plans"]``: per plan, ``label``, ``std_mm`` (lengths) and ``std_mdeg`` (angles),
        each a mapping parameter name -> std; with a prior, ``data["prior"]`` likewise.
    """
    path = _check_out(out)
    plans_ = _plans(plans)
    labels_ = _labels(plans_, labels)
    evs = [evaluate(model, p, where="plot", prior=prior) for p in plans_]
    if prior is not None:
        evs, labels_ = _with_prior_row(model, prior, evs, labels_)
    kinds = np.array(model.param_kinds)
    groups = [(kind, unit, factor) for kind, unit, factor in
              (("length", "mm", 1e3), ("angle", "mdeg", np.degrees(1.0) * 1e3)) if np.any(kinds == kind)]
    k = len(evs)
    counts = [int(np.count_nonzero(kinds == kind)) for kind, _, _ in groups]
    row = 0.09 * k + 0.12  # inches per parameter: k bars and a gap
    fig = _figure(7.0, 1.3 + row * sum(counts) + 0.7 * len(groups))
    axs = fig.subplots(len(groups), 1, squeeze=False, gridspec_kw={"height_ratios": counts})[:, 0]
    height = 0.8 / k
    per_plan: list[dict[str, Any]] = [{"label": lab, "std_mm": {}, "std_mdeg": {}} for lab in labels_]
    for ax, (kind, unit, factor) in zip(axs, groups):
        idx = np.flatnonzero(kinds == kind)
        y = np.arange(idx.size)
        for i, (ev, lab) in enumerate(zip(evs, labels_)):
            vals = ev.std[idx] * factor
            is_prior = prior is not None and i == 0
            shown = np.where(np.isfinite(vals), vals, 0.0)  # a direction the prior does not see
            ax.barh(y + (i - (k - 1) / 2) * height, shown, height, label=_short(lab, 30),
                    color="0.75" if is_prior else f"C{(i - (prior is not None)) % 10}",
                    hatch="//" if is_prior else None, edgecolor="0.4" if is_prior else None)
            per_plan[i][f"std_{unit}"] = {model.param_names[j]: float(v) for j, v in zip(idx, vals)}
        ax.set_yticks(y, [model.param_names[j] for j in idx], fontsize=8)
        ax.set_ylim(idx.size - 0.5, -0.5)  # the first parameter on top, as in the tables
        ax.set_xlabel(f"std [{unit}]")
        ax.set_title(f"{kind} parameters", fontsize=10)
        ax.grid(True, axis="x", alpha=0.3)
    if k > 1:  # one plan needs no legend: its label is in the title
        axs[0].legend(fontsize=8, loc="best")
    of = "" if k > 1 else f"\n{_short(labels_[0], 60)}"
    fig.suptitle(f"{model.name}: predicted std of the identified parameters{of}", fontsize=11)
    _save(fig, path)
    data: dict[str, Any] = {"plans": per_plan}
    if prior is not None:
        data = {"prior": {**per_plan[0], "source": prior.source}, "plans": per_plan[1:]}
    return Picture("std", fig, path, data)


def _with_prior_row(model: KinematicModel, prior: Any, evs: list[Any], labels: list[str]
                    ) -> tuple[list[Any], list[str]]:
    """The prior's std as a first pseudo-plan row (inf where the prior alone does not identify)."""
    from types import SimpleNamespace

    from ._augment import display_prior

    std = display_prior(prior).std
    return [SimpleNamespace(std=np.asarray(std))] + evs, \
        [f"prior: {prior.source}"] + [f"{lab} (posterior)" for lab in labels]
