"""PettingZoo environments for the two missions (mission 2 also for fleets: kind = "fleet"), and a Gymnasium
one for single-USV mission 1.

    env = orchestrator.envs.make("isotherm-paper", observation="paper")   # mission settings as overrides
    obs, infos = env.reset(seed=1)
"""
from __future__ import annotations

from typing import Any

from ..scenario import Scenario, load_scenario
from .base import missing_parameters
from .isotherm import IsothermEnv
from .settings import mission_family, parse_settings


def _scenario(scenario: str | Scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def make(scenario: str | Scenario, render_mode: str | None = None, **overrides: Any):
    """The PettingZoo ParallelEnv of the scenario's mission; keyword arguments override [mission] keys (a
    distribution table among them is drawn per episode, as in a scenario file)."""
    sc = _scenario(scenario)
    settings = parse_settings(sc, overrides)
    with missing_parameters():  # a partner FMU lacking several parameters hears of all of them at once
        if settings.kind == "isotherm":
            env = IsothermEnv(sc, settings, render_mode=render_mode)
        elif settings.kind == "fleet":
            from .fleet import FleetEnv

            env = FleetEnv(sc, settings, render_mode=render_mode)
        else:
            from .rendezvous import RendezvousEnv

            env = RendezvousEnv(sc, settings, render_mode=render_mode)
    env.mission_family = mission_family(sc, overrides)  # a setting given here is not drawn (a table here is)
    return env


def make_gym(scenario: str | Scenario, render_mode: str | None = None, **overrides: Any):
    """A Gymnasium env for single-USV mission 1, for single-agent libraries."""
    from .gym_env import SingleUsvEnv

    env = make(scenario, render_mode=render_mode, **overrides)
    return SingleUsvEnv(env)


__all__ = ["make", "make_gym", "IsothermEnv"]
