"""Communication between far-apart agents: BeiDou short messages, and the UAV-USV data link.

A BeiDou report is packed into real bytes (at most `beidou_bytes`, 70 by default: the paper's link
carries 77 bytes a minute) and decoded by the receivers, so what agents learn is quantized as it would
be. Agent k reports every `period` seconds at offset k * period / n, so reports do not collide.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from ..families import unit_draw

# agent index, time [s], x, y [m], speed [cm/s], phase, state of charge [%], data left [%]
REPORT = struct.Struct("<BIffHBBB")
SOC_UNKNOWN = 255  # the charge byte of a vehicle whose FMU reports no state of charge


@dataclass(frozen=True)
class Report:
    agent: int
    time: float
    x: float
    y: float
    speed: float
    phase: int
    soc: float
    data_left: float


def encode(r: Report, limit: int = 70) -> bytes:
    data = REPORT.pack(r.agent, int(round(r.time)), r.x, r.y, int(min(max(r.speed, 0.0), 655.35) * 100 + 0.5),
                       int(r.phase) & 0xFF,
                       SOC_UNKNOWN if math.isnan(r.soc) else int(round(min(max(r.soc, 0.0), 1.0) * 100)),
                       int(round(min(max(r.data_left, 0.0), 1.0) * 100)))
    if len(data) > limit:
        raise ValueError(f"a report of {len(data)} bytes does not fit a {limit}-byte BeiDou message")
    return data


def decode(data: bytes) -> Report:
    agent, t, x, y, cms, phase, soc, left = REPORT.unpack(data)
    return Report(agent, float(t), float(x), float(y), cms / 100.0, phase,
                  math.nan if soc == SOC_UNKNOWN else soc / 100.0, left / 100.0)


class BeidouSchedule:
    """When each of n agents sends its reports."""

    def __init__(self, n: int, period: float):
        self.n, self.period = n, period
        self._episode_key: tuple | None = None
        self._episode_due = np.zeros(0, dtype=bool)

    def due(self, k: int, t_prev: float, t: float) -> bool:
        """Whether agent k sends a report in (t_prev, t], or at t = 0."""
        offset = k * self.period / self.n
        if t_prev < 0:
            return t >= offset
        i_prev = math.floor((t_prev - offset) / self.period)
        i_now = math.floor((t - offset) / self.period)
        return i_now > i_prev and t >= offset

    def due_after_tick(self, start: float, step: float, ticks: int, tick: int, n: int) -> np.ndarray:
        """`due_between(t(tick), t(tick + 1 .. tick + n))` for the times t(k) = start + k step of an
        episode of `ticks` steps: looked up in the whole episode's, computed once (elementwise, so the
        same bits)."""
        key = (start, step, ticks)
        if self._episode_key != key:
            times = start + np.arange(ticks + 1, dtype=np.int64) * step
            self._episode_due, self._episode_key = self.due_between(times[0], times[1:]), key
        return self._episode_due[tick:tick + n]

    def due_between(self, t_prev: float, times: np.ndarray) -> np.ndarray:
        """For successive times after t_prev (>= 0): whether any agent's report is due at each, with the
        previous time as `due`'s t_prev: the same float operations as `due`, for all agents at once."""
        prev = np.concatenate(([t_prev], times[:-1]))
        out = np.zeros(times.shape, dtype=bool)
        for k in range(self.n):
            offset = k * self.period / self.n
            out |= (np.floor((times - offset) / self.period) > np.floor((prev - offset) / self.period)) & (
                times >= offset)
        return out


class BeidouNetwork:
    """BeiDou short messages between the agents, sent point to point: each message to one receiver is lost
    with probability `loss` and arrives `delay` seconds after it was sent. Which messages are lost is fixed
    by the episode's seed, the sender, the receiver and the second it was sent, so it does not depend on
    the other agents' messages or on how the steps were grouped."""

    def __init__(self, loss: float = 0.0, delay: float = 0.0, seed: int = 0):
        self.loss, self.delay, self.seed = loss, delay, seed
        # arrival, receivers, sender, report: one entry per send or broadcast, in sending order
        self._in_flight: list[tuple[float, tuple[int, ...], int, Report]] = []
        self.messages = 0  # sent to one receiver, this episode
        self.lost = 0

    def send(self, t: float, sender: int, receiver: int, report: Report) -> None:
        self.messages += 1
        if self.loss > 0.0 and unit_draw(self.seed, f"beidou/{sender}/{receiver}/{t!r}") < self.loss:
            self.lost += 1
            return
        self._in_flight.append((t + self.delay, (receiver,), sender, report))

    def broadcast(self, t: float, sender: int, receivers: tuple[int, ...], report: Report) -> None:
        """`send(t, sender, j, report)` to each receiver j in turn (each message lost or not on its own), kept
        as one entry: a fleet's report goes to every other agent."""
        self.messages += len(receivers)
        if self.loss > 0.0:
            kept = tuple(j for j in receivers if not unit_draw(self.seed, f"beidou/{sender}/{j}/{t!r}") < self.loss)
            self.lost += len(receivers) - len(kept)
            receivers = kept
        if receivers:
            self._in_flight.append((t + self.delay, receivers, sender, report))

    def _due(self, t: float) -> list[tuple[float, tuple[int, ...], int, Report]]:
        due = [m for m in self._in_flight if m[0] <= t]
        if due:
            self._in_flight = [m for m in self._in_flight if m[0] > t]
        return due

    def arrivals(self, t: float) -> list[tuple[int, int, Report]]:
        """The messages that have arrived by time t, not handed out before, in the order they were sent:
        (receiver, sender, report)."""
        return [(r, s, rep) for _, rs, s, rep in self._due(t) for r in rs]

    def arrivals_grouped(self, t: float) -> list[tuple[tuple[int, ...], int, Report]]:
        """`arrivals(t)` as sent: (receivers, sender, report), one entry per send or broadcast, in sending order
        (the receivers of one entry in the order they were given)."""
        return [(rs, s, rep) for _, rs, s, rep in self._due(t)]


class DataLink:
    """Short-range radio: while the UAV is within d_max of a USV with data left, data flows at `rate`.

    One link at a time: the nearest USV in range with data left is served."""

    def __init__(self, names: list[str], d_max: float, rate_bps: float, volume_bytes: float):
        self.d_max, self.rate = d_max, rate_bps
        self.bits_left = {n: volume_bytes * 8.0 for n in names}
        self.volume_bits = volume_bytes * 8.0
        self.active: str | None = None

    def fraction_left(self, name: str) -> float:
        return self.bits_left[name] / self.volume_bits

    def update(self, distances: dict[str, float], flying: bool, dt: float) -> list[tuple[str, str]]:
        """Advance dt seconds; returns events [(kind, usv)] with kind in link_start, link_end, data_read."""
        events = []
        candidates = [(d, n) for n, d in distances.items() if self.bits_left[n] > 0 and d <= self.d_max]
        serving = min(candidates)[1] if (flying and candidates) else None
        if serving != self.active:
            if self.active is not None and self.bits_left[self.active] > 0:
                events.append(("link_end", self.active))
            if serving is not None:
                events.append(("link_start", serving))
            self.active = serving
        if serving is not None:
            self.bits_left[serving] = max(0.0, self.bits_left[serving] - self.rate * dt)
            if self.bits_left[serving] == 0.0:
                events.append(("data_read", serving))
                self.active = None
        return events

    def steps_to_empty(self, dt: float, limit: int) -> int:
        """Steps of `update` serving the active link until its data is all read (at most `limit`)."""
        bits, rate = self.bits_left[self.active], self.rate
        for k in range(1, limit + 1):
            bits = max(0.0, bits - rate * dt)
            if bits == 0.0:
                return k
        return limit

    def drain(self, dt: float, steps: int) -> None:
        """`steps` updates serving the active link that end with data left (what `update` does then)."""
        bits, rate = self.bits_left[self.active], self.rate
        for _ in range(steps):
            bits = max(0.0, bits - rate * dt)
        self.bits_left[self.active] = bits
