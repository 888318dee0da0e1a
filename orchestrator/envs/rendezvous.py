"""Mission 2: sea-air rendezvous (the paper's section 4).

The UAV takes off from its mother ship at `launch_time`, flies its fixed course, turns back as soon as
every USV's data has been read (at range_out at the latest) and lands. A USV is read once the UAV has been
within d_max long enough to move its data volume at the link rate; then it is done and leaves `agents`.
When the UAV lands or its battery empties, the mission is over for everyone.
The UAV's flight plan may hold its take-off (`hold_launch`, up to launch_hold_max after launch_time): it
cannot loiter once wing-borne, so a planner spends on deck the time the USVs still need. The battery
reserve (every controller gets it): once the energy left is no more than the way home at best-range speed
times 1 + battery_reserve plus the landing, the UAV abandons the reads it has not done, turns home and flies
there at best-range speed whatever its speed action says (event "reserve_return"; a block of steps ends
no later than the step the rule fires). The metrics' lower bounds are link-aware (orchestrator.envs.bounds).

Actions in [-1, 1]: a USV gives [heading change (x heading_range_deg), speed (U_min..U_max)], the UAV
[speed (V_min..V_max)]. The paper's hybrid fills each USV's heading from a mission-1 controller and lets
MADDPG choose speeds; that composition lives in agents/, helped by infos[usv]["heading_obs"] (mission 1's
onboard observation) and infos[usv]["sensor"].
Communication: "ideal" (everyone knows everyone's state) or "beidou" (others' states only as decoded
short-message reports every beidou_period; observations carry the report's age).
Observations: "paper" = eq. 33, the three USV-UAV distances / d_scale; "full" (default) adds, for a USV,
its along- and cross-course position, the UAV's along-course position, own speed, time, UAV phase and
charge, own data left and the age of what it knows; for the UAV the same over all USVs; "mission" adds to
"full" what a scenario family varies and every agent knows from the plan before the mission (PLAN_SCALES):
the time to the planned launch (negative after it), the battery capacity, the radio range and the BeiDou
period, so one policy can act on a whole family.
Rewards: "paper" = eq. 37 (shared): 1 while an unread USV is within d_max, else -lambda1 * sum of unread
distances [km] - lambda2 * (V_t - V_{t-1}) [m/s]; "paper-local" = eqs. 35-36 per agent; "shaped"
(default, shared): +10 per USV read, +5 for landing with all read, -10 per USV unread at the end,
-crash_penalty if the battery empties, and minus:
  energy_weight x the change of the UAV's energy account, over the battery capacity;
  efficiency_weight x the UAV's cruise energy beyond what its distance takes at best-range speed, over the
    battery capacity (between decisions in wing-borne flight);
  speed_penalty x the change of the UAV's speed action;
  approach_weight x the change of each unread USV's distance from the UAV's course, over d_scale.
The energy account and the approach term are potentials (an episode's sum is their change from start to
end), so credit comes at once. The energy account (home_energy, default) is the energy used plus what the way
home from where the UAV is takes at best-range speed, zero on deck and after landing: each kilometre flown
out is charged at once (out and back) instead of only as the UAV flies home (with discounting, the energy used
alone made slow, far flights look cheap). The approach term pays a USV for sailing towards the course, where
its isotherm meets the UAV's path and it is read when the UAV comes by.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
from gymnasium import spaces

from ..sampling import Beyond, Block, Differs, Within
from ..scenario import Scenario, ScenarioError
from ..units import RoleReader, RoleWriter
from .actions import action_speed
from .base import MissionEnv, UsvState
from .bounds import CURRENT_MAX, Aircraft, Bounds, Course, Reach, Track, flight_bounds
from .comms import BeidouNetwork, BeidouSchedule, DataLink, Report, decode, encode
from .geometry import clamp, cross_track
from .metrics import TrackingMetrics
from .reserve import drain_rate, energy_model, margin_left, steps_before
from .sensing import SensorSummary, onboard_observation, sensor_info
from .settings import RendezvousSettings

UAV_OUTPUTS = ("x", "y", "V", "phase", "energy_used", "soc", "distance")
ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED, EMPTY = range(6)
OBS_LIMIT = 10.0
# observation "mission": the plan's quantities over these scales (rendezvous-paper's values give 1); the time
# to the planned launch is over the episode's duration
PLAN_SCALES = {"battery_wh": 600.0, "d_max_m": 5000.0, "beidou_period_s": 600.0}


@dataclass(slots=True, kw_only=True)
class RendezvousUsv(UsvState):
    """One USV in mission 2: UsvState's fields, its speed range, then the rendezvous' (set by `reset_mission`)."""

    U_limits: tuple[float, float]     # speed range [m/s] its speed action spans
    read_time: float | None = None    # when the UAV had read all its data [s]; None while unread
    min_distance: float = math.inf    # the UAV's closest approach this episode [m]
    prev_distance: float = math.nan   # from the UAV at the last decision [m]
    prev_off_course: float = math.nan  # from the UAV's course line at the last decision [m]
    knowledge: dict[str, Report] = field(default_factory=dict)  # the others' last reports it received
    tracking: TrackingMetrics | None = None  # its true cross-track distance while it is an agent (mission 1's)

    def reset_mission(self, T_true: float, T: float, psi: float, distance: float, off_course: float,
                      tolerance: float | None = None) -> None:
        """Start an episode (UsvState.reset) from the first distances from the UAV and from its course; with a
        tolerance [m], its isotherm tracking is measured too."""
        UsvState.reset(self, T_true, T, psi)  # (slots dataclasses cannot use the bare super())
        self.read_time = None
        self.min_distance = self.prev_distance = distance
        self.prev_off_course = off_course
        self.knowledge = {}
        self.tracking = None if tolerance is None else TrackingMetrics(tolerance, self.direction)


@dataclass(slots=True)
class UavState:
    """The UAV's episode in mission 2 (its model and course, fixed, are the env's: V_limits, E_bat, course...)."""

    V_cmd: float = 0.0            # airspeed command [m/s]
    last_action: float = 0.0      # the last speed action
    action_change: float = 0.0    # |change of the speed action| in the last decision
    prev_V: float = 0.0           # airspeed at the last decision [m/s]
    launched: bool = False        # the launch command was given
    launch_at: float = 0.0        # when it takes off: launch_time, or later if its flight plan holds it [s]
    turned: bool = False          # the early turn-back command was given
    reserve_return: bool = False  # the battery reserve sent it home (it flies home at best-range speed)
    reserve_margin: float = math.inf  # energy left beyond the reserve's line at the last step [Wh]
    phase: int = ON_DECK          # the flight phase last seen, for the phase events
    path: list[tuple[float, float]] = field(default_factory=list)
    cruise_prev: tuple[int, float, float] = (ON_DECK, 0.0, 0.0)  # phase, energy used, distance at the last decision
    energy_account: float = 0.0   # the shaped reward's energy account at the last decision [Wh]
    knowledge: dict[str, Report] = field(default_factory=dict)  # the USVs' last reports it received

    def reset(self, uav: dict[str, Any], V_cmd: float, energy_account: float) -> None:
        """Start an episode from the UAV's first readings."""
        self.V_cmd, self.last_action, self.action_change, self.prev_V = V_cmd, 0.0, 0.0, 0.0
        self.launched = self.turned = self.reserve_return = False
        self.reserve_margin = math.inf
        self.phase = uav["phase"]
        self.path = [(uav["x"], uav["y"])]
        self.cruise_prev = (uav["phase"], uav["energy_used"], uav["distance"])
        self.energy_account = energy_account
        self.knowledge = {}


def usv_speed_limits(par: Callable[[str, str, str], Any], usv: str) -> tuple[float, float]:
    """The range of a USV's speed action, as its parameters give it (`par`: MissionEnv.start_value)."""
    return (float(par(usv, "U_min", "the range of its speed action")),
            float(par(usv, "U_max", "the range of its speed action")))


def read_uav_model(into: Any, par: Callable[[str, str, str], Any], uav: str) -> None:
    """Set on `into` a UAV's speed range, course, battery and cruise power as its parameters give them (`par`:
    MissionEnv.start_value): V_limits, course_origin, course, range_out, E_bat, home, cruise_power (c1, c2 of
    P(V) = c1 V^3 + c2 / V), V_best (best-range speed) and wh_per_m (cruise energy per metre at V_best)."""
    into.V_limits = (float(par(uav, "V_min", "its speed range")), float(par(uav, "V_max", "its speed range")))
    into.course_origin = (float(par(uav, "x0", "its course")), float(par(uav, "y0", "its course")))
    into.course = float(par(uav, "heading", "its course"))
    into.range_out = float(par(uav, "range_out", "how far it flies out"))
    into.E_bat = float(par(uav, "E_bat", "its battery capacity, the scale of the energy reward"))
    home = "where it lands, for the shaped reward's energy account"
    into.home = (into.course_origin if bool(par(uav, "return_home", home))
                 else (float(par(uav, "return_x", home)), float(par(uav, "return_y", home))))
    c1, c2 = into.cruise_power = float(par(uav, "c1", "its cruise power")), float(par(uav, "c2", "its cruise power"))
    into.V_best = float(np.clip((c2 / c1) ** 0.25, *into.V_limits))
    into.wh_per_m = (c1 * into.V_best**3 + c2 / into.V_best) / into.V_best / 3600.0


def _closest(current: list[float], dx: np.ndarray, dy: np.ndarray) -> list[float]:
    """Per column j: min(current[j], *map(math.hypot, dx[:, j], dy[:, j])), the same bits: math.hypot only on
    the rows whose squared sum is within a relative 1e-9 of the column's least (any other row's hypot is
    larger by far more than its rounding); on every row of a column with a value that is not finite (a
    broken FMU's NaN: min's order then matters)."""
    d2 = dx * dx + dy * dy
    least = d2.min(axis=0)
    out = []
    for j, low in enumerate(least.tolist()):
        rows = np.flatnonzero(d2[:, j] <= low * (1.0 + 1e-9)) if math.isfinite(low) else slice(None)
        out.append(min(current[j], *map(math.hypot, dx[rows, j].tolist(), dy[rows, j].tolist())))
    return out


class RendezvousEnv(MissionEnv[RendezvousUsv]):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_rendezvous_v0", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: RendezvousSettings, render_mode: str | None = None):
        super().__init__(scenario, settings, render_mode)
        uavs = [c.name for c in scenario.components if scenario.roles.get(c.name) == "uav"]
        if len(uavs) != 1:
            raise ScenarioError(f"{self.where}: mission 2 needs exactly one component in the uav role, has {uavs}")
        self.uav = uavs[0]
        self.possible_agents = [*self.usvs, self.uav]
        self.agents: list[str] = []
        self.horizon = 10.0 * settings.control_period
        self._read_uav()
        self.schedule = BeidouSchedule(len(self.possible_agents), settings.beidou_period)
        self.aircraft = UavState()
        self.link = DataLink(self.usvs, settings.d_max, settings.link_rate, settings.data_volume)
        self._last_msg_time = -1.0
        self.network = BeidouNetwork()
        self.bounds: Bounds | None = None  # the link-aware lower bounds of the last episode (`metrics`)
        self._tracks: list[tuple[np.ndarray, np.ndarray]] = []  # the USVs' positions after every step (times, xy)
        self._track_conv = [self.scenario.unit_conversion(u, v) or (1.0, 0.0) for u in self.usvs for v in ("x", "y")]
        self.watch([self._qualified(f"{u}.{v}") for u in self.usvs for v in ("x", "y")], self._record_tracks)
        self.uav_reader: RoleReader | None = None  # bound with the others (MissionEnv._bind), in the role's units
        self.uav_speed: RoleWriter | None = None
        self.uav_launch: RoleWriter | None = None
        self.uav_turn: RoleWriter | None = None
        self._read_now: list[str] = []  # the USVs read in the decision being stepped
        self._stop_cols: dict[str, Any] | None = None  # the raw columns of the stop rules (_bind_columns)
        self._quiet_cols: Callable[[np.ndarray], np.ndarray] | None = None  # what _quiet_rows reads

    def _read_uav(self) -> None:
        """The UAV's speed range, course, battery and cruise power, as the parameters (this episode's) give them."""
        read_uav_model(self, self.start_value, self.uav)
        c1, c2 = self.cruise_power
        a_max, mass, eta, E_vtol, self.t_vtol = energy_model(self, self.uav, self.settings.battery_reserve)
        self.aircraft_model = Aircraft(*self.V_limits, a_max, mass, eta, c1, c2, E_vtol, self.E_bat)
        self._reserve_rate = drain_rate(self.aircraft_model, self.settings.battery_reserve, self.wh_per_m,
                                        self.t_vtol, self.scenario.step_size)

    def _redraw(self) -> None:  # MissionEnv: a scenario family drew this episode's parameters and settings
        super()._redraw()
        self._read_uav()
        self.schedule = BeidouSchedule(len(self.possible_agents), self.settings.beidou_period)
        for u, v in self.vehicles.items():
            v.U_limits = usv_speed_limits(self.start_value, u)

    def _new_vehicle(self, **shared: Any) -> RendezvousUsv:
        u = shared["name"]
        return RendezvousUsv(**shared, U_limits=usv_speed_limits(self.start_value, u))

    @property
    def uav_path(self) -> list[tuple[float, float]]:
        return self.aircraft.path

    @cache  # noqa: B019 - cached per env and agent, as PettingZoo recommends
    def observation_space(self, agent: str) -> spaces.Box:
        n = len(self.usvs)
        if self.settings.observation == "paper":
            dim = n
        elif agent == self.uav:
            dim = 4 * n + 6  # distances, along, cross, data left per USV; own along, V, t, phase, soc, age
        else:
            dim = n + 3 + 6
        if self.settings.observation == "mission":
            dim += 1 + len(PLAN_SCALES)
        return spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(dim,), dtype=np.float32)

    @cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(1 if agent == self.uav else 2,), dtype=np.float32)

    def _bind_mission(self) -> None:
        self.uav_reader = self.reader([f"{self.uav}.{v}" for v in UAV_OUTPUTS])
        self.uav_speed = self.writer([f"{self.uav}.V_cmd"])
        self.uav_launch = self.writer([f"{self.uav}.launch"])
        comp = self.master.components[self.uav]
        self.uav_turn = (self.writer([f"{self.uav}.turn_back"])
                         if comp.fmu_name("turn_back") in comp.info.variables else None)

    def uav_state(self) -> dict[str, float]:
        s = dict(zip(UAV_OUTPUTS, self.uav_reader.read().tolist()))
        s["phase"] = int(round(s["phase"]))
        return s

    # ---- geometry of the fixed course ----

    def along_cross(self, x: float, y: float) -> tuple[float, float]:
        dx, dy = x - self.course_origin[0], y - self.course_origin[1]
        c, s = math.cos(self.course), math.sin(self.course)
        return dx * c + dy * s, -dx * s + dy * c

    # ---- episode ----

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._begin_episode(seed)
        s = self.settings
        self.agents = list(self.possible_agents)
        usv, probe, uav = self.usv_state(), self.probe_state(), self.uav_state()
        d = self._distances(usv, uav)
        for u, v in self.vehicles.items():
            v.reset_mission(probe[u]["T_true"], probe[u]["T"], usv[u]["psi"], d[u], self._off_course(usv[u]),
                            s.tolerance_m)
        self.link = DataLink(self.usvs, s.d_max, s.link_rate, s.data_volume)
        self.aircraft.reset(uav, float(np.clip(20.0, *self.V_limits)), self._energy_account(uav))
        self.aircraft.launch_at = s.launch_time
        self.aircraft.reserve_margin = self._reserve_left(uav)
        self._tracks = [(np.array([self.master.time]),
                         np.array([[usv[u][v] for u in self.usvs for v in ("x", "y")]]))]
        self.bounds = None
        self._last_msg_time = -1.0
        self.network = BeidouNetwork(s.beidou_loss, s.beidou_delay, self.episode_seed)
        self._exchange_messages(usv, uav)
        obs, infos = {}, {}
        summary = {u: v.filter.summary() for u, v in self.vehicles.items()}
        for a in self.agents:
            obs[a] = self._observe(a, usv, uav)
            infos[a] = self._info(a, usv, uav, summary)
        for u, v in self.vehicles.items():
            v.path.append((usv[u]["x"], usv[u]["y"]))
        return obs, self.note_episode(infos)

    def _distances(self, usv: dict, uav: dict) -> dict[str, float]:
        return {u: math.hypot(usv[u]["x"] - uav["x"], usv[u]["y"] - uav["y"]) for u in self.usvs}

    def _report(self, agent: str, usv: dict, uav: dict) -> Report:
        k = self.possible_agents.index(agent)
        if agent == self.uav:
            return Report(k, self.master.time, uav["x"], uav["y"], uav["V"], uav["phase"], uav["soc"], 0.0)
        st = usv[agent]
        return Report(k, self.master.time, st["x"], st["y"], st["U"], 0, st["soc"], self.link.fraction_left(agent))

    def _knowledge(self, agent: str) -> dict[str, Report]:
        """The others' last reports that `agent` received."""
        return self.aircraft.knowledge if agent == self.uav else self.vehicles[agent].knowledge

    def _exchange_messages(self, usv: dict, uav: dict) -> None:
        """Who knows what about whom: ideal comms, or the BeiDou reports sent since the last call."""
        t, agents = self.master.time, self.possible_agents
        ideal = self.settings.comms == "ideal"
        for k, sender in enumerate(agents):
            if ideal or self.schedule.due(k, self._last_msg_time, t):
                report = self._report(sender, usv, uav)
                if ideal:
                    for receiver in agents:
                        if receiver != sender:
                            self._knowledge(receiver)[sender] = report
                    continue
                report = decode(encode(report, self.settings.beidou_bytes))
                for j, receiver in enumerate(agents):
                    if receiver != sender:
                        self.network.send(t, k, j, report)
        for j, k, report in self.network.arrivals(t):
            self._knowledge(agents[j])[agents[k]] = report
        self._last_msg_time = t

    def _known(self, agent: str, other: str, usv: dict, uav: dict) -> tuple[Report, float]:
        """What `agent` knows of `other` and how old it is [s]; an agent knows itself exactly."""
        if agent == other:
            return self._report(other, usv, uav), 0.0
        rep = self._knowledge(agent).get(other)
        if rep is None:
            return Report(0, 0.0, math.nan, math.nan, 0.0, 0, 0.0, 1.0), math.inf
        return rep, self.master.time - rep.time

    def step(self, actions: dict[str, np.ndarray]):
        s, air = self.settings, self.aircraft
        usv = self.usv_state()
        for a in self.agents:
            act = [clamp(x, -1.0, 1.0) for x in np.asarray(actions[a], dtype=float).reshape(-1).tolist()]
            if a == self.uav:
                air.V_cmd = action_speed(act[0], *self.V_limits)
                air.action_change = abs(act[0] - air.last_action)
                air.last_action = act[0]
            else:
                v = self.vehicles[a]
                v.last_action = act[0]
                v.psi_cmd = usv[a]["psi"] + v.direction * act[0] * math.radians(s.heading_range_deg)
                v.U_cmd = action_speed(act[1], *v.U_limits)
        if self.uav not in self.agents:
            air.action_change = 0.0
        if air.reserve_return:
            air.V_cmd = self.V_best  # the battery reserve flies it home at best-range speed, whatever it asks
        self.write_commands()
        self.uav_speed.write([air.V_cmd])
        self._read_now = read_now = []
        self.advance()
        usv, uav = self.usv_state(), self.uav_state()
        self._flight_events(uav)
        summary = {u: v.filter.summary() for u, v in self.vehicles.items()}
        tracks = self._track_isotherms(usv)
        d = self._distances(usv, uav)
        over = uav["phase"] in (LANDED, EMPTY)
        truncated = self.truncated_now and not over
        rewards = {a: float(r) for a, r in self._rewards(d, uav, read_now, over or truncated, usv).items()}
        obs, terms, truncs, infos = {}, {}, {}, {}
        for a in list(self.agents):
            obs[a] = self._observe(a, usv, uav)
            infos[a] = self._info(a, usv, uav, summary)
            done = self._is_read(a) or over
            terms[a] = bool(done)
            truncs[a] = bool(truncated and not done)
            if a in tracks:
                infos[a]["cross_track_m"] = tracks[a]
                if done or truncs[a]:
                    infos[a]["metrics"] = self._usv_metrics(self.vehicles[a])
        for u, v in self.vehicles.items():
            v.path.append((usv[u]["x"], usv[u]["y"]))
            v.prev_distance = d[u]
        air.prev_V = uav["V"]
        self._end_step(terms, truncs, infos, lambda: self.metrics(uav))
        return obs, rewards, terms, truncs, infos

    def _track_isotherms(self, usv: dict) -> dict[str, float]:
        """Each USV agent's true cross-track distance from its isotherm after this decision (ground truth, for
        the metrics and the trace: what its heading controller achieved while the mission needed it)."""
        probe, (cx, cy), t = self.probe_state(), self.centre(), self.master.time
        out = {}
        for u in self.agents:
            if u in self.vehicles:
                v, p, st = self.vehicles[u], probe[u], usv[u]
                e = clamp(cross_track(p["T_true"], v.T_target, p["dTdx"], p["dTdy"], self.pol), -1e9, 1e9)
                v.tracking.update(t, e, st["x"], st["y"], cx, cy, st["energy_used"])
                out[u] = e
        return out

    def _is_read(self, agent: str) -> bool:
        """Whether the agent is a USV whose data the UAV has read."""
        return agent in self.vehicles and self.vehicles[agent].read_time is not None

    def _all_read(self) -> bool:
        return all(v.read_time is not None for v in self.vehicles.values())

    def _unread(self) -> list[str]:
        return [u for u, v in self.vehicles.items() if v.read_time is None]

    # ---- the co-simulation steps of a decision (MissionEnv.advance) ----

    def _sampled(self) -> list[str]:
        return [*super()._sampled(), *(f"{u}.{v}" for u in self.usvs for v in ("x", "y")),
                *(f"{self.uav}.{v}" for v in ("x", "y", "phase"))]

    def _block_plan(self, n: int) -> tuple[int, list]:
        """Quiet steps end where the UAV's phase changes, at the launch time, at the next BeiDou report, where
        the UAV comes within radio range of an unread USV other than the one it reads, where that one leaves
        the range, and at the step its data is all read."""
        s, air, m, link = self.settings, self.aircraft, self.master, self.link
        cols = self._stop_cols
        if cols is None or self._last_msg_time < 0:
            return 1, []
        flying = air.phase in (OUTBOUND, INBOUND)
        if link.active is not None and not flying:
            return 1, []  # the link ends at the next step
        times = m.start_time + np.arange(m.tick + 1, m.tick + n + 1, dtype=np.int64) * m.step_size
        due = np.zeros(n, dtype=bool)
        if not air.launched:
            due |= times >= air.launch_at
        if s.comms != "ideal":
            if self._last_msg_time == m.start_time + m.tick * m.step_size:  # (always: messages every block)
                due |= self.schedule.due_after_tick(m.start_time, m.step_size, self.max_ticks, m.tick, n)
            else:
                due |= self.schedule.due_between(self._last_msg_time, times)
        hit = np.flatnonzero(due)
        if hit.size:
            n = int(hit[0]) + 1
        stops: list = [Differs(cols["phase"], float(air.phase))]
        if not flying:
            return n, stops
        n = min(n, self._reserve_steps())
        # radii a hair past d_max either way (hypot against a squared sum may differ by an ulp): a block ends
        # a step early at worst, never late
        r = s.d_max * cols["scale"]
        uav = (cols["x"], cols["y"])
        for u, v in self.vehicles.items():
            if v.read_time is None and u != link.active:
                stops.append(Within(*uav, *cols[u], r * (1.0 + 1e-9) + 1e-9))
        if link.active is not None:
            stops.append(Beyond(*uav, *cols[link.active], r * (1.0 - 1e-9) - 1e-9))
            n = link.steps_to_empty(self.scenario.step_size, n)
        return n, stops

    def _bind_columns(self) -> None:
        """`_quiet_rows`' columns in the roles' units, and the raw columns of the UAV's and USVs' positions and
        the UAV's phase for the stop rules when their units let the C loop work on raw values: the same factor
        and no offset for every position, the phase unconverted. Otherwise None: every step is taken alone."""
        self._quiet_cols = self.columns([f"{self.uav}.{v}" for v in ("x", "y")]
                                        + [f"{u}.{v}" for u in self.usvs for v in ("x", "y")]
                                        + [f"{u}.psi" for u in self.derived_r])
        conv = self.scenario.unit_conversion
        pos = [(c, n) for c in (self.uav, *self.usvs) for n in ("x", "y")]
        convs = {conv(c, n) for c, n in pos}
        out = None
        if len(convs) == 1 and None not in convs and conv(self.uav, "phase") == (1.0, 0.0):
            f, o = next(iter(convs))
            own = self._own
            if o == 0.0 and f != 0.0 and all(f"{c}.{n}" in own for c, n in pos):
                out = {"phase": own[f"{self.uav}.phase"], "x": own[f"{self.uav}.x"], "y": own[f"{self.uav}.y"],
                       "scale": 1.0 / abs(f), **{u: (own[f"{u}.x"], own[f"{u}.y"]) for u in self.usvs}}
        self._stop_cols = out

    def _quiet_rows(self, block: Block) -> None:
        """The steps before a block's last: the UAV's track, each USV's closest approach, the data an active
        link moves, derived yaw rates."""
        rows = block.rows[:-1]
        if self.link.active is not None:
            self.link.drain(self.scenario.step_size, rows.shape[0])
        vals = self._quiet_cols(rows)
        self.aircraft.path.extend(zip(vals[:, 0].tolist(), vals[:, 1].tolist()))
        k = len(self.usvs)
        closest = _closest([v.min_distance for v in self.vehicles.values()],
                           vals[:, 2:2 + 2 * k:2] - vals[:, :1], vals[:, 3:3 + 2 * k:2] - vals[:, 1:2])
        for v, d in zip(self.vehicles.values(), closest):
            v.min_distance = d
        base = 2 + 2 * len(self.usvs)
        for j, u in enumerate(self.derived_r):
            for t, psi in zip(block.times[:-1].tolist(), vals[:, base + j].tolist()):
                self._yaw_rate(u, psi, t)

    def _step_logic(self) -> None:
        """One step's mission logic on the FMUs' live state: flight events, launch, the data link, the
        turn back, the battery reserve, the short messages, the UAV's track."""
        air, h = self.aircraft, self.scenario.step_size
        t = self.master.time
        usv_s, uav_s = self.usv_state(), self.uav_state()
        self._flight_events(uav_s)
        if not air.launched and t >= air.launch_at and uav_s["phase"] == ON_DECK:
            self.uav_launch.write([1.0])
            air.launched = True
        d = self._distances(usv_s, uav_s)
        for u, v in self.vehicles.items():
            v.min_distance = min(v.min_distance, d[u])
        flying = uav_s["phase"] in (OUTBOUND, INBOUND)
        unread = {u: d[u] for u, v in self.vehicles.items() if v.read_time is None}
        for kind, u in self.link.update(unread, flying, h):
            if kind == "data_read":
                self.vehicles[u].read_time = t
                self._read_now.append(u)
                self.emit("data_read", f"{u}: all data read by {self.uav}", agent=u, distance_m=d[u])
            else:
                self.emit(kind, f"{kind.replace('_', ' ')}: {self.uav} - {u}", agent=u, distance_m=d[u])
        if (self._all_read() and not air.turned and uav_s["phase"] == OUTBOUND
                and self.uav_turn is not None):
            self.uav_turn.write([1.0])
            air.turned = True
        self._battery_reserve(uav_s)
        self._exchange_messages(usv_s, uav_s)
        air.path.append((uav_s["x"], uav_s["y"]))

    def _flight_events(self, uav: dict) -> None:
        phase = uav["phase"]
        if phase == self.aircraft.phase:
            return
        names = {TAKE_OFF: ("launched", "took off"), OUTBOUND: ("outbound", "is wing-borne, outbound"),
                 INBOUND: ("turned_back", "turned back"), LANDED: ("landed", "landed"),
                 EMPTY: ("battery_empty", "battery empty")}
        name, text = names.get(phase, (f"phase_{phase}", f"phase {phase}"))
        level = "error" if phase == EMPTY else "info"
        self.emit(name, f"{self.uav} {text}", level=level, agent=self.uav, x=uav["x"], y=uav["y"],
                  energy_wh=uav["energy_used"])
        self.aircraft.phase = phase

    # ---- the UAV's flight plan and safety ----

    def hold_launch(self, until: float) -> float:
        """The UAV's flight plan holds its take-off until `until` [s]: no earlier than launch_time, no later than
        launch_time + launch_hold_max; while it is on deck (a launched UAV keeps its launch time). A planner
        calls it when the USVs cannot yet reach their meeting points (agents/baselines/planner.py), before
        the step that would launch; the event "launch_held" records each change. Returns the launch time."""
        s, air = self.settings, self.aircraft
        if air.launched:
            return air.launch_at
        t = min(max(float(until), s.launch_time), s.launch_time + s.launch_hold_max)
        if t != air.launch_at:
            air.launch_at = t
            self.emit("launch_held", f"{self.uav} takes off at t = {t:.0f} s", agent=self.uav, launch_time_s=t)
        return t

    def _reserve_left(self, uav: dict) -> float:
        home = math.hypot(uav["x"] - self.home[0], uav["y"] - self.home[1])
        return margin_left(self.settings.battery_reserve, self.aircraft_model, self.wh_per_m, uav["energy_used"], home)

    def _reserve_steps(self) -> int:
        air = self.aircraft
        if air.reserve_return or self.settings.battery_reserve is False or self.uav_turn is None:
            return self.steps_per_decision
        return steps_before(air.reserve_margin, self._reserve_rate, self.scenario.step_size, self.steps_per_decision)

    def _battery_reserve(self, uav: dict) -> None:
        """The battery reserve (every controller gets it): flying, with no more energy left than the way home
        needs, the UAV abandons the reads it has not done, turns home and flies at best-range speed."""
        air = self.aircraft
        if air.reserve_return or self.uav_turn is None or uav["phase"] not in (OUTBOUND, INBOUND):
            air.reserve_margin = math.inf if air.reserve_return else self._reserve_left(uav)
            return
        air.reserve_margin = left = self._reserve_left(uav)
        if left > 0:
            return
        if uav["phase"] == OUTBOUND and not air.turned:
            self.uav_turn.write([1.0])
            air.turned = True
        air.reserve_return = True
        air.V_cmd = self.V_best
        self.uav_speed.write([self.V_best])
        unread = self._unread()
        self.emit("reserve_return", f"{self.uav}: battery reserve, home at best-range speed"
                  + (f" ({len(unread)} USV{'s' if len(unread) != 1 else ''} not read)" if unread else ""),
                  level="warning", agent=self.uav, x=uav["x"], y=uav["y"], energy_wh=uav["energy_used"],
                  energy_left_wh=self.E_bat - uav["energy_used"], unread=unread)

    def _record_tracks(self, ticks: np.ndarray, times: np.ndarray, values: np.ndarray) -> None:
        """The USVs' positions after every step (a watcher: MissionEnv.watch), for the lower bounds."""
        self._tracks.append((times, values))

    @property
    def flight_course(self) -> Course:
        """The UAV's course out (from its start, at its heading, to range_out) and where it lands."""
        return Course(self.course_origin, self.course, self.range_out, self.home)

    def flight_bounds(self, reaches: Mapping[str, Reach] | None = None) -> Bounds:
        """The link-aware lower bounds of this episode's flight (orchestrator.envs.bounds): from the USVs' tracks,
        or, for the USVs in `reaches`, from where the caller says they may have been."""
        s = self.settings
        times = np.concatenate([t for t, _ in self._tracks])
        raw = np.concatenate([v for _, v in self._tracks])
        xy = raw if len(self._tracks) == 1 else raw.copy()
        if len(self._tracks) > 1:  # the watched rows are in the FMUs' units; the reset's row in the role's
            f = np.array([c[0] for c in self._track_conv])
            o = np.array([c[1] for c in self._track_conv])
            xy[1:] = raw[1:] * f + o
        tracks: dict[str, Track | Reach] = {
            u: Track(times, xy[:, 2 * i], xy[:, 2 * i + 1], v.U_limits[1] + CURRENT_MAX)
            for i, (u, v) in enumerate(self.vehicles.items())}
        tracks.update(reaches or {})
        t_vtol = self.t_vtol
        return flight_bounds(tracks, course=self.flight_course, aircraft=self.aircraft_model, d_max=s.d_max,
                             link_time=s.data_volume * 8.0 / s.link_rate, t_out_earliest=s.launch_time + t_vtol,
                             t_out_latest=min(s.launch_time + s.launch_hold_max, self.scenario.duration) + t_vtol,
                             reserve=None if s.battery_reserve is False else float(s.battery_reserve))

    def _off_course(self, st: dict) -> float:
        """A USV's distance from the UAV's course line [m]."""
        return abs(self.along_cross(st["x"], st["y"])[1])

    def _rewards(self, d: dict, uav: dict, read_now: list[str], ending: bool, usv: dict) -> dict[str, float]:
        s, air = self.settings, self.aircraft
        unread = self._unread()
        dV = uav["V"] - air.prev_V
        if s.reward == "paper":
            if any(d[u] <= s.d_max for u in unread) or read_now:
                r = 1.0
            else:
                r = -s.lambda1 * sum(d[u] / 1000.0 for u in unread) - s.lambda2 * dV
            return dict.fromkeys(self.agents, r)
        if s.reward == "paper-local":
            local = {}
            for u, v in self.vehicles.items():
                local[u] = 1.0 if d[u] <= s.d_max else (-s.lambda1 * (d[u] - v.prev_distance) / 1000.0
                                                         - s.lambda2 * abs(dV))
            out = {a: local[a] for a in self.agents if a != self.uav}
            if self.uav in self.agents:
                out[self.uav] = float(np.mean([local[u] for u in unread])) if unread else 0.0
            return out
        r = 10.0 * len(read_now)
        account = self._energy_account(uav)
        r -= s.energy_weight * (account - air.energy_account) / self.E_bat
        r -= s.speed_penalty * air.action_change
        air.energy_account = account
        phase0, E0, dist0 = air.cruise_prev
        if s.efficiency_weight > 0 and phase0 in (OUTBOUND, INBOUND) and uav["phase"] in (OUTBOUND, INBOUND):
            excess = (uav["energy_used"] - E0) - self.wh_per_m * (uav["distance"] - dist0)
            r -= s.efficiency_weight * excess / self.E_bat
        air.cruise_prev = (uav["phase"], uav["energy_used"], uav["distance"])
        for u in [*unread, *read_now]:  # in the mission during this decision
            v, off = self.vehicles[u], self._off_course(usv[u])
            r -= s.approach_weight * (off - v.prev_off_course) / s.d_scale
            v.prev_off_course = off
        if ending:
            r -= 10.0 * len(unread)
            if uav["phase"] == LANDED and not unread:
                r += 5.0
            if uav["phase"] == EMPTY:
                r -= s.crash_penalty
        return dict.fromkeys(self.agents, r)

    def _energy_account(self, uav: dict) -> float:
        """The shaped reward's UAV energy [Wh]: used, plus (home_energy) the way home at best-range speed."""
        if not self.settings.home_energy or uav["phase"] in (ON_DECK, LANDED):
            return uav["energy_used"]  # (a UAV whose battery emptied is still charged its way home)
        return uav["energy_used"] + self.wh_per_m * math.hypot(uav["x"] - self.home[0], uav["y"] - self.home[1])

    def _observe(self, agent: str, usv: dict, uav: dict) -> np.ndarray:
        s, scale = self.settings, self.settings.d_scale
        me_uav = agent == self.uav
        uav_rep, uav_age = self._known(agent, self.uav, usv, uav)
        dists, along, cross, left, ages = [], [], [], [], []
        for u in self.usvs:
            rep, age = self._known(agent, u, usv, uav)
            ages.append(age)
            if self._is_read(u):
                dists.append(0.0)
                along.append(0.0)
                cross.append(0.0)
                left.append(0.0)
                continue
            dist = math.hypot(rep.x - uav_rep.x, rep.y - uav_rep.y)
            a_, c_ = self.along_cross(rep.x, rep.y)
            dists.append(dist / scale)
            along.append(a_ / scale)
            cross.append(c_ / scale)
            left.append(rep.data_left if agent != u else self.link.fraction_left(u))
        if s.observation == "paper":
            vec = dists
        elif me_uav:
            own_along = self.along_cross(uav["x"], uav["y"])[0] / scale
            age = max([a for a in ages if math.isfinite(a)], default=0.0) / s.beidou_period
            vec = [*dists, *along, *cross, *left, own_along, uav["V"] / self.V_limits[1],
                   self.master.time / self.scenario.duration, uav["phase"] / 5.0, uav["soc"], age]
        else:
            a_, c_ = self.along_cross(usv[agent]["x"], usv[agent]["y"])
            uav_along = self.along_cross(uav_rep.x, uav_rep.y)[0] / scale
            vec = [*dists, a_ / scale, c_ / scale, uav_along, usv[agent]["U"] / self.vehicles[agent].U_limits[1],
                   self.master.time / self.scenario.duration, uav_rep.phase / 5.0, uav_rep.soc,
                   self.link.fraction_left(agent), min(uav_age, 1e6) / s.beidou_period]
        if s.observation == "mission":
            vec += [(s.launch_time - self.master.time) / self.scenario.duration,
                    self.E_bat / PLAN_SCALES["battery_wh"], s.d_max / PLAN_SCALES["d_max_m"],
                    s.beidou_period / PLAN_SCALES["beidou_period_s"]]
        # NaN (nothing known) and infinities to the limits, everything clipped to them
        return np.array([OBS_LIMIT if x != x else clamp(x, -OBS_LIMIT, OBS_LIMIT) for x in vec], dtype=np.float32)

    def _info(self, agent: str, usv: dict, uav: dict, summary: dict[str, SensorSummary]) -> dict[str, Any]:
        info: dict[str, Any] = {"knowledge": {o: self._known(agent, o, usv, uav)[0] for o in self.possible_agents}}
        if agent == self.uav:
            info["state"] = dict(uav)
        else:
            st, v = usv[agent], self.vehicles[agent]
            info["state"] = dict(st)
            info["heading_obs"] = onboard_observation(
                summary[agent], v.T_target, self.pol, v.direction, st["r"], v.r_max, v.last_action,
                self.settings.T_scale, self.horizon, U=st["U"], e_scale=self.settings.tolerance_m)
            info["sensor"] = sensor_info(summary[agent], v.T_target, self.pol, v.direction, st)
            info["data_left"] = self.link.fraction_left(agent)
        return info

    def plan(self) -> dict[str, Any]:
        """What every agent knows before the mission (the UAV's flight plan and the vehicles' limits). Only a
        planner asks for it: what only it needs (t_vtol, the eddy's start) is read here, not required of every run."""
        par, uav = self.start_value, self.uav
        return {"launch_time": self.settings.launch_time, "course_origin": self.course_origin, "course": self.course,
                "V_limits": self.V_limits, "t_vtol": float(par(uav, "t_vtol", "the plan's take-off time")),
                "c1": float(par(uav, "c1", "its cruise power")), "c2": float(par(uav, "c2", "its cruise power")),
                "range_out": self.range_out, "d_max": self.settings.d_max,
                "link_time": self.settings.data_volume * 8.0 / self.settings.link_rate,
                "usv_limits": {u: v.U_limits for u, v in self.vehicles.items()}, "direction": self.direction,
                "eddy_centre": (float(par(self.eddy, "x0", "the plan's eddy centre")),
                                float(par(self.eddy, "y0", "the plan's eddy centre"))),
                "control_period": self.settings.control_period, "usvs": list(self.usvs), "uav": self.uav,
                "launch_hold_max": self.settings.launch_hold_max, "E_bat": self.E_bat,
                "E_vtol": self.aircraft_model.E_vtol, "battery_reserve": self.settings.battery_reserve,
                "duration": self.scenario.duration}

    def metrics(self, uav: dict | None = None) -> dict[str, Any]:
        """The episode's metrics. The lower bounds (orchestrator.envs.bounds) are link-aware: of any flight that
        reads every USV, as they moved, and lands - each USV's link time, one link at a time, at V_min or faster,
        the battery reserve and range_out as the only other turns; None where no flight could."""
        uav = uav or self.uav_state()
        n_read = sum(v.read_time is not None for v in self.vehicles.values())
        landed = uav["phase"] == LANDED
        b = self.bounds = self.flight_bounds()
        dist_lb, energy_lb = b.distance_m, b.energy_wh
        return {
            "usvs_read": n_read,
            "success": bool(n_read == len(self.usvs) and landed),
            "uav_distance_km": uav["distance"] / 1000.0,
            "uav_distance_lower_bound_km": dist_lb / 1000.0 if dist_lb is not None else None,
            "uav_distance_ratio": uav["distance"] / dist_lb if dist_lb else None,
            "uav_energy_wh": uav["energy_used"],
            "uav_energy_lower_bound_wh": energy_lb,
            "uav_energy_ratio": uav["energy_used"] / energy_lb if energy_lb else None,
            "uav_energy_left_wh": max(0.0, self.E_bat - uav["energy_used"]),
            "uav_landed": landed,
            "uav_battery_empty": uav["phase"] == EMPTY,
            "uav_reserve_return": self.aircraft.reserve_return,
            "uav_launch_time_s": self.aircraft.launch_at if self.aircraft.launched else None,
            "mission_time_s": self.master.time,
            "read_times_s": {u: v.read_time for u, v in self.vehicles.items()},
            "min_distance_m": {u: v.min_distance for u, v in self.vehicles.items()},
            **self._tracking_metrics(),
        }

    def _usv_metrics(self, v: RendezvousUsv) -> dict[str, Any]:
        """One USV's tracking metrics, for its /mission/metrics record; no energy where its FMU gives none."""
        m: dict[str, Any] = v.tracking.result()
        if not math.isfinite(m["energy_wh"]):
            m["energy_wh"] = None
        return m

    def _tracking_metrics(self) -> dict[str, float | None]:
        """The USVs' isotherm tracking while they were agents: the mean over the USVs of each one's mean
        cross-track distance, and the largest distance any reached (None before the first decision)."""
        results = [v.tracking.result() for v in self.vehicles.values() if v.tracking is not None]
        means = [r["cross_track_mean_m"] for r in results if r["cross_track_mean_m"] is not None]
        peaks = [r["cross_track_max_m"] for r in results if r["cross_track_max_m"] is not None]
        return {"usv_cross_track_mean_m": float(np.mean(means)) if means else None,
                "usv_cross_track_max_m": max(peaks) if peaks else None}

    def state(self) -> np.ndarray:
        usv, uav = self.usv_state(), self.uav_state()
        parts = [[usv[u]["x"], usv[u]["y"], usv[u]["U"], self.link.fraction_left(u)] for u in self.usvs]
        parts.append([uav["x"], uav["y"], uav["V"], uav["phase"]])
        return np.asarray(parts, dtype=np.float32).ravel()
