"""The speed encoding of the mission envs' actions: a speed command in [lo, hi] is the action in [-1, 1]
mapped linearly onto that range. The env decodes with `action_speed`; a controller that thinks in speeds
encodes with `speed_action`, so both sides share one definition."""
from __future__ import annotations

import numpy as np


def action_speed(a: float, lo: float, hi: float) -> float:
    """The speed an action a in [-1, 1] commands within [lo, hi]."""
    return lo + (a + 1.0) / 2.0 * (hi - lo)


def speed_action(v: float, lo: float, hi: float) -> float:
    """The action in [-1, 1] that commands speed v within [lo, hi] (clipped to the range)."""
    if hi <= lo:
        return 0.0
    return float(np.clip(2.0 * (v - lo) / (hi - lo) - 1.0, -1.0, 1.0))
