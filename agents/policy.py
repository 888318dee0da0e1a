"""The policy interface every controller implements, and loading one by name.

A policy sees what a PettingZoo env hands out - observations and infos per agent - and returns an
action per live agent. `reset(env)` is called at the start of each episode, so a policy may read what is
known before the mission (e.g. the rendezvous plan); it never steps or changes the env.

A policy spec is a built-in controller (`contour`, `planner`, `planner-offset`, `random`) or a trained policy: a
folder or the name of a shipped one in agents/pretrained/. `planner-offset` is the planner plus the constant
speed offsets that do best on training seeds (agents/baselines/offset.py); `planner-offset:USV,UAV` gives them;
`planner-offset-shielded[:USV,UAV]` is the same inside the read shield (agents/shield.py), and `NAME+shield` puts
that shield round a trained MADDPG policy over the planner whatever preset trained it.
A mission-2 built-in takes each USV's heading from the contour tracker; `SPEEDS@HEADING` takes it from a trained
mission-1 DDPG policy instead (`planner@isotherm-eddy-ddpg`: the planner's speeds, the DDPG policy's headings,
with the mission settings that policy senses by, agents/heading.py).
In the fleet mission (kind "fleet") `planner` and `fleet-planner` are the fleet planner
(agents/baselines/fleet_planner.py) and `contour` its contour headings with nominal speeds.
The schedule planner also holds the UAV's take-off (RendezvousEnv.hold_launch) when the USVs need the time:
the one thing a policy sets beyond its actions, the UAV's own flight plan.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from seaair.orchestrator.envs.isotherm import IsothermEnv

from .checkpoint import (
    PRETRAINED,
    CheckpointError,
    acting_settings,
    load_policy_files,
    policy_folder,
    pretrained_names,
    read_config,
)

BUILTIN = ("contour", "planner", "planner-offset", "planner-offset-shielded", "random", "fleet-planner")
FLEET_BUILTIN = ("contour", "planner", "random", "fleet-planner")  # built-ins that act in the fleet mission
MISSION2_ONLY = ("planner", "planner-offset", "planner-offset-shielded")
MISSION2_HEADED = ("contour", *MISSION2_ONLY)  # the built-ins whose USV headings SPEEDS@HEADING may set
MISSION_OF_ALGO = {"ddpg": "isotherm", "maddpg": "rendezvous", "shared": "rendezvous"}
SHIELD_SUFFIX = "+shield"  # NAME+shield: a MADDPG policy over the planner, acting inside the read shield
HEADING_SEP = "@"  # SPEEDS@HEADING: a mission-2 built-in with each USV's heading from a DDPG policy

__all__ = ["BUILTIN", "PRETRAINED", "Policy", "PolicyInfo", "RandomPolicy", "load_policy", "policy_env_overrides",
           "policy_info"]


class Policy(Protocol):
    name: str

    def reset(self, env: Any) -> None: ...

    def act(self, observations: Mapping[str, np.ndarray], infos: Mapping[str, dict]) -> dict[str, np.ndarray]: ...


class RandomPolicy:
    """Uniform random actions from each agent's action space, seeded."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.seed = seed

    def reset(self, env: Any) -> None:
        self.env = env
        self.rng = np.random.default_rng(self.seed)
        self.seed += 1

    def act(self, observations, infos):
        return {a: self.rng.uniform(-1, 1, self.env.action_space(a).shape).astype(np.float32) for a in observations}


@dataclass(frozen=True)
class PolicyInfo:
    """What a policy spec is, before anything is loaded: which missions it can act in, the mission settings
    it was trained with, and for a trained one its folder and config."""

    spec: str
    missions: tuple[str, ...]  # the mission kinds ("isotherm", "rendezvous") it acts in
    env: dict[str, Any] = field(default_factory=dict)  # mission settings the policy needs (its observation ...)
    folder: Path | None = None
    config: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def trained_on(self) -> str:
        return str(self.config.get("scenario") or "?")


def policy_info(spec: str) -> PolicyInfo:
    """Describe a policy spec; an unknown one is refused with the list of what exists."""
    split = _with_heading(spec)
    if split is not None:
        speeds, heading = split
        info = policy_info(speeds)
        if info.folder is not None or "rendezvous" not in info.missions or speeds == "random":
            raise ValueError(f"policy {spec!r}: {HEADING_SEP}HEADING gives a mission-2 built-in "
                             f"({', '.join(MISSION2_HEADED)}) its USVs' headings; a trained policy keeps the heading "
                             f"controller it was trained with")
        from .heading import heading_settings

        return PolicyInfo(spec, ("rendezvous",), {**info.env, **heading_settings(heading)})
    base = _shielded(spec)
    if base is not None:
        info = policy_info(base)
        over = info.config.get("base", info.config.get("hyperparameters", {}).get("base", "none"))
        if info.config.get("algo") != "maddpg" or over != "planner":
            what = f"a {info.config['algo']} policy over {over!r}" if info.folder else "a built-in controller"
            raise ValueError(f"policy {spec!r}: {SHIELD_SUFFIX} puts the read shield round a trained MADDPG policy "
                             f"over the schedule planner (base \"planner\"); {base!r} is {what}")
        return PolicyInfo(spec, info.missions, info.env, info.folder, info.config)
    if spec in BUILTIN or _offset_spec(spec):
        if _offset_spec(spec):
            from .baselines.offset import parse_spec

            parse_spec(spec)  # refused here if malformed
        mission2 = spec in MISSION2_ONLY or _offset_spec(spec)
        missions = ("rendezvous",) if mission2 else ("isotherm", "rendezvous")
        if spec in FLEET_BUILTIN:  # (fleet-planner: the fleet mission's planner, also `planner` on a fleet)
            missions = ("fleet",) if spec == "fleet-planner" else (*missions, "fleet")
        return PolicyInfo(spec, missions)
    folder = policy_folder(spec)
    if folder is None:
        raise ValueError(f"unknown policy {spec!r}: not {', '.join(BUILTIN)}, not a folder, and not a "
                         f"pretrained policy ({', '.join(pretrained_names()) or 'none shipped'})")
    config = read_config(folder)
    # a shared-actor policy acts in the mission kind it was trained in (rendezvous, fleet), whatever the fleet
    mission = config.get("mission") if config["algo"] == "shared" else None
    return PolicyInfo(spec, (mission or MISSION_OF_ALGO[config["algo"]],), acting_settings(config), folder, config)


def policy_env_overrides(spec: str) -> dict[str, Any]:
    """Mission settings a policy was trained with (its observation variant must match)."""
    return policy_info(spec).env


def load_policy(spec: str, env: Any) -> Policy:
    """The acting policy for `env` (built-ins are made for the env's mission)."""
    from .baselines.contour import ContourTracker
    from .heading import heading_controller
    from .hybrid import HybridPolicy, NominalSpeed

    split = _with_heading(spec)
    if split is not None:
        policy_info(spec)  # refused here if it is not a mission-2 built-in
        spec, heading_spec = split
        if _fleet(env):
            raise ValueError(f"policy {spec}{HEADING_SEP}{heading_spec}: the fleet mission's built-ins take the "
                             f"contour tracker's headings")

        def heading() -> Any:
            return heading_controller(heading_spec)
    else:
        heading = ContourTracker
    mission1 = isinstance(env, IsothermEnv)
    if spec in FLEET_BUILTIN and spec != "random" and _fleet(env):
        from .baselines.fleet_planner import fleet_policy

        return fleet_policy(spec)
    if spec == "fleet-planner":
        raise ValueError("--policy fleet-planner is the fleet mission's planner (mission kind \"fleet\"); for "
                         "mission 2 with one UAV use planner")
    if spec == "random":
        return RandomPolicy(env.scenario.seed)
    if spec == "contour":
        return ContourTracker() if mission1 else HybridPolicy(heading(), NominalSpeed())
    if spec == "planner":
        if mission1:
            raise ValueError("--policy planner is the mission-2 schedule planner; for mission 1 use contour")
        from .baselines.planner import SchedulePlanner

        return HybridPolicy(heading(), SchedulePlanner())
    if spec in ("planner-offset", "planner-offset-shielded") or _offset_spec(spec):
        if mission1:
            raise ValueError(f"--policy {spec} is a mission-2 baseline (the schedule planner plus speed offsets)")
        from .baselines.offset import OffsetSpeeds, fit_offsets, parse_spec

        shield = spec.startswith("planner-offset-shielded")

        def policy_for(usv: float, uav: float) -> HybridPolicy:
            return HybridPolicy(heading(), OffsetSpeeds(usv, uav, shield=shield))

        offsets = parse_spec(spec) or fit_offsets(env, policy_for, variant="shielded" if shield else "")
        return policy_for(*offsets)
    info = policy_info(spec)
    acting = load_trained_policy(info.folder, env)
    if _shielded(spec) is not None and acting.shield is None:
        from .shield import ReadShield

        acting.shield = ReadShield(acting.residual.controller, acting.agents, acting.uav)
        acting.name += SHIELD_SUFFIX
    return acting


def _with_heading(spec: str) -> tuple[str, str] | None:
    """(SPEEDS, HEADING) of `SPEEDS@HEADING` (None for any other spec, and for a folder of that very name)."""
    speeds, sep, heading = spec.partition(HEADING_SEP)
    if not sep or policy_folder(spec) is not None:
        return None
    if not speeds or not heading:
        raise ValueError(f"policy {spec!r}: expected SPEEDS{HEADING_SEP}HEADING, e.g. planner{HEADING_SEP}"
                         f"isotherm-eddy-ddpg")
    return speeds, heading


def _shielded(spec: str) -> str | None:
    """The policy under `NAME+shield` (None for any other spec, and for a folder of that very name)."""
    if not spec.endswith(SHIELD_SUFFIX) or policy_folder(spec) is not None:
        return None
    return spec[: -len(SHIELD_SUFFIX)]


def _offset_spec(spec: str) -> bool:
    """`planner-offset:USV,UAV` or `planner-offset-shielded:USV,UAV`."""
    return spec.startswith(("planner-offset:", "planner-offset-shielded:"))


def _fleet(env: Any) -> bool:
    from seaair.orchestrator.envs.fleet import FleetEnv

    return isinstance(env, FleetEnv)


def load_trained_policy(folder: Path, env: Any) -> Policy:
    """The acting policy stored in a folder, for the env it will run in."""
    from .ddpg import DDPGPolicy
    from .maddpg import MADDPGPolicy

    state, config = load_policy_files(folder)
    if config["algo"] == "ddpg":
        return DDPGPolicy.from_checkpoint(state, config, folder)
    if config["algo"] == "shared":
        from .shared import SharedPolicy

        return SharedPolicy.from_checkpoint(state, config, env, folder)  # any number of agents of each role
    if env is None:
        raise CheckpointError(f"{folder}: a MADDPG policy is loaded for the env it acts in")
    return MADDPGPolicy.from_checkpoint(state, config, env, folder)
