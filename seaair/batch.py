"""Headless scenario batches: seeds x parameter grid, one crash-isolated process per run, resumable.

    from seaair.batch import run_batch
    result = run_batch("isotherm-paper", seeds=range(0, 8), grid={"eddy.noise_std": [0.0, 0.707]},
                       policy="contour", out="out/noise", workers=2)

A batch is a list of runs; a run is (scenario, overrides, seed, policy). Its id is a short hash of what
determines it (the resolved scenario, the policy, the seed, and the SHA-256 of every FMU it loads and of the
policy's files), so the same command run again into the same folder skips every run whose summary row says
"ok" and whose trace checks out (a complete seaair trace inside the folder, of that very run), and redoes
the rest: a rebuilt FMU or a retrained policy gives new ids, so nothing stale is reported as finished.

A full disk (or quota, or file size limit) stops the batch with DiskFull: the runs finished so far stay in
the last summary.json written, and running the same command again resumes.

Execution goes through a `concurrent.futures` executor: a local pool of N slots (`--workers`), or a
Dask cluster's executor when a scheduler address is given. Either way every task (`run_task`) starts a
fresh Python child (`python -m seaair.batch_worker`) for its run, so an FMU that segfaults, hangs
or leaks takes down that run only; the task watches the child's exit status and wall clock and reports
what happened. On Dask the task sends the trace back with its result, so the workers need the repository
and FMUs at the same paths, but no storage shared with this machine.

Output folder:
    runs/<id>.mcap   one trace per run (a crashed run's trace is cut short; read_trace recovers it).
                     A run writes .<id>.mcap.partial-<pid> until its trace is finished; run_task renames
                     what a crashed run left onto runs/<id>.mcap, and a batch starting removes leftovers.
    summary.json     {"scenario": name, "batch": {...}, "runs": [row, ...]}, rewritten atomically after
                     each finished run
    summary.csv      the same rows, params.* and metrics.* flattened into columns
    report.pdf       at the end, when reports.make_report is available
"""
from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import errno
import hashlib
import io
import itertools
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .agents.evaluate import json_safe
from .batch_worker import BATCH_METADATA, DISK_FULL_EXIT
from .orchestrator.scenario import SCENARIO_DIR
from .orchestrator.trace import partial_trace_path, read_trace
from .supervise import signal_name

STATUSES = ("ok", "failed", "timeout", "pending")
TAIL_LINES = 12  # of a crashed child's output kept in the error: enough for faulthandler's traceback
ID_LENGTH = 12  # hex digits of SHA-256: collisions are negligible for any batch a person runs
MAX_RUNS = 100_000  # runs in one batch: more is a typo in --seeds or --grid (and days of planning alone)
PLAN_PROGRESS_AT = 200  # runs above which planning (loading every run's scenario) shows a progress bar
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)  # no space, over quota, over RLIMIT_FSIZE
LEAD_COLUMNS = ("id", "scenario", "seed", "policy", "status", "error", "attempts", "wall_s", "steps",
                "sim_time_s", "host", "trace")


class BatchError(ValueError):
    """A batch that cannot start: a bad --seeds / --grid, an unknown scenario name, no scheduler."""


class DiskFull(OSError):
    """The batch stopped because a file could not be written (no space left, over quota, over the file size
    limit). The message (one line) says which file, and that the runs finished so far are kept."""

    def __str__(self) -> str:
        return str(self.strerror)


def _disk_full(what: str | Path, exc: OSError | str, then: str) -> DiskFull:
    why = exc if isinstance(exc, str) else (exc.strerror or str(exc))
    code = errno.ENOSPC if isinstance(exc, str) else (exc.errno or errno.ENOSPC)
    return DiskFull(code, f"cannot write {what} ({why}); {then}")


# ---- planning: seeds x grid -> runs ---------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch. `overrides` are the --set pairs that make it (grid point, fixed --set, seed)."""

    id: str
    scenario: str  # absolute path of the scenario file, so workers elsewhere read the same file
    scenario_name: str
    params: dict[str, Any]  # overrides other than the seed: what the summary shows per run
    seed: int
    policy: str | None
    overrides: dict[str, Any] = field(repr=False)

    @property
    def trace(self) -> str:
        return f"runs/{self.id}.mcap"


def parse_seeds(text: str | None) -> range | None:
    """`A:B` is the half-open range A, A+1, ..., B-1 (like Python's range); `A` alone is the one seed A."""
    if text is None:
        return None
    head, sep, tail = text.partition(":")
    try:
        a = int(head)
        b = int(tail) if sep else a + 1
    except ValueError:
        raise BatchError(f"--seeds {text!r}: expected A:B with integers A < B (half-open like Python's "
                         f"range: 0:4 runs seeds 0, 1, 2, 3), or a single seed") from None
    if a < 0 or b <= a or b > 2**31:
        raise BatchError(f"--seeds {text!r}: expected 0 <= A < B <= 2**31 (half-open: A:B runs seeds A .. B-1)")
    return range(a, b)


def split_values(text: str) -> list[str]:
    """Split at commas outside brackets, braces and quotes, so TOML arrays and quoted strings survive."""
    parts, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def parse_grid(items: Sequence[str] | None) -> dict[str, list[Any]]:
    """`NAME=V1,V2,...` items (NAME: any --set name) -> {NAME: [values]}, values read as --set reads them."""
    from .orchestrator.scenario import parse_value

    grid: dict[str, list[Any]] = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise BatchError(f"--grid {item!r}: expected NAME=V1,V2,..., e.g. eddy.noise_std=0,0.5,1")
        if name in grid:
            raise BatchError(f"--grid {item!r}: {name} is already a grid axis; give all its values in one --grid")
        texts = split_values(values)
        if any(not t for t in texts):
            raise BatchError(f"--grid {item!r}: an empty value; expected NAME=V1,V2,... with no empty entries")
        parsed = [parse_value(t) for t in texts]
        seen: list[str] = []
        for t, v in zip(texts, parsed):
            key = json.dumps(v, sort_keys=True)
            if key in seen:
                raise BatchError(f"--grid {item!r}: value {t} is given twice")
            seen.append(key)
        grid[name] = parsed
    return grid


def run_id(resolved: Mapping[str, Any], policy: str | None, seed: int,
           content: Mapping[str, Any] | None = None) -> str:
    """Short hash of everything that determines a run: the resolved scenario, policy and seed, and what the
    files it runs hold (`content`, default content_hashes()): paths alone would call a run with a rebuilt
    FMU or a retrained policy "already finished". Paths inside the installation (scenarios, their FMUs,
    shipped policies) are taken relative to it, so the ids do not change when the checkout moves, differs
    between cluster machines, or is a wheel installed elsewhere."""
    content = content_hashes(resolved, policy) if content is None else content
    config = {"scenario": _portable(resolved), "policy": policy, "seed": seed, "content": content}
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


def content_hashes(resolved: Mapping[str, Any], policy: str | None,
                   cache: dict[str, str] | None = None) -> dict[str, Any]:
    """SHA-256 of every component's FMU file (as the resolved scenario lists them) and of the policy.
    `cache` (path -> hash) spares hashing the same files again for every run of one batch."""
    from .orchestrator.fmu import file_sha256

    cache = {} if cache is None else cache
    fmus = {}
    for name, comp in dict(resolved.get("components") or {}).items():
        source = str(comp["source"])
        if source not in cache:
            cache[source] = file_sha256(Path(source))
        fmus[name] = cache[source]
    key = f"policy:{policy}"
    if key not in cache:
        cache[key] = policy_hash(policy)
    return {"fmus": fmus, "policy": cache[key]}


def policy_hash(policy: str | None) -> str | None:
    """A trained policy: SHA-256 of its policy.pt and config.json bytes. A built-in controller is its code,
    so its name and the seaair version. None without a policy, or for an unknown one (the run says why)."""
    from .agents.policy import BUILTIN

    if policy is None:
        return None
    if policy in BUILTIN:
        from importlib.metadata import PackageNotFoundError, version

        try:
            return f"{policy}@seaair-{version('seaair')}"
        except PackageNotFoundError:
            return f"{policy}@seaair"
    from .agents.checkpoint import policy_folder

    folder = policy_folder(policy)
    if folder is None:
        return None
    h = hashlib.sha256()
    for name in ("policy.pt", "config.json"):
        file = folder / name
        h.update(name.encode() + b"\0")
        h.update(file.read_bytes() if file.is_file() else b"<missing>")
        h.update(b"\0")
    return h.hexdigest()


def _portable(obj: Any) -> Any:
    if isinstance(obj, str):
        root = str(SCENARIO_DIR.parent) + os.sep
        return "<seaair>/" + obj[len(root):] if obj.startswith(root) else obj
    if isinstance(obj, Mapping):
        return {k: _portable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_portable(v) for v in obj]
    return obj


def expand(scenario: str | Path, *, seeds: Iterable[int] | None = None, grid: Mapping[str, Sequence[Any]] | None = None,
           sets: Mapping[str, Any] | None = None, policy: str | None = None, progress: bool = False) -> list[RunSpec]:
    """The runs of a batch: the cartesian product of the grid axes (in the order given) and the seeds
    (innermost). Without seeds, the scenario's own seed (or a --set seed=...). Every run's scenario is
    loaded here, so a bad name or value stops the batch before anything runs."""
    from .orchestrator.scenario import ScenarioError, find_scenario, load_scenario

    grid = dict(grid or {})
    sets = dict(sets or {})
    for name in grid:
        if name in sets:
            raise BatchError(f"{name} is both a --grid axis and a --set; give it once")
    # a range stays a range: --seeds 0:2**31 is refused by its length below, not after listing 2**31 ints
    seed_list = seeds if seeds is None or isinstance(seeds, (range, list, tuple)) else list(seeds)
    if seed_list is not None and ("seed" in grid or "seed" in sets):
        raise BatchError("give the seeds either with --seeds or as --grid/--set seed=..., not both")
    try:
        path = find_scenario(scenario)
    except ScenarioError as exc:
        raise BatchError(str(exc)) from None
    names = list(grid)
    runs: list[RunSpec] = []
    seen: set[str] = set()
    hashes: dict[str, str] = {}
    total = math.prod(len(grid[n]) for n in names) * (len(seed_list) if seed_list is not None else 1)
    if total > MAX_RUNS:
        raise BatchError(f"{total} runs (seeds x grid): more than {MAX_RUNS} in one batch; split it into batches "
                         f"of fewer seeds or grid values")
    from tqdm import tqdm

    bar = tqdm(total=total, disable=not progress or total < PLAN_PROGRESS_AT, unit="run", desc="planning",
               leave=False)
    for point in itertools.product(*(grid[n] for n in names)):
        params = {**sets, **dict(zip(names, point))}
        for seed in (seed_list if seed_list is not None else [None]):
            overrides = dict(params) if seed is None else {**params, "seed": seed}
            try:
                sc = load_scenario(path, overrides)
            except ScenarioError as exc:
                where = ", ".join(f"{k}={v!r}" for k, v in overrides.items()) or "no overrides"
                raise BatchError(f"run with {where}: {exc}") from None
            resolved = sc.resolved()
            spec = RunSpec(run_id(resolved, policy, sc.seed, content_hashes(resolved, policy, hashes)), str(path),
                           sc.name, {k: v for k, v in params.items() if k != "seed"}, sc.seed, policy,
                           {**overrides, "seed": sc.seed})
            bar.update()
            if spec.id in seen:  # e.g. --grid duration=60,60.0: the same run twice is run once
                continue
            seen.add(spec.id)
            runs.append(spec)
    bar.close()
    return runs


# ---- one run, in its own process ------------------------------------------------------------------------


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # One BLAS/torch thread per run: the pool already puts one run on each core, more threads only fight.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    env["SEAAIR_LIFELINE"] = "1"  # see run_task: the child exits when our end of its stdin closes
    env["PYTHONFAULTHANDLER"] = "1"  # a segfault prints the Python stack: it lands in the error's tail
    return env


def _tail(data: bytes, lines: int = TAIL_LINES) -> str:
    """The last lines of a child's output; for a crash, faulthandler's report: its first line and the
    crashing thread's stack (the other threads' stacks are noise)."""
    text = data.decode("utf-8", errors="replace")
    out = [ln for ln in text.splitlines() if ln.strip()]
    fatal = max((i for i, ln in enumerate(out) if ln.startswith("Fatal Python error")), default=None)
    if fatal is None:
        return "\n".join(out[-lines:])
    crash = out[fatal:]
    current = next((i for i, ln in enumerate(crash) if ln.startswith("Current thread")), None)
    kept = crash[:1]
    if current is not None:
        kept.append(crash[current])
        kept += list(itertools.takewhile(lambda ln: ln.startswith("  File"), crash[current + 1:]))
    return "\n".join(kept[:lines])


_live: set[subprocess.Popen] = set()  # children of this process's tasks, so Ctrl-C can end them
_live_lock = threading.Lock()


def kill_live_runs() -> int:
    """Kill the runs this process's tasks have started and not finished yet; how many there were."""
    with _live_lock:
        procs = list(_live)
    for proc in procs:
        with contextlib.suppress(OSError):
            proc.kill()
    return len(procs)


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one batch run in a fresh child process and say how it went (what the executor calls).

    `task`: id, scenario, overrides, seed, policy, out (the batch folder), timeout (s or None), ship
    (True: the trace is written to a scratch folder here and returned as bytes, for cluster workers that
    do not share the batch folder). Never raises for a failing run: crashes, timeouts and errors all come
    back as a result with a status and an error."""
    t0 = time.monotonic()
    ship = bool(task.get("ship"))
    scratch = Path(tempfile.mkdtemp(prefix=f"seaair-run-{task['id']}-"))
    trace = scratch / "trace.mcap" if ship else Path(task["out"]) / f"runs/{task['id']}.mcap"
    trace.parent.mkdir(parents=True, exist_ok=True)
    result_path = scratch / "result.json"
    spec = {"id": task["id"], "scenario": task["scenario"], "overrides": task["overrides"], "seed": task["seed"],
            "policy": task["policy"], "trace": str(trace), "result": str(result_path)}
    spec_path = scratch / "spec.json"
    spec_path.write_text(json.dumps(spec), encoding="utf-8")
    log_path = scratch / "output.log"
    timeout = task.get("timeout")
    timed_out = False
    try:
        with open(log_path, "wb") as log:
            # stdin is a lifeline, never written: the child exits when it reads EOF, i.e. when this task's
            # process dies (a killed pool or Dask worker), so no orphan keeps running a dead batch's run.
            proc = subprocess.Popen([sys.executable, "-m", "seaair.batch_worker", str(spec_path)],
                                    stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT, env=_child_env())
            with _live_lock:
                _live.add(proc)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                timed_out = True
                proc.kill()
                proc.wait()
            finally:
                if proc.poll() is None:  # interrupted while waiting: do not leave the run behind
                    proc.kill()
                    proc.wait()
                with _live_lock:
                    _live.discard(proc)
                with contextlib.suppress(OSError):
                    assert proc.stdin is not None
                    proc.stdin.close()
        rc = proc.returncode
        partial = partial_trace_path(trace, proc.pid)
        if partial.exists():
            # The child died before finishing its trace (a crash, a kill): what it wrote, cut short, is the
            # run's trace; read_trace recovers it.
            os.replace(partial, trace)
        output = log_path.read_bytes()
        child: dict[str, Any] = {}
        if result_path.exists():
            with contextlib.suppress(ValueError):
                child = json.loads(result_path.read_text(encoding="utf-8"))
        out: dict[str, Any] = {"status": "failed", "error": None, "metrics": child.get("metrics") or {},
                               "steps": child.get("steps"), "sim_time_s": child.get("sim_time_s"),
                               "returncode": rc, "host": socket.gethostname()}
        if timed_out:
            out.update(status="timeout", error=f"timeout: killed after {timeout:g} s of wall-clock time"
                                                + (f"; last output:\n{_tail(output)}" if output.strip() else ""))
        elif rc < 0:
            out["error"] = (f"process killed by signal {signal_name(-rc)} ({-rc})"
                            + (f"; last output:\n{_tail(output)}" if output.strip() else ""))
        elif child:
            out.update(status=child.get("status", "failed"), error=child.get("error"))
            if rc != 0 and out["status"] == "ok":  # a result written, then the process failed on the way out
                out.update(status="failed", error=f"process exited with status {rc} after the run; "
                                                  f"last output:\n{_tail(output)}")
        else:
            out["error"] = (f"process exited with status {rc} without a result"
                            + (f"; last output:\n{_tail(output)}" if output.strip() else ""))
        if rc == DISK_FULL_EXIT or child.get("disk_full"):  # the batch stops: the next runs would fail alike
            out["disk_full"] = child.get("disk_full") or [str(trace), "no space left on device"]  # [file, why]
        if ship and trace.exists():
            out["trace_bytes"] = trace.read_bytes()
        out["wall_s"] = time.monotonic() - t0
        return out
    finally:
        for p in scratch.iterdir():
            with contextlib.suppress(OSError):
                p.unlink()
        with contextlib.suppress(OSError):
            scratch.rmdir()


# ---- the summary ----------------------------------------------------------------------------------------


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> {"a.b": value}; lists stay values."""
    if not isinstance(obj, Mapping):
        return {prefix: obj} if prefix else {}
    out: dict[str, Any] = {}
    for k, v in obj.items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, name))
        else:
            out[name] = v
    return out


def _atomic_write(path: Path, data: bytes) -> None:
    # Write beside, then rename: a reader (or a batch interrupted mid-write) sees the old file or the new one.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # gone after the rename; after a failure, no half file is left behind


def _csv_cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return value


def summary_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    params, metrics = [], []
    for row in rows:
        for k in row.get("params", {}):
            if k not in params:
                params.append(k)
        for k in row.get("metrics", {}):
            if k not in metrics:
                metrics.append(k)
    columns = [*LEAD_COLUMNS, *(f"params.{k}" for k in params), *(f"metrics.{k}" for k in metrics)]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        cells = [row.get(c) for c in LEAD_COLUMNS]
        cells += [row.get("params", {}).get(k) for k in params]
        cells += [row.get("metrics", {}).get(k) for k in metrics]
        writer.writerow([_csv_cell(c) for c in cells])
    return buf.getvalue()


def write_summary(out: Path, header: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> None:
    # "scenario" on top as well: reports.batch reads it from there for the report's title.
    doc = {"scenario": header.get("scenario"), "batch": dict(header), "runs": list(rows)}
    _atomic_write(out / "summary.json", json.dumps(json_safe(doc), indent=1, sort_keys=False).encode())
    _atomic_write(out / "summary.csv", summary_csv(rows).encode())


def read_summary(out: str | Path) -> dict[str, Any]:
    """The summary of a batch folder ({"batch": ..., "runs": [...]}); an empty one when there is none."""
    path = Path(out) / "summary.json"
    if not path.exists():
        return {"batch": {}, "runs": []}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise BatchError(f"{path} is not valid JSON ({exc}); move it away to start the batch afresh") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list):
        raise BatchError(f"{path} is not a batch summary (no 'runs' list)")
    return doc


def _pending_row(spec: RunSpec) -> dict[str, Any]:
    return {"id": spec.id, "scenario": spec.scenario_name, "seed": spec.seed, "policy": spec.policy,
            "status": "pending", "error": None, "attempts": 0, "wall_s": None, "steps": None, "sim_time_s": None,
            "host": None, "trace": "", "params": dict(spec.params), "metrics": {}}


# ---- running a batch ------------------------------------------------------------------------------------


@dataclass
class BatchResult:
    out: Path
    rows: list[dict[str, Any]]  # this batch's runs, in plan order
    skipped: int  # finished in an earlier invocation
    report: Path | None = None

    @property
    def counts(self) -> dict[str, int]:
        out = {s: 0 for s in STATUSES}
        for r in self.rows:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    @property
    def ok(self) -> bool:
        return all(r["status"] == "ok" for r in self.rows)


@contextlib.contextmanager
def _executor(workers: int | None, scheduler: str | None) -> Iterator[tuple[Executor, bool]]:
    """(executor, ship): a local process pool, or a Dask cluster's concurrent.futures executor."""
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise BatchError("--scheduler needs dask.distributed: pip install 'seaair[dask]' "
                             "(or 'dask[distributed]')") from None
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            # pure=False: a retry with the same arguments must run again, not return the cached failure.
            yield client.get_executor(pure=False), True
        finally:
            client.close()
    else:
        # Threads, not a ProcessPoolExecutor: each task already runs its run in a fresh child process,
        # which is the isolation that matters; a second layer of pool processes would only add memory,
        # the `if __name__ == "__main__"` requirement of spawned pools on every calling script, and
        # BrokenProcessPool failures. Threads also let Ctrl-C kill the live children directly.
        pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1, thread_name_prefix="seaair-run")
        try:
            yield pool, False
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    """One batch per folder at a time: two would rewrite each other's summary."""
    import fcntl

    f = open(out / ".batch.lock", "w")  # noqa: SIM115 - held for the whole batch
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise BatchError(f"another batch is writing into {out}; wait for it or use another --out") from None
        yield
    finally:
        f.close()


def untrusted(out: Path, spec: RunSpec, row: Mapping[str, Any]) -> str | None:
    """Why a summary row that says "ok" is not taken as `spec`'s result, or None when it is. summary.json
    is a file anyone can edit or copy between folders, so the row's trace must be a relative path that stays
    inside the batch folder `out` (resolved), and a complete seaair trace of this very run: it records
    `spec`'s id (batch_worker writes it), scenario name, seed and policy."""
    rel = row.get("trace")
    if not isinstance(rel, str) or not rel:
        return "its row names no trace"
    if Path(rel).is_absolute() or ".." in Path(rel).parts:
        return f"its trace {rel!r} is not a relative path inside the batch folder"
    try:
        path = (out / rel).resolve(strict=True)
    except (OSError, RuntimeError):  # missing, or a symlink loop
        return f"its trace {rel} does not exist"
    if not path.is_relative_to(out):
        return f"its trace {rel} leads outside the batch folder (a symlink to {path})"
    if not path.is_file():
        return f"its trace {rel} is not a file"
    try:
        trace = read_trace(path)
        complete, problem, metadata = trace.complete, trace.problem, trace.metadata
    except Exception as exc:  # TraceError, or anything a damaged file makes a decoder raise
        return f"its trace {rel} is not readable ({exc})"
    if not complete:
        return f"its trace {rel} is incomplete ({problem})"
    if "seaair.trace" not in metadata or "seaair.scenario" not in metadata:
        return f"its trace {rel} is not a seaair run trace"
    if metadata.get("seaair.run", {}).get("status") != "ok":
        return f"its trace {rel} records a run that did not end ok"
    recorded = metadata.get(BATCH_METADATA, {}).get("run_id")
    if recorded != spec.id:
        return f"its trace {rel} is of another run ({recorded or 'no batch run id'})"
    if (metadata["seaair.scenario"].get("name"), metadata.get("seaair.seeds", {}).get("scenario"),
            metadata.get("seaair.invocation", {}).get("policy")) != (spec.scenario_name, str(spec.seed), spec.policy):
        return f"its trace {rel} records another scenario, seed or policy"
    return None


def _finish_row(row: dict[str, Any], res: Mapping[str, Any], out: Path, attempts: int) -> None:
    trace_rel = f"runs/{row['id']}.mcap"  # never a path from an earlier summary: see untrusted()
    if res.get("trace_bytes") is not None:
        _atomic_write(out / trace_rel, res["trace_bytes"])
    row.update(status=res.get("status", "failed"), error=res.get("error"), attempts=attempts,
               wall_s=res.get("wall_s"), steps=res.get("steps"), sim_time_s=res.get("sim_time_s"),
               host=res.get("host"), metrics=json_safe(flatten(res.get("metrics") or {})),
               trace=trace_rel if (out / trace_rel).exists() else "")


def run_batch(scenario: str | Path, *, out: str | Path, seeds: Iterable[int] | None = None,
              grid: Mapping[str, Sequence[Any]] | None = None, sets: Mapping[str, Any] | None = None,
              policy: str | None = None, workers: int | None = None, scheduler: str | None = None,
              timeout: float | None = None, retries: int = 0, progress: bool = True,
              report: bool = True) -> BatchResult:
    """Plan the batch (seeds x grid), skip the runs already ok in `out`, run the rest, keep the summary
    current after every finished run, and make the PDF report at the end (when reports can)."""
    if retries < 0:
        raise BatchError(f"--retries {retries}: expected 0 or more")
    if timeout is not None and not timeout > 0:
        raise BatchError(f"--timeout {timeout}: expected a positive number of seconds")
    if workers is not None and workers < 1:
        raise BatchError(f"--workers {workers}: expected 1 or more")
    seed_list = seeds if seeds is None or isinstance(seeds, (range, list, tuple)) else list(seeds)
    plan = expand(scenario, seeds=seed_list, grid=grid, sets=sets, policy=policy, progress=progress)
    if not plan:
        raise BatchError("the batch has no runs (an empty seed list?)")
    out = Path(out).resolve()
    (out / "runs").mkdir(parents=True, exist_ok=True)
    header = {"scenario": plan[0].scenario_name, "scenario_path": plan[0].scenario, "policy": policy,
              "seeds": (f"{seeds.start}:{seeds.stop}" if isinstance(seeds, range) and seeds.step == 1
                        else None if seed_list is None else list(seed_list)),
              "grid": {k: list(v) for k, v in (grid or {}).items()}, "sets": dict(sets or {}),
              "runs_planned": len(plan), "updated_utc": None}
    with _lock(out):
        return _execute(plan, out, header=header, workers=workers, scheduler=scheduler, timeout=timeout,
                        retries=retries, progress=progress, report=report)


def _execute(plan: list[RunSpec], out: Path, *, header: dict[str, Any], workers: int | None, scheduler: str | None,
             timeout: float | None, retries: int, progress: bool, report: bool) -> BatchResult:
    from tqdm import tqdm

    earlier = {r.get("id"): r for r in read_summary(out)["runs"] if isinstance(r, dict)}
    for leftover in (out / "runs").glob(".*.mcap.partial-*"):  # of runs killed with an earlier batch (we hold the lock)
        with contextlib.suppress(OSError):
            leftover.unlink()
    rows: dict[str, dict[str, Any]] = {}
    todo: list[RunSpec] = []
    redone: list[str] = []  # "id: why" of rows that said ok but could not be trusted
    for spec in plan:
        old = earlier.get(spec.id)
        why = untrusted(out, spec, old) if old is not None and old.get("status") == "ok" else "not ok"
        if why is None:
            rows[spec.id] = old
        else:
            if why != "not ok":
                redone.append(f"{spec.id}: {why}")
            rows[spec.id] = _pending_row(spec)
            todo.append(spec)
    # Rows of earlier invocations that this plan does not contain stay: the folder keeps all its results.
    others = [r for i, r in earlier.items() if i not in rows]
    skipped = len(plan) - len(todo)
    saved_ok = [sum(r.get("status") == "ok" for r in earlier.values())]  # in the last summary.json written

    def stop(what: str | Path, exc: OSError | str) -> DiskFull:
        return _disk_full(what, exc, f"the batch stopped; the {saved_ok[0]} finished runs are in "
                                     f"{out / 'summary.json'}: free some space and run the same command again "
                                     "to resume")

    def save() -> None:
        header["updated_utc"] = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        kept = [*rows.values(), *others]
        try:
            write_summary(out, header, kept)
        except OSError as exc:
            if exc.errno in DISK_FULL_ERRNOS:  # the last summary written stands (atomic writes)
                raise stop(out / "summary.json", exc) from None
            raise
        saved_ok[0] = sum(r.get("status") == "ok" for r in kept)

    save()
    if redone and progress:
        more = f" (and {len(redone) - 1} more)" if len(redone) > 1 else ""
        print(f"batch: {len(redone)} runs marked ok in summary.json are run again, their results cannot be "
              f"trusted: {redone[0]}{more}")
    if skipped and progress:
        print(f"batch: {skipped} of {len(plan)} runs already finished in {out}, {len(todo)} to run")
    bar = tqdm(total=len(todo), unit="run", desc="batch", disable=not progress, dynamic_ncols=True)
    counts = {"ok": 0, "failed": 0, "timeout": 0}
    if todo:
        with _executor(workers, scheduler) as (executor, ship):
            def submit(spec: RunSpec) -> Future:
                return executor.submit(run_task, {
                    "id": spec.id, "scenario": spec.scenario, "overrides": spec.overrides, "seed": spec.seed,
                    "policy": spec.policy, "out": str(out), "timeout": timeout, "ship": ship})

            pending: dict[Future, tuple[RunSpec, int]] = {submit(s): (s, 1) for s in todo}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        spec, attempt = pending.pop(fut)
                        try:
                            res = fut.result()
                        except Exception as exc:  # the executor lost the task (a Dask worker died, ...)
                            res = {"status": "failed", "error": f"the executor lost the run: {type(exc).__name__}: "
                                                                f"{exc}"}
                        if res.get("disk_full"):  # its row stays pending in the last summary written
                            raise stop(*res["disk_full"])
                        try:
                            _finish_row(rows[spec.id], res, out, attempt)
                        except OSError as exc:  # writing a trace a Dask worker sent back
                            if exc.errno in DISK_FULL_ERRNOS:
                                raise stop(out / f"runs/{spec.id}.mcap", exc) from None
                            raise
                        if res.get("status") != "ok" and attempt <= retries:
                            pending[submit(spec)] = (spec, attempt + 1)
                        else:
                            counts[rows[spec.id]["status"]] = counts.get(rows[spec.id]["status"], 0) + 1
                            bar.set_postfix(counts, refresh=False)
                            bar.update()
                        save()
            except BaseException:
                # Ctrl-C or a full disk: drop what has not started and end what has (locally; a Dask worker
                # finishes its current run and the result is dropped). Finished rows are already saved.
                for fut in pending:
                    fut.cancel()
                if not ship:
                    kill_live_runs()
                raise
            finally:
                bar.close()
    else:
        bar.close()
    result = BatchResult(out, [rows[s.id] for s in plan], skipped)
    if report:
        result.report = make_batch_report(out, quiet=not progress)
    return result


def make_batch_report(out: Path, *, quiet: bool = False) -> Path | None:
    """report.pdf from the summary and traces. A report problem never turns a finished batch into a failed
    one: it is said, and the summary stands. A full disk is DiskFull, like anywhere in a batch."""
    from .reports import make_report

    pdf = out / "report.pdf"
    try:
        make_report(out, pdf)  # a folder with summary.json: the batch report
    except Exception as exc:
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:  # the previous report.pdf stands
            raise _disk_full(pdf, exc, f"every run is in {out / 'summary.csv'}; free some space and run the "
                                       "same command again to make the report") from None
        print(f"batch: the PDF report failed ({type(exc).__name__}: {exc}); the summary is in "
              f"{out / 'summary.csv'}", file=sys.stderr)
        return None
    return pdf if pdf.exists() else None


__all__ = ["BatchError", "BatchResult", "DiskFull", "RunSpec", "content_hashes", "expand", "flatten",
           "kill_live_runs", "make_batch_report", "parse_grid", "parse_seeds", "policy_hash", "read_summary",
           "run_batch", "run_id", "run_task", "split_values", "summary_csv", "untrusted", "write_summary"]
