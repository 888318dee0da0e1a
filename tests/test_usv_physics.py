"""USV: kinematics, Nomoto yaw with rate limit, heading autopilot, surge limits and battery drain."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_helpers import fmu_instance

STATE = ["x", "y", "psi", "r", "U", "sog", "cog", "energy_used", "soc"]
R_MAX = math.radians(10.0)  # default yaw-rate limit
H = 0.1


def test_straight_run_covers_speed_times_time(usv_fmu):
    psi0, speed, t_end = 0.3, 1.5, 100.0
    start = {"x0": 10.0, "y0": -20.0, "psi0": psi0, "U0": speed, "U_cmd": speed, "psi_cmd": psi0}
    with fmu_instance(usv_fmu, start) as usv:
        run = usv.record(STATE, round(t_end / H), H)
    assert run["time"][-1] == pytest.approx(t_end)
    assert run["x"][-1] == pytest.approx(10.0 + speed * t_end * math.cos(psi0), abs=1e-9)
    assert run["y"][-1] == pytest.approx(-20.0 + speed * t_end * math.sin(psi0), abs=1e-9)
    assert np.allclose(run["psi"], psi0, atol=1e-12)
    assert np.allclose(run["sog"], speed) and np.allclose(run["cog"], psi0)


def _fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """Least-squares circle (Kasa fit): centre, radius and the RMS distance of the points from it."""
    a = np.column_stack([x, y, np.ones_like(x)])
    (d, e, f), *_ = np.linalg.lstsq(a, x**2 + y**2, rcond=None)
    cx, cy = d / 2, e / 2
    radius = math.sqrt(f + cx**2 + cy**2)
    rms = float(np.sqrt(np.mean((np.hypot(x - cx, y - cy) - radius) ** 2)))
    return cx, cy, radius, rms


def test_saturated_yaw_rate_traces_a_circle_of_radius_speed_over_r_max(usv_fmu):
    speed = 1.5
    with fmu_instance(usv_fmu, {"U0": speed, "U_cmd": speed}) as usv:

        def quarter_turn_ahead(usv):  # the autopilot asks for more than r_max, always
            return {"psi_cmd": usv["psi"] + math.pi / 2}

        run = usv.record(STATE, round(80.0 / H), H, inputs=quarter_turn_ahead)
    steady = run["time"] >= 20.0  # ~20 yaw time constants: r has reached r_max
    assert np.allclose(run["r"][steady], R_MAX, rtol=1e-6)
    assert np.all(run["r"] <= R_MAX * (1 + 1e-12))
    cx, cy, radius, rms = _fit_circle(run["x"][steady], run["y"][steady])
    assert radius == pytest.approx(speed / R_MAX, rel=1e-4)
    assert rms < 1e-4 * radius
    # counter-clockwise (r > 0): the centre lies to port of the initial heading +x
    assert cy > 0


def test_current_adds_its_drift_to_the_displacement(usv_fmu):
    u_c, v_c, t_end = 0.3, -0.2, 120.0
    start = {"psi0": 1.0, "psi_cmd": -0.5, "U0": 1.0, "U_cmd": 2.0}
    with fmu_instance(usv_fmu, start) as still:
        calm = still.record(STATE, round(t_end / H), H)
    with fmu_instance(usv_fmu, {**start, "u_c": u_c, "v_c": v_c}) as drifting:
        current = drifting.record(STATE, round(t_end / H), H)
    t = current["time"]
    assert np.allclose(current["x"] - calm["x"], u_c * t, atol=1e-9)
    assert np.allclose(current["y"] - calm["y"], v_c * t, atol=1e-9)
    # speed through water and heading are those of calm water; over ground the current adds in
    assert np.array_equal(current["U"], calm["U"]) and np.array_equal(current["psi"], calm["psi"])
    vx = current["U"] * np.cos(current["psi"]) + u_c
    vy = current["U"] * np.sin(current["psi"]) + v_c
    assert np.allclose(current["sog"], np.hypot(vx, vy)) and np.allclose(current["cog"], np.arctan2(vy, vx))


@pytest.mark.parametrize(
    ("U_cmd", "limit"),
    [(10.0, "U_max"), (-3.0, "U_min"), (0.0, "U_min")],
    ids=["above-U_max", "negative", "below-U_min"],
)
def test_speed_command_beyond_the_limits_saturates(usv_fmu, U_cmd, limit):
    limits = {"U_min": 0.8, "U_max": 2.2}
    with fmu_instance(usv_fmu, {**limits, "U0": 1.5, "U_cmd": U_cmd}) as usv:
        run = usv.record(STATE, round(100.0 / H), H)  # 20 surge time constants
    assert np.all(run["U"] >= limits["U_min"] - 1e-12) and np.all(run["U"] <= limits["U_max"] + 1e-12)
    assert run["U"][-1] == pytest.approx(limits[limit], abs=1e-6)


def test_yaw_rate_never_exceeds_r_max_in_either_direction(usv_fmu):
    r_max = 0.1
    with fmu_instance(usv_fmu, {"r_max": r_max, "T_yaw": 2.0, "K_psi": 1 / 8}) as usv:

        def zigzag(usv):  # set-point swings 3 rad to alternating sides every 40 s
            return {"psi_cmd": 1.5 if (usv.time // 40.0) % 2 == 0 else -1.5}

        run = usv.record(STATE, round(240.0 / H), H, inputs=zigzag)
    assert np.max(np.abs(run["r"])) <= r_max * (1 + 1e-12)
    assert np.max(run["r"]) == pytest.approx(r_max, rel=1e-4)
    assert np.min(run["r"]) == pytest.approx(-r_max, rel=1e-4)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["port", "starboard"])
def test_heading_autopilot_settles_on_a_90_degree_step_without_overshoot(usv_fmu, sign):
    target = sign * math.pi / 2
    with fmu_instance(usv_fmu, {"psi0": 0.0, "psi_cmd": target}) as usv:
        run = usv.record(STATE, round(120.0 / H), H)
    error = sign * (target - run["psi"])  # > 0 while still turning towards the set-point
    assert np.min(error) >= -1e-9, "heading passed the set-point"
    settled = run["time"] >= 30.0
    assert np.all(np.abs(error[settled]) <= math.radians(0.5))
    assert abs(error[-1]) < 1e-6


@pytest.mark.parametrize("speed", [0.5, 1.5, 2.5])
def test_energy_used_grows_at_hotel_plus_cubic_propulsion_power(usv_fmu, speed):
    p_hotel, c_prop, e_bat = 20.0, 24.0, 5000.0  # the defaults
    start = {"U0": speed, "U_cmd": speed, "psi_cmd": 0.0}
    with fmu_instance(usv_fmu, start) as usv:
        run = usv.record(STATE, round(200.0 / H), H)
    rate = (p_hotel + c_prop * speed**3) / 3600.0  # Wh/s
    assert np.allclose(run["energy_used"], rate * run["time"], rtol=1e-12, atol=1e-12)
    assert np.allclose(run["soc"], 1.0 - run["energy_used"] / e_bat, rtol=1e-12)
