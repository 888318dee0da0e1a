"""Link-aware lower bounds on mission 2's UAV flight: distance and energy, from where the USVs actually were.

`flight_bounds` bounds every flight that reads every USV and lands, under the env's rules, given the USVs'
tracks of the episode (a flight of another controller would have met other tracks; the bound is of the
UAV's part: no flight could have read these USVs, moving as they did, with less). The argument:

1. Once wing-borne the UAV flies its fixed course out at an airspeed of at least V_min (it never hovers
   there), so its along-course position s grows; it turns back once - when every USV is read, at range_out,
   or when the battery reserve sends it home - and flies straight to its return point. It is wing-borne
   from t_out, between t_out_earliest (take-off at launch_time) and t_out_latest (the latest take-off its
   flight plan may hold it to).
2. The radio reads a USV only while the UAV flies within d_max of it, one USV at a time, for link_time
   seconds in all (its data volume at the link rate; a broken link resumes where it stopped). At V_min or
   faster a read takes at least p = V_min * link_time metres of flight.
3. Between two recorded positions of a USV (one co-simulation step apart) it moved at most v_max (its
   top speed through the water plus a generous current) times the time, so at any time it was within
   r = d_max + v_max * gap / 2 of a recorded position. So the UAV can read it only at course positions s
   within r of a recorded position, and - flying out - only at the s the UAV can be at by then:
   s in [V_min (t - t_out_latest), V_max (t - t_out_earliest)]. The least such s is its release a_i.
4. Every USV read on the way out: the reads are disjoint stretches of the outbound path, USV i's after a_i,
   so the path out to the end of the last read is at least S_out, the least makespan of jobs of length p
   with release dates a_i (in order of release, each starting at the later of its release and the end of
   the one before). Turned back before every USV is read (at range_out, or by the reserve, which can only
   happen once the energy used, at most E_vtol + e_max s, reaches the reserve's line: s >= S_res), the reads
   share the path out and back: the USVs released at or after a_(k) (not caring when) need their p each of
   path beyond a_(k), which out and back along the course is 2 (S - a_(k)): S >= S_split.
5. D >= S + |P(S) - home| for the least S of these cases (it grows with S); and D >= V_min (T_i + link_time
   - t_out_latest) for every USV i, T_i the first time it is within r of the course at all.

Given instead, for a USV, a Reach of everywhere it may have been (`band_reach`: anywhere within a band around
its isotherm, at whatever speeds), the same argument bounds the flight of every controller whose USVs keep to
those bands: how much any controller could save (bench/mission2_headroom.py).

Energy: cruise takes at least the best-range P(V*)/V* per metre (V* minimizes P(V)/V) and at least the least
power P_min per second wing-borne (at least the time to the last read, and D / V_max), plus one take-off and
one landing (E_vtol each). Acceleration energy is left out (>= 0).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

CURRENT_MAX = 5.0  # m/s: a current no eddy of ours exceeds (the Eddy FMU's v_max is limited to 5 m/s)


@dataclass(frozen=True)
class Aircraft:
    """The UAV's model as the bounds need it (the UAV FMU's parameters)."""

    V_min: float
    V_max: float
    a_max: float
    mass: float
    eta: float
    c1: float
    c2: float
    E_vtol: float
    E_bat: float

    def power(self, V: float) -> float:
        return self.c1 * V**3 + self.c2 / V

    @property
    def V_best(self) -> float:
        return min(max((self.c2 / self.c1) ** 0.25, self.V_min), self.V_max)

    @property
    def wh_per_m(self) -> float:
        """Cruise energy per metre at best range, the least of any speed [Wh/m]."""
        return self.power(self.V_best) / self.V_best / 3600.0

    @property
    def P_min(self) -> float:
        """The least cruise power [W] (at the minimum-power speed (c2 / 3 c1)^(1/4), clipped to the limits)."""
        return self.power(min(max((self.c2 / (3.0 * self.c1)) ** 0.25, self.V_min), self.V_max))

    @property
    def wh_per_m_max(self) -> float:
        """The most energy a metre of cruise can take [Wh/m]: P(V)/V is largest at a speed limit, and
        accelerating adds at most m a_max / eta per metre."""
        return (max(self.power(self.V_min) / self.V_min, self.power(self.V_max) / self.V_max)
                + self.mass * self.a_max / self.eta) / 3600.0


@dataclass(frozen=True)
class Course:
    origin: tuple[float, float]
    heading: float
    range_out: float
    home: tuple[float, float]

    def point(self, s: float) -> tuple[float, float]:
        return self.origin[0] + s * math.cos(self.heading), self.origin[1] + s * math.sin(self.heading)

    def frame(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] in the course's frame: (along the course from its origin, across it, to the left)."""
        dx, dy = np.asarray(x, dtype=float) - self.origin[0], np.asarray(y, dtype=float) - self.origin[1]
        c, s = math.cos(self.heading), math.sin(self.heading)
        return dx * c + dy * s, -dx * s + dy * c

    def home_distance(self, s: float) -> float:
        x, y = self.point(s)
        return math.hypot(x - self.home[0], y - self.home[1])

    @property
    def returns_along(self) -> bool:
        """Home is the start: the way back retraces the course."""
        return math.hypot(self.home[0] - self.origin[0], self.home[1] - self.origin[1]) < 1.0


@dataclass(frozen=True)
class Track:
    """A USV's recorded positions [m] at times [s], and its top ground speed [m/s]."""

    times: np.ndarray
    x: np.ndarray
    y: np.ndarray
    v_max: float


@dataclass(frozen=True)
class Bounds:
    distance_m: float | None  # None: no flight could read every USV of these tracks
    energy_wh: float | None
    turn_m: float | None      # the least along-course distance of the turn back
    releases_m: dict[str, float | None]  # each USV's release a_i on the way out (None: not readable flying out)


@dataclass(frozen=True)
class Reach:
    """Where the radio can reach a USV: per sample k, the course positions [lo_k, hi_k] [m] within d_max of
    where the USV may be during [t0_k, t1_k] (NaN: nowhere on the course)."""

    lo: np.ndarray
    hi: np.ndarray
    t0: np.ndarray
    t1: np.ndarray


def _half_windows(t: np.ndarray) -> np.ndarray:
    """Each sample's half-width of time: half the longer gap to its neighbours."""
    gaps = np.diff(t)
    return 0.5 * np.maximum(np.concatenate([[0.0], gaps]), np.concatenate([gaps, [0.0]]))


def track_reach(track: Track, course: Course, d_max: float) -> Reach:
    """Per recorded position: the course positions within reach of the USV around then (item 3 above)."""
    t = np.asarray(track.times, dtype=float)
    half = _half_windows(t)
    along, cross = course.frame(track.x, track.y)
    r = d_max + track.v_max * half
    with np.errstate(invalid="ignore"):
        chord = np.sqrt(np.maximum(r * r - cross * cross, 0.0))
    ok = np.abs(cross) <= r
    return Reach(np.where(ok, along - chord, np.nan), np.where(ok, along + chord, np.nan), t - half, t + half)


def band_reach(times: np.ndarray, curves: list[list[np.ndarray]], course: Course, radius: float) -> Reach:
    """Where the radio can reach a USV that may be anywhere on a curve: curves[k] is a list of polylines
    (arrays of (x, y) rows [m]) at times[k]. A course position counts when it is within `radius` of a vertex
    or of a point between two (radius widened by half the longest segment). The caller's radius is d_max
    widened by how far the USV may be from its curve and how far the curve moves in half a sample's gap."""
    t = np.asarray(times, dtype=float)
    half = _half_windows(t)
    lo, hi = np.full(t.size, np.nan), np.full(t.size, np.nan)
    for k, lines in enumerate(curves):
        lines = [np.asarray(pl, dtype=float).reshape(-1, 2) for pl in lines]
        lines = [pl for pl in lines if len(pl)]
        if not lines:
            continue
        seg = max((float(np.max(np.hypot(*np.diff(pl, axis=0).T))) for pl in lines if len(pl) > 1), default=0.0)
        r = radius + 0.5 * seg
        pts = np.concatenate(lines)
        along, cross = course.frame(pts[:, 0], pts[:, 1])
        ok = np.abs(cross) <= r
        if np.any(ok):
            chord = np.sqrt(r * r - cross[ok] ** 2)
            lo[k], hi[k] = float(np.min(along[ok] - chord)), float(np.max(along[ok] + chord))
    return Reach(lo, hi, t - half, t + half)


def _makespan(releases: list[float], p: float) -> float:
    end = -math.inf
    for a in sorted(releases):
        end = max(end, a) + p
    return end


def flight_bounds(tracks: Mapping[str, Track | Reach], *, course: Course, aircraft: Aircraft, d_max: float,
                  link_time: float, t_out_earliest: float, t_out_latest: float,
                  reserve: float | None) -> Bounds:
    """Lower bounds on the distance [m] and energy [Wh] of any flight that reads every USV and lands (module
    docstring); each USV's recorded Track, or a Reach of where it may have been (`band_reach`); `reserve`
    is the battery reserve's margin (None: no reserve rule)."""
    ac, R = aircraft, course.range_out
    p = ac.V_min * link_time
    out_rel: dict[str, float | None] = {}
    any_rel: list[float] = []
    first_time: list[float] = []
    for name, tr in tracks.items():
        reach = tr if isinstance(tr, Reach) else track_reach(tr, course, d_max)
        lo, hi, t0, t1 = reach.lo, reach.hi, reach.t0, reach.t1
        flying = (t1 >= t_out_earliest) & np.isfinite(lo) & (hi >= 0.0) & (lo <= R)
        if not np.any(flying):
            return Bounds(None, None, None, {**out_rel, name: None})
        any_rel.append(max(float(np.min(lo[flying])), 0.0))
        first_time.append(float(np.min(np.maximum(t0[flying], t_out_earliest))))
        # flying out: the UAV's possible positions in the window
        s_lo = np.maximum(np.maximum(lo, ac.V_min * (t0 - t_out_latest)), 0.0)
        s_hi = np.minimum(np.minimum(hi, ac.V_max * (t1 - t_out_earliest)), R)
        out_ok = flying & (s_lo <= s_hi)
        out_rel[name] = float(np.min(s_lo[out_ok])) if np.any(out_ok) else None
    cases = []
    if all(a is not None for a in out_rel.values()):
        s_out = _makespan([a for a in out_rel.values() if a is not None], p)
        if s_out <= R:
            cases.append(s_out)
    if course.returns_along:
        ordered = sorted(any_rel)
        s_split = max(a + p * (len(ordered) - k) / 2.0 for k, a in enumerate(ordered))
    else:
        s_split = 0.0  # (the way back crosses the reach elsewhere: nothing is claimed of it)
    if s_split <= R:
        cases.append(R)  # on to range_out, reading on the way back
        if reserve is not None:
            cases.append(max(s_split, _reserve_line(course, ac, reserve)))
    cases = [c for c in cases if c <= R]
    if not cases:
        return Bounds(None, None, None, out_rel)
    turn = min(cases)
    dist = turn + course.home_distance(turn)
    airborne = max(first_time) + link_time - t_out_latest  # wing-borne at least this long
    dist = max(dist, ac.V_min * airborne)
    cruise = max(ac.wh_per_m * dist, ac.P_min * max(airborne, dist / ac.V_max) / 3600.0)
    return Bounds(dist, 2.0 * ac.E_vtol + cruise, turn, out_rel)


def _reserve_line(course: Course, ac: Aircraft, margin: float, step: float = 50.0) -> float:
    """The least along-course distance at which the battery reserve can send the UAV home (or less): there the
    energy used, at most E_vtol + e_max s, reaches E_bat - E_vtol - (1 + margin) e* |P(s) - home| (the rule in
    RendezvousEnv). Scanned every `step` metres; the gap changes by at most (e_max + (1 + margin) e*) a metre,
    so a grid point where it is short of that by less than a step's worth may have a crossing within a step."""
    s = np.arange(0.0, course.range_out + step, step)
    x, y = course.origin[0] + s * math.cos(course.heading), course.origin[1] + s * math.sin(course.heading)
    home = np.hypot(x - course.home[0], y - course.home[1])
    short = (ac.E_vtol + ac.wh_per_m_max * s) - (ac.E_bat - ac.E_vtol - (1.0 + margin) * ac.wh_per_m * home)
    lip = ac.wh_per_m_max + (1.0 + margin) * ac.wh_per_m
    maybe = np.flatnonzero(short > -lip * step)
    if maybe.size == 0:
        return course.range_out
    return float(max(s[maybe[0]] - step, 0.0))
