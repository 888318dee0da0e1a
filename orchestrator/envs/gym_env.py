"""Single-USV mission 1 as a Gymnasium env, so single-agent libraries (Stable-Baselines3, CleanRL, ...)
train on it unchanged."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .isotherm import IsothermEnv


class SingleUsvEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, env: IsothermEnv):
        if not isinstance(env, IsothermEnv) or len(env.possible_agents) != 1:
            agents = getattr(env, "possible_agents", "?")
            raise ValueError(f"make_gym needs a mission-1 scenario with exactly one USV; this one has {agents}")
        self.env = env
        self.agent = env.possible_agents[0]
        self.observation_space = env.observation_space(self.agent)
        self.action_space = env.action_space(self.agent)
        self.render_mode = env.render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action: np.ndarray):
        obs, rewards, terms, truncs, infos = self.env.step({self.agent: action})
        a = self.agent
        return obs[a], float(rewards[a]), bool(terms[a]), bool(truncs[a]), infos[a]

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()
