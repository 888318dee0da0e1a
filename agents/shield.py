"""The read shield: a hard limit round learned speeds over the schedule planner (issue 16, item 3), as the
battery reserve is round any controller's (orchestrator/envs/rendezvous.py).

A learned speed stands unless, this decision (SchedulePlanner.shield, .shield_usv):
- the UAV's is faster than the planner's while the UAV's radio is reading a USV, or the planner's look-ahead
  predicts that it leaves more USVs unread than the planner's speed would;
- a USV's is faster than the slowest while that USV is at or past its meeting point, waiting for the UAV.
Then the agent flies the planner's speed: its learned correction is zero for this decision.

Why: MADDPG's corrections saturate (+-residual_scale). A saturated "faster" in the few decisions in which the
UAV slows down to finish a read over a short radio range loses that USV for the whole mission
(rendezvous-eddy-random with a 2 km radio: reads 2.5-5.5 % of the data short, and the USV had drifted off the
course before the UAV came back). A constant +0.25 on every USV ("planner + offset") keeps them from waiting,
so they leave the course before the UAV comes (5 of 100 draws)."""
from __future__ import annotations

from typing import Any

import numpy as np

from seaair.orchestrator.envs.actions import action_speed


class ReadShield:
    """Shields the speed actions of `agents` (the UAV's and the USVs') over a SchedulePlanner base."""

    def __init__(self, planner: Any, agents: list[str], uav: str):
        if not callable(getattr(planner, "shield", None)):
            raise ValueError("the read shield needs the schedule planner as the residual base (base = \"planner\")")
        self.planner, self.agents, self.uav = planner, list(agents), uav
        self.fired = 0  # agent-decisions in which the shield replaced a learned speed, this episode

    def reset(self) -> None:
        self.fired = 0

    def fires(self, agent: str, action: float) -> bool:
        """Whether the shield takes `agent`'s speed action (in [-1, 1]) this decision (and counts it)."""
        p = self.planner
        lo, hi = (p.V_min, p.V_max) if agent == self.uav else p.plan["usv_limits"][agent]
        v = action_speed(float(action), lo, hi)
        fired = (p.shield(v) if agent == self.uav else p.shield_usv(agent, v)) != v
        self.fired += fired
        return fired

    def apply(self, speeds: np.ndarray, base: np.ndarray, live: Any, net: np.ndarray | None = None) -> None:
        """[n, 1] combined speed actions (and [n, 1] network corrections) of the agents, in place, for the
        `live` ones: a shielded agent's speed is the base's [n] and its correction zero (so that a learner
        stores what was flown)."""
        for i, a in enumerate(self.agents):
            if a in live and self.fires(a, speeds[i, 0]):
                speeds[i, 0] = base[i]
                if net is not None:
                    net[i, 0] = 0.0
