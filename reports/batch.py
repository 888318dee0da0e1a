"""A batch folder read for its report: summary.json's runs grouped into scenario variants (one per
combination of grid parameters, seeds pooled), with each numeric metric as an array per variant."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

STATUSES = ("ok", "failed", "timeout")


class BatchError(Exception):
    """summary.json is missing or malformed; the message says what is wrong."""


@dataclass
class BatchRun:
    id: str
    seed: Any
    params: dict[str, Any]
    status: str
    error: str | None
    trace: str | None
    metrics: dict[str, Any]
    wall_s: float | None

    @property
    def variant(self) -> tuple[tuple[str, str], ...]:
        return tuple(sorted((k, _text(v)) for k, v in self.params.items() if k != "seed"))


@dataclass
class BatchData:
    folder: Path
    scenario: str
    runs: list[BatchRun]
    has_csv: bool
    missing_traces: list[str] = field(default_factory=list)

    @property
    def grid_keys(self) -> list[str]:
        """Parameters that differ between runs (seeds aside): the axes of the grid."""
        values: dict[str, set[str]] = {}
        for run in self.runs:
            for k, v in run.variant:
                values.setdefault(k, set()).add(v)
        keys = [k for k, vs in values.items() if len(vs) > 1]
        # A key absent from some runs also varies.
        keys += [k for k in values if k not in keys and any(k not in dict(r.variant) for r in self.runs)]
        return sorted(keys)

    def groups(self) -> list[tuple[tuple[tuple[str, str], ...], list[BatchRun]]]:
        """((grid parameter, value) pairs, runs) per variant, in first-seen order."""
        keys = self.grid_keys
        groups: dict[tuple[tuple[str, str], ...], list[BatchRun]] = {}
        for run in self.runs:
            key = tuple((k, v) for k, v in run.variant if k in keys)
            groups.setdefault(key, []).append(run)
        return list(groups.items())

    def variants(self) -> list[tuple[str, list[BatchRun]]]:
        """(label, runs) per variant; the label names only the grid parameters."""
        return [(", ".join(f"{k}={v}" for k, v in key) or "all runs", runs) for key, runs in self.groups()]

    def numeric_axis(self) -> str | None:
        """The one grid parameter whose values are all numbers, at least three of them: the x axis of rate
        curves (success against message loss, say); None if there is no such single parameter."""
        numeric = []
        for key in self.grid_keys:
            vals = {dict(r.variant).get(key) for r in self.runs}
            try:
                if None not in vals and len({float(v) for v in vals}) >= 3:
                    numeric.append(key)
            except ValueError:
                continue
        return numeric[0] if len(numeric) == 1 else None

    def metric_names(self) -> list[str]:
        """Numeric (not boolean) scalar metrics present in any run, in first-seen order."""
        names: dict[str, None] = {}
        for run in self.runs:
            for k, v in run.metrics.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    names[k] = None
        return list(names)

    def flag_names(self) -> list[str]:
        """Boolean metrics (success, uav_landed, ...): reported as rates."""
        names: dict[str, None] = {}
        for run in self.runs:
            for k, v in run.metrics.items():
                if isinstance(v, bool):
                    names[k] = None
        return list(names)


def values(runs: list[BatchRun], metric: str) -> np.ndarray:
    """The metric over runs that have it as a finite number."""
    out = []
    for run in runs:
        v = run.metrics.get(metric)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return np.asarray(out, dtype=float)


def _text(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True)
    return str(v)


def load_batch(folder: str | Path) -> BatchData:
    """Read ``folder/summary.json`` (written by ``seaair.batch``)."""
    folder = Path(folder)
    path = folder / "summary.json"
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BatchError(f"{folder} is not a batch folder: it has no summary.json") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise BatchError(f"{path} cannot be read as JSON: {exc}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("runs"), list):
        raise BatchError(f"{path} is not a batch summary: expected an object with a \"runs\" list")
    runs = []
    for i, item in enumerate(raw["runs"]):
        if not isinstance(item, dict):
            raise BatchError(f"{path}: runs[{i}] is not an object")
        params = item.get("params") if isinstance(item.get("params"), dict) else {}
        metrics = item.get("metrics") if isinstance(item.get("metrics"), dict) else {}
        wall = item.get("wall_s")
        runs.append(BatchRun(
            id=str(item.get("id", i)), seed=item.get("seed"), params=params,
            status=str(item.get("status", "unknown")), error=item.get("error"),
            trace=item.get("trace"), metrics=metrics,
            wall_s=float(wall) if isinstance(wall, (int, float)) and not isinstance(wall, bool) else None,
        ))
    missing = [r.trace for r in runs if r.trace and not (folder / r.trace).exists()]
    return BatchData(folder, str(raw.get("scenario", "?")), runs, (folder / "summary.csv").exists(), missing)
