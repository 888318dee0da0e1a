"""A partner USV from another exporter: a Python class exported with pythonfmu, built here once per session.

It is our USV's model (fmus/usv/usv.c: Nomoto yaw with a heading autopilot, surge lag, x' = U cos psi + u_c,
heading counter-clockwise from east) as a partner would write it: its own names (east, north, hdg, stw,
hdg_sp, stw_sp, cur_e, cur_n, ...), degrees and knots, no units declared (pythonfmu cannot declare any), no
FMU-state support, and no yaw-rate, energy or charge outputs. The scenario maps its names with `aliases`
and says its units with `units`; seaair converts every value and parameter between its units and the
roles', so that swapped in for usv_1 of `rendezvous-paper` it sails the shipped USV's track. The same boat
declaring its units in its model description (as other exporters write them) converts the same way
without the scenario's `units`; a unit of the wrong quantity is refused by name; no unit at all is taken
to be the role's, with a one-line warning.
"""
from __future__ import annotations

import functools
import math
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import swapped_scenario

import seaair
from seaair import cli
from seaair.orchestrator.envs import make
from seaair.orchestrator.fmu import describe
from seaair.orchestrator.scenario import ScenarioError, load_scenario
from seaair.orchestrator.trace import read_trace
from seaair.orchestrator.units import UnitAssumedWarning
from seaair.reports.data import load_run
from seaair.reports.figures_run import metrics_pages

pytest.importorskip("pythonfmu", reason="pythonfmu is in the dev extra: pip install -c constraints.txt pythonfmu")

KNOT = 1852.0 / 3600.0  # m/s
BOAT = '''\
"""A partner's USV in degrees and knots: seaair's USV model (fmus/usv/usv.c) in another tool's terms."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

KNOT = 1852.0 / 3600.0  # m/s per knot
MAX_DT = 0.05           # s: RK4 sub-step


def wrap180(a):
    return (a + 180.0) % 360.0 - 180.0


class PartnerBoat(Fmi2Slave):
    author = "seaair tests"
    description = "Test fixture: a partner USV in degrees and knots (pythonfmu, no units declared)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # start values of its own, in its units: none is the shipped USV's
        self.east0, self.north0, self.hdg0, self.stw0 = 0.0, 0.0, 0.0, 3.0
        self.stw_min, self.stw_max, self.rot_max = 1.0, 5.0, 10.0
        self.T_yaw, self.K_hdg, self.T_surge = 1.0, 0.25, 5.0
        self.hdg_sp, self.stw_sp, self.cur_e, self.cur_n = 0.0, 3.0, 0.0, 0.0
        self.east = self.north = self.hdg = self.stw = 0.0
        self._s = [0.0] * 5  # east [m], north [m], heading [deg, unwrapped], rate of turn [deg/s], speed [kn]
        for name in ("east0", "north0", "hdg0", "stw0", "stw_min", "stw_max", "rot_max", "T_yaw", "K_hdg", "T_surge"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in ("hdg_sp", "stw_sp", "cur_e", "cur_n"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("east", "north", "hdg", "stw"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def _start(self):
        self._s = [self.east0, self.north0, self.hdg0, 0.0, self.stw0]
        self._outputs()

    def enter_initialization_mode(self):
        self._start()

    def exit_initialization_mode(self):
        self._start()

    def _outputs(self):
        e, n, h, _, u = self._s
        self.east, self.north, self.hdg, self.stw = e, n, wrap180(h), u

    def _rhs(self, s):
        _, _, h, r, u = s
        r_d = min(max(self.K_hdg * wrap180(self.hdg_sp - h), -self.rot_max), self.rot_max)
        u_target = min(max(self.stw_sp, self.stw_min), self.stw_max)
        c, v = math.cos(math.radians(h)), math.sin(math.radians(h))
        return [(u * c + self.cur_e) * KNOT, (u * v + self.cur_n) * KNOT, r, (r_d - r) / self.T_yaw,
                (u_target - u) / self.T_surge]

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / MAX_DT - 1e-9))
        dt = step_size / n
        s = self._s
        for _ in range(n):
            k1 = self._rhs(s)
            k2 = self._rhs([x + 0.5 * dt * k for x, k in zip(s, k1)])
            k3 = self._rhs([x + 0.5 * dt * k for x, k in zip(s, k2)])
            k4 = self._rhs([x + dt * k for x, k in zip(s, k3)])
            s = [x + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(s, k1, k2, k3, k4)]
            s[3] = min(max(s[3], -self.rot_max), self.rot_max)
        self._s = s
        self._outputs()
        return True
'''
# our usv role's names -> the boat's
ALIASES = {"psi_cmd": "hdg_sp", "U_cmd": "stw_sp", "u_c": "cur_e", "v_c": "cur_n", "x": "east", "y": "north",
           "psi": "hdg", "U": "stw", "x0": "east0", "y0": "north0", "psi0": "hdg0", "U0": "stw0",
           "U_min": "stw_min", "U_max": "stw_max", "r_max": "rot_max"}
# the boat's units, by its names (what `units` says, and what the declaring variant writes)
UNITS = {"hdg_sp": "deg", "hdg": "deg", "hdg0": "deg", "stw_sp": "kn", "stw": "kn", "stw0": "kn", "stw_min": "kn",
         "stw_max": "kn", "rot_max": "deg/s", "cur_e": "kn", "cur_n": "kn", "east": "m", "north": "m",
         "east0": "m", "north0": "m"}
# <BaseUnit> attributes of those units, as an FMI exporter writes them
DEFINITIONS = {"deg": {"rad": "1", "factor": repr(math.pi / 180.0)}, "kn": {"m": "1", "s": "-1", "factor": repr(KNOT)},
               "deg/s": {"s": "-1", "rad": "1", "factor": repr(math.pi / 180.0)}, "m": {"m": "1"}}
# The role's values usv_1 needs that rendezvous-paper leaves to the shipped FMU's start values, given in the
# role's units (m/s, rad/s) like every scenario value; the boat gets them in knots and degrees per second.
SHIPPED_LIMITS = {"usv_1.U0": 1.5, "usv_1.U_min": 0.5, "usv_1.U_max": 2.5, "usv_1.r_max": 0.17453292519943295}
# Largest distance [m] between the boat's and the shipped USV's usv_1 positions over the whole run. The two
# are the same equations with the same RK4 sub-step; the boat only holds its heading in degrees and its
# speed in knots, so the tracks differ by floating-point rounding of those conversions (about 1e-11 m over
# the run's 15 km), which the closed loop (planner, BeiDou float32 reports, link thresholds) could only
# amplify by flipping a discrete decision. 1 mm is far above that rounding and far below what any unit
# mistake does: a heading in degrees read as radians, or knots as m/s, is off by kilometres within minutes.
TRACK_TOLERANCE_M = 1e-3


# a shipped scenario with `component` swapped for the boat (conftest.swapped_scenario)
swapped = functools.partial(swapped_scenario, aliases=ALIASES, units=UNITS)


def with_units(boat: Path, dest: Path, units: dict[str, str]) -> Path:
    """The boat with `units` written into its model description (<UnitDefinitions> and unit="..."
    attributes), as an exporter that declares units writes them; the binary and resources unchanged."""
    with zipfile.ZipFile(boat) as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    root = ET.fromstring(members["modelDescription.xml"])
    defs = ET.Element("UnitDefinitions")
    for name in sorted(set(units.values())):
        ET.SubElement(ET.SubElement(defs, "Unit", name=name), "BaseUnit", DEFINITIONS[name])
    root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)  # FMI 2.0's order
    for var in root.iter("ScalarVariable"):
        if var.get("name") in units:
            var.find("Real").set("unit", units[var.get("name")])
    members["modelDescription.xml"] = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return dest


def usv_track(trace: Path, x: str = "x", y: str = "y") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = read_trace(trace).table("/fmu/usv_1")
    return table["time"], np.asarray(table[x]), np.asarray(table[y])


# ---- the boat, built once per session ----------------------------------------------------------------------


@pytest.fixture(scope="session")
def boat(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("boat-src")
    (src / "PartnerBoat.py").write_text(BOAT, encoding="utf-8")
    out = tmp_path_factory.mktemp("boat")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(src / "PartnerBoat.py"), "-d", str(out)],
                   check=True, capture_output=True, timeout=120, cwd=src)
    return out / "PartnerBoat.fmu"


@pytest.fixture(scope="session")
def declaring_boat(boat, tmp_path_factory) -> Path:
    return with_units(boat, tmp_path_factory.mktemp("declaring") / "PartnerBoat.fmu", UNITS)


def test_the_boat_is_another_exporters_fmu_without_units_state_or_optional_outputs(boat):
    info = describe(boat)
    assert info.generation_tool.startswith("PythonFMU") and info.fmi_version == "2.0"
    assert not info.units and all(v.unit is None for v in info.variables.values())
    assert not info.can_get_set_state and not info.can_serialize_state
    assert {"r", "energy_used", "soc"}.isdisjoint(info.variables)
    assert set(ALIASES.values()) <= set(info.variables)


# ---- seaair check ---------------------------------------------------------------------------------------------


def check(boat: Path, units: dict[str, str], capsys) -> tuple[int, str, str]:
    argv = ["check", str(boat), "--role", "usv", *(f"--alias={k}={v}" for k, v in ALIASES.items()),
            *(f"--unit={k}={v}" for k, v in units.items())]
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def row(out: str, variable: str) -> str:
    return next(line for line in out.splitlines() if line.split()[:1] == [variable])


def test_check_passes_with_aliases_and_units_and_shows_each_conversion(boat, capsys):
    rc, out, err = check(boat, UNITS, capsys)
    assert rc == 0 and "OK: PartnerBoat.fmu can play 'usv'" in out
    assert "deg (scenario)" in row(out, "psi") and "deg -> rad: x 0.0174533" in row(out, "psi")
    assert "kn -> m/s: x 0.514444" in row(out, "U") and "kn -> m/s: x 0.514444" in row(out, "U_min")
    assert "deg/s -> rad/s: x 0.0174533" in row(out, "r_max")
    assert "m -> m: none" in row(out, "x")
    for optional in ("r", "energy_used", "soc"):
        assert "optional, absent" in row(out, optional)
    assert err == ""  # every unit declared: no warning


def test_check_without_units_warns_once_naming_each_variable_and_the_unit_taken(boat, capsys):
    rc, out, err = check(boat, {}, capsys)
    assert rc == 0 and "none -> rad: assumed" in row(out, "psi")
    [line] = err.strip().splitlines()  # one line
    assert line.startswith("warning: no unit declared for hdg_sp (our psi_cmd) as rad, stw_sp (our U_cmd) as m/s")
    assert "hdg (our psi) as rad" in line and "rot_max (our r_max) as rad/s" in line and "--unit" in line


def test_check_refuses_a_unit_seaair_does_not_know_listing_those_it_does(boat, capsys):
    with pytest.raises(SystemExit, match=r"unknown unit 'furlong'; known units: 1, %, m, km, nmi, m/s, km/h, kn"):
        check(boat, {"hdg": "furlong"}, capsys)


# ---- mission 2 with the boat for usv_1 --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory, boat) -> dict[str, object]:
    tmp = tmp_path_factory.mktemp("runs")
    partner = swapped(tmp, "rendezvous-paper", "usv_1", boat, name="rendezvous-partner", parameters=SHIPPED_LIMITS)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitAssumedWarning)  # every unit declared
        scenario = load_scenario(partner)
    return {"scenario": scenario, "path": partner,
            "shipped": seaair.run("rendezvous-paper", policy="planner", trace=tmp / "shipped.mcap"),
            "partner": seaair.run(partner, policy="planner", trace=tmp / "partner.mcap")}


def test_rendezvous_with_the_boat_reads_all_usvs_under_the_planner(runs):
    result = runs["partner"]
    assert (result.status, result.error) == ("ok", None)
    assert result.metrics["usvs_read"] == 3 and result.metrics["success"]
    assert result.metrics["read_times_s"] == runs["shipped"].metrics["read_times_s"]


def test_the_boats_track_matches_the_shipped_usvs(runs):
    t0, x0, y0 = usv_track(runs["shipped"].trace)
    t1, x1, y1 = usv_track(runs["partner"].trace, "east", "north")  # recorded by the boat's own names
    assert np.array_equal(t0, t1) and t0[-1] > 10_000.0
    assert np.hypot(np.diff(x0), np.diff(y0)).sum() > 10_000.0  # it sailed, over 10 km
    assert np.hypot(x1 - x0, y1 - y0).max() < TRACK_TOLERANCE_M
    # and its heading, in degrees, is the shipped USV's in radians
    psi0 = read_trace(runs["shipped"].trace).table("/fmu/usv_1")["psi"]
    hdg = read_trace(runs["partner"].trace).table("/fmu/usv_1")["hdg"]
    assert np.abs(np.radians(hdg) - psi0).max() < 1e-9


def test_the_scenario_gives_role_units_and_the_boat_gets_its_own(runs):
    scenario = runs["scenario"]
    spec = scenario.component("usv_1")
    assert spec.given["U_min"] == 0.5 and spec.parameters["U_min"] == pytest.approx(0.5 / KNOT)
    assert spec.given["psi0"] == 0.5191 and spec.parameters["psi0"] == pytest.approx(math.degrees(0.5191))
    assert spec.parameters["r_max"] == pytest.approx(10.0)  # deg/s
    assert spec.parameters["x0"] == 20000.0  # metres both
    assert scenario.parameter("usv_1", "U_max") == 2.5
    # a connection to a unit only the scenario declares carries the conversion: m/s into knots
    [u_c] = [c for c in scenario.connections if (c.end_element, c.end_connector) == ("usv_1", "u_c")]
    assert u_c.factor == pytest.approx(1.0 / KNOT) and u_c.suppress_unit_conversion
    assert scenario.resolved()["components"]["usv_1"]["units"] == UNITS


def test_the_env_derives_the_yaw_rate_and_knows_what_the_boat_cannot_tell(runs):
    env = make(load_scenario(runs["path"], {"duration": 600.0}))
    try:
        assert env.derived_r == ["usv_1"]
        assert env.unavailable == {"usv_0": {}, "usv_1": {"energy_used": "usv_1 has no output energy_used",
                                                          "soc": "usv_1 has no output soc"},
                                   "usv_2": {}}
        _, infos = env.reset(seed=0)
        state = infos["usv_1"]["state"]
        assert state["r"] == 0.0 and math.isnan(state["energy_used"]) and math.isnan(state["soc"])
        env.vehicles["usv_1"].psi_cmd = state["psi"] + 0.5  # turn
        env.write_commands()
        h, last = env.scenario.step_size, state["psi"]
        rates = []
        for _ in range(5):  # read at every step, as mission 2 does: each step's mean rate
            env.master.step()
            psi = env.usv_state()["usv_1"]["psi"]
            rates.append(env.usv_state()["usv_1"]["r"])  # read twice at one time: the same rate
            assert rates[-1] == pytest.approx((psi - last) / h, rel=1e-12)
            last = psi
        assert all(r > 0.0 for r in rates)  # counter-clockwise, as commanded
    finally:
        env.close()


# ---- units declared by the FMU itself, or wrongly ----------------------------------------------------------------


def test_units_the_fmu_declares_convert_the_same_way_without_the_scenarios(tmp_path, boat, declaring_boat):
    info = describe(declaring_boat)
    assert info.variables["hdg"].unit == "deg" and info.units["kn"].factor == pytest.approx(KNOT)
    said = swapped(tmp_path, "rendezvous-paper", "usv_1", boat, name="said", parameters=SHIPPED_LIMITS)
    declared = swapped(tmp_path, "rendezvous-paper", "usv_1", declaring_boat, name="declared",
                       parameters=SHIPPED_LIMITS, units=None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitAssumedWarning)  # the FMU declares them: nothing assumed
        a, b = load_scenario(said), load_scenario(declared)
    for ours in ALIASES:
        assert a.unit_conversion("usv_1", ours) == b.unit_conversion("usv_1", ours), ours
    assert a.component("usv_1").parameters == b.component("usv_1").parameters
    short = {"duration": 1800.0}
    tracks = [usv_track(seaair.run(p, policy="planner", sets=short, trace=tmp_path / f"{p.stem}.mcap").trace,
                        "east", "north") for p in (said, declared)]
    assert all(np.array_equal(u, v) for u, v in zip(*tracks))  # the same numbers, exactly


def test_a_declared_unit_of_the_wrong_quantity_is_refused_naming_the_variable(tmp_path, boat, capsys):
    wrong = with_units(boat, tmp_path / "wrong" / "PartnerBoat.fmu", {**UNITS, "hdg": "m"})
    path = swapped(tmp_path, "rendezvous-paper", "usv_1", wrong, name="wrong", parameters=SHIPPED_LIMITS,
                   units=None)
    with pytest.raises(ScenarioError, match=r"usv_1 \(PartnerBoat.fmu\) as usv: psi \(as hdg\): unit m does not "
                                            r"measure rad"):
        load_scenario(path)
    rc, _, err = check(wrong, {}, capsys)
    assert rc == 1 and "psi (as hdg): unit m does not measure rad" in err
    # the same mistake in the scenario's units
    path = swapped(tmp_path, "rendezvous-paper", "usv_1", boat, name="wrong-units", parameters=SHIPPED_LIMITS,
                   units={**UNITS, "hdg": "m"})
    with pytest.raises(ScenarioError, match=r"psi \(as hdg\): unit m does not measure rad \(the scenario's units\)"):
        load_scenario(path)


def test_the_scenarios_units_name_known_units_and_the_fmus_variables(tmp_path, boat):
    path = swapped(tmp_path, "rendezvous-paper", "usv_1", boat, name="furlong", parameters=SHIPPED_LIMITS,
                   units={"hdg": "furlong"})
    with pytest.raises(ScenarioError, match=r"key 'components.usv_1.units.hdg': expected a unit name, one of 1, %, "
                                            r"m, km, nmi, m/s, km/h, kn, .*, deg, "):
        load_scenario(path)
    path = swapped(tmp_path, "rendezvous-paper", "usv_1", boat, name="ours", parameters=SHIPPED_LIMITS,
                   units={"psi": "deg"})
    with pytest.raises(ScenarioError, match=r"key 'components.usv_1.units.psi': expected a variable of "
                                            r"PartnerBoat.fmu, by the FMU's name; 'psi' is our name for 'hdg'"):
        load_scenario(path)


def test_a_scenario_without_units_warns_once_in_one_line(tmp_path, boat):
    path = swapped(tmp_path, "rendezvous-paper", "usv_1", boat, name="bare", parameters=SHIPPED_LIMITS, units=None)
    with pytest.warns(UnitAssumedWarning) as record:
        load_scenario(path)
    [warning] = record
    message = str(warning.message)
    assert "\n" not in message and message.startswith("usv_1 (PartnerBoat.fmu) as usv: no unit declared for ")
    assert "hdg (our psi) as rad" in message and "stw (our U) as m/s" in message
    assert "[components.usv_1] units" in message


# ---- mission 1: a partner without energy or charge outputs ------------------------------------------------------


def test_a_mission_1_run_completes_and_its_report_says_which_metrics_are_unavailable(tmp_path, boat):
    path = swapped(tmp_path, "isotherm-paper", "usv_0", boat, name="isotherm-partner", parameters={},
                   aliases={**ALIASES, "K_psi": "K_hdg"})
    result = seaair.run(path, policy="contour", trace=tmp_path / "m1.mcap")
    assert (result.status, result.error) == ("ok", None)
    assert result.metrics["energy_wh"] is None
    assert result.metrics["metrics_unavailable"] == {"energy_wh": "usv_0 has no output energy_used"}
    assert math.isfinite(result.metrics["cross_track_mean_m"])  # the rest is there
    shipped = seaair.run("isotherm-paper", policy="contour", trace=tmp_path / "m1-shipped.mcap")
    assert result.metrics["cross_track_mean_m"] == pytest.approx(shipped.metrics["cross_track_mean_m"], rel=1e-6)
    [page] = metrics_pages(load_run(read_trace(result.trace)), None)
    texts = [t.get_text() for t in page.texts] + [t.get_text() for ax in page.axes for t in ax.texts]
    assert any("Not available: energy used (usv_0 has no output energy_used)" in t for t in texts)
    assert not any("metrics_unavailable" in t or "metrics unavailable" in t for t in texts)  # not a table row
