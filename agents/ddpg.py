"""DDPG (Lillicrap et al. 2016) with optional TD3 refinements (Fujimoto et al. 2018), in torch.

One algorithm, read top to bottom: actor and critic with target networks and soft updates (the paper's
eq. 12), a replay buffer, exploration noise, tanh-bounded actions, observation normalization, and the
TD target y = r + gamma * (1 - terminated) * Q'(s', mu'(s')): no bootstrap through termination, full
bootstrap through truncation. TD3 adds twin critics (min of two targets), target policy smoothing and a
delayed actor update. Hyper-parameters live in DDPGConfig; PRESETS["paper"] is the paper's Table 2.
Several USVs share one policy (their transitions go to one buffer).

PRESETS["default"] is tuned on the paper replica (isotherm-paper, measured in bench/train.py): TD3 with the
DDPGConfig defaults but gamma 0.99 (as Table 2; 0.98 gave 3.4 m with noise below, 0.99 2.9 m, one seed each),
100 episodes, and these mission settings (orchestrator/envs/isotherm.py, sensing.py):
- estimator "compass": the onboard Kalman filter on thermometer and compass. With the alpha-beta filter the
  policy saw the temperature rise of its own turns as water it had to filter out: in our tuning runs (one
  seed each) noise-free it reached 0.16 m (filter_tau 0.5 s) to 0.5 m (2 s), with the paper's noise 4 to
  8 m (filter_tau 2 to 3 s; longer filters were worse) and under a lap in 1200 s. With the compass filter:
  under 0.1 m noise-free and about 3 m with noise, from one policy.
- heading_range_deg 15 (the paper: 60): the actions that track an isotherm are a few degrees per
  decision; at +-60 degrees they are the first percent of the actor's range and the exploration noise
  (sigma 0.2) jerks the heading by 12 degrees a decision.
- precision 0.2 and approach 1 in the shaped reward: sub-metre errors pay, and (with the smaller heading
  range) the isotherm is found within the first 10 episodes rather than after 30.
Train it on the noise-free thermometer (`--set eddy.noise_std=0`) and run it on the noisy one: the
compass filter takes its noise level from the samples' spread. Trained on the noisy thermometer it came out
worse on the noisy one (3.7 m against 2.9 m; with gamma 0.98, 3.6 m against 3.4 m). How well the
noise-free policy carries over to the noise varies from run to run (a constant exploration sigma of 0.1
instead of 0.2 to 0.05: 6.1 m). On isotherm-eddy the noise-free policy does not carry over (its noise is
about 2 km of cross-track per sample): train there with the noise. `--set mission.KEY=VALUE` overrides
these settings (`seaair train` keeps them in the policy's config).

PRESETS["residual"] learns a correction to the contour tracker's heading change (agents/residual.py, as MADDPG's
default preset does over the schedule planner): heading action = clip(tracker + residual_scale * net, -1, 1), the
network observing the tracker's action beside the onboard observation. It keeps the tracker's mission settings
(the alpha-beta filter the tracker is tuned with, the scenario's heading range), so with a zero correction it is
the tracker. PRESETS["residual-gated"] is the residual whose correction acts only near the isotherm (within one
T_scale of temperature error, fading out by two): the tracker alone approaches from afar. PRESETS["residual-approach"]
is gated the other way: the correction acts only on the approach (from two T_scale out, fading out by one), and
the tracker alone tracks.
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .checkpoint import CheckpointError
from .networks import Actor, Critic, soft_update
from .noise import make_noise
from .normalize import RunningNorm
from .replay import ReplayBuffer
from .residual import ResidualActions
from .resumable import LearnerState


@dataclass
class DDPGConfig:
    episodes: int = 150
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.98
    tau: float = 0.005
    buffer_size: int = 200_000
    batch_size: int = 256
    hidden: tuple[int, ...] = (64, 64)
    noise: str = "gaussian"
    noise_sigma: float = 0.2
    noise_final_sigma: float = 0.05  # linearly decayed over the episodes
    warmup_steps: int = 2000          # uniform random actions first
    update_every: int = 1
    td3: bool = True
    policy_delay: int = 2
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    normalize_obs: bool = True
    eval_every: int = 10
    eval_episodes: int = 1
    seed: int = 0
    # Residual headings (agents/residual.py): "none" = the actor sets the heading change; "contour" = it corrects
    # the contour tracker's by up to +-residual_scale (and observes it).
    base: str = "none"
    residual_scale: float = 0.1
    residual_gate: float | None = None  # the correction only near the isotherm (agents/residual.py); None: everywhere
    residual_gate_side: str = "near"  # "far": only on the approach instead (agents/residual.py)
    env: dict[str, Any] = field(default_factory=dict)  # mission-setting overrides for training

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        if self.residual_gate is None:  # written only when set: configs from before the gate read as today's
            del d["residual_gate"]
        if self.residual_gate_side == "near":  # likewise: configs from before the far side read as today's
            del d["residual_gate_side"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> DDPGConfig:
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if "hidden" in known:
            known["hidden"] = tuple(known["hidden"])
        return cls(**known)


PRESETS = {
    # Table 2 of the paper: 1000 episodes, lr_a 1e-4, lr_c 1e-3, gamma 0.99, replay 10,000, delta 0.01,
    # reward coefficients w1 = w2 = 0.5, with the paper's observation and reward; plain DDPG, OU noise.
    "paper": DDPGConfig(episodes=1000, actor_lr=1e-4, critic_lr=1e-3, gamma=0.99, buffer_size=10_000, tau=0.01,
                        batch_size=64, noise="ou", noise_sigma=0.2, noise_final_sigma=0.2, warmup_steps=0,
                        td3=False, normalize_obs=False, eval_every=10,
                        env={"observation": "paper", "reward": "paper", "w1": 0.5, "w2": 0.5}),
    # Tuned default: TD3 refinements, normalized onboard observations from the compass filter, shaped reward
    # with a fine precision term and an approach term, heading changes of at most 15 degrees per decision.
    "default": DDPGConfig(episodes=100, gamma=0.99,
                          env={"observation": "onboard", "reward": "shaped", "estimator": "compass", "ekf_q": 0.1,
                               "heading_range_deg": 15.0, "precision": 0.2, "approach": 1.0}),
    # The default's TD3 and reward, learning a correction of the contour tracker's heading (module docstring).
    "residual": DDPGConfig(episodes=100, gamma=0.99, base="contour", residual_scale=0.1,
                           env={"observation": "onboard", "reward": "shaped", "precision": 0.2, "approach": 1.0}),
    # The residual, gated: the correction acts within |e_n| <= 1 of the isotherm, fading out by 2; beyond, the
    # tracker alone approaches.
    "residual-gated": DDPGConfig(episodes=100, gamma=0.99, base="contour", residual_scale=0.1, residual_gate=1.0,
                                 env={"observation": "onboard", "reward": "shaped", "precision": 0.2,
                                      "approach": 1.0}),
    # The other side: the correction acts from |e_n| >= 2 out, fading out by 1; near the isotherm the tracker alone
    # tracks.
    "residual-approach": DDPGConfig(episodes=100, gamma=0.99, base="contour", residual_scale=0.1, residual_gate=1.0,
                                    residual_gate_side="far",
                                    env={"observation": "onboard", "reward": "shaped", "precision": 0.2,
                                         "approach": 1.0}),
}


def preset(name: str, **changes: Any) -> DDPGConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)}")
    return replace(copy.deepcopy(PRESETS[name]), **changes)


class DDPG:
    def __init__(self, obs_dim: int, act_dim: int, config: DDPGConfig):
        self.config, self.obs_dim, self.act_dim = config, obs_dim, act_dim
        # Networks are initialized from the seed without touching the process's global torch RNG, so that
        # creating or loading a learner never changes anyone else's random stream.
        with torch.random.fork_rng():
            torch.manual_seed(config.seed)
            self.actor = Actor(obs_dim, act_dim, config.hidden)
            self.critics = [Critic(obs_dim, act_dim, config.hidden) for _ in range(2 if config.td3 else 1)]
        if config.base != "none":  # a residual starts as its base controller: a zero correction everywhere
            with torch.no_grad():
                self.actor.net[-1].weight.zero_()
                self.actor.net[-1].bias.zero_()
        self.gen = torch.Generator().manual_seed(config.seed)  # TD3 target smoothing noise
        self.rng = np.random.default_rng(config.seed)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_targets = [copy.deepcopy(c) for c in self.critics]
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr)
        self.critic_opt = torch.optim.Adam([p for c in self.critics for p in c.parameters()], lr=config.critic_lr)
        self.norm = RunningNorm(obs_dim) if config.normalize_obs else None
        self.buffer = ReplayBuffer(config.buffer_size, {"obs": (obs_dim,), "act": (act_dim,), "rew": (),
                                                        "next_obs": (obs_dim,), "terminated": ()}, seed=config.seed)
        self.updates = 0

    # ---- acting ----

    def _prep(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        x = torch.as_tensor(obs, dtype=torch.float32)
        return self.norm(x) if self.norm is not None else x

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.actor(self._prep(obs)).numpy()

    def remember(self, obs: np.ndarray, act: np.ndarray, rew: float, next_obs: np.ndarray, terminated: bool) -> None:
        if self.norm is not None:
            self.norm.update(np.asarray(obs, dtype=np.float64))
        self.buffer.add(obs=obs, act=act, rew=rew, next_obs=next_obs, terminated=float(terminated))

    # ---- learning ----

    def td_target(self, rew: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        c = self.config
        with torch.no_grad():
            next_act = self.actor_target(next_obs)
            if c.td3:
                noise = torch.randn(next_act.shape, generator=self.gen) * c.target_noise
                noise = noise.clamp(-c.target_noise_clip, c.target_noise_clip)
                next_act = (next_act + noise).clamp(-1.0, 1.0)
            q_next = torch.min(torch.stack([t(next_obs, next_act) for t in self.critic_targets]), dim=0).values
            return rew + c.gamma * (1.0 - terminated) * q_next

    def update(self) -> dict[str, float]:
        c = self.config
        b = self.buffer.sample(c.batch_size)
        obs, next_obs = self._prep(b["obs"]), self._prep(b["next_obs"])
        act, rew, term = (torch.as_tensor(b[k]) for k in ("act", "rew", "terminated"))
        y = self.td_target(rew, next_obs, term)
        qs = [critic(obs, act) for critic in self.critics]
        critic_loss = sum(F.mse_loss(q, y) for q in qs)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        self.updates += 1
        out = {"critic_loss": critic_loss.item() / len(qs), "q_mean": qs[0].detach().mean().item()}
        if not c.td3 or self.updates % c.policy_delay == 0:
            actor_loss = -self.critics[0](obs, self.actor(obs)).mean()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            soft_update(self.actor_target, self.actor, c.tau)
            for t, s in zip(self.critic_targets, self.critics):
                soft_update(t, s, c.tau)
            out["actor_loss"] = actor_loss.item()
        return out

    # ---- checkpoints ----

    def policy_state(self) -> dict[str, Any]:
        """What acting needs: the actor and the observation normalization (tensors only)."""
        return {"actor": self.actor.state_dict(), "obs_norm": self.norm.state_dict() if self.norm else {}}

    def training_state(self) -> dict[str, Any]:
        """Everything to resume training exactly."""
        return {
            "actor": self.actor.state_dict(), "actor_target": self.actor_target.state_dict(),
            "critics": [c.state_dict() for c in self.critics],
            "critic_targets": [t.state_dict() for t in self.critic_targets],
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "obs_norm": self.norm.state_dict() if self.norm else {}, "updates": self.updates,
            "buffer": self.buffer.state_dict(), "rng": self.rng.bit_generator.state,
            "torch_rng": self.gen.get_state(),
        }

    def load_training_state(self, s: dict[str, Any]) -> None:
        self.actor.load_state_dict(s["actor"])
        self.actor_target.load_state_dict(s["actor_target"])
        for c, cs in zip(self.critics, s["critics"]):
            c.load_state_dict(cs)
        for t, ts in zip(self.critic_targets, s["critic_targets"]):
            t.load_state_dict(ts)
        self.actor_opt.load_state_dict(s["actor_opt"])
        self.critic_opt.load_state_dict(s["critic_opt"])
        if self.norm is not None and s["obs_norm"]:
            self.norm.load_state_dict(s["obs_norm"])
        self.updates = int(s["updates"])
        self.buffer.load_state_dict(s["buffer"])
        self.rng.bit_generator.state = s["rng"]
        self.gen.set_state(s["torch_rng"])

    def exploration(self, dim: int):
        return make_noise(self.config.noise, dim, self.config.noise_sigma, self.rng)


class DDPGLearner(LearnerState):
    """DDPG on a PettingZoo env whose agents share one policy (mission 1's USVs)."""

    def __init__(self, env: Any, config: DDPGConfig):
        agent = env.possible_agents[0]
        self.agents = list(env.possible_agents)
        self.residual = ResidualActions(config.base, config.residual_scale, self.agents, config.residual_gate,
                                        config.residual_gate_side)
        obs_dim = int(np.prod(env.observation_space(agent).shape)) + self.residual.features
        act_dim = int(np.prod(env.action_space(agent).shape))
        self.config, self.obs_dim, self.act_dim = config, obs_dim, act_dim
        self.algo = DDPG(obs_dim, act_dim, config)
        self.noise: dict[str, Any] = {}
        self.steps = 0
        self.sigma = config.noise_sigma
        self.env = env
        self._episode_ready = False
        self._seen: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # agent -> (observation, network action) last act

    def bind_env(self, env: Any) -> None:
        """The env this episode runs in, just reset (agents/train.py calls it): the residual's tracker reads it."""
        self.env = env

    def start_episode(self, episode: int) -> None:
        c = self.config
        frac = min(1.0, episode / max(1, c.episodes - 1))
        self.sigma = c.noise_sigma + (c.noise_final_sigma - c.noise_sigma) * frac
        self.noise = {}
        self._episode_ready = False

    def act(self, obs: dict, infos: dict, explore: bool) -> dict[str, np.ndarray]:
        if not self._episode_ready:
            self.residual.reset(self.env)
            self._episode_ready = True
        res = self.residual
        base = res.base_actions(obs, infos)
        out = {}
        for a, o in obs.items():
            i = self.agents.index(a)
            o = res.augment(o, base, i)
            if explore and self.steps < self.config.warmup_steps:
                act = self.algo.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
            else:
                act = self.algo.act(o)
                if explore:
                    noise = self.noise.setdefault(a, self.algo.exploration(self.act_dim))
                    noise.sigma = self.sigma
                    act = np.clip(act + noise(), -1.0, 1.0)
                act = act.astype(np.float32)
            self._seen[a] = (o, act)
            out[a] = res.combine(act[None, :], base[i:i + 1], res.weights[i:i + 1])[0].astype(np.float32)
        return out

    def observe(self, obs, actions, rewards, next_obs, terms, truncs, infos) -> list[dict[str, float]]:
        res = self.residual
        next_base = res.base_actions(next_obs, infos)  # the next act() at this time reuses it
        for a, action in actions.items():
            if res.controller is None:
                self.algo.remember(obs[a], action, rewards[a], next_obs[a], terms[a])
                continue
            o, net = self._seen[a]  # what the actor saw and chose: a correction of the base's action
            self.algo.remember(o, net, rewards[a], res.augment(next_obs[a], next_base, self.agents.index(a)), terms[a])
        self.steps += 1
        stats = []
        if len(self.algo.buffer) >= self.config.batch_size and self.steps % self.config.update_every == 0:
            stats.append(self.algo.update())
        return stats

    def updates_done(self) -> int:
        return self.algo.updates

    def describe(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim}

    def policy(self) -> DDPGPolicy:
        return DDPGPolicy(self.algo.actor, self.algo.norm, "ddpg", self.config.env, self.config.base,
                          self.config.residual_scale, self.config.residual_gate, self.config.residual_gate_side)


# ---- the acting policy: actor and observation normalization, nothing else ----


def load_actor(state: dict, prefix: str, obs_dim: int, act_dim: int, hidden: tuple[int, ...], where: Path) -> Actor:
    actor = Actor(obs_dim, act_dim, hidden)
    try:
        actor.load_state_dict(state[prefix])
    except (KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{where}: the stored actor does not fit observation {obs_dim} / action {act_dim} "
                              f"/ hidden {list(hidden)}: {str(exc).splitlines()[0][:200]}") from None
    return actor


def load_norm(state: dict, dim: int) -> RunningNorm | None:
    if not state:
        return None
    n = RunningNorm(dim)
    n.load_state_dict(state)
    return n


class DDPGPolicy:
    """A mission-1 DDPG actor shared by every USV (also usable as mission 2's heading controller), with its
    base controller where it learned a residual."""

    def __init__(self, actor: Actor, norm: RunningNorm | None, name: str, env_overrides: dict[str, Any],
                 base: str = "none", residual_scale: float = 0.1, residual_gate: float | None = None,
                 residual_gate_side: str = "near"):
        self.actor, self.norm, self.name, self.env_overrides = actor, norm, name, env_overrides
        self.obs_dim = actor.net[0].in_features
        self.base, self.residual_scale, self.residual_gate = base, residual_scale, residual_gate
        self.residual_gate_side = residual_gate_side
        self.residual: ResidualActions | None = None if base != "none" else ResidualActions("none", 0.0, [])
        self.actor.eval()

    @classmethod
    def from_checkpoint(cls, state: dict, config: dict, folder: Path) -> DDPGPolicy:
        hidden = tuple(config["hyperparameters"]["hidden"])
        obs_dim, act_dim = int(config["obs_dim"]), int(config["act_dim"])
        actor = load_actor(state, "actor", obs_dim, act_dim, hidden, folder)
        hp = config["hyperparameters"]
        gate = hp.get("residual_gate")
        return cls(actor, load_norm(state.get("obs_norm", {}), obs_dim), Path(folder).name, hp.get("env", {}),
                   hp.get("base", "none"), float(hp.get("residual_scale", 0.1)),
                   None if gate is None else float(gate), str(hp.get("residual_gate_side", "near")))

    def reset(self, env: Any) -> None:
        """A new episode: the base controller (if any) starts over on env's agents. The actor is stateless."""
        if self.base != "none":
            self.residual = ResidualActions(self.base, self.residual_scale, list(env.possible_agents),
                                            self.residual_gate, self.residual_gate_side)
            self.residual.reset(env)

    @torch.no_grad()
    def act(self, observations, infos):
        res = self.residual
        if res is None:
            raise RuntimeError(f"policy {self.name!r} corrects the {self.base} controller: call reset(env) before "
                               f"act, once per episode")
        base = res.base_actions(observations, infos)
        out = {}
        for a, o in observations.items():
            i = res.agents.index(a) if res.controller is not None else 0
            x = torch.as_tensor(res.augment(np.asarray(o, dtype=np.float32), base, i))
            if x.shape[-1] != self.obs_dim:  # e.g. mission 2's headings sensed with another estimator
                raise ValueError(f"policy {self.name!r} observes {self.obs_dim} values per USV, {a} gives "
                                 f"{x.shape[-1]}: run it with the mission settings it was trained with "
                                 f"({', '.join(f'{k}={v!r}' for k, v in sorted(self.env_overrides.items()))})")
            if self.norm is not None:
                x = self.norm(x)
            out[a] = res.combine(self.actor(x).numpy()[None, :], base[i:i + 1], res.weights[i:i + 1])[0]
        return out
