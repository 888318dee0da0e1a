"""The compiled stepping loop (orchestrator/native_loop.py, fmus/loop/seaair_loop.c) against the Python loop of
Master.step: the same values bit for bit on every shipped system and on feedback loops (Jacobi and
Gauss-Seidel, decimation, unit conversion, SSP factor and offset), the same errors and terminations at the same
tick, the crash marker, and the fallback to the Python loop for what the C loop cannot run (FMI 3.0)."""
from __future__ import annotations

import mmap

import numpy as np
import pytest
from conftest import built_fmu

from seaair.orchestrator import native_loop
from seaair.orchestrator.fmu import FmuError, describe
from seaair.orchestrator.master import ComponentSpec, Master, MasterError
from seaair.orchestrator.sampling import Differs, Sampler, Within
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.ssp import Connection

pytestmark = pytest.mark.skipif(native_loop.library() is None,
                                reason=f"{native_loop.library_path()} is not built (make fmus)")

SCENARIOS = ("isotherm-paper", "rendezvous-paper", "isotherm-eddy", "rendezvous-eddy")
EDDY_PARAMS = {"profile": 2, "x0": 0.0, "y0": 0.0, "a": 120.0, "b": 90.0, "v_max": 0.8, "dT": 2.0,
               "noise_std": 0.3, "seed": 3}
USV_PARAMS = {"x0": 60.0, "y0": -30.0, "psi0": 1.2, "U0": 1.5}
LOOP = [("usv", "x", "eddy", "probe[1].x"), ("usv", "y", "eddy", "probe[1].y"),
        ("eddy", "probe[1].u", "usv", "u_c"), ("eddy", "probe[1].v", "usv", "v_c")]
PARTNER_PARAMS = {"east0": 0.06, "north0": -0.03, "heading0": 0.5, "speed0": 1.5}
# the partner's position is in km, the eddy's probe in m (unit conversion); its speed setpoint takes the
# eddy's current through an SSP factor and offset (the heading one with suppress_unit_conversion: m/s -> rad)
PARTNER_LOOP = [("partner", "pos_east", "eddy", "probe[1].x"), ("partner", "pos_north", "eddy", "probe[1].y"),
                ("eddy", "probe[1].u", "partner", "speed_setpoint", 2.0, 1.25),
                ("eddy", "probe[1].v", "partner", "heading_setpoint", -0.5, 0.125, True)]


def every_value(master: Master) -> list[str]:
    """Every real output, input and local of every component."""
    return [f"{name}.{v.name}" for name, comp in master.components.items() for v in comp.info.variables.values()
            if v.kind == "real" and v.causality in ("output", "input", "local")]


def bits(values: dict) -> dict:
    return {k: np.float64(v).tobytes() for k, v in values.items()}


def trajectory(master: Master, steps: int, chunk: int) -> list[dict]:
    """Values after every `chunk` steps (taken with one step(chunk) call each)."""
    names = every_value(master)
    rows = [bits(master.get(names))]
    for _ in range(steps // chunk):
        master.step(chunk)
        rows.append(bits(master.get(names)))
    return rows


def assert_native(master: Master, used: bool) -> None:
    assert isinstance(master._native, native_loop.NativeLoop) is used, master._native


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_shipped_system_is_bit_for_bit_the_python_loop(scenario):
    runs = {}
    for native in (True, False):
        with load_scenario(scenario).master(native=native) as m:
            m.start()
            runs[native] = trajectory(m, 300, 50)
            assert m.tick == 300
            assert_native(m, native)
            # after a reset (snapshot or re-initialization) the native loop runs the same again
            m.reset()
            runs[native, "reset"] = trajectory(m, 120, 1)
    assert runs[True] == runs[False]
    assert runs[True, "reset"] == runs[False, "reset"]


def test_the_environment_variable_keeps_the_python_loop(monkeypatch):
    monkeypatch.setenv("SEAAIR_NATIVE_LOOP", "0")
    with load_scenario("isotherm-paper").master() as m:
        m.start()
        m.step(3)
        assert m._native is None and not m.native


def loop_master(algorithm: str, order=("usv", "eddy"), decimation=1, native=True) -> Master:
    specs = {"usv": ComponentSpec("usv", built_fmu("USV"), dict(USV_PARAMS)),
             "eddy": ComponentSpec("eddy", built_fmu("Eddy"), dict(EDDY_PARAMS), decimation=decimation)}
    return Master([specs[n] for n in order], [Connection(*c) for c in LOOP], step_size=0.5,
                  algorithm=algorithm, native=native)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("order", [("usv", "eddy"), ("eddy", "usv")])
@pytest.mark.parametrize("decimation", [1, 3])
def test_a_feedback_pair_is_bit_for_bit_the_python_loop(algorithm, order, decimation):
    runs = {}
    for native in (True, False):
        with loop_master(algorithm, order, decimation, native) as m:
            m.start()
            runs[native] = trajectory(m, 200, 1) + trajectory(m, 200, 40)
            assert_native(m, native)
    assert runs[True] == runs[False]


def partner_master(algorithm: str = "jacobi", native: bool = True, **faults) -> Master:
    specs = [ComponentSpec("eddy", built_fmu("Eddy"), dict(EDDY_PARAMS)),
             ComponentSpec("partner", built_fmu("testing/PartnerUSV"), {**PARTNER_PARAMS, **faults})]
    return Master(specs, [Connection(*c) for c in PARTNER_LOOP], step_size=0.5, algorithm=algorithm,
                  native=native)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_unit_conversion_factor_and_offset_are_folded_the_same_way(algorithm):
    runs = {}
    for native in (True, False):
        with partner_master(algorithm, native) as m:
            m.start()
            runs[native] = trajectory(m, 150, 1)
            assert_native(m, native)
            assert runs[native][-1] != runs[native][0]
    assert runs[True] == runs[False]


def outcome(master: Master, steps: int, chunk: int):
    """What happens running `steps` steps in calls of `chunk`: (error type, message, tick) or the termination."""
    mm = mmap.mmap(-1, 8)
    master.marker = memoryview(mm).cast("i")
    master.start()
    names = every_value(master)
    try:
        for _ in range(steps // chunk):
            if not master.step(chunk):
                return ("terminated", master.terminated, master.tick, master.marker[0], bits(master.get(names)))
    except (FmuError, MasterError) as exc:
        extra = (exc.component, exc.call, exc.status) if isinstance(exc, FmuError) else ()
        return (type(exc).__name__, str(exc), *extra, master.tick, master.marker[0], bits(master.get(names)))
    return ("ran", master.tick)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("chunk", [1, 7])
def test_an_fmu_that_fails_mid_run_fails_the_same_way(algorithm, chunk):
    got = {}
    for native in (True, False):
        with partner_master(algorithm, native, fail_at_time=20.0) as m:
            got[native] = outcome(m, 140, chunk)
            assert_native(m, native)
    assert got[True] == got[False]
    kind, message, component, call, status, tick, marker, _ = got[True]
    assert (kind, component, call, status) == ("FmuError", "partner", "fmi2DoStep at t = 20", 3)
    assert tick == 40 and marker == 2  # the marker still names the component in the failed call


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("chunk", [1, 7])
def test_a_termination_request_ends_the_run_the_same_way(algorithm, chunk):
    got = {}
    for native in (True, False):
        with partner_master(algorithm, native, discard_at_time=12.25) as m:
            got[native] = outcome(m, 140, chunk)
            assert_native(m, native)
            with pytest.raises(MasterError, match="the simulation has ended"):
                m.step()
            m.reset()  # and the run can be taken again
            assert m.step(10) and m.terminated is None
    assert got[True] == got[False]
    kind, termination, tick, marker, _ = got[True]
    assert kind == "terminated" and termination.component == "partner" and tick == 25 and marker == 0
    assert "fmi2Discard" in termination.reason


def test_a_wrapped_do_step_gets_the_python_loop():
    with loop_master("jacobi") as m:
        m.start()
        m.step(2)
        assert_native(m, True)
        calls = []
        inst = m.components["usv"].instance
        real = inst.do_step
        inst.do_step = lambda t, h: calls.append(t) or real(t, h)
        m.step(3)
        assert calls == [1.0, 1.5, 2.0]


def test_an_fmi3_partner_runs_through_the_python_loop():
    def master(native):
        specs = [ComponentSpec("usv", built_fmu("USV"), dict(USV_PARAMS)),
                 ComponentSpec("counter", built_fmu("testing/Counter3"))]
        return Master(specs, [Connection("usv", "U", "counter", "u")], step_size=0.5, native=native)

    runs = {}
    for native in (True, False):
        with master(native) as m:
            m.start()
            runs[native] = trajectory(m, 60, 1)
            assert m._native is (False if native else None)
            assert m.get(["counter.steps"]) == {"counter.steps": 60}
    assert runs[True] == runs[False]


def test_sampling_in_c_reads_what_a_reader_reads():
    names = [f"usv.{v.name}" for v in describe(built_fmu("USV")).outputs()][:5] + ["eddy.probe[1].u", "usv.x"]
    with loop_master("gauss-seidel") as a, loop_master("gauss-seidel", native=False) as b:
        a.start()
        b.start()
        a.step(1)
        b.step(1)
        block = Sampler(a, names, every=3).run(30)
        assert isinstance(a._native, native_loop.NativeLoop)
        assert block.steps == 30 and a.tick == 31 and block.more and not block.stopped
        assert block.ticks.tolist() == list(range(3, 31, 3))
        reader = b.reader(names)
        expected = []
        for tick in range(2, 32):
            b.step(1)
            if tick % 3 == 0:
                expected.append(reader.read().copy())
        assert np.array(expected).tobytes() == block.rows.tobytes()


def sampled_run(native: bool, stops_for) -> list:
    """rendezvous-paper in blocks of 50 steps with the UAV launched, sampling Real and Integer outputs."""
    scenario = load_scenario("rendezvous-paper")
    names = ["uav_0.x", "uav_0.y", "uav_0.phase", "usv_0.x", "usv_0.y", "eddy.probe[1].T"]
    with scenario.master(native=native) as m:
        m.start()
        m.set({"uav_0.launch": 1.0})
        sampler = Sampler(m, names)
        out = []
        for _ in range(12):
            block = sampler.run(50, stops_for(out))
            out.append((block.ticks.tolist(), block.times.tobytes(), block.rows.tobytes(), block.steps,
                        block.stopped))
        assert isinstance(m._native, native_loop.NativeLoop) is native
    return out


def test_sampled_blocks_and_stop_rules_are_the_same_in_c_and_python():
    def stops(done):
        # the first block stops when the UAV leaves the deck (phase 0), later ones when it is within 30 km of usv_0
        return [Differs(2, 0.0)] if not done else [Within(0, 1, 3, 4, 30000.0)]

    runs = {native: sampled_run(native, stops) for native in (True, False)}
    assert runs[True] == runs[False]
    first = runs[True][0]
    assert first[4] and first[3] < 50  # the phase changed before 50 steps: the block ends on that row
    assert any(r[4] for r in runs[True][1:])  # and it came within 30 km of usv_0
