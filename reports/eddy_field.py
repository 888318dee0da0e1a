"""The temperature field of our Eddy FMU, re-evaluated on a grid for maps (the FMU only reports it at probes).

A port of ``field()`` in fmus/eddy/eddy.c, temperature only. It is used only when the trace says the
component is our Eddy model; a partner's eddy is drawn from what it reported at the vehicles instead.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

# Start values of the Eddy FMU's parameters (VARS in fmus/eddy/eddy.c): a resolved scenario lists only
# the parameters it overrides, so the rest take these.
EDDY_DEFAULTS: dict[str, float] = {
    "x0": 300.0, "y0": 200.0, "drift_u": 0.0, "drift_v": 0.0, "a": 300.0, "b": 150.0, "theta": 0.0,
    "profile": 1, "T_core": 15.0, "T_edge": 10.0, "dT": 2.0, "T_bg": 20.0, "dTdy_bg": 0.0,
    "wiggle_amp": 0.0, "wiggle_mode": 3, "wiggle_omega": 0.0,
}


@dataclass(frozen=True)
class EddyField:
    """Parameters of our analytic eddy; ``temperature`` evaluates the true (noise-free) field."""

    x0: float
    y0: float
    drift_u: float
    drift_v: float
    a: float
    b: float
    theta: float
    profile: int
    T_core: float
    T_edge: float
    dT: float
    T_bg: float
    dTdy_bg: float
    wiggle_amp: float
    wiggle_mode: int
    wiggle_omega: float

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> EddyField:
        values = {**EDDY_DEFAULTS, **{k: v for k, v in parameters.items() if k in EDDY_DEFAULTS}}
        kwargs = {k: (int(v) if k in ("profile", "wiggle_mode") else float(v)) for k, v in values.items()}
        return cls(**kwargs)

    def centre(self, t: float | np.ndarray) -> tuple[Any, Any]:
        return self.x0 + self.drift_u * t, self.y0 + self.drift_v * t

    def temperature(self, x: np.ndarray, y: np.ndarray, t: float) -> np.ndarray:
        """True temperature [degC] at positions (x, y) [m] and time t [s] (same formulas as eddy.c)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        ct, st = np.cos(self.theta), np.sin(self.theta)
        cx, cy = self.centre(t)
        dx, dy = x - cx, y - cy
        xe, ye = ct * dx + st * dy, -st * dx + ct * dy
        rho = np.sqrt((xe / self.a) ** 2 + (ye / self.b) ** 2)
        if self.wiggle_amp != 0.0:
            phi = np.arctan2(ye, xe)
            rho = rho * (1.0 + self.wiggle_amp * np.sin(self.wiggle_mode * phi + self.wiggle_omega * t))
        if self.profile == 1:
            return self.T_core - (self.T_core - self.T_edge) * rho
        return self.T_bg + self.dTdy_bg * (y - self.y0) + self.dT * np.exp(-rho * rho)

    def grid(self, extent: tuple[float, float, float, float], t: float, n: int = 240
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, Y, T) on an n x n grid over extent = (xmin, xmax, ymin, ymax) [m]."""
        xs = np.linspace(extent[0], extent[1], n)
        ys = np.linspace(extent[2], extent[3], n)
        gx, gy = np.meshgrid(xs, ys)
        return gx, gy, self.temperature(gx, gy, t)
