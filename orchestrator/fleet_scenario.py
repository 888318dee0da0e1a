"""A scenario's [fleet] table: the system of N USVs and M UAVs from K ships generated (orchestrator.fleet_system)
and the vehicles placed on a stated pattern round the eddy, instead of a system file.

    [fleet]
    usvs = 24
    uavs = 3
    ships = 1
    isotherms = [0.4, 0.6, 0.8, 1.0]   # elliptic radii of the eddy's shape (1: semi-axes a, b)
    pattern = "staggered"
    bearings_deg = [-70.0, 70.0]        # the sector, from the first ship's bearing
    jitter_deg = 3.0                    # seeded
    ship_distance_m = 60000.0
    ship_bearing_deg = 45.0
    fan_deg = 20.0

The pattern: USV k is on isotherm i = k mod I (I isotherms), the (k div I)-th of the n_i USVs there. Their
bearings round the eddy centre (from the first ship's bearing, counter-clockwise) are lo + (s + 1/2 + o_i)
(hi - lo) / n_i for s = 0 .. n_i - 1, with o_i = i / I ("staggered": no two isotherms share a bearing) or 0
("aligned"), each moved by a uniform draw in [-jitter_deg, jitter_deg] from the placement's seed. A USV starts
where that bearing meets the ellipse of elliptic radius rho_i of the eddy (its centre x0, y0, semi-axes a, b,
orientation theta, as the scenario's parameters or the FMU's start values give them), heading along it in
its direction: `direction` ("cw", "ccw", or "nearest-course": the way round its ellipse that reaches a
crossing with a UAV's course, the segment from its ship to range_out, by the shorter arc; clockwise when no
course meets it), written into mission.direction, or else the mission's own (`mission.direction`, "ccw" by
default). Ship i is at ship_distance_m from the
centre at bearing ship_bearing_deg + 360 i / K; UAV j flies from ship j mod K, its course towards the centre
turned by a fan: a ship's c UAVs at -fan_deg + 2 fan_deg q / (c - 1) (q = 0 .. c - 1; 0 for one).

What the placement gives are [parameters] (usv_k.x0, .y0, .psi0, uav_j.x0, .y0, .heading) under the file's
own, which win. The system file is written once per fleet size and FMU folder into the cache folder ($SEAAIR_CACHE, else
$XDG_CACHE_HOME/seaair, else ~/.cache/seaair; systems/FOLDERHASH/fleet-NusvMuavKship.ssd), again when the
generator or the FMUs are newer than it. The folder's hash is in the path because the system refers to the FMUs
by a relative path: two checkouts (or a checkout and an installed wheel) must not share one file.
"""
from __future__ import annotations

import hashlib
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .scenario_schema import FleetTable, ScenarioError, expected_error

__all__ = ["cache_dir", "expand_fleet", "fleet_system_file", "placement"]


def cache_dir() -> Path:
    """Where generated files go: $SEAAIR_CACHE, else $XDG_CACHE_HOME/seaair, else ~/.cache/seaair (a temporary
    folder if none of them can be written)."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    for candidate in (os.environ.get("SEAAIR_CACHE"), os.path.join(xdg, "seaair") if xdg else None,
                      os.path.join(os.path.expanduser("~"), ".cache", "seaair")):
        if not candidate:
            continue
        try:
            Path(candidate).mkdir(parents=True, exist_ok=True)
            if os.access(candidate, os.W_OK):
                return Path(candidate)
        except OSError:
            continue
    return Path(tempfile.gettempdir()) / f"seaair-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def fleet_system_file(usvs: int, uavs: int, ships: int) -> Path:
    """The generated system of the fleet (written if missing or older than the generator or the FMUs)."""
    from . import fleet_system

    resources = fleet_system.RESOURCES
    folder = hashlib.sha256(str(resources.resolve()).encode()).hexdigest()[:12]
    path = cache_dir() / "systems" / folder / f"fleet-{usvs}usv{uavs}uav{ships}ship.ssd"
    sources = [Path(fleet_system.__file__), *(resources / f"{m}.fmu"
                                              for m in (*fleet_system.EDDY_FMUS.values(), "USV", "UAV"))]
    newest = max((p.stat().st_mtime for p in sources if p.exists()), default=0.0)
    if not path.exists() or path.stat().st_mtime < newest:
        fleet_system.write_fleet_system(path, usvs, uavs, ships, name=path.stem, resources=resources)
    return path


def _eddy_value(parameters: Mapping[str, Any], name: str, where: Callable[[str], str]) -> float:
    key = f"eddy.{name}"
    if key in parameters:
        value = parameters[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise expected_error(where(f"parameters.{key}"), f"parameters.{key}",
                                 "a number (the [fleet] placement puts the USVs on the eddy's isotherms once, when "
                                 "the scenario is loaded)", value)
        return float(value)
    from .fleet_system import RESOURCES
    from .fmu import describe

    var = describe(RESOURCES / "Eddy.fmu").variables.get(name)
    return float(var.start) if var is not None and var.start is not None else 0.0


def _uav_value(parameters: Mapping[str, Any], j: int, name: str, where: Callable[[str], str]) -> float:
    key = f"uav_{j}.{name}"
    if key in parameters:
        value = parameters[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise expected_error(where(f"parameters.{key}"), f"parameters.{key}", "a number (the [fleet] placement "
                                 "reads it once, when the scenario is loaded)", value)
        return float(value)
    from .fleet_system import RESOURCES
    from .fmu import describe

    var = describe(RESOURCES / "UAV.fmu").variables.get(name)
    return float(var.start) if var is not None and var.start is not None else 0.0


def _directions(mission: Mapping[str, Any], n: int) -> list[int]:
    """Each USV's way round (+1 counter-clockwise), from mission.direction as far as it is a plain value."""
    d = mission.get("direction", "ccw")
    if isinstance(d, list) and len(d) == n:
        return [-1 if x == "cw" else 1 for x in d]
    return [-1 if d == "cw" else 1] * n


class _Ellipse:
    """Arc lengths on the ellipses rho = const of the eddy's shape, by eccentric anomaly (x' = rho a cos phi)."""

    def __init__(self, a: float, b: float, n: int = 4096):
        self.a, self.b = a, b
        self.phis = np.linspace(0.0, 2 * math.pi, n + 1)
        speed = np.sqrt((a * np.sin(self.phis)) ** 2 + (b * np.cos(self.phis)) ** 2)
        self.cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(self.phis))])

    def ccw(self, rho: float, phi0: float, phi1: float) -> float:
        """Metres counter-clockwise along the ellipse rho from anomaly phi0 to phi1."""
        c0, c1 = (float(np.interp(p % (2 * math.pi), self.phis, self.cum)) for p in (phi0, phi1))
        return rho * ((c1 - c0) % float(self.cum[-1]))


def _crossings(rho: float, a: float, b: float, q: tuple[float, float], w: tuple[float, float], length: float
               ) -> list[float]:
    """Eccentric anomalies where the segment q + s w (0 <= s <= length; eddy frame, w a unit vector) meets the
    ellipse rho."""
    A = (w[0] / a) ** 2 + (w[1] / b) ** 2
    B = 2.0 * (q[0] * w[0] / a**2 + q[1] * w[1] / b**2)
    C = (q[0] / a) ** 2 + (q[1] / b) ** 2 - rho**2
    disc = B * B - 4.0 * A * C
    if disc < 0:
        return []
    out = []
    for s in ((-B - math.sqrt(disc)) / (2.0 * A), (-B + math.sqrt(disc)) / (2.0 * A)):
        if 0.0 <= s <= length:
            x, y = q[0] + s * w[0], q[1] + s * w[1]
            out.append(math.atan2(y / (rho * b), x / (rho * a)))
    return out


def placement(fleet: FleetTable, eddy: Mapping[str, float], directions: list[int], seed: int,
              ranges: list[float]) -> tuple[dict[str, float], list[int]]:
    """The vehicles' start parameters of the pattern (module docstring), in metres and radians, and each USV's
    way round (+1 counter-clockwise): `directions`, or what fleet.direction says (`ranges`: each UAV's
    range_out, for "nearest-course")."""
    cx, cy, a, b, theta = (eddy[k] for k in ("x0", "y0", "a", "b", "theta"))
    K, M, N, n_iso = fleet.ships, fleet.uavs, fleet.usvs, len(fleet.isotherms)
    ct, st = math.cos(theta), math.sin(theta)
    ship_b = math.radians(fleet.ship_bearing_deg)
    ships = [(cx + fleet.ship_distance_m * math.cos(ship_b + 2 * math.pi * i / K),
              cy + fleet.ship_distance_m * math.sin(ship_b + 2 * math.pi * i / K)) for i in range(K)]
    out: dict[str, float] = {}
    fan = math.radians(fleet.fan_deg)
    courses = []  # each UAV's course in the eddy frame: start, unit vector, length
    for j in range(M):
        i = j % K
        crew = len(range(i, M, K))
        q = j // K
        turn = 0.0 if crew == 1 else -fan + 2 * fan * q / (crew - 1)
        sx, sy = ships[i]
        heading = math.remainder(math.atan2(cy - sy, cx - sx) + turn, 2 * math.pi)
        out[f"uav_{j}.x0"] = round(sx, 3)
        out[f"uav_{j}.y0"] = round(sy, 3)
        out[f"uav_{j}.heading"] = heading
        dx, dy = out[f"uav_{j}.x0"] - cx, out[f"uav_{j}.y0"] - cy
        courses.append(((ct * dx + st * dy, -st * dx + ct * dy), (math.cos(heading - theta), math.sin(heading - theta)),
                        ranges[j]))
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-1.0, 1.0, N) * fleet.jitter_deg
    lo, hi = fleet.bearings_deg
    ellipse = _Ellipse(a, b)
    ways = []
    for k in range(N):
        i, slot = k % n_iso, k // n_iso
        n_i = len(range(i, N, n_iso))
        offset = i / n_iso if fleet.pattern == "staggered" else 0.0
        bearing = ship_b + math.radians(lo + (slot + 0.5 + offset) * (hi - lo) / n_i + jitter[k])
        rho = fleet.isotherms[i]
        # where the bearing meets the ellipse rho: in the eddy's frame, at angle bearing - theta
        u, v = math.cos(bearing - theta), math.sin(bearing - theta)
        r = rho / math.hypot(u / a, v / b)
        xe, ye = r * u, r * v
        d = directions[k]
        if fleet.direction in ("cw", "ccw"):
            d = 1 if fleet.direction == "ccw" else -1
        elif fleet.direction == "nearest-course":
            phi = math.atan2(ye / (rho * b), xe / (rho * a))
            best = (math.inf, -1)
            for q0, w, length in courses:
                for pc in _crossings(rho, a, b, q0, w, length):
                    best = min(best, (ellipse.ccw(rho, phi, pc), 1), (ellipse.ccw(rho, pc, phi), -1))
            d = best[1]  # no course meets its isotherm: clockwise
        ways.append(d)
        # the ellipse's tangent there, counter-clockwise, from its normal (xe / a^2, ye / b^2)
        tx, ty = -ye / (b * b), xe / (a * a)
        out[f"usv_{k}.x0"] = round(cx + ct * xe - st * ye, 3)
        out[f"usv_{k}.y0"] = round(cy + st * xe + ct * ye, 3)
        out[f"usv_{k}.psi0"] = math.atan2(d * (st * tx + ct * ty), d * (ct * tx - st * ty))
    return out, ways


def expand_fleet(raw: dict[str, Any], spec_fleet: FleetTable, seed: int, where: Callable[[str], str]) -> dict[str, Any]:
    """`raw` with its [fleet] table's system (generated, cached) and the placement's parameters under its own."""
    f = spec_fleet
    if f.usvs + f.uavs > 128:
        raise expected_error(where("fleet.uavs"), "fleet.uavs", f"at most {128 - f.usvs} UAVs beside {f.usvs} USVs "
                             "(an eddy probe each, 128 in all)", f.uavs)
    if f.ships > f.uavs:
        raise expected_error(where("fleet.ships"), "fleet.ships", f"at most {f.uavs} ships (one UAV at least each)",
                             f.ships)
    lo, hi = f.bearings_deg
    if not lo < hi <= lo + 360.0:
        raise expected_error(where("fleet.bearings_deg"), "fleet.bearings_deg", "[lo, hi] with lo < hi <= lo + 360",
                             f.bearings_deg)
    parameters = dict(raw.get("parameters") or {})
    eddy = {k: _eddy_value(parameters, k, where) for k in ("x0", "y0", "a", "b", "theta")}
    if eddy["a"] <= 0 or eddy["b"] <= 0:
        raise ScenarioError(f"{where('fleet')}: key 'fleet': the eddy's semi-axes a, b must be positive to place "
                            f"the fleet on its isotherms, got a = {eddy['a']}, b = {eddy['b']}")
    mission = dict(raw.get("mission")) if isinstance(raw.get("mission"), dict) else {}
    if f.direction is not None and "direction" in mission:
        raise ScenarioError(f"{where('fleet.direction')}: key 'fleet.direction': the USVs' direction is said twice, "
                            f"here and in mission.direction ({where('mission.direction')}): leave one out")
    ranges = [_uav_value(parameters, j, "range_out", where) for j in range(f.uavs)]
    placed, ways = placement(f, eddy, _directions(mission, f.usvs), f.seed if f.seed is not None else seed, ranges)
    if f.direction is not None:
        mission["direction"] = ["ccw" if d > 0 else "cw" for d in ways]
    try:
        system = fleet_system_file(f.usvs, f.uavs, f.ships)
    except (ValueError, OSError) as exc:
        raise ScenarioError(f"{where('fleet')}: key 'fleet': the fleet's system cannot be generated: {exc}") from None
    out = {**raw, "system": str(system), "parameters": {**placed, **parameters}}
    if f.direction is not None:
        out["mission"] = mission
    return out
