"""Hostile numbers: no FMU call returns fmi2OK with a non-finite output.

Subnormal, huge, NaN and out-of-range parameters, inputs and step sizes are refused with fmi2Error and a
logged message that names the variable (or the step size) and what is accepted; an output that would still
not be finite is refused naming the output; and a USV whose speed and yaw rate decay to zero does not
slow down in the subnormal numbers (they are flushed to exactly zero).
"""
from __future__ import annotations

import math
import statistics
import time

import pytest
from fmpy.fmi1 import FMICallException
from fmu_helpers import FMI2_ERROR, fmu_instance

from seaair.orchestrator.fmu import FmuError, Instance, describe

NAN, INF = float("nan"), float("inf")
DENORMAL = 1e-320


def assert_refused(inst, raised, *words: str) -> str:
    """fmi2Error with a logged error naming each of `words`; returns the last message."""
    assert raised.value.status == FMI2_ERROR
    errors = inst.errors()
    assert errors, "an error must be logged"
    assert all(w in errors[-1] for w in words), errors
    return errors[-1]


def refused_on_exit(inst, start_time: float = 0.0):
    """Leave initialization (the start values were accepted when set); returns the raised error."""
    inst.slave.setupExperiment(startTime=start_time)
    inst.slave.enterInitializationMode()
    with pytest.raises(FMICallException) as raised:
        inst.slave.exitInitializationMode()
    return raised


def assert_all_finite(inst) -> None:
    values = inst.get(inst.names("output", "Real"))
    assert all(math.isfinite(v) for v in values), values


# ---- parameters -------------------------------------------------------------------------------------------

PARAMETERS_REFUSED_ON_EXIT = [
    # (model, parameter, value, words in the message)
    ("eddy", "a", DENORMAL, ["a = ", "accepted range [1, 1e+07] m"]),
    ("eddy", "b", 1e-300, ["b = 1e-300", "accepted range [1, 1e+07] m"]),
    ("usv", "T_surge", 1e-320, ["T_surge = ", "accepted range [0.05, 1000] s"]),
    ("usv", "T_yaw", 0.01, ["T_yaw = 0.01", "accepted range [0.05, 100] s"]),
    ("usv", "E_bat", DENORMAL, ["E_bat = ", "strictly positive and not subnormal"]),
    ("usv", "K_psi", 0.0, ["K_psi = 0", "strictly positive"]),
    ("uav", "eta", 0.0, ["eta = 0", "strictly positive"]),
    ("uav", "t_vtol", DENORMAL, ["t_vtol = ", "strictly positive"]),
    ("uav", "c2", 1e-9, ["c2 = 1e-09", "accepted range [1e-06, inf] W.m/s"]),
]


@pytest.mark.parametrize(("model", "name", "value", "words"), PARAMETERS_REFUSED_ON_EXIT,
                         ids=[f"{m}-{n}={v:g}" for m, n, v, _ in PARAMETERS_REFUSED_ON_EXIT])
def test_a_tiny_or_subnormal_divisor_is_refused_on_leaving_initialization(request, model, name, value, words):
    fmu = request.getfixturevalue(f"{model}_fmu")
    with fmu_instance(fmu, {name: value}, initialize=False) as inst:  # within the declared min (0): accepted
        message = assert_refused(inst, refused_on_exit(inst), *words)
        assert message.startswith("invalid parameter: ")
        with pytest.raises(FMICallException):  # and it does not step
            inst.slave.doStep(0.0, 1.0)


def test_every_invalid_parameter_is_reported_at_once(usv_fmu):
    with fmu_instance(usv_fmu, {"T_yaw": 0.0, "T_surge": 0.01, "E_bat": 0.0, "U_min": 3.0}, initialize=False) as usv:
        assert refused_on_exit(usv).value.status == FMI2_ERROR
        errors = usv.errors()
        for name in ("T_yaw = 0", "T_surge = 0.01", "E_bat = 0", "U_min = 3 > U_max = 2.5"):
            assert sum(name in e for e in errors) == 1, (name, errors)


PARAMETERS_REFUSED_WHEN_SET = [
    ("eddy", "a", NAN, ["a = NaN"]),
    ("eddy", "wiggle_omega", INF, ["wiggle_omega = +inf"]),
    ("usv", "T_yaw", NAN, ["T_yaw = NaN"]),
    ("uav", "c1", -INF, ["c1 = -inf"]),
    ("eddy", "a", 1e8, ["a = 1e+08", "declared range [0, 1e+07] m"]),
    ("eddy", "x0", 1e308, ["x0 = 1e+308", "declared range [-1e+09, 1e+09] m"]),
    ("eddy", "wiggle_omega", 1e300, ["wiggle_omega = 1e+300", "[-10, 10] rad/s"]),
    ("usv", "psi0", -1e300, ["psi0 = -1e+300", "[-1e+09, 1e+09] rad"]),
    ("uav", "return_y", 2e9, ["return_y = 2e+09", "[-1e+09, 1e+09] m"]),
]


@pytest.mark.parametrize(("model", "name", "value", "words"), PARAMETERS_REFUSED_WHEN_SET,
                         ids=[f"{m}-{n}={v:g}" for m, n, v, _ in PARAMETERS_REFUSED_WHEN_SET])
def test_a_non_finite_or_out_of_range_parameter_is_refused_when_set(request, model, name, value, words):
    fmu = request.getfixturevalue(f"{model}_fmu")
    with fmu_instance(fmu, initialize=False) as inst:
        with pytest.raises(FMICallException) as raised:
            inst.set({name: value})
        assert_refused(inst, raised, "fmi2SetReal", *words)


# ---- inputs -----------------------------------------------------------------------------------------------

INPUTS_REFUSED = [
    ("eddy", "probe[1].x", 1e308, ["probe[1].x = 1e+308", "declared range [-1e+09, 1e+09] m"]),
    ("eddy", "probe[8].y", -1.5e9, ["probe[8].y = -1.5e+09", "[-1e+09, 1e+09] m"]),
    ("usv", "u_c", 1e308, ["u_c = 1e+308", "[-10, 10] m/s"]),
    ("usv", "psi_cmd", 1e300, ["psi_cmd = 1e+300", "[-1e+09, 1e+09] rad"]),
]


@pytest.mark.parametrize(("model", "name", "value", "words"), INPUTS_REFUSED,
                         ids=[f"{m}-{n}={v:g}" for m, n, v, _ in INPUTS_REFUSED])
def test_an_input_beyond_its_bound_is_refused_and_never_reaches_the_model(request, model, name, value, words):
    fmu = request.getfixturevalue(f"{model}_fmu")
    with fmu_instance(fmu) as inst:
        outputs = inst.names("output", "Real")
        inst.step(1.0)
        before = inst.get(outputs)
        with pytest.raises(FMICallException) as raised:
            inst.set({name: value})
        assert_refused(inst, raised, *words)
        assert inst.get(outputs) == before
    with fmu_instance(fmu, {name: math.copysign(1e9, value) if "probe" in name or "psi" in name else 10.0}) as inst:
        inst.step(1.0)  # the bound itself is accepted, and its outputs are finite
        assert_all_finite(inst)


# ---- step sizes -------------------------------------------------------------------------------------------

BAD_STEPS = [
    (1e308, "is larger than the maximum"),
    (1e6 * (1 + 1e-15), "is larger than the maximum"),
    (INF, "is larger than the maximum"),
    (NAN, "must be positive"),
    (-1.0, "must be positive"),
    (DENORMAL, "is subnormal"),
]


@pytest.mark.parametrize("model", ["usv", "eddy", "uav"])
@pytest.mark.parametrize(("h", "why"), BAD_STEPS, ids=[f"h={h:g}" for h, _ in BAD_STEPS])
def test_a_step_size_out_of_range_is_refused_naming_the_accepted_range(request, model, h, why):
    fmu = request.getfixturevalue(f"{model}_fmu")
    with fmu_instance(fmu, {"launch": True} if model == "uav" else None) as inst:
        inst.step(1.0)
        outputs = inst.names("output", "Real")
        before = inst.get(outputs)
        with pytest.raises(FMICallException) as raised:
            inst.slave.doStep(1.0, h)
        assert_refused(inst, raised, "communication step size h = ", why, "accepted: 2.22507e-308 s <= h <= 1e+06 s")
        assert inst.get(outputs) == before  # refused before anything was computed
        assert inst.slave.getRealStatus(2) == 1.0  # fmi2LastSuccessfulTime: still 1 s


@pytest.mark.parametrize(("t0", "h"), [(1e6, 1e-300), (1e6, 1e-11), (0.0, None)])
def test_a_step_too_small_to_advance_the_time_is_refused(usv_fmu, t0, h):
    with fmu_instance(usv_fmu, initialize=False) as usv:
        usv.initialize(start_time=t0)
        if h is None:  # t > 0 reached by stepping: at t = 0.5, 1e-17 s is under half an ulp
            usv.step(0.5)
            h = 1e-17
        t = usv.time
        with pytest.raises(FMICallException) as raised:
            usv.slave.doStep(t, h)
        assert_refused(usv, raised, f"h = {h:g} s", "too small to advance", "t + h == t")


def test_the_largest_accepted_step_gives_finite_outputs(uav_fmu):
    with fmu_instance(uav_fmu, {"launch": True}) as uav:
        uav.step(1e6)  # 4e6 substeps: out, back, landed
        assert_all_finite(uav)
        assert uav["phase"] == 4


def test_the_orchestrator_instance_raises_fmu_error_with_the_logged_message(usv_fmu):
    inst = Instance(describe(usv_fmu), "usv_0")
    try:
        inst.instantiate()
        inst.enter_initialization(0.0)
        inst.exit_initialization()
        inst.do_step(0.0, 1.0)
        with pytest.raises(FmuError) as raised:
            inst.do_step(1.0, 1e308)
        assert raised.value.status == FMI2_ERROR
        assert any("communication step size h = 1e+308 s is larger than the maximum" in m
                   for m in raised.value.messages), raised.value.messages
    finally:
        inst.free()


# ---- outputs: the last line of defence --------------------------------------------------------------------

# Valid parameters, but at t = 1e300 the drifting centre is 1e301 m away: (x / a)^2 overflows.
FAR_FUTURE = {"drift_u": 10.0}


def test_an_output_that_would_not_be_finite_is_refused_on_leaving_initialization(eddy_fmu):
    with fmu_instance(eddy_fmu, FAR_FUTURE, initialize=False) as eddy:
        message = assert_refused(eddy, refused_on_exit(eddy, start_time=1e300),
                                 "fmi2ExitInitializationMode at t = 1e+300 s",
                                 "output probe[1].T = -inf is not finite", "more outputs")
        assert "the FMU keeps its values from before" in message
        assert_all_finite(eddy)  # what a master reads for diagnosis is not the NaN
        with pytest.raises(FMICallException):
            eddy.slave.doStep(1e300, 1.0)


def test_an_output_that_would_be_nan_is_refused_when_read_in_initialization_mode(eddy_fmu):
    with fmu_instance(eddy_fmu, {**FAR_FUTURE, "v_max": 0.5}, initialize=False) as eddy:
        eddy.slave.setupExperiment(startTime=1e300)
        eddy.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as raised:
            eddy.get(["probe[1].u"])
        assert_refused(eddy, raised, "fmi2GetReal at t = 1e+300 s", "is not finite")
    with fmu_instance(eddy_fmu, FAR_FUTURE, initialize=False) as eddy:  # a finite time: all finite
        eddy.initialize(start_time=1e6)
        eddy.step(1.0)
        assert_all_finite(eddy)


# ---- subnormal slowdown of the USV ------------------------------------------------------------------------

def test_the_usv_speed_and_yaw_rate_decay_to_exact_zero_not_into_subnormals(usv_fmu):
    # heading settles (the error rounds to zero, r decays), then the battery empties (U decays)
    with fmu_instance(usv_fmu, {"psi0": 0.5, "psi_cmd": 0.0, "E_bat": 10.0}) as usv:
        for _ in range(100):
            usv.step(100.0)
        r, speed, sog, soc = usv.get(["r", "U", "sog", "soc"])
    assert soc == 0.0
    assert (r, speed, sog) == (0.0, 0.0, 0.0), (r, speed, sog)  # not stuck at a subnormal such as 5e-324


# Steps of H = 10 s (200 RK4 substeps) so that the model, not the Python call, dominates the cost. E_bat lasts
# the N_STEPS * H = 30000 s of the 'before' runs at the default 1.5 m/s (0.028 Wh/s) and is empty at about
# 32000 s; by AFTER, U has decayed over 1600 surge time constants: without flushing, into the subnormals,
# where it stays (its RK4 increments round to zero).
H, N_STEPS, REPEATS, E_BAT, AFTER = 10.0, 3000, 5, 900.0, 40000.0


def per_step_costs(fmu) -> tuple[list[float], list[float]]:
    """Process CPU time per fmi2DoStep of H before and after the battery empties:
    REPEATS runs of N_STEPS each, interleaved, each from a saved FMU state."""
    with fmu_instance(fmu, {"E_bat": E_BAT}) as usv:
        full = usv.get_state()
        usv.record(["soc"], N_STEPS, H)
        assert usv["soc"] > 0.0, "the battery must last the 'before' runs"
        while usv.time < AFTER:
            usv.step(100.0)
        assert usv["soc"] == 0.0
        empty = usv.get_state()

        def cost(saved) -> float:
            usv.set_state(saved)
            start = time.process_time()
            for _ in range(N_STEPS):
                usv.step(H)
            return (time.process_time() - start) / N_STEPS

        before, after = [], []
        for _ in range(REPEATS):
            before.append(cost(full))
            after.append(cost(empty))
        return before, after


def test_a_usv_step_costs_no_more_after_its_battery_empties(usv_fmu):
    before, after = per_step_costs(usv_fmu)
    ratio = statistics.median(after) / statistics.median(before)
    assert ratio <= 1.5, f"per-step cost after / before the battery empties = {ratio:.2f} ({before} / {after})"
