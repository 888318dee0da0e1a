"""A partner UAV from another exporter: a Python class exported with pythonfmu, built here once per session.

It is our UAV's model (fmus/uav/uav.c: a VTOL round trip, a speed loop, cruise power P = c1 V^3 + c2 / V) as a
partner would write it: its own names (east, north, tas, spd_sp, go, rtb, used, batt, ...), km/h, kWh, km,
degrees and percent, no units declared, no FMU state, no acceleration limit, and a power model and take-off of
its own that no parameter tells of. A mission needs to know some of that (the cruise power for best-range speed,
the battery reserve and the bounds; the landing energy for the reserve; the take-off time and acceleration model
for the planner): the scenario states it in the component's `model` table, in the role's units; only the
missions read those values, and the FMU gets none of them ([parameters] stays what the FMU gets, so a value
cannot go unseen by it). What is missing is refused before the run, all of it in one error.
Swapped for uav_0 of rendezvous-paper, or for one of fleet-24's UAVs, with what it does not say stated as the
shipped UAV's values, it flies the shipped UAV's flight to the last bit.
"""
from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import swapped_scenario

import seaair
from seaair import cli
from seaair.agents.evaluate import run_episode
from seaair.agents.policy import load_policy
from seaair.orchestrator.envs import make
from seaair.orchestrator.fmu import describe
from seaair.orchestrator.scenario import ScenarioError, load_scenario
from seaair.orchestrator.trace import read_trace

pytest.importorskip("pythonfmu", reason="pythonfmu is in the dev extra: pip install -c constraints.txt pythonfmu")

PLANE = '''\
"""A partner's VTOL UAV in km/h, kWh, km and degrees: seaair's UAV model (fmus/uav/uav.c) in another tool's terms."""
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

KMH = 1.0 / 3.6          # m/s per km/h
MAX_DT = 0.25            # s: RK4 sub-step, as the shipped UAV
# Its own power model and take-off, fixed inside: no parameter tells a mission of them.
C1, C2, MASS, ETA, T_SPEED = 0.01125, 1800.0, 15.0, 0.7, 2.0
T_VTOL, E_VTOL = 60.0, 20.0  # s, Wh
ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED, EMPTY = range(6)


class PartnerPlane(Fmi2Slave):
    author = "seaair tests"
    description = "Test fixture: a partner VTOL UAV in km/h, kWh, km and degrees (pythonfmu, no units declared)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.home_e, self.home_n, self.course, self.leg = 0.0, 0.0, 0.0, 50.0
        self.spd_min, self.spd_max, self.cap = 40.0, 100.0, 0.5
        self.spd_sp, self.go, self.rtb = 72.0, False, False
        self.east = self.north = self.tas = self.flown = self.used = 0.0
        self.batt, self.mode = 100.0, ON_DECK
        for name in ("home_e", "home_n", "course", "leg", "spd_min", "spd_max", "cap"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("spd_sp", causality=Fmi2Causality.input))
        for name in ("go", "rtb"):
            self.register_variable(Boolean(name, causality=Fmi2Causality.input))
        for name in ("east", "north", "tas", "flown", "used", "batt"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self.register_variable(Integer("mode", causality=Fmi2Causality.output))

    def _start(self):
        self._s = [self.home_e, self.home_n, 0.0, 0.0, 0.0]  # x, y [m], V [m/s], distance [m], energy [Wh]
        self._mode, self._hdg, self._vtol_done, self._landing = ON_DECK, math.radians(self.course), 0.0, False
        self._outputs()

    def enter_initialization_mode(self):
        self._start()

    def exit_initialization_mode(self):
        self._start()

    def _rhs(self, s):
        V = s[2]
        lo, hi = self.spd_min * KMH, self.spd_max * KMH
        a = (min(max(self.spd_sp * KMH, lo), hi) - V) / T_SPEED  # no acceleration limit
        return [V * math.cos(self._hdg), V * math.sin(self._hdg), a, V,
                (C1 * V ** 3 + C2 / V + MASS * V * max(a, 0.0) / ETA) / 3600.0]

    def _rk4(self, dt):
        s = self._s
        k1 = self._rhs(s)
        k2 = self._rhs([x + 0.5 * dt * k for x, k in zip(s, k1)])
        k3 = self._rhs([x + 0.5 * dt * k for x, k in zip(s, k2)])
        k4 = self._rhs([x + dt * k for x, k in zip(s, k3)])
        self._s = [x + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(s, k1, k2, k3, k4)]

    def _vertical(self, dt):
        used = min(dt, T_VTOL - self._vtol_done)
        self._s[4] += E_VTOL * used / T_VTOL
        self._vtol_done += used
        if self._vtol_done < T_VTOL:
            return False
        self._vtol_done = 0.0
        return True

    def _substep(self, dt):
        s = self._s
        if self._mode == ON_DECK and self.go:
            self._mode = TAKE_OFF
        elif self._mode == TAKE_OFF and self._vertical(dt):
            self._mode, s[2] = OUTBOUND, self.spd_min * KMH
        elif self._mode == OUTBOUND:
            c = math.radians(self.course)
            if self.rtb or (s[0] - self.home_e) * math.cos(c) + (s[1] - self.home_n) * math.sin(c) >= self.leg * 1e3:
                self._mode = INBOUND
            else:
                self._hdg = c
                self._rk4(dt)
        elif self._mode == INBOUND:
            if self._landing:
                if self._vertical(dt):
                    self._mode = LANDED
            else:
                dist = math.hypot(self.home_e - s[0], self.home_n - s[1])
                if dist <= s[2] * dt:
                    s[0], s[1], s[3], s[2], self._landing = self.home_e, self.home_n, s[3] + dist, 0.0, True
                else:
                    self._hdg = math.atan2(self.home_n - s[1], self.home_e - s[0])
                    self._rk4(dt)
        s = self._s
        if TAKE_OFF <= self._mode <= INBOUND and s[4] >= self.cap * 1e3:
            s[4], s[2], self._mode = self.cap * 1e3, 0.0, EMPTY

    def _outputs(self):
        x, y, V, d, e = self._s
        self.east, self.north, self.tas, self.flown, self.used = x, y, V / KMH, d / 1e3, e / 1e3
        self.batt, self.mode = max(0.0, 100.0 * (1.0 - e / (self.cap * 1e3))), self._mode

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / MAX_DT - 1e-9))
        for _ in range(n):
            self._substep(step_size / n)
        self._outputs()
        return True
'''
# our uav role's names -> the plane's
ALIASES = {"V_cmd": "spd_sp", "launch": "go", "turn_back": "rtb", "x": "east", "y": "north", "V": "tas",
           "phase": "mode", "energy_used": "used", "soc": "batt", "distance": "flown", "x0": "home_e",
           "y0": "home_n", "heading": "course", "range_out": "leg", "V_min": "spd_min", "V_max": "spd_max",
           "E_bat": "cap"}
# the plane's units, by its names
UNITS = {"spd_sp": "km/h", "tas": "km/h", "spd_min": "km/h", "spd_max": "km/h", "used": "kWh", "cap": "kWh",
         "batt": "%", "flown": "km", "leg": "km", "course": "deg", "east": "m", "north": "m", "home_e": "m",
         "home_n": "m"}
# The shipped UAV's limits, in the role's units (the plane's own start values differ): [parameters]
LIMITS = {"V_min": 12.0, "V_max": 28.0, "E_bat": 600.0, "range_out": 100e3}
# What the missions need that the plane has no parameter for, as its model has it (its C1, C2, MASS, ETA, T_VTOL,
# E_VTOL; no acceleration limit: the shipped UAV's largest a_max, with which it flies the same): `model`
MISSION = {"return_home": True, "c1": 0.01125, "c2": 1800.0, "E_vtol": 20.0}
PLAN = {"t_vtol": 60.0, "a_max": 100.0, "m": 15.0, "eta": 0.7}
TRACK_TOLERANCE_M = 1e-3  # as the partner boat's (test_partner_pythonfmu.py): far below any unit mistake


def limits(uav: str, **changes: float) -> dict[str, float]:
    return {f"{uav}.{k}": v for k, v in {**LIMITS, **changes}.items()}


swapped = functools.partial(swapped_scenario, aliases=ALIASES, units=UNITS)


@pytest.fixture(scope="session")
def plane(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("plane-src")
    (src / "PartnerPlane.py").write_text(PLANE, encoding="utf-8")
    out = tmp_path_factory.mktemp("plane")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(src / "PartnerPlane.py"), "-d", str(out)],
                   check=True, capture_output=True, timeout=120, cwd=src)
    return out / "PartnerPlane.fmu"


def test_the_plane_is_another_exporters_fmu_that_tells_nothing_of_its_power_or_take_off(plane):
    info = describe(plane)
    assert info.generation_tool.startswith("PythonFMU") and info.fmi_version == "2.0"
    assert all(v.unit is None for v in info.variables.values()) and not info.can_get_set_state
    assert set(ALIASES.values()) <= set(info.variables)
    assert {*MISSION, *PLAN, "range_left"}.isdisjoint(info.variables)


def test_check_plays_the_plane_as_a_uav_and_says_where_the_parameters_it_lacks_go(plane, capsys):
    argv = ["check", str(plane), "--role", "uav", *(f"--alias={k}={v}" for k, v in ALIASES.items()),
            *(f"--unit={k}={v}" for k, v in UNITS.items())]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "OK: PartnerPlane.fmu can play 'uav'." in out
    assert ("Parameters it has no variable for (return_home, return_x, return_y, c1, c2, t_vtol, E_vtol, a_max, m, "
            "eta): a mission that reads one takes it from the scenario, [components.NAME] model") in out


def test_a_plane_that_tells_nothing_is_refused_before_the_run_with_everything_it_lacks(tmp_path, plane):
    bare = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="bare", parameters=limits("uav_0"))
    with pytest.raises(ScenarioError) as err:
        make(load_scenario(bare))
    msg = str(err.value)
    assert msg.startswith(f"{bare}: 4 parameters that the mission needs have no value")
    for name in MISSION:
        assert f"component uav_0 (PartnerPlane.fmu): no value for parameter '{name}'" in msg
        assert f'set "uav_0.{name}"' in msg
    assert "the battery reserve's landing energy" in msg
    # the mission runs with those; the planner needs more, and names it all at once too
    env = make(load_scenario(swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="mission",
                                     parameters=limits("uav_0"), model=MISSION)))
    env.reset(seed=0)
    with pytest.raises(ScenarioError, match="4 parameters that the mission needs") as err:
        load_policy("planner", env).reset(env)
    assert all(f'set "uav_0.{name}"' in str(err.value) for name in PLAN)
    env.close()


def test_what_the_scenario_states_of_the_plane_the_missions_read_and_the_fmu_never_gets(tmp_path, plane):
    path = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="stated", parameters=limits("uav_0"),
                   model={**MISSION, **PLAN})
    spec = load_scenario(path).component("uav_0")
    assert spec.given["c1"] == 0.01125 and spec.given["return_home"] is True
    assert {*MISSION, *PLAN}.isdisjoint(spec.parameters)  # nothing of it reaches the FMU
    assert spec.parameters["V_min"] == pytest.approx(43.2) and spec.parameters["E_bat"] == pytest.approx(0.6)
    assert spec.parameters["heading"] == pytest.approx(np.degrees(-1.373400766945016))


@pytest.mark.parametrize(("model", "expected"), [
    ({"c1": "fast"}, r"key 'components.uav_0.model': expected a table of our parameter name = the value"),
    ({"E_vtol": True}, r"key 'components.uav_0.model.E_vtol': expected a number, in Wh, got True"),
    ({"return_home": 1.0}, r"key 'components.uav_0.model.return_home': expected true or false, got 1.0"),
    ({"c1": 0.0}, r"key 'components.uav_0.model.c1': expected a value > 0 \(the uav's c1: no FMU checks it\), got 0"),
    ({"eta": 1.5}, r"key 'components.uav_0.model.eta': expected a value > 0 and <= 1"),
    ({"c3": 1.0}, r"key 'components.uav_0.model.c3': expected a parameter of the uav role \(x0, y0, heading"),
    ({"range_left": 1.0}, r"key 'components.uav_0.model.range_left': expected a parameter of the uav role"),
    # one the FMU has goes to the FMU: [parameters], where the FMU gets it (the plane's V_min is spd_min)
    ({"V_min": 12.0}, r"key 'components.uav_0.model.V_min': expected a parameter that PartnerPlane.fmu has no "
                      r"variable for \(it has 'spd_min': set \"uav_0.V_min\" in \[parameters\]\)"),
])
def test_a_model_value_is_a_parameter_of_the_role_that_the_fmu_lacks(tmp_path, plane, model, expected):
    path = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="bad", parameters=limits("uav_0"),
                   model=model)
    with pytest.raises(ScenarioError, match=expected):
        load_scenario(path)


def test_a_parameter_the_fmu_lacks_is_still_refused_in_parameters(tmp_path, plane):
    # [parameters] sets the FMU's variables: a role's parameter it has not is no value for the missions there
    path = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="odd", parameters={"uav_0.c1": 0.01})
    with pytest.raises(ScenarioError, match=r"key 'parameters.uav_0.c1': expected a variable of PartnerPlane.fmu"):
        load_scenario(path)


@pytest.fixture(scope="module")
def flights(tmp_path_factory, plane) -> dict[str, seaair.RunResult]:
    tmp = tmp_path_factory.mktemp("flights")
    partner = swapped(tmp, "rendezvous-paper", "uav_0", plane, name="rendezvous-plane",
                      parameters=limits("uav_0"), model={**MISSION, **PLAN})
    return {"shipped": seaair.run("rendezvous-paper", policy="planner", trace=tmp / "shipped.mcap",
                                  sets={"uav_0.a_max": PLAN["a_max"]}),
            "partner": seaair.run(partner, policy="planner", trace=tmp / "partner.mcap")}


def uav_track(trace: Path, uav: str, x: str, y: str, energy: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = read_trace(trace).table(f"/fmu/{uav}")
    return np.asarray(table[x]), np.asarray(table[y]), np.asarray(table[energy])


def test_the_plane_flies_the_shipped_uavs_flight_in_its_own_units(flights):
    shipped, partner = flights["shipped"], flights["partner"]
    assert (partner.status, partner.error) == ("ok", None) and partner.metrics["success"]
    assert partner.metrics["read_times_s"] == shipped.metrics["read_times_s"]
    assert partner.metrics["uav_energy_wh"] == pytest.approx(shipped.metrics["uav_energy_wh"], rel=1e-12)
    x0, y0, e0 = uav_track(shipped.trace, "uav_0", "x", "y", "energy_used")
    x1, y1, e1 = uav_track(partner.trace, "uav_0", "east", "north", "used")  # by the plane's own names
    assert np.hypot(np.diff(x0), np.diff(y0)).sum() > 20_000.0  # it flew
    assert np.hypot(x1 - x0, y1 - y0).max() < TRACK_TOLERANCE_M
    assert np.allclose(1000.0 * e1, e0, rtol=1e-12, atol=1e-9)  # kWh, the shipped UAV's Wh


def test_a_fleet_flies_the_plane_beside_the_shipped_uavs(tmp_path, plane):
    path = swapped(tmp_path, "fleet-24", "uav_1", plane, name="fleet-plane",
                   parameters=limits("uav_1"), model={**MISSION, **PLAN})
    sets = {"duration": 10800.0}
    shipped = seaair.run("fleet-24", policy="planner", trace=tmp_path / "shipped.mcap",
                         sets={**sets, "uav_1.a_max": PLAN["a_max"]})
    partner = seaair.run(path, policy="planner", trace=tmp_path / "partner.mcap", sets=sets)
    assert (partner.status, partner.error) == ("ok", None)
    assert partner.metrics["usvs_read"] == shipped.metrics["usvs_read"] > 0
    x0, y0, e0 = uav_track(shipped.trace, "uav_1", "x", "y", "energy_used")
    x1, y1, e1 = uav_track(partner.trace, "uav_1", "east", "north", "used")
    assert e0[-1] > 100.0 and np.hypot(x1 - x0, y1 - y0).max() < TRACK_TOLERANCE_M
    assert np.allclose(1000.0 * e1, e0, rtol=1e-12, atol=1e-9)


def test_the_battery_reserve_lands_the_plane_on_its_stated_landing_energy(tmp_path, plane):
    """300 Wh and an early take-off that cannot wait (test_env_rendezvous's reserve test): the contour hybrid
    would fly on until the battery is empty. The plane states no acceleration model, so the reserve takes none
    (checked at every step); its landing energy it must state: a reserve counting none lands too short."""
    path = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="reserve",
                   parameters=limits("uav_0", E_bat=300.0), model=MISSION)
    env = make(load_scenario(path), launch_time=7200.0, launch_hold_max=0.0)
    m = run_episode(env, load_policy("contour", env), 1)
    assert [e[1] for e in env.pop_events()].count("reserve_return") == 1
    assert m["uav_landed"] and not m["uav_battery_empty"] and 0.0 < m["uav_energy_left_wh"] < 0.15 * 300.0, m
    env.close()
    # without the reserve the landing energy is not needed (the bounds count none), and the battery empties
    path = swapped(tmp_path, "rendezvous-paper", "uav_0", plane, name="no-reserve",
                   parameters=limits("uav_0", E_bat=300.0), model={k: v for k, v in MISSION.items() if k != "E_vtol"})
    off = make(load_scenario(path), launch_time=7200.0, launch_hold_max=0.0, battery_reserve=False)
    m = run_episode(off, load_policy("contour", off), 1)
    assert m["uav_battery_empty"] and not m["uav_reserve_return"], m
    off.close()
