"""Residual actions over a classical base controller (residual policy learning: Silver et al. 2018, Johannink
et al. 2019): MADDPG's speeds over the schedule planner, mission 1's DDPG headings over the contour tracker.

With a base controller, each agent's network action is a correction to the base's action instead of the action
itself: action = clip(base + scale * net, -1, 1), and each agent also observes its base action. The networks
then start from the base's behaviour and learn where it is wrong (currents, sensor noise, old BeiDou reports),
instead of first having to discover the mission from random actions. The corrected action is the base's last
action entry: mission 2's speed, mission 1's heading change.

The base is called exactly once per decision (it may keep state, as the schedule planner does): during
training the learner asks for the next state's base actions when it stores a transition, and the next
`act` at the same simulation time reuses them.
"""
from __future__ import annotations

from typing import Any

import numpy as np

BASES = ("none", "planner", "contour")


def make_base(name: str) -> Any | None:
    if name == "none":
        return None
    if name == "planner":
        from .baselines.planner import SchedulePlanner

        return SchedulePlanner()
    if name == "contour":
        from .baselines.contour import ContourTracker

        return ContourTracker()
    raise ValueError(f"unknown residual base {name!r}; bases are {', '.join(BASES)}")


class ResidualActions:
    """The base controller's actions, cached per decision, and their combination with the networks'."""

    def __init__(self, base: str, scale: float, agents: list[str]):
        self.controller = make_base(base)
        self.scale, self.agents = scale, list(agents)
        self.features = 1 if self.controller is not None else 0  # observation entries added per agent
        self._cache: tuple[float, np.ndarray] | None = None

    def reset(self, env: Any) -> None:
        self.env = env
        self._cache = None
        if self.controller is not None:
            self.controller.reset(env)

    def base_actions(self, observations: dict, infos: dict) -> np.ndarray:
        """[n] actions (the last entry) of the base for the agents in `observations` (0 for the others)."""
        if self.controller is None:
            return np.zeros(len(self.agents), dtype=np.float32)
        t = float(self.env.master.time)
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1]
        acts = self.controller.act(observations, infos)
        base = np.array([float(np.asarray(acts[a]).reshape(-1)[-1]) if a in acts else 0.0 for a in self.agents],
                        dtype=np.float32)
        self._cache = (t, base)
        return base

    def augment(self, obs: np.ndarray, base: np.ndarray, i: int) -> np.ndarray:
        """Agent i's observation with its base action appended."""
        if self.controller is None:
            return obs
        return np.append(obs, base[i]).astype(np.float32)

    def combine(self, net: np.ndarray, base: np.ndarray) -> np.ndarray:
        """[n, 1] network actions and [n] base actions -> [n, 1] actions in [-1, 1]."""
        if self.controller is None:
            return net
        return np.clip(base[:, None] + self.scale * net, -1.0, 1.0)
