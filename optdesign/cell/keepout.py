"""Keep-out volumes of a cell: boxes and cylinders (fixtures, the tracker's tripod, a part).

Both are convex, so their signed distance ``sdf(p)`` (negative inside) is a convex function
of the point; along a capsule's axis ``p(t) = a + t (b - a)`` it is convex in ``t``, and its
minimum over ``[0, 1]`` is found by golden-section search to far below a micrometre (50
steps shrink the interval by 4e-11 of the segment's length). A capsule of radius ``r`` keeps ``clearance`` from the
volume when ``min_t sdf(p(t)) >= r + clearance``.

For the NLP the smooth form is the squared distance outside the volume (continuously
differentiable, 0 inside), kept above ``(R + clearance)^2`` by the balls of a sphere chain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["KeepOut", "segment_sdf_min"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_STEPS = 50


@dataclass(frozen=True, eq=False)
class KeepOut:
    """A box (``kind = "box"``: ``lower``, ``upper`` corners, base frame) or a cylinder
    (``kind = "cylinder"``: ``base`` centre of one end, unit ``axis``, ``radius``, ``length``)
    the robot's moving capsules keep ``clearance`` (m) from."""

    name: str
    kind: str
    clearance: float = 0.0
    lower: NDArray[np.float64] | None = None
    upper: NDArray[np.float64] | None = None
    base: NDArray[np.float64] | None = None
    axis: NDArray[np.float64] | None = None
    radius: float = 0.0
    length: float = 0.0

    def sdf(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Signed distance ``(...)`` of points ``p`` ``(..., 3)`` to the volume (negative inside)."""
        if self.kind == "box":
            assert self.lower is not None and self.upper is not None
            c, h = (self.lower + self.upper) / 2.0, (self.upper - self.lower) / 2.0
            d = np.abs(p - c) - h
            return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)
        assert self.base is not None and self.axis is not None
        v = p - self.base
        h = v @ self.axis
        r = np.linalg.norm(v - h[..., None] * self.axis, axis=-1)
        dr, dh = r - self.radius, np.abs(h - self.length / 2.0) - self.length / 2.0
        return np.hypot(np.maximum(dr, 0.0), np.maximum(dh, 0.0)) + np.minimum(np.maximum(dr, dh), 0.0)

    def symbolic_dist2(self, c: Any, ca: Any) -> Any:
        """CasADi squared distance of the point ``c`` (3, 1) to the volume (0 inside; C1)."""
        if self.kind == "box":
            assert self.lower is not None and self.upper is not None
            out = 0
            for i in range(3):
                e = ca.fmax(ca.fmax(float(self.lower[i]) - c[i], c[i] - float(self.upper[i])), 0.0)
                out = out + e * e
            return out
        assert self.base is not None and self.axis is not None
        u = ca.DM(self.axis)
        v = c - ca.DM(self.base)
        h = ca.dot(v, u)
        w = v - h * u
        er = ca.fmax(ca.sqrt(ca.dot(w, w) + 1e-12) - self.radius, 0.0)
        eh = ca.fmax(ca.fmax(-h, h - self.length), 0.0)
        return er * er + eh * eh

    def describe(self) -> str:
        """One line for reports."""
        if self.kind == "box":
            return (f"keep-out box {self.name}: {np.round(self.lower, 4).tolist()} .. "
                    f"{np.round(self.upper, 4).tolist()} m, {self.clearance:g} m clear")
        return (f"keep-out cylinder {self.name}: from {np.round(self.base, 4).tolist()} m along "
                f"{np.round(self.axis, 3).tolist()}, radius {self.radius:g} m, length {self.length:g} m, "
                f"{self.clearance:g} m clear")


def segment_sdf_min(vol: KeepOut, a: NDArray[np.float64], b: NDArray[np.float64],
                    screen: Any = None) -> NDArray[np.float64]:
    """Smallest signed distance ``(...)`` to ``vol`` over the segments ``[a, b]`` ``(..., 3)``.

    With ``screen`` (broadcast to ``(...)``), a segment whose lower bound
    ``min(sdf(a), sdf(b)) - |b - a| / 2`` (the distance is 1-Lipschitz, and every point is
    within half the length of an end) is above it gets that bound instead: for checks that
    only ask whether the distance is above ``screen``.
    """
    if screen is not None:
        bound = np.minimum(vol.sdf(a), vol.sdf(b)) - np.linalg.norm(b - a, axis=-1) / 2.0
        near = ~(bound > np.broadcast_to(screen, bound.shape))
        if not near.all():
            out = bound.copy()
            out[near] = segment_sdf_min(vol, a[near], b[near])
            return out
    lo = np.zeros(a.shape[:-1])
    hi = np.ones(a.shape[:-1])
    d = b - a

    def f(t: NDArray[np.float64]) -> NDArray[np.float64]:
        return vol.sdf(a + t[..., None] * d)

    x1, x2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(_STEPS):
        left = f1 <= f2  # the minimum is in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1n = np.where(left, hi - _GOLDEN * (hi - lo), x2)
        x2n = np.where(left, x1, lo + _GOLDEN * (hi - lo))
        fx = f(np.where(left, x1n, x2n))
        f1, f2 = np.where(left, fx, f2), np.where(left, f1, fx)
        x1, x2 = x1n, x2n
    return np.minimum(np.minimum(f1, f2), np.minimum(f(np.zeros_like(lo)), f(np.ones_like(lo))))
