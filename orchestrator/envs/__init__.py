"""PettingZoo environments for the two missions, and a Gymnasium one for single-USV mission 1.

    env = orchestrator.envs.make("isotherm-paper", observation="paper")   # mission settings as overrides
    obs, infos = env.reset(seed=1)
"""
from __future__ import annotations

from typing import Any

from ..scenario import Scenario, load_scenario
from .isotherm import IsothermEnv
from .settings import parse_settings


def _scenario(scenario: str | Scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def make(scenario: str | Scenario, render_mode: str | None = None, **overrides: Any):
    """The PettingZoo ParallelEnv of the scenario's mission; keyword arguments override [mission] keys."""
    sc = _scenario(scenario)
    settings = parse_settings(sc, overrides)
    if settings.kind == "isotherm":
        return IsothermEnv(sc, settings, render_mode=render_mode)
    from .rendezvous import RendezvousEnv

    return RendezvousEnv(sc, settings, render_mode=render_mode)


def make_gym(scenario: str | Scenario, render_mode: str | None = None, **overrides: Any):
    """A Gymnasium env for single-USV mission 1, for single-agent libraries."""
    from .gym_env import SingleUsvEnv

    env = make(scenario, render_mode=render_mode, **overrides)
    return SingleUsvEnv(env)


__all__ = ["make", "make_gym", "IsothermEnv"]
