"""Co-simulation step cost: the master against ecos, the C floor and the raw ctypes floor; reset cost.

System: the rendezvous-paper scenario (eddy, usv_0..2, uav_0: 5 FMUs, 14 connections, Jacobi, h = 1 s).
In every round every contender runs the same steps from t = 0 and must end on the Python master's values,
bit for bit (checked each round, outside the timing: `same_trajectory`).

- master: the compiled master as the environments call it, `Master.step(n)` with n = one decision's steps
  (control_period / step_size = 300), on the compiled loop (orchestrator/native_loop.py,
  fmus/loop/seaair_loop.c). master_step: the same master, `Master.step()` once per step.
- python_master, python_master_step: the same two calls on the Python loop (native=False).
- ecos: ecos 0.7 (the C++ SSP engine, PyPI `ecospy`) running the archive `seaair export` writes of the
  scenario (orchestrator/ssp_export.py), `EcosSimulation.step(n)` per decision; a fresh simulation
  created and initialized each round outside the timing. The process is pinned to one core, so TBB runs
  ecos's parallel doStep loop in one thread (`threads` in the output).
- c_floor: the same FMI calls in a plain C loop (fmus/bench/c_floor.c via bench/c_floor.py): per step every
  fmi2DoStep, one fmi2GetReal per source component, the values copied, one fmi2SetReal per target
  component; no checks beyond the call statuses, no unit conversion; n steps per call.
- raw_floor: the five FMUs loaded with ctypes.CDLL from the extracted binaries and the same FMI calls in a
  plain Python loop (values go from output to input buffers by pointer, no copy); reset by FMU state.

Keys: master_over_ecos and master_over_c_floor (the compiled master's `step(n)`; the issue's targets are
<= 1.0 and <= 1.25), master_step_over_ecos and master_step_over_c_floor (its `step()`); `ratios` holds every
contender over ecos, the C floor and the raw floor: the ratio of the medians and the spread of the per-round
ratios. reset_ms_per_episode: median ms of Master.reset() per strategy (snapshot, reset, reinstantiate).

Timings are process CPU time (time.process_time) of the stepping alone, the process pinned to one core; the
contenders are timed in interleaved rounds (the order rotated each round) and the median of the rounds is
reported with min/max. About 30 s with the defaults. Prints JSON and writes bench/results/cosim_step.json.

    .venv/bin/python bench/cosim_step.py [--steps N] [--rounds R] [--cpu C] [--profile]

Needs `make fmus` (the FMUs, the compiled loop and the C floor) and ecospy (the bench and dev extras; its
native library needs Debian's libtbb12).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import abc  # noqa: E402
import argparse  # noqa: E402
import ctypes  # noqa: E402
import gc  # noqa: E402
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
from c_floor import CFloor, build_ids, load_library, real_outputs, same_values  # noqa: E402
from fmpy import fmi2  # noqa: E402
from publish import publish  # noqa: E402

from seaair.orchestrator.fmu import describe  # noqa: E402
from seaair.orchestrator.scenario import Scenario, load_scenario  # noqa: E402
from seaair.orchestrator.ssp_export import export_scenario  # noqa: E402

SCENARIO = "rendezvous-paper"
TARGET_OVER_ECOS = 1.0
TARGET_OVER_C_FLOOR = 1.25
RESULT = ROOT / "bench" / "results" / "cosim_step.json"


def spread(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def chunks(steps: int, n: int) -> list[int]:
    """`steps` as calls of n steps (one decision each), the rest in a last call."""
    return [n] * (steps // n) + ([steps % n] if steps % n else [])


def pin_to_one_core(cpu: int | None) -> int:
    """Run this process (and any thread a library starts later) on one core: the last allowed one by default."""
    cpu = sorted(os.sched_getaffinity(0))[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


class Contender(abc.ABC):
    """One way of stepping the system: `prepare` goes back to t = 0 (untimed), `run` takes the round's steps
    (timed), `final` reads every real output afterwards (untimed, compared with the reference)."""

    how = ""

    def __init__(self, steps: int, n: int):
        self.steps, self.n = steps, n
        self.times: list[float] = []
        self.same: list[bool] = []

    @abc.abstractmethod
    def prepare(self) -> None:
        ...

    @abc.abstractmethod
    def run(self) -> None:
        ...

    @abc.abstractmethod
    def final(self) -> dict[str, float]:
        ...

    @abc.abstractmethod
    def close(self) -> None:
        ...

    def round(self, reference: dict[str, float]) -> None:
        self.prepare()
        gc.collect()
        t0 = time.process_time()
        self.run()
        self.times.append(time.process_time() - t0)
        self.same.append(same_values(self.final(), reference))

    def us_per_step(self) -> list[float]:
        return [t / self.steps * 1e6 for t in self.times]


# ---- the master -----------------------------------------------------------------------------------------


class MasterContender(Contender):
    """`Master.step(n)` per decision, or `Master.step()` once per step, on the compiled or the Python loop."""

    def __init__(self, scenario: Scenario, steps: int, n: int, *, native: bool, per_call: bool):
        super().__init__(steps, n)
        self.per_call = per_call
        self.master = scenario.master(native=native)
        self.master.start()
        self.master.step(200)  # warm up
        self.master.reset()  # the one-time reset check, outside the timings
        self.names = real_outputs(self.master)
        call = "Master.step() once per step" if per_call else f"Master.step({n}) per decision"
        self.how = f"{call}, {'compiled' if native else 'Python'} loop"

    def prepare(self) -> None:
        self.master.reset()

    def run(self) -> None:
        step = self.master.step
        if self.per_call:
            for _ in range(self.steps):
                step()
        else:
            for k in chunks(self.steps, self.n):
                step(k)

    def final(self) -> dict[str, float]:
        return self.master.get(self.names)

    def loop(self) -> str:
        native = self.master._native
        return type(native).__name__ if native else "python"

    def close(self) -> None:
        self.master.close()


# ---- ecos -----------------------------------------------------------------------------------------------


def import_ecospy():
    try:
        import ecospy
    except ImportError as exc:
        sys.exit(f"cosim_step: ecospy is not installed ({exc}): pip install -c constraints.txt -e '.[bench]'")
    except OSError as exc:  # libecosc.so needs Debian's libtbb12
        sys.exit(f"cosim_step: ecospy cannot load its native library ({exc}): apt-get install libtbb12")
    ecospy.EcosLib.set_log_level("warn")
    return ecospy


class EcosContender(Contender):
    """ecos running the scenario's exported SSP archive."""

    def __init__(self, scenario: Scenario, steps: int, n: int, folder: Path):
        super().__init__(steps, n)
        self.ecospy = import_ecospy()
        self.version = str(self.ecospy.EcosLib.version())
        export = export_scenario(scenario, folder / f"{scenario.name}.ssp")
        self.archive, self.parameter_set, self.h = str(export.path), export.parameter_set, scenario.step_size
        self.sim = None
        # ecos names a variable instance::variable
        self.ids = {f"{c.name}.{v.name}": f"{c.name}::{v.name}" for c in scenario.components
                    for v in describe(c.path).outputs() if v.kind == "real"}
        self.how = f"ecos {self.version} (ecospy), EcosSimulation.step({n}) per decision, one core"

    def prepare(self) -> None:
        # A fresh simulation each round: after EcosSimulation.reset() ecos stepped ~30 % slower here
        # (22.5 against 17.3 us/step), which would not be ecos at its best.
        self.close()
        self.sim = self.ecospy.EcosSimulation(ssp_path=self.archive, step_size=self.h)
        if not self.sim.init(parameter_set=self.parameter_set):
            raise RuntimeError("ecos could not initialize the exported archive")

    def run(self) -> None:
        step = self.sim.step
        for k in chunks(self.steps, self.n):
            step(k)

    def final(self) -> dict[str, float]:
        return {q: self.sim.get_real(i) for q, i in self.ids.items()}

    def close(self) -> None:
        if self.sim is not None:
            self.sim.terminate()
            self.sim.free()
            self.sim = None


# ---- the C floor ----------------------------------------------------------------------------------------


class CFloorContender(Contender):
    """bench/c_floor.py's C loop over the FMUs of a master that only initializes and resets them."""

    def __init__(self, scenario: Scenario, steps: int, n: int, lib: ctypes.CDLL):
        super().__init__(steps, n)
        self.master = scenario.master(native=False)
        self.master.start()
        self.floor = CFloor(self.master, scenario.connections, lib)
        self.names = real_outputs(self.master)
        self.how = f"fmus/bench/c_floor.c, {n} steps per call"

    def prepare(self) -> None:
        self.floor.restart()

    def run(self) -> None:
        for k in chunks(self.steps, self.n):
            self.floor.run(k)

    def final(self) -> dict[str, float]:
        return self.master.get(self.names)

    def close(self) -> None:
        self.master.close()


# ---- the raw ctypes floor -------------------------------------------------------------------------------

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
            lib.fmi2GetFMUstate.argtypes = lib.fmi2FreeFMUstate.argtypes = [ctypes.c_void_p,
                                                                            ctypes.POINTER(ctypes.c_void_p)]
            lib.fmi2SetFMUstate.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self.lib = lib
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        resources = (folder / "resources").as_uri().encode()
        self.c = lib.fmi2Instantiate(name.encode(), 1, md.guid.encode(), resources, callbacks, 0, 0)
        if not self.c:
            raise RuntimeError(f"fmi2Instantiate failed for {name}")
        self.state = ctypes.c_void_p()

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

    def snapshot(self) -> None:
        self.ok(self.lib.fmi2GetFMUstate(self.c, ctypes.byref(self.state)), "fmi2GetFMUstate")

    def restore(self) -> None:
        self.ok(self.lib.fmi2SetFMUstate(self.c, self.state), "fmi2SetFMUstate")

    def free(self) -> None:
        if self.state:
            self.lib.fmi2FreeFMUstate(self.c, ctypes.byref(self.state))
        self.lib.fmi2FreeInstance(self.c)


class RawFloor(Contender):
    """The scenario's FMUs through ctypes only, stepped by a plain Python loop of the FMI calls."""

    how = "ctypes.CDLL of the extracted binaries, the FMI calls in a Python loop"

    def __init__(self, scenario: Scenario, steps: int, n: int):
        super().__init__(steps, n)
        self.scenario, self.h = scenario, scenario.step_size
        self.tmp = Path(tempfile.mkdtemp(prefix="seaair-bench-raw-"))
        callbacks = self.callbacks = fmi2.fmi2CallbackFunctions()
        callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(_noop_logger)
        callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmus: dict[str, RawFmu] = {}
        folders: dict[str, Path] = {}
        for spec in scenario.components:
            key = spec.path.name
            if key not in folders:
                folders[key] = self.tmp / spec.path.stem
                fmpy.extract(str(spec.path), str(folders[key]))
            self.fmus[spec.name] = RawFmu(spec.path, spec.name, folders[key], ctypes.byref(callbacks))
        self.reads, self.writes = self._tables()
        self._initialize()
        for f in self.fmus.values():
            f.snapshot()
        self.steppers = [(f.lib.fmi2DoStep, f.c) for f in self.fmus.values()]
        self.fmi_calls_per_step = len(self.steppers) + len(self.reads) + len(self.writes)
        self.tick = 0

    def _tables(self) -> tuple[list, list]:
        """The connections, laid out so that every value goes from output to input by pointer: the eddy's
        probe inputs are one buffer that the vehicles' GetReal fill, and each USV's (u_c, v_c) is a slice of
        the buffer that the eddy's GetReal fills. (fn, component, vrs, n, pointer) per call."""
        conns, fmus = self.scenario.connections, self.fmus
        assert all(c.factor == 1.0 and c.offset == 0.0 for c in conns)
        to_eddy = [c for c in conns if c.end_element == "eddy"]
        from_eddy = [c for c in conns if c.start_element == "eddy"]
        assert len(to_eddy) + len(from_eddy) == len(conns)
        eddy = fmus["eddy"]
        eddy_in_vrs = eddy.vrs([c.end_connector for c in to_eddy])
        eddy_in = self.eddy_in = (ctypes.c_double * len(to_eddy))()
        reads = []  # one GetReal per source component, as the master groups them
        for src in dict.fromkeys(c.start_element for c in to_eddy):
            idx = [i for i, c in enumerate(to_eddy) if c.start_element == src]
            assert idx == list(range(idx[0], idx[0] + len(idx)))  # contiguous in the eddy's buffer
            f = fmus[src]
            reads.append((f.lib.fmi2GetReal, f.c, f.vrs([to_eddy[i].start_connector for i in idx]), len(idx),
                          ctypes.cast(ctypes.byref(eddy_in, 8 * idx[0]), _c_double_p)))
        eddy_out_names = list(dict.fromkeys(c.start_connector for c in from_eddy))
        eddy_out = self.eddy_out = (ctypes.c_double * len(eddy_out_names))()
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
        return reads, writes

    def exchange(self) -> None:
        for fn, c, vrs, n, ptr in self.reads:
            if fn(c, vrs, n, ptr) > 1:
                raise RuntimeError("fmi2GetReal failed")
        for fn, c, vrs, n, ptr in self.writes:
            if fn(c, vrs, n, ptr) > 1:
                raise RuntimeError("fmi2SetReal failed")

    def _initialize(self) -> None:
        """As the master does it: parameters, setup, two exchanges in initialization mode, one after."""
        for spec in self.scenario.components:
            f = self.fmus[spec.name]
            f.set_parameters(spec.parameters)
            f.ok(f.lib.fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 1, self.scenario.duration), "fmi2SetupExperiment")
            f.ok(f.lib.fmi2EnterInitializationMode(f.c), "fmi2EnterInitializationMode")
        self.exchange()
        self.exchange()
        for f in self.fmus.values():
            f.ok(f.lib.fmi2ExitInitializationMode(f.c), "fmi2ExitInitializationMode")
        self.exchange()

    def prepare(self) -> None:
        for f in self.fmus.values():
            f.restore()
        self.exchange()  # as Master.reset after a snapshot restore
        self.tick = 0

    def run(self) -> None:
        h, k = self.h, self.tick
        reads, writes, steppers = self.reads, self.writes, self.steppers
        for _ in range(self.steps):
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
        self.tick = k

    def final(self) -> dict[str, float]:
        out = {}
        for spec in self.scenario.components:
            f = self.fmus[spec.name]
            names = [v.name for v in describe(spec.path).outputs() if v.kind == "real"]
            buf = (ctypes.c_double * len(names))()
            f.ok(f.lib.fmi2GetReal(f.c, f.vrs(names), len(names), buf), "fmi2GetReal")
            out.update({f"{spec.name}.{n}": x for n, x in zip(names, buf)})
        return out

    def close(self) -> None:
        for f in self.fmus.values():
            f.free()
        shutil.rmtree(self.tmp, ignore_errors=True)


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


# ---- the run --------------------------------------------------------------------------------------------


def summary(c: Contender) -> dict:
    us = c.us_per_step()
    med = statistics.median(us)
    return {"how": c.how, "us_per_step": med, "steps_per_s": 1e6 / med, "spread_us_per_step": spread(us),
            "rounds_us_per_step": us, "same_trajectory": all(c.same)}


def ratio(a: Contender, b: Contender) -> dict:
    """a over b: the ratio of the medians, and the spread of the per-round ratios (interleaved rounds)."""
    ua, ub = a.us_per_step(), b.us_per_step()
    return {"of_medians": statistics.median(ua) / statistics.median(ub),
            "per_round": spread([x / y for x, y in zip(ua, ub)])}


def contenders_for(scenario: Scenario, steps: int, n: int, folder: Path) -> dict[str, Contender]:
    lib = load_library()
    return {
        "master": MasterContender(scenario, steps, n, native=True, per_call=False),
        "master_step": MasterContender(scenario, steps, n, native=True, per_call=True),
        "python_master": MasterContender(scenario, steps, n, native=False, per_call=False),
        "python_master_step": MasterContender(scenario, steps, n, native=False, per_call=True),
        "ecos": EcosContender(scenario, steps, n, folder),
        "c_floor": CFloorContender(scenario, steps, n, lib),
        "raw_floor": RawFloor(scenario, steps, n),
    }


def profile(steps: int) -> None:
    import cProfile
    import pstats

    master = load_scenario(SCENARIO).master(native=False)
    master.start()
    prof = cProfile.Profile()
    prof.runcall(lambda: [master.step() for _ in range(steps)])
    master.close()
    pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(15)


def measure(args: argparse.Namespace) -> dict:
    scenario = load_scenario(SCENARIO)
    n = int(round(scenario.mission["control_period"] / scenario.step_size))
    folder = Path(tempfile.mkdtemp(prefix="seaair-bench-cosim-"))
    contenders = contenders_for(scenario, args.steps, n, folder)
    try:
        ref = contenders["python_master"]  # the reference trajectory: the Python master's
        ref.prepare()
        ref.run()
        reference = ref.final()
        names = list(contenders)
        for r in range(args.rounds):
            for name in names[r % len(names):] + names[:r % len(names)]:
                contenders[name].round(reference)
        threads = len(os.listdir("/proc/self/task"))
        loops = {k: c.loop() for k, c in contenders.items() if isinstance(c, MasterContender)}
        ecos_version = contenders["ecos"].version
        calls = contenders["raw_floor"].fmi_calls_per_step
        results = {k: summary(c) for k, c in contenders.items()}
        ratios = {k: {f"over_{b}": ratio(c, contenders[b]) for b in ("ecos", "c_floor", "raw_floor") if b != k}
                  for k, c in contenders.items()}
    finally:
        for c in contenders.values():
            c.close()
        shutil.rmtree(folder, ignore_errors=True)
    return {"scenario": scenario, "n": n, "contenders": results, "ratios": ratios, "threads": threads,
            "loops": loops, "ecos": ecos_version, "fmi_calls_per_step": calls}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=9000, help="steps per contender per round (default 9000)")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7, at least 3)")
    p.add_argument("--reset-repeats", type=int, default=15, help="resets timed per strategy (default 15)")
    p.add_argument("--cpu", type=int, default=None, help="the core to pin to (default: the last allowed one)")
    p.add_argument("--profile", action="store_true", help="print a cProfile of the Python Master.step to stderr")
    p.add_argument("--no-write", action="store_true", help="do not write bench/results/cosim_step.json")
    args = p.parse_args(argv)
    if args.rounds < 3:
        p.error("--rounds must be at least 3")
    cpu = pin_to_one_core(args.cpu)
    if args.profile:
        profile(args.steps)

    builds = build_ids()
    m = measure(args)
    scenario, ratios, res = m["scenario"], m["ratios"], m["contenders"]
    over = {k: ratios[a][f"over_{b}"]["of_medians"] for k, a, b in (
        ("master_over_ecos", "master", "ecos"), ("master_over_c_floor", "master", "c_floor"),
        ("master_step_over_ecos", "master_step", "ecos"), ("master_step_over_c_floor", "master_step", "c_floor"))}
    result = {
        "benchmark": "cosim_step",
        "system": f"{SCENARIO}: {len(scenario.components)} FMUs ({', '.join(c.name for c in scenario.components)}), "
                  f"{len(scenario.connections)} connections",
        "algorithm": scenario.algorithm,
        "step_size_s": scenario.step_size,
        "steps_per_round": args.steps,
        "steps_per_call": m["n"],
        "rounds": args.rounds,
        **over,
        "targets": {"master_over_ecos_max": TARGET_OVER_ECOS, "master_over_c_floor_max": TARGET_OVER_C_FLOOR,
                    "master_over_ecos_met": over["master_over_ecos"] <= TARGET_OVER_ECOS,
                    "master_over_c_floor_met": over["master_over_c_floor"] <= TARGET_OVER_C_FLOOR},
        "same_trajectory": {k: v["same_trajectory"] for k, v in res.items()},
        "master_loops": m["loops"],
        "contenders": res,
        "ratios": ratios,
        "raw_floor_fmi_calls_per_step": m["fmi_calls_per_step"],
        "reset_ms_per_episode": {k: v["median_ms"] for k, v in bench_reset(args.reset_repeats).items()},
        "timer": "time.process_time (process CPU time) of the stepping, median of the rounds; rounds interleave "
                 "the contenders, the order rotated each round",
        "pinned_cpu": cpu,
        "threads": m["threads"],
        # what ran (loaded at the start); a rebuild since then does not change it but loaded the machine
        "builds": builds,
        "rebuilt_during_run": build_ids() != builds,
        "machine": {"python": platform.python_version(), "implementation": platform.python_implementation(),
                    "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "fmpy": fmpy.__version__, "numpy": np.__version__, "ecos": m["ecos"]},
    }
    publish(result, None if args.no_write else RESULT)
    bad = [k for k, same in result["same_trajectory"].items() if not same]
    if bad:
        print(f"cosim_step: {', '.join(bad)} did not end on the Python master's values", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
