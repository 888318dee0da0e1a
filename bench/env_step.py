"""Environment step cost for both missions with random actions, beside the co-simulation floor.

For each scenario: decisions per second of the PettingZoo env (random actions from the action spaces),
the co-simulation steps per second that implies (each decision spans control_period / step_size steps),
and, measured in the same run on the same scenario, the bare master's steps per second (Master.step()
with inputs held: the floor of bench/cosim_step.py). The ratio says what the mission logic costs on top.
Medians over repeats. Prints JSON and writes bench/results/env_step.json.

    .venv/bin/python bench/env_step.py [--repeats R] [--decisions N]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402

from seaair.orchestrator.envs import make  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

RESULT = ROOT / "bench" / "results" / "env_step.json"
SCENARIOS = ("isotherm-paper", "isotherm-eddy", "rendezvous-paper", "rendezvous-eddy")


def env_rate(name: str, decisions: int, repeats: int) -> dict:
    env = make(name)
    rng = np.random.default_rng(0)
    rates = []
    for r in range(repeats):
        env.reset(seed=r)
        n, t0 = 0, time.perf_counter()
        while n < decisions:
            if not env.agents:
                env.reset(seed=1000 + r + n)
            env.step({a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents})
            n += 1
        rates.append(n / (time.perf_counter() - t0))
    steps = env.steps_per_decision
    env.close()
    return {"decisions_per_s": statistics.median(rates), "cosim_steps_per_decision": steps,
            "cosim_steps_per_s": statistics.median(rates) * steps}


def master_rate(name: str, steps: int, repeats: int) -> float:
    master = load_scenario(name).master()
    master.start()
    rates = []
    for _ in range(repeats):
        master.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            master.step()
        rates.append(steps / (time.perf_counter() - t0))
    master.close()
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--decisions", type=int, default=200, help="decisions per repeat")
    args = ap.parse_args()
    out = {"machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(), "load": os.getloadavg()[0]},
           "scenarios": {}}
    for name in SCENARIOS:
        env = env_rate(name, args.decisions, args.repeats)
        floor = master_rate(name, min(5000, args.decisions * env["cosim_steps_per_decision"]), args.repeats)
        out["scenarios"][name] = {**env, "master_steps_per_s": floor,
                                  "env_overhead_ratio": floor / env["cosim_steps_per_s"]}
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
