"""What a full MCAP trace costs: the demo's mission run traced against the same episode untraced.

- mission: the demo's run (`seaair demo`: scenario rendezvous-eddy, the shipped SCENARIO-maddpg policy, else
  the planner) in this process. traced: `orchestrator.runner.run_mission` (every co-simulation step's FMU
  outputs, the agents' decisions, events, metrics, the scene) into a trace; untraced: the same episode (same
  scenario, policy and seed) as `env.reset` + `policy.act` / `env.step` until the agents are done. json: the
  traced run with every component and the scene on a JSON channel, read after every step
  (`OutputRecorder(tables=False)`, the scene's topic registered as JSON: the format and path before table
  channels and the protobuf scene), for the "before" size and cost.
- plain: `run_plain` (inputs at their start values) traced, against `Master.step` over the same steps.
- encoder: the recorder's own cost per recorded step, outside any run: `OutputRecorder.record_rows` of blocks
  of one decision's rows (what the env hands over), and `record(t)` one step at a time (tables and JSON),
  the file finished (its last chunk compressed) inside the timing.
- compression: the trace's chunks (uncompressed) recompressed with zstd at levels -2 (what traces use, ZSTD_LEVEL
  in orchestrator/trace.py), -1, 1 and 3 (mcap's default, what traces used before) and with lz4: ms per MB of
  chunk data and the compressed fraction.

Keys: traced_over_untraced (the issue's target is <= 1.3) with its min/max over the rounds, json_over_untraced
(before), mcap_bytes_per_sim_hour before (json) and after (tables). Every run's env and policy are built
outside the timing; timings are process CPU time (time.process_time) of one run each, in interleaved rounds,
the process pinned to one core. About 2 minutes with the defaults. Prints JSON and writes
bench/results/trace_cost.json.

    .venv/bin/python bench/trace_cost.py [--rounds R] [--duration S] [--scenario NAME] [--policy P] [--cpu C]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402
from unittest import mock  # noqa: E402

import numpy as np  # noqa: E402
from publish import machine, publish  # noqa: E402

from seaair import runs  # noqa: E402
from seaair.agents.checkpoint import pretrained_names  # noqa: E402
from seaair.orchestrator import runner  # noqa: E402
from seaair.orchestrator import trace as trace_module  # noqa: E402
from seaair.orchestrator.foxglove_schemas import SCENE_UPDATE_SCHEMA  # noqa: E402
from seaair.orchestrator.recording import OutputRecorder  # noqa: E402
from seaair.orchestrator.scenario import Scenario, load_scenario  # noqa: E402
from seaair.orchestrator.trace import SCENE_TOPIC, TraceWriter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "trace_cost.json"
BLOCK_STEPS = getattr(runner, "BLOCK_STEPS", 1000)  # the plain run's steps per call of the compiled loop


def cpu_of(call: Callable[[], Any]) -> float:
    t0 = time.process_time()
    call()
    return time.process_time() - t0


# ---- the mission run ----------------------------------------------------------------------------------


def untraced_episode(scenario: Scenario, policy: str) -> float:
    env, acting = runs.build(scenario, policy)

    def episode() -> None:
        try:
            obs, infos = env.reset(seed=scenario.seed)
            acting.reset(env)
            while env.agents:
                actions = acting.act({a: obs[a] for a in env.agents}, infos)
                next_obs, _, _, _, infos = env.step(actions)
                obs = {**obs, **next_obs}
        finally:
            env.close()

    return cpu_of(episode)


def json_recorder(trace: Any, master: Any, roles: dict[str, str] | None = None) -> OutputRecorder:
    """The recorder as traces were written before table channels: every component JSON, and the scene too (its
    topic registered as JSON first, so that the scene is the JSON foxglove.SceneUpdate it was)."""
    trace.add_channel(SCENE_TOPIC, "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA)
    return OutputRecorder(trace, master, roles, tables=False)


def traced_episode(scenario: Scenario, policy: str, path: Path, *, tables: bool = True,
                   steps: list[int] | None = None) -> float:
    """The traced run; without `tables` as traces were written before table channels: every component and the
    scene JSON, read after every step, through mcap's own Writer (one add_message a message, zstd at its level 3).
    `steps` gets the steps the episode took (it ends when the mission does, perhaps before the duration)."""
    env, acting = runs.build(scenario, policy)
    recorder = OutputRecorder if tables else json_recorder
    result: list[Any] = []
    with mock.patch.object(runner, "OutputRecorder", recorder), mock.patch.object(trace_module, "_BULK", tables):
        cpu = cpu_of(lambda: result.append(runner.run_mission(env, acting, path, seed=scenario.seed,
                                                              policy_label=policy)))
    if result[0].status != "ok":
        raise RuntimeError(f"the traced run failed: {result[0].error}")
    if steps is not None:
        steps.append(result[0].steps)
    return cpu


# ---- the plain run ------------------------------------------------------------------------------------


def untraced_plain(scenario: Scenario) -> float:
    def plain() -> None:
        master = scenario.master()
        try:
            master.start()
            done = 0
            while done < scenario.steps:
                n = min(BLOCK_STEPS, scenario.steps - done)
                master.step(n)
                done += n
        finally:
            master.close()

    return cpu_of(plain)


def traced_plain(scenario: Scenario, path: Path) -> float:
    return cpu_of(lambda: runner.run_plain(scenario, path))


# ---- the encoder alone --------------------------------------------------------------------------------


def sampled_rows(scenario: Scenario, folder: Path, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Real rows: the recorded outputs after each of `steps` plain steps (the times, one row per step)."""
    master = scenario.master()
    try:
        master.start()
        with TraceWriter(folder / "probe.mcap") as trace:
            names = OutputRecorder(trace, master).names
        reader = master.reader(names)
        times, rows = [], []
        for _ in range(steps):
            master.step()
            times.append(master.time)
            rows.append(reader.read().copy())
    finally:
        master.close()
    return np.array(times), np.array(rows)


def encoder_cost(scenario: Scenario, folder: Path, block: int, steps: int) -> dict[str, float]:
    """CPU per recorded step of the recorder's writes, the last chunk compressed (flush) included; opening and
    closing the file (metadata, the summary, fsync) left out: they are paid once per run, not per step."""
    times, rows = sampled_rows(scenario, folder, steps)
    master = scenario.master()
    master.start()

    def timed(name: str, write: Callable[[OutputRecorder], None], tables: bool = True) -> float:
        with TraceWriter(folder / f"{name}.mcap") as trace:
            recorder = OutputRecorder(trace, master, scenario.roles, tables=tables)
            t0 = time.process_time()
            write(recorder)
            trace.flush()
            return time.process_time() - t0

    def in_blocks(recorder: OutputRecorder) -> None:
        for start in range(0, steps, block):
            recorder.record_rows(times[start:start + block], rows[start:start + block])

    def each(recorder: OutputRecorder) -> None:
        for t in times.tolist():
            recorder.record(t)  # the master stands still: the same FMU reads every time

    try:
        return {
            "block_rows": block, "steps": steps,
            "messages_per_step": float(sum(1 for c in master.components.values() if c.info.outputs())),
            "record_rows_us_per_step": min(timed("rows", in_blocks) for _ in range(3)) / steps * 1e6,
            "record_us_per_step": min(timed("record", each) for _ in range(3)) / steps * 1e6,
            "record_json_us_per_step": min(timed("json", each, tables=False) for _ in range(2)) / steps * 1e6,
        }
    finally:
        master.close()


# ---- compression --------------------------------------------------------------------------------------


def compression_cost(path: Path) -> dict[str, dict[str, float]]:
    import lz4.frame
    import zstandard
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        chunks = [zstandard.decompress(r.data, max_output_size=r.uncompressed_size)
                  if r.compression == "zstd" else r.data
                  for r in StreamReader(f, emit_chunks=True).records if type(r).__name__ == "Chunk"]
    data = sum(len(c) for c in chunks)
    codecs: dict[str, Callable[[bytes], bytes]] = {
        "zstd--2": zstandard.ZstdCompressor(level=-2).compress,
        "zstd--1": zstandard.ZstdCompressor(level=-1).compress,
        "zstd-1": zstandard.ZstdCompressor(level=1).compress,
        "zstd-3": zstandard.ZstdCompressor(level=3).compress,
        "lz4": lz4.frame.compress,
    }
    out = {}
    for name, compress in codecs.items():
        best, size = math.inf, 0
        for _ in range(3):
            t0 = time.process_time()
            size = sum(len(compress(c)) for c in chunks)
            best = min(best, time.process_time() - t0)
        out[name] = {"ms_per_mb": best / (data / 1e6) * 1e3, "compressed_fraction": size / data}
    return out


# ---- main ---------------------------------------------------------------------------------------------


def spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (>= 3)")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scenario's)")
    ap.add_argument("--scenario", default="rendezvous-eddy", help="scenario (default: the demo's)")
    ap.add_argument("--policy", default=None, help="policy (default: the demo's)")
    ap.add_argument("--cpu", type=int, default=None, help="pin to this core (default: the last one allowed)")
    args = ap.parse_args()
    if args.rounds < 3:
        ap.error("--rounds must be >= 3")
    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {args.cpu if args.cpu is not None else allowed[-1]})
    scenario = load_scenario(args.scenario, {"duration": args.duration} if args.duration else None)
    shipped = f"{scenario.name}-maddpg"
    policy = args.policy or (shipped if shipped in pretrained_names() else "planner")
    folder = Path(tempfile.mkdtemp(prefix="trace-cost-"))
    cpu: dict[str, list[float]] = {k: [] for k in ("untraced", "traced", "json", "plain", "plain_traced")}
    sizes: dict[str, int] = {}
    steps: list[int] = []
    for r in range(args.rounds):
        order = [("untraced", lambda: untraced_episode(scenario, policy)),
                 ("traced", lambda: traced_episode(scenario, policy, folder / "tables.mcap", steps=steps)),
                 ("json", lambda: traced_episode(scenario, policy, folder / "json.mcap", tables=False)),
                 ("plain", lambda: untraced_plain(scenario)),
                 ("plain_traced", lambda: traced_plain(scenario, folder / "plain.mcap"))]
        for name, run in order[r % 3:] + order[:r % 3]:  # rotated, so no contender always goes first
            cpu[name].append(run())
    for name in ("tables", "json", "plain"):
        sizes[name] = (folder / f"{name}.mcap").stat().st_size
    episode = steps[-1]  # every round the same episode (same seed): the mission may end before the duration
    hours, plain_hours = episode * scenario.step_size / 3600.0, scenario.duration / 3600.0
    ratios = [t / u for t, u in zip(cpu["traced"], cpu["untraced"])]
    out = {
        "scenario": scenario.name, "policy": policy, "sim_hours": hours, "steps": episode,
        "plain_sim_hours": plain_hours, "rounds": args.rounds,
        "traced_over_untraced": statistics.median(ratios),
        "traced_over_untraced_spread": {"min": min(ratios), "max": max(ratios)},
        "json_over_untraced": statistics.median([j / u for j, u in zip(cpu["json"], cpu["untraced"])]),
        "plain_traced_over_untraced": statistics.median(
            [t / u for t, u in zip(cpu["plain_traced"], cpu["plain"])]),
        "cpu_s": {name: spread(values) for name, values in cpu.items()},
        "trace_us_per_step": (statistics.median(cpu["traced"]) - statistics.median(cpu["untraced"]))
        / episode * 1e6,
        "mcap_bytes_per_sim_hour": {"before_json": sizes["json"] / hours, "after": sizes["tables"] / hours,
                                    "plain_after": sizes["plain"] / plain_hours},
        "encoder": encoder_cost(scenario, folder, block=max(1, round(scenario.mission.get("control_period", 120)
                                                                     / scenario.step_size)),
                                steps=min(scenario.steps, 3600)),
        "compression": compression_cost(folder / "tables.mcap"),
        "machine": machine(),
    }
    out["mcap_bytes_per_sim_hour"]["after_over_before"] = (
        out["mcap_bytes_per_sim_hour"]["after"] / out["mcap_bytes_per_sim_hour"]["before_json"])
    publish(out, RESULT)


if __name__ == "__main__":
    main()
