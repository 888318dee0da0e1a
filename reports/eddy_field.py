"""The true temperature field of a run's eddy on a grid, for maps, evaluated by the run's own Eddy FMU.

The FMU gives its field only at its probes, so a grid goes through the probes, as many points per FMI
call as the FMU has probes. Nothing of the model is re-implemented here: the FMU is the file the trace
names (or the scenario system's copy of it, when it is the same file by GUID and SHA-256), its
parameters are the resolved scenario's (the rest keep the FMU's start values), and its time is the one
the run's FMU had at that communication point.
"""
from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from seaair.orchestrator.fmu import FmuInfo, Instance, describe
from seaair.orchestrator.roles import contract
from seaair.orchestrator.scenario import SCENARIO_DIR
from seaair.orchestrator.ssp import SspError, read_ssd

# Trace times are whole nanoseconds (orchestrator/trace.py, sim_time_ns); a time this close to a
# communication point, in steps, is that point.
_ON_GRID_STEPS = 1e-6


class EddyField:
    """T_true of one eddy component, by its FMU, at any positions and time.

    Each time is reached the way the run reached it. The master steps a component from t_j to t_j + d h
    (t_j = t0 + j h, d its decimation), so at a communication point the run's FMU stood at the end of
    its last step, which a decimated eddy takes ahead of the others. The FMU is initialized at that
    step's t_j and takes the same step: its clock then holds the very float the run's held (starting
    at t_k itself can differ in the last bit, and with d > 1 by up to d - 1 steps), with no replay. A
    time between communication points (a snapshot between recorded steps) is an initialization at that
    time. All this is exact only for a model whose outputs are a pure function of time, parameters and
    inputs (fmus/eddy/eddy.c: "doStep integrates nothing"), which is why it serves our Eddy model only,
    checked against the trace.
    """

    def __init__(self, info: FmuInfo, name: str, parameters: Mapping[str, Any], *, step_size: float | None,
                 decimation: int = 1, start_time: float = 0.0):
        self.info, self.name = info, name
        self.parameters = dict(parameters)
        self.step_size, self.decimation, self.start_time = step_size, max(1, int(decimation)), start_time
        positions, temperatures = _probe_variables(info)
        self.probes = len(temperatures)
        if not self.probes:
            raise ValueError(f"{info.path.name} has no probe of the eddy contract (probe[i].x, .y, .T_true)")
        self._instance = Instance(info, f"report-{name}")
        self._instance.instantiate()
        # Freed with the field; a report keeps one per run for all its maps.
        self._finalizer = weakref.finalize(self, self._instance.free)
        self._inputs = self._instance.port(positions)  # all x, then all y
        self._outputs = self._instance.port(temperatures)
        self._at: tuple[float, bool] | None = None  # (initialization time, stepped) of the FMU's state

    def close(self) -> None:
        self._finalizer()

    # -- time --

    def _initialization(self, t: float) -> tuple[float, bool]:
        """(time to initialize at, whether to take the run's step from there) to stand where the run's
        FMU stood at time t."""
        h = self.step_size
        if not h or h <= 0:
            return t, False
        k = (t - self.start_time) / h
        tick = round(k)
        if abs(k - tick) > _ON_GRID_STEPS or tick < 0:
            return t, False
        if tick == 0:
            return self.start_time, False
        d = self.decimation
        return self.start_time + ((tick - 1) // d * d) * h, True  # as Master.step computes t_k

    def _go_to(self, t: float) -> None:
        where = self._initialization(float(t))
        if where == self._at:
            return
        inst = self._instance
        if self._at is not None:
            inst.reset()
        self._at = None  # until initialized: a failure below leaves no state that looks valid
        if self.parameters:
            inst.set_values(self.parameters)
        t_init, stepped = where
        inst.enter_initialization(t_init)
        inst.exit_initialization()
        if stepped:
            assert self.step_size is not None
            inst.do_step(t_init, self.decimation * self.step_size)
        self._at = where

    # -- evaluation --

    def temperature(self, x: np.ndarray | float, y: np.ndarray | float, t: float) -> np.ndarray:
        """T_true [degC] the FMU gives at positions (x, y) [m] at time t [s]; NaN where x or y is not
        finite (the FMU refuses non-finite inputs)."""
        gx, gy = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        out = np.full(gx.shape, math.nan)
        ok = np.isfinite(gx) & np.isfinite(gy)
        m = int(ok.sum())
        if not m:
            return out
        self._go_to(t)
        n = self.probes
        rows = -(-m // n)
        xs = np.empty(rows * n)
        ys = np.empty(rows * n)
        xs[:m], ys[:m] = gx[ok], gy[ok]
        xs[m:], ys[m:] = xs[m - 1], ys[m - 1]  # the ports set every probe: the last batch repeats a point
        xs, ys = xs.reshape(rows, n), ys.reshape(rows, n)
        values = np.empty((rows, n))
        buf, write, read = self._inputs.values, self._inputs.write, self._outputs.read
        for i in range(rows):
            buf[:n] = xs[i]
            buf[n:] = ys[i]
            write()
            values[i] = read()
        out[ok] = values.ravel()[:m]
        return out

    def grid(self, extent: tuple[float, float, float, float], t: float, n: int = 240
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, Y, T) on an n x n grid over extent = (xmin, xmax, ymin, ymax) [m] at time t [s]."""
        xs = np.linspace(extent[0], extent[1], n)
        ys = np.linspace(extent[2], extent[3], n)
        gx, gy = np.meshgrid(xs, ys)
        return gx, gy, self.temperature(gx, gy, t)


def probe_names(i: int) -> dict[str, str]:
    """Probe i's variables as the eddy role's contract names them (orchestrator/roles.py), by the name
    of the quantity: {"x": "probe[i].x", "T_true": "probe[i].T_true", ...}."""
    earlier = {r.name for r in contract("eddy", i - 1)}
    return {r.name.rpartition(".")[2]: r.name for r in contract("eddy", i) if r.name not in earlier}


def _probe_variables(info: FmuInfo) -> tuple[list[str], list[str]]:
    """(x inputs then y inputs, T_true outputs) of every probe the FMU has."""
    xs, ys, temps = [], [], []
    i = 1
    while all((names := probe_names(i)).get(q) in info.variables for q in ("x", "y", "T_true")):
        xs.append(names["x"])
        ys.append(names["y"])
        temps.append(names["T_true"])
        i += 1
    return xs + ys, temps


def locate_fmu(name: str, identity: Mapping[str, Any], resolved: Mapping[str, Any]
               ) -> tuple[FmuInfo | None, str]:
    """The run's FMU of component `name`, and where it was found; (None, why) when no file at hand is it.

    The file the trace names comes first; when it is absent (the trace was made on another machine) or
    no longer the same file, the FMU the scenario's system names for that component (the recorded
    system, else the shipped system of that name) is taken instead. Either only when its GUID and
    SHA-256 are those the trace recorded: another build could hold other equations."""
    components = resolved.get("components")
    spec = components.get(name, {}) if isinstance(components, dict) else {}
    recorded = identity.get("path") or (spec.get("source") if isinstance(spec, dict) else None)
    guid, sha = identity.get("guid"), identity.get("sha256")
    tried: list[str] = []
    candidates: list[tuple[Path, str]] = []
    if recorded:
        candidates.append((Path(str(recorded)), "the file the trace names"))
    system = resolved.get("system")
    if isinstance(system, str) and system:
        for ssd in dict.fromkeys([Path(system), SCENARIO_DIR / "systems" / Path(system).name]):
            if not ssd.exists():
                continue
            try:
                comp = read_ssd(ssd).components.get(name)
            except SspError:
                continue
            if comp is not None:
                candidates.append((comp.source, f"{comp.source.name} of the scenario's system {ssd.name}"))
    seen: set[Path] = set()
    for path, what in candidates:
        if path.resolve() in seen:  # on the machine that ran it, the system names the file the trace names
            continue
        seen.add(path.resolve())
        if not path.exists():
            tried.append(f"{path} is absent")
            continue
        try:
            info = describe(path)
        except (OSError, ValueError) as exc:
            tried.append(f"{path.name} cannot be read ({exc})")
            continue
        if info.guid == guid and info.sha256 == sha:
            return info, what
        tried.append(f"{path} is another build (GUID {info.guid}, SHA-256 {info.sha256[:12]}...)")
    if not candidates:
        tried.append("the trace names no file")
    return None, "; ".join(tried)
