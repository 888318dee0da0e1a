"""The policy interface every controller implements, and loading one by name.

A policy sees what a PettingZoo env hands out - observations and infos per agent - and returns an
action per live agent. `reset(env)` is called at the start of each episode, so a policy may read what is
known before the mission (e.g. the rendezvous plan); it never steps or changes the env.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

PRETRAINED = Path(__file__).resolve().parent / "pretrained"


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


def load_policy(spec: str, env: Any) -> Policy:
    """`contour`, `planner`, `random`, or a trained policy: a folder or a name in agents/pretrained/."""
    from seaair.orchestrator.envs.isotherm import IsothermEnv

    mission1 = isinstance(env, IsothermEnv)
    if spec == "random":
        return RandomPolicy(env.scenario.seed)
    if spec == "contour":
        from .baselines.contour import ContourTracker

        if mission1:
            return ContourTracker()
        from .hybrid import HybridPolicy, NominalSpeed

        return HybridPolicy(ContourTracker(), NominalSpeed())
    if spec == "planner":
        if mission1:
            raise ValueError("--policy planner is the mission-2 schedule planner; for mission 1 use contour")
        from .baselines.contour import ContourTracker
        from .baselines.planner import SchedulePlanner
        from .hybrid import HybridPolicy

        return HybridPolicy(ContourTracker(), SchedulePlanner())
    path = Path(spec)
    if not path.exists():
        path = PRETRAINED / spec
    if not path.exists():
        known = sorted(p.name for p in PRETRAINED.iterdir() if p.is_dir()) if PRETRAINED.exists() else []
        raise ValueError(f"unknown policy {spec!r}: not contour, planner or random, not a folder, and not a "
                         f"pretrained policy ({', '.join(known) or 'none shipped'})")
    from .checkpoint import load_trained_policy

    return load_trained_policy(path, env)


def resolve_policy_path(spec: str) -> Path | None:
    """The folder of a trained policy spec, or None for the built-in controllers."""
    if spec in ("contour", "planner", "random"):
        return None
    path = Path(spec)
    return path if path.exists() else (PRETRAINED / spec if (PRETRAINED / spec).exists() else None)


def policy_env_overrides(spec: str) -> dict[str, Any]:
    """Mission settings a trained policy was trained with (its observation variant must match): its preset's
    (`seaair train` adds those its command set with `--set mission.KEY=VALUE`; older configs may hold them
    only in `sets`)."""
    import json

    path = resolve_policy_path(spec)
    if path is None or not (path / "config.json").exists():
        return {}
    config = json.loads((path / "config.json").read_text())
    sets = {k.split(".", 1)[1]: v for k, v in (config.get("sets") or {}).items() if k.startswith("mission.")}
    return {**sets, **config.get("hyperparameters", {}).get("env", {})}
