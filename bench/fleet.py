"""Fleet speed: decisions/s and co-simulation steps/s of fleet-24 and fleet-100 with the fleet planner acting, the
per-FMU-step cost against the 5-FMU rendezvous-eddy system measured in the same run, and a 4-hour fleet-100 episode
against real time.

Contenders, per scenario and decision (interleaved finely):
- env: `env.step` of the mission env (orchestrator/envs/fleet.py; rendezvous-eddy's: orchestrator/envs/rendezvous.py),
  its actions from the planner (`seaair.runs.build(scenario, "planner")`: the fleet planner,
  agents/baselines/fleet_planner.py, on the fleets; the schedule planner on rendezvous-eddy);
- planner: its `act` (timed apart from the env; its `reset` too);
- master: a bare master of the same scenario replaying the decision: every input the env wrote, at its tick, and the
  same co-simulation steps in calls of `Master.step(n)` of at most one decision's steps (bench/env_step.py's
  replay), so it does the env's FMU work and nothing else; its outputs are checked to stay the env's
  (`replay_same_outputs`);
- master_sampled: the same replay through a `Sampler` of the env's sampled outputs (the compiled loop reads them
  after every step, one fmi2GetReal per component): what sampling in C costs (`sampling_us_per_step`).
A round is one episode of each scenario (seed = the round), the scenarios' order rotated each round, the env's
reset untimed; one short episode of each warms up first. Every timing is process CPU time (time.process_time), the
process pinned to one core; figures are medians over the rounds with min/max (`spread`).

Definitions (per scenario, per round, then the median of the rounds):
- decisions_per_s, cosim_steps_per_s: decisions and co-simulation steps per second of the env's CPU (the planner's
  apart: decisions_per_s_with_planner counts both);
- env_us_per_fmu_step = the env's CPU per co-simulation step / the system's FMUs (USVs, UAVs and the eddy);
  master_us_per_fmu_step the same for the bare master (what the FMUs and the compiled loop cost);
- per_fmu_step_cost_ratio[fleet] = env_us_per_fmu_step of the fleet / that of rendezvous-eddy (goal <= 1.2).
  The FMU mix differs (a USV's doStep costs ~2.8 us, a UAV's ~0.1 us, the eddy's grows with its probes), so also
- master_per_fmu_step_ratio[fleet]: the same ratio for the bare masters (what the mix alone gives), and
- env_over_master = env / master per co-simulation step (the env's cost over its FMUs' and the loop's: the fair
  overhead), and overhead_ratio[fleet] = env_over_master of the fleet / that of rendezvous-eddy.
- fleet100_4h: one fleet-100 episode of 4 simulated hours (duration = 14400 s, seed 0) with the planner, everything
  timed (reset, env, planner): fleet100_4h_cpu_s, and fraction_of_real_time = that CPU / the simulated time
  (goal <= 1/100).
Prints JSON and writes bench/results/fleet.json.

    .venv/bin/python bench/fleet.py [--rounds R] [--decisions N] [--cpu C]

Needs `make fmus` (the FMUs and the compiled loop).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from env_step import MasterContender, spread  # noqa: E402
from publish import machine, publish  # noqa: E402

from seaair.orchestrator import native_loop  # noqa: E402
from seaair.orchestrator.master import Writer  # noqa: E402
from seaair.orchestrator.sampling import Sampler  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.runs import build  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "fleet.json"
FLEETS = ("fleet-24", "fleet-100")
REFERENCE = "rendezvous-eddy"  # 3 USVs, 1 UAV, the eddy: 5 FMUs
TARGET_RATIO = 1.2
TARGET_FRACTION = 0.01
HOURS4 = 14400.0

_LOGS: dict[int, list] = {}  # id(master) -> the log of the env driving it
_plain_write = Writer.write


def _logged_write(writer, values):  # a Writer of an env's master: remember what it sets, and when
    log = _LOGS.get(id(writer._master))
    if log is not None:
        log.append(("set", writer._master.tick, writer, np.array(values, dtype=float)))
    _plain_write(writer, values)


Writer.write = _logged_write


def pin_to_one_core(cpu: int | None) -> int:
    cpu = sorted(os.sched_getaffinity(0))[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


class SampledMaster(MasterContender):
    """The bare master's replay through a Sampler of `names` (the env's sampled outputs)."""

    def __init__(self, name: str, per_call: int, names: list[str]):
        super().__init__(name, per_call)
        self.sampler = Sampler(self.master, names)

    def _step_to(self, tick: int) -> float:
        m, cpu = self.master, 0.0
        while m.tick < tick:
            n = min(self.per_call, tick - m.tick)
            t0 = time.process_time()
            self.sampler.run(n)
            cpu += time.process_time() - t0
        return cpu


class Run:
    """One scenario's env and planner, and the bare masters replaying what the env does."""

    def __init__(self, name: str, sets: dict | None = None, replay: bool = True):
        self.name = name
        self.env, self.policy = build(load_scenario(name, sets), "planner")
        self.per_call = self.env.steps_per_decision
        self.log: list[tuple] = []
        _LOGS[id(self.env.master)] = self.log
        self.replay = replay
        self.masters: dict[str, MasterContender] = {}

    @property
    def fmus(self) -> int:
        return len(self.env.master.order)

    def _masters(self) -> dict[str, MasterContender]:
        if self.replay and not self.masters:  # the env's sampler exists after its first decision
            self.masters = {"master": MasterContender(self.name, self.per_call),
                            "master_sampled": SampledMaster(self.name, self.per_call, self.env._sampler.names)}
        return self.masters

    def episode(self, seed: int, max_decisions: int | None = None) -> dict:
        """One episode (at most `max_decisions`): CPU seconds of each contender, decisions, steps."""
        env, pol = self.env, self.policy
        self.log.append(("reset", env._episode_parameters(seed)))
        t0 = time.process_time()
        obs, infos = env.reset(seed=seed)
        t1 = time.process_time()
        pol.reset(env)
        t2 = time.process_time()
        cpu = {"reset": t1 - t0, "planner_reset": t2 - t1, "env": 0.0, "planner": 0.0}
        decisions = 0
        tick0 = env.master.tick
        metrics = None
        while env.agents and (max_decisions is None or decisions < max_decisions):
            t0 = time.process_time()
            actions = pol.act(obs, infos)
            t1 = time.process_time()
            obs, _, _, _, infos = env.step(actions)
            t2 = time.process_time()
            cpu["planner"] += t1 - t0
            cpu["env"] += t2 - t1
            decisions += 1
            self.log.append(("to", env.master.tick))
            entries, self.log[:] = list(self.log), []
            for key, m in self._masters().items():
                cpu[key] = cpu.get(key, 0.0) + m.replay(entries)
        if not env.agents:
            metrics = next(i["episode_metrics"] for i in infos.values())
        same = True
        if self.masters:
            names = [f"{c}.{v.name}" for c, comp in env.master.components.items() for v in comp.info.outputs()
                     if v.kind == "real"]
            truth = env.master.get(names)
            same = all(m.master.get(names) == truth for m in self.masters.values())
        return {"cpu": cpu, "decisions": decisions, "steps": env.master.tick - tick0, "same": same,
                "simulated_s": env.master.time, "metrics": metrics}

    def close(self) -> None:
        self.env.close()
        for m in self.masters.values():
            m.master.close()


def scenario_result(run: Run, episodes: list[dict]) -> dict:
    fmus = run.fmus
    per: dict[str, list[float]] = {k: [] for k in ("decisions_per_s", "decisions_per_s_with_planner",
                                                   "cosim_steps_per_s", "env_ms_per_decision",
                                                   "planner_ms_per_decision", "env_us_per_step", "master_us_per_step",
                                                   "master_sampled_us_per_step", "sampling_us_per_step",
                                                   "env_us_per_fmu_step", "master_us_per_fmu_step", "env_over_master",
                                                   "reset_ms")}
    for e in episodes:
        c, d, s = e["cpu"], e["decisions"], e["steps"]
        per["decisions_per_s"].append(d / c["env"])
        per["decisions_per_s_with_planner"].append(d / (c["env"] + c["planner"]))
        per["cosim_steps_per_s"].append(s / c["env"])
        per["env_ms_per_decision"].append(1e3 * c["env"] / d)
        per["planner_ms_per_decision"].append(1e3 * c["planner"] / d)
        per["env_us_per_step"].append(1e6 * c["env"] / s)
        per["master_us_per_step"].append(1e6 * c["master"] / s)
        per["master_sampled_us_per_step"].append(1e6 * c["master_sampled"] / s)
        per["sampling_us_per_step"].append(1e6 * (c["master_sampled"] - c["master"]) / s)
        per["env_us_per_fmu_step"].append(1e6 * c["env"] / s / fmus)
        per["master_us_per_fmu_step"].append(1e6 * c["master"] / s / fmus)
        per["env_over_master"].append(c["env"] / c["master"])
        per["reset_ms"].append(1e3 * c["reset"])
    env = run.env
    return {"fmus": fmus, "usvs": len(env.usvs), "uavs": len(getattr(env, "uavs", [None])),
            "cosim_steps_per_decision": env.steps_per_decision,
            "decisions_per_episode": [e["decisions"] for e in episodes],
            "usvs_read": [e["metrics"]["usvs_read"] if e["metrics"] and "usvs_read" in e["metrics"] else None
                          for e in episodes],
            "replay_same_outputs": all(e["same"] for e in episodes),
            **{k: spread(v) for k, v in per.items()}, "rounds": per}


def four_hours(seed: int = 0) -> dict:
    """One fleet-100 episode of 4 simulated hours with the planner, everything timed (no replay)."""
    run = Run("fleet-100", {"duration": HOURS4}, replay=False)
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        e = run.episode(seed)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        run.close()
    sim = e["simulated_s"]
    return {"fleet100_4h_cpu_s": cpu, "fleet100_4h_env_cpu_s": e["cpu"]["env"] + e["cpu"]["reset"],
            "fleet100_4h_planner_cpu_s": e["cpu"]["planner"] + e["cpu"]["planner_reset"],
            "fleet100_4h_wall_s": wall, "simulated_s": sim, "decisions": e["decisions"],
            "fraction_of_real_time": cpu / sim, "real_time_factor": sim / cpu,
            "usvs_read": e["metrics"]["usvs_read"] if e["metrics"] else None,
            "fleet100_4h_meets_target": cpu / sim <= TARGET_FRACTION}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3, help="rounds: one episode of each scenario each (default 3)")
    ap.add_argument("--decisions", type=int, default=None, help="at most this many decisions an episode (default: "
                                                                "whole episodes)")
    ap.add_argument("--cpu", type=int, default=None, help="the core to pin to (default: the last allowed one)")
    ap.add_argument("--no-write", action="store_true", help="do not write bench/results/fleet.json")
    args = ap.parse_args(argv)
    if native_loop.library() is None:
        ap.error("the compiled loop is not built: make fmus")
    cpu = pin_to_one_core(args.cpu)
    t_start = time.perf_counter()
    names = (*FLEETS, REFERENCE)
    runs = {n: Run(n) for n in names}
    episodes: dict[str, list[dict]] = {n: [] for n in names}
    try:
        for n in names:  # warm-up: the FMUs loaded, the samplers and tables built, caches warm
            runs[n].episode(1000, max_decisions=3)
        for r in range(args.rounds):
            for n in names[r % len(names):] + names[:r % len(names)]:
                episodes[n].append(runs[n].episode(r, args.decisions))
        scenarios = {n: scenario_result(runs[n], episodes[n]) for n in names}
    finally:
        for run in runs.values():
            run.close()
    hours = four_hours()

    def ratio(key: str, fleet: str) -> dict:
        a, b = scenarios[fleet]["rounds"][key], scenarios[REFERENCE]["rounds"][key]
        return spread([x / y for x, y in zip(a, b)])

    per_fmu = {f: ratio("env_us_per_fmu_step", f) for f in FLEETS}
    out = {
        "benchmark": "fleet",
        "command": "python bench/fleet.py " + f"--rounds {args.rounds}"
                   + (f" --decisions {args.decisions}" if args.decisions else ""),
        "machine": machine(),
        "pinned_cpu": cpu,
        "timer": "time.process_time (process CPU time), one core; a round is one episode (seed = round) of each "
                 "scenario, the scenarios' order rotated each round; env, planner and the bare masters' replays "
                 "interleaved per decision; medians over the rounds [min, max]",
        "policy": "planner (the fleet planner on fleet-24 and fleet-100, the schedule planner on rendezvous-eddy)",
        "reference": REFERENCE,
        "definitions": {
            "env_us_per_fmu_step": "env CPU per co-simulation step / FMUs of the system",
            "master_us_per_fmu_step": "the bare master's replay (Master.step(n), the env's inputs) CPU per "
                                      "co-simulation step / FMUs",
            "per_fmu_step_cost_ratio": "env_us_per_fmu_step of the fleet / that of rendezvous-eddy, per round",
            "master_per_fmu_step_ratio": "master_us_per_fmu_step of the fleet / that of rendezvous-eddy: what the FMU "
                                         "mix alone gives",
            "env_over_master": "env CPU / bare master CPU per co-simulation step: the env's cost over its FMUs'",
            "overhead_ratio": "env_over_master of the fleet / that of rendezvous-eddy (the mix-free comparison)",
            "sampling_us_per_step": "master_sampled - master: the compiled loop reading the env's sampled outputs "
                                    "after every step",
            "fraction_of_real_time": "CPU of the whole 4 h fleet-100 episode (reset, env, planner) / simulated time",
        },
        "targets": {"per_fmu_step_cost_ratio_max": TARGET_RATIO, "fraction_of_real_time_max": TARGET_FRACTION},
        "decisions_per_s": {n: s["decisions_per_s"]["median"] for n, s in scenarios.items()},
        "cosim_steps_per_s": {n: s["cosim_steps_per_s"]["median"] for n, s in scenarios.items()},
        "env_us_per_fmu_step": {n: s["env_us_per_fmu_step"]["median"] for n, s in scenarios.items()},
        "master_us_per_fmu_step": {n: s["master_us_per_fmu_step"]["median"] for n, s in scenarios.items()},
        "per_fmu_step_cost_ratio": {f: v["median"] for f, v in per_fmu.items()},
        "per_fmu_step_cost_ratio_spread": per_fmu,
        "meets_per_fmu_target": {f: v["median"] <= TARGET_RATIO for f, v in per_fmu.items()},
        "master_per_fmu_step_ratio": {f: ratio("master_us_per_fmu_step", f)["median"] for f in FLEETS},
        "env_over_master": {n: s["env_over_master"]["median"] for n, s in scenarios.items()},
        "overhead_ratio": {f: ratio("env_over_master", f)["median"] for f in FLEETS},
        "sampling_fraction_of_master": {n: s["sampling_us_per_step"]["median"] / s["master_us_per_step"]["median"]
                                        for n, s in scenarios.items()},
        **hours,
        "scenarios": {n: {k: v for k, v in s.items() if k != "rounds"} for n, s in scenarios.items()},
        "rounds": {n: s["rounds"] for n, s in scenarios.items()},
        "elapsed_s": round(time.perf_counter() - t_start, 1),
    }
    publish(out, None if args.no_write else RESULT)
    if not all(s["replay_same_outputs"] for s in scenarios.values()):
        print("fleet: a bare master's replay did not end on the env's outputs", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
