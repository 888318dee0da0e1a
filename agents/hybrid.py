"""The paper's hybrid for mission 2: each USV's heading from a mission-1 controller, every agent's speed
from a speed policy (MADDPG or the schedule planner). The environment takes full USV actions
[heading change, speed]; this wrapper fills the heading and leaves the speeds to the speed policy."""
from __future__ import annotations

from typing import Any

import numpy as np

from seaair.orchestrator.envs.actions import speed_action


class NominalSpeed:
    """Speeds that hold each vehicle at its nominal speed: the USVs' start speed, the UAV's best range."""

    name = "nominal"

    def reset(self, env: Any) -> None:
        self.env = env

    def act(self, observations, infos):
        out = {}
        for a in observations:
            if a == self.env.uav:
                out[a] = np.array([speed_action(20.0, *self.env.V_limits)], dtype=np.float32)
            else:
                usv = self.env.vehicles[a]  # its start speed and speed range, as the env read them from the FMU
                out[a] = np.array([speed_action(usv.U0, *usv.U_limits)], dtype=np.float32)
        return out


class HybridPolicy:
    def __init__(self, heading: Any, speed: Any):
        self.heading, self.speed = heading, speed
        self.name = f"{getattr(heading, 'name', 'heading')}+{getattr(speed, 'name', 'speed')}"

    def reset(self, env: Any) -> None:
        self.env = env
        self.heading.reset(env)
        self.speed.reset(env)

    def act(self, observations, infos):
        speeds = self.speed.act(observations, infos)
        usvs = {a: observations[a] for a in observations if a != self.env.uav}
        heading = self.heading.act({a: infos[a]["heading_obs"] for a in usvs}, infos) if usvs else {}
        out = {}
        for a in observations:
            if a == self.env.uav:
                out[a] = np.asarray(speeds[a], dtype=np.float32).reshape(1)
            else:
                out[a] = np.array([float(np.asarray(heading[a]).reshape(-1)[0]),
                                   float(np.asarray(speeds[a]).reshape(-1)[0])], dtype=np.float32)
        return out
