"""Per-FMU-step cost of the compiled master for fleets of N = 1, 3, 10, 30, 100 USVs.

System for N: ceil(N / 8) Eddy instances (eddy_0, eddy_1, ...: the Eddy FMU has 8 probes) and N USVs;
usv_i's x, y go to probe[(i mod 8) + 1] of eddy_(i div 8) and that probe's current u, v back to usv_i's
u_c, v_c (the wiring of scenarios/systems/*.ssd). Each system is written as an .ssd into a temporary folder,
its sources the shipped FMUs of scenarios/systems/resources/, and loaded with the orchestrator's SSD reader
(orchestrator/ssp.py). The eddies are rendezvous-eddy's (currents, noise: the links carry moving values);
the USVs start on rings around the centre, one per decision of 300 steps of 1 s, Jacobi.

Per-FMU-step cost = process CPU time per co-simulation step / number of FMUs (eddies included), of:
- master: the compiled master (orchestrator/native_loop.py), `Master.step(n)` with n = 300 (one decision);
- python_master: the same calls on the Python loop (native=False);
- c_floor: the same FMUs stepped by the bare FMI calls in C (bench/c_floor.py): what the FMUs cost;
- eddy_do_step, usv_do_step (diagnostics): the C floor stepping only the eddies, or only the USVs, with no
  exchange: each kind's own doStep cost (do_step_us), from which the FMU mix predicts a per-FMU cost.
Every timing runs episodes of the same steps from t = 0 (reset between, untimed), each N as many episodes
as give about the same FMU-steps, and ends on the Python master's values bit for bit (`same_trajectory`).
Rounds interleave the systems and the contenders (orders rotated each round), the process pinned to one
core; medians of the rounds with min/max.

Keys: per_fmu_cost_ratio_100_over_3 (the compiled master's per-FMU-step cost at N = 100 over N = 3; target
<= 1.2), the same ratio for every contender, and per N master_over_c_floor and the master's own cost per
FMU-step above the floor (overhead_us_per_fmu_step). The FMU mix changes with N (1 eddy per 1, 3 or 8 USVs)
and a USV's doStep costs more than an eddy's, so ratio_100_over_3_diagnostics gives the ratio the mix alone
predicts and the mix-free one of master_over_c_floor. About 1.5 min with the defaults. Prints JSON and
writes bench/results/scaling.json.

    .venv/bin/python bench/scaling.py [--fleets 1,3,10,30,100] [--rounds R] [--fmu-steps K] [--cpu C]

Needs `make fmus` (the FMUs, the compiled loop and the C floor).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import ctypes  # noqa: E402
import gc  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402
from c_floor import CFloor, build_ids, load_library, real_outputs, same_values  # noqa: E402
from publish import publish  # noqa: E402

from seaair.orchestrator.master import ComponentSpec, Master, split_name  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.orchestrator.ssp import Component, Connection, Connector, System, Unit, read_ssd, write_ssd  # noqa: E402

FMU_DIR = ROOT / "scenarios" / "systems" / "resources"
PROBES = 8  # the Eddy FMU's
FLEETS = (1, 3, 10, 30, 100)
STEP_S = 1.0
DECISION_STEPS = 300
EPISODE_STEPS = 600  # two decisions: every timing covers the same simulated interval from t = 0
TARGET_RATIO = 1.2
RESULT = ROOT / "bench" / "results" / "scaling.json"
UNITS = {"m": Unit("m", m=1), "m/s": Unit("m/s", m=1, s=-1)}


def spread(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def pin_to_one_core(cpu: int | None) -> int:
    cpu = sorted(os.sched_getaffinity(0))[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


# ---- the systems ----------------------------------------------------------------------------------------


def _real(name: str, kind: str, unit: str) -> Connector:
    return Connector(name, kind, "Real", unit)


def fleet_system(n_usv: int) -> System:
    """ceil(N / 8) eddies, N USVs, each USV on a probe of its own (see the module docstring)."""
    eddy_params = load_scenario("rendezvous-eddy").component("eddy").parameters
    components: dict[str, Component] = {}
    connections: list[Connection] = []
    parameters: dict[str, float | int | bool] = {}
    for e in range(math.ceil(n_usv / PROBES)):
        name = f"eddy_{e}"
        served = range(1, min(PROBES, n_usv - e * PROBES) + 1)
        conns = [_real(f"probe[{p}].{v}", "input", "m") for p in served for v in "xy"]
        conns += [_real(f"probe[{p}].{v}", "output", "m/s") for p in served for v in "uv"]
        components[name] = Component(name, FMU_DIR / "Eddy.fmu", connectors={c.name: c for c in conns})
        parameters.update({f"{name}.{k}": (v + e if k == "seed" else v) for k, v in eddy_params.items()})
    for i in range(n_usv):
        name, eddy, p = f"usv_{i}", f"eddy_{i // PROBES}", i % PROBES + 1
        conns = [_real("x", "output", "m"), _real("y", "output", "m"),
                 _real("u_c", "input", "m/s"), _real("v_c", "input", "m/s")]
        components[name] = Component(name, FMU_DIR / "USV.fmu", connectors={c.name: c for c in conns})
        # rings of 8 around the eddy centre, 20 km apart from 10 km out, heading along the ring (clockwise)
        angle, radius = 2 * math.pi * (i % PROBES) / PROBES, 10_000.0 + 20_000.0 * (i // PROBES)
        parameters.update({f"{name}.x0": radius * math.cos(angle), f"{name}.y0": radius * math.sin(angle),
                           f"{name}.psi0": angle - math.pi / 2})
        connections += [Connection(name, "x", eddy, f"probe[{p}].x"), Connection(name, "y", eddy, f"probe[{p}].y"),
                        Connection(eddy, f"probe[{p}].u", name, "u_c"), Connection(eddy, f"probe[{p}].v", name, "v_c")]
    return System(f"fleet-{n_usv}", components, connections, parameters, units=dict(UNITS))


def load_master(ssd: Path, *, native: bool) -> tuple[Master, list[Connection]]:
    """A master of the .ssd as the orchestrator reads it (parameters by component), and its connections."""
    system = read_ssd(ssd)
    params: dict[str, dict] = {name: {} for name in system.components}
    for qn, value in system.parameters.items():
        comp, var = split_name(qn)
        params[comp][var] = value
    specs = [ComponentSpec(name, c.source, params[name]) for name, c in system.components.items()]
    master = Master(specs, system.connections, step_size=STEP_S, stop_time=1e6, native=native)
    master.start()
    return master, system.connections


# ---- the contenders -------------------------------------------------------------------------------------


KINDS = ("master", "python_master", "c_floor")
# diagnostics: one kind of FMU's fmi2DoStep alone (the C floor over those instances, no exchange)
DO_STEP_ONLY = {"eddy_do_step": "eddy_", "usv_do_step": "usv_"}


class Stepper:
    """One contender on one system: `restart` (untimed) back to t = 0, `run` one episode (timed)."""

    def __init__(self, kind: str, ssd: Path, lib: ctypes.CDLL):
        self.kind = kind
        self.master, connections = load_master(ssd, native=kind == "master")
        self.floor = None
        if kind == "c_floor":
            self.floor = CFloor(self.master, connections, lib)
        elif kind in DO_STEP_ONLY:
            mine = [c for c in self.master.order if c.startswith(DO_STEP_ONLY[kind])]
            self.floor = CFloor(self.master, (), lib, components=mine)
        self.checked = kind in KINDS  # a doStep-only run has no links: another trajectory
        self.master.step(10)  # warm up, and the one-time reset check below, outside the timings
        self.master.reset()
        self.names = real_outputs(self.master)
        self.fmus = len(self.floor.order if self.floor is not None else self.master.order)

    def restart(self) -> None:
        if self.floor is not None:
            self.floor.restart()
        else:
            self.master.reset()

    def run(self, steps: int) -> None:
        go = self.floor.run if self.floor is not None else self.master.step
        for _ in range(steps // DECISION_STEPS):
            go(DECISION_STEPS)
        if steps % DECISION_STEPS:
            go(steps % DECISION_STEPS)

    def final(self) -> dict[str, float]:
        return self.master.get(self.names)

    def loop(self) -> str:
        native = self.master._native
        return "c_floor" if self.floor is not None else (type(native).__name__ if native else "python")

    def close(self) -> None:
        self.master.close()


def timed_episodes(s: Stepper, episodes: int, steps: int, reference: dict) -> tuple[float, bool]:
    """CPU seconds of `episodes` episodes of `steps` steps (each from t = 0), and whether all ended on
    `reference`."""
    total, same = 0.0, True
    gc.collect()  # once per timing: a full collection here takes ~0.1 s (every system's FMUs are loaded)
    for _ in range(episodes):
        s.restart()
        t0 = time.process_time()
        s.run(steps)
        total += time.process_time() - t0
        same = same and (not s.checked or same_values(s.final(), reference))
    return total, same


def measure(args: argparse.Namespace, folder: Path) -> dict:
    lib = load_library()
    steppers: dict[int, dict[str, Stepper]] = {}
    references: dict[int, dict] = {}
    episodes: dict[int, int] = {}
    for n in args.fleets:
        ssd = folder / f"fleet-{n}.ssd"
        write_ssd(fleet_system(n), ssd)
        steppers[n] = {k: Stepper(k, ssd, lib) for k in (*KINDS, *DO_STEP_ONLY)}
        ref = steppers[n]["python_master"]
        ref.restart()
        ref.run(args.episode_steps)
        references[n] = ref.final()
        episodes[n] = max(1, round(args.fmu_steps / (ref.fmus * args.episode_steps)))
    kinds = (*KINDS, *DO_STEP_ONLY)
    us: dict[int, dict[str, list[float]]] = {n: {k: [] for k in kinds} for n in args.fleets}
    same: dict[int, dict[str, bool]] = {n: dict.fromkeys(KINDS, True) for n in args.fleets}
    fleets = list(args.fleets)
    try:
        for r in range(args.rounds):
            for n in fleets[r % len(fleets):] + fleets[:r % len(fleets)]:
                for k in kinds[r % len(kinds):] + kinds[:r % len(kinds)]:
                    s = steppers[n][k]
                    # a doStep-only run covers fewer FMUs: as many more episodes as keep the work alike
                    reps = max(1, round(episodes[n] * steppers[n]["master"].fmus / s.fmus))
                    cpu, ok = timed_episodes(s, reps, args.episode_steps, references[n])
                    us[n][k].append(cpu / (reps * args.episode_steps * s.fmus) * 1e6)
                    if k in same[n]:
                        same[n][k] = same[n][k] and ok
        loops = {n: {k: s.loop() for k, s in by.items() if k in KINDS} for n, by in steppers.items()}
        fmus = {n: by["master"].fmus for n, by in steppers.items()}
    finally:
        for by in steppers.values():
            for s in by.values():
                s.close()
    return {"us": us, "same": same, "episodes": episodes, "loops": loops, "fmus": fmus}


def fleet_result(n: int, m: dict) -> dict:
    us, fmus = m["us"][n], m["fmus"][n]
    med = {k: statistics.median(v) for k, v in us.items()}
    do_step = {k.removesuffix("_do_step"): med.pop(k) for k in DO_STEP_ONLY}
    return {"usvs": n, "eddies": fmus - n, "fmus": fmus, "episodes_per_timing": m["episodes"][n],
            "us_per_fmu_step": med,
            "spread_us_per_fmu_step": {k: spread(v) for k, v in us.items()},
            "us_per_step": {k: v * fmus for k, v in med.items()},
            # what the FMU mix alone predicts: each kind's doStep cost, weighted by its count
            "do_step_us": do_step,
            "mix_predicted_us_per_fmu_step": (do_step["eddy"] * (fmus - n) + do_step["usv"] * n) / fmus,
            "master_over_c_floor": med["master"] / med["c_floor"],
            "python_master_over_c_floor": med["python_master"] / med["c_floor"],
            "overhead_us_per_fmu_step": {"master": med["master"] - med["c_floor"],
                                         "python_master": med["python_master"] - med["c_floor"]},
            "rounds_us_per_fmu_step": us, "same_trajectory": m["same"][n], "loops": m["loops"][n]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fleets", default=",".join(map(str, FLEETS)), help="USV counts (default 1,3,10,30,100)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5, at least 3)")
    p.add_argument("--fmu-steps", type=int, default=100_000,
                   help="FMU-steps per timing: each system runs as many episodes as give about this many "
                        "(default 100000)")
    p.add_argument("--episode-steps", type=int, default=EPISODE_STEPS, help=f"steps per episode ({EPISODE_STEPS})")
    p.add_argument("--cpu", type=int, default=None, help="the core to pin to (default: the last allowed one)")
    p.add_argument("--no-write", action="store_true", help="do not write bench/results/scaling.json")
    args = p.parse_args(argv)
    args.fleets = [int(x) for x in args.fleets.split(",")]
    if args.rounds < 3:
        p.error("--rounds must be at least 3")
    cpu = pin_to_one_core(args.cpu)
    folder = Path(tempfile.mkdtemp(prefix="seaair-bench-scaling-"))
    try:
        builds = build_ids()
        m = measure(args, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    fleets = {str(n): fleet_result(n, m) for n in args.fleets}
    ratios, mix = {}, {}
    if "3" in fleets and "100" in fleets:
        hi, lo = fleets["100"], fleets["3"]
        ratios = {k: hi["us_per_fmu_step"][k] / lo["us_per_fmu_step"][k] for k in KINDS}
        mix = {"mix_predicted": hi["mix_predicted_us_per_fmu_step"] / lo["mix_predicted_us_per_fmu_step"],
               "master_over_c_floor": hi["master_over_c_floor"] / lo["master_over_c_floor"],
               **{f"{k}_do_step": hi["do_step_us"][k] / lo["do_step_us"][k] for k in ("eddy", "usv")}}
    ratio = ratios.get("master")
    result = {
        "benchmark": "scaling",
        "system": "N USVs and ceil(N/8) eddies (8 probes each), one probe per USV: x, y -> probe, probe u, v -> "
                  "u_c, v_c; rendezvous-eddy's eddy; Jacobi, h = 1 s",
        "per_fmu_cost_ratio_100_over_3": ratio,
        "per_fmu_cost_ratio_100_over_3_by_contender": ratios,
        # the same ratio for what the FMUs alone cost, and for the master's cost over theirs (mix-free)
        "ratio_100_over_3_diagnostics": mix,
        "targets": {"per_fmu_cost_ratio_100_over_3_max": TARGET_RATIO,
                    "met": None if ratio is None else ratio <= TARGET_RATIO},
        "steps_per_call": DECISION_STEPS,
        "episode_steps": args.episode_steps,
        "rounds": args.rounds,
        "fleets": fleets,
        "timer": "time.process_time (process CPU time) of the stepping per co-simulation step / FMUs, median of "
                 "the rounds; rounds interleave the systems and the contenders, orders rotated each round",
        "pinned_cpu": cpu,
        # what ran (loaded at the start); a rebuild since then does not change it but loaded the machine
        "builds": builds,
        "rebuilt_during_run": build_ids() != builds,
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                    "numpy": np.__version__},
    }
    publish(result, None if args.no_write else RESULT)
    bad = [f"{n}: {k}" for n, f in fleets.items() for k, ok in f["same_trajectory"].items() if not ok]
    if bad:
        print(f"scaling: {', '.join(bad)} did not end on the Python master's values", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
