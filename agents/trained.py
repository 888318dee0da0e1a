"""Trained policies as acting controllers: the actor and its observation normalization, nothing else."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from .checkpoint import CheckpointError
from .networks import Actor
from .normalize import RunningNorm
from .residual import ResidualSpeeds


def _actor(state: dict, prefix: str, obs_dim: int, act_dim: int, hidden: tuple[int, ...], where: Path) -> Actor:
    actor = Actor(obs_dim, act_dim, hidden)
    try:
        actor.load_state_dict(state[prefix])
    except (KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{where}: the stored actor does not fit observation {obs_dim} / action {act_dim} "
                              f"/ hidden {list(hidden)}: {str(exc).splitlines()[0][:200]}") from None
    return actor


def _norm(state: dict, dim: int) -> RunningNorm | None:
    if not state:
        return None
    n = RunningNorm(dim)
    n.load_state_dict(state)
    return n


class DDPGPolicy:
    """A mission-1 DDPG actor shared by every USV (also usable as mission 2's heading controller)."""

    def __init__(self, actor: Actor, norm: RunningNorm | None, name: str, env_overrides: dict[str, Any]):
        self.actor, self.norm, self.name, self.env_overrides = actor, norm, name, env_overrides
        self.actor.eval()

    @classmethod
    def from_checkpoint(cls, state: dict, config: dict, env: Any, folder: Path) -> DDPGPolicy:
        hidden = tuple(config["hyperparameters"]["hidden"])
        obs_dim, act_dim = int(config["obs_dim"]), int(config["act_dim"])
        actor = _actor(state, "actor", obs_dim, act_dim, hidden, folder)
        return cls(actor, _norm(state.get("obs_norm", {}), obs_dim), Path(folder).name,
                   config["hyperparameters"].get("env", {}))

    def reset(self, env: Any) -> None:
        pass  # stateless: the observation carries everything

    @torch.no_grad()
    def act(self, observations, infos):
        out = {}
        for a, o in observations.items():
            x = torch.as_tensor(np.asarray(o, dtype=np.float32))
            if self.norm is not None:
                x = self.norm(x)
            out[a] = self.actor(x).numpy()
        return out


class MADDPGPolicy:
    """MADDPG speeds (sub-policy k) with each USV's heading from its mission-1 controller."""

    def __init__(self, algo: Any, agents: list[str], uav: str, heading: Any, residual: ResidualSpeeds, k: int = 0,
                 name: str = "maddpg"):
        self.algo, self.agents, self.uav, self.heading, self.k, self.name = algo, agents, uav, heading, k, name
        self.residual = residual

    @classmethod
    def from_checkpoint(cls, state: dict, config: dict, env: Any, folder: Path) -> MADDPGPolicy:
        from .maddpg import MADDPG, MADDPGConfig, heading_controller

        hp = dict(config["hyperparameters"])
        hp["hidden"] = tuple(hp["hidden"])
        cfg = MADDPGConfig(**{k: v for k, v in hp.items() if k in MADDPGConfig.__dataclass_fields__})
        agents = list(config["agents"])
        if env is not None and list(env.possible_agents) != agents:
            raise CheckpointError(f"{folder}: trained for agents {agents}, the env has {list(env.possible_agents)}")
        algo = MADDPG([int(d) for d in config["obs_dims"]], int(config["act_dim"]), cfg, buffers=False)
        try:
            for m, ms in zip(algo.nets, state["nets"]):
                m.load_state_dict(ms)
        except (KeyError, RuntimeError) as exc:
            raise CheckpointError(f"{folder}: stored networks do not fit: {str(exc).splitlines()[0][:200]}") from None
        return cls(algo, agents, agents[-1], heading_controller(config.get("heading", "contour")),
                   ResidualSpeeds(cfg.base, cfg.residual_scale, agents), name=Path(folder).name)

    def reset(self, env: Any) -> None:
        self.heading.reset(env)
        self.residual.reset(env)

    def act(self, observations, infos):
        from .maddpg import stack

        base = self.residual.base_actions(observations, infos)
        net = self.algo.act(self.k, stack(observations, self.agents, self.algo.obs_dim, self.residual, base))
        speeds = self.residual.combine(net, base)
        usvs = {a: infos[a]["heading_obs"] for a in observations if a != self.uav}
        heads = self.heading.act(usvs, infos) if usvs else {}
        out = {}
        for i, a in enumerate(self.agents):
            if a in observations:
                out[a] = (np.array([speeds[i, 0]], dtype=np.float32) if a == self.uav else
                          np.array([float(np.asarray(heads[a]).reshape(-1)[0]), speeds[i, 0]], dtype=np.float32))
        return out
