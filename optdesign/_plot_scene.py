"""The scene around the poses in a 3-D poses picture: numbers, floor, measuring cell.

Helpers of :func:`optdesign.plot.plot_poses` (matplotlib is imported by the caller).

The measuring cell is read through a small protocol, so that any cell object
works (``model.cell``, see :mod:`optdesign.cell`); every attribute is optional
and read with ``getattr``:

- ``cell.planes``: sequence of ``(point, normal)`` pairs, each a length-3
  array in the robot's base frame (m): a plane the poses must stay on one side
  of (a floor, a wall, a table top);
- ``cell.marker_box``: ``(min_xyz, max_xyz)`` (m, base frame) of the box the
  measured point must stay in, or None;
- ``cell.tracker_position``: length-3 array (m, base frame), the position of
  the measuring instrument (a laser tracker), or None;
- ``cell.keepouts``: keep-out volumes, each with ``name`` and ``kind`` ``"box"``
  (``lower``, ``upper`` corners) or ``"cylinder"`` (``base`` centre of one end, unit
  ``axis``, ``radius``, ``length``), m, base frame (:class:`optdesign.cell.KeepOut`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["pose_colours", "label_poses", "draw_sight_lines", "draw_floor", "draw_cell", "draw_keepouts",
           "set_equal_3d"]


def pose_colours(n: int) -> list[Any]:
    """One colour per pose along a perceptual colour map (distinct for 40 poses, unlike 10 cycled)."""
    from matplotlib import colormaps

    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * j / max(n - 1, 1)) for j in range(n)]


def label_poses(ax: Any, tips: NDArray[np.float64], colours: list[Any], first: int = 0) -> None:
    """Write each pose's number (1-based, as in the plan file; ``first`` poses come before
    these) next to its measured point."""
    for j, p in enumerate(tips):
        ax.text(*p, f" {first + j + 1}", color=colours[j], fontsize=7, fontweight="bold", ha="left",
                va="bottom")


def draw_sight_lines(ax: Any, cell: Any, markers: NDArray[np.float64]) -> int:
    """Dotted lines from the tracker (``cell.tracker_position``) to every marker (m, k, 3) of
    the poses; returns how many were drawn (none without a tracker)."""
    tracker = getattr(cell, "tracker_position", None)
    if tracker is None:
        return 0
    t = np.asarray(tracker, dtype=float).reshape(3)
    pts = np.asarray(markers, dtype=float).reshape(-1, 3)
    for i, p in enumerate(pts):
        ax.plot(*np.stack([t, p]).T, ":", color="0.35", lw=0.7, alpha=0.7,
                label="lines of sight" if i == 0 else None)
    return int(pts.shape[0])


def _square(centre: NDArray[np.float64], normal: NDArray[np.float64], half: float) -> NDArray[np.float64]:
    """The four corners of a square of half-width ``half`` centred at ``centre`` in the plane of ``normal``."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.array([centre + half * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def _patch(ax: Any, corners: NDArray[np.float64], colour: str, alpha: float, label: str | None) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(Poly3DCollection([corners], facecolor=colour, edgecolor=colour, alpha=alpha,
                                         linewidths=0.6, label=label))


def draw_floor(ax: Any, pts: NDArray[np.float64]) -> None:
    """The base plane (z = 0 of the base frame) under the poses, as a light square with grid lines."""
    half = 1.05 * float(max(np.abs(pts[:, :2]).max(), 1e-3))
    _patch(ax, _square(np.zeros(3), np.array([0.0, 0.0, 1.0]), half), "0.55", 0.12, "base plane z = 0")
    for t in np.linspace(-half, half, 5):
        ax.plot([t, t], [-half, half], [0, 0], color="0.6", lw=0.4, alpha=0.6)
        ax.plot([-half, half], [t, t], [0, 0], color="0.6", lw=0.4, alpha=0.6)


def _box_edges(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The 12 edges (2, 3) of the axis-aligned box ``lo .. hi``."""
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return [np.stack([c[a], c[b]]) for a in range(8) for b in range(a + 1, 8)
            if np.count_nonzero(c[a] != c[b]) == 1]


def _cylinder_lines(base: NDArray[np.float64], axis: NDArray[np.float64], radius: float,
                    length: float, k: int = 48) -> list[NDArray[np.float64]]:
    """The two end circles (k + 1, 3) and four lines along the side (2, 3) of a cylinder."""
    u = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    t = np.linspace(0.0, 2.0 * np.pi, k + 1)
    ring = radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
    top = base + length * u
    sides = [np.stack([base + ring[i], top + ring[i]]) for i in range(0, k, k // 4)]
    return [base + ring, top + ring, *sides]


def draw_keepouts(ax: Any, cell: Any) -> list[NDArray[np.float64]]:
    """The cell's keep-out boxes and cylinders as orange wireframes (each line's gid is
    ``keepout:<name>``); return the points drawn."""
    drawn: list[NDArray[np.float64]] = []
    for i, vol in enumerate(getattr(cell, "keepouts", None) or ()):
        if vol.kind == "box":
            lines = _box_edges(np.asarray(vol.lower, dtype=float), np.asarray(vol.upper, dtype=float))
        else:
            lines = _cylinder_lines(np.asarray(vol.base, dtype=float), np.asarray(vol.axis, dtype=float),
                                    float(vol.radius), float(vol.length))
        for j, seg in enumerate(lines):
            (ln,) = ax.plot(*seg.T, color="tab:orange", lw=1.0,
                            label="keep-out volumes" if i == 0 and j == 0 else None)
            ln.set_gid(f"keepout:{vol.name}")
        ax.text(*lines[0][0], f"  {vol.name}", fontsize=7, color="tab:orange")
        drawn.append(np.concatenate(lines))
    return drawn


def draw_cell(ax: Any, cell: Any, pts: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Draw the cell's planes, keep-out volumes, marker box and tracker (whatever it has);
    return the points drawn."""
    drawn: list[NDArray[np.float64]] = []
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    half = 0.6 * float(max(np.ptp(pts, axis=0).max(), 1e-3))
    for i, (point, normal) in enumerate(getattr(cell, "planes", None) or ()):
        point, normal = np.asarray(point, dtype=float), np.asarray(normal, dtype=float)
        nn = normal / np.linalg.norm(normal)
        foot = centre - np.dot(centre - point, nn) * nn  # the scene centre projected onto the plane
        corners = _square(foot, nn, half)
        _patch(ax, corners, "tab:red", 0.10, "cell planes" if i == 0 else None)
        drawn.append(corners)
    drawn += draw_keepouts(ax, cell)
    box = getattr(cell, "marker_box", None)
    if box is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in box)
        edges = _box_edges(lo, hi)
        for j, seg in enumerate(edges):
            ax.plot(*seg.T, color="tab:green", lw=1.0, ls="--", label="marker box" if j == 0 else None)
        drawn.append(np.concatenate(edges))
    tracker = getattr(cell, "tracker_position", None)
    if tracker is not None:
        t = np.asarray(tracker, dtype=float).reshape(3)
        ax.plot(*t[:, None], "*", color="black", ms=12, label="tracker")
        ax.text(*t, "  tracker", fontsize=8)
        drawn.append(t[None, :])
    for k, st in enumerate(getattr(cell, "stations", ()) or (), start=2):  # further tracker stations
        t = np.asarray(st.position, dtype=float).reshape(3)
        ax.plot(*t[:, None], "*", color="black", ms=12)
        ax.text(*t, f"  station {k}", fontsize=8)
        drawn.append(t[None, :])
    return drawn


def set_equal_3d(ax: Any, pts: NDArray[np.float64]) -> None:
    """Equal scales on the three axes (a metre is a metre in every direction), a little margin."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.55 * float(max(np.ptp(pts, axis=0).max(), 1e-3))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1), zoom=0.88)  # the zoom leaves room for the z label
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))  # the default 9 ticks run into each other
