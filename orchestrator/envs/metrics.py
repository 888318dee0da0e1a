"""Episode metrics from ground truth, accumulated decision by decision."""
from __future__ import annotations

from typing import Any

import numpy as np

from .geometry import SweptAngle


class TrackingMetrics:
    """Mission 1, one USV: cross-track error after acquisition, time to acquire, laps, energy.

    A USV that never acquires its isotherm still counts: its cross-track statistics are over the whole episode
    (`acquired` says which), so a mean over episodes or USVs never drops the failures."""

    def __init__(self, tolerance: float, direction: int):
        self.tolerance = tolerance
        self.swept = SweptAngle(direction)
        self.acquire_time: float | None = None
        self.errors: list[float] = []
        self.approach: list[float] = []  # the errors before acquisition
        self.energy = 0.0
        self.time = 0.0

    def update(self, t: float, e: float, x: float, y: float, cx: float, cy: float, energy: float) -> bool:
        """Add one decision; returns True at the decision the isotherm is first acquired."""
        self.swept.update(x, y, cx, cy)
        self.energy, self.time = energy, t
        acquired_now = False
        if self.acquire_time is None and abs(e) <= self.tolerance:
            self.acquire_time, acquired_now = t, True
        (self.errors if self.acquire_time is not None else self.approach).append(abs(e))
        return acquired_now

    def result(self) -> dict[str, float]:
        acquired = self.acquire_time is not None
        err = np.asarray(self.errors if acquired else self.approach)
        has = err.size > 0
        return {
            "acquired": 1.0 if acquired else 0.0,
            "cross_track_mean_m": float(err.mean()) if has else None,
            "cross_track_rms_m": float(np.sqrt((err**2).mean())) if has else None,
            "cross_track_max_m": float(err.max()) if has else None,
            "cross_track_var_m2": float(err.var()) if has else None,
            "acquire_time_s": float(self.acquire_time) if self.acquire_time is not None else None,
            "within_tolerance_frac": float((err <= self.tolerance).mean()) if has and acquired else 0.0,
            "laps": float(self.swept.laps),
            "angle_swept_rad": float(self.swept.total),
            "energy_wh": float(self.energy),
        }


def mean_over(results: list[dict[str, Any]]) -> dict[str, float]:
    """Average each metric over agents, ignoring NaN and None (an agent that never acquired has no error);
    tables (such as metrics_unavailable) are left out."""
    out = {}
    for key in results[0] if results else []:
        if any(isinstance(r.get(key), dict) for r in results):
            continue
        vals = np.array([r.get(key) for r in results], dtype=float)
        finite = vals[np.isfinite(vals)]
        out[key] = float(finite.mean()) if finite.size else None
    return out
