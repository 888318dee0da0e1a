"""The fleet planner: mission 2 for fleets (orchestrator.envs.fleet) by an assignment of USVs to UAV trips, each
trip's launch time and turn point, and the single-UAV schedule planner's model of the isotherms and meetings
(agents/baselines/planner.py: IsothermModel) for each trip. The number to beat.

What each agent knows is what the single-UAV planner's agents know (env.plan(): every UAV's flight plan and
model, the vehicles' limits, radio and messages; the eddy's shape and drift from the scenario), its own state,
and the others only through the BeiDou reports that reached it (infos[agent]["knowledge"]); a UAV also knows
what its own radio has read (infos[uav]["radio"]). Headings are the contour tracker's, as in `--policy planner`.

A trip: UAV j takes off at L_j, flies its course at best-range speed V* = (c2 / c1)^(1/4) out to its turn
point S_j and back. Each USV's isotherm is modelled as the single-UAV planner models it (the ellipse of the
eddy's shape through the USV, on the drifting centre); where it crosses UAV j's course (the near and the far
crossing) the UAV passes twice, out at t_out(s) = L_j + t_vtol + (s from V_min accelerating to V*) and back at
t_back(s) = t_out(S_j) + (S_j - s) / V*. A USV's meeting is a crossing, a trip and a leg; the USV can make it
when it can be within the slack of the crossing at the pass (the slack as the single-UAV planner's: half the
radio chord left after a link time), neither too far (at its top speed, `progress` of it made good) nor so
near that it drifts past before the pass at its slowest; its violation is by how many metres it misses that
window (and by how far the course misses its isotherm).

1. The plan. The coordinator (uav_0) decides it at the first decision at which it has a report from every USV
   (when one is lost: two decisions before the first launch time, or two decisions after every report should
   have arrived, whichever is later), from those reports. Each UAV's configurations: a launch time every
   `launch_step` seconds from the earliest the plan can reach it until it could no longer fly out to
   range_out and back within the episode, times turn points from the USVs' crossings (each one's distance
   plus the radio's reach, at most 12, and range_out); in each, each USV's best meeting (least violation).
   a. Configurations by maximum coverage: each UAV in turn takes the one that puts the most USVs not yet
      covered inside a window that its radio can read (added in the order the UAV meets them while the
      reading fits at V_min; ties: the nearer turn point, then the earlier launch), and those USVs; what no
      UAV covers goes to the UAV with its least violation.
   b. The assignment minimises the fleet's estimated energy
         sum_j [A_j not empty] (2 E_vtol_j + 2 e*_j S_j + 2 (e_min_j - e*_j) slow_j)
           + W (sum_i viol_{i a(i)} + sum_j miss_j)  +  later launches (1e-3 Wh/s)
      (e*, e_min: Wh/m at V* and at V_min; W = 1 Wh/m; the radio's capacity: reading A_j's USVs one at a time,
      link_time each, while the UAV is within 0.8 d_max of their meeting points, on each leg, slow_j is how
      many metres of reading do not fit at V* - the UAV slows down for them - and miss_j how many do not fit
      even at V_min) by local search from each USV's best UAV: moves of one USV to another UAV (the violated,
      crowded, nearest or farthest ones), each UAV in its cheapest configuration for its USVs, while the
      estimate falls.
   A UAV left without USVs stays on deck. The plan is BeiDou messages, encoded and decoded: each UAV's launch
   time (16 bits, in decisions) and turn point (16 bits, in 100 m) and each USV's UAV, crossing and leg
   (ceil(log2(M + 1)) + 2 bits), in as many messages of `beidou_bytes` as it takes; the others use it from one
   decision per message after it is sent (plus `beidou_delay`). Until then a USV holds its start speed and the
   UAVs stay on deck.
2. A USV sails to be at its meeting point when the UAV comes within 0.8 d_max of it: U = clip(arc / (t_arrive -
   t) - c, U_min, U_max), c its along-track current as it measures it (the single-UAV planner's rule); the
   pass time is the plan's until its UAV's reports say where the UAV is (then from the last one, at V*). At
   or past its meeting point it waits at U_min.
3. A UAV takes off at its launch time (UAVs of one ship a decision apart at least, and a decision later when a
   shipmate's report says it lands then) and flies at V*, slower (down to V_min) while its radio is busy and the
   data of the USV it reads and of its own USVs whose radio windows it is in (from their last reports) would not
   all be read before it leaves the last window (out and home), or on the way home when a shipmate lands first
   within two take-off times of it. It heads home (at once, or
   when its radio is free) at its turn point, once all of its USVs are known read (by its own radio or by
   their reports: data left 0), or once what its battery buys at V* (its range_left) is within 10 % and 5 km
   of the way home, at its decisions; between them the env's battery reserve (orchestrator/envs/reserve.py),
   the hard limit round every controller, checks every step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from seaair.orchestrator.envs.actions import speed_action
from seaair.orchestrator.envs.base import missing_parameters
from seaair.orchestrator.envs.comms import Report

from .contour import ContourTracker
from .planner import TWO_PI, IsothermModel

ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED, EMPTY = range(6)  # the UAV's phases (orchestrator.envs.rendezvous)
VIOLATION_WH_PER_M = 1.0  # the assignment's price of a metre outside a USV's window (a miss costs more than a flight)
LATER_WH_PER_S = 1e-3  # a later launch costs nothing but time: a tie-break for the earlier one (3.6 Wh an hour)
CHORD = 0.8  # of d_max: how far before and after its meeting point the UAV counts on reading a USV
RESERVE_M = 5000.0  # a UAV heads home once what its battery buys is within this (and 10 %) of the way home
MAX_TURNS = 12  # turn points weighed per launch time
SAME_SHIP_M = 500.0  # UAVs whose homes are this close share a deck: their take-offs and landings are kept apart


@dataclass(frozen=True)
class Course:
    """One UAV's course and flight model, from the plan."""

    name: str
    origin: tuple[float, float]
    heading: float
    home: tuple[float, float]
    V_min: float
    V_max: float
    V_star: float
    a_max: float
    t_vtol: float
    E_vtol: float
    E_bat: float
    range_out: float
    e_star: float  # Wh/m at V*
    e_min: float  # Wh/m at V_min

    def along(self, x: float, y: float) -> float:
        return (x - self.origin[0]) * math.cos(self.heading) + (y - self.origin[1]) * math.sin(self.heading)

    def point(self, s: np.ndarray | float) -> tuple[Any, Any]:
        return self.origin[0] + s * math.cos(self.heading), self.origin[1] + s * math.sin(self.heading)

    def out_time(self, take_off: float, s: np.ndarray | float) -> np.ndarray | float:
        """When the UAV, taking off at `take_off`, wing-borne at V_min after t_vtol and accelerating to V*,
        reaches along-course s."""
        t_acc = max(0.0, self.V_star - self.V_min) / self.a_max
        d_acc = 0.5 * (self.V_min + self.V_star) * t_acc
        t0 = take_off + self.t_vtol
        s = np.asarray(s, dtype=float)
        return np.where(s <= d_acc, t0 + s / max(0.5 * (self.V_min + self.V_star), 1e-6),
                        t0 + t_acc + (s - d_acc) / self.V_star)


@dataclass(frozen=True)
class Meeting:
    """Where a USV meets its UAV: the crossing (0 near, 1 far) and leg (0 out, 1 back) of the UAV's trip."""

    uav: str
    crossing: int
    leg: int


class _Isotherms:
    """The single-UAV planner's IsothermModel, vectorised over USVs (its own attributes: the same curves)."""

    def __init__(self, m: IsothermModel):
        self.m = m

    def frame(self, x, y, t):
        m = self.m
        cx, cy = m.c0[0] + m.drift[0] * t, m.c0[1] + m.drift[1] * t
        dx, dy = x - cx, y - cy
        return m.ct * dx + m.st * dy, -m.st * dx + m.ct * dy

    def locate(self, x, y, t):
        xe, ye = self.frame(x, y, t)
        return np.hypot(xe / self.m.a, ye / self.m.b), np.arctan2(ye / self.m.b, xe / self.m.a) % TWO_PI

    def point(self, rho, phi, t):
        m = self.m
        xe, ye = rho * m.a * np.cos(phi), rho * m.b * np.sin(phi)
        cx, cy = m.c0[0] + m.drift[0] * t, m.c0[1] + m.drift[1] * t
        return cx + m.ct * xe - m.st * ye, cy + m.st * xe + m.ct * ye

    def arc(self, rho, phi0, phi1, direction):
        m = self.m
        C0, C1 = np.interp(phi0 % TWO_PI, m.phis, m.cum), np.interp(phi1 % TWO_PI, m.phis, m.cum)
        return rho * (((C1 - C0) * direction) % m.perimeter)

    def crossings(self, rho, course: Course, t):
        """Along-course distances of the near and far crossings of the course line with the curves rho at t
        (NaN where there is none at s >= 0), and of the line's point nearest each curve."""
        m = self.m
        qx, qy = self.frame(course.origin[0], course.origin[1], t)
        ux, uy = math.cos(course.heading), math.sin(course.heading)
        wx, wy = m.ct * ux + m.st * uy, -m.st * ux + m.ct * uy
        A = (wx / m.a) ** 2 + (wy / m.b) ** 2
        B = 2.0 * (qx * wx / m.a**2 + qy * wy / m.b**2)
        C = (qx / m.a) ** 2 + (qy / m.b) ** 2 - rho**2
        disc = B * B - 4.0 * A * C
        r = np.sqrt(np.maximum(disc, 0.0))
        s1, s2 = (-B - r) / (2.0 * A), (-B + r) / (2.0 * A)
        ok = disc >= 0
        near = np.where(ok & (s1 >= 0), s1, np.where(ok & (s2 >= 0), s2, np.nan))
        far = np.where(ok & (s1 >= 0) & (s2 >= 0), s2, np.nan)
        nearest = np.maximum(0.0, -B / (2.0 * A)) + 0.0 * rho
        return near, far, nearest


def encode_plan(header: list[int], codes: list[int], bits: int, limit: int) -> list[bytes]:
    """16-bit header words (each UAV's launch and turn point) and a `bits`-bit code per USV, packed into
    messages of at most `limit` bytes."""
    value, n = 0, 0
    for x in header:
        value |= min(max(int(x), 0), 0xFFFF) << n
        n += 16
    for c in codes:
        value |= int(c) << n
        n += bits
    data = value.to_bytes(max(1, (n + 7) // 8), "little")
    return [data[k:k + limit] for k in range(0, len(data), limit)]


def decode_plan(messages: list[bytes], words: int, bits: int, n: int) -> tuple[list[int], list[int]]:
    value = int.from_bytes(b"".join(messages), "little")
    header = [(value >> (16 * j)) & 0xFFFF for j in range(words)]
    value >>= 16 * words
    mask = (1 << bits) - 1
    return header, [(value >> (bits * k)) & mask for k in range(n)]


class FleetPlanner:
    name = "fleet-planner"

    def __init__(self, slack_margin: float = 0.5, current_gain: float = 0.3, progress: float = 0.95,
                 launch_step: float = 600.0, heading: Any | None = None):
        self.slack_margin, self.current_gain, self.progress = slack_margin, current_gain, progress
        self.launch_step = launch_step
        self.heading = heading if heading is not None else ContourTracker()

    # ---- before the mission ----

    def reset(self, env: Any) -> None:
        self.env = env
        with missing_parameters():  # all that the plan needs and a partner FMU lacks, in one error
            p = self.plan = env.plan()
            eddy = {n: float(env.start_value(env.eddy, n, "the planner's isotherm model"))
                    for n in ("a", "b", "theta", "drift_u", "drift_v")}
            self.courses = {u: self._course(env, u, q) for u, q in p["uavs"].items()}
        self.usvs, self.uavs = list(p["usvs"]), list(p["uavs"])
        self.coordinator = self.uavs[0]
        self.T, self.h = p["control_period"], p["step_size"]
        self.model = IsothermModel(tuple(p["eddy_centre"]), (eddy["drift_u"], eddy["drift_v"]), eddy["a"], eddy["b"],
                                   eddy["theta"])
        self.iso = _Isotherms(self.model)
        self.direction = np.array([p["direction"][u] for u in self.usvs], dtype=float)
        self.lo = np.array([p["usv_limits"][u][0] for u in self.usvs])
        self.hi = np.array([p["usv_limits"][u][1] for u in self.usvs])
        self.bits = max(1, math.ceil(math.log2(len(self.uavs) + 1))) + 2
        self.heading.reset(env)
        self.meetings: dict[str, Meeting | None] | None = None  # the latest plan, as the others decode it
        self.trip: dict[str, tuple[float, float]] = {}  # UAV: (launch decision time, turn point) as decoded
        self.members: dict[str, list[str]] = {}
        self.versions: list[tuple[float, float, dict, dict, dict]] = []  # (sent, latency, meetings, trip, members)
        self._repaired: set[str] = set()
        self._own: Any = None  # the coordinator's own state, as a report
        self.sent_at = math.inf
        self.latency = 0.0
        self.messages: list[bytes] = []
        self.estimate_wh: float | None = None
        self.volume = p["link_time"] * p["link_rate"]
        self.prev: dict[str, tuple[float, float, float, Meeting]] = {}  # USV: (t, arc, U, meeting)
        self.current: dict[str, float] = {}

    @staticmethod
    def _course(env: Any, u: str, q: dict) -> Course:
        c1, c2 = q["c1"], q["c2"]
        V_min, V_max = q["V_limits"]
        V_star = float(np.clip((c2 / c1) ** 0.25, V_min, V_max))

        def power(V: float) -> float:
            return c1 * V**3 + c2 / V

        return Course(u, tuple(q["course_origin"]), q["course"], tuple(q["home"]), V_min, V_max, V_star,
                      float(env.start_value(u, "a_max", "the planner's acceleration model")), q["t_vtol"], q["E_vtol"],
                      q["E_bat"], q["range_out"], power(V_star) / V_star / 3600.0, power(V_min) / V_min / 3600.0)

    def slack(self, course: Course) -> float:
        d, L = self.plan["d_max"], self.plan["link_time"]
        return self.slack_margin * math.sqrt(max(d * d - (0.5 * course.V_star * L) ** 2, 0.0))

    # ---- meetings ----

    def _meet(self, course: Course, rho, phi, t_rep, arc_gone, t: float, take_off: float, turn: float, crossing: int,
              leg: int):
        """Per USV (at rho, phi at t_rep; arc_gone metres further along by t) the meeting at the crossing and leg
        of the trip (take-off, turn point): along-course s, pass time, arc left at t [m], and how far the course
        misses the isotherm [m]. NaN where there is no such crossing or it lies beyond the turn point."""
        c = CHORD * self.plan["d_max"]
        s0 = self.iso.crossings(rho, course, t)[crossing]
        t_pass = self._pass(course, take_off, turn, s0, leg)
        near, far, nearest = self.iso.crossings(rho, course, np.where(np.isnan(t_pass), t, t_pass))
        s = (near, far)[crossing]
        if crossing == 0:
            s = np.where(np.isnan(s), nearest, s)  # a course that misses the isotherm: its nearest point
        s = np.where(s + (c if leg == 0 else 0.0) <= turn, s, np.nan)
        t_pass = self._pass(course, take_off, turn, s, leg)
        tp = np.where(np.isnan(t_pass), t, t_pass)
        px, py = course.point(np.nan_to_num(s))
        _, phi_c = self.iso.locate(px, py, tp)
        qx, qy = self.iso.point(rho, phi_c, tp)
        off = np.hypot(qx - px, qy - py)
        arc = self.iso.arc(rho, phi, phi_c, self.direction)
        lap = rho * self.model.perimeter
        arc = np.where(arc > lap - 2.0 * self.plan["d_max"], arc - lap, arc) - arc_gone
        return s, t_pass, arc, off

    @staticmethod
    def _pass(course: Course, take_off: float, turn: float, s, leg: int):
        s = np.asarray(s, dtype=float)
        if leg == 0:
            return np.where(np.isnan(s), np.nan, course.out_time(take_off, np.nan_to_num(s)))
        back = course.out_time(take_off, turn) + (turn - s) / course.V_star
        return np.where(np.isnan(s) | (s > turn), np.nan, back)

    def _violation(self, course: Course, t: float, t_pass, arc, off):
        """How far [m] each USV misses its window for a pass at t_pass, arc metres away at t."""
        sl = self.slack(course)
        need = t_pass - t
        early = (arc - sl) / (self.hi * self.progress) - need
        late = need - (arc + sl) / np.maximum(self.lo, 1e-6)
        v = np.maximum(0.0, early) * self.hi + np.maximum(0.0, late) * self.lo + np.maximum(0.0, off - sl)
        return np.where(np.isnan(t_pass), np.inf, v)

    # ---- the plan ----

    def _launches(self, t: float, course: Course) -> list[float]:
        """A UAV's launch times to weigh: decision times from when it can know the plan (and its earliest launch
        time) on, every launch_step, while it could still fly to range_out and back within the episode."""
        q = self.plan["uavs"][course.name]
        wait = 0.0 if course.name == self.coordinator else self._latency()
        first = math.ceil((max(q["launch_time"], t + wait + self.T) - 1e-9) / self.T) * self.T
        latest = self.plan["duration"] - 2.0 * course.t_vtol - 2.0 * course.range_out / course.V_star - 2 * self.T
        out, L = [first], first + self.launch_step
        while L <= latest:
            out.append(L)
            L += self.launch_step
        return out

    def _options(self, t: float, knowledge: dict, uavs: list[str] | None = None) -> list[dict[str, np.ndarray | list]]:
        """Per UAV (all, or of `uavs`: the others' entries empty) its configurations (launch time, turn point) and
        in each, per USV, the best meeting: its violation [m], along-course s, crossing and leg."""
        n = len(self.usvs)
        known = np.array([self._known(knowledge.get(u)) for u in self.usvs], dtype=bool)
        reps = [knowledge.get(u) for u in self.usvs]
        x = np.array([r.x if k else 0.0 for r, k in zip(reps, known)])
        y = np.array([r.y if k else 0.0 for r, k in zip(reps, known)])
        tr = np.array([r.time if k else t for r, k in zip(reps, known)])
        gone = np.array([r.speed * max(0.0, t - r.time) if k else 0.0 for r, k in zip(reps, known)])
        rho, phi = self.iso.locate(x, y, tr)
        c = CHORD * self.plan["d_max"]
        out = []
        for u in self.uavs:
            if uavs is not None and u not in uavs:
                out.append({})
                continue
            course = self.courses[u]
            near, far, _ = self.iso.crossings(rho, course, t)
            turns = np.concatenate([near[known], far[known]]) + c
            turns = np.unique(np.round(turns[np.isfinite(turns) & (turns < course.range_out)] / 2000.0) * 2000.0)
            if turns.size > MAX_TURNS - 1:
                turns = turns[np.linspace(0, turns.size - 1, MAX_TURNS - 1).round().astype(int)]
            turns = [*turns.tolist(), course.range_out]
            configs, viol, s_of, how = [], [], [], []
            for L in self._launches(t, course):
                take_off = L + self.h
                outs = [self._meet(course, rho, phi, tr, gone, t, take_off, course.range_out, k, 0) for k in (0, 1)]
                for S in turns:
                    best_v = np.full(n, np.inf)
                    best_s = np.full(n, course.range_out)
                    best_h = np.zeros(n, dtype=int)
                    for k in (0, 1):
                        for leg in (0, 1):
                            if leg == 0:
                                s, tp, arc, off = outs[k]
                                s = np.where(s + c <= S, s, np.nan)
                                tp = np.where(np.isnan(s), np.nan, tp)
                            else:
                                s, tp, arc, off = self._meet(course, rho, phi, tr, gone, t, take_off, S, k, 1)
                            v = self._violation(course, t, tp, arc, off)
                            better = v < best_v - 1e-9
                            best_v = np.where(better, v, best_v)
                            best_s = np.where(better, s, best_s)
                            best_h = np.where(better, 2 * k + leg, best_h)
                    best_v = np.where(known, best_v, 1e6)
                    configs.append((L, S))
                    viol.append(np.minimum(best_v, 1e6))
                    s_of.append(best_s)
                    how.append(best_h)
            out.append({"configs": configs, "viol": np.array(viol), "s": np.array(s_of), "how": np.array(how),
                        "L": np.array([c[0] for c in configs]), "S": np.array([c[1] for c in configs])})
        return out

    @staticmethod
    def _known(rep: Any) -> bool:
        return rep is not None and math.isfinite(rep.x) and math.isfinite(rep.y)

    def _overflow(self, s_sorted: list[float], V: float) -> float:
        """Seconds of reading that do not fit the radio windows of meetings at along-course s_sorted (in the
        order the UAV passes them) at V: one USV at a time, link_time each, within CHORD x d_max of it."""
        L, c = self.plan["link_time"], CHORD * self.plan["d_max"]
        free, over = -math.inf, 0.0
        for s in s_sorted:
            start = max(free, (s - c) / V)
            free = start + L
            over += max(0.0, free - (s + c) / V)
        return over

    def _cost(self, members: list[int], j: int, ci: int, options: list) -> float:
        """UAV j's share of the estimate [Wh] with the USVs `members` in its configuration ci."""
        if not members:
            return 0.0
        o = options[j]
        L, S = o["configs"][ci]
        course = self.courses[self.uavs[j]]
        s, how = o["s"][ci][members], o["how"][ci][members]
        out_s = sorted(s[how % 2 == 0].tolist())
        back_s = sorted((S - s[how % 2 == 1]).tolist())
        slow = sum(self._overflow(seq, course.V_star) for seq in (out_s, back_s)) * course.V_star
        miss = sum(self._overflow(seq, course.V_min) for seq in (out_s, back_s)) * course.V_min
        return (2.0 * course.E_vtol + 2.0 * course.e_star * S + 2.0 * (course.e_min - course.e_star) * slow
                + VIOLATION_WH_PER_M * (float(o["viol"][ci][members].sum()) + miss) + LATER_WH_PER_S * L)

    def _best(self, members: tuple[int, ...], j: int, options: list) -> tuple[float, int]:
        """UAV j's cheapest configuration for the USVs `members`, and its cost: the few cheapest by violation, turn
        point and launch, then by the whole estimate (memoised per plan)."""
        key = (j, members)
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        if not members:
            out = (0.0, 0)
        else:
            o, course = options[j], self.courses[self.uavs[j]]
            rough = (VIOLATION_WH_PER_M * o["viol"][:, list(members)].sum(axis=1) + 2.0 * course.e_star * o["S"]
                     + LATER_WH_PER_S * o["L"])
            top = np.argsort(rough, kind="stable")[:5]
            out = min((self._cost(list(members), j, int(ci), options), int(ci)) for ci in top)
        self._memo[key] = out
        return out

    def _fit(self, cand: list[int], j: int, ci: int, options: list) -> list[int]:
        """Of the USVs `cand`, those UAV j in configuration ci reads without slowing below V_min: added in the
        order of their meetings along its trip while the reading fits."""
        o = options[j]
        S = o["configs"][ci][1]
        s, how = o["s"][ci], o["how"][ci]
        V_min = self.courses[self.uavs[j]].V_min
        key = [(s[i] if how[i] % 2 == 0 else 2.0 * S - s[i]) for i in cand]
        out: list[int] = []
        seqs: tuple[list[float], list[float]] = ([], [])
        for _, i in sorted(zip(key, cand)):
            leg = int(how[i] % 2)
            seq = sorted([*seqs[leg], float(s[i] if leg == 0 else S - s[i])])
            if self._overflow(seq, V_min) <= 0.0:
                seqs[leg][:] = seq
                out.append(int(i))
        return out

    def _improve(self, a: np.ndarray, options: list) -> None:
        """Local search over single USV moves, each UAV in its cheapest configuration for its USVs, in place."""
        n, m = len(self.usvs), len(self.uavs)
        members = [tuple(int(i) for i in np.flatnonzero(a == j)) for j in range(m)]
        best = [self._best(members[j], j, options) for j in range(m)]
        for _ in range(4 * n):
            movers: set[int] = set()
            for j in range(m):
                if not members[j]:
                    continue
                ci = best[j][1]
                s, viol = options[j]["s"][ci], options[j]["viol"][ci]
                order = sorted(members[j], key=lambda i, s=s: s[i])
                movers.update((order[0], order[-1]))
                gap = self.courses[self.uavs[j]].V_star * self.plan["link_time"]
                for i0, i1 in zip(order, order[1:]):
                    if s[i1] - s[i0] < gap:
                        movers.update((i0, i1))
                movers.update(i for i in members[j] if viol[i] > 0)
            move = (-1e-9, -1, -1)
            for i in sorted(movers):
                j0 = int(a[i])
                c0 = self._best(tuple(k for k in members[j0] if k != i), j0, options)[0]
                for j in range(m):
                    if j != j0:
                        c1 = self._best(tuple(sorted((*members[j], i))), j, options)[0]
                        delta = (c0 + c1) - (best[j0][0] + best[j][0])
                        if delta < move[0]:
                            move = (delta, i, j)
            _, i, j = move
            if i < 0:
                return
            j0 = int(a[i])
            members[j0] = tuple(k for k in members[j0] if k != i)
            members[j] = tuple(sorted((*members[j], i)))
            best[j0], best[j] = self._best(members[j0], j0, options), self._best(members[j], j, options)
            a[i] = j

    def decide(self, t: float, knowledge: dict) -> tuple[list[tuple[float, float]], list[int], list[int], float]:
        """Each UAV's (launch time, turn point), each USV's UAV index and meeting (2 crossing + leg), and the
        estimate [Wh] (the module docstring's 1a, 1b)."""
        options = self._options(t, knowledge)
        self._memo: dict[tuple, tuple[float, int]] = {}
        n, m = len(self.usvs), len(self.uavs)
        a = np.full(n, -1)
        for j in range(m):  # a. maximum coverage within the radio's capacity
            o = options[j]
            best: tuple = (0, 0.0, 0.0, 0, [])
            for ci, (L, S) in enumerate(o["configs"]):
                cand = [i for i in np.flatnonzero((o["viol"][ci] <= 0.0) & (a < 0))]
                if len(cand) <= best[0]:
                    continue
                take = self._fit(cand, j, ci, options)
                if (len(take), -S, -L) > (best[0], best[1], best[2]):
                    best = (len(take), -S, -L, ci, take)
            a[best[4]] = j
        left = np.flatnonzero(a < 0)
        if left.size:  # what nothing covers: the least violation
            viol = np.stack([options[j]["viol"].min(axis=0) for j in range(m)], axis=1)
            a[left] = np.argmin(viol[left], axis=1)
        self._improve(a, options)
        members = [tuple(int(i) for i in np.flatnonzero(a == j)) for j in range(m)]
        chosen = [self._best(members[j], j, options) for j in range(m)]
        # UAVs of one ship take off a decision apart at least: the later ones take their cheapest launch time clear
        # of those before (in launch order; a UAV without USVs stays on deck)
        fixed: list[tuple[tuple[float, float], float]] = []
        for j in sorted(range(m), key=lambda j: options[j]["configs"][chosen[j][1]][0]):
            if not members[j]:
                continue
            home = self.courses[self.uavs[j]].home
            taken = [L for h, L in fixed if math.hypot(h[0] - home[0], h[1] - home[1]) < SAME_SHIP_M]
            L = options[j]["configs"][chosen[j][1]][0]
            if any(abs(L - x) < self.T - 1e-6 for x in taken):
                clear = [ci for ci, (Lc, _) in enumerate(options[j]["configs"])
                         if all(abs(Lc - x) >= self.T - 1e-6 for x in taken)]
                if clear:
                    chosen[j] = min((self._cost(list(members[j]), j, ci, options), ci) for ci in clear)
            fixed.append((home, options[j]["configs"][chosen[j][1]][0]))
        total = sum(c for c, _ in chosen)
        how = [int(options[int(j)]["how"][chosen[int(j)][1]][i]) for i, j in enumerate(a)]
        return [options[j]["configs"][chosen[j][1]] for j in range(m)], [int(x) for x in a], how, float(total)

    def _latency(self) -> float:
        """From the plan's sending to the decision at which the others use it: a decision per message, and the
        messages' delay."""
        if self.plan["comms"] == "ideal":
            return 0.0
        size = (32 * len(self.uavs) + self.bits * len(self.usvs) + 7) // 8
        return math.ceil(size / int(self.plan["beidou_bytes"])) * self.T + float(self.plan["beidou_delay"])

    def _decide(self, t: float, knowledge: dict) -> None:
        trips, a, how, self.estimate_wh = self.decide(t, knowledge)
        self._send(t, trips, [((j + 1) << 2) | h for j, h in zip(a, how)])

    def _send(self, t: float, trips: list[tuple[float, float]], codes: list[int]) -> None:
        """A plan (each UAV's trip, each USV's code) as BeiDou messages, encoded and decoded: the new version."""
        header = [w for L, S in trips for w in (int(round(L / self.T)), int(round(S / 100.0)))]
        self.messages = encode_plan(header, codes, self.bits, int(self.plan["beidou_bytes"]))
        header, codes = decode_plan(self.messages, 2 * len(self.uavs), self.bits, len(self.usvs))
        self.trip = {u: (header[2 * j] * self.T, header[2 * j + 1] * 100.0) for j, u in enumerate(self.uavs)}
        self.meetings = {}
        for u, code in zip(self.usvs, codes):
            j = (code >> 2) - 1
            self.meetings[u] = Meeting(self.uavs[j], (code >> 1) & 1, code & 1) if 0 <= j < len(self.uavs) else None
        self.members = {uav: [u for u in self.usvs if self.meetings[u] is not None and self.meetings[u].uav == uav]
                        for uav in self.uavs}
        self.latency = self._latency()
        if not self.versions:
            self.sent_at = t
        self.versions.append((t, self.latency, self.meetings, self.trip, self.members))

    def _view(self, agent: str, t: float) -> tuple[dict, dict, dict] | None:
        """The plan as `agent` knows it at t: the latest version that has reached it (meetings, trips, members)."""
        for sent, latency, meetings, trip, members in reversed(self.versions):
            if t >= sent + (0.0 if agent == self.coordinator else latency) - 1e-9:
                return meetings, trip, members
        return None

    def knows_plan(self, agent: str, t: float) -> bool:
        return self._view(agent, t) is not None

    # ---- repairs ----

    def _missed(self, t: float, knowledge: dict) -> list[str]:
        """USVs still unread (their reports) whose UAV has passed their meeting point on its last leg there
        (its reports: home-bound and nearer home than the point by the radio's reach, or down), as the
        coordinator knows."""
        out, c = [], CHORD * self.plan["d_max"]
        for u in self.usvs:
            mt, rep = self.meetings.get(u), knowledge.get(u)
            if mt is None or rep is None or rep.data_left <= 0.0:
                continue
            course = self.courses[mt.uav]
            ua = knowledge.get(mt.uav) if mt.uav != self.coordinator else self._own
            if ua is None or ua.phase in (ON_DECK, TAKE_OFF, OUTBOUND):
                continue
            if ua.phase == INBOUND:
                rho = np.array([self.iso.locate(rep.x, rep.y, rep.time)[0]])
                near, far, nearest = self.iso.crossings(rho, course, t)
                s = (near, far)[mt.crossing][0]
                s = float(s) if math.isfinite(s) else float(nearest[0])
                if course.along(ua.x, ua.y) > s - c:
                    continue
            out.append(u)
        return out

    def _repair(self, t: float, knowledge: dict) -> None:
        """Missed USVs given to a UAV still on deck that can still learn of it before it takes off: each, in turn,
        to the UAV (and its cheapest configuration for its USVs and the new one) that meets it inside its window at
        the least added estimate; a new version of the plan is sent when one is placed."""
        missed = [u for u in self._missed(t, knowledge) if u not in self._repaired]
        if not missed:
            return
        self._repaired.update(missed)
        launched = self._launched(knowledge)
        spare = [u for u in self.uavs if u not in launched
                 and (not self.members[u] or self.trip[u][0] >= t + self._latency() + self.T)]
        if not spare:
            return
        options = self._options(t, knowledge, spare)
        self._memo = {}
        idx = {u: k for k, u in enumerate(self.usvs)}
        jdx = {u: self.uavs.index(u) for u in spare}
        mine = {u: tuple(sorted(idx[v] for v in self.members[u])) for u in spare}
        base = {u: self._best(mine[u], jdx[u], options)[0] for u in spare}
        codes = [((self.uavs.index(m.uav) + 1) << 2) | (2 * m.crossing + m.leg) if m is not None else 0
                 for m in (self.meetings[v] for v in self.usvs)]
        trips = [self.trip[u] for u in self.uavs]
        placed = False
        for v in missed:
            best = None
            for u in spare:
                members = tuple(sorted((*mine[u], idx[v])))
                cost, ci = self._best(members, jdx[u], options)
                if options[jdx[u]]["viol"][ci][idx[v]] > 0.0:
                    continue
                if best is None or cost - base[u] < best[0]:
                    best = (cost - base[u], u, members, ci, cost)
            if best is None:
                continue
            _, u, members, ci, cost = best
            mine[u], base[u], placed = members, cost, True
            o = options[jdx[u]]
            trips[self.uavs.index(u)] = o["configs"][ci]
            for i in members:
                codes[i] = ((self.uavs.index(u) + 1) << 2) | int(o["how"][ci][i])
        if placed:
            self._send(t, trips, codes)

    def _launched(self, knowledge: dict) -> set[str]:
        out = set()
        for u in self.uavs:
            rep = self._own if u == self.coordinator else knowledge.get(u)
            if rep is not None and rep.phase != ON_DECK:
                out.add(u)
        return out

    # ---- acting ----

    def act(self, observations, infos):
        t = self.env.master.time
        if self.meetings is None and self.coordinator in infos:
            know = infos[self.coordinator]["knowledge"]
            first_launch = min(q["launch_time"] for q in self.plan["uavs"].values())
            # (a report lost on the way: the plan goes without it two decisions before the first launch time, or
            # two decisions after every report should have come)
            deadline = max(first_launch - 2.0 * self.T, self.plan["beidou_period"] + self.plan["beidou_delay"]
                           + 2.0 * self.T)
            if all(self._known(know.get(u)) for u in self.usvs) or t >= deadline:
                self._decide(t, know)
        elif self.meetings is not None and self.coordinator in infos:
            st = infos[self.coordinator]["state"]
            self._own = Report(0, t, st["x"], st["y"], st["V"], st["phase"], st["soc"], 0.0)
            self._repair(t, infos[self.coordinator]["knowledge"])
        usvs = [a for a in observations if a not in self.courses]
        heading = self.heading.act({a: infos[a]["heading_obs"] for a in usvs}, infos) if usvs else {}
        out = {}
        for a in observations:
            if a in self.courses:
                out[a] = self._uav_action(a, infos[a], t)
                continue
            lo, hi = self.plan["usv_limits"][a]
            view = self._view(a, t)
            mt = view[0].get(a) if view is not None else None
            U = self.usv_speed(a, infos[a], t, mt, view[1]) if mt is not None else self.plan["usv_nominal"][a]
            out[a] = np.array([float(np.asarray(heading[a]).reshape(-1)[0]), speed_action(U, lo, hi)],
                              dtype=np.float32)
        return out

    def pass_time(self, mt: Meeting, s: float, knowledge: dict, t: float, trip: dict) -> float:
        """When the USV expects its UAV at along-course s: from the UAV's last report once it has taken off
        (then at V*), else as planned (`trip`: the UAVs' trips as the USV knows them)."""
        course = self.courses[mt.uav]
        L, S = trip[mt.uav]
        rep = knowledge.get(mt.uav)
        if rep is not None and rep.phase in (OUTBOUND, INBOUND) and rep.time >= L:
            along = course.along(rep.x, rep.y)
            if rep.phase == OUTBOUND:
                if mt.leg == 0:
                    return rep.time + (s - along) / course.V_star
                return rep.time + (max(S, along) - along + max(S, along) - s) / course.V_star
            return rep.time + (along - s) / course.V_star
        return float(self._pass(course, L + self.h, S, min(s, S), mt.leg))

    def usv_speed(self, u: str, info: dict, t: float, mt: Meeting, trip: dict) -> float:
        lo, hi = self.plan["usv_limits"][u]
        st, course = info["state"], self.courses[mt.uav]
        k = self.usvs.index(u)
        rho, phi = self.iso.locate(np.array([st["x"]]), np.array([st["y"]]), t)
        near, far, nearest = self.iso.crossings(rho, course, t)
        s = (near, far)[mt.crossing][0]
        if not math.isfinite(s):
            s = float(nearest[0]) if mt.crossing == 0 or not math.isfinite(near[0]) else float(near[0])
        t_pass = self.pass_time(mt, s, info["knowledge"], t, trip)
        s = float((self.iso.crossings(rho, course, t_pass)[mt.crossing])[0]) if math.isfinite(t_pass) else s
        if not math.isfinite(s):
            s = float(nearest[0])
        px, py = course.point(s)
        _, phi_c = self.iso.locate(px, py, t_pass)
        arc = float(self.iso.arc(rho, phi, phi_c, self.direction[k])[0])
        lap = float(rho[0]) * self.model.perimeter
        if arc > lap - 2.0 * self.plan["d_max"]:
            arc -= lap
        if not (math.isfinite(arc) and math.isfinite(t_pass)):
            return self.plan["usv_nominal"][u]  # (the model has lost the meeting: hold the start speed)
        prev = self.prev.get(u)
        if prev is not None and t > prev[0] and prev[3] == mt and abs(arc - prev[1]) < 5.0 * hi * (t - prev[0]):
            c = (prev[1] - arc) / (t - prev[0]) - 0.5 * (prev[2] + st["U"])
            g = self.current_gain
            self.current[u] = float(np.clip((1 - g) * self.current.get(u, c) + g * c, -1.5, 1.5))
        self.prev[u] = (t, arc, st["U"], mt)
        left = t_pass - CHORD * self.plan["d_max"] / course.V_star - t
        if arc <= 0.0:
            return lo  # at or past the meeting point: wait as slowly as it can
        if left <= 0.0:
            return hi
        return float(np.clip(arc / left - self.current.get(u, 0.0), lo, hi))

    def _known_read(self, info: dict) -> set[str]:
        reads = set(info.get("radio", {}).get("reads", ()))
        for u, rep in info["knowledge"].items():
            if u not in self.courses and rep is not None and rep.data_left == 0.0:
                reads.add(u)
        return reads

    def _uav_action(self, u: str, info: dict, t: float) -> np.ndarray:
        course = self.courses[u]
        V_min, V_max = course.V_min, course.V_max

        def action(V: float, home: bool) -> np.ndarray:
            return np.array([speed_action(V, V_min, V_max), 1.0 if home else -1.0], dtype=np.float32)

        view = self._view(u, t)
        if view is None or not view[2][u]:
            return action(course.V_star, True)  # on deck: hold (nothing to read: for good, unless a repair comes)
        meetings, trip, members = view
        st = info["state"]
        L, S = trip[u]
        on_deck = not info.get("launched", True)
        landings = self._deck_traffic(u, info)
        if on_deck:  # (held another decision while a shipmate lands)
            busy = any(t - course.t_vtol <= x <= t + self.T + 2.0 * course.t_vtol for x in landings)
            return action(course.V_star, t < L - 0.5 * self.T or busy)
        live = [v for v in members[u] if v not in self._known_read(info)]
        along = course.along(st["x"], st["y"])
        V = course.V_star
        radio = info.get("radio", {})
        if radio.get("active") is not None and st["phase"] in (OUTBOUND, INBOUND):
            V = self._reading_speed(u, info, live, along, st["phase"] == OUTBOUND)
        way_home = math.hypot(st["x"] - course.home[0], st["y"] - course.home[1])
        buys = st.get("range_left", math.nan)
        if not math.isfinite(buys):  # (an FMU without range_left: from its charge)
            buys = (course.E_bat * st["soc"] - course.E_vtol) / course.e_star
        home = not live or along >= S or buys < 1.1 * way_home + RESERVE_M
        if st["phase"] != OUTBOUND:
            V = course.V_star
            if st["phase"] == INBOUND:  # the later of two shipmates about to land together slows down
                mine = t + way_home / V + course.t_vtol
                if any(abs(x - mine) < 2.0 * course.t_vtol and x <= mine for x in landings):
                    V = V_min
        return action(V, home)

    def _reading_speed(self, u: str, info: dict, live: list[str], along: float, out: bool) -> float:
        """The speed (V_min .. V*) at which the radio, busy now, still reads the USVs around the UAV: the data of
        the one it reads and of its own USVs whose radio windows it is in (where their last reports put them,
        CHORD x the half-chord of the radio circle along the course each side), one after the other, before it
        leaves the last of those windows."""
        course, radio, d = self.courses[u], info["radio"], self.plan["d_max"]
        received = radio.get("received", {})
        active = radio["active"]
        ends, need = [], 0.0
        for v in dict.fromkeys([active, *live]):
            rep = info["knowledge"].get(v)
            if rep is None:
                continue
            s_v = course.along(rep.x, rep.y)
            e_v = -(rep.x - course.origin[0]) * math.sin(course.heading) + (rep.y - course.origin[1]) * math.cos(
                course.heading)
            w = CHORD * math.sqrt(max(d * d - e_v * e_v, 0.0))
            if v != active and not (s_v - w <= along <= s_v + w):
                continue
            ends.append(s_v + w if out else s_v - w)
            need += self.volume * min(1.0 - received.get(v, 0.0), rep.data_left)
        if not ends or need <= 0.0:
            return course.V_star
        exit_m = (max(ends) - along) if out else (along - min(ends))
        if exit_m <= 0.0:
            return course.V_star
        return float(np.clip(exit_m / (need / self.plan["link_rate"]), course.V_min, course.V_star))

    def _deck_traffic(self, u: str, info: dict) -> list[float]:
        """When the shipmates of UAV u flying home land, as their last reports say (at V*)."""
        course, out = self.courses[u], []
        for v, c in self.courses.items():
            if v == u or math.hypot(c.home[0] - course.home[0], c.home[1] - course.home[1]) >= SAME_SHIP_M:
                continue
            rep = info["knowledge"].get(v)
            if rep is not None and rep.phase == INBOUND:
                out.append(rep.time + math.hypot(rep.x - c.home[0], rep.y - c.home[1]) / c.V_star + c.t_vtol)
        return out


class FleetNominal:
    """The fleet's nominal controller (`--policy contour` on a fleet): contour-tracker headings, each USV at its
    start speed, each UAV launched as soon as it may and flown at V* to range_out and home."""

    name = "contour+nominal"

    def __init__(self) -> None:
        self.heading = ContourTracker()

    def reset(self, env: Any) -> None:
        self.env, self.plan = env, env.plan()
        self.heading.reset(env)

    def act(self, observations, infos):
        usvs = [a for a in observations if a not in self.plan["uavs"]]
        heading = self.heading.act({a: infos[a]["heading_obs"] for a in usvs}, infos) if usvs else {}
        out = {}
        for a in observations:
            q = self.plan["uavs"].get(a)
            if q is not None:
                V_min, V_max = q["V_limits"]
                V = float(np.clip((q["c2"] / q["c1"]) ** 0.25, V_min, V_max))
                out[a] = np.array([speed_action(V, V_min, V_max), -1.0], dtype=np.float32)
            else:
                lo, hi = self.plan["usv_limits"][a]
                out[a] = np.array([float(np.asarray(heading[a]).reshape(-1)[0]),
                                   speed_action(self.plan["usv_nominal"][a], lo, hi)], dtype=np.float32)
        return out


def fleet_policy(spec: str) -> Any:
    """A built-in policy for the fleet mission by its name: `planner` / `fleet-planner`, or `contour`."""
    if spec in ("planner", "fleet-planner"):
        return FleetPlanner()
    if spec == "contour":
        return FleetNominal()
    raise ValueError(f"no fleet built-in {spec!r}: planner, fleet-planner or contour")
