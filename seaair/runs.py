"""The one run path: scenario -> env for this policy -> policy -> trace.

`build` makes the mission env for a scenario and a policy (with the mission settings that describe the policy,
agents.checkpoint.acting_settings, where the scenario's --set does not give them) and the policy for it, after
checking that they fit; `run` runs one episode of a scenario into an MCAP trace. `seaair run`, `eval`, `batch`
(local and Dask), `demo` and the Python façade all come here, so they cannot drift apart.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import Any

from .agents.policy import Policy, PolicyInfo, load_policy, policy_info
from .orchestrator.envs import make
from .orchestrator.runner import RunResult, run_mission, run_plain
from .orchestrator.scenario import Scenario, load_scenario
from .orchestrator.trace import TraceWriter

__all__ = ["PolicyMismatch", "build", "run", "scenario_of"]


class PolicyMismatch(ValueError):
    """A policy that cannot act in a scenario: another mission, observation size or set of agents."""


def scenario_of(scenario: str | Path | Scenario, sets: Mapping[str, Any] | None = None) -> Scenario:
    """A loaded scenario (a shipped name, a .toml path, or a Scenario with `sets` applied on load)."""
    if isinstance(scenario, Scenario):
        if sets:
            raise ValueError("sets apply when a scenario is loaded: pass its name or path, not a Scenario")
        return scenario
    return load_scenario(scenario, sets)


def build(scenario: Scenario, policy: str, **settings: Any) -> tuple[Any, Policy]:
    """The mission env for `scenario` as `policy` needs it, and the policy, checked against each other.

    `settings` are mission settings on top of the policy's own (they win), and so is the scenario's `--set
    mission.KEY` of a setting the policy was trained with: the user asked for it."""
    info = policy_info(policy)
    _check_mission(scenario, info, policy)
    replaced = sorted(k for k in info.env if f"mission.{k}" in scenario.overridden)
    env = make(scenario, **{**{k: v for k, v in info.env.items() if k not in replaced}, **settings})
    try:
        _check_fit(info, env, scenario, replaced)
        return env, load_policy(policy, env)
    except BaseException:
        env.close()
        raise


def run(scenario: Scenario, policy: str | None, trace: str | Path, *, progress: bool = False, isolate: bool = False,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        trace_writer: Callable[..., TraceWriter] = TraceWriter, marker: memoryview | None = None) -> RunResult:
    """One episode of `scenario` (its seed) into `trace`: with a policy, the mission env's episode; without,
    the plain co-simulation with inputs at their start values.

    `isolate` runs it in a child process while this one writes the trace, so that an FMU that crashes its
    process still leaves a finished trace with every step before the crash (seaair.supervise). `metadata`
    records are added to the trace's (e.g. a batch's run id)."""
    if isolate:
        from .supervise import run_isolated

        if policy is not None:
            _check_mission(scenario, policy_info(policy), policy)  # refuse the obvious before starting a process
        return run_isolated(scenario, policy, trace, progress=progress, metadata=metadata)
    if metadata:
        trace_writer = partial(_with_metadata, trace_writer, metadata)
    if policy is None:
        return run_plain(scenario, trace, progress=progress, writer=trace_writer, marker=marker)
    env, acting = build(scenario, policy)
    env.master.marker = marker
    return run_mission(env, acting, trace, seed=scenario.seed, progress=progress, policy_label=policy,
                       writer=trace_writer)


def _with_metadata(writer: Callable[..., TraceWriter], extra: Mapping[str, Mapping[str, Any]], path: str | Path,
                   *, metadata: Mapping[str, Any] | None = None, **kwargs: Any) -> TraceWriter:
    return writer(path, metadata={**(metadata or {}), **extra}, **kwargs)


def _check_mission(scenario: Scenario, info: PolicyInfo, policy: str) -> None:
    kind = scenario.mission.get("kind")
    if kind not in info.missions:
        raise PolicyMismatch(f"policy {policy!r} acts in mission {_missions(info)}, but scenario {scenario.name!r} "
                             f"is mission {_mission_label(kind)}"
                             + (f" (the policy was trained on {info.trained_on})" if info.folder else ""))


def _check_fit(info: PolicyInfo, env: Any, scenario: Scenario, replaced: list[str]) -> None:
    """`replaced`: the trained settings the scenario's --set gave otherwise (named when the policy does not fit)."""
    if info.folder is None:
        return
    config, where = info.config, f"policy {info.spec!r} (trained on {info.trained_on})"
    with_settings = "with the policy's mission settings" + (
        f" and your --set of {', '.join(replaced)} (trained with "
        f"{', '.join(f'{k}={info.env[k]!r}' for k in replaced)})" if replaced else "")
    # a residual policy also observes its base controller's action: one entry more per agent
    extra = 0 if config.get("base", config["hyperparameters"].get("base", "none")) == "none" else 1
    if info.config["algo"] == "ddpg":
        want = config.get("obs_dim")
        for agent in env.possible_agents:
            got = env.observation_space(agent).shape[0] + extra
            if got != want:
                raise PolicyMismatch(f"{where} observes {want} values per USV, but {agent} of scenario "
                                     f"{scenario.name!r} gives {got} {with_settings}")
        return
    if info.config["algo"] == "shared":  # one actor per role: any number of agents, the same spaces per role
        from .agents.shared import shared_misfit

        problem = shared_misfit(config, env)
        if problem:
            raise PolicyMismatch(f"{where}: {problem} of scenario {scenario.name!r}")
        return
    agents = list(config.get("agents") or [])
    if agents != list(env.possible_agents):
        raise PolicyMismatch(f"{where} acts for agents {', '.join(agents)}, but scenario {scenario.name!r} has "
                             f"{', '.join(env.possible_agents)}")
    for agent, want in zip(agents, config.get("obs_dims") or []):
        got = env.observation_space(agent).shape[0] + extra
        if got != want:
            raise PolicyMismatch(f"{where} observes {want} values for {agent}, but scenario {scenario.name!r} "
                                 f"gives {got} {with_settings}")


MISSION_LABELS = {"isotherm": "1 (isotherm tracking)", "rendezvous": "2 (sea-air rendezvous)",
                  "fleet": "2 for fleets (sea-air rendezvous, several UAVs)"}


def _mission_label(kind: Any) -> str:
    return MISSION_LABELS.get(kind, repr(kind))


def _missions(info: PolicyInfo) -> str:
    return " or ".join(_mission_label(k) for k in info.missions)
