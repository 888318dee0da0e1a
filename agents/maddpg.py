"""MADDPG (Lowe et al. 2017; the paper's eqs. 20-31) for mission 2's speeds, in torch.

Per-agent actors act on local observations; each agent's centralized critic sees every agent's
observation and action (and whether each agent is still in the mission). Agents are heterogeneous (the
UAV observes more than a USV): observations are zero-padded to one width so the agents' networks run as
one batched computation (stacked weights, torch.baddbmm) instead of a Python loop over agents.

Agents that finish early (a USV whose data is read) are masked: from then on their observation and action
inputs are zero with alive = 0, their own TD error is not trained, and a finished agent is never revived in
the buffer. Targets: y_i = r_i + gamma * (1 - terminated_i) * Q'_i(s', mu'(o')): no bootstrap through
termination, full bootstrap through truncation.
Policy ensembles (eqs. 30-31): K sub-policies per agent; each episode uses one, k ~ unif(1, K), and
stores its transitions in that sub-policy's own replay, from which that sub-policy is updated.
The USVs' headings come from a mission-1 controller (the paper's hybrid); MADDPG sets every agent's speed.
Options (MADDPGConfig; the field defaults are the plain algorithm, PRESETS["default"] is what trains best on
mission 2): TD3's refinements per agent (twin critics, target policy smoothing, delayed actor updates),
temporally correlated (Ornstein-Uhlenbeck) exploration noise, and residual speeds over a classical base
controller (agents/residual.py).
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .checkpoint import CheckpointError
from .heading import heading_controller
from .networks import soft_update
from .noise import OUNoise, make_noise
from .replay import ReplayBuffer
from .residual import ResidualActions
from .resumable import LearnerState, SubPolicyState
from .shield import ReadShield


@dataclass
class MADDPGConfig:
    episodes: int = 300
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.97
    tau: float = 0.01
    buffer_size: int = 100_000
    batch_size: int = 256
    hidden: tuple[int, ...] = (64, 64)
    noise_sigma: float = 0.3
    noise_final_sigma: float = 0.05
    noise: str = "gaussian"  # exploration noise on the speed actions: "gaussian" or "ou" (temporally correlated)
    noise_theta: float = 0.15  # OU: mean reversion per decision
    warmup_episodes: int = 10
    updates_per_step: int = 1
    ensemble: int = 1
    batched: bool = True
    # TD3's refinements (Fujimoto et al. 2018), per agent: twin critics (the min of their targets), target policy
    # smoothing and a delayed actor update. Off here (the plain MADDPG of the paper); on in the default preset.
    td3: bool = False
    policy_delay: int = 2
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    heading: str = "contour"
    # Residual speeds (agents/residual.py): "none" = the networks set the speeds; "planner" = they correct the
    # schedule planner's speed actions by up to +-residual_scale (and observe them).
    base: str = "none"
    residual_scale: float = 0.5
    # The read shield (agents/shield.py): over the planner, the UAV's correction is dropped in a decision in
    # which it would outrun a read under way or lose one by the planner's look-ahead, and a USV at its meeting
    # point waits as the planner's; in training too, so the critics learn what flew.
    read_shield: bool = False
    eval_every: int = 25
    eval_episodes: int = 3
    seed: int = 0
    env: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        if not self.read_shield:  # written only when set: configs from before the shield read as today's
            del d["read_shield"]
        return d


# Tuned on mission 2: TD3's critics, a longer horizon than the field default (gamma 0.99: a USV's timing pays
# off tens of decisions later) and a shaped reward that charges the UAV's energy four times the env's default
# plus its cruise beyond best-range efficiency.
_TUNED = MADDPGConfig(gamma=0.99, td3=True, noise_final_sigma=0.02,
                      env={"energy_weight": 40.0, "efficiency_weight": 40.0})
PRESETS = {
    # Table 4 of the paper: 20,000 episodes, lr_a 1e-3, lr_c 1e-4, gamma 0.99, replay 1e6, delta 0.01,
    # lambda1 = lambda2 = 0.5, with the paper's observation (eq. 33) and global reward (eq. 37).
    "paper": MADDPGConfig(episodes=20_000, actor_lr=1e-3, critic_lr=1e-4, gamma=0.99, buffer_size=1_000_000,
                          tau=0.01, batch_size=1024, noise_sigma=0.3, noise_final_sigma=0.3,
                          env={"observation": "paper", "reward": "paper", "lambda1": 0.5, "lambda2": 0.5}),
    # "scratch": the tuned settings, MADDPG alone setting the speeds
    "scratch": _TUNED,
    # "default": the same, residual over the schedule planner (agents/residual.py): the networks correct
    # its speeds by up to +-0.25 of the action range (+-0.5 learned to keep the planner's schedule but
    # spent 3-4 % more energy than the planner; +-0.25 spends less on the paper replica)
    "default": replace(_TUNED, base="planner", residual_scale=0.25),
    # "shielded": the default with the read shield round the UAV's speed (agents/shield.py)
    "shielded": replace(_TUNED, base="planner", residual_scale=0.25, read_shield=True),
}


def preset(name: str, **changes: Any) -> MADDPGConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)}")
    return replace(copy.deepcopy(PRESETS[name]), **changes)


class BatchedMLP(nn.Module):
    """n independent MLPs of one shape, evaluated together: x [n, batch, in] -> [n, batch, out]."""

    def __init__(self, n: int, sizes: list[int]):
        super().__init__()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(len(sizes) - 1):
            bound = 1.0 / math.sqrt(sizes[i])  # nn.Linear's default initialization, per agent
            self.weights.append(nn.Parameter(torch.empty(n, sizes[i], sizes[i + 1]).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, sizes[i + 1]).uniform_(-bound, bound)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = torch.relu(x)
        return x


class AgentNets(nn.Module):
    """Actors and critics of all agents, either one batched module or one module per agent."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, joint_dim: int, hidden: tuple[int, ...], batched: bool,
                 twin: bool = False):
        super().__init__()
        self.n, self.batched, self.twin = n, batched, twin
        actor_sizes = [obs_dim, *hidden, act_dim]
        critic_sizes = [joint_dim, *hidden, 1]
        if batched:
            self.actor = BatchedMLP(n, actor_sizes)
            self.critic = BatchedMLP(n, critic_sizes)
            if twin:
                self.critic2 = BatchedMLP(n, critic_sizes)
        else:
            self.actors = nn.ModuleList(BatchedMLP(1, actor_sizes) for _ in range(n))
            self.critics = nn.ModuleList(BatchedMLP(1, critic_sizes) for _ in range(n))
            if twin:
                self.critics2 = nn.ModuleList(BatchedMLP(1, critic_sizes) for _ in range(n))

    def act(self, obs: torch.Tensor) -> torch.Tensor:  # [n, B, obs] -> [n, B, act]
        if self.batched:
            return torch.tanh(self.actor(obs))
        return torch.cat([torch.tanh(a(obs[i:i + 1])) for i, a in enumerate(self.actors)])

    def q(self, joint: torch.Tensor, second: bool = False) -> torch.Tensor:  # [n, B, joint] -> [n, B]
        if self.batched:
            return (self.critic2 if second else self.critic)(joint).squeeze(-1)
        critics = self.critics2 if second else self.critics
        return torch.cat([c(joint[i:i + 1]) for i, c in enumerate(critics)]).squeeze(-1)

    def actor_parameters(self):
        return self.actor.parameters() if self.batched else self.actors.parameters()

    def critic_parameters(self):
        if self.batched:
            return [*self.critic.parameters(), *(self.critic2.parameters() if self.twin else [])]
        return [*self.critics.parameters(), *(self.critics2.parameters() if self.twin else [])]


class MADDPG(SubPolicyState):
    TORCH_RNG_OPTIONAL = True  # checkpoints from before the torch generator was saved still resume

    def __init__(self, obs_dims: list[int], act_dim: int, config: MADDPGConfig, buffers: bool = True):
        c = self.config = config
        self.rng = np.random.default_rng(c.seed)
        self.n, self.obs_dims, self.act_dim = len(obs_dims), obs_dims, act_dim
        self.obs_dim = max(obs_dims)
        # critic input: every agent's (padded) observation and action, and its alive flag
        self.joint_dim = self.n * (self.obs_dim + act_dim + 1)
        with torch.random.fork_rng():  # seeded initialization without touching the global torch RNG
            torch.manual_seed(c.seed)
            self.nets = [AgentNets(self.n, self.obs_dim, act_dim, self.joint_dim, c.hidden, c.batched, c.td3)
                         for _ in range(c.ensemble)]
        self.gen = torch.Generator().manual_seed(c.seed)  # TD3's target policy smoothing
        self.targets = [copy.deepcopy(m) for m in self.nets]
        self.actor_opts = [torch.optim.Adam(m.actor_parameters(), lr=c.actor_lr) for m in self.nets]
        self.critic_opts = [torch.optim.Adam(m.critic_parameters(), lr=c.critic_lr) for m in self.nets]
        fields = {"obs": (self.n, self.obs_dim), "act": (self.n, act_dim), "rew": (self.n,),
                  "next_obs": (self.n, self.obs_dim), "alive": (self.n,), "terminated": (self.n,)}
        # an acting-only copy (a loaded policy) needs no replay memory
        self.buffers = [ReplayBuffer(c.buffer_size if buffers else 1, fields, seed=c.seed + k)
                        for k in range(c.ensemble)]
        self.updates = 0

    def joint(self, obs: torch.Tensor, act: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        """[B, n, obs], [B, n, act], [B, n] -> the critic input of every agent, [n, B, joint]."""
        m = alive.unsqueeze(-1)
        x = torch.cat([obs * m, act * m, m], dim=-1).reshape(obs.shape[0], -1)
        return x.unsqueeze(0).expand(self.n, -1, -1)

    @torch.no_grad()
    def act(self, k: int, obs: np.ndarray) -> np.ndarray:
        """obs [n, obs_dim] -> actions [n, act_dim] of sub-policy k."""
        x = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(1)
        return self.nets[k].act(x).squeeze(1).numpy()

    def td_target(self, k: int, rew: torch.Tensor, next_obs: torch.Tensor, alive: torch.Tensor,
                  terminated: torch.Tensor) -> torch.Tensor:
        """y_i = r_i + gamma * (1 - terminated_i) * Q'_i(s', mu'(o')) from sub-policy k's target nets:
        [B, n] rewards, [B, n, obs] next observations, [B, n] alive and terminated flags -> [n, B].
        An agent that terminates in this transition is dead (masked) in s' for everyone's critic."""
        target = self.targets[k]
        next_alive = alive * (1.0 - terminated)
        c = self.config
        with torch.no_grad():
            next_act = target.act(next_obs.transpose(0, 1)).transpose(0, 1)  # [B, n, act]
            if c.td3:
                noise = torch.randn(next_act.shape, generator=self.gen) * c.target_noise
                next_act = (next_act + noise.clamp(-c.target_noise_clip, c.target_noise_clip)).clamp(-1.0, 1.0)
            joint = self.joint(next_obs, next_act, next_alive)
            q_next = target.q(joint)                                            # [n, B]
            if c.td3:
                q_next = torch.min(q_next, target.q(joint, second=True))
            return rew.T + c.gamma * (1.0 - terminated.T) * q_next

    def update(self, k: int) -> dict[str, float]:
        c, nets, target = self.config, self.nets[k], self.targets[k]
        b = {key: torch.as_tensor(v) for key, v in self.buffers[k].sample(c.batch_size).items()}
        obs, act, rew, nobs, alive, term = b["obs"], b["act"], b["rew"], b["next_obs"], b["alive"], b["terminated"]
        y = self.td_target(k, rew, nobs, alive, term)
        joint_now = self.joint(obs, act, alive)
        q = nets.q(joint_now)
        mask = alive.T
        critic_loss = (F.mse_loss(q, y, reduction="none") * mask).sum() / mask.sum().clamp(min=1.0)
        if c.td3:
            q2 = nets.q(joint_now, second=True)
            critic_loss = critic_loss + (F.mse_loss(q2, y, reduction="none") * mask).sum() / mask.sum().clamp(min=1.0)
        self.critic_opts[k].zero_grad()
        critic_loss.backward()
        self.critic_opts[k].step()
        self.updates += 1
        stats = {"critic_loss": critic_loss.item() / (2 if c.td3 else 1),
                 "q_mean": ((q * mask).sum() / mask.sum().clamp(min=1.0)).item()}
        if c.td3 and self.updates % c.policy_delay != 0:
            return stats
        # actor: each agent's own action from its current policy, the others' as stored (eq. 26)
        mine = nets.act(obs.transpose(0, 1)).transpose(0, 1)               # [B, n, act]
        eye = torch.eye(self.n).unsqueeze(-1)                              # [n, n, 1]
        acts = act.unsqueeze(0) * (1 - eye).unsqueeze(1) + mine.unsqueeze(0) * eye.unsqueeze(1)  # [n, B, n, act]
        m = alive.unsqueeze(-1).unsqueeze(0).expand(self.n, -1, -1, -1)
        obs_e = obs.unsqueeze(0).expand(self.n, -1, -1, -1)
        joint = torch.cat([obs_e * m, acts * m, m], dim=-1).reshape(self.n, obs.shape[0], -1)
        q_pi = nets.q(joint)
        actor_loss = -(q_pi * mask).sum() / mask.sum().clamp(min=1.0)
        self.actor_opts[k].zero_grad()
        actor_loss.backward()
        self.actor_opts[k].step()
        with torch.no_grad():
            soft_update(target, nets, c.tau)
        return {**stats, "actor_loss": actor_loss.item()}


def pad(obs: np.ndarray, width: int) -> np.ndarray:
    out = np.zeros(width, dtype=np.float32)
    out[: obs.shape[0]] = obs
    return out


def stack(obs: dict, agents: list[str], width: int, residual: ResidualActions, base: np.ndarray) -> np.ndarray:
    """Every agent's observation (with its base action, if any), zero-padded to `width`: [n, width];
    zeros for agents not in `obs`."""
    return np.stack([pad(residual.augment(np.asarray(obs[a], np.float32), base, i), width) if a in obs
                     else np.zeros(width, np.float32) for i, a in enumerate(agents)])


class MADDPGLearner(LearnerState):
    """MADDPG speeds on the rendezvous env; each USV's heading from a mission-1 controller (hybrid)."""

    def __init__(self, env: Any, config: MADDPGConfig):
        self.config, self.agents = config, list(env.possible_agents)
        self.uav = env.uav
        self.residual = ResidualActions(config.base, config.residual_scale, self.agents)
        self.shield = make_shield(config, self.residual, self.agents, self.uav)
        self.obs_dims = [int(np.prod(env.observation_space(a).shape)) + self.residual.features for a in self.agents]
        self.algo = MADDPG(self.obs_dims, 1, config)
        self.heading = heading_controller(config.heading)
        self._net_action = np.zeros((len(self.agents), 1), dtype=np.float32)
        self._base = np.zeros(len(self.agents), dtype=np.float32)
        self.steps = 0
        self.k = 0
        self.sigma = config.noise_sigma
        self.noise = make_noise(config.noise, len(self.agents), self.sigma, self.algo.rng)
        self.episode = 0
        self.env = env

    def describe(self) -> dict[str, Any]:
        return {"agents": self.agents, "obs_dims": self.obs_dims, "act_dim": 1, "heading": self.config.heading,
                "base": self.config.base}

    def bind_env(self, env: Any) -> None:
        """The env this episode runs in, just reset (agents/train.py calls it): the headings and the residual's
        base controller plan on it, not on the env the learner was built with (whose clock never moves)."""
        self.env = env

    def start_episode(self, episode: int) -> None:
        c = self.config
        self.episode = episode
        self.k = int(self.algo.rng.integers(0, c.ensemble))
        frac = min(1.0, episode / max(1, c.episodes - 1))
        self.sigma = c.noise_sigma + (c.noise_final_sigma - c.noise_sigma) * frac
        self.noise = make_noise(c.noise, len(self.agents), self.sigma, self.algo.rng)
        if isinstance(self.noise, OUNoise):
            self.noise.theta = c.noise_theta
        self._episode_ready = False

    def act(self, obs: dict, infos: dict, explore: bool) -> dict[str, np.ndarray]:
        if not self._episode_ready:
            self.heading.reset(self.env)
            self.residual.reset(self.env)
            if self.shield is not None:
                self.shield.reset()
            self._episode_ready = True
        base = self.residual.base_actions(obs, infos)
        if explore and self.episode < self.config.warmup_episodes:
            net = self.algo.rng.uniform(-1.0, 1.0, (len(self.agents), 1))
        else:
            net = self.algo.act(self.k, stack(obs, self.agents, self.algo.obs_dim, self.residual, base))
            if explore:
                net = np.clip(net + self.noise().reshape(net.shape), -1.0, 1.0)
        self._net_action, self._base = np.asarray(net, dtype=np.float32), base
        speeds = self.residual.combine(self._net_action, base)
        if self.shield is not None:
            self.shield.apply(speeds, base, obs, self._net_action)
        usvs = {a: infos[a]["heading_obs"] for a in obs if a != self.uav}
        heads = self.heading.act(usvs, infos) if usvs else {}
        out = {}
        for i, a in enumerate(self.agents):
            if a not in obs:
                continue
            if a == self.uav:
                out[a] = np.array([speeds[i, 0]], dtype=np.float32)
            else:
                out[a] = np.array([float(np.asarray(heads[a]).reshape(-1)[0]), speeds[i, 0]], dtype=np.float32)
        return out

    def observe(self, obs, actions, rewards, next_obs, terms, truncs, infos) -> list[dict[str, float]]:
        alive = np.array([1.0 if a in actions else 0.0 for a in self.agents], dtype=np.float32)
        net = self._net_action * alive[:, None]  # what the networks chose (a correction, with a base)
        rew = np.array([rewards.get(a, 0.0) for a in self.agents], dtype=np.float32)
        term = np.array([1.0 if terms.get(a, False) else 0.0 for a in self.agents], dtype=np.float32)
        w, res = self.algo.obs_dim, self.residual
        next_base = res.base_actions(next_obs, infos)  # the next act() at this time reuses it
        self.algo.buffers[self.k].add(obs=stack(obs, self.agents, w, res, self._base), act=net, rew=rew,
                                      next_obs=stack(next_obs, self.agents, w, res, next_base), alive=alive,
                                      terminated=term)
        self.steps += 1
        stats = []
        if len(self.algo.buffers[self.k]) >= self.config.batch_size and self.episode >= self.config.warmup_episodes:
            for _ in range(self.config.updates_per_step):
                stats.append(self.algo.update(self.k))
        return stats

    def updates_done(self) -> int:
        return self.algo.updates

    def policy(self) -> MADDPGPolicy:
        residual = ResidualActions(self.config.base, self.config.residual_scale, self.agents)
        return MADDPGPolicy(self.algo, self.agents, self.uav, self.heading, residual, k=0,
                            shield=make_shield(self.config, residual, self.agents, self.uav))


def make_shield(config: MADDPGConfig, residual: ResidualActions, agents: list[str], uav: str) -> ReadShield | None:
    return ReadShield(residual.controller, agents, uav) if config.read_shield else None


# ---- the acting policy: sub-policy k's actors, each USV's heading from its mission-1 controller ----


class MADDPGPolicy:
    """MADDPG speeds (sub-policy k) with each USV's heading from its mission-1 controller."""

    def __init__(self, algo: Any, agents: list[str], uav: str, heading: Any, residual: ResidualActions, k: int = 0,
                 name: str = "maddpg", shield: ReadShield | None = None):
        self.algo, self.agents, self.uav, self.heading, self.k, self.name = algo, agents, uav, heading, k, name
        self.residual, self.shield = residual, shield

    @classmethod
    def from_checkpoint(cls, state: dict, config: dict, env: Any, folder: Path) -> MADDPGPolicy:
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
        residual = ResidualActions(cfg.base, cfg.residual_scale, agents)
        return cls(algo, agents, agents[-1], heading_controller(config.get("heading", "contour")), residual,
                   name=Path(folder).name, shield=make_shield(cfg, residual, agents, agents[-1]))

    def reset(self, env: Any) -> None:
        self.heading.reset(env)
        self.residual.reset(env)
        if self.shield is not None:
            self.shield.reset()

    def act(self, observations, infos):
        base = self.residual.base_actions(observations, infos)
        net = self.algo.act(self.k, stack(observations, self.agents, self.algo.obs_dim, self.residual, base))
        speeds = self.residual.combine(net, base)
        if self.shield is not None:
            self.shield.apply(speeds, base, observations)
        usvs = {a: infos[a]["heading_obs"] for a in observations if a != self.uav}
        heads = self.heading.act(usvs, infos) if usvs else {}
        out = {}
        for i, a in enumerate(self.agents):
            if a in observations:
                out[a] = (np.array([speeds[i, 0]], dtype=np.float32) if a == self.uav else
                          np.array([float(np.asarray(heads[a]).reshape(-1)[0]), speeds[i, 0]], dtype=np.float32))
        return out
