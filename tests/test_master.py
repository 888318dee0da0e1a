"""orchestrator.master: what the fixed-step master guarantees.

- Jacobi and Gauss-Seidel move values exactly as their definitions say (checked against a hand-rolled
  fmpy FMU2Slave loop for each ordering, bit for bit, and against the analytic loop delay);
- time is an integer tick (t_k = t0 + k*h, no accumulated float drift);
- connection values pass through the SSP linear transformation and the unit conversion;
- a component with decimation d steps every d ticks with d*h;
- a reset reproduces the first episode bit for bit, whichever reset strategy is used;
- misuse (writing a connected input, names without a dot) is refused with a MasterError.
"""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import SCENARIOS, built_fmu
from fmpy.fmi2 import FMU2Slave
from lxml import etree

from seaair.orchestrator.fmu import describe
from seaair.orchestrator.master import ComponentSpec, Master, MasterError
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.ssp import Connection

# A feedback loop of our own FMUs: the USV's position drives the eddy's probe 1, and the eddy's surface
# current at the probe drives the USV (u_c, v_c). A small Gaussian eddy with a strong swirl, so that
# the current the USV sees changes noticeably from one step to the next.
EDDY_PARAMS = {"profile": 2, "x0": 0.0, "y0": 0.0, "a": 120.0, "b": 90.0, "v_max": 0.8, "dT": 2.0,
               "noise_std": 0.3, "seed": 3}
USV_PARAMS = {"x0": 60.0, "y0": -30.0, "psi0": 1.2, "U0": 1.5}
LOOP = [("usv", "x", "eddy", "probe[1].x"), ("usv", "y", "eddy", "probe[1].y"),
        ("eddy", "probe[1].u", "usv", "u_c"), ("eddy", "probe[1].v", "usv", "v_c")]
H = 0.5
STEPS = 120


def loop_specs(order: tuple[str, ...]) -> list[ComponentSpec]:
    specs = {"usv": ComponentSpec("usv", built_fmu("USV"), dict(USV_PARAMS)),
             "eddy": ComponentSpec("eddy", built_fmu("Eddy"), dict(EDDY_PARAMS))}
    return [specs[n] for n in order]


def loop_connections() -> list[Connection]:
    return [Connection(*c) for c in LOOP]


def watched() -> list[str]:
    """Every output of both FMUs plus the four connected inputs."""
    names = [f"usv.{v.name}" for v in describe(built_fmu("USV")).outputs()]
    names += [f"eddy.{v.name}" for v in describe(built_fmu("Eddy")).outputs()]
    return names + ["usv.u_c", "usv.v_c", "eddy.probe[1].x", "eddy.probe[1].y"]


def run_master(master: Master, names: list[str], steps: int) -> np.ndarray:
    master.start()
    reader = master.reader(names)
    rows = [reader.read().copy()]
    for _ in range(steps):
        master.step()
        rows.append(reader.read().copy())
    return np.array(rows)


# ---- a hand-rolled reference: fmpy's FMU2Slave, no orchestrator code ------------------------------------


class RawFmu:
    """One FMU instance driven directly through fmpy.FMU2Slave."""

    def __init__(self, path: Path, name: str, folder: str):
        self.md = fmpy.read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=folder,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()

    def set(self, values: dict) -> None:
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.slave.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.slave.setInteger([v.valueReference], [int(value)])
            else:
                self.slave.setBoolean([v.valueReference], [bool(value)])

    def get(self, name: str) -> float:
        v = self.vars[name]
        if v.type == "Real":
            return self.slave.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return float(self.slave.getInteger([v.valueReference])[0])
        return float(self.slave.getBoolean([v.valueReference])[0])

    def free(self) -> None:
        self.slave.freeInstance()


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    """Each built FMU extracted once for the hand-rolled references."""
    root = tmp_path_factory.mktemp("raw")
    out = {}
    for name in ("USV", "Eddy"):
        folder = root / name
        fmpy.extract(str(built_fmu(name)), str(folder))
        out[name] = str(folder)
    yield out
    shutil.rmtree(root, ignore_errors=True)


def hand_rolled(algorithm: str, order: tuple[str, ...], names: list[str], extracted: dict) -> np.ndarray:
    """The loop written out: initialization as the master documents it, then per step either
    Jacobi (step all, then move every connection) or Gauss-Seidel (step one, move its outputs at once)."""
    fmus = {"usv": RawFmu(built_fmu("USV"), "usv", extracted["USV"]),
            "eddy": RawFmu(built_fmu("Eddy"), "eddy", extracted["Eddy"])}
    fmus["usv"].set(USV_PARAMS)
    fmus["eddy"].set(EDDY_PARAMS)

    def move(links):
        values = [fmus[s].get(sv) for s, sv, _, _ in links]  # read all, then write all
        for (_, _, d, dv), x in zip(links, values):
            fmus[d].set({dv: x})

    def row():
        return [fmus[c].get(v) for c, _, v in (n.partition(".") for n in names)]

    try:
        for c in order:
            fmus[c].slave.setupExperiment(startTime=0.0)
            fmus[c].slave.enterInitializationMode()
        move(LOOP)
        move(LOOP)
        for c in order:
            fmus[c].slave.exitInitializationMode()
        move(LOOP)
        rows = [row()]
        for k in range(STEPS):
            t = k * H
            if algorithm == "jacobi":
                for c in order:
                    fmus[c].slave.doStep(t, H)
                move(LOOP)
            else:
                for c in order:
                    fmus[c].slave.doStep(t, H)
                    move([lk for lk in LOOP if lk[0] == c])
            rows.append(row())
        return np.array(rows)
    finally:
        for f in fmus.values():
            f.free()


@pytest.mark.parametrize("order", [("usv", "eddy"), ("eddy", "usv")])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_algorithm_moves_values_exactly_as_its_definition(algorithm, order, extracted):
    names = watched()
    with Master(loop_specs(order), loop_connections(), step_size=H, algorithm=algorithm) as m:
        got = run_master(m, names, STEPS)
    expected = hand_rolled(algorithm, order, names, extracted)
    np.testing.assert_array_equal(got, expected)


def field_oracle(positions: np.ndarray, extracted: dict) -> np.ndarray:
    """The eddy's (u, v) at given points, from a separate fmpy instance (the field is steady: no drift)."""
    eddy = RawFmu(built_fmu("Eddy"), "oracle", extracted["Eddy"])
    try:
        eddy.set(EDDY_PARAMS)
        eddy.slave.setupExperiment(startTime=0.0)
        eddy.slave.enterInitializationMode()
        eddy.slave.exitInitializationMode()
        out = []
        for x, y in positions:
            eddy.set({"probe[1].x": x, "probe[1].y": y})
            out.append([eddy.get("probe[1].u"), eddy.get("probe[1].v")])
        return np.array(out)
    finally:
        eddy.free()


def test_gauss_seidel_has_one_step_less_delay_than_jacobi(extracted):
    """With the USV first: in Gauss-Seidel the eddy steps on the USV's position of the same step, so the
    current the USV holds at t_k is the field at its position at t_k; in Jacobi every component steps on
    the values exchanged at the previous point, so it is the field at its position at t_(k-1)."""
    names = ["usv.x", "usv.y", "usv.u_c", "usv.v_c"]
    runs = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        with Master(loop_specs(("usv", "eddy")), loop_connections(), step_size=H, algorithm=algorithm) as m:
            runs[algorithm] = run_master(m, names, STEPS)
    for algorithm, rows in runs.items():
        pos, current = rows[:, :2], rows[:, 2:]
        field = field_oracle(pos, extracted)
        assert np.abs(np.diff(field, axis=0)).max() > 1e-3  # the current really changes along the path
        if algorithm == "gauss-seidel":
            np.testing.assert_array_equal(current[1:], field[1:])
        else:
            np.testing.assert_array_equal(current[1:], field[:-1])
    assert not np.array_equal(runs["jacobi"], runs["gauss-seidel"])


def test_unknown_algorithm_is_refused():
    with pytest.raises(MasterError, match="algorithm must be one of"):
        Master(loop_specs(("usv", "eddy")), step_size=H, algorithm="newton")


# ---- time ---------------------------------------------------------------------------------------------


def spy_steps(master: Master, name: str) -> list[tuple[float, float]]:
    """Record every (t, h) the master passes to fmi2DoStep of one component."""
    inst = master.components[name].instance
    calls: list[tuple[float, float]] = []
    real = inst.do_step

    def do_step(t, h):
        calls.append((t, h))
        real(t, h)

    inst.do_step = do_step
    return calls


def test_time_is_an_integer_tick_without_drift():
    t0, h, n = 1000.0, 0.1, 100_000
    with Master([ComponentSpec("usv", built_fmu("USV"))], step_size=h, start_time=t0) as m:
        m.start()
        calls = spy_steps(m, "usv")
        m.step(n)
        assert m.tick == n
        assert m.time == t0 + n * h  # exactly: no float accumulated step by step
        accumulated = t0
        for _ in range(n):
            accumulated += h
        assert accumulated != t0 + n * h  # what a float clock would have given instead
    assert len(calls) == n
    assert [t for t, _ in calls] == [t0 + k * h for k in range(n)]
    assert {step for _, step in calls} == {h}


def test_decimated_component_steps_every_d_ticks_with_d_h():
    h = 0.1
    specs = [ComponentSpec("fast", built_fmu("USV")), ComponentSpec("slow", built_fmu("USV"), decimation=3)]
    with Master(specs, step_size=h) as m:
        m.start()
        fast, slow = spy_steps(m, "fast"), spy_steps(m, "slow")
        reader = m.reader(["slow.x", "slow.psi"])
        held = []
        for _ in range(12):
            m.step()
            held.append(reader.read().copy())
    assert fast == [(k * h, h) for k in range(12)]
    assert slow == [(k * h, 3 * h) for k in (0, 3, 6, 9)]
    # between its steps the slow component's outputs do not change
    for k in range(0, 12, 3):
        assert all(np.array_equal(held[k], held[j]) for j in (k + 1, k + 2))
    # and they are those of the same FMU stepped on its own with 3h
    with Master([ComponentSpec("alone", built_fmu("USV"))], step_size=3 * h) as ref:
        ref.start()
        reader = ref.reader(["alone.x", "alone.psi"])
        for k in range(4):
            ref.step()
            np.testing.assert_array_equal(held[3 * k], reader.read())


def test_decimation_below_one_is_refused():
    with pytest.raises(MasterError, match="decimation must be >= 1"):
        Master([ComponentSpec("usv", built_fmu("USV"), decimation=0)], step_size=0.1)


# ---- connections: SSP linear transformation and unit conversion -----------------------------------------


def retyped_fmu(src: Path, dst: Path, units: dict[str, str], unit_defs: dict[str, dict[str, str]]) -> Path:
    """A copy of an FMU whose model description declares other units on some variables (the binary is
    the same, so it behaves the same; only the master's view of the units changes)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = etree.fromstring(data)
                defs = root.find("UnitDefinitions")
                for name, base in unit_defs.items():
                    unit = etree.SubElement(defs, "Unit", name=name)
                    etree.SubElement(unit, "BaseUnit", **base)
                for sv in root.iter("ScalarVariable"):
                    if sv.get("name") in units:
                        sv.find("Real").set("unit", units[sv.get("name")])
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            zout.writestr(item, data)
    return dst


def probe_inputs_after(connections, eddy_path: Path, steps: int = 5) -> list[tuple[dict, dict]]:
    """(USV outputs, eddy probe inputs) at every communication point of a USV -> eddy chain."""
    specs = [ComponentSpec("usv", built_fmu("USV"), dict(USV_PARAMS)), ComponentSpec("eddy", eddy_path)]
    out = []
    with Master(specs, connections, step_size=H) as m:
        m.start()
        for k in range(steps + 1):
            if k:
                m.step()
            out.append((m.get(["usv.x", "usv.y"]), m.get(["eddy.probe[1].x", "eddy.probe[1].y"])))
    return out


def test_ssp_linear_transformation_applies_factor_and_offset():
    conns = [Connection("usv", "x", "eddy", "probe[1].x", factor=-0.5, offset=10.0),
             Connection("usv", "y", "eddy", "probe[1].y")]
    for usv, probe in probe_inputs_after(conns, built_fmu("Eddy")):
        assert probe["eddy.probe[1].x"] == -0.5 * usv["usv.x"] + 10.0
        assert probe["eddy.probe[1].y"] == usv["usv.y"]


def test_units_are_converted_between_the_two_ends(tmp_path):
    km = {"km": {"m": "1", "factor": "1000"}}
    eddy_km = retyped_fmu(built_fmu("Eddy"), tmp_path / "EddyKm.fmu", {"probe[1].x": "km"}, km)
    conns = [Connection("usv", "x", "eddy", "probe[1].x"), Connection("usv", "y", "eddy", "probe[1].y")]
    for usv, probe in probe_inputs_after(conns, eddy_km):
        assert probe["eddy.probe[1].x"] == pytest.approx(usv["usv.x"] / 1000, rel=1e-15)
        assert probe["eddy.probe[1].y"] == usv["usv.y"]  # same unit: untouched


def test_ssp_transformation_is_in_the_source_unit_then_units_convert(tmp_path):
    km = {"km": {"m": "1", "factor": "1000"}}
    eddy_km = retyped_fmu(built_fmu("Eddy"), tmp_path / "EddyKm.fmu", {"probe[1].x": "km"}, km)
    conns = [Connection("usv", "x", "eddy", "probe[1].x", factor=2.0, offset=100.0)]
    for usv, probe in probe_inputs_after(conns, eddy_km):
        assert probe["eddy.probe[1].x"] == pytest.approx((2.0 * usv["usv.x"] + 100.0) / 1000, rel=1e-14)
    suppressed = [Connection("usv", "x", "eddy", "probe[1].x", factor=2.0, offset=100.0,
                             suppress_unit_conversion=True)]
    for usv, probe in probe_inputs_after(suppressed, eddy_km, steps=2):
        assert probe["eddy.probe[1].x"] == 2.0 * usv["usv.x"] + 100.0


def test_affine_unit_conversion_degC_to_K(tmp_path):
    """A temperature in degC reaching an input declared in K gains 273.15 (the unit's offset)."""
    eddy_k = retyped_fmu(built_fmu("Eddy"), tmp_path / "EddyK.fmu", {"probe[1].x": "K"}, {})
    specs = [ComponentSpec("eddy", built_fmu("Eddy"), dict(EDDY_PARAMS)), ComponentSpec("probe", eddy_k)]
    conns = [Connection("eddy", "probe[1].T_true", "probe", "probe[1].x")]
    with Master(specs, conns, step_size=H) as m:
        m.start()
        m.set({"eddy.probe[1].x": 30.0, "eddy.probe[1].y": 20.0})
        for _ in range(3):
            m.step()
            celsius = m.get(["eddy.probe[1].T_true"])["eddy.probe[1].T_true"]
            kelvin = m.get(["probe.probe[1].x"])["probe.probe[1].x"]
            assert 15.0 < celsius < 25.0
            assert kelvin == pytest.approx(celsius + 273.15, rel=1e-15)


@pytest.mark.parametrize("conn, message", [
    (("usv", "x", "usv2", "u_c"), "measure different quantities"),
    (("usv", "x", "usv2", "y"), "is an output, not an input"),
    (("usv", "u_c", "usv2", "u_c"), "is an input, not an output"),
    (("usv", "nothing", "usv2", "u_c"), "has no variable 'nothing'"),
    (("boat", "x", "usv2", "u_c"), "no component named 'boat'"),
])
def test_bad_connections_are_refused(conn, message):
    specs = [ComponentSpec("usv", built_fmu("USV")), ComponentSpec("usv2", built_fmu("USV"))]
    with pytest.raises(MasterError, match=message):
        Master(specs, [Connection(*conn)], step_size=H)


def test_real_to_boolean_connection_is_refused():
    specs = [ComponentSpec("usv", built_fmu("USV")), ComponentSpec("uav", built_fmu("UAV"))]
    with pytest.raises(MasterError, match="joins a real to a boolean"):
        Master(specs, [Connection("usv", "x", "uav", "launch")], step_size=H)


# ---- reset ---------------------------------------------------------------------------------------------


def rendezvous_master(**kwargs) -> tuple[Master, list[str]]:
    scenario = load_scenario(SCENARIOS / "rendezvous-paper.toml", {"duration": 60.0})
    master = scenario.master(**kwargs)
    names = [f"{c.name}.{v.name}" for c in scenario.components for v in describe(c.path).outputs()]
    return master, names


class Episodes:
    """Episodes of one master, with commands changing on the way (so a reset must restore inputs too).
    The reader and writer are made once and live through the resets, as an environment's do."""

    def __init__(self, master: Master, names: list[str]):
        master.start()
        self.reader = master.reader(names)
        self.writer = master.writer(["usv_0.psi_cmd", "usv_1.U_cmd", "uav_0.V_cmd", "uav_0.launch"])
        self.master = master

    def run(self, steps: int = 40) -> np.ndarray:
        rows = [self.reader.read().copy()]
        for k in range(steps):
            if k >= 5:
                self.writer.write([0.3 + 0.01 * k, 2.0, 22.0, 1.0])
            self.master.step()
            rows.append(self.reader.read().copy())
        return np.array(rows)


@pytest.mark.parametrize("strategy", ["snapshot", "reset", "reinstantiate"])
def test_reset_reproduces_the_first_episode_bit_for_bit(strategy):
    master, names = rendezvous_master(reset_strategy=strategy)
    with master:
        episodes = Episodes(master, names)
        first = episodes.run()
        master.reset()
        assert {c.strategy for c in master.components.values()} == {strategy}  # not silently replaced
        assert master.tick == 0 and master.time == 0.0
        second = episodes.run()
        master.reset()
        third = episodes.run()
    assert np.isfinite(first).all()
    np.testing.assert_array_equal(second, first)
    np.testing.assert_array_equal(third, first)


@pytest.mark.parametrize("strategy", ["snapshot", "reset", "reinstantiate"])
def test_reset_with_another_seed_changes_the_noise_only(strategy):
    master, names = rendezvous_master(reset_strategy=strategy)
    measured = [i for i, n in enumerate(names) if n.startswith("eddy.probe[") and n.endswith("].T")]
    truth = [i for i, n in enumerate(names) if n.endswith("].T_true")]
    with master:
        episodes = Episodes(master, names)
        first = episodes.run()
        master.reset(parameters={"eddy.seed": 2})
        reseeded = episodes.run()
        master.reset()  # back to the scenario's parameters
        again = episodes.run()
    assert (reseeded[:, measured] != first[:, measured]).mean() > 0.9
    np.testing.assert_array_equal(reseeded[:, truth], first[:, truth])
    np.testing.assert_array_equal(again, first)


def test_reset_strategies_agree_with_each_other():
    runs = []
    for strategy in ("snapshot", "reset", "reinstantiate"):
        master, names = rendezvous_master(reset_strategy=strategy)
        with master:
            episodes = Episodes(master, names)
            episodes.run()
            master.reset()
            runs.append(episodes.run())
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_unknown_reset_strategy_is_refused():
    with pytest.raises(MasterError, match="reset strategy must be one of"):
        Master([ComponentSpec("usv", built_fmu("USV"))], step_size=H, reset_strategy="reboot")


def test_reset_before_start_is_refused():
    with Master([ComponentSpec("usv", built_fmu("USV"))], step_size=H) as m, \
            pytest.raises(MasterError, match="start"):
        m.reset()


# ---- misuse --------------------------------------------------------------------------------------------


@pytest.fixture
def loop_master():
    with Master(loop_specs(("usv", "eddy")), loop_connections(), step_size=H) as m:
        m.start()
        yield m


def test_writing_an_input_fed_by_a_connection_is_refused(loop_master):
    with pytest.raises(MasterError, match=r"usv\.u_c is fed by a connection"):
        loop_master.writer(["usv.psi_cmd", "usv.u_c"])
    loop_master.writer(["usv.psi_cmd", "usv.U_cmd"])  # unconnected inputs are fine


@pytest.mark.parametrize("call", [
    lambda m: m.reader(["x"]),
    lambda m: m.writer(["psi_cmd"]),
    lambda m: m.get(["usv."]),
    lambda m: m.set({".x": 1.0}),
    lambda m: m.reset(parameters={"seed": 2}),
])
def test_names_without_a_component_are_refused_clearly(loop_master, call):
    with pytest.raises(MasterError, match="is not of the form component.variable"):
        call(loop_master)


def test_unknown_names_say_what_exists(loop_master):
    with pytest.raises(MasterError, match=r"no component named 'boat' \(have: usv, eddy\)"):
        loop_master.reader(["boat.x"])
    with pytest.raises(MasterError, match="has no variable 'speed'"):
        loop_master.get(["usv.speed"])


def test_readers_need_a_started_master():
    with Master(loop_specs(("usv", "eddy")), loop_connections(), step_size=H) as m:
        with pytest.raises(MasterError, match=r"start\(\) the master first"):
            m.reader(["usv.x"])
        m.start()
        with pytest.raises(MasterError, match="already started"):
            m.start()


def test_duplicate_component_names_are_refused():
    with pytest.raises(MasterError, match="two components are named 'usv'"):
        Master([ComponentSpec("usv", built_fmu("USV")), ComponentSpec("usv", built_fmu("USV"))], step_size=H)
