"""Ground truth about a vehicle and its isotherm, from the Eddy's true temperature and gradient.

Signed cross-track distance e (positive on the core side) is the first-order distance along the
gradient, e = polarity * (T_true - T_target) / |grad T|: exact for a locally linear field, and zero on
the isotherm. The isotherm's tangent in the commanded direction and a line-of-sight heading towards it
give the paper's "angle between the USV and the target trajectory".
"""
from __future__ import annotations

import math


def clamp(x: float, lo: float, hi: float) -> float:
    """`float(np.clip(x, lo, hi))` for a scalar, NaN kept, at a fraction of numpy's per-call cost."""
    return lo if x < lo else hi if x > hi else x


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def cross_track(T_true: float, T_target: float, dTdx: float, dTdy: float, pol: int) -> float:
    g = math.hypot(dTdx, dTdy)
    if g == 0.0:
        return math.copysign(math.inf, pol * (T_true - T_target)) if T_true != T_target else 0.0
    return pol * (T_true - T_target) / g


def tangent_heading(dTdx: float, dTdy: float, pol: int, direction: int) -> float:
    """Heading of the isotherm's tangent, going round the core counter-clockwise (direction=+1) or clockwise."""
    nx, ny = -pol * dTdx, -pol * dTdy  # outward normal: away from the core
    return math.atan2(direction * nx, -direction * ny)


def los_heading(e: float, dTdx: float, dTdy: float, pol: int, direction: int, lookahead: float) -> float:
    """Line-of-sight heading: along the tangent, turned towards the isotherm by atan(distance / lookahead)."""
    return wrap(tangent_heading(dTdx, dTdy, pol, direction) + direction * math.atan(-e / lookahead))


class SweptAngle:
    """Angle swept around the (moving) eddy centre in the commanded direction, for counting laps."""

    def __init__(self, direction: int):
        self.direction = direction
        self.total = 0.0
        self._last: float | None = None

    def update(self, x: float, y: float, cx: float, cy: float) -> None:
        phi = math.atan2(y - cy, x - cx)
        if self._last is not None:
            self.total += self.direction * wrap(phi - self._last)
        self._last = phi

    @property
    def laps(self) -> float:
        return self.total / (2.0 * math.pi)
