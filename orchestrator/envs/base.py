"""What both missions share: a scenario's master, episodes and seeds, decisions that span many
co-simulation steps with sensor samples inside, the vehicles' FMU outputs, events, and rendering.

The FMUs carry the physics; an environment holds only mission logic on top of the master. It knows
nothing of agents: it takes actions and hands out observations, rewards and infos.

Each USV's mission state is one record (UsvState, extended per mission) in `env.vehicles`; a record's
`reset` starts its episode, so an env has every attribute from `__init__` on. What the FMUs define (speed
limits, start speed, ...) is read from the scenario or the FMU's start value (`start_value`), never assumed.

A scenario family (orchestrator.families) draws parameters and mission settings anew for each episode, from its
seed: `_begin_episode` sets `settings` to the episode's, passes the drawn parameters to the FMUs,
answers `start_value` with them, and re-derives what the env took from them (`_redraw`); `episode_parameters`
(also in each agent's infos at reset) says what was drawn. The spaces never change between episodes.

Every value read from or written to a component, and every parameter, is in its role's unit
(orchestrator.roles): `reader` and `writer` convert from and to each FMU's unit (orchestrator.units), at no
cost where they are the same. Optional USV outputs an FMU lacks read as NaN; the env then derives the yaw
rate `r` from successive headings (`usv_state`) and reports the metrics it cannot compute as unavailable
(`unavailable`).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
from pettingzoo import ParallelEnv

from ..families import HELDOUT_SEED_MIN, Distribution, draw_all
from ..sampling import Block, Sampler
from ..scenario import Scenario, ScenarioError
from ..units import Linear, RoleReader, RoleWriter
from .geometry import wrap
from .sensing import CompassFilter, TemperatureBank, TemperatureFilter, add_columns
from .settings import episode_settings, mission_family, per_agent

# What `start_value` found missing while `missing_parameters` gathers: (component, name) -> (where, what, key).
_MISSING: ContextVar[dict[tuple[str, str], tuple[str, str, str]] | None] = ContextVar("missing_parameters",
                                                                                      default=None)


def _missing_error(missing: dict[tuple[str, str], tuple[str, str, str]]) -> ScenarioError:
    (where, what, key), *more = missing.values()
    (component, name), *_ = missing
    if not more:
        return ScenarioError(f"{where}: {what}: the scenario sets none and the FMU has no start value; set {key} in "
                             f"[parameters], map '{name}' to the FMU's variable in [components.{component}] aliases, "
                             f"or, where the FMU has no such parameter, state the value the mission is to take in "
                             f"[components.{component}] model = {{ {name} = ... }}")
    lines = ";\n  ".join(f"{what}: set {key}" for _, what, key in missing.values())
    return ScenarioError(f"{where}: {len(missing)} parameters that the mission needs have no value (the scenario sets "
                         f"none and the FMUs have no start value):\n  {lines}.\nSet each in [parameters], map it to "
                         "the FMU's variable in [components.NAME] aliases, or, where the FMU has no such parameter, "
                         "state the value the mission is to take (in the role's unit) in [components.NAME] model")


@contextmanager
def missing_parameters() -> Iterator[None]:
    """Gather every parameter that `start_value` finds missing inside (it reads NaN meanwhile) and refuse them
    all in one ScenarioError at the end, so that a partner FMU lacking several is told of all of them at once.
    An error raised inside after something was missing is that one's consequence: the list replaces it."""
    if _MISSING.get() is not None:  # nested: the outer one gathers
        yield
        return
    token = _MISSING.set({})
    failure: Exception | None = None
    try:
        yield
    except Exception as exc:  # noqa: BLE001 - re-raised below unless a missing parameter caused it
        failure = exc
    finally:
        missing = _MISSING.get() or {}
        _MISSING.reset(token)
    if missing:
        raise _missing_error(missing) from failure
    if failure is not None:
        raise failure


USV_OUTPUTS = ("x", "y", "psi", "r", "U", "energy_used", "soc")
PROBE_OUTPUTS = ("T", "T_true", "dTdx", "dTdy")
CENTRE_OUTPUTS = ("centre_x", "centre_y")


@dataclass(slots=True)
class UsvState:
    """One USV as a mission sees it: what holds for the env's life, then the episode's state (`reset`)."""

    name: str
    probe: int                   # the eddy probe its position feeds
    direction: int               # +1: round the core counter-clockwise, -1: clockwise
    target_setting: float | str  # its T_target setting: degC, or "start"
    r_max: float                 # yaw-rate limit [rad/s], the scale of the observed yaw rate
    U0: float                    # start speed [m/s], its speed command until an action sets one
    filter: TemperatureFilter | CompassFilter
    T_target: float = math.nan   # the episode's isotherm [degC]
    psi_cmd: float = 0.0         # heading set-point [rad]
    U_cmd: float = 0.0           # speed command [m/s]
    last_action: float = 0.0     # the last heading action, part of the onboard observation
    path: list[tuple[float, float]] = field(default_factory=list)

    def reset(self, T_true: float, T: float, psi: float) -> None:
        """Start an episode from the first readings: true and measured temperature, heading."""
        self.T_target = T_true if self.target_setting == "start" else float(self.target_setting)
        self.filter.reset(T)
        self.psi_cmd, self.U_cmd, self.last_action = psi, self.U0, 0.0
        self.path = []


V = TypeVar("V", bound=UsvState)


class MissionEnv(ParallelEnv, Generic[V]):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_mission", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: Any, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.scenario, self.settings, self.render_mode = scenario, settings, render_mode
        self.where = str(scenario.path) if scenario.path else "<scenario>"
        # a family's draws: the settings without them, the FMU parameters and the mission settings drawn per
        # episode (orchestrator.envs.make leaves out the settings its overrides fix), and this episode's values
        self.base_settings = settings
        self.parameter_family: dict[str, Distribution] = {k: d for k, d in scenario.family.items()
                                                          if not k.startswith("mission.")}
        self.mission_family: dict[str, Distribution] = mission_family(scenario)
        self._drawn: dict[str, Any] = {}  # "component.variable" -> this episode's value, in the role's unit
        self.episode_parameters: dict[str, Any] = {}
        roles = scenario.roles
        eddy = next((n for n, r in roles.items() if r == "eddy"), None)
        if eddy is None:
            raise ScenarioError(f"{self.where}: a mission needs a component in the eddy role")
        self.eddy: str = eddy
        self.usvs = [c.name for c in scenario.components if roles.get(c.name) == "usv"]
        if not self.usvs:
            raise ScenarioError(f"{self.where}: a mission needs at least one component in the usv role")
        n = len(self.usvs)
        probes = self._probe_indices()
        directions = per_agent(settings.direction, n, self.where, "direction")
        targets = per_agent(settings.T_target, n, self.where, "T_target")
        self.pol = 1 if settings.polarity == "warm" else -1
        h = scenario.step_size
        self.steps_per_decision = int(round(settings.control_period / h))
        self.sample_every = max(1, int(round(1.0 / (settings.sample_rate * h))))
        self.max_ticks = scenario.steps
        self.master = scenario.master()
        self._started = False
        self._seed_rng = np.random.default_rng(scenario.seed)
        self._next_seed: int | None = scenario.seed
        self.observers: list[Callable[[float], None]] = []  # called after every co-simulation step
        self._watchers: list[tuple[list[str], Any, Callable]] = []  # (names, their columns, callback): `watch`
        self._sampler: Sampler | None = None  # built at the first decision, with what the mission and watchers need
        self._own: dict[str, int] = {}
        self._filter_cols: Callable[[np.ndarray], np.ndarray] | None = None
        self._filter_bank: TemperatureBank | None = None  # set by a mission for a decision (FleetEnv.step)
        self._events: list[tuple[float, str, str, dict]] = []
        self.episode_seed = scenario.seed
        self._eddy_seed_var = self._find_seed_parameter()
        comp = self.master.components[self.eddy]
        moving = all(comp.fmu_name(o) in comp.info.variables for o in CENTRE_OUTPUTS)
        # an eddy FMU that does not say where its centre is: the mission takes it where it starts
        self._fixed_centre = None if moving else (float(self.start_value(self.eddy, "x0", "the eddy's centre")),
                                                  float(self.start_value(self.eddy, "y0", "the eddy's centre")))
        # readers and writers (in the roles' units), bound when the first reset has started the FMUs
        self.usv_reader: RoleReader | None = None
        self.probe_reader: RoleReader | None = None
        self.sample_reader: RoleReader | None = None
        self.centre_reader: RoleReader | None = None
        self.usv_writer: RoleWriter | None = None
        self._field_io: tuple[int, RoleWriter, RoleReader] | None = None  # the free probes, for true_field
        # optional USV outputs an FMU lacks: the yaw rate is derived from headings, the rest is unavailable
        self.derived_r = [u for u in self.usvs if not self._has(u, "r")]
        self._yaw: dict[str, tuple[float, float, float]] = {}  # usv -> (time, heading, yaw rate) last derived
        self.unavailable: dict[str, dict[str, str]] = {
            u: {out: f"{u} has no output {self._fmu_name(u, out)}" for out in ("energy_used", "soc")
                if not self._has(u, out)} for u in self.usvs}
        self.vehicles: dict[str, V] = {
            u: self._new_vehicle(name=u, probe=probes[u], direction=1 if d == "ccw" else -1, target_setting=t,
                                 r_max=float(self.start_value(u, "r_max", "the scale of its observed yaw rate")),
                                 U0=float(self.start_value(u, "U0", "its speed command")), filter=self._new_filter())
            for u, d, t in zip(self.usvs, directions, targets)}

    def _new_vehicle(self, **shared: Any) -> V:
        """The mission's record of one USV, from the fields every mission shares (UsvState's)."""
        raise NotImplementedError

    def start_value(self, component: str, name: str, purpose: str) -> Any:
        """A parameter as the run sees it: the scenario's value, else the FMU's start value (through the
        component's aliases). A partner FMU may have neither; then the mission cannot run, and says why."""
        value = self.optional_value(component, name)
        if value is None:
            spec = self.scenario.component(component)
            fmu_name = spec.aliases.get(name, name)
            alias = f" (alias of '{name}')" if fmu_name != name else ""
            found = (self.where, f"component {component} ({spec.path.name}): no value for parameter '{fmu_name}'"
                                 f"{alias}, which the mission needs ({purpose})", f'"{component}.{name}"')
            gathering = _MISSING.get()
            if gathering is None:
                raise _missing_error({(component, name): found})
            gathering.setdefault((component, name), found)
            return math.nan
        return value

    def optional_value(self, component: str, name: str) -> Any:
        """A parameter that the mission can do without, as `start_value` reads it: None where there is none."""
        drawn = self._drawn.get(f"{component}.{name}")
        return drawn if drawn is not None else self.scenario.parameter(component, name)

    def _fmu_name(self, component: str, name: str) -> str:
        return self.scenario.component(component).aliases.get(name, name)

    def _has(self, component: str, name: str) -> bool:
        return self.scenario.unit_conversion(component, name) is not None

    def reader(self, names: list[str]) -> RoleReader:
        """A reader of "component.variable" names (ours) in the roles' units; absent ones read as NaN."""
        return RoleReader(self.master, names, [self.scenario.unit_conversion(*n.split(".", 1)) for n in names])

    def writer(self, names: list[str]) -> RoleWriter:
        """A writer of "component.variable" inputs (ours) taking the roles' units."""
        return RoleWriter(self.master, names, [self.scenario.unit_conversion(*n.split(".", 1)) or (1.0, 0.0)
                                               for n in names])

    # ---- per-USV views, for callers that read them by agent ----

    @property
    def direction(self) -> dict[str, int]:
        return {u: v.direction for u, v in self.vehicles.items()}

    @property
    def targets_setting(self) -> dict[str, float | str]:
        return {u: v.target_setting for u, v in self.vehicles.items()}

    @property
    def T_target(self) -> dict[str, float]:
        return {u: v.T_target for u, v in self.vehicles.items()}

    @property
    def paths(self) -> dict[str, list[tuple[float, float]]]:
        return {u: v.path for u, v in self.vehicles.items()}

    # ---- structure ----

    def _probe_indices(self) -> dict[str, int]:
        """Which eddy probe each USV's position feeds, from the system's connections."""
        out = {}
        for c in self.scenario.connections:
            if c.end_element == self.eddy and c.start_element in self.usvs and c.start_connector == "x":
                conn = c.end_connector
                if conn.startswith("probe[") and conn.endswith("].x"):
                    out[c.start_element] = int(conn[6:-3])
        missing = [u for u in self.usvs if u not in out]
        if missing:
            raise ScenarioError(f"{self.where}: USVs {missing} have no connection from their x to an eddy probe")
        return out

    def _find_seed_parameter(self) -> str | None:
        comp = self.scenario.component(self.eddy)
        from ..fmu import describe

        info = describe(comp.path)
        name = comp.aliases.get("seed", "seed")
        var = info.variables.get(name)
        return "seed" if var is not None and var.causality == "parameter" and var.kind == "integer" else None

    # ---- episodes ----

    def _episode_parameters(self, seed: int) -> dict[str, Any]:
        """The FMU parameters an episode changes (in the FMUs' units): the eddy's noise seed, a family's draws,
        the starts `start_jitter_m` moves (also noted in `episode_parameters`, in metres)."""
        params: dict[str, Any] = {}
        if self._eddy_seed_var:
            params[f"{self.eddy}.seed"] = int(seed)
        for qn, value in self._drawn.items():
            component, var = qn.split(".", 1)
            params[qn] = self.scenario.fmu_value(component, var, value)
        jitter = self.settings.start_jitter_m
        if jitter > 0:
            rng = np.random.default_rng(seed)
            for u in self.usvs:
                x0 = float(self.start_value(u, "x0", "start_jitter_m moves its start"))
                y0 = float(self.start_value(u, "y0", "start_jitter_m moves its start"))
                r, a = jitter * math.sqrt(rng.random()), 2 * math.pi * rng.random()
                x, y = x0 + r * math.cos(a), y0 + r * math.sin(a)
                params[f"{u}.x0"] = self.scenario.fmu_value(u, "x0", x)
                params[f"{u}.y0"] = self.scenario.fmu_value(u, "y0", y)
                if self.parameter_family or self.mission_family:
                    self.episode_parameters.update({f"{u}.x0": x, f"{u}.y0": y})
        return params

    def _begin_episode(self, seed: int | None) -> None:
        if seed is None:
            # an unseeded episode's seed stays below the evaluation suites' held-out seeds
            seed = (self._next_seed if self._next_seed is not None
                    else int(self._seed_rng.integers(0, HELDOUT_SEED_MIN)))
        else:
            self._seed_rng = np.random.default_rng(seed)
        self._next_seed = None
        self.episode_seed = int(seed)
        if self.parameter_family or self.mission_family:
            self._draw_episode(self.episode_seed)
        params = self._episode_parameters(self.episode_seed)
        if not self._started:
            self.master.start()
            self._started = True
            self._bind()
        self.master.reset(params)
        self._events = []
        self._yaw.clear()

    def _draw_episode(self, seed: int) -> None:
        """A family's episode: its parameters and settings drawn for `seed`, and what depends on them re-derived."""
        self._drawn = draw_all(self.parameter_family, seed)
        mission = draw_all(self.mission_family, seed)
        self.settings = episode_settings(self.base_settings, mission, self.where, seed)
        self.episode_parameters = {**self._drawn, **{f"mission.{k}": v for k, v in mission.items()}}
        self._redraw()

    def _redraw(self) -> None:
        """Re-derive what `__init__` took from settings and parameters a family may draw: each USV's direction,
        target isotherm, yaw-rate scale, start speed and filter, the eddy's polarity (and fixed centre). A
        mission extends it with its own."""
        s, n = self.settings, len(self.usvs)
        directions = per_agent(s.direction, n, self.where, "direction")
        targets = per_agent(s.T_target, n, self.where, "T_target")
        self.pol = 1 if s.polarity == "warm" else -1
        for (u, v), d, t in zip(self.vehicles.items(), directions, targets):
            v.direction, v.target_setting = (1 if d == "ccw" else -1), t
            v.r_max = float(self.start_value(u, "r_max", "the scale of its observed yaw rate"))
            v.U0 = float(self.start_value(u, "U0", "its speed command"))
            v.filter = self._new_filter()
        if self._fixed_centre is not None:
            self._fixed_centre = (float(self.start_value(self.eddy, "x0", "the eddy's centre")),
                                  float(self.start_value(self.eddy, "y0", "the eddy's centre")))

    def note_episode(self, infos: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """A family's draws for this episode in every agent's infos (`episode_parameters`), at reset."""
        if self.episode_parameters:
            for info in infos.values():
                info["episode_parameters"] = dict(self.episode_parameters)
        return infos

    def _bind(self) -> None:
        e, probes = self.eddy, [v.probe for v in self.vehicles.values()]
        self.usv_reader = self.reader([f"{u}.{v}" for u in self.usvs for v in USV_OUTPUTS])
        self.probe_reader = self.reader([f"{e}.probe[{p}].{v}" for p in probes for v in PROBE_OUTPUTS])
        self.sample_reader = self.reader([f"{e}.probe[{p}].T" for p in probes] + [f"{u}.psi" for u in self.usvs])
        if self._fixed_centre is None:
            self.centre_reader = self.reader([f"{e}.{n}" for n in CENTRE_OUTPUTS])
        self.usv_writer = self.writer([f"{u}.{v}" for u in self.usvs for v in ("psi_cmd", "U_cmd")])
        free = self.free_probes()
        if free:
            self._field_io = (len(free), self.writer([f"{e}.probe[{i}].{c}" for i in free for c in ("x", "y")]),
                              self.reader([f"{e}.probe[{i}].T_true" for i in free]))
        self._bind_mission()

    def write_commands(self) -> None:
        """Every USV's heading and speed commands to its FMU."""
        self.usv_writer.write([x for v in self.vehicles.values() for x in (v.psi_cmd, v.U_cmd)])

    def _bind_mission(self) -> None:
        """Readers and writers a mission needs beyond the USVs'."""

    def usv_state(self) -> dict[str, dict[str, float]]:
        vals = self.usv_reader.read().tolist()
        k = len(USV_OUTPUTS)
        out = {u: dict(zip(USV_OUTPUTS, vals[i * k:(i + 1) * k])) for i, u in enumerate(self.usvs)}
        for u in self.derived_r:
            out[u]["r"] = self._yaw_rate(u, out[u]["psi"])
        return out

    def _yaw_rate(self, u: str, psi: float, t: float | None = None) -> float:
        """An FMU without a yaw-rate output: the mean rate since the last reading at an earlier time (a
        decision, or a step where the env reads every step), wrapped; 0 at an episode's first reading.
        `t`: the time of the reading, the master's by default."""
        t = self.master.time if t is None else t
        last = self._yaw.get(u)
        if last is None:
            r = 0.0
        elif t > last[0]:
            r = wrap(psi - last[1]) / (t - last[0])
        else:
            return last[2]
        self._yaw[u] = (t, psi, r)
        return r

    def probe_state(self) -> dict[str, dict[str, float]]:
        vals = self.probe_reader.read().tolist()
        k = len(PROBE_OUTPUTS)
        return {u: dict(zip(PROBE_OUTPUTS, vals[i * k:(i + 1) * k])) for i, u in enumerate(self.usvs)}

    def centre(self) -> tuple[float, float]:
        if self._fixed_centre is not None:
            return self._fixed_centre
        cx, cy = self.centre_reader.read()
        return float(cx), float(cy)

    def _new_filter(self) -> TemperatureFilter | CompassFilter:
        """One USV's onboard estimator; each episode resets it."""
        s = self.settings
        dt = self.sample_every * self.scenario.step_size
        if s.estimator == "compass":
            return CompassFilter(dt, s.T_scale, 10.0 * s.control_period, s.ekf_q, s.ekf_q_omega)
        return TemperatureFilter(s.filter_tau, dt)

    def advance(self) -> None:
        """One decision: steps_per_decision co-simulation steps, in as few calls of the compiled loop as the
        mission's events allow (orchestrator.sampling). Each block's sampled rows feed the thermometers'
        filters, the mission's bookkeeping of its quiet steps (`_quiet_rows`, every row but the last) and the
        watchers; the last step of each block, where an event may be due, gets the mission's full per-step
        logic (`_step_logic`) on the FMUs' live state. A block ends where a stop rule of `_block_plan` holds,
        so the results are those of stepping one step at a time (tests/test_env_blocks.py)."""
        sampler = self._sampler if self._sampler is not None else self._new_sampler()
        left = self.steps_per_decision
        while left > 0 and not self.truncated_now:
            n = min(left, self.max_ticks - self.master.tick)
            n, stops = (1, ()) if self.observers or sampler.crash_safe(n) < n else self._block_plan(n)
            try:
                block = sampler.run(n, stops)
            except BaseException:
                if sampler.partial is not None:  # the watchers (a trace) keep the steps taken before the failure
                    self._to_watchers(sampler.partial)
                raise
            left -= block.steps
            if block.steps == 0:  # pragma: no cover - n >= 1 and every = 1: a row per step
                break
            self._feed_filters(block)
            if block.steps > 1:
                self._quiet_rows(block)
            self._step_logic()
            self._to_watchers(block)
            for observer in self.observers:
                observer(self.master.time)
            if not block.more:
                stop = self.master.terminated
                self.emit("terminated", stop.message(), component=stop.component, time=stop.time)
                break

    def _to_watchers(self, block: Block) -> None:
        for _, idx, callback in self._watchers:
            callback(block.ticks, block.times, block.rows[:, idx])

    def watch(self, names: list[str], callback: Callable[[np.ndarray, np.ndarray, np.ndarray], None]) -> None:
        """Call `callback(ticks, times, values)` after every block of co-simulation steps with the values of
        `names` (FMU outputs, "component.variable" as the FMU names them; scalar Real, Integer, Boolean) after
        each step: a trace's recorder. (`observers`, called with the time after every step, make every block
        one step long: they read the FMUs themselves.)"""
        self._watchers.append((list(names), None, callback))
        self._sampler = None

    def _sampled(self) -> list[str]:
        """The outputs (ours) a mission's quiet rows need; the thermometers' by default."""
        return self.sample_reader.names

    def _new_sampler(self) -> Sampler:
        own = [n for n in self._sampled() if self.scenario.unit_conversion(*n.split(".", 1)) is not None]
        fmu_own = [self._qualified(n) for n in own]
        names = list(dict.fromkeys(fmu_own + [n for w in self._watchers for n in w[0]]))
        self._sampler = Sampler(self.master, names)
        index = self._sampler.index
        self._own = dict(zip(own, [index[n] for n in fmu_own]))
        self._watchers = [(w[0], np.array([index[n] for n in w[0]], dtype=np.intp), w[2]) for w in self._watchers]
        self._filter_cols = self.columns(self.sample_reader.names)
        self._bind_columns()
        return self._sampler

    def _bind_columns(self) -> None:
        """What a mission derives from a new sampler's columns (`columns`), once."""

    def _qualified(self, name: str) -> str:
        """Our "component.variable" as the FMU names it (the component's aliases applied)."""
        c, v = name.split(".", 1)
        return f"{c}.{self._fmu_name(c, v)}"

    def columns(self, names: list[str]) -> Callable[[np.ndarray], np.ndarray]:
        """A function taking a block's rows to the values of `names` (ours) in the roles' units, one column a
        name (NaN for an optional output the FMU lacks), with the arithmetic of RoleReader.read."""
        conv = [self.scenario.unit_conversion(*n.split(".", 1)) for n in names]
        present = [i for i, c in enumerate(conv) if c is not None]
        src = np.array([self._own[names[i]] for i in present], dtype=np.intp)
        dst = np.array(present, dtype=np.intp)
        linear = Linear([conv[i] for i in present])

        def take(rows: np.ndarray) -> np.ndarray:
            out = np.full((rows.shape[0], len(names)), np.nan)
            out[:, dst] = linear.apply(rows[:, src])
            return out

        def take_all(rows: np.ndarray) -> np.ndarray:  # every name present: no NaN columns to fill
            return linear.apply(rows[:, src])  # (a new array: fancy indexing copies)

        return take_all if len(present) == len(names) else take

    def _feed_filters(self, block: Block) -> None:
        rows = block.rows[block.ticks % self.sample_every == 0]
        if not rows.shape[0]:
            return
        vals = self._filter_cols(rows)
        n = len(self.vehicles)
        if self._filter_bank is not None:  # a mission stepping its filters together through the decision
            self._filter_bank.add(vals[:, :n])
            return
        add_columns([v.filter for v in self.vehicles.values()], vals[:, :n], vals[:, n:2 * n])

    def _block_plan(self, n: int) -> tuple[int, tuple | list]:
        """How many steps the next block may take (at most n) and its stop rules: every step may be quiet."""
        return n, ()

    def _quiet_rows(self, block: Block) -> None:
        """The mission's bookkeeping of a block's steps before its last (no event falls on them)."""

    def _step_logic(self) -> None:
        """The mission's logic after a block's last step, on the FMUs' live state."""

    def _end_step(self, terms: dict[str, bool], truncs: dict[str, bool], infos: dict[str, dict[str, Any]],
                  episode_metrics: Callable[[], dict[str, Any]]) -> None:
        """Drop the agents this step finished; once none is left, every info of the step gets the episode's
        metrics (the key PettingZoo loops read at the end)."""
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        if not self.agents:
            m = episode_metrics()
            for a in infos:
                infos[a]["episode_metrics"] = m

    @property
    def truncated_now(self) -> bool:
        """The episode's time is up, or an FMU asked to end the simulation: every agent is truncated."""
        return self.master.tick >= self.max_ticks or self.master.terminated is not None

    # ---- events ----

    def emit(self, name: str, message: str, **fields: Any) -> None:
        self._events.append((self.master.time, name, message, fields))

    def pop_events(self) -> list[tuple[float, str, str, dict]]:
        out, self._events = self._events, []
        return out

    # ---- rendering ----

    def free_probes(self) -> list[int]:
        """Eddy probes no connection uses: the environment may place them to read the true field."""
        comp = self.master.components[self.eddy]
        used = {int(c.end_connector[6:c.end_connector.index("]")]) for c in self.scenario.connections
                if c.end_element == self.eddy and c.end_connector.startswith("probe[")}
        free, i = [], 1
        while comp.fmu_name(f"probe[{i}].x") in comp.info.variables:
            if i not in used:
                free.append(i)
            i += 1
        return free

    def true_field(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray | None:
        """T_true at the points, through the free probes; None if the eddy FMU has none to spare (or the
        FMUs have not started)."""
        if self._field_io is None:
            return None
        n_free, writer, reader = self._field_io
        out = np.empty(xs.size)
        flat_x, flat_y = xs.ravel(), ys.ravel()
        vals = np.zeros(2 * n_free)
        for start in range(0, xs.size, n_free):
            n = min(n_free, xs.size - start)
            vals[0:2 * n:2], vals[1:2 * n:2] = flat_x[start:start + n], flat_y[start:start + n]
            writer.write(vals)
            out[start:start + n] = reader.read()[:n]
        return out.reshape(xs.shape)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or not self._started:
            return None
        from .render import render_frame

        return render_frame(self)

    def close(self) -> None:
        if self._started:
            self.master.close()
            self._started = False
