"""What both missions share: a scenario's master, episodes and seeds, decisions that span many
co-simulation steps with sensor samples inside, the vehicles' FMU outputs, events, and rendering.

The FMUs carry the physics; an environment holds only mission logic on top of the master. It knows
nothing of agents: it takes actions and hands out observations, rewards and infos.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from ..scenario import Scenario, ScenarioError
from .sensing import CompassFilter, TemperatureFilter
from .settings import per_agent

USV_OUTPUTS = ("x", "y", "psi", "r", "U", "energy_used", "soc")
PROBE_OUTPUTS = ("T", "T_true", "dTdx", "dTdy")


class MissionEnv(ParallelEnv):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_mission", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: Any, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.scenario, self.settings, self.render_mode = scenario, settings, render_mode
        self.where = str(scenario.path) if scenario.path else "<scenario>"
        roles = scenario.roles
        self.eddy = next((n for n, r in roles.items() if r == "eddy"), None)
        if self.eddy is None:
            raise ScenarioError(f"{self.where}: a mission needs a component in the eddy role")
        self.usvs = [c.name for c in scenario.components if roles.get(c.name) == "usv"]
        if not self.usvs:
            raise ScenarioError(f"{self.where}: a mission needs at least one component in the usv role")
        self.probe = self._probe_indices()
        n = len(self.usvs)
        self.direction = {u: 1 if d == "ccw" else -1
                          for u, d in zip(self.usvs, per_agent(settings.direction, n, self.where, "direction"))}
        self.targets_setting = dict(zip(self.usvs, per_agent(settings.T_target, n, self.where, "T_target")))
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
        self._events: list[tuple[float, str, str, dict]] = []
        self.episode_seed = scenario.seed
        self._eddy_seed_var = self._find_seed_parameter()
        self.paths: dict[str, list[tuple[float, float]]] = {}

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
        params: dict[str, Any] = {}
        if self._eddy_seed_var:
            params[f"{self.eddy}.seed"] = int(seed)
        jitter = self.settings.start_jitter_m
        if jitter > 0:
            rng = np.random.default_rng(seed)
            for u in self.usvs:
                spec = self.scenario.component(u).parameters
                r, a = jitter * math.sqrt(rng.random()), 2 * math.pi * rng.random()
                params[f"{u}.x0"] = float(spec.get("x0", 0.0)) + r * math.cos(a)
                params[f"{u}.y0"] = float(spec.get("y0", 0.0)) + r * math.sin(a)
        return params

    def _begin_episode(self, seed: int | None) -> None:
        if seed is None:
            seed = self._next_seed if self._next_seed is not None else int(self._seed_rng.integers(0, 2**31 - 1))
        else:
            self._seed_rng = np.random.default_rng(seed)
        self._next_seed = None
        self.episode_seed = int(seed)
        params = self._episode_parameters(self.episode_seed)
        if not self._started:
            self.master.start()
            self._started = True
            self._bind()
        self.master.reset(params)
        self._events = []
        self.paths = {u: [] for u in self.usvs}

    def _bind(self) -> None:
        e = self.eddy
        self.usv_reader = self.master.reader([f"{u}.{v}" for u in self.usvs for v in USV_OUTPUTS])
        self.probe_reader = self.master.reader(
            [f"{e}.probe[{self.probe[u]}].{v}" for u in self.usvs for v in PROBE_OUTPUTS])
        self.sample_reader = self.master.reader([f"{e}.probe[{self.probe[u]}].T" for u in self.usvs]
                                                + [f"{u}.psi" for u in self.usvs])
        centre = [f"{e}.centre_x", f"{e}.centre_y"]
        comp = self.master.components[e]
        self.centre_reader = self.master.reader(centre) if all(
            comp.fmu_name(n.split(".", 1)[1]) in comp.info.variables for n in centre) else None
        self.usv_writer = self.master.writer([f"{u}.{v}" for u in self.usvs for v in ("psi_cmd", "U_cmd")])
        self._bind_mission()

    def _bind_mission(self) -> None:
        """Readers and writers a mission needs beyond the USVs'."""

    def usv_state(self) -> dict[str, dict[str, float]]:
        vals = self.usv_reader.read()
        k = len(USV_OUTPUTS)
        return {u: dict(zip(USV_OUTPUTS, vals[i * k:(i + 1) * k].tolist())) for i, u in enumerate(self.usvs)}

    def probe_state(self) -> dict[str, dict[str, float]]:
        vals = self.probe_reader.read()
        k = len(PROBE_OUTPUTS)
        return {u: dict(zip(PROBE_OUTPUTS, vals[i * k:(i + 1) * k].tolist())) for i, u in enumerate(self.usvs)}

    def centre(self) -> tuple[float, float]:
        if self.centre_reader is not None:
            cx, cy = self.centre_reader.read()
            return float(cx), float(cy)
        par = self.scenario.parameter
        return float(par(self.eddy, "x0", 0.0)), float(par(self.eddy, "y0", 0.0))

    def new_filters(self) -> dict[str, TemperatureFilter | CompassFilter]:
        s = self.settings
        dt = self.sample_every * self.scenario.step_size
        if s.estimator == "compass":
            horizon = 10.0 * s.control_period
            return {u: CompassFilter(dt, s.T_scale, horizon, s.ekf_q, s.ekf_q_omega) for u in self.usvs}
        return {u: TemperatureFilter(s.filter_tau, dt) for u in self.usvs}

    def advance(self, filters: dict[str, Any], on_step: Callable[[], None] | None = None) -> None:
        """One decision: steps_per_decision co-simulation steps, sampling the thermometers on the way."""
        for _ in range(self.steps_per_decision):
            if self.master.tick >= self.max_ticks:
                break
            self.master.step()
            if self.master.tick % self.sample_every == 0:
                vals = self.sample_reader.read()
                n = len(self.usvs)
                for i, u in enumerate(self.usvs):
                    filters[u].add(float(vals[i]), float(vals[n + i]))
            if on_step is not None:
                on_step()
            for observer in self.observers:
                observer(self.master.time)

    @property
    def truncated_now(self) -> bool:
        return self.master.tick >= self.max_ticks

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
        """T_true at the points, through the free probes; None if the eddy FMU has none to spare."""
        if not hasattr(self, "_field_io"):
            free, e = self.free_probes(), self.eddy
            self._field_io = None if not free else (
                len(free),
                self.master.writer([f"{e}.probe[{i}].{c}" for i in free for c in ("x", "y")]),
                self.master.reader([f"{e}.probe[{i}].T_true" for i in free]),
            )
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
