"""Runs a scenario's system from start to end into an MCAP trace.

An FMU that fails mid-run ends the run cleanly: the error goes into the trace as an event, the trace
is finished and readable, and the result says what happened. Ctrl-C does the same and then propagates.
An FMU that asks to end the simulation (Master.step() returns False) ends the run there too, as a normal
end: the outputs at that communication point are recorded, a `terminated` event names the component and
the time, and the run's status is ok.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .fmu import FmuError
from .master import MasterError
from .recording import OutputRecorder, open_run_trace
from .sampling import Block, Sampler
from .scenario import Scenario
from .trace import TraceWriter

AGENT_STEP_SCHEMA = {
    "type": "object",
    "title": "One decision of one agent",
    "properties": {
        "observation": {"type": "array", "items": {"type": "number"}},
        "action": {"type": "array", "items": {"type": "number"}},
        "reward": {"type": "number"},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean"},
        "cross_track_m": {"type": ["number", "null"], "description": "true cross-track distance (mission 1) [m]"},
        "data_left": {"type": ["number", "null"], "description": "fraction of the USV's data not yet read"},
        "decision_time": {"type": "number", "description": "simulation time the decision was taken [s]"},
    },
}
METRICS_SCHEMA = {"type": "object", "title": "Episode metrics from ground truth"}

BLOCK_STEPS = 1000  # a plain run's steps per call of the compiled loop (and per progress-bar update)
SCENE_PERIOD_S = 10.0  # the Foxglove scene is a view, not data: a few frames a minute are enough


@dataclass
class RunResult:
    trace: Path
    status: str  # "ok" or "failed"
    steps: int
    sim_time: float
    error: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)


def run_plain(scenario: Scenario, trace_path: str | Path, *, progress: bool = False,
              writer: Callable[..., TraceWriter] = TraceWriter, marker: memoryview | None = None) -> RunResult:
    """Run with inputs at their start values (no mission, no policy). `writer` makes the trace and `marker`
    is the master's crash marker (both for a supervised run: seaair.supervise)."""
    trace_path = Path(trace_path)
    trace_path.parent.mkdir(parents=True, exist_ok=True)
    master = scenario.master()
    master.marker = marker
    decimation = int(scenario.trace.get("decimation", 1))
    scene_every = max(decimation, int(math.ceil(SCENE_PERIOD_S / scenario.step_size)))
    steps_done, error = 0, None
    with open_run_trace(trace_path, scenario, master, writer=writer, mode="plain") as trace:
        try:
            master.start()
            recorder = OutputRecorder(trace, master, scenario.roles)
            values = recorder.record(master.time)
            recorder.scene(master.time, values)
            trace.event(master.time, "start", f"run of {scenario.name} started", seed=scenario.seed)
            bar = tqdm(total=scenario.steps, disable=not progress, unit="step", desc=scenario.name)
            sampler = Sampler(master, recorder.names if recorder.takes_rows else [])
            while steps_done < scenario.steps:
                n = sampler.crash_safe(min(BLOCK_STEPS if recorder.takes_rows else 1, scenario.steps - steps_done))
                try:
                    block = sampler.run(n)
                except BaseException:
                    if sampler.partial is not None:  # the trace keeps every step before the failure
                        steps_done += sampler.partial.steps
                        _record_plain(recorder, sampler.partial, decimation, scene_every, scenario.steps)
                    raise
                steps_done += block.steps
                if recorder.takes_rows:
                    _record_plain(recorder, block, decimation, scene_every, scenario.steps)
                elif steps_done % decimation == 0 or steps_done == scenario.steps or not block.more:
                    values = recorder.record(master.time)  # the last values are always kept
                    if steps_done % scene_every == 0 or not block.more:
                        recorder.scene(master.time, values)
                bar.update(block.steps)
                if not block.more:
                    stop = master.terminated
                    trace.event(master.time, "terminated", stop.message(), component=stop.component,
                                time=stop.time, reason=stop.reason)
                    break
            bar.close()
            trace.event(master.time, "end", f"run of {scenario.name} finished", steps=steps_done)
        except (FmuError, MasterError) as exc:
            error = str(exc)
            fields = {"component": exc.component, "call": exc.call} if isinstance(exc, FmuError) else {}
            trace.event(master.time, "fmu_error", error, level="error", **fields)
            trace.close(error, record=False)  # so that the trace's run status says "error", not "ok"
        finally:
            master.close()
    return RunResult(trace_path, "failed" if error else "ok", steps_done,
                     scenario.step_size * steps_done, error)


def _record_plain(recorder: OutputRecorder, block: Block, decimation: int, scene_every: int, last: int) -> None:
    """A plain run's block into the trace: every `decimation`-th step, the last one, and the step an FMU ended
    the simulation on; a scene every `scene_every` steps of those."""
    ticks = block.ticks
    keep = (ticks % decimation == 0) | (ticks == last)
    if not block.more and ticks.size:
        keep[-1] = True
    scene = keep & (ticks % scene_every == 0)
    if not block.more and ticks.size:
        scene[-1] = True
    _record(recorder, block.times, block.rows, keep, scene)


def _record(recorder: OutputRecorder, times: np.ndarray, rows: np.ndarray, keep: np.ndarray,
            scene: np.ndarray) -> None:
    if keep.all():
        recorder.record_rows(times, rows)
    elif keep.any():
        recorder.record_rows(times[keep], rows[keep])
    if scene.any():
        recorder.scenes_from_rows(times[scene], rows[scene])


def run_mission(env: Any, policy: Any, trace_path: str | Path, *, seed: int | None = None,
                progress: bool = False, policy_label: str | None = None,
                writer: Callable[..., TraceWriter] = TraceWriter) -> RunResult:
    """One episode of a mission env with a policy (anything with reset(env) and act(obs, infos)), into a
    trace: every co-simulation step's FMU outputs, every decision's observations, actions and rewards, the
    mission's events and its metrics. The caller builds both, so the orchestrator never imports agents."""
    scenario: Scenario = env.scenario
    policy_spec = policy_label or getattr(policy, "name", type(policy).__name__)
    trace_path = Path(trace_path)
    trace_path.parent.mkdir(parents=True, exist_ok=True)
    decimation = int(scenario.trace.get("decimation", 1))
    scene_every = max(decimation, int(math.ceil(SCENE_PERIOD_S / scenario.step_size)))
    error, metrics, decisions = None, {}, 0
    seed = scenario.seed if seed is None else seed
    with open_run_trace(trace_path, scenario, env.master, writer=writer, mode="mission", policy=policy_spec,
                        seed=seed) as trace:
        try:
            for agent in env.possible_agents:
                trace.add_channel(f"/agents/{agent}", "seaair.AgentStep", AGENT_STEP_SCHEMA)
            trace.add_channel("/mission/metrics", "seaair.Metrics", METRICS_SCHEMA)
            obs, infos = env.reset(seed=seed)
            policy.reset(env)
            recorder = OutputRecorder(trace, env.master, scenario.roles)
            if recorder.takes_rows:  # the env's blocks of steps hand over what the compiled loop sampled
                def record_rows(ticks: np.ndarray, times: np.ndarray, rows: np.ndarray) -> None:
                    keep = ticks % decimation == 0
                    _record(recorder, times, rows, keep, keep & (ticks % scene_every == 0))

                env.watch(recorder.names, record_rows)
            else:  # outputs a float64 cannot carry (arrays, strings, Int64): read after every step
                def record(t: float) -> None:
                    tick = env.master.tick
                    if tick % decimation == 0:
                        values = recorder.record(t)
                        if tick % scene_every == 0:
                            recorder.scene(t, values)

                env.observers.append(record)
            recorder.scene(env.master.time, recorder.record(env.master.time))
            drawn = getattr(env, "episode_parameters", None)  # a scenario family's draws for this episode
            # the mission settings as the env applied them: the scenario's, a trained policy's own, this episode's draws
            applied = asdict(env.settings) if is_dataclass(getattr(env, "settings", None)) else None
            trace.event(env.master.time, "start", f"{scenario.name} with policy {policy_spec}, seed {seed}",
                        policy=policy_spec, seed=seed, **({"episode_parameters": dict(drawn)} if drawn else {}),
                        **({"mission_settings": applied} if applied else {}))
            bar = tqdm(total=scenario.steps, disable=not progress, unit="step", desc=f"{scenario.name} {policy_spec}")
            while env.agents:
                actions = policy.act({a: obs[a] for a in env.agents}, infos)
                t_decision = env.master.time
                next_obs, rewards, terms, truncs, infos = env.step(actions)
                decisions += 1
                for t_ev, name, message, fields in env.pop_events():
                    level = fields.pop("level", "info")
                    trace.event(t_ev, name, message, level=level, **fields)
                for agent, act in actions.items():
                    info = infos.get(agent, {})
                    trace.write(f"/agents/{agent}", env.master.time, {
                        "observation": np.asarray(obs[agent], dtype=np.float64).reshape(-1).tolist(),
                        "action": np.asarray(act, dtype=np.float64).reshape(-1).tolist(),
                        "reward": float(rewards.get(agent, 0.0)),
                        "terminated": bool(terms.get(agent, False)),
                        "truncated": bool(truncs.get(agent, False)),
                        "cross_track_m": info.get("cross_track_m"),
                        "data_left": info.get("data_left"),
                        "decision_time": t_decision,
                    })
                    if "metrics" in info:
                        trace.write("/mission/metrics", env.master.time, {"agent": agent, **info["metrics"]})
                    if "episode_metrics" in info:
                        metrics = info["episode_metrics"]
                obs = {**obs, **next_obs}
                bar.n = env.master.tick
                bar.refresh()
            bar.close()
            if env.master.terminated is not None and env.master.tick % decimation:
                recorder.record(env.master.time)  # the env recorded `terminated`; keep the last values too
            trace.write("/mission/metrics", env.master.time, {"agent": "all", **metrics})
            trace.event(env.master.time, "end", f"episode finished after {decisions} decisions", decisions=decisions)
        except (FmuError, MasterError) as exc:
            error = str(exc)
            fields = {"component": exc.component, "call": exc.call} if isinstance(exc, FmuError) else {}
            trace.event(env.master.time, "fmu_error", error, level="error", **fields)
            trace.close(error, record=False)  # so that the trace's run status says "error", not "ok"
        finally:
            env.close()
    return RunResult(trace_path, "failed" if error else "ok", env.master.tick, env.master.time, error, metrics)
