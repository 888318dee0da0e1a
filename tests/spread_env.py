"""A small real PettingZoo parallel env with any number of agents of two roles, for learners that must not
depend on the fleet's size: N USVs on a line [0, 1] spread out evenly (each is paid for equal gaps to its
neighbours or the ends) and M UAVs hover over the USVs' mean position. Observations have one size per role
whatever N and M: a USV sees its position, its two gaps and the time, a UAV its position, its offset from the
USVs' mean and the time. Actions: a velocity in [-1, 1] (0.05 per decision). `finish_at`: usv_0 leaves (is
terminated) after that many decisions, as a read USV leaves mission 2."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class SpreadEnv(ParallelEnv):
    metadata = {"name": "spread_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, usvs: int = 3, uavs: int = 1, horizon: int = 20, finish_at: int | None = None):
        self.possible_agents = [f"usv_{i}" for i in range(usvs)] + [f"uav_{j}" for j in range(uavs)]
        self.agents: list[str] = []
        self.horizon, self.finish_at = horizon, finish_at
        self.settings = SimpleNamespace(control_period=1.0, kind="spread")
        self._obs = {"usv": spaces.Box(-2.0, 2.0, (4,), np.float32), "uav": spaces.Box(-2.0, 2.0, (3,), np.float32)}
        self._act = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs[agent.split("_")[0]]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act

    def _gaps(self, a: str) -> tuple[float, float]:
        me = self.pos[a]
        others = [self.pos[b] for b in self.agents if b.startswith("usv") and b != a]
        left = max([x for x in others if x <= me], default=0.0)
        right = min([x for x in others if x > me], default=1.0)
        return me - left, right - me

    def _usv_mean(self) -> float:
        xs = [self.pos[b] for b in self.agents if b.startswith("usv")]
        return float(np.mean(xs)) if xs else 0.5

    def _observe(self, a: str) -> np.ndarray:
        t = self.t / self.horizon
        if a.startswith("usv"):
            return np.array([self.pos[a], *self._gaps(a), t], dtype=np.float32)
        return np.array([self.pos[a], self._usv_mean() - self.pos[a], t], dtype=np.float32)

    def _reward(self, a: str) -> float:
        if a.startswith("usv"):
            left, right = self._gaps(a)
            return -abs(left - right)
        return -abs(self._usv_mean() - self.pos[a])

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.pos = {a: float(np.clip(0.5 + 0.05 * self.rng.standard_normal(), 0.0, 1.0)) if a.startswith("usv")
                    else float(self.rng.uniform()) for a in self.agents}
        self.t = 0
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        for a in self.agents:
            self.pos[a] = float(np.clip(self.pos[a] + 0.05 * float(np.asarray(actions[a]).reshape(-1)[0]), 0.0, 1.0))
        self.t += 1
        acting = list(self.agents)
        obs = {a: self._observe(a) for a in acting}
        rewards = {a: self._reward(a) for a in acting}
        done = self.t >= self.horizon
        terms = {a: a == "usv_0" and self.finish_at is not None and self.t == self.finish_at for a in acting}
        truncs = {a: done for a in acting}
        infos = {a: {} for a in acting}
        self.agents = [a for a in acting if not (terms[a] or truncs[a])]
        if done:
            err = float(np.mean([abs(r) for a, r in rewards.items() if a.startswith("usv")]))
            for a in acting:
                infos[a]["episode_metrics"] = {"spread_error": err}
        return obs, rewards, terms, truncs, infos

    def close(self) -> None:
        pass
