"""Co-simulation step cost: the master against the raw floor, and the reset cost per episode.

System: the rendezvous-paper scenario (eddy, usv_0..2, uav_0: 5 FMUs, 14 connections, Jacobi, h = 1 s).

- master: `Master.step()` called once per step, as an environment does between decisions, and
  `Master.step(n)` in one call.
- raw floor: the same five FMUs loaded with ctypes.CDLL from the extracted binaries, instantiated with
  fmi2Instantiate, and per step the same FMI calls the master makes (5 fmi2DoStep, one fmi2GetReal per
  source component, one fmi2SetReal per target component, value references in prepared c_uint arrays),
  in a plain Python loop with no master logic (values go from output to input buffers by pointer, no
  copy). Its trajectory is checked to be the master's, so both do the same work.
- native master: the same, with the compiled loop (orchestrator/native_loop.py, fmus/loop/seaair_loop.c);
  its final values are checked to be the Python master's bit for bit.
- ratio: master time per step / raw time per step; native_over_python: native / Python master time per step.
- reset: median ms of Master.reset() per episode for each strategy (snapshot, reset, reinstantiate),
  after the one-time check of the strategy against a fresh instance.

Timings are process CPU time (time.process_time); the contenders are timed in interleaved rounds (raw,
Python master, native master) and the median is reported with min/max (spread_us_per_step); everything
runs in this one thread.
Prints JSON and writes it to bench/results/cosim_step.json.

    .venv/bin/python bench/cosim_step.py [--steps N] [--repeats R] [--profile]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import ctypes  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import fmpy  # noqa: E402
import numpy as np  # noqa: E402
from fmpy import fmi2  # noqa: E402

from seaair.orchestrator.fmu import describe  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

SCENARIO = "rendezvous-paper"
TARGET_RATIO = 1.5
TARGET_STEPS_PER_S = 15_000
RESULT = ROOT / "bench" / "results" / "cosim_step.json"


def timed(fn, repeats: int) -> list[float]:
    """Process CPU time (time.process_time) of each of `repeats` calls: what the loop costs this process,
    not what other processes on the machine take from it."""
    out = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.process_time()
        fn()
        out.append(time.process_time() - t0)
    return out


def spread(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


# ---- the master -----------------------------------------------------------------------------------------


class MasterContender:
    """`Master.step()` once per step and `Master.step(n)` in one call, with the Python or the compiled loop."""

    def __init__(self, steps: int, native: bool):
        self.steps, self.native = steps, native
        self.scenario = load_scenario(SCENARIO)
        self.master = self.scenario.master(native=native)
        self.master.start()
        self.master.step(200)  # warm up
        self.master.reset()  # the one-time reset check, outside the timings
        self.per_call: list[float] = []
        self.per_batch: list[float] = []

    def round(self) -> None:
        master, steps = self.master, self.steps

        def one_at_a_time():
            step = master.step
            for _ in range(steps):
                step()

        master.reset()
        self.per_call += timed(one_at_a_time, 1)
        master.reset()
        self.per_batch += timed(lambda: master.step(steps), 1)

    def finish(self) -> dict:
        master, steps = self.master, self.steps
        master.reset()
        master.step(steps)
        final = master.get(_watched(self.scenario))
        used = type(master._native).__name__ if master._native else "python"
        master.close()
        call_s = statistics.median(self.per_call) / steps
        batch_s = statistics.median(self.per_batch) / steps
        return {
            "loop": used,
            "step_per_call": {"us_per_step": call_s * 1e6, "steps_per_s": 1.0 / call_s,
                              "repeats_us_per_step": [t / steps * 1e6 for t in self.per_call]},
            "step_n_in_one_call": {"us_per_step": batch_s * 1e6, "steps_per_s": 1.0 / batch_s,
                                   "repeats_us_per_step": [t / steps * 1e6 for t in self.per_batch]},
            "final": final,
        }


def _watched(scenario) -> list[str]:
    return [f"{c.name}.{v.name}" for c in scenario.components for v in describe(c.path).outputs()
            if v.kind == "real"]


# ---- the raw floor --------------------------------------------------------------------------------------

_c_uint_p = ctypes.POINTER(ctypes.c_uint)
_c_double_p = ctypes.POINTER(ctypes.c_double)


def _noop_logger(env, name, status, category, message):  # errors are checked by status below
    pass


class RawFmu:
    """One instance of an FMU's binary, through ctypes only."""

    _libs: dict[str, ctypes.CDLL] = {}

    def __init__(self, path: Path, name: str, folder: Path, callbacks):
        md = fmpy.read_model_description(str(path))
        ident = md.coSimulation.modelIdentifier
        so = folder / "binaries" / "linux64" / f"{ident}.so"
        lib = self._libs.get(str(so))
        if lib is None:
            lib = self._libs[str(so)] = ctypes.CDLL(str(so))
            lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                            ctypes.POINTER(fmi2.fmi2CallbackFunctions), ctypes.c_int, ctypes.c_int]
            lib.fmi2Instantiate.restype = ctypes.c_void_p
            for f in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2FreeInstance"):
                getattr(lib, f).argtypes = [ctypes.c_void_p]
            lib.fmi2FreeInstance.restype = None
            lib.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                                ctypes.c_int, ctypes.c_double]
            lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
            lib.fmi2GetReal.argtypes = lib.fmi2SetReal.argtypes = [ctypes.c_void_p, _c_uint_p, ctypes.c_size_t,
                                                                   _c_double_p]
            lib.fmi2SetInteger.argtypes = [ctypes.c_void_p, _c_uint_p, ctypes.c_size_t,
                                           ctypes.POINTER(ctypes.c_int)]
        self.lib = lib
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        resources = (folder / "resources").as_uri().encode()
        self.c = lib.fmi2Instantiate(name.encode(), 1, md.guid.encode(), resources, callbacks, 0, 0)
        if not self.c:
            raise RuntimeError(f"fmi2Instantiate failed for {name}")

    def ok(self, status: int, call: str) -> None:
        if status > 1:
            raise RuntimeError(f"{call} returned {status}")

    def set_parameters(self, values: dict) -> None:
        for name, value in values.items():
            vr = (ctypes.c_uint * 1)(self.vr[name])
            if self.types[name] == "Real":
                self.ok(self.lib.fmi2SetReal(self.c, vr, 1, (ctypes.c_double * 1)(value)), "fmi2SetReal")
            else:
                self.ok(self.lib.fmi2SetInteger(self.c, vr, 1, (ctypes.c_int * 1)(int(value))), "fmi2SetInteger")

    def vrs(self, names: list[str]):
        return (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])


def bench_raw(steps: int, repeats: int, between=lambda: None) -> dict:
    scenario = load_scenario(SCENARIO)
    h = scenario.step_size
    tmp = Path(tempfile.mkdtemp(prefix="seaair-bench-raw-"))
    callbacks = fmi2.fmi2CallbackFunctions()
    callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(_noop_logger)
    callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
    fmus: dict[str, RawFmu] = {}
    try:
        folders = {}
        for spec in scenario.components:
            key = spec.path.name
            if key not in folders:
                folders[key] = tmp / spec.path.stem
                fmpy.extract(str(spec.path), str(folders[key]))
            fmus[spec.name] = RawFmu(spec.path, spec.name, folders[key], ctypes.byref(callbacks))

        # The connections, laid out so that every value goes from output to input by pointer: the eddy's
        # probe inputs are one buffer that the vehicles' GetReal fill, and each USV's (u_c, v_c) is a slice
        # of the buffer that the eddy's GetReal fills.
        conns = scenario.connections
        assert all(c.factor == 1.0 and c.offset == 0.0 for c in conns)
        to_eddy = [c for c in conns if c.end_element == "eddy"]
        from_eddy = [c for c in conns if c.start_element == "eddy"]
        assert len(to_eddy) + len(from_eddy) == len(conns)
        eddy = fmus["eddy"]
        eddy_in_names = [c.end_connector for c in to_eddy]
        eddy_in_vrs, eddy_in = eddy.vrs(eddy_in_names), (ctypes.c_double * len(to_eddy))()
        reads = []  # (fn, component, vrs, n, pointer) per source component, as the master groups them
        for src in dict.fromkeys(c.start_element for c in to_eddy):
            idx = [i for i, c in enumerate(to_eddy) if c.start_element == src]
            assert idx == list(range(idx[0], idx[0] + len(idx)))  # contiguous in the eddy's buffer
            f = fmus[src]
            reads.append((f.lib.fmi2GetReal, f.c, f.vrs([to_eddy[i].start_connector for i in idx]), len(idx),
                          ctypes.cast(ctypes.byref(eddy_in, 8 * idx[0]), _c_double_p)))
        eddy_out_names = list(dict.fromkeys(c.start_connector for c in from_eddy))
        eddy_out = (ctypes.c_double * len(eddy_out_names))()
        reads.insert(0, (eddy.lib.fmi2GetReal, eddy.c, eddy.vrs(eddy_out_names), len(eddy_out_names),
                         ctypes.cast(eddy_out, _c_double_p)))
        writes = [(eddy.lib.fmi2SetReal, eddy.c, eddy_in_vrs, len(to_eddy), ctypes.cast(eddy_in, _c_double_p))]
        for dst in dict.fromkeys(c.end_element for c in from_eddy):
            mine = [c for c in from_eddy if c.end_element == dst]
            idx = [eddy_out_names.index(c.start_connector) for c in mine]
            assert idx == list(range(idx[0], idx[0] + len(idx)))
            f = fmus[dst]
            writes.append((f.lib.fmi2SetReal, f.c, f.vrs([c.end_connector for c in mine]), len(mine),
                           ctypes.cast(ctypes.byref(eddy_out, 8 * idx[0]), _c_double_p)))

        def exchange():
            for fn, c, vrs, n, ptr in reads:
                if fn(c, vrs, n, ptr) > 1:
                    raise RuntimeError("fmi2GetReal failed")
            for fn, c, vrs, n, ptr in writes:
                if fn(c, vrs, n, ptr) > 1:
                    raise RuntimeError("fmi2SetReal failed")

        # initialization as the master does it
        for spec in scenario.components:
            f = fmus[spec.name]
            f.set_parameters(spec.parameters)
            f.ok(f.lib.fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 1, scenario.duration), "fmi2SetupExperiment")
            f.ok(f.lib.fmi2EnterInitializationMode(f.c), "fmi2EnterInitializationMode")
        exchange()
        exchange()
        for f in fmus.values():
            f.ok(f.lib.fmi2ExitInitializationMode(f.c), "fmi2ExitInitializationMode")
        exchange()

        steppers = [(f.lib.fmi2DoStep, f.c) for f in fmus.values()]
        tick = [0]

        def run(n: int):
            k = tick[0]
            for _ in range(n):
                t = k * h
                for do_step, c in steppers:
                    if do_step(c, t, h, 1) > 1:
                        raise RuntimeError(f"fmi2DoStep failed at t = {t}")
                k += 1
                for fn, c, vrs, n_, ptr in reads:
                    if fn(c, vrs, n_, ptr) > 1:
                        raise RuntimeError("fmi2GetReal failed")
                for fn, c, vrs, n_, ptr in writes:
                    if fn(c, vrs, n_, ptr) > 1:
                        raise RuntimeError("fmi2SetReal failed")
            tick[0] = k

        # the same trajectory as the master: check after `steps` steps, then time further steps
        run(steps)
        final = {}
        for spec in scenario.components:
            f = fmus[spec.name]
            names = [v.name for v in describe(spec.path).outputs() if v.kind == "real"]
            buf = (ctypes.c_double * len(names))()
            f.ok(f.lib.fmi2GetReal(f.c, f.vrs(names), len(names), buf), "fmi2GetReal")
            final.update({f"{spec.name}.{n}": x for n, x in zip(names, buf)})
        times = []
        for _ in range(repeats):  # rounds: `between` times the other contenders in between
            times += timed(lambda: run(steps), 1)
            between()
    finally:
        for f in fmus.values():
            f.lib.fmi2FreeInstance(f.c)
        shutil.rmtree(tmp, ignore_errors=True)
    per = statistics.median(times) / steps
    return {"us_per_step": per * 1e6, "steps_per_s": 1.0 / per,
            "repeats_us_per_step": [t / steps * 1e6 for t in times], "final": final,
            "fmi_calls_per_step": len(steppers) + len(reads) + len(writes)}


# ---- reset ----------------------------------------------------------------------------------------------


def bench_reset(repeats: int, episode_steps: int = 100) -> dict:
    out = {}
    for strategy in ("snapshot", "reset", "reinstantiate"):
        master = load_scenario(SCENARIO).master(reset_strategy=strategy)
        master.start()
        master.step(episode_steps)
        master.reset()  # the one-time check against a fresh instance
        assert {c.strategy for c in master.components.values()} == {strategy}
        times = []
        for _ in range(repeats):
            master.step(episode_steps)
            gc.collect()
            t0 = time.perf_counter()
            master.reset()
            times.append(time.perf_counter() - t0)
        master.close()
        out[strategy] = {"median_ms": statistics.median(times) * 1e3, "repeats_ms": [t * 1e3 for t in times]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=5000, help="steps per timed repeat (default 5000)")
    p.add_argument("--repeats", type=int, default=7, help="timed repeats (default 7)")
    p.add_argument("--reset-repeats", type=int, default=15, help="resets timed per strategy (default 15)")
    p.add_argument("--profile", action="store_true", help="print a cProfile of Master.step to stderr")
    p.add_argument("--no-write", action="store_true", help="do not write bench/results/cosim_step.json")
    args = p.parse_args(argv)

    if args.profile:
        import cProfile
        import pstats

        master = load_scenario(SCENARIO).master()
        master.start()
        prof = cProfile.Profile()
        prof.runcall(lambda: [master.step() for _ in range(args.steps)])
        master.close()
        pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(15)

    scenario = load_scenario(SCENARIO)
    # Interleaved rounds: each round times the raw floor, then the Python master, then the native master.
    contenders = {"python": MasterContender(args.steps, native=False),
                  "native": MasterContender(args.steps, native=True)}

    def between():
        for c in contenders.values():
            c.round()

    raw = bench_raw(args.steps, args.repeats, between)
    master, native = contenders["python"].finish(), contenders["native"].finish()
    same = all(np.float64(master["final"][k]) == np.float64(raw["final"][k]) for k in raw["final"])
    same_native = all(np.float64(master["final"][k]).tobytes() == np.float64(native["final"][k]).tobytes()
                      for k in master["final"])
    per_call = master["step_per_call"]
    ratio = per_call["us_per_step"] / raw["us_per_step"]
    nat_call, nat_batch = native["step_per_call"], native["step_n_in_one_call"]
    result = {
        "benchmark": "cosim_step",
        "system": f"{SCENARIO}: {len(scenario.components)} FMUs ({', '.join(c.name for c in scenario.components)}), "
                  f"{len(scenario.connections)} connections",
        "algorithm": scenario.algorithm,
        "step_size_s": scenario.step_size,
        "steps_per_repeat": args.steps,
        "repeats": args.repeats,
        "master": {k: per_call[k] for k in ("steps_per_s", "us_per_step")},
        "master_step_n": {k: master["step_n_in_one_call"][k] for k in ("steps_per_s", "us_per_step")},
        "raw_floor": {k: raw[k] for k in ("steps_per_s", "us_per_step", "fmi_calls_per_step")},
        "ratio": ratio,
        "ratio_step_n": master["step_n_in_one_call"]["us_per_step"] / raw["us_per_step"],
        "same_trajectory_as_raw": bool(same),
        "native_master": {"loop": native["loop"], **{k: nat_call[k] for k in ("steps_per_s", "us_per_step")}},
        "native_master_step_n": {k: nat_batch[k] for k in ("steps_per_s", "us_per_step")},
        # time per step, native master over Python master (below 1: the native loop is faster)
        "native_over_python": nat_call["us_per_step"] / per_call["us_per_step"],
        "native_over_python_step_n": nat_batch["us_per_step"] / master["step_n_in_one_call"]["us_per_step"],
        "native_over_raw_floor": nat_call["us_per_step"] / raw["us_per_step"],
        "native_step_n_over_raw_floor": nat_batch["us_per_step"] / raw["us_per_step"],
        "native_bit_identical_to_python": bool(same_native),
        "spread_us_per_step": {
            "master": spread(per_call["repeats_us_per_step"]),
            "master_step_n": spread(master["step_n_in_one_call"]["repeats_us_per_step"]),
            "native_master": spread(nat_call["repeats_us_per_step"]),
            "native_master_step_n": spread(nat_batch["repeats_us_per_step"]),
            "raw_floor": spread(raw["repeats_us_per_step"])},
        "timer": "time.process_time (process CPU time), median of the rounds; rounds interleave the contenders",
        "reset_ms_per_episode": {k: v["median_ms"] for k, v in bench_reset(args.reset_repeats).items()},
        "targets": {"ratio_max": TARGET_RATIO, "steps_per_s_min": TARGET_STEPS_PER_S,
                    "ratio_met": ratio <= TARGET_RATIO,
                    "steps_per_s_met": per_call["steps_per_s"] >= TARGET_STEPS_PER_S},
        "repeats_us_per_step": {"master": per_call["repeats_us_per_step"],
                                "master_step_n": master["step_n_in_one_call"]["repeats_us_per_step"],
                                "native_master": nat_call["repeats_us_per_step"],
                                "native_master_step_n": nat_batch["repeats_us_per_step"],
                                "raw_floor": raw["repeats_us_per_step"]},
        "machine": {"python": platform.python_version(), "implementation": platform.python_implementation(),
                    "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "fmpy": fmpy.__version__, "numpy": np.__version__},
    }
    text = json.dumps(result, indent=2)
    print(text)
    if not args.no_write:
        RESULT.parent.mkdir(parents=True, exist_ok=True)
        RESULT.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
