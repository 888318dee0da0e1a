"""UAV: cruise energy at best-range speed, the round trip, an empty battery, speed and acceleration limits."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_helpers import fmu_instance

OUT = ["x", "y", "V", "phase", "distance", "energy_used", "soc", "range_left"]
ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED, EMPTY = range(6)
V_MIN, V_MAX, A_MAX, E_VTOL = 12.0, 28.0, 1.0, 20.0  # defaults


def finished(sample) -> bool:
    return sample["phase"] >= LANDED


def fly(uav_fmu, start, steps=12_000, h=1.0, inputs=None, until=finished):
    with fmu_instance(uav_fmu, {"launch": True, **start}) as uav:
        return uav.record(OUT, steps, h, inputs=inputs, until=until)


def wing_borne(run) -> np.ndarray:
    """Samples in cruise flight: outbound or inbound and not hovering down onto the ship."""
    return ((run["phase"] == OUTBOUND) | (run["phase"] == INBOUND)) & (run["V"] > 0)


def cruise_wh_per_km(uav_fmu, speed: float) -> float:
    run = fly(uav_fmu, {"V_cmd": speed}, steps=2000, until=None)
    steady = (run["time"] >= 300.0) & (run["phase"] == OUTBOUND)
    assert np.allclose(run["V"][steady], speed, rtol=1e-9)
    slope = np.polyfit(run["distance"][steady], run["energy_used"][steady], 1)[0]
    return slope * 1000.0


def test_cruise_at_the_best_range_speed_of_20_m_per_s_costs_2_5_wh_per_km(uav_fmu):
    assert cruise_wh_per_km(uav_fmu, 20.0) == pytest.approx(2.5, rel=1e-6)


@pytest.mark.parametrize("speed", [15.0, 25.0])
def test_cruise_slower_or_faster_than_best_range_speed_costs_more_per_km(uav_fmu, speed):
    c1, c2 = 0.01125, 1800.0
    expected = (c1 * speed**3 + c2 / speed) / speed / 3.6  # Wh/km
    assert cruise_wh_per_km(uav_fmu, speed) == pytest.approx(expected, rel=1e-6)
    assert expected > 2.5


def test_100_km_out_and_back_lands_on_the_ship_with_energy_left(uav_fmu):
    start = {"V_cmd": 20.0, "x0": 1000.0, "y0": -2000.0, "heading": 0.5}
    run = fly(uav_fmu, start)
    last = {k: v[-1] for k, v in run.items()}
    assert last["phase"] == LANDED
    assert (last["x"], last["y"]) == (pytest.approx(1000.0, abs=1e-6), pytest.approx(-2000.0, abs=1e-6))
    assert last["distance"] == pytest.approx(200e3, abs=50.0)
    along = (run["x"] - 1000.0) * math.cos(0.5) + (run["y"] + 2000.0) * math.sin(0.5)
    assert np.max(along) == pytest.approx(100e3, abs=25.0)  # turned back at range_out
    # two vertical manoeuvres plus 200 km at 2.5 Wh/km (and a little for accelerating to 20 m/s)
    assert last["energy_used"] == pytest.approx(2 * E_VTOL + 200 * 2.5, rel=0.005)
    assert last["energy_used"] < 600.0 and last["soc"] > 0.05
    # the phases run in order: on deck, take-off, outbound, inbound, landed
    assert list(dict.fromkeys(run["phase"].astype(int))) == [ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED]


def test_a_too_small_battery_ends_the_flight_in_phase_5(uav_fmu):
    e_bat = 100.0
    run = fly(uav_fmu, {"V_cmd": 20.0, "E_bat": e_bat}, until=None, steps=2500)
    empty = run["phase"] == EMPTY
    assert empty[-1]
    first = np.argmax(empty)
    assert np.all(empty[first:]), "an empty battery is final"
    assert np.all(run["energy_used"][first:] == e_bat) and np.all(run["soc"][first:] == 0.0)
    assert np.all(run["V"][first:] == 0.0) and np.all(run["range_left"][first:] == 0.0)
    # (100 Wh - 20 Wh for take-off) / 2.5 Wh/km: it came down after about 32 km
    assert run["distance"][-1] == pytest.approx(32e3, rel=0.01)
    assert np.all(run["energy_used"] <= e_bat)


def _speed_schedule(uav):
    """Above V_max, then below V_min, then the best-range speed."""
    return {"V_cmd": 45.0 if uav.time < 200 else 5.0 if uav.time < 400 else 20.0}


def test_airspeed_stays_within_V_min_and_V_max_when_flying(uav_fmu):
    run = fly(uav_fmu, {}, steps=2400, h=0.25, inputs=_speed_schedule, until=None)
    flying = wing_borne(run)
    assert np.all((run["V"][flying] >= V_MIN) & (run["V"][flying] <= V_MAX))
    assert np.max(run["V"]) == pytest.approx(V_MAX, rel=1e-9)  # the limits were reached, not just respected
    assert np.min(run["V"][flying & (run["time"] > 300)]) == pytest.approx(V_MIN, rel=1e-9)
    assert np.all(run["V"][~flying] == 0.0)  # on deck and in vertical flight


@pytest.mark.parametrize("a_max", [A_MAX, 0.3])
def test_acceleration_never_exceeds_a_max(uav_fmu, a_max):
    h = 0.25
    run = fly(uav_fmu, {"a_max": a_max}, steps=2400, h=h, inputs=_speed_schedule, until=None)
    flying = wing_borne(run)
    both = flying[1:] & flying[:-1]
    accel = np.diff(run["V"])[both] / h
    assert np.max(np.abs(accel)) <= a_max * (1 + 1e-9)
    assert np.max(accel) == pytest.approx(a_max, rel=1e-9)  # speeding up and slowing down hit the limit
    assert np.min(accel) == pytest.approx(-a_max, rel=1e-9)


def test_turn_back_heads_home_early_and_lands_on_the_ship(uav_fmu):
    def turn_back_after_20_minutes(uav):
        return {"turn_back": uav.time >= 1200.0}

    run = fly(uav_fmu, {"V_cmd": 20.0}, inputs=turn_back_after_20_minutes)
    turned = np.argmax(run["phase"] == INBOUND)
    assert run["time"][turned] == pytest.approx(1201.0)  # inbound from the step the flag was set on
    assert np.all(run["phase"][:turned] <= OUTBOUND)
    along = np.max(run["x"])  # heading 0: along the course is +x
    assert along == pytest.approx(20.0 * (1200.0 - 60.0), rel=0.01)
    assert along < 0.25 * 100e3
    assert run["phase"][-1] == LANDED
    assert (run["x"][-1], run["y"][-1]) == (pytest.approx(0.0, abs=1e-6), pytest.approx(0.0, abs=1e-6))
    assert run["energy_used"][-1] < 0.3 * 600.0
