"""Every FMI type in and out of the orchestrator, and FMUs that ask to end the simulation.

AllTypes3 (fmus/testing/alltypes3.c, FMI 3.0) feeds every input through to its output: Float64, Float32,
Int8 ... UInt64, Boolean, Enumeration, String, Binary, a 2 x 3 Float64 matrix and a UInt64 array whose
size is the structural parameter n_ids; its fmi3DoStep that reaches `terminate_at` (default 9 s) sets
terminateSimulation (with `terminate_with_discard` it also returns fmi3Discard). Every get/set function
of the fixture refuses value references of another type, so a value read with the wrong call fails.
PartnerUSV (FMI 2.0) with `discard_at_time` returns fmi2Discard with fmi2Terminated true.
"""
from __future__ import annotations

import csv
import ctypes
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import built_fmu
from fmpy.validation import validate_fmu

from seaair import cli
from seaair.orchestrator.envs import make
from seaair.orchestrator.fmu import Instance, Port, describe
from seaair.orchestrator.master import ComponentSpec, Master, MasterError
from seaair.orchestrator.recording import OutputRecorder
from seaair.orchestrator.roles import check_role
from seaair.orchestrator.runner import run_mission, run_plain
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.ssp import Component, Connection, System, write_ssd
from seaair.orchestrator.trace import TraceWriter, read_trace

F32_01 = float(np.float32(0.1))  # 0.1 rounded to single precision: 0.10000000149011612

# (input, numpy dtype of its buffer, values at the extremes of its type)
SCALARS = [
    ("f64", np.float64, [0.1, -1.7976931348623157e308, 5e-324]),
    ("i8", np.int8, [-128, 127]),
    ("u8", np.uint8, [0, 255]),
    ("i16", np.int16, [-32768, 32767]),
    ("u16", np.uint16, [0, 65535]),
    ("i32", np.int32, [-2**31, 2**31 - 1]),
    ("u32", np.uint32, [0, 2**32 - 1]),
    ("i64", np.int64, [-2**63, 2**63 - 1, 2**53 + 1]),
    ("u64", np.uint64, [0, 2**64 - 1, 2**53 + 1]),
    ("bool", np.bool_, [True, False]),
    ("enum", np.int64, [1, 3]),  # FMI 3.0 reads and writes an Enumeration as Int64
]
# one value of every input, each at an extreme; what a connection must carry exactly
EXTREMES = {
    "f64_in": -1.7976931348623157e308, "f32_in": 3.4028234663852886e38, "i8_in": -128, "u8_in": 255,
    "i16_in": -32768, "u16_in": 65535, "i32_in": -2**31, "u32_in": 2**32 - 1, "i64_in": -2**63,
    "u64_in": 2**64 - 1, "bool_in": True, "enum_in": 3, "str_in": "grüße, 海", "bin_in": bytes(range(256)),
    "matrix_in": [1.5, -2.0, 3.25, 4e300, -5e-300, 6.0], "ids_in": [2**64 - 1, 2**63 + 1, 2**53 + 1],
}


@pytest.fixture(scope="module")
def alltypes() -> Path:
    return built_fmu("testing/AllTypes3")


@pytest.fixture(scope="module")
def partner() -> Path:
    return built_fmu("testing/PartnerUSV")


@pytest.fixture
def inst(alltypes):
    inst = Instance(describe(alltypes), "a")
    inst.instantiate()
    inst.enter_initialization(0.0)
    inst.exit_initialization()
    yield inst
    inst.free()


def _outputs(values: dict) -> list[str]:
    return [n.replace("_in", "_out") for n in values]


# ---- description ---------------------------------------------------------------------------------------


def test_alltypes3_is_a_valid_fmu_described_with_every_type_and_shape(alltypes):
    assert validate_fmu(str(alltypes)) == []
    v = describe(alltypes).variables
    assert [(v[n].type_name, v[n].kind, v[n].access) for n in ("f32_out", "u64_in", "enum_in", "str_out", "bin_in")] \
        == [("Float32", "real", "Float32"), ("UInt64", "integer", "UInt64"), ("Enumeration", "integer", "Int64"),
            ("String", "string", "String"), ("Binary", "binary", "Binary")]
    m = v["matrix_in"]
    assert (m.shape, m.size, m.start) == ((2, 3), 6, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    # a dimension given by a structural parameter takes its start value
    assert (v["ids_out"].shape, v["ids_in"].start, v["n_ids"].causality) == ((3,), (1, 2, 3), "structuralParameter")
    assert (v["str_in"].start, v["bin_in"].start, v["terminate_at"].start) == ("", b"", 9.0)


# ---- get and set: every type with its own call ---------------------------------------------------------


@pytest.mark.parametrize("name,dtype,values", SCALARS, ids=[s[0] for s in SCALARS])
def test_every_numeric_type_round_trips_exactly_through_its_own_call(inst, name, dtype, values):
    var = inst.variable(f"{name}_out")
    port = Port(inst, [var])
    assert port.type.access == var.access and port.values.dtype == dtype  # the FMU's own C type
    for x in values:
        inst.set_values({f"{name}_in": x})
        got = inst.get_values([f"{name}_out"])[f"{name}_out"]
        assert got == x and type(got) is type(x)
        assert port.read()[0] == x


def test_a_value_read_with_another_types_call_is_refused_by_the_fixture(inst):
    # what the Reference FMU Feedthrough did to the old master: "Get Float64 is not allowed for ..."
    vr = (ctypes.c_uint32 * 1)(inst.variable("i8_out").vr)
    buf = (ctypes.c_double * 1)()
    assert inst._f["fmi3GetFloat64"](inst.slave.component, vr, 1, buf, 1) == 3  # fmi3Error
    assert "no Float64 variable has value reference 32" in inst.log[-1]


def test_float32_rounds_to_single_precision(inst):
    inst.set_values({"f32_in": 0.1})
    assert inst.get_values(["f32_out"]) == {"f32_out": F32_01}
    inst.set_values({"f32_in": 3.4028234663852886e38})  # the largest Float32 survives
    assert inst.get_values(["f32_out"])["f32_out"] == 3.4028234663852886e38


def test_string_binary_and_arrays_round_trip(inst):
    inst.set_values({"str_in": "grüße, 海", "bin_in": b"\x00\xff\x00", "matrix_in": [[1, 2, 3], [4, 5, 6.5]],
                     "ids_in": np.array([2**64 - 1, 0, 7], dtype=np.uint64)})
    assert inst.get_values(["str_out", "bin_out", "matrix_out", "ids_out"]) == {
        "str_out": "grüße, 海", "bin_out": b"\x00\xff\x00",
        "matrix_out": [1.0, 2.0, 3.0, 4.0, 5.0, 6.5],  # flat, row-major, as FMI 3.0 lays arrays out
        "ids_out": [2**64 - 1, 0, 7]}
    inst.set_values({"str_in": "", "bin_in": b"", "matrix_in": range(6)})
    assert inst.get_values(["str_out", "bin_out", "matrix_out"]) == {
        "str_out": "", "bin_out": b"", "matrix_out": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]}


def test_every_type_set_at_once_reads_back_exactly(inst):
    inst.set_values(EXTREMES)
    got = inst.get_values(_outputs(EXTREMES))
    assert got == {**{k.replace("_in", "_out"): v for k, v in EXTREMES.items()}}


@pytest.mark.parametrize("name,value,words", [
    ("i8_in", 128, ["i8_in", "Int8", "-128..127"]),
    ("u64_in", 2**64, ["u64_in", "UInt64", "0..18446744073709551615"]),
    ("u64_in", -1, ["u64_in", "UInt64"]),
    ("i32_in", 1.5, ["i32_in", "Int32", "1.5"]),
    ("f64_in", "3", ["f64_in", "Float64"]),
    ("str_in", 3, ["str_in", "String"]),
    ("bin_in", "text", ["bin_in", "Binary", "bytes"]),
    ("matrix_in", [1.0, 2.0], ["matrix_in", "Float64[2,3]"]),
    ("n_ids", 4, ["n_ids", "structural parameter", "3"]),
])
def test_values_that_do_not_fit_their_type_are_refused_by_name(inst, name, value, words):
    with pytest.raises(ValueError) as err:
        inst.set_values({name: value})
    for w in words:
        assert w in str(err.value)


# ---- connections ---------------------------------------------------------------------------------------


def _pair(alltypes: Path, links: list[tuple[str, str]], **kw) -> Master:
    specs = [ComponentSpec("a", alltypes), ComponentSpec("b", alltypes)]
    return Master(specs, [Connection("a", s, "b", d) for s, d in links], step_size=0.5, **kw)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_connection_carries_every_type_exactly(alltypes, algorithm):
    links = [(n.replace("_in", "_out"), n) for n in EXTREMES]
    with _pair(alltypes, links, algorithm=algorithm) as master:
        master.start()
        master.set({f"a.{k}": v for k, v in EXTREMES.items()})
        assert master.step()
        got = master.get([f"b.{n}" for n in _outputs(EXTREMES)])
        assert got == {f"b.{k.replace('_in', '_out')}": v for k, v in EXTREMES.items()}
        # and again with other values: the links are prepared once, the values move every step
        master.set({"a.u64_in": 2**53 + 1, "a.i64_in": 2**63 - 1, "a.str_in": "x", "a.ids_in": [1, 2, 3]})
        master.step()
        assert master.get(["b.u64_out", "b.i64_out", "b.str_out", "b.ids_out"]) == {
            "b.u64_out": 2**53 + 1, "b.i64_out": 2**63 - 1, "b.str_out": "x", "b.ids_out": [1, 2, 3]}


def test_float64_into_float32_rounds_and_integers_widen_exactly(alltypes):
    links = [("f64_out", "f32_in"), ("f32_out", "f64_in"), ("i8_out", "i64_in"), ("u32_out", "u64_in"),
             ("u8_out", "i16_in")]
    with _pair(alltypes, links) as master:
        master.start()
        master.set({"a.f64_in": 0.1, "a.f32_in": 0.1, "a.i8_in": -128, "a.u32_in": 2**32 - 1, "a.u8_in": 255})
        master.step()
        assert master.get(["b.f32_out", "b.f64_out", "b.i64_out", "b.u64_out", "b.i16_out"]) == {
            "b.f32_out": F32_01, "b.f64_out": F32_01, "b.i64_out": -128, "b.u64_out": 2**32 - 1, "b.i16_out": 255}


@pytest.mark.parametrize("src,dst,words", [
    ("str_out", "f64_in", ["a.str_out (String)", "b.f64_in (Float64)", "String or Binary"]),
    ("f64_out", "str_in", ["a.f64_out (Float64)", "b.str_in (String)"]),
    ("bin_out", "str_in", ["a.bin_out (Binary)", "b.str_in (String)"]),
    ("i32_out", "f64_in", ["joins an integer to a real"]),
    ("f32_out", "i32_in", ["joins a real to an integer"]),
    ("u64_out", "i32_in", ["Int32", "cannot hold every UInt64"]),
    ("i8_out", "u64_in", ["UInt64", "cannot hold every Int8"]),
    ("matrix_out", "f64_in", ["a.matrix_out (Float64[2,3])", "same shape"]),
    ("ids_out", "u64_in", ["UInt64[3]", "same shape"]),
])
def test_connections_that_cannot_carry_their_values_are_refused_by_name(alltypes, src, dst, words):
    with pytest.raises(MasterError) as err:
        _pair(alltypes, [(src, dst)])
    for w in words:
        assert w in str(err.value)


def test_a_transformation_on_an_integer_connection_is_refused(alltypes):
    specs = [ComponentSpec("a", alltypes), ComponentSpec("b", alltypes)]
    with pytest.raises(MasterError, match="applies to real values only"):
        Master(specs, [Connection("a", "i32_out", "b", "i32_in", factor=2.0)], step_size=0.5)


def test_a_string_is_refused_by_the_float_reader_by_name(alltypes):
    with _pair(alltypes, []) as master:
        master.start()
        with pytest.raises(MasterError, match=r"a\.str_out is a String"):
            master.reader(["a.f64_out", "a.str_out"])
        with pytest.raises(MasterError, match=r"b\.matrix_in is a Float64\[2,3\]"):
            master.writer(["b.matrix_in"])
        master.set({"a.u64_in": 2**64 - 1, "a.matrix_in": [6, 5, 4, 3, 2, 1]})
        assert master.value_reader(["a.u64_out", "a.matrix_out", "a.str_out"]).read() == [
            2**64 - 1, [6.0, 5.0, 4.0, 3.0, 2.0, 1.0], ""]


def test_an_array_output_connected_to_an_array_input_is_recorded_as_lists(tmp_path, alltypes):
    with _pair(alltypes, [("matrix_out", "matrix_in"), ("ids_out", "ids_in"), ("bin_out", "bin_in")]) as master:
        master.start()
        path = tmp_path / "arrays.mcap"
        with TraceWriter(path) as trace:
            recorder = OutputRecorder(trace, master)
            master.set({"a.matrix_in": [[1, 2, 3], [4, 5, 6]], "a.ids_in": [2**64 - 1, 1, 2**53 + 1],
                        "a.bin_in": b"\x01\xfe", "a.u64_in": 2**64 - 1})
            master.step()
            recorder.record(master.time)
    trace = read_trace(path)
    t, b = list(trace.messages("/fmu/b"))[-1]
    assert t == 0.5
    assert b["matrix_out"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert b["ids_out"] == [2**64 - 1, 1, 2**53 + 1]  # exact through the connection and the trace
    assert b["bin_out"] == "01fe"  # hex: JSON has no bytes
    _, a = list(trace.messages("/fmu/a"))[-1]
    assert a["u64_out"] == 2**64 - 1 and a["str_out"] == "" and a["enum_out"] == 1 and a["bool_out"] is False


# ---- role contracts by real type -----------------------------------------------------------------------


def test_check_role_matches_by_real_type(alltypes):
    info = describe(alltypes)
    rows = {r.requirement.name: r for r in check_role(
        info, "uav", {"phase": "f32_out", "x": "i8_out", "y": "f32_out", "distance": "f64_out", "launch": "bool_in",
                      "soc": "matrix_out", "energy_used": "str_out"}).rows}
    assert rows["phase"].status == "is Float32, needs an integer type (Int8 ... UInt64, Enumeration; FMI 2.0: Integer)"
    assert rows["x"].status == "is Int8, needs Float64 or Float32 (FMI 2.0: Real)"
    assert rows["y"].ok and rows["y"].note == "Float32: values are rounded to single precision"
    assert rows["distance"].ok and rows["distance"].note == "" and rows["launch"].ok
    assert rows["soc"].status.startswith("is a Float64[2,3] array, needs a scalar")
    assert rows["energy_used"].status == "is String, needs Float64 or Float32 (FMI 2.0: Real)"


def test_seaair_check_refuses_a_float32_integer_and_an_int8_real(alltypes, capsys):
    argv = ["check", str(alltypes), "--role", "uav", "--alias", "phase=f32_out", "--alias", "x=i8_out",
            "--alias", "y=f32_out"]
    assert cli.main(argv) == 1
    out, err = capsys.readouterr()
    assert "phase (as f32_out): is Float32, needs an integer type" in err
    assert "x (as i8_out): is Int8, needs Float64 or Float32" in err
    assert "Float32: values are rounded to single precision" in out  # y is accepted, and says so


# ---- termination requests ------------------------------------------------------------------------------


@pytest.mark.parametrize("discard", [False, True], ids=["terminateSimulation", "fmi3Discard"])
def test_an_fmi3_terminate_request_ends_the_master_at_that_communication_point(alltypes, discard):
    spec = ComponentSpec("a", alltypes, {"terminate_with_discard": discard, "terminate_at": 2.0})
    with Master([spec], step_size=0.5) as master:
        master.start()
        assert master.step(3) and master.time == 1.5
        assert not master.step(10)
        assert master.time == 2.0 and master.get(["a.steps"]) == {"a.steps": 4}
        stop = master.terminated
        assert (stop.component, stop.time) == ("a", 2.0)
        said = "fmi3DoStep returned fmi3Discard" if discard else "fmi3DoStep set terminateSimulation"
        assert said in stop.reason and "from t = 1.5" in stop.reason
        with pytest.raises(MasterError, match="the simulation has ended: a asked to terminate"):
            master.step()  # never steps an FMU that asked to stop
        master.reset()  # a new run
        assert master.terminated is None and master.step(3)


def test_fmi2_discard_with_fmi2terminated_ends_the_master(partner):
    with Master([ComponentSpec("p", partner, {"discard_at_time": 1.0, "speed0": 1.0,
                                                     "speed_setpoint": 1.0})], step_size=0.25) as m:
        m.start()
        assert not m.step(10)
        assert (m.terminated.component, m.time) == ("p", 1.0)
        assert "fmi2DoStep returned fmi2Discard (fmi2Terminated true) in the step from t = 0.75 at t = 1" \
            in m.terminated.reason
        assert m.get(["p.pos_east"])["p.pos_east"] == pytest.approx(1e-3)  # 1 m in km: computed up to t = 1


def test_seaair_simulate_csv_ends_at_the_terminate_request_with_the_row_kept(tmp_path, partner, capsys):
    out = tmp_path / "p.csv"
    argv = ["simulate", str(partner), "--stop-time", "20", "--step-size", "0.5", "--set", "discard_at_time=9",
            "-o", str(out)]
    assert cli.main(argv) == 0
    rows = list(csv.reader(out.open()))
    assert rows[0][0] == "time" and [float(r[0]) for r in rows[1:]][-3:] == [8.0, 8.5, 9.0]


def test_seaair_simulate_mcap_of_alltypes3_ends_at_t_9_with_a_terminated_event(tmp_path, alltypes):
    out = tmp_path / "a.mcap"
    assert cli.main(["simulate", str(alltypes), "--stop-time", "20", "-o", str(out)]) == 0
    trace = read_trace(out)
    assert trace.complete and trace.metadata["seaair.run"]["status"] == "ok"
    rows = list(trace.messages("/fmu/AllTypes3"))
    assert rows[-1][0] == 9.0 and rows[-1][1]["steps"] == 18  # the row at t = 9 is kept
    assert rows[-1][1]["matrix_out"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0] and rows[-1][1]["ids_out"] == [1, 2, 3]
    event = [e for e in trace.events() if e["name"] == "terminated"]
    assert len(event) == 1 and event[0]["time"] == 9.0 and event[0]["fields"]["component"] == "AllTypes3"


def test_seaair_simulate_csv_refuses_an_output_a_column_cannot_hold_by_name(tmp_path, alltypes, capsys):
    # a CSV column holds one number: String, Binary and array outputs go to an MCAP trace instead
    assert cli.main(["simulate", str(alltypes), "--stop-time", "1", "-o", str(tmp_path / "a.csv")]) != 0
    assert "AllTypes3.str_out is a String" in capsys.readouterr().err
    assert not (tmp_path / "a.csv").exists()


def _system(tmp: Path, alltypes: Path) -> Path:
    ssd = tmp / "pair.ssd"
    write_ssd(System("pair", {"a": Component("a", alltypes), "b": Component("b", alltypes)},
                     [Connection("a", "u64_out", "b", "u64_in"), Connection("a", "matrix_out", "b", "matrix_in")],
                     {}), ssd)
    toml = tmp / "pair.toml"
    toml.write_text("\n".join(['name = "pair"', f"system = {json.dumps(str(ssd))}", "step_size = 0.5",
                               "duration = 20.0", "[parameters]", '"a.u64_in" = 9007199254740993',
                               '"b.terminate_at" = 100.0']) + "\n")
    return toml


def test_a_plain_run_ends_at_the_terminate_request_with_a_terminated_event_and_status_ok(tmp_path, alltypes):
    result = run_plain(load_scenario(_system(tmp_path, alltypes)), tmp_path / "pair.mcap")
    assert (result.status, result.error, result.steps, result.sim_time) == ("ok", None, 18, 9.0)
    trace = read_trace(result.trace)
    assert trace.complete and trace.metadata["seaair.run"]["status"] == "ok"
    event = next(e for e in trace.events() if e["name"] == "terminated")
    assert (event["time"], event["level"], event["fields"]["component"], event["fields"]["time"]) == (
        9.0, "info", "a", 9.0)
    assert "terminateSimulation" in event["message"]
    assert [e["name"] for e in trace.events()][-1] == "end"
    last_t, b = list(trace.messages("/fmu/b"))[-1]
    assert last_t == 9.0 and b["u64_out"] == 2**53 + 1 and b["matrix_out"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


class _Straight:
    """A policy that holds every heading."""

    def reset(self, env) -> None:
        pass

    def act(self, obs, infos):
        return {a: np.zeros(1) for a in obs}


def test_a_mission_episode_is_truncated_when_an_fmu_asks_to_stop(tmp_path, monkeypatch):
    env = make(load_scenario("isotherm-paper", {"duration": 30.0, "trace.decimation": 7}))
    real_step = Instance.do_step  # the USV FMU asks to stop at t = 5 (a stand-in for a partner FMU's request)

    def do_step(self, t, h):
        stop = real_step(self, t, h)
        if self.name == "usv_0" and t + h >= 5.0 - 1e-9:
            self.stop_reason = "fmi2DoStep returned fmi2Discard (fmi2Terminated true)"
            return True
        return stop

    monkeypatch.setattr(Instance, "do_step", do_step)
    result = run_mission(env, _Straight(), tmp_path / "m.mcap", seed=1)
    assert (result.status, result.error, result.sim_time) == ("ok", None, pytest.approx(5.0))
    trace = read_trace(result.trace)
    assert trace.metadata["seaair.run"]["status"] == "ok"
    event = next(e for e in trace.events() if e["name"] == "terminated")
    assert event["fields"]["component"] == "usv_0" and event["time"] == pytest.approx(5.0)
    steps = [p for _, p in trace.messages("/agents/usv_0")]
    assert steps[-1]["truncated"] and not steps[-1]["terminated"]
    assert list(trace.messages("/fmu/usv_0"))[-1][0] == pytest.approx(5.0)  # the last values, not decimated away
