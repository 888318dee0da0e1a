"""Steps a master n communication steps at a time and hands back what chosen outputs were after each one.

An environment's decision, a plain run's stretch between progress updates: one `Sampler.run` call. With the
compiled loop (native_loop.py) the steps and the reads happen in C, one call; otherwise the same steps are
taken one by one with Master.step and read with a Reader. Both give the same rows bit for bit, and stop after
the same row: stop rules (`Differs`, `Within`, `Beyond`) end a block at the first sampled row where one holds, so that
a caller can act on that step (an env's event) before the next is taken.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .master import Master
from .native_loop import STOP_BEYOND, STOP_DIFFERS, STOP_WITHIN, NativeLoop, library_path


@dataclass(frozen=True, slots=True)
class Differs:
    """Stop after a row where column `col` is not `value`."""

    col: int
    value: float

    def table(self) -> tuple[int, int, int, int, int, float]:
        return (STOP_DIFFERS, self.col, 0, 0, 0, float(self.value))

    def holds(self, row: np.ndarray) -> bool:
        return bool(row[self.col] != self.value)


@dataclass(frozen=True, slots=True)
class _Distance:
    """Points (ax, ay) and (bx, by) (columns) against `radius`, by dx*dx + dy*dy and radius**2 as the C loop
    computes them."""

    ax: int
    ay: int
    bx: int
    by: int
    radius: float

    KIND = 0

    def table(self) -> tuple[int, int, int, int, int, float]:
        return (self.KIND, self.ax, self.ay, self.bx, self.by, self.radius * self.radius)

    def _apart(self, row: np.ndarray) -> float:
        dx, dy = row[self.ax] - row[self.bx], row[self.ay] - row[self.by]
        return dx * dx + dy * dy


class Within(_Distance):
    """Stop after a row where the two points are within `radius` of each other."""

    __slots__ = ()
    KIND = STOP_WITHIN

    def holds(self, row: np.ndarray) -> bool:
        return bool(self._apart(row) <= self.radius * self.radius)


class Beyond(_Distance):
    """Stop after a row where the two points are farther apart than `radius`."""

    __slots__ = ()
    KIND = STOP_BEYOND

    def holds(self, row: np.ndarray) -> bool:
        return bool(self._apart(row) > self.radius * self.radius)


Stop = Differs | Within | Beyond


@dataclass(frozen=True, slots=True)
class Block:
    """The steps of one Sampler.run: `ticks` and `times` of the sampled rows, `rows` their values (one column a
    name), `steps` taken, `more` False when an FMU asked to end the simulation (the master's `terminated`),
    `stopped` True when a stop rule held on the last row."""

    ticks: np.ndarray
    times: np.ndarray
    rows: np.ndarray
    steps: int
    more: bool
    stopped: bool


class Sampler:
    """Samples `names` ("component.variable": scalar Real, Integer or Boolean outputs, as float64) after each
    step ending on a multiple of `every` ticks."""

    def __init__(self, master: Master, names: Sequence[str], every: int = 1):
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        self.master, self.names, self.every = master, list(names), int(every)
        self.index = {n: i for i, n in enumerate(self.names)}
        self._reader = master.reader(self.names) if self.names else None
        self._native: tuple[NativeLoop, object] | None = None
        self.partial: Block | None = None  # after run() raised: the rows sampled before the failure
        ours = library_path().parent.resolve()  # the components are the master's for its life: looked up once
        self._foreign = any(Path(c.info.path).resolve().parent != ours for c in master.components.values())

    def crash_safe(self, n: int) -> int:
        """At most n steps, or 1 in a supervised run (a crash marker set) with an FMU that is not one of ours: a
        crash in foreign native code then loses no step a block had taken but not yet handed to the trace."""
        return 1 if self._foreign and self.master.marker is not None else n

    def _native_set(self) -> tuple[NativeLoop, object] | None:
        loop = self.master.native_loop()
        if loop is None:
            return None
        if self._native is None or self._native[0] is not loop:
            try:
                self._native = (loop, loop.sample(self.names))
            except ValueError:  # a type the C loop does not sample: the Python steps below
                return None
        return self._native

    def run(self, n: int, stops: Sequence[Stop] = ()) -> Block:
        """Take up to n steps: fewer when an FMU asks to end the simulation or a stop rule holds."""
        m, every = self.master, self.every
        start = m.tick
        rows = np.empty((n // every + 1, len(self.names)))
        native = self._native_set() if n > 0 else None
        self.partial = None
        more, k, stopped = True, 0, False
        try:
            if native is not None:
                loop, samples = native
                try:
                    more = loop.do_steps(n, rows, every, samples, [s.table() for s in stops])
                finally:
                    k, stopped = loop.rows, loop.stopped
            else:
                for _ in range(n):
                    more = m.step()
                    if m.tick % every == 0:
                        rows[k] = self._reader.read() if self._reader is not None else ()
                        k += 1
                        if more and any(s.holds(rows[k - 1]) for s in stops):
                            stopped = True
                            break
                    if not more:
                        break
        except BaseException:
            # what the steps before a failure sampled, for a trace to keep (MissionEnv.advance, run_plain)
            self.partial = self._block(start, rows, k, True, False)
            raise
        return self._block(start, rows, k, more, stopped)

    def _block(self, start: int, rows: np.ndarray, k: int, more: bool, stopped: bool) -> Block:
        m, every = self.master, self.every
        first = start + every - start % every
        ticks = np.arange(first, first + k * every, every, dtype=np.int64)
        times = m.start_time + ticks * m.step_size  # Master.time at each tick, the same float operations
        return Block(ticks, times, rows[:k], m.tick - start, more, stopped)
