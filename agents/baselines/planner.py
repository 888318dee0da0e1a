"""The mission-2 schedule planner: every agent's speed, with the headings left to the contour tracker
(`HybridPolicy(ContourTracker(), SchedulePlanner())`, i.e. `--policy planner`), and the UAV's take-off time.

What each agent knows: the mission plan of `env.plan()` (launch time and how long the take-off may be held,
the UAV's course, speed limits, radio range and link time, the USVs' directions and the eddy centre) and the
eddy's shape and drift from the scenario (satellite knowledge: a, b, theta, drift); its own state exactly
(infos[agent]["state"]); the others only through their BeiDou reports (infos[agent]["knowledge"]), and the
UAV's broadcast. The UAV also knows what its own radio has received (env.link) and whether it has been
launched (env.aircraft), and everyone reads the clock.

Each USV's isotherm is modelled as the ellipse of the eddy's shape, centred on the (drifting) eddy
centre, through the USV's position: rho = const of the elliptic radius. Where that ellipse crosses the
UAV's course is the USV's meeting point - the first crossing from the mother ship that it can reach in
time, else the first - and the arc to it in the USV's direction of travel and the UAV's pass time there,

    t_pass(s, V) = t_launch + t_vtol + t_acc + (s - d_acc) / V      (d_acc, t_acc: from V_min to V)

fix the USV's speed:  U_cmd = clip(arc / (t_in - t) - c, U_min, U_max), with t_in = t_pass(s - d_max, V)
when the UAV comes within radio range of the meeting point (so that the USV is there to be read at once)
and c the along-track current (and the weave's loss) that the USV measures as its own ground progress
along the modelled isotherm between decisions less its speed through water. At or past its meeting point
a USV waits at U_min; one that is late (the UAV has gone by) aims at the UAV's return pass from range_out.

Why the take-off: once wing-borne the UAV cannot wait - it flies out at V_min (12 m/s) or faster and turns
back once, when every USV is read. Launched at 2 h on rendezvous-paper, usv_0 (28 km of isotherm from the
course at <= 2.5 m/s) cannot be within radio range of the course before the UAV, even at V_min, has gone
past it, so every speed schedule reads it only on the way back from range_out: 200 km. The time the USVs
still need is spent on deck instead (RendezvousEnv.hold_launch, up to the mission's launch_hold_max).

The UAV plans at the first decision at which it has a report from every USV (waiting on deck for one not yet
heard of), and broadcasts the plan (a BeiDou short message: the USVs use it from the next decision; until
then they assume best-range speed from launch_time). Its speed is best-range V* = (c2 / c1)^(1/4), clipped
to [V_min, V_max]; its take-off the earliest (from launch_time, in hold_step steps) at which every USV,
counted on to make good `progress` of its top speed, can be at its meeting point at t_in (`strict`
windows). If no allowed hold gives that, the feasible speed nearest V* such that the UAV's pass lies, for
every USV, inside the window [(arc - slack) / (progress U_max), (arc + slack) / U_min], where slack is how
far from the crossing a USV may be and still be read during the pass (the half-chord of the radio circle
left after the link time, sqrt(d_max^2 - (V link_time / 2)^2), times a margin) - or the earliest hold at
which V* meets those windows, when that costs less energy; when none is feasible, the speed that misses the
windows by the fewest metres. On deck it checks the plan against every new report and, when the USVs can no
longer meet it, plans again (holding longer) and broadcasts. In flight - and in the decision in which it
takes off - from two decisions before the first unread USV's meeting point, it looks ahead until it is past
every meeting point: the USVs' tracks predicted from their last reports and the schedule, the radio serving
the nearest USV in range, one at a time, as the env does, with range_margin of the radio range and
read_margin of the data kept in hand for the predictions' errors. It takes, for the coming decision, the
fastest of a few speeds between V_min and V* (and the plan's), each followed by the plan's speed (or held
on: `sustain`), whose predicted energy to finish the mission - home at V* from where the last USV is read,
or on to range_out and back when one would be missed (and a failure's worth for the data left) - is within
0.5 Wh of the least: it slows down when that keeps a USV in radio range long enough to be read. Home at V*.
The battery reserve is the env's (RendezvousEnv: it turns the UAV home whatever the controller). The read
shield (agents/shield.py) asks it about another controller's speeds: the UAV's against its radio and this
look-ahead (`shield`), a USV's against its meeting point (`shield_usv`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from seaair.orchestrator.envs.actions import speed_action
from seaair.orchestrator.envs.base import missing_parameters

ON_DECK, TAKE_OFF, OUTBOUND, INBOUND = 0, 1, 2, 3  # the UAV's phases (orchestrator.envs.rendezvous)
TWO_PI = 2.0 * math.pi


class IsothermModel:
    """Closed curves rho = const of the eddy's elliptic radius, centred on its drifting centre.

    Positions on a curve are given by rho and the eccentric anomaly phi: (rho a cos phi, rho b sin phi) in
    the eddy's frame; phi grows counter-clockwise."""

    def __init__(self, centre: tuple[float, float], drift: tuple[float, float], a: float, b: float, theta: float,
                 n: int = 4096):
        self.c0, self.drift, self.a, self.b = centre, drift, a, b
        self.ct, self.st = math.cos(theta), math.sin(theta)
        self.phis = np.linspace(0.0, TWO_PI, n + 1)
        speed = np.sqrt((a * np.sin(self.phis)) ** 2 + (b * np.cos(self.phis)) ** 2)  # ds / dphi at rho = 1
        self.cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(self.phis))])
        self.perimeter = float(self.cum[-1])  # at rho = 1

    def centre(self, t: float) -> tuple[float, float]:
        return self.c0[0] + self.drift[0] * t, self.c0[1] + self.drift[1] * t

    def _frame(self, x: float, y: float, t: float) -> tuple[float, float]:
        cx, cy = self.centre(t)
        dx, dy = x - cx, y - cy
        return self.ct * dx + self.st * dy, -self.st * dx + self.ct * dy

    def locate(self, x: float, y: float, t: float) -> tuple[float, float]:
        xe, ye = self._frame(x, y, t)
        return math.hypot(xe / self.a, ye / self.b), math.atan2(ye / self.b, xe / self.a) % TWO_PI

    def point(self, rho: float, phi: float, t: float) -> tuple[float, float]:
        xe, ye = rho * self.a * math.cos(phi), rho * self.b * math.sin(phi)
        cx, cy = self.centre(t)
        return cx + self.ct * xe - self.st * ye, cy + self.st * xe + self.ct * ye

    def _C(self, phi: float) -> float:
        return float(np.interp(phi % TWO_PI, self.phis, self.cum))

    def arc(self, rho: float, phi0: float, phi1: float, direction: int) -> float:
        """Metres along the curve from phi0 to phi1, going counter-clockwise (direction 1) or clockwise."""
        d = (self._C(phi1) - self._C(phi0)) * direction
        return rho * (d % self.perimeter)

    def advance(self, rho: float, phi0: float, s: float, direction: int) -> float:
        """The anomaly s metres on from phi0 in the direction of travel."""
        if rho <= 0:
            return phi0
        c = (self._C(phi0) + direction * s / rho) % self.perimeter
        return float(np.interp(c, self.cum, self.phis))

    def advance_many(self, rho: float, phi0: float, s: np.ndarray, direction: int) -> np.ndarray:
        if rho <= 0:
            return np.full(np.shape(s), phi0)
        c = (self._C(phi0) + direction * np.asarray(s) / rho) % self.perimeter
        return np.interp(c, self.cum, self.phis)

    def points(self, rho: float, phis: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xe, ye = rho * self.a * np.cos(phis), rho * self.b * np.sin(phis)
        cx, cy = self.c0[0] + self.drift[0] * times, self.c0[1] + self.drift[1] * times
        return cx + self.ct * xe - self.st * ye, cy + self.st * xe + self.ct * ye

    def crossings(self, rho: float, origin: tuple[float, float], heading: float, t: float) -> list[float]:
        """Along-course distances s >= 0 at which the course line meets the curve rho (sorted); when it
        misses, the point of the line nearest the curve (in elliptic radius)."""
        qx, qy = self._frame(origin[0], origin[1], t)
        ux, uy = math.cos(heading), math.sin(heading)
        wx, wy = self.ct * ux + self.st * uy, -self.st * ux + self.ct * uy
        A = (wx / self.a) ** 2 + (wy / self.b) ** 2
        B = 2.0 * (qx * wx / self.a**2 + qy * wy / self.b**2)
        C = (qx / self.a) ** 2 + (qy / self.b) ** 2 - rho**2
        disc = B * B - 4.0 * A * C
        if disc < 0:
            return [max(0.0, -B / (2.0 * A))]
        r = math.sqrt(disc)
        roots = sorted(s for s in ((-B - r) / (2.0 * A), (-B + r) / (2.0 * A)) if s >= 0.0)
        return roots or [max(0.0, -B / (2.0 * A))]


@dataclass
class Meeting:
    """Where and when a USV meets the UAV: the along-course distance s, the point's anomaly, the arc to it
    from the USV (negative just after passing it) and the UAV's pass time."""

    s: float
    phi: float
    arc: float
    t_pass: float
    leg: str  # "out" or "back"


class SchedulePlanner:
    name = "planner"

    def __init__(self, slack_margin: float = 0.5, current_gain: float = 0.3, dt: float = 5.0, progress: float = 0.95,
                 hold_step: float = 60.0, range_margin: float = 0.05, read_margin: float = 0.05, lead: float = 1.0,
                 sustain: bool = False, tolerance: float = 0.5):
        self.slack_margin = slack_margin  # of the radio half-chord a USV may count on
        self.current_gain = current_gain  # EMA weight of each new along-track current measurement
        self.dt = dt  # time step of the UAV's look-ahead [s]
        self.progress = progress  # of its top speed a USV is counted on to make good along its isotherm
        self.hold_step = hold_step  # resolution of the take-off time when the plan holds it [s]
        self.range_margin = range_margin  # of d_max the look-ahead keeps in hand for its predicted USV tracks
        self.read_margin = read_margin  # of the data left the look-ahead wants to have time to spare for
        self.lead = lead  # of d_max before its meeting point the UAV is when a USV aims to be there
        # sustain: each slower speed also tried held on after this decision, not only back to the plan's (flights
        # 1-2 % shorter, 0.1-0.3 % more energy); tolerance [Wh]: the fastest speed this close to the least energy
        self.sustain, self.tolerance = sustain, tolerance

    # ---- what is known before the mission ----

    def reset(self, env: Any) -> None:
        self.env = env
        with missing_parameters():  # all that the plan needs and a partner FMU lacks, in one error
            p = self.plan = env.plan()
            # the eddy's shape and drift as the run sees them (the scenario's values, else the FMU's start values)
            eddy = {n: float(env.start_value(env.eddy, n, "the planner's isotherm model"))
                    for n in ("a", "b", "theta", "drift_u", "drift_v")}
            self.a_max = float(env.start_value(p["uav"], "a_max", "the planner's acceleration model"))
            self.m, self.eta = (float(env.start_value(p["uav"], n, "the planner's acceleration energy"))
                                for n in ("m", "eta"))
        self.model = IsothermModel(tuple(p["eddy_centre"]), (eddy["drift_u"], eddy["drift_v"]), eddy["a"], eddy["b"],
                                   eddy["theta"])
        self.V_min, self.V_max = p["V_limits"]
        self.V_star = float(np.clip((p["c2"] / p["c1"]) ** 0.25, self.V_min, self.V_max))
        self.t_launch = p["launch_time"]  # the planned take-off: launch_time, or later when the plan holds it
        self.t_out = p["launch_time"] + p["t_vtol"]  # wing-borne, at V_min
        self.T = p["control_period"]
        self.latency = 0.0 if env.settings.comms == "ideal" else self.T
        self.V_plan: float | None = None  # the UAV's plan, once decided
        self.sent_at = math.inf  # when it was (last) broadcast
        self.broadcasts: list[tuple[float, float, float]] = []  # (sent at, V, t_out): the plans the USVs hear
        self._checked: tuple | None = None  # the reports the plan was last checked against, on deck
        self._strict = False  # the plan meets the strict windows (`choose_plan`)
        self.prev: dict[str, tuple[float, float, float, str]] = {}  # USV: (t, arc, U, meeting key)
        self.current: dict[str, float] = {}
        self.last_V: float | None = None
        self.lookahead: tuple | None = None  # this decision's look-ahead, while it looks ahead (uav_speed)
        self.costs: dict[float, tuple[float, int]] = {}  # its (energy, USVs unread) per candidate speed
        self.waiting: dict[str, bool] = {}  # USV: at or past its meeting point this decision (usv_speed)

    # ---- the UAV's flight as planned ----

    def pass_time(self, s: float, V: float, t_out: float | None = None) -> float:
        """When the UAV, wing-borne at t_out (the plan's) at V_min, then accelerating to V, reaches along-course s."""
        t_out = self.t_out if t_out is None else t_out
        t_acc = max(0.0, V - self.V_min) / self.a_max
        d_acc = 0.5 * (self.V_min + V) * t_acc
        if s <= d_acc:
            return t_out + s / max(0.5 * (self.V_min + V), 1e-6)
        return t_out + t_acc + (s - d_acc) / V

    def return_pass_time(self, s: float, V: float, t_out: float | None = None) -> float:
        """The UAV's pass at s on the way home if it flies on to range_out (homeward at V*)."""
        R = self.plan["range_out"]
        return self.pass_time(R, V, t_out) + (R - s) / self.V_star

    def known_plan(self, t: float) -> tuple[float, float]:
        """The UAV's planned speed and wing-borne time as the USVs know them at t: the last broadcast that has
        arrived, else best-range speed from launch_time."""
        known = (self.V_star, self.plan["launch_time"] + self.plan["t_vtol"])
        for sent, V, t_out in self.broadcasts:
            if t >= sent + self.latency - 1e-9:
                known = (V, t_out)
        return known

    def known_V(self, t: float) -> float:
        """The UAV's planned speed as the USVs know it at t."""
        return self.known_plan(t)[0]

    def slack(self, V: float) -> float:
        d, L = self.plan["d_max"], self.plan["link_time"]
        return self.slack_margin * math.sqrt(max(d * d - (0.5 * V * L) ** 2, 0.0))

    # ---- a USV's meeting point ----

    def meeting(self, u: str, x: float, y: float, t: float, V: float,
                t_out: float | None = None) -> tuple[float, Meeting]:
        """The USV's elliptic radius and its meeting with the UAV flying at V from t_out (the plan's), as known
        at t: the first crossing of its isotherm with the course (nearest the mother ship) that it can reach in
        time, else the first one."""
        m, d = self.model, self.plan["direction"][u]
        hi = self.plan["usv_limits"][u][1]
        origin, course = self.plan["course_origin"], self.plan["course"]
        rho, phi = m.locate(x, y, t)
        lap = rho * m.perimeter
        options = []
        for k, s in enumerate(m.crossings(rho, origin, course, self.pass_time(0.0, V, t_out))):
            crossings = m.crossings(rho, origin, course, self.pass_time(s, V, t_out))  # the centre at the pass
            s = crossings[min(k, len(crossings) - 1)]
            t_pass = self.pass_time(s, V, t_out)
            px, py = origin[0] + s * math.cos(course), origin[1] + s * math.sin(course)
            phi_c = m.locate(px, py, t_pass)[1]
            arc = m.arc(rho, phi, phi_c, d)
            if arc > lap - 2.0 * self.plan["d_max"]:
                arc -= lap  # just past the crossing
            leg = "out"
            if t > t_pass + self.plan["d_max"] / V and arc > 0:  # late: the UAV has gone by
                t_pass, leg = self.return_pass_time(s, V, t_out), "back"
            options.append(Meeting(s, phi_c, arc, t_pass, leg))
        for mt in options:
            if mt.leg == "out" and mt.arc - self.slack(V) <= hi * max(mt.t_pass - t, 0.0):
                return rho, mt
        return rho, options[0]

    def arrive_by(self, mt: Meeting, V: float, t_out: float | None = None) -> float:
        """When a USV aims to be at its meeting point: as the UAV comes within radio range of it on the way out
        (d_max before it), so that it is read as soon as it can be; at the pass on the way back."""
        if mt.leg != "out":
            return mt.t_pass
        return self.pass_time(max(mt.s - self.lead * self.plan["d_max"], 0.0), V, t_out)

    def usv_speed(self, u: str, state: dict, t: float) -> float:
        lo, hi = self.plan["usv_limits"][u]
        V, t_out = self.known_plan(t)
        _, mt = self.meeting(u, state["x"], state["y"], t, V, t_out)
        key = f"{mt.leg}{mt.s:.0f}"
        prev = self.prev.get(u)
        if prev is not None and t > prev[0]:
            t0, arc0, U0, key0 = prev
            if abs(mt.arc - arc0) < 5.0 * hi * (t - t0) and key0[:3] == key[:3]:
                c = (arc0 - mt.arc) / (t - t0) - 0.5 * (U0 + state["U"])
                g = self.current_gain
                self.current[u] = float(np.clip((1 - g) * self.current.get(u, c) + g * c, -1.5, 1.5))
        self.prev[u] = (t, mt.arc, state["U"], key)
        c = self.current.get(u, 0.0)
        left = self.arrive_by(mt, V, t_out) - t
        self.waiting[u] = mt.arc <= 0.0
        if mt.arc <= 0.0:
            return lo  # at or past the meeting point: wait as slowly as we can
        if left <= 0.0:
            return hi
        return float(np.clip(mt.arc / left - c, lo, hi))

    # ---- the UAV's plan ----

    @staticmethod
    def _known(rep: Any) -> bool:
        return rep is not None and math.isfinite(rep.x) and math.isfinite(rep.y)

    def predicted_track(self, u: str, rep: Any, V: float, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """A USV's positions at `times`, predicted from its last report as the UAV knows it: along its
        modelled isotherm at the ground speed that keeps the schedule (clipped to its limits), then as
        slowly as it can once at the meeting point. Also the meeting's along-course distance."""
        m, d = self.model, self.plan["direction"][u]
        lo, hi = self.plan["usv_limits"][u]
        rho, phi = m.locate(rep.x, rep.y, rep.time)
        _, mt = self.meeting(u, rep.x, rep.y, rep.time, V)
        left = self.arrive_by(mt, V) - rep.time
        arc = max(mt.arc, 0.0)
        v = hi if left <= 0 else (float(np.clip(arc / left, lo, hi)) if arc > 0 else lo)
        dt = np.maximum(times - rep.time, 0.0)
        t_arrive = arc / v
        s = np.where(dt <= t_arrive, v * dt, arc + lo * (dt - t_arrive))
        phis = m.advance_many(rho, phi, s, d)
        xs, ys = m.points(rho, phis, times)
        return xs, ys, mt.s

    def violation(self, t: float, knowledge: dict, V: float, t_out: float, strict: bool = False) -> float:
        """How far [m] the USVs miss their windows for a pass at constant V from t_out: a USV is counted on to
        make good `progress` of its top speed along its isotherm (the weave of its heading loop, a current
        against it), and to be within the slack of its meeting point at the pass - `strict`: at its meeting
        point by the time the UAV comes within radio range of it, so that the UAV reads it as it arrives."""
        viol, p_d = 0.0, self.plan["d_max"]
        for u in self.plan["usvs"]:
            rep = knowledge.get(u)
            if not self._known(rep):
                continue
            lo, hi = self.plan["usv_limits"][u]
            _, mt = self.meeting(u, rep.x, rep.y, rep.time, V, t_out)
            arc = mt.arc - rep.speed * max(0.0, t - rep.time)  # where it is now, roughly
            need = mt.t_pass - t
            sl = self.slack(V)
            if strict:
                early = arc / (hi * self.progress) - (self.pass_time(max(mt.s - self.lead * p_d, 0.0), V, t_out) - t)
            else:
                early = (arc - sl) / (hi * self.progress) - need  # > 0: cannot get near enough by the pass
            late = need - (arc + sl) / max(lo, 1e-6)  # > 0: cannot help passing it too early
            viol += max(0.0, early) * hi + max(0.0, late) * lo
        return viol

    def choose_speed(self, t: float, knowledge: dict, t_out: float | None = None) -> tuple[float, float]:
        """The feasible constant speed nearest V* such that every USV can be in radio reach at the pass (from
        t_out, the plan's), and its violation [m] (0: feasible; else the least there is)."""
        t_out = self.t_out if t_out is None else t_out
        Vs = np.linspace(self.V_min, self.V_max, int(round((self.V_max - self.V_min) / 0.05)) + 1)
        if Vs.size == 0:
            return self.V_star, self.violation(t, knowledge, self.V_star, t_out)
        viol = np.array([self.violation(t, knowledge, float(V), t_out) for V in Vs])
        best = viol.min()
        ok = np.flatnonzero(viol <= best + 1.0)
        k = ok[np.argmin(np.abs(Vs[ok] - self.V_star))]
        return float(Vs[k]), float(viol[k])

    def _outbound_energy(self, V: float, s: float) -> float:
        """Energy [Wh] of the way out to s at V (from V_min) and home at V*: what a plan's speed costs."""
        acc = self.m * max(V * V - self.V_min**2, 0.0) / 2.0 / self.eta / 3600.0
        return s * (self._power(V) / V + self._power(self.V_star) / self.V_star) / 3600.0 + acc

    def choose_plan(self, t: float, knowledge: dict, earliest: float) -> tuple[float, float]:
        """The take-off time (from `earliest`, within the hold the mission allows) and speed of the plan.

        The UAV cannot loiter once it flies (V >= V_min, one turn back), so the time the USVs still need is
        spent on deck, where it costs the UAV nothing: the earliest take-off at which every USV can be at its
        meeting point when the UAV, at V*, comes within radio range of it (the `strict` windows: it is read
        as soon as it can be, the shortest flight). If no hold allows that, the speed nearest V* that meets
        the windows (a USV within the slack of its meeting point at the pass) at `earliest`, or the earliest
        hold at which V* meets them when that costs less energy or nothing meets them at `earliest`."""
        p, t_vtol = self.plan, self.plan["t_vtol"]
        last = min(p["launch_time"] + p.get("launch_hold_max", 0.0), p.get("duration", math.inf))
        s_far = max((self.meeting(u, r.x, r.y, r.time, self.V_star, earliest + t_vtol)[1].s
                     for u in p["usvs"] if self._known(r := knowledge.get(u))), default=0.0)
        # the round trip to the farthest meeting point at V* must fit in the episode, with a decision to spare
        last = min(last, p.get("duration", math.inf) - t_vtol * 2 - 2.0 * s_far / self.V_star - 2.0 * self.T)
        holds = [earliest + k * self.hold_step for k in range(int(max(last - earliest, 0.0) // self.hold_step) + 1)]
        if last > earliest:
            for TL in holds:
                if self.violation(t, knowledge, self.V_star, TL + t_vtol, strict=True) <= 1.0:
                    self._strict = True
                    return TL, self.V_star
        self._strict = False
        V0, viol0 = self.choose_speed(t, knowledge, earliest + t_vtol)
        if viol0 <= 1.0 and abs(V0 - self.V_star) < 0.025:
            return earliest, V0
        for TL in holds[1:]:
            if self.violation(t, knowledge, self.V_star, TL + t_vtol) <= 1.0:
                if viol0 > 1.0 or self._outbound_energy(self.V_star, s_far) < self._outbound_energy(V0, s_far):
                    return TL, self.V_star
                break
        return earliest, V0

    def _hold(self, until: float) -> float:
        """Put the take-off off until `until` (as far as the env allows); the launch time now in force."""
        hold = getattr(self.env, "hold_launch", None)
        if hold is not None:
            self.t_launch = hold(until)
            self.t_out = self.t_launch + self.plan["t_vtol"]
        return self.t_launch

    def _broadcast(self, t: float, t_launch: float, V: float) -> None:
        self.t_launch, self.t_out, self.V_plan, self.sent_at = t_launch, t_launch + self.plan["t_vtol"], V, t
        self._hold(t_launch)
        self.broadcasts.append((t, V, self.t_out))

    # ---- the UAV in flight ----

    def _power(self, V: float) -> float:
        return self.plan["c1"] * V**3 + self.plan["c2"] / V

    def _simulate(self, times: np.ndarray, along0: float, V_now: float, V_after: float, tracks: dict,
                  bits: dict, s_last: float, t_switch: float) -> tuple[float, int]:
        """Predicted energy [Wh] to finish the mission, and how many USVs stay unread: this decision (to
        t_switch) at V_now, then V_after,
        reading the USVs on their predicted tracks one at a time (the nearest in range first, as the radio
        does), with range_margin of the radio range and read_margin of the data in hand for the tracks'
        errors; home at V* from where the last one is read. A USV still unread once the UAV is past every
        meeting point costs the trip on to range_out and back, and a failure's worth besides."""
        p = self.plan
        dt = times[1] - times[0]
        V = np.where(times[1:] <= t_switch + 1e-9, V_now, V_after)
        along = along0 + np.concatenate([[0.0], np.cumsum(V * dt)])
        ox, oy = p["course_origin"]
        x, y = ox + along * math.cos(p["course"]), oy + along * math.sin(p["course"])
        names = list(tracks)
        dist = np.array([np.hypot(tracks[u][0] - x, tracks[u][1] - y) for u in names])
        in_range = dist <= p["d_max"] * (1.0 - self.range_margin)
        left = np.array([bits[u] * (1.0 + self.read_margin) for u in names], dtype=float)
        need = np.maximum(left, 1.0)
        step_bits = float(self.env.settings.link_rate) * dt
        k_end = len(times) - 1
        for k in range(1, len(times)):
            cand = np.flatnonzero(in_range[:, k] & (left > 0))
            if cand.size:
                j = cand[np.argmin(dist[cand, k])]
                left[j] = max(0.0, left[j] - step_bits)
                if not np.any(left > 0):
                    k_end = k
                    break
            if along[k] > min(s_last + p["d_max"], p["range_out"]):
                k_end = k
                break
        e_star = self._power(self.V_star) / self.V_star / 3600.0  # Wh per metre at best range
        E = float(np.sum([self._power(v) for v in V[:k_end]]) * dt / 3600.0)
        if V_after > V_now:
            E += self.m * (V_after**2 - V_now**2) / 2.0 / self.eta / 3600.0
        unread = int(np.sum(left > 0))
        E += along[k_end] * e_star  # home from here
        if unread:  # (a failure's worth for each USV, in proportion to the data it would still hold)
            E += 2.0 * max(p["range_out"] - along[k_end], 0.0) * e_star + 100.0 * float(np.sum(left / need))
        return E, unread

    def uav_speed(self, t: float, info: dict, live: set[str]) -> float:
        self.lookahead = None
        st = info["state"]
        knowledge = info["knowledge"]
        on_deck = st["phase"] == ON_DECK and not self.env.aircraft.launched  # (its own launch command not given)
        if self.V_plan is None:
            known = all(self._known(knowledge.get(u)) for u in self.plan["usvs"])
            if known or t >= self.t_launch - self.T:
                wait = t + self.T + self.hold_step  # (on deck at the next decision: the launch comes at a step)
                if on_deck and not known and self._hold(wait) > wait - 1e-9:
                    pass  # a USV not yet heard of: wait on deck for its report
                elif on_deck:
                    self._broadcast(t, *self.choose_plan(t, knowledge, self.t_launch))
                else:  # (no report in time) flying already: the speed alone
                    self._broadcast(t, self.t_launch, self.choose_speed(t, knowledge)[0])
        elif on_deck:  # a plan that the USVs' latest reports say they cannot meet is put off
            seen = tuple(getattr(knowledge.get(u), "time", None) for u in self.plan["usvs"])
            if seen != self._checked:
                self._checked = seen
                if self.violation(t, knowledge, self.V_plan, self.t_out, strict=self._strict) > 1.0:
                    t_launch, V = self.choose_plan(t, knowledge, self.t_launch)
                    if (t_launch, V) != (self.t_launch, self.V_plan):
                        self._broadcast(t, t_launch, V)
        V_plan = self.V_plan if self.V_plan is not None else self.V_star
        unread = [u for u in self.plan["usvs"] if u in live]
        # the decision in which it takes off: its speed out from the deck to the decision's end is looked ahead too
        taking_off = st["phase"] in (ON_DECK, TAKE_OFF) and self.t_out < t + self.T
        if not unread or (st["phase"] != OUTBOUND and not taking_off):
            return V_plan if st["phase"] in (ON_DECK, TAKE_OFF) else self.V_star
        t_switch = t + self.T
        ox, oy = self.plan["course_origin"]
        along = (st["x"] - ox) * math.cos(self.plan["course"]) + (st["y"] - oy) * math.sin(self.plan["course"])
        if taking_off:
            t, along = max(t, self.t_out), 0.0
        reports = {u: knowledge.get(u) for u in unread if self._known(knowledge.get(u))}
        if not reports:
            return V_plan
        # far enough for every meeting point and the radio range beyond it, at the slowest speed
        s_meet = {u: self.meeting(u, r.x, r.y, r.time, V_plan)[1].s for u, r in reports.items()}
        s_last = max(s_meet.values())
        if min(s_meet.values()) - self.plan["d_max"] - along > 2.0 * V_plan * self.T:
            return V_plan  # nobody within reach for two decisions yet: keep to the plan
        span = (min(s_last + self.plan["d_max"], self.plan["range_out"]) - along) / self.V_min
        times = t + np.arange(0.0, max(span, self.T) + self.dt, self.dt)
        tracks = {}
        for u, rep in reports.items():
            xs, ys, _ = self.predicted_track(u, rep, V_plan, times)
            tracks[u] = (xs, ys)
        bits = {u: self.env.link.bits_left[u] for u in reports}  # what the UAV's own radio has yet to receive
        candidates = sorted({V_plan, self.V_star, *np.linspace(self.V_min, V_plan, 5).tolist()}, reverse=True)
        # each speed for this decision, then back to the plan's (or, sustain, on at the same: slowing for longer)
        self.lookahead = (times, along, tracks, bits, s_last, t_switch, V_plan)
        self.costs = {V: self._finish(V) for V in candidates}  # (the shield reuses the chosen speed's)
        best = min(c[0] for c in self.costs.values())
        for V, c in self.costs.items():  # the fastest candidate within 0.5 Wh of the best
            if c[0] <= best + self.tolerance:
                return float(V)
        return V_plan

    def _finish(self, V: float) -> tuple[float, int]:
        """The look-ahead's (energy, USVs unread) for V this decision, then the plan's speed (or held on)."""
        times, along, tracks, bits, s_last, t_switch, V_plan = self.lookahead
        return min(self._simulate(times, along, V, V_after, tracks, bits, s_last, t_switch)
                   for V_after in ({V_plan, V} if self.sustain else {V_plan}))

    def shield(self, V: float) -> float:
        """A read shield round another controller's UAV speed V for this decision (agents/shield.py): the
        planner's own speed instead when V is faster while the UAV's radio is reading a USV (the predicted
        tracks are off by hundreds of metres with BeiDou reports many minutes old, and a read that runs out of
        range a few seconds short is lost), or when this decision's look-ahead predicts that V leaves more USVs
        unread than the planner's speed. Outside the look-ahead (nobody within reach yet, or all read), V."""
        if self.lookahead is None or self.last_V is None:
            return V
        if V > self.last_V and self.env.link.active is not None:
            return self.last_V
        mine = self.costs.get(self.last_V) or self._finish(self.last_V)
        return V if self._finish(V)[1] <= mine[1] else self.last_V

    def shield_usv(self, u: str, U: float) -> float:
        """The read shield round another controller's speed U for USV u this decision: a USV at or past its
        meeting point waits as slowly as it can, as the planner's does (faster, it leaves the UAV's course
        before the UAV comes: "planner + 0.25" on rendezvous-eddy-random lost 5 of 100 draws so); else U."""
        lo = self.plan["usv_limits"][u][0]
        return lo if self.waiting.get(u, False) and U > lo else U

    # ---- the policy ----

    def act(self, observations, infos):
        t = self.env.master.time
        out = {}
        live = set(observations)
        for a in observations:
            if a == self.plan["uav"]:
                V = self.uav_speed(t, infos[a], live)
                self.last_V = V
                out[a] = np.array([speed_action(V, self.V_min, self.V_max)], dtype=np.float32)
            else:
                U = self.usv_speed(a, infos[a]["state"], t)
                out[a] = np.array([speed_action(U, *self.plan["usv_limits"][a])], dtype=np.float32)
        return out
