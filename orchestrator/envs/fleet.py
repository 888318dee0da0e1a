"""Mission 2 for fleets: N USVs, M UAVs (each from its mother ship), one eddy.

Every UAV flies a round trip from its ship as in the single-UAV mission (orchestrator.envs.rendezvous): it
takes off when it is released, at its `launch_time` at the earliest (one for all or one per UAV), flies its
fixed course (its FMU's `heading`), turns back when told to (at its `range_out` at the latest) and lands on
its ship. The UAV FMU flies one round trip; a UAV that has landed stays on deck. Each USV's data must be read
by some UAV: a UAV's radio serves one link at a time, the nearest USV in range (d_max) with data left that no
other UAV serves
(UAVs in their order choose first, step by step), at `link_rate`; a USV is done once all its data is read,
by one UAV or several. Far-apart agents hear each other only through BeiDou short messages (`beidou`:
every agent's report every `beidou_period`, at most `beidou_bytes`, lost and delayed as the settings say,
exactly as in the single-UAV mission) or know everything at once (`ideal`), so who reads whom is part of
the problem: nothing else tells a UAV what the others do.

Agents: `usv_0 .. usv_{N-1}` and `uav_0 .. uav_{M-1}`. Actions in [-1, 1]: a USV gives [heading change
(x heading_range_deg), speed (U_min..U_max)] as in the single-UAV mission; a UAV gives [speed
(V_min..V_max), home], where home > 0 holds it on its ship (on deck: it takes off at the first step at or
after its launch_time at which home <= 0; held to the end, it never flies) or heads it home as soon as its
radio is free (outbound: at once without a link, else at the step its link ends). Nothing else steers a
UAV: its course is fixed, and which USVs it reads is decided by when it launches, how fast it flies and
where the USVs go. Round every controller, each UAV's battery reserve (orchestrator.envs.reserve,
`battery_reserve`) turns it home and flies it there at best-range speed, whatever its actions, once the energy
left is no more than the way home needs with the margin (event "reserve_return").

Observations have a size independent of N and M (`observation = "fleet"`), for one shared actor per role:
a USV sees its own state, the k_uavs nearest UAVs known from messages (its position relative to each one's
course and the UAV's progress along it, the UAV's phase, charge and the report's age), the k_usvs nearest
unread USVs known from messages and mean-field summaries (how many are known unread, their mean offset,
the fraction of UAVs airborne); a UAV sees its own state and radio, the k_usvs nearest unread USVs in its
course frame, the k_uavs nearest other UAVs and the same summaries. Missing neighbours are zeros with a
validity flag of 0. `state()` is the global state (4 values per vehicle): its size grows with the fleet.

Reward (`shaped`, shared by all agents): +10 per USV read, -10 per USV unread at the end, +5 at the end when
all are read and no battery emptied, -crash_penalty per UAV whose battery empties, -near_miss_penalty per
near miss, and minus: energy_weight x the change of each UAV's energy account (used, plus the way home at
best-range speed while airborne: rendezvous' home_energy) over its battery; speed_penalty x the change of
each UAV's speed action; approach_weight x the change of each unread USV's distance from the nearest UAV
course (the segment from the ship to range_out), over d_scale.

Episode: over for everyone when every UAV has landed or emptied its battery, or when every USV is read and no
UAV is in the air (the ones held on deck never fly); time up truncates. A USV leaves `agents` once read, a
UAV once landed or empty. `infos[agent]["episode_metrics"]` at the end: fraction of
USVs read, UAV energy in total and per UAV, USVs read per Wh, time to read all, near misses of UAVs closer
than `separation_m` horizontally while both are airborne (take-off to landing), launched / landed / battery
empty and sent home by the reserve per UAV; a metric without a value is None, never NaN.

Stepping: a decision's steps go through the compiled loop in blocks (MissionEnv.advance) that end at every event
of a step: a UAV's launch time, a phase change, a UAV coming within radio range of an unread USV other than its
own link's, that USV leaving the range, the step its data is all read, the step a UAV's battery reserve could
fire (a launch falls on a decision's first step at or after the launch time). BeiDou reports and near misses need
no block to end: they are booked after each block from its rows (every step's positions, speeds, phases, charges,
the UAVs' energy used, and the data left of each link's USV step by step), in the order single steps would book
them. So a decision costs a few calls of the compiled loop, and the episode is the one of taking the steps one at
a time (tests/test_fleet_env.py). The decision's Python works on arrays over the fleet, with the float operations
of one agent at a time: the thermometers of a fleet (40 USVs or more) are stepped together
(sensing.TemperatureBank), all agents' observations are computed at once, a report goes to every receiver as one
broadcast (BeidouNetwork.broadcast), and the block plan and near misses take distances over arrays
(bench/fleet.py measures what is left).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
from gymnasium import spaces

from ..sampling import Beyond, Block, Differs, Within
from ..scenario import Scenario, ScenarioError
from ..units import RoleReader, RoleWriter
from .actions import action_speed
from .base import MissionEnv
from .bounds import Aircraft
from .comms import BeidouNetwork, DataLink, Report, decode, encode
from .geometry import clamp
from .rendezvous import (
    EMPTY,
    INBOUND,
    LANDED,
    OBS_LIMIT,
    ON_DECK,
    OUTBOUND,
    TAKE_OFF,
    UAV_OUTPUTS,
    RendezvousUsv,
    UavState,
    read_uav_model,
    usv_speed_limits,
)
from .reserve import drain_rate, energy_model, margin_left, steps_before
from .sensing import SensorSummary, TemperatureBank, onboard_observation, sensor_info, summaries
from .settings import FleetSettings

UAV_STATE = (*UAV_OUTPUTS, "range_left")  # what a UAV's state holds (range_left: NaN where its FMU lacks it)
ROW_UAV = ("x", "y", "V", "phase", "soc", "energy_used")  # what a block's rows carry of each UAV, and of each USV:
ROW_USV = ("x", "y", "U", "soc")
USED = ROW_UAV.index("energy_used")  # where a UAV's energy used sits among its row's values
AIRBORNE = (TAKE_OFF, OUTBOUND, INBOUND)
FLYING = (OUTBOUND, INBOUND)
USV_OWN, USV_PER_UAV, USV_PER_USV, SUMMARY = 5, 7, 5, 4
UAV_OWN, UAV_PER_USV, UAV_PER_UAV = 9, 6, 7
CLOSING_MAX = 10.0  # m/s beyond a UAV's top speed: no USV here moves faster (speed and current together)


@dataclass(slots=True)
class FleetUav(UavState):
    """One UAV of the fleet: its model and course (from the parameters), then its episode (UavState's and
    the fleet's: the home request, its radio's reads)."""

    name: str = ""
    V_limits: tuple[float, float] = (12.0, 28.0)
    course_origin: tuple[float, float] = (0.0, 0.0)
    course: float = 0.0
    range_out: float = 100e3
    E_bat: float = 600.0
    home: tuple[float, float] = (0.0, 0.0)
    cruise_power: tuple[float, float] = (0.0, 0.0)  # c1, c2 of P(V) = c1 V^3 + c2 / V
    V_best: float = 20.0          # best-range airspeed [m/s]
    wh_per_m: float = 0.0
    launch_time: float = 0.0      # the earliest it may take off [s]
    model: Aircraft | None = None  # its energy model, for the battery reserve
    reserve_rate: float = 0.0     # the most its reserve's margin falls in a second [Wh/s]
    home_flag: bool = False       # its last action holds it on deck / heads it home
    reads: list[str] = field(default_factory=list)            # the USVs whose read its radio completed
    served: dict[str, int] = field(default_factory=dict)      # steps its radio served each USV

    def reset_fleet(self, uav: dict[str, Any], V_cmd: float, energy_account: float) -> None:
        UavState.reset(self, uav, V_cmd, energy_account)  # (slots dataclasses cannot use the bare super())
        self.home_flag = False
        self.reads, self.served = [], {}

    @property
    def done(self) -> bool:
        return self.phase in (LANDED, EMPTY)

    @property
    def flying_mission(self) -> bool:
        """Launched and not yet down."""
        return self.launched and not self.done

    def frame(self, x: float, y: float) -> tuple[float, float]:
        """A point's along- and cross-course coordinates [m] in this UAV's course frame."""
        dx, dy = x - self.course_origin[0], y - self.course_origin[1]
        c, s = math.cos(self.course), math.sin(self.course)
        return dx * c + dy * s, -dx * s + dy * c


class FleetEnv(MissionEnv[RendezvousUsv]):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_fleet_v0", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: FleetSettings, render_mode: str | None = None):
        super().__init__(scenario, settings, render_mode)
        self.uavs = [c.name for c in scenario.components if scenario.roles.get(c.name) == "uav"]
        if not self.uavs:
            raise ScenarioError(f"{self.where}: the fleet mission needs at least one component in the uav role")
        self.possible_agents = [*self.usvs, *self.uavs]
        self.agent_index = {a: k for k, a in enumerate(self.possible_agents)}
        self._usv_index = {u: k for k, u in enumerate(self.usvs)}
        self.agents: list[str] = []
        self.horizon = 10.0 * settings.control_period
        self.aircraft = {u: FleetUav(name=u) for u in self.uavs}
        self._read_uavs()
        self.network = BeidouNetwork()
        self.bits_left: dict[str, float] = {}
        self.links: dict[str, DataLink] = {}
        self._new_links()
        self.knowledge: dict[str, dict[str, Report]] = {a: {} for a in self.possible_agents}
        self._known = np.full((len(self.possible_agents), len(self.possible_agents), 7), np.nan)
        self.read_by: dict[str, str | None] = dict.fromkeys(self.usvs)
        self._last_msg_time = -1.0
        self._read_now: list[str] = []
        n_agents = len(self.possible_agents)
        # each agent's receivers of its reports: every other agent, as a tuple and as an index array
        self._others = [(tuple(j for j in range(n_agents) if j != k), np.array([j for j in range(n_agents) if j != k],
                                                                              dtype=np.intp)) for k in range(n_agents)]
        self._pairs = np.triu_indices(len(self.uavs), 1)  # the UAV pairs of the near misses
        self._block: Block | None = None
        self._bits_hist: dict[str, list[float]] = {}
        self._bits_start: dict[str, float] = {}
        self._near: np.ndarray = np.zeros((len(self.uavs), len(self.uavs)), dtype=bool)  # pairs inside separation
        self.min_separation_m = math.inf
        self.near_misses = 0
        self._near_now = 0
        self._pos: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # UAV x, y; USV x, y
        self._usv_now: tuple[int, dict] | None = None  # (tick, usv_state()) last read
        self.uav_reader: RoleReader | None = None
        self.uav_speed: RoleWriter | None = None
        self.uav_launch: dict[str, RoleWriter] = {}
        self.uav_turn: dict[str, RoleWriter | None] = {}
        self._row_reader: RoleReader | None = None
        self._row_cols: Callable[[np.ndarray], np.ndarray] | None = None
        self._stop_cols: dict[str, Any] | None = None

    # ---- what the parameters and settings fix ----

    def _read_uavs(self) -> None:
        """Each UAV's speed range, course, battery, cruise power and launch time, as this episode's
        parameters and settings give them."""
        par = self.start_value
        launch = self.settings.launch_time
        if isinstance(launch, list) and len(launch) != len(self.uavs):
            raise ScenarioError(f"{self.where}: key 'mission.launch_time': expected one value or {len(self.uavs)} "
                                f"values (one per UAV), got {len(launch)}")
        times = launch if isinstance(launch, list) else [launch] * len(self.uavs)
        for (u, air), t_launch in zip(self.aircraft.items(), times):
            read_uav_model(air, par, u)
            air.launch_time = float(t_launch)
            a_max, mass, eta, E_vtol, t_vtol = energy_model(self, u, self.settings.battery_reserve)
            air.model = Aircraft(*air.V_limits, a_max, mass, eta, *air.cruise_power, E_vtol, air.E_bat)
            air.reserve_rate = drain_rate(air.model, self.settings.battery_reserve, air.wh_per_m, t_vtol,
                                          self.scenario.step_size)

    def _redraw(self) -> None:  # MissionEnv: a scenario family drew this episode's parameters and settings
        super()._redraw()
        self._read_uavs()
        for u, v in self.vehicles.items():
            v.U_limits = usv_speed_limits(self.start_value, u)

    def _new_vehicle(self, **shared: Any) -> RendezvousUsv:
        u = shared["name"]
        return RendezvousUsv(**shared, U_limits=usv_speed_limits(self.start_value, u))

    def _new_links(self) -> None:
        """One radio a UAV, all drawing on the USVs' data left (one dict shared by the links)."""
        s = self.settings
        self.links = {u: DataLink(self.usvs, s.d_max, s.link_rate, s.data_volume) for u in self.uavs}
        self.bits_left = next(iter(self.links.values())).bits_left
        for link in self.links.values():
            link.bits_left = self.bits_left

    def fraction_left(self, usv: str) -> float:
        return self.bits_left[usv] / (self.settings.data_volume * 8.0)

    @property
    def agent_roles(self) -> dict[str, str]:
        """Each agent's role: "usv" or "uav" (one shared actor per role)."""
        return {**dict.fromkeys(self.usvs, "usv"), **dict.fromkeys(self.uavs, "uav")}

    @property
    def uav_paths(self) -> dict[str, list[tuple[float, float]]]:
        return {u: a.path for u, a in self.aircraft.items()}

    @property
    def uav_path(self) -> list[tuple[float, float]]:
        """Every UAV's track, one after the other (what a one-UAV renderer draws)."""
        return [p for a in self.aircraft.values() for p in a.path]

    @cache  # noqa: B019 - cached per env and agent, as PettingZoo recommends
    def observation_space(self, agent: str) -> spaces.Box:
        s = self.settings
        if agent in self.aircraft:
            dim = UAV_OWN + UAV_PER_USV * s.k_usvs + UAV_PER_UAV * s.k_uavs + SUMMARY
        else:
            dim = USV_OWN + USV_PER_UAV * s.k_uavs + USV_PER_USV * s.k_usvs + SUMMARY
        return spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(dim,), dtype=np.float32)

    @cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    # ---- readers and writers ----

    def _bind_mission(self) -> None:
        self.uav_reader = self.reader([f"{u}.{v}" for u in self.uavs for v in UAV_STATE])
        self.uav_speed = self.writer([f"{u}.V_cmd" for u in self.uavs])
        self.uav_launch = {u: self.writer([f"{u}.launch"]) for u in self.uavs}
        self.uav_turn = {}
        for u in self.uavs:
            comp = self.master.components[u]
            self.uav_turn[u] = (self.writer([f"{u}.turn_back"]) if comp.fmu_name("turn_back") in comp.info.variables
                                else None)
        self._row_reader = self.reader(self._row_names())

    def _row_names(self) -> list[str]:
        """What the mission books from a block's rows: each UAV's ROW_UAV, each USV's ROW_USV, then the headings
        of the USVs whose yaw rate is derived."""
        return ([f"{u}.{v}" for u in self.uavs for v in ROW_UAV] + [f"{u}.{v}" for u in self.usvs for v in ROW_USV]
                + [f"{u}.psi" for u in self.derived_r])

    def uav_state(self) -> dict[str, dict[str, float]]:
        vals = self.uav_reader.read().tolist()
        k = len(UAV_STATE)
        out = {}
        for j, u in enumerate(self.uavs):
            s = dict(zip(UAV_STATE, vals[j * k:(j + 1) * k]))
            s["phase"] = int(round(s["phase"]))
            out[u] = s
        return out

    def _sampled(self) -> list[str]:
        return [*super()._sampled(), *self._row_names()]

    def _bind_columns(self) -> None:
        """The rows' columns in the roles' units, and the raw columns of the stop rules when the positions' units
        let the C loop work on raw values (one factor, no offset; the phase unconverted), else None: every step
        is then taken alone."""
        self._row_cols = self.columns(self._row_names())
        conv = self.scenario.unit_conversion
        pos = [(c, n) for c in (*self.uavs, *self.usvs) for n in ("x", "y")]
        convs = {conv(c, n) for c, n in pos}
        out = None
        if len(convs) == 1 and None not in convs and all(conv(u, "phase") == (1.0, 0.0) for u in self.uavs):
            f, o = next(iter(convs))
            own = self._own
            if o == 0.0 and f != 0.0 and all(f"{c}.{n}" in own for c, n in pos):
                out = {"scale": 1.0 / abs(f),
                       **{u: (own[f"{u}.x"], own[f"{u}.y"], own[f"{u}.phase"]) for u in self.uavs},
                       **{u: (own[f"{u}.x"], own[f"{u}.y"]) for u in self.usvs}}
        self._stop_cols = out

    # ---- episode ----

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._begin_episode(seed)
        s = self.settings
        self.agents = list(self.possible_agents)
        usv, probe, uav = self.usv_state(), self.probe_state(), self.uav_state()
        self._usv_now = (self.master.tick, usv)
        self._new_links()
        self.read_by = dict.fromkeys(self.usvs)
        for u, v in self.vehicles.items():
            d = min(math.hypot(usv[u]["x"] - uav[a]["x"], usv[u]["y"] - uav[a]["y"]) for a in self.uavs)
            v.reset_mission(probe[u]["T_true"], probe[u]["T"], usv[u]["psi"], d, self._off_course(usv[u]))
        for u, air in self.aircraft.items():
            air.reset_fleet(uav[u], float(np.clip(20.0, *air.V_limits)), self._energy_account(air, uav[u]))
            air.reserve_margin = self._reserve_left(air, uav[u]["x"], uav[u]["y"], uav[u]["energy_used"])
        self.network = BeidouNetwork(s.beidou_loss, s.beidou_delay, self.episode_seed)
        self.knowledge = {a: {} for a in self.possible_agents}
        n = len(self.possible_agents)
        self._known = np.full((n, n, 7), np.nan)  # receiver, sender: x, y, speed, phase, soc, data left, time
        if s.comms == "ideal":
            shared: dict[str, Report] = {}
            self.knowledge = {a: shared for a in self.possible_agents}
        self._near = np.zeros((len(self.uavs), len(self.uavs)), dtype=bool)
        self.min_separation_m, self.near_misses, self._near_now = math.inf, 0, 0
        self._last_msg_time = -1.0
        self._bits_hist = {}
        row = self._row_reader.read()[None, :]
        self._send_reports(np.array([self.master.time]), row)
        self._book_separation(np.array([self.master.time]), row)
        self._pos = self._positions(row[0])
        obs, infos = {}, {}
        summary = dict(zip(self.usvs, summaries([v.filter for v in self.vehicles.values()])))
        obs = self._observe_all(self.agents, usv, uav)
        for a in self.agents:
            infos[a] = self._info(a, usv, uav, summary)
        for u, v in self.vehicles.items():
            v.path.append((usv[u]["x"], usv[u]["y"]))
        return obs, self.note_episode(infos)

    def step(self, actions: dict[str, np.ndarray]):
        s = self.settings
        # the USVs' outputs as the last reset or step read them, where no step was taken since (nothing else
        # writes their inputs in between): a fleet's read costs ~0.5 ms
        now = self._usv_now
        usv = now[1] if now is not None and now[0] == self.master.tick else self.usv_state()
        for a in self.agents:
            act = [clamp(x, -1.0, 1.0) for x in np.asarray(actions[a], dtype=float).reshape(-1).tolist()]
            air = self.aircraft.get(a)
            if air is not None:
                air.V_cmd = action_speed(act[0], *air.V_limits)
                air.action_change = abs(act[0] - air.last_action)
                air.last_action = act[0]
                air.home_flag = len(act) > 1 and act[1] > 0.0
                if air.reserve_return:
                    air.V_cmd = air.V_best  # the battery reserve flies it home at best-range speed, whatever it asks
            else:
                v = self.vehicles[a]
                v.last_action = act[0]
                v.psi_cmd = usv[a]["psi"] + v.direction * act[0] * math.radians(s.heading_range_deg)
                v.U_cmd = action_speed(act[1], *v.U_limits)
        for u, air in self.aircraft.items():
            if u not in self.agents:
                air.action_change = 0.0
        self.write_commands()
        self.uav_speed.write([air.V_cmd for air in self.aircraft.values()])
        for u, air in self.aircraft.items():  # home now: outbound with a free radio
            if air.home_flag and not air.turned and air.phase == OUTBOUND and self.links[u].active is None:
                self._turn(u)
        self._read_now = read_now = []
        self._near_now = 0
        filters = [v.filter for v in self.vehicles.values()]
        self._filter_bank = bank = TemperatureBank.start(filters)  # the thermometers stepped together
        try:
            self.advance()
        except BaseException:
            if bank is not None:
                bank.write_back()
            raise
        finally:
            self._filter_bank = None
        usv, uav = self.usv_state(), self.uav_state()
        self._usv_now = (self.master.tick, usv)
        summary = dict(zip(self.usvs, bank.summaries() if bank is not None else summaries(filters)))
        over = (all(a.done for a in self.aircraft.values())
                or (not self._unread() and not any(a.flying_mission for a in self.aircraft.values())))
        truncated = self.truncated_now and not over
        rewards = {a: float(r) for a, r in self._rewards(uav, read_now, over or truncated, usv).items()}
        terms, truncs, infos = {}, {}, {}
        obs = self._observe_all(self.agents, usv, uav)
        for a in list(self.agents):
            infos[a] = self._info(a, usv, uav, summary)
            done = over or self._is_done(a)
            terms[a] = bool(done)
            truncs[a] = bool(truncated and not done)
        for u, v in self.vehicles.items():
            v.path.append((usv[u]["x"], usv[u]["y"]))
        for u, air in self.aircraft.items():
            air.prev_V = uav[u]["V"]
        self._end_step(terms, truncs, infos, lambda: self.metrics(uav))
        return obs, rewards, terms, truncs, infos

    def _is_done(self, agent: str) -> bool:
        air = self.aircraft.get(agent)
        if air is not None:
            return air.done
        return self.vehicles[agent].read_time is not None

    def _unread(self) -> list[str]:
        return [u for u, v in self.vehicles.items() if v.read_time is None]

    def _unread_mask(self) -> np.ndarray:
        """Which USVs are unread, in their order (a new array)."""
        return np.fromiter((v.read_time is None for v in self.vehicles.values()), dtype=bool, count=len(self.usvs))

    def _turn(self, u: str) -> None:
        writer = self.uav_turn[u]
        if writer is not None:
            writer.write([1.0])
            self.aircraft[u].turned = True
            self.emit("home_commanded", f"{u} commanded home", agent=u)

    # ---- the co-simulation steps of a decision (MissionEnv.advance) ----

    def _feed_filters(self, block: Block) -> None:
        self._block = block  # every block's rows, its last included, for the bookkeeping after its last step
        self._bits_start = dict(self.bits_left)  # the data left before the block's steps
        super()._feed_filters(block)

    def _block_plan(self, n: int) -> tuple[int, list]:
        """Quiet steps end at a UAV's launch time, where a UAV's phase changes, where a flying UAV comes within
        radio range of an unread USV other than its link's, where that one leaves the range, and at the step
        its data is all read. Reports and near misses are booked from the rows."""
        cols, m, s = self._stop_cols, self.master, self.settings
        if cols is None or self._last_msg_time < 0 or self._pos is None:
            return 1, []
        times = m.start_time + np.arange(m.tick + 1, m.tick + n + 1, dtype=np.int64) * m.step_size
        due = np.zeros(n, dtype=bool)
        for air in self.aircraft.values():
            if not air.launched and not air.home_flag:
                due |= times >= air.launch_time
        hit = np.flatnonzero(due)
        if hit.size:
            n = int(hit[0]) + 1
        stops: list = []
        r = s.d_max * cols["scale"]
        ux, uy, sx, sy = self._pos
        # the unread USVs no radio serves (a link's own end is its UAV's event), and their distances from each UAV
        # (numpy's hypot: only to pick the candidates, each then measured as before)
        free = self._unread_mask()
        for link in self.links.values():
            if link.active is not None:
                free[self._usv_index[link.active]] = False
        ks = np.flatnonzero(free)
        dist = np.hypot(sx[ks][None, :] - ux[:, None], sy[ks][None, :] - uy[:, None])
        reach = s.d_max + CLOSING_MAX * n * m.step_size
        for j, (u, air) in enumerate(self.aircraft.items()):
            if air.done:
                continue
            xc, yc, pc = cols[u]
            stops.append(Differs(pc, float(air.phase)))
            link = self.links[u]
            flying = air.phase in FLYING
            if link.active is not None and not flying:
                return 1, []  # the link ends at the next step
            if not flying:
                continue
            if not air.reserve_return and self.uav_turn[u] is not None:
                n = min(n, steps_before(air.reserve_margin, air.reserve_rate, m.step_size, n))
            near = reach + air.V_limits[1] * n * m.step_size
            # a USV in range while the radio serves a nearer one: no event until it could be the nearer, the
            # two distances closing at most twice the fastest a UAV and a USV move
            d_active = (math.hypot(sx[self._usv_index[link.active]] - ux[j], sy[self._usv_index[link.active]] - uy[j])
                        if link.active is not None else math.inf)
            closing = 2.0 * (air.V_limits[1] + CLOSING_MAX) * m.step_size
            for k in ks[dist[j] <= near * (1.0 + 1e-9) + 1.0].tolist():  # every one within `near`, and a margin
                name = self.usvs[k]
                d = math.hypot(sx[k] - ux[j], sy[k] - uy[j])
                if d > near:
                    continue
                if d_active < d <= s.d_max * 0.999:
                    n = min(n, max(1, int((d - d_active) / closing) - 1))
                else:
                    stops.append(Within(xc, yc, *cols[name], r * (1.0 + 1e-9) + 1e-9))
            if link.active is not None:
                stops.append(Beyond(xc, yc, *cols[link.active], r * (1.0 - 1e-9) - 1e-9))
                n = link.steps_to_empty(self.scenario.step_size, n)
        return n, stops

    def _quiet_rows(self, block: Block) -> None:
        """The steps before a block's last: the data each active link moves, step by step (kept for the reports
        sent on those steps), derived yaw rates."""
        k = block.rows.shape[0] - 1
        h, rate = self.scenario.step_size, self.settings.link_rate
        for u, link in self.links.items():
            if link.active is None:
                continue
            name = link.active
            bits, hist = self.bits_left[name], []
            for _ in range(k):
                bits = max(0.0, bits - rate * h)
                hist.append(bits)
            self.bits_left[name] = bits
            self._bits_hist[name] = hist
            air = self.aircraft[u]
            air.served[name] = air.served.get(name, 0) + k
        if self.derived_r:
            vals = self._row_cols(block.rows[:-1])
            base = len(ROW_UAV) * len(self.uavs) + len(ROW_USV) * len(self.usvs)
            for j, u in enumerate(self.derived_r):
                for t, psi in zip(block.times[:-1].tolist(), vals[:, base + j].tolist()):
                    self._yaw_rate(u, psi, t)

    def _positions(self, row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, b = len(ROW_UAV), len(ROW_USV)
        m = a * len(self.uavs)
        n = len(self.usvs)
        return row[0:m:a], row[1:m:a], row[m:m + b * n:b], row[m + 1:m + b * n:b]

    def _step_logic(self) -> None:
        """The bookkeeping of a block's rows (near misses, tracks) and the mission logic of its last step on the
        FMUs' state then: flight events, launches, the radios, the commanded turns home, the reports."""
        block, h, t = self._block, self.scenario.step_size, self.master.time
        vals = self._row_cols(block.rows)
        self._book_separation(block.times, vals)
        a = len(ROW_UAV)
        for j, air in enumerate(self.aircraft.values()):
            air.path.extend(zip(vals[:, a * j].tolist(), vals[:, a * j + 1].tolist()))
        last = vals[-1]
        ux, uy, sx, sy = self._pos = self._positions(last)
        for j, (u, air) in enumerate(self.aircraft.items()):
            phase = int(round(last[a * j + 3]))
            self._flight_event(u, air, phase, ux[j], uy[j])
            if not air.launched and not air.home_flag and t >= air.launch_time and phase == ON_DECK:
                self.uav_launch[u].write([1.0])
                air.launched = True
        unread = self._unread_mask()
        taken: set[str] = set()
        dists = np.hypot(sx[None, :] - ux[:, None], sy[None, :] - uy[:, None])  # UAV x USV
        in_range = dists <= self.settings.d_max
        for j, (u, air) in enumerate(self.aircraft.items()):
            link = self.links[u]
            flying = air.phase in FLYING
            dist = dists[j]
            cand = np.flatnonzero(unread & in_range[j])
            distances = {self.usvs[k]: float(dist[k]) for k in cand.tolist() if self.usvs[k] not in taken}
            for kind, name in link.update(distances, flying, h):
                dm = float(dist[self._usv_index[name]])
                if kind == "data_read":
                    self.vehicles[name].read_time = t
                    self.read_by[name] = u
                    air.reads.append(name)
                    air.served[name] = air.served.get(name, 0) + 1
                    unread[self._usv_index[name]] = False
                    self._read_now.append(name)
                    self.emit("data_read", f"{name}: all data read by {u}", agent=name, uav=u, distance_m=dm)
                else:
                    self.emit(kind, f"{kind.replace('_', ' ')}: {u} - {name}", agent=name, uav=u, distance_m=dm)
            if link.active is not None:
                air.served[link.active] = air.served.get(link.active, 0) + 1
                taken.add(link.active)
            if air.home_flag and not air.turned and air.phase == OUTBOUND and link.active is None:
                self._turn(u)
        self._battery_reserve(last)
        self._send_reports(block.times, vals)
        self._bits_hist = {}

    def _reserve_left(self, air: FleetUav, x: float, y: float, energy_used: float) -> float:
        way_home = math.hypot(x - air.home[0], y - air.home[1])
        return margin_left(self.settings.battery_reserve, air.model, air.wh_per_m, energy_used, way_home)

    def _battery_reserve(self, row: np.ndarray) -> None:
        """The battery reserve on every UAV in flight that it has not sent home yet (and that can be turned), from
        a block's last row: with no more energy left than the way home needs, the UAV turns home and flies at
        best-range speed."""
        if self.settings.battery_reserve is False:
            return
        a, fired = len(ROW_UAV), False
        for j, (u, air) in enumerate(self.aircraft.items()):
            if air.phase not in FLYING or air.reserve_return or self.uav_turn[u] is None:
                continue
            x, y, used = float(row[a * j]), float(row[a * j + 1]), float(row[a * j + USED])
            air.reserve_margin = self._reserve_left(air, x, y, used)
            if air.reserve_margin > 0:
                continue
            if air.phase == OUTBOUND and not air.turned:
                self.uav_turn[u].write([1.0])
                air.turned = True
            air.reserve_return = fired = True
            air.V_cmd = air.V_best
            self.emit("reserve_return", f"{u}: battery reserve, home at best-range speed", level="warning",
                      agent=u, x=x, y=y, energy_wh=used, energy_left_wh=air.E_bat - used,
                      radio=self.links[u].active)
        if fired:
            self.uav_speed.write([air.V_cmd for air in self.aircraft.values()])

    def _flight_event(self, u: str, air: FleetUav, phase: int, x: float, y: float) -> None:
        if phase == air.phase:
            return
        names = {TAKE_OFF: ("launched", "took off"), OUTBOUND: ("outbound", "is wing-borne, outbound"),
                 INBOUND: ("turned_back", "turned back"), LANDED: ("landed", "landed"),
                 EMPTY: ("battery_empty", "battery empty")}
        name, text = names.get(phase, (f"phase_{phase}", f"phase {phase}"))
        self.emit(name, f"{u} {text}", level="error" if phase == EMPTY else "info", agent=u, x=x, y=y)
        air.phase = phase

    def _book_separation(self, times: np.ndarray, vals: np.ndarray) -> None:
        """Near misses in rows: two UAVs airborne (take-off to landing) closer than separation_m horizontally;
        each pair counts once a time it comes closer (the row it does, an event)."""
        M = len(self.uavs)
        if M < 2:
            return
        a = len(ROW_UAV)
        x, y, ph = vals[:, 0:a * M:a], vals[:, 1:a * M:a], vals[:, 3:a * M:a]
        air = (ph >= TAKE_OFF) & (ph <= INBOUND)
        iu = self._pairs
        both = air[:, iu[0]] & air[:, iu[1]]  # per row and pair i < j
        if not both.any():  # no two airborne together: no separation to book, no pair inside
            if self._near.any():
                self._near = np.zeros((M, M), dtype=bool)
            return
        d2 = (x[:, iu[0]] - x[:, iu[1]]) ** 2 + (y[:, iu[0]] - y[:, iu[1]]) ** 2
        self.min_separation_m = min(self.min_separation_m, math.sqrt(float(d2[both].min())))
        sep = self.settings.separation_m
        inside = both & (d2 < sep * sep)
        prev = np.vstack([self._near[iu][None, :], inside[:-1]])
        entered = inside & ~prev
        for r, p in zip(*np.nonzero(entered)):
            i, j = self.uavs[iu[0][p]], self.uavs[iu[1][p]]
            d = math.sqrt(float(d2[r, p]))
            self._events.append((float(times[r]), "near_miss", f"near miss: {i} and {j} {d:.0f} m apart",
                                 {"level": "warning", "agent": i, "other": j, "distance_m": d}))
        n = int(entered.sum())
        self.near_misses += n
        self._near_now += n
        near = np.zeros((M, M), dtype=bool)
        near[iu] = inside[-1]
        self._near = near

    # ---- BeiDou reports, from the rows ----

    def _send_reports(self, times: np.ndarray, vals: np.ndarray) -> None:
        """The reports due on the rows' steps (every agent's at every step with ideal comms), sent in the order
        of single steps (by step, then by agent), and what has arrived by the last row's time. Agent k reports
        at offset k period / n as the single-UAV mission's BeidouSchedule.due says, with the same float
        operations, for all agents and rows at once."""
        s, agents = self.settings, self.possible_agents
        t_last = float(times[-1])
        if s.comms == "ideal":
            shared = self.knowledge[agents[0]]
            for k, a in enumerate(agents):
                rep = shared[a] = self._report(k, a, t_last, vals[-1], 0, 0)
                self._known[:, k] = (rep.x, rep.y, rep.speed, rep.phase, rep.soc, rep.data_left, rep.time)
            self._last_msg_time = t_last
            return
        n, P = len(agents), s.beidou_period
        offs = np.arange(n) * P / n
        prev = np.concatenate(([self._last_msg_time], times[:-1]))
        due = (np.floor((times[:, None] - offs) / P) > np.floor((prev[:, None] - offs) / P)) & (times[:, None] >= offs)
        if self._last_msg_time < 0:
            due[0] = times[0] >= offs
        rows, senders = np.nonzero(due)  # row-major: by step, then by agent
        last = len(times) - 1
        others = self._others
        for r, k in zip(rows.tolist(), senders.tolist()):
            rep = decode(encode(self._report(k, agents[k], float(times[r]), vals[r], r, last), s.beidou_bytes))
            self.network.broadcast(float(times[r]), k, others[k][0], rep)  # to every other agent, in their order
        arrived = self.network.arrivals_grouped(t_last)
        if arrived:
            known = [self.knowledge[a] for a in agents]
            for js, k, rep in arrived:  # in sending order: the last report wins
                sender = agents[k]
                for j in js:
                    known[j][sender] = rep
                self._known[others[k][1] if js is others[k][0] else list(js), k] = (
                    rep.x, rep.y, rep.speed, rep.phase, rep.soc, rep.data_left, rep.time)
        self._last_msg_time = t_last

    def _report(self, k: int, agent: str, t: float, row: np.ndarray, r: int, last: int) -> Report:
        """Agent k's report from row r of a block whose last row is `last`: its data left then (the link's bits
        step by step on the quiet rows, as at the block's start for a USV no link drained before its last)."""
        M, a, b = len(self.uavs), len(ROW_UAV), len(ROW_USV)
        if agent in self.aircraft:
            j = k - len(self.usvs)
            x, y, V, ph, soc, _used = row[a * j:a * j + a].tolist()
            return Report(k, t, x, y, V, int(round(ph)), soc, 0.0)
        x, y, U, soc = row[a * M + b * k:a * M + b * k + b].tolist()
        if r == last:
            bits = self.bits_left[agent]
        else:
            hist = self._bits_hist.get(agent)
            bits = hist[r] if hist is not None else self._bits_start[agent]
        return Report(k, t, x, y, U, 0, soc, bits / (self.settings.data_volume * 8.0))

    # ---- rewards ----

    def _energy_account(self, air: FleetUav, uav: dict) -> float:
        if not self.settings.home_energy or uav["phase"] in (ON_DECK, LANDED):
            return uav["energy_used"]
        return uav["energy_used"] + air.wh_per_m * math.hypot(uav["x"] - air.home[0], uav["y"] - air.home[1])

    def _off_course(self, st: dict) -> float:
        """A USV's distance from the nearest UAV course (the segment from the ship out to range_out) [m]."""
        best = math.inf
        for air in self.aircraft.values():
            along, cross = air.frame(st["x"], st["y"])
            if along < 0:
                d = math.hypot(along, cross)
            elif along > air.range_out:
                d = math.hypot(along - air.range_out, cross)
            else:
                d = abs(cross)
            best = min(best, d)
        return best

    def _rewards(self, uav: dict, read_now: list[str], ending: bool, usv: dict) -> dict[str, float]:
        s = self.settings
        r = 10.0 * len(read_now)
        for u, air in self.aircraft.items():
            account = self._energy_account(air, uav[u])
            r -= s.energy_weight * (account - air.energy_account) / air.E_bat
            air.energy_account = account
            r -= s.speed_penalty * air.action_change
        r -= s.near_miss_penalty * self._near_now
        unread = self._unread()
        for u in [*unread, *read_now]:
            v, off = self.vehicles[u], self._off_course(usv[u])
            r -= s.approach_weight * (off - v.prev_off_course) / s.d_scale
            v.prev_off_course = off
        if ending:
            r -= 10.0 * len(unread)
            if not unread and not any(air.phase == EMPTY for air in self.aircraft.values()):
                r += 5.0
            r -= s.crash_penalty * sum(air.phase == EMPTY for air in self.aircraft.values())
        return dict.fromkeys(self.agents, r)

    # ---- observations ----

    def _observe_all(self, agents: list[str], usv: dict, uav: dict) -> dict[str, np.ndarray]:
        """Every agent's observation at once (the module docstring), from what it knows (`_known`: the reports
        that reached it, per receiver and sender: x, y, speed, phase, soc, data left, time; NaN: none)."""
        s = self.settings
        scale, period, t = s.d_scale, s.beidou_period, self.master.time
        N, M = len(self.usvs), len(self.uavs)
        K = self._known
        ku, ka = s.k_usvs, s.k_uavs
        airs = list(self.aircraft.values())
        ox = np.array([a.course_origin[0] for a in airs])
        oy = np.array([a.course_origin[1] for a in airs])
        c, sn = np.cos([a.course for a in airs]), np.sin([a.course for a in airs])
        out: dict[str, np.ndarray] = {}
        usv_rows = [k for k, a in enumerate(self.usvs) if a in agents]
        if usv_rows:
            idx = np.array(usv_rows)
            P = np.array([[usv[self.usvs[k]]["x"], usv[self.usvs[k]]["y"]] for k in usv_rows])
            Kr = K[:N] if len(usv_rows) == N else K[idx]
            A = Kr[:, N:, :]                                         # (n, M, 7): the UAVs as each USV knows them
            age = t - A[:, :, 6]
            valid = np.isfinite(A[:, :, 6])
            d = np.hypot(A[:, :, 0] - P[:, :1], A[:, :, 1] - P[:, 1:])
            mine = (P[:, :1] - ox) * c + (P[:, 1:] - oy) * sn        # own along each UAV's course
            cross = -(P[:, :1] - ox) * sn + (P[:, 1:] - oy) * c
            theirs = (A[:, :, 0] - ox) * c + (A[:, :, 1] - oy) * sn
            fa = np.stack([(mine - theirs) / scale, cross / scale, d / scale, A[:, :, 3] / 5.0, A[:, :, 4],
                           age / period, np.ones_like(d)], axis=2)
            fa_sel = self._nearest(fa, np.where(valid, d, np.inf), ka)
            Uk = Kr[:, :N, :]                                        # (n, N, 7): the USVs as each USV knows them
            dx, dy = Uk[:, :, 0] - P[:, :1], Uk[:, :, 1] - P[:, 1:]
            du = np.hypot(dx, dy)
            unread = np.isfinite(Uk[:, :, 6]) & (Uk[:, :, 5] > 0.0)
            unread[np.arange(idx.size), idx] = False
            order, ok = self._order(np.where(unread, du, np.inf), ku)  # the features of the k nearest only

            def pick(x: np.ndarray) -> np.ndarray:
                return np.take_along_axis(x, order, axis=1)
            fu_sel = self._selected([pick(dx) / scale, pick(dy) / scale, pick(Uk[:, :, 5]),
                                     (t - pick(Uk[:, :, 6])) / period], ok, ku)
            n_unread = unread.sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                mdx = np.where(n_unread > 0, np.where(unread, dx, 0.0).sum(axis=1) / np.maximum(n_unread, 1), 0.0)
                mdy = np.where(n_unread > 0, np.where(unread, dy, 0.0).sum(axis=1) / np.maximum(n_unread, 1), 0.0)
            flying = (valid & (A[:, :, 3] >= TAKE_OFF) & (A[:, :, 3] <= INBOUND)).sum(axis=1) / M
            min_age = np.where(valid, age, np.inf).min(axis=1)
            # every USV's own values and summaries as columns, with the float operations of one USV at a time
            names = [self.usvs[k] for k in usv_rows]
            vs = [self.vehicles[a] for a in names]
            volume = self.settings.data_volume * 8.0
            own = np.empty((len(names), USV_OWN))
            own[:, 0] = [usv[a]["U"] for a in names]
            own[:, 0] /= [v.U_limits[1] for v in vs]
            own[:, 1] = [self.bits_left[a] for a in names]
            own[:, 1] /= volume                                     # fraction_left
            own[:, 2] = [usv[a]["soc"] for a in names]
            own[:, 3] = t / self.scenario.duration
            own[:, 4] = np.where(np.isfinite(min_age), min_age / period, OBS_LIMIT)
            summary = np.empty((len(names), SUMMARY))
            summary[:, 0] = n_unread + np.array([v.read_time is None for v in vs], dtype=float)
            summary[:, 0] /= N
            summary[:, 1], summary[:, 2], summary[:, 3] = mdx / scale, mdy / scale, flying
            obs = self._clipped(np.concatenate([own, fa_sel.reshape(len(names), -1), fu_sel.reshape(len(names), -1),
                                                summary], axis=1))
            out.update(zip(names, obs))
        live = [j for j, u in enumerate(self.uavs) if u in agents]
        if live:  # every UAV at once, each row with the float operations of one UAV at a time
            jj = np.array(live)
            names = [self.uavs[j] for j in live]
            R = K[N + jj]                                            # (m, N + M, 7): what each UAV knows
            X0 = np.array([uav[u]["x"] for u in names])[:, None]
            Y0 = np.array([uav[u]["y"] for u in names])[:, None]
            cj, sj = c[jj][:, None], sn[jj][:, None]
            own, own_cross = [], []
            for u in names:
                st, air, link = uav[u], self.aircraft[u], self.links[u]
                along0, cross0 = air.frame(st["x"], st["y"])
                own_cross.append(cross0)
                own.append([along0 / scale, cross0 / scale, st["V"] / air.V_limits[1], st["phase"] / 5.0, st["soc"],
                            t / self.scenario.duration, float(air.home_flag), float(link.active is not None),
                            self.fraction_left(link.active) if link.active is not None else 0.0])
            Uk = R[:, :N]
            unread = np.isfinite(Uk[:, :, 6]) & (Uk[:, :, 5] > 0.0)
            for r, u in enumerate(names):
                for name in self.aircraft[u].reads:
                    unread[r, self._usv_index[name]] = False
            dx, dy = Uk[:, :, 0] - X0, Uk[:, :, 1] - Y0
            along, cross = dx * cj + dy * sj, -dx * sj + dy * cj
            du = np.hypot(dx, dy)
            order, ok = self._order(np.where(unread, du, np.inf), ku)

            def pick(x: np.ndarray) -> np.ndarray:
                return np.take_along_axis(x, order, axis=1)
            fu_sel = self._selected([pick(along) / scale, (np.array(own_cross)[:, None] + pick(cross)) / scale,
                                     pick(du) / scale, pick(Uk[:, :, 5]), (t - pick(Uk[:, :, 6])) / period], ok, ku)
            Ak = R[:, N:]
            others = np.isfinite(Ak[:, :, 6])
            others[np.arange(jj.size), jj] = False
            ax, ay = Ak[:, :, 0] - X0, Ak[:, :, 1] - Y0
            da = np.hypot(ax, ay)
            fa = np.stack([(ax * cj + ay * sj) / scale, (-ax * sj + ay * cj) / scale, da / scale,
                           Ak[:, :, 3] / 5.0, Ak[:, :, 4], (t - Ak[:, :, 6]) / period, np.ones_like(da)], axis=2)
            fa_sel = self._nearest(fa, np.where(others, da, np.inf), ka)
            airborne = others & (Ak[:, :, 3] >= TAKE_OFF) & (Ak[:, :, 3] <= INBOUND)
            summary = []
            for r in range(len(names)):
                mask = unread[r]
                n_unread = int(mask.sum())
                n_others = int(others[r].sum())
                summary.append([n_unread / N, float(along[r][mask].mean()) / scale if n_unread else 0.0,
                                float(cross[r][mask].mean()) / scale if n_unread else 0.0,
                                float(airborne[r].sum()) / max(n_others, 1) if n_others else 0.0])
            obs = self._clipped(np.concatenate([np.array(own), fu_sel.reshape(len(names), -1),
                                                fa_sel.reshape(len(names), -1), np.array(summary)], axis=1))
            out.update(zip(names, obs))
        return out

    @staticmethod
    def _order(dist: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Per row of `dist` (rows, others): the indices of the k least, nearest first (ties: the lower index), and
        which of them are finite (known)."""
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]
        return order, np.isfinite(np.take_along_axis(dist, order, axis=1))

    @staticmethod
    def _selected(columns: list[np.ndarray], ok: np.ndarray, k: int) -> np.ndarray:
        """The features (`columns`, each rows x picked, then a validity 1) of the picked others as `_nearest`
        gives them: zeros (validity 0) where not known or fewer than k."""
        rows, n = ok.shape
        out = np.zeros((rows, k, len(columns) + 1))
        if n:
            take = np.stack([*columns, np.ones(ok.shape)], axis=2)
            out[:, :n] = np.where(ok[:, :, None], take, 0.0)
        return out

    @staticmethod
    def _nearest(feats: np.ndarray, dist: np.ndarray, k: int) -> np.ndarray:
        """Per row of `feats` (rows, others, width): the k others of least finite `dist`, nearest first (ties:
        the lower index), zeros (validity 0) where fewer are known."""
        rows, n, width = feats.shape
        out = np.zeros((rows, k, width))
        if n == 0:
            return out
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]
        take = np.take_along_axis(feats, order[:, :, None], axis=1)
        ok = np.isfinite(np.take_along_axis(dist, order, axis=1))
        out[:, :order.shape[1]] = np.where(ok[:, :, None], take, 0.0)
        return out

    @staticmethod
    def _clipped(vec: np.ndarray) -> np.ndarray:
        """NaN (nothing known) and infinities to the limits, everything clipped to them."""
        return np.clip(np.nan_to_num(vec, nan=OBS_LIMIT, posinf=OBS_LIMIT, neginf=-OBS_LIMIT),
                       -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    def _info(self, agent: str, usv: dict, uav: dict, summary: dict[str, SensorSummary]) -> dict[str, Any]:
        known = self.knowledge[agent]
        others = dict(known)  # every report it has, but its own
        others.pop(agent, None)
        info: dict[str, Any] = {"knowledge": others}
        air = self.aircraft.get(agent)
        if air is not None:
            info["state"] = dict(uav[agent])
            link, volume = self.links[agent], self.settings.data_volume * 8.0
            step_bits = self.settings.link_rate * self.scenario.step_size
            info["radio"] = {"active": link.active, "reads": list(air.reads),
                             "received": {u: min(1.0, n * step_bits / volume) for u, n in air.served.items()}}
            info["home_requested"], info["turned"], info["launched"] = air.home_flag, air.turned, air.launched
        else:
            st, v = usv[agent], self.vehicles[agent]
            info["state"] = dict(st)
            info["heading_obs"] = onboard_observation(
                summary[agent], v.T_target, self.pol, v.direction, st["r"], v.r_max, v.last_action,
                self.settings.T_scale, self.horizon, U=st["U"], e_scale=self.settings.tolerance_m)
            info["sensor"] = sensor_info(summary[agent], v.T_target, self.pol, v.direction, st)
            info["data_left"] = self.fraction_left(agent)
        return info

    # ---- what is known before the mission ----

    def plan(self) -> dict[str, Any]:
        """What every agent knows before the mission: each UAV's flight plan and model, the vehicles' limits, the
        radio and the messages. Only a planner asks for it (what only it needs is read here)."""
        par, s = self.start_value, self.settings
        uavs = {}
        for u, air in self.aircraft.items():
            uavs[u] = {"launch_time": air.launch_time, "course_origin": air.course_origin, "course": air.course,
                       "V_limits": air.V_limits, "range_out": air.range_out, "E_bat": air.E_bat, "home": air.home,
                       "t_vtol": float(par(u, "t_vtol", "the plan's take-off time")),
                       "E_vtol": float(par(u, "E_vtol", "the plan's take-off energy")),
                       "c1": float(par(u, "c1", "its cruise power")), "c2": float(par(u, "c2", "its cruise power"))}
        return {"uavs": uavs, "usvs": list(self.usvs), "d_max": s.d_max,
                "link_time": s.data_volume * 8.0 / s.link_rate, "link_rate": s.link_rate,
                "usv_limits": {u: v.U_limits for u, v in self.vehicles.items()},
                "usv_nominal": {u: v.U0 for u, v in self.vehicles.items()}, "direction": self.direction,
                "eddy_centre": (float(par(self.eddy, "x0", "the plan's eddy centre")),
                                float(par(self.eddy, "y0", "the plan's eddy centre"))),
                "control_period": s.control_period, "step_size": self.scenario.step_size,
                "duration": self.scenario.duration, "comms": s.comms, "beidou_period": s.beidou_period,
                "beidou_bytes": s.beidou_bytes, "beidou_delay": s.beidou_delay,
                "agent_index": dict(self.agent_index)}

    # ---- metrics ----

    def metrics(self, uav: dict | None = None) -> dict[str, Any]:
        uav = uav or self.uav_state()
        n = len(self.usvs)
        read_times = {u: v.read_time for u, v in self.vehicles.items()}
        n_read = sum(t is not None for t in read_times.values())
        energy = {u: float(uav[u]["energy_used"]) for u in self.uavs}
        total = float(sum(energy.values()))
        landed = {u: uav[u]["phase"] == LANDED for u in self.uavs}
        empty = {u: uav[u]["phase"] == EMPTY for u in self.uavs}
        launched = {u: a.launched for u, a in self.aircraft.items()}
        reserve = {u: a.reserve_return for u, a in self.aircraft.items()}
        return {
            "usvs": n,
            "usvs_read": n_read,
            "fraction_read": n_read / n,
            "success": bool(n_read == n and all(landed[u] or not launched[u] for u in self.uavs)),
            "uav_energy_wh": total,
            "uav_energy_wh_per_uav": energy,
            "usvs_read_per_wh": n_read / total if total > 0 else None,
            "time_to_read_all_s": max(read_times.values()) if n_read == n else None,
            "uav_distance_km": float(sum(uav[u]["distance"] for u in self.uavs)) / 1000.0,
            "uav_distance_km_per_uav": {u: float(uav[u]["distance"]) / 1000.0 for u in self.uavs},
            "uav_energy_left_wh": float(sum(max(0.0, a.E_bat - energy[u]) for u, a in self.aircraft.items())),
            "uav_landed": landed,
            "uav_battery_empty": empty,
            "uav_launched": launched,
            "uavs_launched": sum(launched.values()),
            "uavs_landed": sum(landed.values()),
            "uavs_battery_empty": sum(empty.values()),
            "uav_reserve_return": reserve,
            "uavs_reserve_return": sum(reserve.values()),
            "usvs_read_per_uav": {u: len(a.reads) for u, a in self.aircraft.items()},
            "near_miss_separation_m": self.settings.separation_m,
            "uav_near_misses": self.near_misses,
            "uav_min_separation_m": self.min_separation_m if math.isfinite(self.min_separation_m) else None,
            "mission_time_s": self.master.time,
            "read_times_s": read_times,
            "read_by": dict(self.read_by),
        }

    def state(self) -> np.ndarray:
        usv, uav = self.usv_state(), self.uav_state()
        parts = [[usv[u]["x"], usv[u]["y"], usv[u]["U"], self.fraction_left(u)] for u in self.usvs]
        parts += [[uav[u]["x"], uav[u]["y"], uav[u]["V"], uav[u]["phase"]] for u in self.uavs]
        return np.asarray(parts, dtype=np.float32).ravel()
