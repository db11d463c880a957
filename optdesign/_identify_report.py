"""The printed report of :func:`optdesign.identify`: the geometry in mm / mdeg, residuals, outliers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["format_identify"]


# -- the printed report ----------------------------------------------------------------------------------
def _shown(kind: str, v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v * 1e3:.4f}" if kind == "length" else f"{math.degrees(v) * 1e3:.3f}"


def format_identify(res: Any) -> str:
    """A readable report: the geometry in mm / mdeg, residuals, outliers, what is fixed."""
    lines = [f"identify {res.robot!r} from {res.source}: {res.n_poses} poses, {res.n_coordinates} "
             f"coordinates, loss {res.loss}", f"status: {res.status} ({res.message})", ""]
    w = max(len(g.name) for g in res.geometry)
    lines.append(f"  {'value':<{w}}  {'nominal':>12}  {'identified':>12}  {'deviation':>10}  "
                 f"{'std':>8}  {'std(post)':>9}  unit")
    for g in res.geometry:
        unit = "mm" if g.kind == "length" else "mdeg"
        nom = g.nominal * 1e3 if g.kind == "length" else math.degrees(g.nominal) * 1e3
        ide = g.identified * 1e3 if g.kind == "length" else math.degrees(g.identified) * 1e3
        note = "" if g.status == "identified" else f"  ({g.status})"
        lines.append(f"  {g.name:<{w}}  {nom:12.4f}  {ide:12.4f}  {_shown(g.kind, g.deviation):>10}  "
                     f"{_shown(g.kind, g.std):>8}  {_shown(g.kind, g.std_aposteriori):>9}  {unit}{note}")
    D = res.device_frame
    from scipy.spatial.transform import Rotation

    if D.shape[0] == 3:     # a planar chain: the device frame in its plane
        frame = (f"xy {np.round(D[:2, 2], 6).tolist()} m, angle "
                 f"{round(math.degrees(math.atan2(D[1, 0], D[0, 0])), 6)} deg")
    else:
        ypr = np.degrees(Rotation.from_matrix(D[:3, :3]).as_euler("ZYX"))
        frame = f"xyz {np.round(D[:3, 3], 6).tolist()} m, rpy {np.round(ypr[::-1], 6).tolist()} deg"
    lines += ["", f"  device frame (robot -> device): {frame}",
              f"  a-posteriori noise / design noise: {res.noise_factor:.3f}",
              f"  residual: RMS {res.residual_rms_m * 1e3:.4f} mm, max {res.residual_max_m * 1e3:.4f} mm "
              f"(pose {int(np.argmax(res.pose_residual_m)) + 1})"
              + ("" if res.residual_rms_rad is None else
                 f"; orientation RMS {math.degrees(res.residual_rms_rad) * 1e3:.3f} mdeg")]
    worst = np.argsort(-np.asarray(res.pose_residual_m))[:5]
    lines.append("  largest per-pose residuals: " + ", ".join(
        f"pose {i + 1} {res.pose_residual_m[i] * 1e3:.4f} mm" for i in worst) + " (all in --json)")
    if res.outliers:
        lines.append(f"  outliers ({res.outlier_test}):")
        for o in res.outliers:
            lines.append(f"    pose {o['pose']} (data row {o['row']}) {o['coordinate']}: {o['studentised']:+.1f}")
    else:
        lines.append(f"  outliers: none ({res.outlier_test})")
    if res.fixed:
        lines.append("  fixed at nominal (not identifiable apart from the others):")
        lines += [f"    {f}" for f in res.fixed]
    if res.validation:
        v = res.validation
        lines.append(f"  held-out ({v['n_poses']} poses, {v['source']}): before RMS {v['before_rms_m'] * 1e3:.4f} "
                     f"mm, max {v['before_max_m'] * 1e3:.4f} mm; after RMS {v['after_rms_m'] * 1e3:.4f} mm, "
                     f"max {v['after_max_m'] * 1e3:.4f} mm; accuracy (the noise's share removed) RMS "
                     f"{v['accuracy_rms_m'] * 1e3:.4f} mm")
    lines.append(f"  time: {res.elapsed_s:.3f} s, {res.nfev} evaluations")
    return "\n".join(lines)
