"""The mission-2 schedule planner: every agent's speed, with the headings left to the contour tracker
(`HybridPolicy(ContourTracker(), SchedulePlanner())`, i.e. `--policy planner`).

What each agent knows: the mission plan of `env.plan()` (launch time, the UAV's course, speed limits,
radio range and link time, the USVs' directions and the eddy centre) and the eddy's shape and drift from
the scenario (satellite knowledge: a, b, theta, drift); its own state exactly (infos[agent]["state"]);
the others only through their BeiDou reports (infos[agent]["knowledge"]), and the UAV's broadcast. The
UAV also knows what its own radio has received (env.link), and everyone reads the clock.

Each USV's isotherm is modelled as the ellipse of the eddy's shape, centred on the (drifting) eddy
centre, through the USV's position: rho = const of the elliptic radius. Where that ellipse crosses the
UAV's course is the USV's meeting point - the first crossing from the mother ship that it can reach in
time, else the first - and the arc to it in the USV's direction of travel and the UAV's pass time there,

    t_pass(s, V) = launch_time + t_vtol + t_acc + (s - d_acc) / V      (d_acc, t_acc: from V_min to V)

fix the USV's speed:  U_cmd = clip(arc / (t_pass - t) - c, U_min, U_max), with c the along-track current
(and the weave's loss) that the USV measures as its own ground progress along the modelled isotherm
between decisions less its speed through water. At or past its meeting point a USV waits at U_min; one
that is late (the UAV has gone by) aims at the UAV's return pass from range_out.

The UAV decides its plan once, at the first decision at which it has a report from every USV (at the
latest one decision before launch), and broadcasts it (a BeiDou short message: the USVs use it from the
next decision; until then they assume best-range speed). It flies at best-range speed V* = (c2 / c1)^(1/4),
clipped to [V_min, V_max], unless a window forces otherwise: it takes the feasible speed nearest V* such
that the UAV's pass lies, for every USV, inside the window [(arc - slack) / U_max, (arc + slack) / U_min],
where slack is how far from the crossing a USV may be and still be read during the pass (the half-chord
of the radio circle left after the link time, sqrt(d_max^2 - (V link_time / 2)^2), times a margin); when
none is feasible, the speed that misses the windows by the fewest metres. In flight, from two decisions
before the first unread USV's meeting point, it looks ahead until it is past every meeting point: the
USVs' tracks predicted from their last reports and the schedule, the radio serving the nearest USV in
range, one at a time, as the env does. It takes, for the coming decision, the fastest of a few speeds
between V_min and V* (and the plan's) whose predicted energy to finish the mission - home at V* from
where the last USV is read, or on to range_out and back when one would be missed - is within 0.5 Wh of
the least: it slows down when that keeps a USV in radio range long enough to be read. Home at V*.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from seaair.orchestrator.envs.actions import speed_action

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

    def __init__(self, slack_margin: float = 0.5, current_gain: float = 0.3, dt: float = 5.0):
        self.slack_margin = slack_margin  # of the radio half-chord a USV may count on
        self.current_gain = current_gain  # EMA weight of each new along-track current measurement
        self.dt = dt  # time step of the UAV's look-ahead [s]

    # ---- what is known before the mission ----

    def reset(self, env: Any) -> None:
        self.env = env
        p = self.plan = env.plan()
        # the eddy's shape and drift as the run sees them (the scenario's values, else the FMU's start values)
        eddy = {n: float(env.start_value(env.eddy, n, "the planner's isotherm model"))
                for n in ("a", "b", "theta", "drift_u", "drift_v")}
        self.model = IsothermModel(tuple(p["eddy_centre"]), (eddy["drift_u"], eddy["drift_v"]), eddy["a"], eddy["b"],
                                   eddy["theta"])
        self.V_min, self.V_max = p["V_limits"]
        self.V_star = float(np.clip((p["c2"] / p["c1"]) ** 0.25, self.V_min, self.V_max))
        self.a_max = float(env.start_value(p["uav"], "a_max", "the planner's acceleration model"))
        self.m, self.eta = (float(env.start_value(p["uav"], n, "the planner's acceleration energy"))
                            for n in ("m", "eta"))
        self.t_out = p["launch_time"] + p["t_vtol"]  # wing-borne, at V_min
        self.T = p["control_period"]
        self.latency = 0.0 if env.settings.comms == "ideal" else self.T
        self.V_plan: float | None = None  # the UAV's plan, once decided
        self.sent_at = math.inf  # when it was broadcast
        self.prev: dict[str, tuple[float, float, float, str]] = {}  # USV: (t, arc, U, meeting key)
        self.current: dict[str, float] = {}
        self.last_V: float | None = None

    # ---- the UAV's flight as planned ----

    def pass_time(self, s: float, V: float) -> float:
        """When the UAV, wing-borne at t_out at V_min and then accelerating to V, reaches along-course s."""
        t_acc = max(0.0, V - self.V_min) / self.a_max
        d_acc = 0.5 * (self.V_min + V) * t_acc
        if s <= d_acc:
            return self.t_out + s / max(0.5 * (self.V_min + V), 1e-6)
        return self.t_out + t_acc + (s - d_acc) / V

    def return_pass_time(self, s: float, V: float) -> float:
        """The UAV's pass at s on the way home if it flies on to range_out (homeward at V*)."""
        R = self.plan["range_out"]
        return self.pass_time(R, V) + (R - s) / self.V_star

    def known_V(self, t: float) -> float:
        """The UAV's planned speed as the USVs know it at t."""
        return self.V_plan if (self.V_plan is not None and t >= self.sent_at + self.latency - 1e-9) else self.V_star

    def slack(self, V: float) -> float:
        d, L = self.plan["d_max"], self.plan["link_time"]
        return self.slack_margin * math.sqrt(max(d * d - (0.5 * V * L) ** 2, 0.0))

    # ---- a USV's meeting point ----

    def meeting(self, u: str, x: float, y: float, t: float, V: float) -> tuple[float, Meeting]:
        """The USV's elliptic radius and its meeting with the UAV, as it knows the plan at t: the first
        crossing of its isotherm with the course (nearest the mother ship) that it can reach in time, else
        the first one."""
        m, d = self.model, self.plan["direction"][u]
        hi = self.plan["usv_limits"][u][1]
        origin, course = self.plan["course_origin"], self.plan["course"]
        rho, phi = m.locate(x, y, t)
        lap = rho * m.perimeter
        options = []
        for k, s in enumerate(m.crossings(rho, origin, course, self.pass_time(0.0, V))):
            crossings = m.crossings(rho, origin, course, self.pass_time(s, V))  # the centre at the pass
            s = crossings[min(k, len(crossings) - 1)]
            t_pass = self.pass_time(s, V)
            px, py = origin[0] + s * math.cos(course), origin[1] + s * math.sin(course)
            phi_c = m.locate(px, py, t_pass)[1]
            arc = m.arc(rho, phi, phi_c, d)
            if arc > lap - 2.0 * self.plan["d_max"]:
                arc -= lap  # just past the crossing
            leg = "out"
            if t > t_pass + self.plan["d_max"] / V and arc > 0:  # late: the UAV has gone by
                t_pass, leg = self.return_pass_time(s, V), "back"
            options.append(Meeting(s, phi_c, arc, t_pass, leg))
        for mt in options:
            if mt.leg == "out" and mt.arc - self.slack(V) <= hi * max(mt.t_pass - t, 0.0):
                return rho, mt
        return rho, options[0]

    def usv_speed(self, u: str, state: dict, t: float) -> float:
        lo, hi = self.plan["usv_limits"][u]
        V = self.known_V(t)
        _, mt = self.meeting(u, state["x"], state["y"], t, V)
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
        left = mt.t_pass - t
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
        left = mt.t_pass - rep.time
        arc = max(mt.arc, 0.0)
        v = hi if left <= 0 else (float(np.clip(arc / left, lo, hi)) if arc > 0 else lo)
        dt = np.maximum(times - rep.time, 0.0)
        t_arrive = arc / v
        s = np.where(dt <= t_arrive, v * dt, arc + lo * (dt - t_arrive))
        phis = m.advance_many(rho, phi, s, d)
        xs, ys = m.points(rho, phis, times)
        return xs, ys, mt.s

    def choose_speed(self, t: float, knowledge: dict) -> float:
        """The feasible constant speed nearest V* such that every USV can be in radio reach at the pass."""
        Vs = np.linspace(self.V_min, self.V_max, int(round((self.V_max - self.V_min) / 0.05)) + 1)
        if Vs.size == 0:
            return self.V_star
        viol = np.zeros(Vs.size)
        for u in self.plan["usvs"]:
            rep = knowledge.get(u)
            if not self._known(rep):
                continue
            lo, hi = self.plan["usv_limits"][u]
            for k, V in enumerate(Vs):
                _, mt = self.meeting(u, rep.x, rep.y, rep.time, V)
                arc = mt.arc - rep.speed * max(0.0, t - rep.time)  # where it is now, roughly
                need = mt.t_pass - t
                sl = self.slack(V)
                early = (arc - sl) / hi - need  # > 0: cannot get near enough by the pass
                late = need - (arc + sl) / max(lo, 1e-6)  # > 0: cannot help passing it too early
                viol[k] += max(0.0, early) * hi + max(0.0, late) * lo
        best = viol.min()
        ok = np.flatnonzero(viol <= best + 1.0)
        return float(Vs[ok[np.argmin(np.abs(Vs[ok] - self.V_star))]])

    # ---- the UAV in flight ----

    def _power(self, V: float) -> float:
        return self.plan["c1"] * V**3 + self.plan["c2"] / V

    def _simulate(self, times: np.ndarray, along0: float, V_now: float, V_after: float, tracks: dict,
                  bits: dict, s_last: float) -> float:
        """Predicted energy [Wh] to finish the mission: this decision at V_now, then V_after, reading the
        USVs on their predicted tracks one at a time (the nearest in range first, as the radio does); home
        at V* from where the last one is read. A USV still unread once the UAV is past every meeting point
        costs the trip on to range_out and back, and a failure's worth besides."""
        p = self.plan
        dt = times[1] - times[0]
        V = np.where(times[1:] <= times[0] + self.T + 1e-9, V_now, V_after)
        along = along0 + np.concatenate([[0.0], np.cumsum(V * dt)])
        ox, oy = p["course_origin"]
        x, y = ox + along * math.cos(p["course"]), oy + along * math.sin(p["course"])
        names = list(tracks)
        dist = np.array([np.hypot(tracks[u][0] - x, tracks[u][1] - y) for u in names])
        in_range = dist <= p["d_max"]
        left = np.array([bits[u] for u in names], dtype=float)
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
        if unread:
            E += 2.0 * max(p["range_out"] - along[k_end], 0.0) * e_star + 100.0 * unread
        return E

    def uav_speed(self, t: float, info: dict, live: set[str]) -> float:
        st = info["state"]
        knowledge = info["knowledge"]
        if self.V_plan is None:
            known = all(self._known(knowledge.get(u)) for u in self.plan["usvs"])
            if known or t >= self.plan["launch_time"] - self.T:
                self.V_plan = self.choose_speed(t, knowledge)
                self.sent_at = t
        V_plan = self.V_plan if self.V_plan is not None else self.V_star
        unread = [u for u in self.plan["usvs"] if u in live]
        if st["phase"] != OUTBOUND or not unread:
            return V_plan if st["phase"] in (ON_DECK, TAKE_OFF) else self.V_star
        ox, oy = self.plan["course_origin"]
        along = (st["x"] - ox) * math.cos(self.plan["course"]) + (st["y"] - oy) * math.sin(self.plan["course"])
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
        costs = [self._simulate(times, along, V, V_plan, tracks, bits, s_last) for V in candidates]
        best = min(costs)
        for V, c in zip(candidates, costs):  # the fastest candidate within 0.5 Wh of the best
            if c <= best + 0.5:
                return float(V)
        return V_plan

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
