"""Crash isolation for one run: the co-simulation runs in a child process, and this process writes the trace.

A partner FMU is foreign native code: a segfault or abort in it kills its process with whatever the trace
writer had buffered. So the child (`python -m seaair.run_child`) runs the episode with a `PipeTraceWriter`
that sends every trace call, as it happens, through a pipe; the parent applies them to the real
`TraceWriter`. When the child dies, the parent still holds every step sent before the crash: it records a
final `fmu_crash` event naming the component that was in an FMI call (from a shared marker the master
updates), the signal and the simulation time, finishes the trace, and returns a failed result.

SIGINT and SIGTERM end the child's run the way Ctrl-C does (its trace records the interruption); a child
that does not stop within GRACE_S is killed, and the parent finishes the trace. If the parent dies, the
child sees EOF on its stdin (its lifeline) and exits.
"""
from __future__ import annotations

import contextlib
import json
import mmap
import os
import pickle
import signal
import struct
import subprocess
import sys
import tempfile
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .orchestrator.runner import RunResult
from .orchestrator.scenario import Scenario
from .orchestrator.trace import TraceWriter

# how long an interrupted child may take to finish its trace before it is killed (a hung FMU never does)
GRACE_S = float(os.environ.get("SEAAIR_INTERRUPT_GRACE_S", "10"))
TAIL_LINES = 12
_HEADER = struct.Struct("!I")
LOST_PARENT_EXIT = 75  # EX_TEMPFAIL: the process that supervised this run is gone


# ---- the child's side -----------------------------------------------------------------------------------


class PipeTraceWriter:
    """TraceWriter's interface, each call sent to the supervising process at once (nothing is buffered
    here, so a crash loses nothing that was written)."""

    def __init__(self, fd: int, path: str | Path, **kwargs: Any) -> None:
        self._fd, self.path = fd, Path(path)
        self._closed, self._last_sim = False, 0.0
        self._send("open", (str(path),), kwargs)

    def _send(self, method: str, args: tuple, kwargs: Mapping[str, Any]) -> None:
        send(self._fd, method, args, kwargs)

    def add_metadata(self, *args: Any, **kwargs: Any) -> None:
        self._send("add_metadata", args, kwargs)

    def add_attachment(self, *args: Any, **kwargs: Any) -> None:
        self._send("add_attachment", args, kwargs)

    def add_channel(self, *args: Any, **kwargs: Any) -> None:
        self._send("add_channel", args, kwargs)

    def add_table_channel(self, *args: Any, **kwargs: Any) -> None:
        self._send("add_table_channel", args, kwargs)

    def write(self, topic: str, sim_time_s: float, payload: Mapping[str, Any]) -> bool:
        self._last_sim = max(self._last_sim, float(sim_time_s))
        self._send("write", (topic, sim_time_s, payload), {})
        return True  # the runners write without decimation; the parent's writer applies any

    def write_row(self, topic: str, sim_ns: int, values: Sequence[Any]) -> bool:
        self._last_sim = max(self._last_sim, sim_ns / 1e9)
        self._send("write_row", (topic, sim_ns, list(values)), {})
        return True

    def write_rows(self, topic: str, sim_ns: np.ndarray, rows: np.ndarray) -> int:
        """A block of rows: one frame (the arrays pickled as they are), written by the parent in one call."""
        sim_ns = np.asarray(sim_ns)
        if len(sim_ns):
            self._last_sim = max(self._last_sim, int(sim_ns.max()) / 1e9)
        self._send("write_rows", (topic, sim_ns, np.ascontiguousarray(rows, dtype=np.float64)), {})
        return len(sim_ns)

    def write_table_rows(self, topics: Sequence[str], sim_ns: np.ndarray, rows: np.ndarray) -> int:
        """A block of steps of several table topics: one frame, written by the parent in one call."""
        sim_ns = np.asarray(sim_ns)
        if len(sim_ns):
            self._last_sim = max(self._last_sim, int(sim_ns.max()) / 1e9)
        self._send("write_table_rows", (list(topics), sim_ns, np.ascontiguousarray(rows, dtype=np.float64)), {})
        return len(sim_ns)

    def event(self, sim_time_s: float, *args: Any, **kwargs: Any) -> None:
        self._last_sim = max(self._last_sim, float(sim_time_s))
        self._send("event", (sim_time_s, *args), kwargs)

    def scene_update(self, sim_time_s: float, *args: Any, **kwargs: Any) -> bool:
        self._send("scene_update", (sim_time_s, *args), kwargs)
        return True

    def vehicle_scene(self, sim_time_s: float, *args: Any, **kwargs: Any) -> bool:
        self._send("vehicle_scene", (sim_time_s, *args), kwargs)
        return True

    def flush(self) -> None:
        pass  # every call already left this process

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def last_sim_time_s(self) -> float:
        return self._last_sim

    def close(self, error: str | None = None, *, record: bool = True) -> None:
        if not self._closed:
            self._closed = True
            self._send("close", (error,), {"record": record})

    def __enter__(self) -> PipeTraceWriter:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        if exc is None:
            self.close()
        elif not self._closed:
            self._closed = True
            self._send("exit", (type(exc).__name__, str(exc), not isinstance(exc, Exception)), {})


def watch_lifeline(exit_code: int = LOST_PARENT_EXIT) -> None:
    """Exit at once when stdin reaches EOF: the process that started this one is gone."""

    def watch() -> None:
        # os.read on the raw descriptor: sys.stdin's buffered reader would hold a lock that a daemon
        # thread blocked at interpreter exit turns into a fatal error.
        try:
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        os._exit(exit_code)

    threading.Thread(target=watch, name="lifeline", daemon=True).start()


def send(fd: int, method: str, args: tuple, kwargs: Mapping[str, Any], *, strict: bool = True) -> bool:
    try:
        data = pickle.dumps((method, args, dict(kwargs)), protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError):
        if strict:
            raise
        return False
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]
    return True


# ---- the parent's side ----------------------------------------------------------------------------------


def run_isolated(scenario: Scenario, policy: str | None, trace: str | Path, *, progress: bool = False,
                 metadata: Mapping[str, Mapping[str, Any]] | None = None) -> RunResult:
    """`seaair.runs.run` in a child process, with this process writing the trace (`metadata` added to it)."""
    from tqdm import tqdm

    trace = Path(trace)
    trace.parent.mkdir(parents=True, exist_ok=True)
    components = [c.name for c in scenario.components]
    with tempfile.TemporaryDirectory(prefix="seaair-run-") as scratch:
        marker_path = Path(scratch) / "marker"
        marker_path.write_bytes(bytes(8))
        read_fd, write_fd = os.pipe()
        spec_path = Path(scratch) / "spec.json"
        # the scenario as read (overrides applied): the child resolves exactly the same one
        spec_path.write_text(json.dumps({
            "raw": scenario.raw, "path": str(scenario.path) if scenario.path else None, "policy": policy,
            "overridden": sorted(scenario.overridden),
            "trace": str(trace), "fd": write_fd, "marker": str(marker_path)}), encoding="utf-8")
        log_path = Path(scratch) / "output.log"
        with open(log_path, "w+b") as log, open(marker_path, "r+b") as mf:
            marker = memoryview(mmap.mmap(mf.fileno(), 8)).cast("i")
            proc = subprocess.Popen([sys.executable, "-m", "seaair.run_child", str(spec_path)], stdin=subprocess.PIPE,
                                    stdout=log, stderr=subprocess.STDOUT, pass_fds=(write_fd,))
            os.close(write_fd)
            bar = tqdm(total=scenario.duration, disable=not progress, unit="s", desc=scenario.name,
                       bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]")
            interrupted: list[str] = []
            try:
                with _forwarding_signals(proc, interrupted):
                    writer, outcome, exit_info = _apply_frames(read_fd, bar, metadata or {})
            except BaseException:  # e.g. the disk is full: the run cannot be recorded, so it stops here
                proc.kill()
                proc.wait()
                raise
            rc = proc.wait()
            bar.close()
            component = components[marker[0] - 1] if 0 < marker[0] <= len(components) else None
            marker.release()
        output = log_path.read_bytes().decode("utf-8", "replace")
        assert proc.stdin is not None
        proc.stdin.close()
    if isinstance(outcome, BaseException):
        raise outcome  # refused before the run started: the same error an in-process run raises
    if outcome is not None and rc == 0:
        if writer is not None and not writer.closed:
            writer.close()
        if interrupted:
            raise KeyboardInterrupt(interrupted[0])
        return outcome
    return _died(scenario, trace, writer, rc, component, exit_info, interrupted, output)


def _apply_frames(fd: int, bar: Any, metadata: Mapping[str, Mapping[str, Any]]
                  ) -> tuple[TraceWriter | None, RunResult | BaseException | None, tuple | None]:
    """Apply the child's trace calls until its end of the pipe closes. Returns the writer, the child's result
    (or the error that refused the run), and how the run's trace block ended if by an exception."""
    writer: TraceWriter | None = None
    outcome: RunResult | BaseException | None = None
    exit_info = None
    with os.fdopen(fd, "rb", buffering=1 << 16) as pipe:
        while True:
            head = pipe.read(_HEADER.size)
            if len(head) < _HEADER.size:
                break
            body = pipe.read(_HEADER.unpack(head)[0])
            if len(body) < _HEADER.unpack(head)[0]:
                break  # the child died mid-frame: what came before is all there is
            method, args, kwargs = pickle.loads(body)
            if method == "open":
                kwargs["metadata"] = {**(kwargs.get("metadata") or {}), **metadata}
                writer = TraceWriter(args[0], **kwargs)
            elif method in ("result", "error"):
                outcome = args[0]
            elif method == "exit" and writer is not None:
                # The run's trace block ended by an exception: finish the trace exactly as TraceWriter's own
                # __exit__ does in an unsupervised run (an exception of the same name and message).
                exit_info = args
                name, text, interrupted = args
                kind = type(name, (KeyboardInterrupt if interrupted else Exception,), {})
                writer.__exit__(kind, kind(text), None)
            elif writer is not None and not writer.closed:
                getattr(writer, method)(*args, **kwargs)
                if not bar.disable and writer.last_sim_time_s > bar.n:
                    bar.update(min(bar.total, writer.last_sim_time_s) - bar.n)  # drawn at tqdm's own pace
    return writer, outcome, exit_info


def _died(scenario: Scenario, trace: Path, writer: TraceWriter | None, rc: int, component: str | None,
          exit_info: tuple | None, interrupted: list[str], output: str) -> RunResult:
    """The child ended without a result: record why in the trace, finish it, and say it in one line."""
    t = writer.last_sim_time_s if writer is not None else 0.0
    if rc < 0:
        sig = signal_name(-rc)
        where = f"{component}: " if component else ""
        inside = f"in an FMI call of {component}" if component else "outside any FMI call"
        error = f"{where}the run's process died of {sig} at t = {t:g} s ({inside})"
        name = "fmu_crash"
    elif exit_info is not None:
        error = f"{exit_info[0]}: {exit_info[1]}" if exit_info[1] else exit_info[0]
        name = "run.interrupted" if exit_info[2] else "run.error"
    else:
        last = [line for line in output.splitlines() if line.strip()][-1:] or ["no output"]
        error = f"the run's process exited with status {rc} before it finished: {last[0]}"
        name = "run.error"
    if writer is None:
        writer = TraceWriter(trace)
    if not writer.closed:
        tail = "\n".join(output.splitlines()[-TAIL_LINES:])
        writer.event(t, name, error, level="error", component=component, signal=signal_name(-rc) if rc < 0 else None,
                     time_s=t, output_tail=tail)
        writer.close(error, record=False)
    if interrupted and rc != 0:
        raise KeyboardInterrupt(interrupted[0])
    return RunResult(trace, "failed", int(round(t / scenario.step_size)), t, error)


@contextlib.contextmanager
def _forwarding_signals(proc: subprocess.Popen, seen: list[str]) -> Any:
    """SIGINT/SIGTERM here end the child's run like Ctrl-C (it records that in its trace); a child that
    does not finish within GRACE_S is killed."""

    def forward(signum: int, frame: Any) -> None:
        seen.append(f"signal {signal.Signals(signum).name}")
        with contextlib.suppress(OSError):
            proc.send_signal(signal.SIGTERM if signum == signal.SIGTERM else signal.SIGINT)
        threading.Timer(GRACE_S, lambda: proc.poll() is None and proc.kill()).start()

    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread; batches' threads forward nothing
        return
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def signal_name(num: int) -> str:
    """SIGSEGV for 11: how a process's death by signal is named in errors."""
    try:
        return signal.Signals(num).name
    except ValueError:
        return f"signal {num}"
