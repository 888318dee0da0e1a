"""Environment step cost for both missions, against the bare master on the same scenario, interleaved.

For each shipped scenario, in rounds of `--decisions` decisions: the PettingZoo env takes a decision with
random actions from its action spaces (episodes that end are reset outside the timing); then two bare masters
of the same scenario replay it: every input the env wrote, at its tick, and the same co-simulation steps, in
calls of `Master.step(n)` of at most one decision's steps (how the env drives the compiled loop), and with
`Master.step()` once per step. Their outputs are checked to stay the env's (`replay_same_outputs`), so all
three do the same FMU work. Each contender is timed in process
CPU time (time.process_time) per co-simulation step; `env_over_master` is, per scenario, the median over the
rounds of env / `Master.step(n)` cost per step (`env_over_master_per_step_calls`: against `Master.step()`),
with min/max in `spread`. What the ratio says: the mission logic, the sampling and the Python of a decision
on top of the co-simulation itself.
Prints JSON and writes bench/results/env_step.json.

    .venv/bin/python bench/env_step.py [--rounds R] [--decisions N]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from publish import machine, publish  # noqa: E402

from seaair.orchestrator.envs import make  # noqa: E402
from seaair.orchestrator.master import Writer  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "env_step.json"
SCENARIOS = ("isotherm-paper", "isotherm-eddy", "rendezvous-paper", "rendezvous-eddy")
TARGET = 1.3


class EnvContender:
    """The env with random actions. It logs every input its writers set (tick, names, FMU values) and each
    episode's reset parameters, so that a bare master can replay the same co-simulation step for step."""

    def __init__(self, name: str, seed: int = 0):
        self.env = make(name)
        self.rng = np.random.default_rng(seed)
        self.episode = 0
        self.log: list[tuple] = []
        env, log = self.env, self.log
        plain_write = Writer.write

        def logged(writer, values):  # a Writer of the env's master: remember what it sets, and when
            if writer._master is env.master:
                log.append(("set", env.master.tick, writer, np.array(values, dtype=float)))
            plain_write(writer, values)

        Writer.write = logged
        self.reset()

    def reset(self) -> None:
        self.log.append(("reset", self.env._episode_parameters(self.episode)))
        self.env.reset(seed=self.episode)

    def decide(self) -> tuple[float, int, list[tuple]]:
        """One decision: its CPU seconds and co-simulation steps, and what a replay needs (resets untimed)."""
        env = self.env
        if not env.agents:
            self.episode += 1
            self.reset()
        actions = {a: self.rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        tick = env.master.tick
        t0 = time.process_time()
        env.step(actions)
        cpu = time.process_time() - t0
        self.log.append(("to", env.master.tick))
        entries, self.log[:] = list(self.log), []
        return cpu, env.master.tick - tick, entries


class MasterContender:
    """The bare master of the same scenario replaying the env's inputs: the same FMU work, in calls of
    Master.step(n) of at most `per_call` steps between the env's writes."""

    def __init__(self, name: str, per_call: int):
        self.scenario = load_scenario(name)
        self.master = self.scenario.master()
        self.master.start()
        self.per_call = per_call
        self.writers: dict[tuple, object] = {}

    def replay(self, entries: list[tuple]) -> float:
        m, cpu = self.master, 0.0
        for entry in entries:
            if entry[0] == "reset":
                m.reset(entry[1])
            elif entry[0] == "set":
                _, tick, writer, values = entry
                names = tuple(writer.names)
                cpu += self._step_to(tick)
                if names not in self.writers:
                    self.writers[names] = m.writer(list(names))
                self.writers[names].write(values)
            else:
                cpu += self._step_to(entry[1])
        return cpu

    def _step_to(self, tick: int) -> float:
        m, cpu = self.master, 0.0
        while m.tick < tick:
            n = min(self.per_call, tick - m.tick)
            t0 = time.process_time()
            m.step(n)
            cpu += time.process_time() - t0
        return cpu


def spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def bench(name: str, rounds: int, decisions: int) -> dict:
    """Rounds of `decisions` decisions; after each decision both masters replay it (interleaved finely)."""
    env = EnvContender(name)
    per_decision = env.env.steps_per_decision
    masters = {"master_step_n": MasterContender(name, per_decision), "master_step": MasterContender(name, 1)}
    us: dict[str, list[float]] = {"env": [], "master_step_n": [], "master_step": []}
    same = True
    for r in range(rounds + 1):  # round 0 warms up (tables, samplers, caches) and is not counted
        cpu = dict.fromkeys(us, 0.0)
        steps = 0
        for _ in range(decisions):
            c, n, entries = env.decide()
            cpu["env"] += c
            steps += n
            for key, m in masters.items():
                cpu[key] += m.replay(entries)
        if r:
            for key in us:
                us[key].append(cpu[key] / steps * 1e6)
        names = [f"{c}.{v.name}" for c, comp in env.env.master.components.items() for v in comp.info.outputs()
                 if v.kind == "real"]
        truth = env.env.master.get(names)
        same = same and all(m.master.get(names) == truth for m in masters.values())
    env.env.close()
    for m in masters.values():
        m.master.close()
    ratio = [e / m for e, m in zip(us["env"], us["master_step_n"])]
    ratio_1 = [e / m for e, m in zip(us["env"], us["master_step"])]
    return {"cosim_steps_per_decision": per_decision, "replay_same_outputs": same,
            "us_per_cosim_step": {k: spread(v) for k, v in us.items()},
            "env_over_master": spread(ratio), "env_over_master_per_step_calls": spread(ratio_1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--decisions", type=int, default=60, help="decisions per round and scenario")
    args = ap.parse_args()
    t0 = time.perf_counter()
    scenarios = {name: bench(name, args.rounds, args.decisions) for name in SCENARIOS}
    out = {
        "benchmark": "env_step",
        "command": "python bench/env_step.py " + f"--rounds {args.rounds} --decisions {args.decisions}",
        "machine": machine(),
        "target": f"env_over_master <= {TARGET} per scenario",
        "env_over_master": {n: s["env_over_master"]["median"] for n, s in scenarios.items()},
        "meets_target": {n: s["env_over_master"]["median"] <= TARGET for n, s in scenarios.items()},
        "scenarios": scenarios,
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }
    publish(out, RESULT)


if __name__ == "__main__":
    main()
