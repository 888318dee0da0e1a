"""A multi-agent learner that scales with the fleet: one shared actor per role and mean-field critics.

MADDPG's critic (agents/maddpg.py) reads every agent's observation and action, so its input grows with the
fleet, and it keeps one actor per agent name, so a policy acts only for the agents it was trained with. Here:

- Parameter sharing: one actor per role (`usv`, `uav`), acting on each agent's own observation. Every USV runs
  the USV actor, so a policy trained on 3 USVs (or 24) runs on any number of them (zero-shot, fleet-24 ->
  fleet-100), as long as the env's per-agent observations keep their size.
- A centralised critic per role whose size does not grow with N, by mean-field pooling after Yang et al.
  2018, "Mean Field Multi-Agent Reinforcement Learning" (ICML; arXiv:1802.05438). They approximate agent i's
  Q(s, a_1..a_N) by Q(s, a_i, mean of the neighbours' actions). We adapt it to heterogeneous agents and
  continuous actions, as a Deep Sets pooling (Zaheer et al. 2017) of what MADDPG's critic reads: for every
  role q, a learned embedding phi_q(o_j, a_j) of each other live agent's observation-action pair (one layer,
  shared by the roles' critics), averaged over the agents of that role (the agent itself left out), with a flag
  saying whether there is any:

      Q_r(o_i, a_i, mean_{j in q, j != i, alive} phi_q(o_j, a_j), [any such j] for each role q)

  Its input is obs_r + act_r + n_roles * (embed + 1) wide whatever N is, and so is every weight of it.
  Averaging learned embeddings rather than raw actions (Yang et al.'s mean action) keeps what MADDPG's critic
  sees of the others (where they are, not only what they do), in a size that does not grow.
- Training is MADDPG's with TD3's refinements (MADDPGConfig's fields and PRESETS, the same defaults): twin
  critics per role, target policy smoothing, delayed actor updates, soft targets; finished agents masked
  (alive = 0, zero inputs, their TD error untrained, never revived); y = r + gamma (1 - terminated) Q';
  policy ensembles (K sub-policies, one per episode, each with its own replay); exploration noise, warm-up
  episodes of uniform actions; each USV's heading from a mission-1 controller (the paper's hybrid; "none": the
  actor sets the whole action), and residual actions over a base controller (agents/residual.py: the actor
  corrects the base's speeds by up to +-residual_scale, and observes them). In the actor update each agent's
  own action comes from the current shared actor and the others' (inside the mean) as stored (MADDPG's eq. 26).
- For large fleets, `focal` agents per role and sampled transition (random, live ones first) are the ones whose
  Q is trained (critic and actor); the means still pool every agent. An update then costs the heads' layers for
  batch x focal rows instead of batch x N (the embeddings, one small layer, still see all N).

Roles come from the env (`env.agent_roles` if it has one, else the scenario's component roles), else from the
agent names (usv_*, uav_*). The networks never see N; only the replay memory stores the training env's agents
(a joint transition per decision) and refuses an env with other agents of a role. Observations are used as the
env gives them (no normalization, as MADDPG); a policy transfers to another N when the env's per-agent
observation keeps its size and meaning (the fleet env's does; mission 2's rendezvous observation lists every
USV and so does not).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from seaair.orchestrator.roles import role_of

from .checkpoint import CheckpointError
from .heading import heading_controller
from .maddpg import PRESETS as MADDPG_PRESETS
from .maddpg import BatchedMLP, MADDPGConfig
from .networks import Actor, soft_update
from .noise import OUNoise, make_noise
from .replay import ReplayBuffer
from .residual import make_base
from .resumable import LearnerState, SubPolicyState


@dataclass
class SharedConfig(MADDPGConfig):
    """MADDPG's hyper-parameters (`batched` does not apply: a role's agents always run as one batch), plus
    the width of the mean-field embedding and the focal agents. heading "none": the actors set the USVs' whole
    actions."""

    embed: int = 32
    # agents per role and sampled transition whose Q the critics and actors are trained on (0: all); the
    # means still pool every agent. With a large fleet, a few agents of each of 256 transitions are plenty,
    # and the update's cost stops growing with N (but for the embeddings, a small layer).
    focal: int = 0


# the same presets as MADDPG's: paper (Table 4), scratch (tuned, the networks alone), default (residual over
# the schedule planner)
PRESETS = {name: SharedConfig(**{f.name: copy.deepcopy(getattr(c, f.name)) for f in fields(MADDPGConfig)})
           for name, c in MADDPG_PRESETS.items()}


def preset(name: str, **changes: Any) -> SharedConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)}")
    return replace(copy.deepcopy(PRESETS[name]), **changes)


def agent_roles(env: Any) -> dict[str, str]:
    """agent -> role for every possible agent of `env`."""
    given = getattr(env, "agent_roles", None)
    scenario_roles = getattr(getattr(env, "scenario", None), "roles", None) or {}
    out = {}
    for a in env.possible_agents:
        role = (given or {}).get(a) or scenario_roles.get(a) or role_of(a)
        if role is None:
            raise ValueError(f"agent {a!r} has no role: name it usv_* or uav_*, or give the env an agent_roles map")
        out[a] = role
    return out


# ---- networks ----


class MeanFieldCritics(nn.Module):
    """The critics of every role, T of each (TD3's twins: T = 2) evaluated together as stacked networks
    (maddpg.BatchedMLP). Per role q an embedding phi_q(o_j, a_j) of an agent's observation and action (shared by
    every role's critic); per role r a head over [o_i, a_i, and for each role q the mean of phi_q over the other
    live agents of q, with a flag saying whether there is any]."""

    def __init__(self, dims: dict[str, tuple[int, int]], hidden: tuple[int, ...], embed: int, twins: int = 1):
        super().__init__()
        self.roles, self.twins = list(dims), twins
        self.embed = nn.ModuleDict({q: BatchedMLP(twins, [d + a, embed]) for q, (d, a) in dims.items()})
        self.in_features = {r: d + a + len(dims) * (embed + 1) for r, (d, a) in dims.items()}
        self.heads = nn.ModuleDict({r: BatchedMLP(twins, [self.in_features[r], *hidden, 1]) for r in dims})

    def forward(self, obs: dict[str, torch.Tensor], act: dict[str, torch.Tensor], alive: dict[str, torch.Tensor],
                own_act: dict[str, torch.Tensor] | None = None, focal: dict[str, torch.Tensor | None] | None = None,
                twins: int | None = None) -> dict[str, torch.Tensor]:
        """obs[q] [B, N_q, d_q], act[q] [B, N_q, a_q], alive[q] [B, N_q] -> role -> Q [T, B, K_role] of the focal
        agents: `focal[r]` [B, K] indices of the agents of role r whose Q is wanted (absent or None: all of them,
        K = N_r); the means always pool every agent. `own_act[r]` [B, K, a_r] replaces the focal agents' actions
        in their own slot (the actor update); in the others' means they stay as given. `twins`: only the first
        so many of the T critics (the actor update reads the first)."""
        t = self.twins if twins is None else twins
        emb, total, count = {}, {}, {}
        for q in self.roles:
            b, n, _ = obs[q].shape
            x = torch.cat([obs[q], act[q]], dim=-1).reshape(1, b * n, -1).expand(t, -1, -1)
            m = alive[q].reshape(1, b, n, 1)
            emb[q] = torch.relu(_first(self.embed[q], x, t)).reshape(t, b, n, -1) * m  # zero for the finished
            total[q], count[q] = emb[q].sum(2, keepdim=True), m.sum(2, keepdim=True)
        out = {}
        for r in self.roles:
            o, a, m, e = obs[r], act[r], alive[r], emb[r]
            idx = None if focal is None else focal.get(r)
            if idx is not None:
                o, a, m = _take(o, idx), _take(a, idx), m.gather(1, idx)
                e = e.gather(2, idx.reshape(1, *idx.shape, 1).expand(t, -1, -1, e.shape[-1]))
            b, n, _ = o.shape
            pooled, flags = [], []
            for q in self.roles:
                if q == r:  # the others of its own role: without itself
                    s, c = total[q] - e, count[q] - m.reshape(1, b, n, 1)
                else:
                    s, c = total[q].expand(-1, -1, n, -1), count[q].expand(-1, -1, n, -1)
                pooled.append(s / c.clamp(min=1.0))
                flags.append((c > 0.5).to(s.dtype).expand(t, -1, -1, -1))
            own = a if own_act is None else own_act[r]
            x = torch.cat([o.expand(t, -1, -1, -1), own.expand(t, -1, -1, -1), *pooled, *flags], dim=-1)
            out[r] = _first(self.heads[r], x.reshape(t, b * n, -1), t).reshape(t, b, n)
        return out


def _first(net: BatchedMLP, x: torch.Tensor, t: int) -> torch.Tensor:
    """The first t of the stacked networks of `net` on x [t, rows, in] (all of them: net(x))."""
    if t == len(net.weights[0]):
        return net(x)
    last = len(net.weights) - 1
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        x = torch.baddbmm(b[:t], x, w[:t])
        if i < last:
            x = torch.relu(x)
    return x


def _take(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x [B, N, d], idx [B, K] -> x's rows idx [B, K, d]."""
    return x.gather(1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))


class RoleNets(nn.Module):
    """One sub-policy: an actor per role, and the roles' critics (two of each with TD3's twin critics)."""

    def __init__(self, dims: dict[str, tuple[int, int]], hidden: tuple[int, ...], embed: int, twin: bool):
        super().__init__()
        self.actors = nn.ModuleDict({r: Actor(d, a, hidden) for r, (d, a) in dims.items()})
        self.critics = MeanFieldCritics(dims, hidden, embed, twins=2 if twin else 1)

    def act(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {r: self.actors[r](x) for r, x in obs.items()}


class SharedMF(SubPolicyState):
    """The algorithm: K sub-policies of RoleNets with targets, optimizers and replay (MADDPG's scheme).

    `dims`: role -> (observation width, action width) of its actor; `counts`: role -> agents of the training
    env (the replay's joint transition), None for an acting-only copy."""

    def __init__(self, dims: dict[str, tuple[int, int]], config: SharedConfig, counts: dict[str, int] | None = None):
        c = self.config = config
        self.dims, self.roles = dict(dims), list(dims)
        self.rng = np.random.default_rng(c.seed)
        with torch.random.fork_rng():  # seeded initialization without touching the global torch RNG
            torch.manual_seed(c.seed)
            self.nets = [RoleNets(self.dims, c.hidden, c.embed, c.td3) for _ in range(c.ensemble)]
        self.gen = torch.Generator().manual_seed(c.seed)  # TD3's target policy smoothing
        self.targets = [copy.deepcopy(m) for m in self.nets]
        # (foreach: one fused step over the many small tensors, about twice as fast on the CPU)
        self.actor_opts = [torch.optim.Adam(m.actors.parameters(), lr=c.actor_lr, foreach=True) for m in self.nets]
        self.critic_opts = [torch.optim.Adam(m.critics.parameters(), lr=c.critic_lr, foreach=True) for m in self.nets]
        self.counts = dict(counts) if counts else {}
        buf = {}
        for r, n in self.counts.items():
            d, a = self.dims[r]
            buf.update({f"{r}.obs": (n, d), f"{r}.act": (n, a), f"{r}.rew": (n,), f"{r}.next_obs": (n, d),
                        f"{r}.alive": (n,), f"{r}.terminated": (n,)})
        self.buffers = [ReplayBuffer(c.buffer_size if buf else 1, buf, seed=c.seed + k) for k in range(c.ensemble)]
        self.updates = 0

    @torch.no_grad()
    def act(self, k: int, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """role -> [n, obs] -> role -> [n, act] of sub-policy k (any n)."""
        return {r: self.nets[k].actors[r](torch.as_tensor(x, dtype=torch.float32)).numpy() for r, x in obs.items()}

    def sample(self, k: int) -> dict[str, dict[str, torch.Tensor]]:
        b = self.buffers[k].sample(self.config.batch_size)
        out: dict[str, dict[str, torch.Tensor]] = {r: {} for r in self.counts}
        for key, v in b.items():
            r, name = key.split(".", 1)
            out[r][name] = torch.as_tensor(v)
        return out

    def td_target(self, k: int, b: dict[str, dict[str, torch.Tensor]],
                  focal: dict[str, torch.Tensor | None] | None = None) -> dict[str, torch.Tensor]:
        """y_i = r_i + gamma (1 - terminated_i) Q'_r(o'_i, mu'_r(o'_i), pooled over the others at s') per role,
        [B, K_r] for the focal agents (all: K_r = N_r); an agent that terminates in this transition is finished
        (masked) at s' for everyone."""
        c, target = self.config, self.targets[k]
        with torch.no_grad():
            nalive = {r: b[r]["alive"] * (1.0 - b[r]["terminated"]) for r in b}
            nobs = {r: b[r]["next_obs"] * nalive[r].unsqueeze(-1) for r in b}
            nact = target.act(nobs)
            if c.td3:
                for r in b:
                    noise = torch.randn(nact[r].shape, generator=self.gen) * c.target_noise
                    nact[r] = (nact[r] + noise.clamp(-c.target_noise_clip, c.target_noise_clip)).clamp(-1.0, 1.0)
            nact = {r: nact[r] * nalive[r].unsqueeze(-1) for r in b}
            q_next = target.critics(nobs, nact, nalive, focal=focal)  # role -> [T, B, K]: the twins' min with TD3
            rew, term = self._focal_rows(b, "rew", focal), self._focal_rows(b, "terminated", focal)
            return {r: rew[r] + c.gamma * (1.0 - term[r]) * q_next[r].min(0).values for r in b}

    @staticmethod
    def _focal_rows(b: dict, key: str, focal: dict | None) -> dict[str, torch.Tensor]:
        """b[r][key] [B, N_r] (or [B, N_r, d]) at the focal agents."""
        out = {}
        for r in b:
            x, idx = b[r][key], None if focal is None else focal.get(r)
            out[r] = x if idx is None else (x.gather(1, idx) if x.dim() == 2 else _take(x, idx))
        return out

    def pick_focal(self, alive: dict[str, torch.Tensor]) -> dict[str, torch.Tensor | None] | None:
        """Per role with more than config.focal agents, [B, focal] random agents of each sampled transition,
        live ones first; None where the role's agents are all taken."""
        n = self.config.focal
        if n <= 0:
            return None
        out: dict[str, torch.Tensor | None] = {}
        for r, m in alive.items():
            if m.shape[1] <= n:
                out[r] = None
                continue
            score = torch.rand(m.shape, generator=self.gen) + m  # a live agent (1 + u) before a finished one (u)
            out[r] = score.topk(n, dim=1).indices
        return out

    def update(self, k: int) -> dict[str, float]:
        c, nets, target = self.config, self.nets[k], self.targets[k]
        b = self.sample(k)
        obs = {r: b[r]["obs"] for r in b}
        act = {r: b[r]["act"] for r in b}
        alive = {r: b[r]["alive"] for r in b}
        focal = self.pick_focal(alive)
        y = self.td_target(k, b, focal)
        q = nets.critics(obs, act, alive, focal=focal)  # role -> [T, B, K_r]
        masks = self._focal_rows(b, "alive", focal)
        loss, q_sum, n_alive = torch.zeros(()), 0.0, 0.0
        for r in b:
            mask = masks[r]
            loss = loss + (F.mse_loss(q[r], y[r].expand_as(q[r]), reduction="none") * mask).sum() / mask.sum().clamp(
                min=1.0)
            q_sum += float((q[r][0].detach() * mask).sum())
            n_alive += float(mask.sum())
        self.critic_opts[k].zero_grad()
        loss.backward()
        self.critic_opts[k].step()
        self.updates += 1
        stats = {"critic_loss": loss.item() / (nets.critics.twins * len(b)), "q_mean": q_sum / max(n_alive, 1.0)}
        if c.td3 and self.updates % c.policy_delay != 0:
            return stats
        # each agent's own action from the shared actor of its role, the others' (in the means) as stored
        q_pi = nets.critics(obs, act, alive, own_act=nets.act(self._focal_rows(b, "obs", focal)), focal=focal,
                            twins=1)
        actor_loss = sum(-(q_pi[r][0] * masks[r]).sum() / masks[r].sum().clamp(min=1.0) for r in b)
        self.actor_opts[k].zero_grad()
        actor_loss.backward()
        self.actor_opts[k].step()
        soft_update(target, nets, c.tau)
        return {**stats, "actor_loss": actor_loss.item() / len(b)}


# ---- acting: the env's agents grouped by role, base and heading controllers, the env's actions ----


@dataclass(frozen=True)
class RoleSpec:
    """What a role's actor reads and sets: the env's observation width, the actor's output width, whether
    a heading controller fills a USV's first action entry, and the residual base's entries it observes."""

    env_obs: int
    act: int
    heading: bool
    base: bool

    @property
    def obs(self) -> int:
        return self.env_obs + (self.act if self.base else 0)

    def to_json(self) -> dict[str, Any]:
        return {"env_obs_dim": self.env_obs, "obs_dim": self.obs, "act_dim": self.act, "heading": self.heading,
                "base": self.base}


def role_specs(env: Any, config: SharedConfig) -> dict[str, RoleSpec]:
    """Each role's RoleSpec from the env's spaces; the agents of a role must share their spaces."""
    specs: dict[str, RoleSpec] = {}
    for a, r in agent_roles(env).items():
        obs, act = int(np.prod(env.observation_space(a).shape)), int(np.prod(env.action_space(a).shape))
        heading = r == "usv" and config.heading != "none"
        if heading and act < 2:
            raise ValueError(f"{a}: a heading controller ({config.heading}) fills a USV's first action entry, but "
                             f"its action has {act}; train with heading none")
        spec = RoleSpec(obs, act - heading, heading, config.base != "none")
        if specs.setdefault(r, spec) != spec:
            raise ValueError(f"agents of role {r} have different spaces ({a}: observation {obs}, action {act}; "
                             f"others: {specs[r]}): one shared actor per role needs one size per role")
    return specs


def residual_base(name: str, mission: str | None) -> Any:
    """The base controller `name` for a mission kind: on a fleet, `planner` is the fleet planner
    (agents/baselines/fleet_planner.py: each USV's and UAV's whole action; the actors correct their entries)."""
    if name == "planner" and mission == "fleet":
        from .baselines.fleet_planner import FleetPlanner

        return FleetPlanner()
    return make_base(name)


def stored_config(config: dict, where: Any = "config.json") -> tuple[SharedConfig, dict[str, RoleSpec]]:
    """The SharedConfig and role specs of a shared policy's config.json."""
    hp = dict(config["hyperparameters"])
    hp["hidden"] = tuple(hp["hidden"])
    cfg = SharedConfig(**{k: v for k, v in hp.items() if k in SharedConfig.__dataclass_fields__})
    try:
        specs = {r: RoleSpec(int(s["env_obs_dim"]), int(s["act_dim"]), bool(s["heading"]), bool(s["base"]))
                 for r, s in config["roles"].items()}
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"{where}: key 'roles': expected role -> env_obs_dim, act_dim, heading, base "
                              f"({type(exc).__name__}: {exc})") from None
    return cfg, specs


def misfit(specs: dict[str, RoleSpec], config: SharedConfig, env: Any) -> str | None:
    """Why shared actors of `specs` cannot act in `env` (a role without an actor, other spaces), or None."""
    try:
        theirs = role_specs(env, config)
    except ValueError as exc:
        return str(exc)
    for r, spec in theirs.items():
        mine = specs.get(r)
        if mine is None:
            return f"has actors for roles {', '.join(specs)}, not for the {r} agents"
        if mine != spec:
            return (f"its {r} actor observes {mine.env_obs} values and sets {mine.act}, but the {r} agents observe "
                    f"{spec.env_obs} and take {spec.act + spec.heading} with the policy's mission settings")
    return None


def shared_misfit(config: dict, env: Any) -> str | None:
    """misfit() for a policy's config.json (seaair.runs checks a policy against a scenario with it)."""
    cfg, specs = stored_config(config)
    return misfit(specs, cfg, env)


class SharedPolicy:
    """Sub-policy k's shared actors acting for any number of agents of each role (with heading and base)."""

    def __init__(self, algo: SharedMF, specs: dict[str, RoleSpec], config: SharedConfig, heading: Any = None,
                 k: int = 0, name: str = "shared"):
        self.algo, self.specs, self.config, self.k, self.name = algo, specs, config, k, name
        self.heading = heading if heading is not None or config.heading == "none" else heading_controller(
            config.heading)
        self.base: Any = None  # made for the env's mission at reset
        self._base_for: str | None = None
        self.roles: dict[str, str] = {}

    @classmethod
    def from_checkpoint(cls, state: dict, config: dict, env: Any, folder: Path) -> SharedPolicy:
        cfg, specs = stored_config(config, folder)
        algo = SharedMF({r: (s.obs, s.act) for r, s in specs.items()}, cfg)
        try:
            for m, ms in zip(algo.nets, state["nets"], strict=True):
                m.load_state_dict(ms)
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"{folder}: stored networks do not fit: {str(exc).splitlines()[0][:200]}") from None
        if env is not None:
            problem = misfit(specs, cfg, env)
            if problem:
                raise CheckpointError(f"{folder}: {problem}")
        return cls(algo, specs, cfg, name=Path(folder).name)

    def reset(self, env: Any) -> None:
        self.env = env
        self.roles = agent_roles(env)
        if self.heading is not None:
            self.heading.reset(env)
        kind = getattr(getattr(env, "settings", None), "kind", None)
        if self.config.base != "none" and self._base_for != kind:
            self.base, self._base_for = residual_base(self.config.base, kind), kind
        if self.base is not None:
            self.base.reset(env)

    def base_actions(self, observations: dict, infos: dict) -> dict[str, np.ndarray]:
        """The base controller's actions (the entries the actors set) for the agents in `observations`;
        asked once per decision."""
        if self.base is None:
            return {}
        acts = self.base.act(observations, infos)
        return {a: np.asarray(acts[a], np.float32).reshape(-1)[-self.specs[self.roles[a]].act:] for a in observations}

    def features(self, observations: dict, base: dict) -> dict[str, tuple[list[str], np.ndarray]]:
        """role -> (its agents in `observations`, their actors' inputs [n, obs])."""
        groups: dict[str, list[str]] = {}
        for a in observations:
            groups.setdefault(self.roles[a], []).append(a)
        out = {}
        for r, names in groups.items():
            x = np.stack([np.asarray(observations[a], np.float32).reshape(-1) for a in names])
            if self.specs[r].base:
                zero = np.zeros(self.specs[r].act, np.float32)
                x = np.concatenate([x, np.stack([base.get(a, zero) for a in names])], axis=1)
            out[r] = (names, x)
        return out

    def compose(self, observations: dict, infos: dict, net: dict[str, np.ndarray], base: dict,
                groups: dict[str, tuple[list[str], np.ndarray]]) -> dict[str, np.ndarray]:
        """The env's actions: clip(base + scale * net) or net, after the heading controller's entry for USVs."""
        out = {}
        heading_for = [a for r, (names, _) in groups.items() if self.specs[r].heading for a in names]
        heads = self.heading.act({a: infos[a]["heading_obs"] for a in heading_for}, infos) if heading_for else {}
        for r, (names, _) in groups.items():
            for a, row in zip(names, net[r]):
                x = np.clip(base[a] + self.config.residual_scale * row, -1.0, 1.0) if self.specs[r].base else row
                if self.specs[r].heading:
                    x = np.concatenate([np.asarray(heads[a], np.float32).reshape(-1)[:1], x])
                out[a] = np.asarray(x, dtype=np.float32)
        return {a: out[a] for a in observations}

    def act(self, observations, infos):
        base = self.base_actions(observations, infos)
        groups = self.features(observations, base)
        net = self.algo.act(self.k, {r: x for r, (_, x) in groups.items()})
        return self.compose(observations, infos, net, base, groups)


# ---- training (agents/train.py's learner interface) ----


class SharedLearner(LearnerState):
    """Shared actors and mean-field critics on a mission-2 (or fleet) env; USVs' headings from a mission-1
    controller, optionally residual over a base controller."""

    def __init__(self, env: Any, config: SharedConfig):
        self.config, self.env = config, env
        self.specs = role_specs(env, config)
        roles = agent_roles(env)
        self.members = {r: [a for a in env.possible_agents if roles[a] == r] for r in self.specs}
        self.row_of = {a: i for names in self.members.values() for i, a in enumerate(names)}  # its replay row
        self.algo = SharedMF({r: (s.obs, s.act) for r, s in self.specs.items()}, config,
                             counts={r: len(m) for r, m in self.members.items()})
        self.heading = None if config.heading == "none" else heading_controller(config.heading)
        self.acting = SharedPolicy(self.algo, self.specs, config, heading=self.heading)
        self.steps, self.k, self.episode = 0, 0, 0
        self._last: tuple[dict, dict, dict] = ({}, {}, {})
        self.start_episode(0)

    def describe(self) -> dict[str, Any]:
        mission = getattr(getattr(self.env, "settings", None), "kind", None)
        return {"roles": {r: s.to_json() for r, s in self.specs.items()}, "heading": self.config.heading,
                "base": self.config.base, "critic": "mean-field", "mission": mission,
                "trained_agents": {r: len(m) for r, m in self.members.items()}}

    def start_episode(self, episode: int) -> None:
        c = self.config
        self.episode = episode
        self.k = int(self.algo.rng.integers(0, c.ensemble))
        frac = min(1.0, episode / max(1, c.episodes - 1))
        self.sigma = c.noise_sigma + (c.noise_final_sigma - c.noise_sigma) * frac
        self.noise = {}
        for r, names in self.members.items():
            self.noise[r] = make_noise(c.noise, len(names) * self.specs[r].act, self.sigma, self.algo.rng)
            if isinstance(self.noise[r], OUNoise):
                self.noise[r].theta = c.noise_theta
        self._ready = False
        self._pending_base = None

    def bind_env(self, env: Any) -> None:
        """The env this episode runs in, just reset (agents/train.py calls it): the base controller plans on it."""
        roles = agent_roles(env)
        members = {r: [a for a in env.possible_agents if roles[a] == r] for r in self.members}
        if members != self.members or set(roles.values()) - set(self.members):
            raise ValueError(f"the replay memory holds the agents {self.members}; this env has {members}: train "
                             f"on one fleet (the trained policy acts on any)")
        self.env = env
        self.acting.reset(env)
        self._ready = True

    def act(self, obs: dict, infos: dict, explore: bool) -> dict[str, np.ndarray]:
        if not self._ready:
            self.bind_env(self.env)
        base = self._pending_base if self._pending_base is not None else self.acting.base_actions(obs, infos)
        self._pending_base = None
        groups = self.acting.features(obs, base)
        if explore and self.episode < self.config.warmup_episodes:
            net = {r: self.algo.rng.uniform(-1.0, 1.0, (len(names), self.specs[r].act)) for r, (names, _) in
                   groups.items()}
        else:
            net = self.algo.act(self.k, {r: x for r, (_, x) in groups.items()})
            if explore:
                for r, (names, _) in groups.items():
                    noise = self.noise[r]().reshape(len(self.members[r]), -1)
                    rows = [self.row_of[a] for a in names]
                    net[r] = np.clip(net[r] + noise[rows], -1.0, 1.0)
        net = {r: np.asarray(v, dtype=np.float32) for r, v in net.items()}
        self._last = (groups, net, base)
        return self.acting.compose(obs, infos, net, base, groups)

    def _rows(self, groups: dict, values: dict | None, width: dict[str, int]) -> dict[str, np.ndarray]:
        """Per role, [N_r, width] rows of the training env's agents: `values` (or the features) where present."""
        out = {}
        for r, names in self.members.items():
            arr = np.zeros((len(names), width[r]), dtype=np.float32)
            got, x = groups.get(r, ([], None))
            src = x if values is None else values.get(r)
            for a, row in zip(got, src if src is not None else []):
                arr[self.row_of[a]] = row
            out[r] = arr
        return out

    def observe(self, obs, actions, rewards, next_obs, terms, truncs, infos) -> list[dict[str, float]]:
        groups, net, base = self._last
        # the base's actions for the agents that act next (the next act() at this time reuses them); the
        # finished ones' next observations are masked, their base entries zero
        live = {a: next_obs[a] for a in next_obs if not (terms.get(a, False) or truncs.get(a, False))}
        next_base = self.acting.base_actions(live, infos) if live else {}
        self._pending_base = next_base
        next_groups = self.acting.features(next_obs, next_base)
        obs_w = {r: s.obs for r, s in self.specs.items()}
        row = {}
        o, nx = self._rows(groups, None, obs_w), self._rows(next_groups, None, obs_w)
        acts = self._rows(groups, net, {r: s.act for r, s in self.specs.items()})
        for r, names in self.members.items():
            alive = np.array([a in actions for a in names], dtype=np.float32)
            row.update({f"{r}.obs": o[r], f"{r}.act": acts[r] * alive[:, None], f"{r}.next_obs": nx[r],
                        f"{r}.rew": np.array([rewards.get(a, 0.0) for a in names], dtype=np.float32),
                        f"{r}.alive": alive,
                        f"{r}.terminated": np.array([bool(terms.get(a, False)) for a in names], dtype=np.float32)})
        self.algo.buffers[self.k].add(**row)
        self.steps += 1
        stats = []
        if len(self.algo.buffers[self.k]) >= self.config.batch_size and self.episode >= self.config.warmup_episodes:
            for _ in range(self.config.updates_per_step):
                stats.append(self.algo.update(self.k))
        return stats

    def updates_done(self) -> int:
        return self.algo.updates

    def policy(self) -> SharedPolicy:
        return SharedPolicy(self.algo, self.specs, self.config, heading=self.heading, k=0)
