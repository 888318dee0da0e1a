"""FMU state: get/set and (de)serialize replay runs bit for bit; reset restarts; instances are independent."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmu_helpers import FMI2_ERROR, fmu_instance


@dataclass(frozen=True)
class Scenario:
    """A run that exercises an FMU's dynamics: start values and inputs that change every step."""

    start: dict
    h: float
    inputs: object  # FmuInstance -> dict of input values
    other_start: dict = field(default_factory=dict)  # a second, different configuration


def _usv_inputs(usv):
    t = usv.time
    return {"psi_cmd": 2.0 * math.sin(0.03 * t), "U_cmd": 1.5 + math.sin(0.1 * t),
            "u_c": 0.2 * math.cos(0.01 * t)}


def _eddy_inputs(eddy):
    t = eddy.time
    return {f"probe[{k}].{axis}": 300.0 + 100.0 * k * math.cos(0.02 * t + k) if axis == "x"
            else 200.0 + 30.0 * k * math.sin(0.03 * t - k) for k in range(1, 9) for axis in "xy"}


def _uav_inputs(uav):
    t = uav.time
    return {"launch": t >= 5.0, "V_cmd": 20.0 + 6.0 * math.sin(0.01 * t), "turn_back": t >= 400.0}


SCENARIOS = {
    "USV": Scenario({"psi0": 0.4, "U0": 1.0, "T_yaw": 2.0, "K_psi": 0.1}, 0.5, _usv_inputs, {"psi0": -1.0}),
    "Eddy": Scenario({"profile": 2, "v_max": 0.3, "noise_std": 0.7, "seed": 9, "wiggle_amp": 0.2,
                      "wiggle_omega": 0.05, "drift_u": -0.05}, 1.0, _eddy_inputs,
                     {"noise_std": 0.3, "seed": 2}),
    "UAV": Scenario({"heading": 1.0, "range_out": 5e3, "E_bat": 400.0}, 1.0, _uav_inputs, {"heading": -2.0}),
}


@pytest.fixture(params=SCENARIOS.keys())
def case(request):
    return request.getfixturevalue(f"{request.param.lower()}_fmu"), SCENARIOS[request.param]


def outputs(inst) -> list[str]:
    return [v.name for v in inst.md.modelVariables if v.causality == "output"]


def run(inst, scenario: Scenario, steps: int) -> np.ndarray:
    """Every output after each of `steps` steps, as one array (compared with np.array_equal: bit for bit)."""
    series = inst.record(outputs(inst), steps, scenario.h, inputs=scenario.inputs)
    return np.column_stack(list(series.values()))


def test_restoring_a_saved_state_replays_the_same_trajectory_bit_for_bit(case):
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as inst:
        run(inst, scenario, 150)
        saved = inst.get_state()
        first = run(inst, scenario, 300)
        inst.set_state(saved)
        again = run(inst, scenario, 300)
        inst.set_state(saved)  # a state can be restored more than once
        third = run(inst, scenario, 300)
        inst.free_state(saved)
    assert np.array_equal(first, again) and np.array_equal(first, third)
    assert not np.array_equal(first[0], first[-1]), "the scenario should move the FMU"


def test_serialized_state_round_trips_into_the_same_and_a_second_instance(case):
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as inst, fmu_instance(fmu, scenario.other_start) as other:
        run(inst, scenario, 150)
        state, time = inst.get_state()
        blob = inst.slave.serializeFMUstate(state)
        inst.slave.freeFMUstate(state)
        first = run(inst, scenario, 300)

        restored = inst.slave.deSerializeFMUstate(blob)
        inst.set_state((restored, time))
        again = run(inst, scenario, 300)
        inst.slave.freeFMUstate(restored)

        run(other, scenario, 20)  # elsewhere, with other parameters
        moved = other.slave.deSerializeFMUstate(blob)
        other.set_state((moved, time))
        elsewhere = run(other, scenario, 300)
        other.slave.freeFMUstate(moved)
    assert isinstance(blob, bytes) and len(blob) > 0
    assert np.array_equal(first, again)
    assert np.array_equal(first, elsewhere)


@pytest.mark.parametrize("garbage", [b"", b"not an FMU state", "right-size"],
                         ids=["empty", "short", "right-size"])
def test_deserializing_garbage_bytes_is_an_error_not_a_crash(case, garbage):
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as inst:
        state, _ = inst.get_state()
        size = len(inst.slave.serializeFMUstate(state))
        inst.free_state((state, 0.0))
        if garbage == "right-size":
            garbage = np.random.default_rng(1).integers(0, 256, size, dtype=np.uint8).tobytes()
        with pytest.raises(FMICallException) as raised:
            inst.slave.deSerializeFMUstate(garbage)
        assert raised.value.status == FMI2_ERROR
        assert any("fmi2DeSerializeFMUstate" in text for text in inst.errors()), inst.messages
    with fmu_instance(fmu, scenario.start) as fresh:  # the process, and the FMU, go on
        assert run(fresh, scenario, 10).shape[0] == 11


def test_an_instance_in_error_can_be_restored_from_a_state_saved_before(case):
    """FMI 2.0 (section 2.1.3): after fmi2Error, fmi2SetFMUstate may restart from an earlier state."""
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as inst:
        run(inst, scenario, 50)
        saved = inst.get_state()
        first = run(inst, scenario, 100)
        with pytest.raises(FMICallException):
            inst.slave.deSerializeFMUstate(b"garbage")
        with pytest.raises(FMICallException):  # the instance is in the error state: no stepping
            inst.step(scenario.h)
        inst.set_state(saved)
        again = run(inst, scenario, 100)
        inst.free_state(saved)
    assert np.array_equal(first, again)


def test_reset_and_reinitialization_give_the_outputs_of_a_fresh_instance(case):
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as fresh:
        expected = run(fresh, scenario, 200)
    with fmu_instance(fmu, scenario.other_start) as inst:
        run(inst, scenario, 120)  # a different run first
        inst.reset()
        inst.set(scenario.start)
        inst.initialize()
        after_reset = run(inst, scenario, 200)
    assert np.array_equal(expected, after_reset)


def test_reset_restores_the_start_values_of_the_model_description(case):
    fmu, scenario = case
    with fmu_instance(fmu, {**scenario.start, **scenario.other_start}) as inst:
        run(inst, scenario, 10)
        inst.reset()
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        names = [v.name for v in inst.md.modelVariables if v.causality in ("parameter", "input")]
        values = inst.get(names)
    for name, value in zip(names, values, strict=True):
        v = inst.variables[name]
        expected = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}[v.type](v.start)
        assert value == expected, name


def test_two_instances_in_one_process_do_not_interfere(case):
    fmu, scenario = case
    with fmu_instance(fmu, scenario.start) as alone:
        a_alone = run(alone, scenario, 200)
    with fmu_instance(fmu, scenario.other_start) as alone:
        b_alone = run(alone, scenario, 200)
    with fmu_instance(fmu, scenario.start) as a, fmu_instance(fmu, scenario.other_start) as b:
        names = outputs(a)
        rows_a, rows_b = [a.get(names)], [b.get(names)]
        for _ in range(200):  # interleaved: a step of one, then a step of the other
            a.set(scenario.inputs(a))
            a.step(scenario.h)
            b.set(scenario.inputs(b))
            b.step(scenario.h)
            rows_a.append(a.get(names))
            rows_b.append(b.get(names))
    assert np.array_equal(np.array(rows_a, dtype=float), a_alone[:, 1:])
    assert np.array_equal(np.array(rows_b, dtype=float), b_alone[:, 1:])
    assert not np.array_equal(a_alone, b_alone)
