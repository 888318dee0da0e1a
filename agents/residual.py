"""Residual actions over a classical base controller (residual policy learning: Silver et al. 2018, Johannink
et al. 2019): MADDPG's speeds over the schedule planner, mission 1's DDPG headings over the contour tracker.

With a base controller, each agent's network action is a correction to the base's action instead of the action
itself: action = clip(base + scale * net, -1, 1), and each agent also observes its base action. The networks
then start from the base's behaviour and learn where it is wrong (currents, sensor noise, old BeiDou reports),
instead of first having to discover the mission from random actions. The corrected action is the base's last
action entry: mission 2's speed, mission 1's heading change.

A gate (mission 1, over the contour tracker) confines the correction to the water near the isotherm: it acts
in full where the tracker's normalized temperature error |e_n| is at most `gate`, fades linearly to nothing
at 2 x gate, and the tracker alone steers the approach from afar. Trained on noisy thermometers, ungated
corrections steered noise-free approaches away from the isotherm (bench/results/mission1_learning_paper.json).
On the "far" side it is the other way round: the correction acts in full from 2 x gate out, fades to nothing
at `gate`, and the tracker alone tracks, for the corrections that paid were made on the approach.

The base is called exactly once per decision (it may keep state, as the schedule planner does): during
training the learner asks for the next state's base actions when it stores a transition, and the next
`act` at the same simulation time reuses them.
"""
from __future__ import annotations

from typing import Any

import numpy as np

BASES = ("none", "planner", "contour")
GATE_SIDES = ("near", "far")  # where a gated correction acts: near the isotherm, or on the approach from afar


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

    def __init__(self, base: str, scale: float, agents: list[str], gate: float | None = None, side: str = "near"):
        self.controller = make_base(base)
        if gate is not None and not (base == "contour" and gate > 0):
            raise ValueError(f"a residual gate is a positive normalized error of the contour tracker, not {gate!r} "
                             f"over {base!r}")
        if side not in GATE_SIDES:
            raise ValueError(f"a residual gate acts on the side {' or '.join(map(repr, GATE_SIDES))}, not {side!r}")
        self.scale, self.agents, self.gate, self.side = scale, list(agents), gate, side
        self.features = 1 if self.controller is not None else 0  # observation entries added per agent
        self._cache: tuple[float, np.ndarray, np.ndarray] | None = None
        self.weights = np.ones(len(self.agents), dtype=np.float32)  # of the correction, per agent (the gate)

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
            self.weights = self._cache[2]
            return self._cache[1]
        acts = self.controller.act(observations, infos)
        base = np.array([float(np.asarray(acts[a]).reshape(-1)[-1]) if a in acts else 0.0 for a in self.agents],
                        dtype=np.float32)
        self.weights = np.ones(len(self.agents), dtype=np.float32)
        if self.gate is not None:
            errors = self.controller.errors
            for i, a in enumerate(self.agents):
                e = abs(errors.get(a, 0.0))
                if not np.isfinite(e):
                    self.weights[i] = 0.0
                    continue
                near = float(np.clip(2.0 - e / self.gate, 0.0, 1.0))
                self.weights[i] = near if self.side == "near" else 1.0 - near
        self._cache = (t, base, self.weights)
        return base

    def augment(self, obs: np.ndarray, base: np.ndarray, i: int) -> np.ndarray:
        """Agent i's observation with its base action appended."""
        if self.controller is None:
            return obs
        return np.append(obs, base[i]).astype(np.float32)

    def combine(self, net: np.ndarray, base: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """[n, 1] network actions and [n] base actions (and the gate's [n] weights) -> [n, 1] actions in [-1, 1]."""
        if self.controller is None:
            return net
        w = 1.0 if weights is None else np.asarray(weights, dtype=np.float32)[:, None]
        return np.clip(base[:, None] + self.scale * w * net, -1.0, 1.0)
