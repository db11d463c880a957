"""The numbers behind the pictures of :mod:`optdesign.plot`: rho over the workspace, silhouettes.

Plain numpy (no matplotlib), usable and testable on their own; :mod:`optdesign.plot`
re-exports every public name here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .evaluation import evaluate, position_error_rms
from .limits import check_limit
from .models import KinematicModel, PlanarModel
from .plan import Plan

__all__ = ["AccuracyMap", "accuracy_map", "joint_space_rho", "plan_covariance", "pose_polylines"]


# -- numbers ------------------------------------------------------------------------------------
def plan_covariance(model: KinematicModel, plan: Plan | NDArray[np.float64]) -> NDArray[np.float64]:
    """Covariance of the parameters identified from ``plan`` (SI units), ``M^-1``.

    Parameters
    ----------
    model : KinematicModel
    plan : Plan or array (m, n)

    Returns
    -------
    ndarray (p, p)

    Raises
    ------
    PlanError, NotIdentifiableError
        As :func:`optdesign.evaluate`.
    """
    return evaluate(model, plan, where="plot").covariance  # the same checks and messages as everywhere else


@dataclass(frozen=True)
class AccuracyMap:
    """The worst rho per cell of a Cartesian grid over the workspace.

    Attributes
    ----------
    x_edges, y_edges : ndarray
        Cell edges, metres (measured coordinates 1 and 2).
    rho : ndarray (len(y_edges)-1, len(x_edges)-1)
        Largest rho (metres) of the sampled poses in each cell; NaN where no pose reaches.
    rho_max, rho_min : float
        Largest and smallest value over the reached cells, metres.
    n_samples : int
        Number of sampled poses.
    axis_names : tuple of str
        Names of the two measured coordinates mapped.
    feasible_fraction : float
        The share of the sampled poses the model's measuring cell accepts (1 without a cell);
        only those are mapped: a point behind a wall or out of the tracker's sight is no part
        of the workspace a calibration can measure.
    """

    x_edges: NDArray[np.float64]
    y_edges: NDArray[np.float64]
    rho: NDArray[np.float64]
    rho_max: float
    rho_min: float
    n_samples: int
    axis_names: tuple[str, str]
    feasible_fraction: float = 1.0


def _bin_max(x: NDArray[np.float64], y: NDArray[np.float64], v: NDArray[np.float64],
             x_edges: NDArray[np.float64], y_edges: NDArray[np.float64]) -> NDArray[np.float64]:
    nx, ny = x_edges.size - 1, y_edges.size - 1
    ix = np.clip(np.searchsorted(x_edges, x, side="right") - 1, 0, nx - 1)
    iy = np.clip(np.searchsorted(y_edges, y, side="right") - 1, 0, ny - 1)
    cell = iy * nx + ix
    out = np.full(nx * ny, np.nan)
    if cell.size:
        order = np.argsort(cell, kind="stable")
        c, vs = cell[order], v[order]
        starts = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
        out[c[starts]] = np.maximum.reduceat(vs, starts)
    return out.reshape(ny, nx)


# long: one pass over the grid of the map, its samples and the figure numbers; split it would scatter the shared arrays
def accuracy_map(model: KinematicModel, plan: Plan | NDArray[np.float64], grid: int = 100,
                 samples: int = 200_000, seed: int | None = 0, extent: float | None = None,
                 progress: bool | None = None) -> AccuracyMap:
    """Map the post-calibration error rho of ``plan`` over the Cartesian workspace.

    Poses are drawn inside the joint limits (a regular grid for 2-link planar
    arms, random poses otherwise); each cell of a ``grid`` x ``grid`` map holds
    the largest rho of the poses whose measured point (first two measured
    coordinates, e.g. x and y; for a 3-D point that is a top view, the worst
    over the height) falls in it. For planar chains rho is computed
    once per (q2..qn) and reused for several q1, since it does not depend on q1.

    Parameters
    ----------
    model : KinematicModel
    plan : Plan or array (m, n)
        The calibration plan (its covariance defines rho).
    grid : int
        Cells per axis (>= 4).
    samples : int
        About how many poses to sample (>= 100).
    seed : int, optional
        Seed of the random poses.
    extent : float, optional
        Half-width of the mapped square, metres. Default: the planar reach
        (sum of link lengths), else the largest sampled coordinate.
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    AccuracyMap
    """
    from ._progress import Progress

    grid, samples = int(grid), int(samples)
    if grid < 4:
        raise InvalidInputError(f"The 'grid' parameter of accuracy_map must be an int >= 4. Got {grid} instead.")
    if samples < 100:
        raise InvalidInputError(f"The 'samples' parameter of accuracy_map must be an int >= 100. "
                                f"Got {samples} instead.")
    check_limit(grid, "MAX_PLOT_GRID", "the 'grid' parameter", "accuracy_map")
    check_limit(samples, "MAX_PLOT_SAMPLES", "the 'samples' parameter", "accuracy_map")
    if model.n_meas < 2:
        raise InvalidInputError(f"an accuracy map needs two measured coordinates; {model.name!r} "
                                f"measures {model.n_meas}.")
    cov = plan_covariance(model, plan)
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(model.lower, float), np.asarray(model.upper, float)
    n = model.n_joints
    xs, ys, vs = [], [], []
    cell = model.cell
    kept = 0
    if isinstance(model, PlanarModel) and cell is None:  # in a cell, q1 matters: sampled below
        # q1 only rotates the arm: rho of (0, q2..qn), points rotated by many q1.
        n_q1 = max(8, int(math.ceil(4 * grid * max(hi[0] - lo[0], 1e-9) / (2 * math.pi))))
        if n == 1:
            rest = np.zeros((1, 0))
        elif n == 2:
            rest = np.linspace(lo[1], hi[1], max(8, samples // n_q1))[:, None]
        else:
            rest = rng.uniform(lo[1:], hi[1:], size=(max(8, samples // 16), n - 1))
            n_q1 = 16
        q1 = np.linspace(lo[0], hi[0], n_q1) if n <= 2 else None
        chunks = np.array_split(np.arange(rest.shape[0]), max(1, rest.shape[0] // 20_000))
        with Progress(len(chunks), "accuracy map", enabled=progress) as bar:
            for idx in chunks:
                q0 = np.hstack([np.zeros((idx.size, 1)), rest[idx]])
                rho = position_error_rms(model, cov, q0)
                p0 = model.measure(q0)
                a = (np.broadcast_to(q1, (idx.size, n_q1)) if q1 is not None
                     else rng.uniform(lo[0], hi[0], size=(idx.size, n_q1)))
                c, s = np.cos(a), np.sin(a)
                xs.append((c * p0[:, :1] - s * p0[:, 1:2]).ravel())
                ys.append((s * p0[:, :1] + c * p0[:, 1:2]).ravel())
                vs.append(np.repeat(rho, n_q1))
                bar.update()
        n_samples = rest.shape[0] * n_q1
        reach = float(np.sum(model.link_lengths))
    else:
        sizes = [20_000] * (samples // 20_000) + ([samples % 20_000] if samples % 20_000 else [])
        with Progress(len(sizes), "accuracy map", enabled=progress) as bar:
            for size in sizes:
                q = model.random_poses(size, rng)
                if cell is not None:  # the feasible workspace only
                    q = q[np.asarray(cell.feasible(model, q), dtype=bool).reshape(-1)]
                kept += q.shape[0]
                rho = position_error_rms(model, cov, q)
                p = model.measure(q)
                xs.append(p[:, 0])
                ys.append(p[:, 1])
                vs.append(rho)
                bar.update()
        n_samples = samples
        reach = None
    x, y, v = np.concatenate(xs), np.concatenate(ys), np.concatenate(vs)
    if x.size == 0:
        raise InvalidInputError(f"accuracy_map: none of the {n_samples} sampled poses of {model.name!r} is "
                                "feasible in its cell; sample more (samples=...).")
    if extent is None:
        extent = reach if reach is not None else float(max(np.abs(x).max(), np.abs(y).max()))
    half = 1.02 * float(extent) if float(extent) > 0 else 1.0
    edges = np.linspace(-half, half, grid + 1)
    rho_grid = _bin_max(x, y, v, edges, edges)
    return AccuracyMap(x_edges=edges, y_edges=edges.copy(), rho=rho_grid,
                       rho_max=float(np.nanmax(rho_grid)), rho_min=float(np.nanmin(rho_grid)),
                       n_samples=int(n_samples), axis_names=(model.meas_names[0], model.meas_names[1]),
                       feasible_fraction=1.0 if cell is None else kept / max(int(n_samples), 1))


def joint_space_rho(model: KinematicModel, plan: Plan | NDArray[np.float64],
                    points: int = 361) -> tuple[list[NDArray[np.float64]], NDArray[np.float64]]:
    """rho of ``plan`` over the joints it depends on, for 2- and 3-joint planar chains.

    rho does not depend on q1, so a 2-link arm gives a curve rho(q2) and a
    3-link arm a map rho(q2, q3), both over the joint limits.

    Parameters
    ----------
    model : PlanarModel
        With 2 or 3 joints.
    plan : Plan or array (m, n)
    points : int
        Samples per joint axis.

    Returns
    -------
    axes : list of ndarray
        The sampled values of q2 (and q3), radians.
    rho : ndarray
        ``(points,)`` or ``(points, points)`` indexed ``[q3, q2]``, metres.
    """
    if not isinstance(model, PlanarModel) or model.n_joints not in (2, 3):
        raise InvalidInputError("a joint-space accuracy map needs a planar robot with 2 or 3 joints; "
                                "use the Cartesian map for others.")
    cov = plan_covariance(model, plan)
    axes = [np.linspace(model.lower[j], model.upper[j], int(points)) for j in range(1, model.n_joints)]
    if model.n_joints == 2:
        q = np.column_stack([np.zeros(axes[0].size), axes[0]])
        return axes, position_error_rms(model, cov, q)
    g2, g3 = np.meshgrid(axes[0], axes[1])
    q = np.column_stack([np.zeros(g2.size), g2.ravel(), g3.ravel()])
    return axes, position_error_rms(model, cov, q).reshape(g2.shape)


def pose_polylines(model: KinematicModel, q: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The joint positions of each pose, base to tip, for drawing silhouettes.

    Parameters
    ----------
    model : KinematicModel
        Any model with a ``joint_positions(q) -> (m, k, 2|3)`` method (an optional hook of
        the protocol; planar and serial models have it).
    q : ndarray (m, n)

    Returns
    -------
    ndarray (m, n + 1, 2) or (m, k, 3), or None
        None when the model offers no silhouette.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    hook = getattr(model, "joint_positions", None)
    if callable(hook):
        pts = np.asarray(hook(q), dtype=float)
        if pts.ndim == 3 and pts.shape[0] == q.shape[0] and pts.shape[2] in (2, 3):
            return pts
    return None
