"""Bad parameters and NaN inputs are refused with fmi2Error and a logged reason; nothing aborts."""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException
from fmu_helpers import FMI2_ERROR, FmuInstance, fmu_instance

NAN = float("nan")


def assert_refused(inst, raised, *words: str) -> None:
    """fmi2Error, with one logged error message that names what was wrong."""
    assert raised.value.status == FMI2_ERROR
    errors = inst.errors()
    assert errors, "an error must be logged"
    assert all(w in errors[-1] for w in words), errors


def assert_fmu_still_works(fmu) -> None:
    with fmu_instance(fmu) as inst:
        names = inst.names("output", "Real")
        for _ in range(10):
            inst.step(1.0)
        assert all(math.isfinite(v) for v in inst.get(names))
        assert inst.errors() == []


def test_a_negative_speed_limit_is_refused_naming_U_min(usv_fmu):
    with fmu_instance(usv_fmu, initialize=False) as usv:
        with pytest.raises(FMICallException) as raised:
            usv.set({"U_min": -1.0})
        assert_refused(usv, raised, "U_min", "-1")
    assert_fmu_still_works(usv_fmu)


def test_inconsistent_speed_limits_are_refused_on_leaving_initialization(usv_fmu):
    with fmu_instance(usv_fmu, {"U_min": 2.0, "U_max": 1.0}, initialize=False) as usv:
        usv.slave.setupExperiment(startTime=0.0)
        usv.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as raised:
            usv.slave.exitInitializationMode()
        assert_refused(usv, raised, "U_min", "U_max")
    assert_fmu_still_works(usv_fmu)


@pytest.mark.parametrize("axis", ["a", "b"])
def test_a_zero_semi_axis_is_refused_on_leaving_initialization(eddy_fmu, axis):
    with fmu_instance(eddy_fmu, {axis: 0.0}, initialize=False) as eddy:  # 0 is within the declared min
        eddy.slave.setupExperiment(startTime=0.0)
        eddy.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as raised:
            eddy.slave.exitInitializationMode()
        assert_refused(eddy, raised, "semi-axes", f"{axis} = 0")
        with pytest.raises(FMICallException):  # and it does not step
            eddy.slave.doStep(0.0, 1.0)
    assert_fmu_still_works(eddy_fmu)


def test_a_negative_semi_axis_is_refused_when_set(eddy_fmu):
    with fmu_instance(eddy_fmu, initialize=False) as eddy:
        with pytest.raises(FMICallException) as raised:
            eddy.set({"b": -150.0})
        assert_refused(eddy, raised, "b = -150")
    assert_fmu_still_works(eddy_fmu)


def test_a_too_small_uav_speed_range_is_refused_on_leaving_initialization(uav_fmu):
    with fmu_instance(uav_fmu, {"V_min": 0.0}, initialize=False) as uav:
        uav.slave.setupExperiment(startTime=0.0)
        uav.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as raised:
            uav.slave.exitInitializationMode()
        assert_refused(uav, raised, "V_min")
    assert_fmu_still_works(uav_fmu)


NAN_INPUTS = [
    ("usv", "psi_cmd"),
    ("usv", "U_cmd"),
    ("usv", "u_c"),
    ("eddy", "probe[1].x"),
    ("eddy", "probe[8].y"),
    ("uav", "V_cmd"),
]


@pytest.mark.parametrize(("model", "name"), NAN_INPUTS, ids=[f"{m}-{n}" for m, n in NAN_INPUTS])
def test_a_nan_input_during_stepping_is_refused_naming_the_input(request, model, name):
    fmu = request.getfixturevalue(f"{model}_fmu")
    with fmu_instance(fmu, {"launch": True} if model == "uav" else None) as inst:
        outputs = inst.names("output", "Real")
        for _ in range(20):
            inst.step(0.5)
        before = inst.get(outputs)
        with pytest.raises(FMICallException) as raised:
            inst.set({name: NAN})
        assert_refused(inst, raised, name, "NaN")
        assert inst.get(outputs) == before  # the NaN never reached the model
        with pytest.raises(FMICallException):  # an instance in error does not step on
            inst.step(0.5)
        inst.reset()  # but fmi2Reset brings it back
        inst.initialize()
        inst.step(0.5)
        assert all(math.isfinite(v) for v in inst.get(outputs))
    assert_fmu_still_works(fmu)


def test_a_nan_parameter_is_refused_before_initialization(eddy_fmu):
    with fmu_instance(eddy_fmu, initialize=False) as eddy:
        with pytest.raises(FMICallException) as raised:
            eddy.set({"theta": NAN})
        assert_refused(eddy, raised, "theta", "NaN")
    assert_fmu_still_works(eddy_fmu)


def test_a_parameter_cannot_be_changed_after_initialization(usv_fmu):
    with fmu_instance(usv_fmu) as usv:
        with pytest.raises(FMICallException) as raised:
            usv.set({"U_max": 2.0})
        assert_refused(usv, raised, "U_max", "fixed after initialization")
    assert_fmu_still_works(usv_fmu)


def test_a_step_from_the_wrong_time_or_of_non_positive_size_is_refused(usv_fmu):
    with fmu_instance(usv_fmu) as usv:
        with pytest.raises(FMICallException) as raised:
            usv.slave.doStep(5.0, 1.0)  # the FMU is at t = 0
        assert_refused(usv, raised, "communication point")
    with fmu_instance(usv_fmu) as usv:
        with pytest.raises(FMICallException) as raised:
            usv.slave.doStep(0.0, 0.0)
        assert_refused(usv, raised, "step size")
    assert_fmu_still_works(usv_fmu)


def test_a_wrong_guid_fails_to_instantiate_with_a_logged_reason(usv_fmu):
    inst = FmuInstance(usv_fmu)
    inst.slave.guid = "{00000000-0000-0000-0000-000000000000}"
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            inst.instantiate()
        assert any("GUID" in text for text in inst.errors()), inst.messages
    finally:
        inst.free()
    assert_fmu_still_works(usv_fmu)
