"""Mission 2's "planner + best constant offset" baseline (`--policy planner-offset`): the schedule planner's
speed actions plus one constant offset for every USV and one for the UAV, headings from the contour
tracker. The offsets are the best of a small grid on training episodes (seeds 0 ... 4 of the same scenario
and mission settings, far below the evaluation seeds): the least mean UAV energy among the offsets that read
every USV and land in every training episode. It is what a learned residual over the planner must beat: a
residual that only learned a constant bias is this baseline.

`planner-offset:USV,UAV` (e.g. `planner-offset:0.25,-0.1`) takes the offsets as given, with no search.
`planner-offset-shielded` (and `planner-offset-shielded:USV,UAV`) is the same inside the read shield of
agents/shield.py, fitted inside it: the baseline for a shielded learned residual (MADDPG's `--preset shielded`).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np

from ..shield import ReadShield
from .planner import SchedulePlanner

NAMES = ("planner-offset", "planner-offset-shielded")
GRID = (-0.25, -0.125, 0.0, 0.125, 0.25)  # offsets tried, in units of the speed action ([-1, 1])
FIT_SEEDS = tuple(range(5))

_fitted: dict[tuple, tuple[float, float]] = {}  # (scenario, settings, grid, seeds) -> offsets, per process


class OffsetSpeeds:
    """A speed policy: the planner's speed actions plus constant offsets (USVs', UAV's), clipped to [-1, 1]."""

    def __init__(self, usv_offset: float, uav_offset: float, base: Any | None = None, shield: bool = False):
        self.usv_offset, self.uav_offset = float(usv_offset), float(uav_offset)
        self.base = base if base is not None else SchedulePlanner()
        self.shielded = shield
        self.name = f"planner{self.usv_offset:+.3g}/{self.uav_offset:+.3g}" + (" shielded" if shield else "")

    def reset(self, env: Any) -> None:
        self.env = env
        self.base.reset(env)
        self.shield = ReadShield(self.base, list(env.possible_agents), env.uav) if self.shielded else None

    def act(self, observations, infos):
        out = {}
        self.planned = self.base.act(observations, infos)  # (the planner's actions, kept to be seen)
        for a, act in self.planned.items():
            offset = self.uav_offset if a == self.env.uav else self.usv_offset
            out[a] = np.clip(np.asarray(act, dtype=np.float32) + np.float32(offset), -1.0, 1.0).astype(np.float32)
            if self.shield is not None and self.shield.fires(a, out[a][-1]):
                out[a] = np.asarray(act, dtype=np.float32)  # the planner's own speed
        return out


def parse_spec(spec: str) -> tuple[float, float] | None:
    """The offsets of `planner-offset[-shielded]:USV,UAV`; None for plain `planner-offset[-shielded]` (fit them)."""
    if spec in NAMES:
        return None
    head, _, rest = spec.partition(":")
    parts = rest.split(",")
    try:
        usv, uav = (float(x) for x in parts)
    except ValueError:
        raise ValueError(f"policy {spec!r}: expected planner-offset or planner-offset:USV,UAV with two numbers "
                         f"(speed-action offsets in [-1, 1]), e.g. planner-offset:0.25,-0.1") from None
    if head not in NAMES or not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in (usv, uav)):
        raise ValueError(f"policy {spec!r}: the offsets must be numbers in [-1, 1]")
    return usv, uav


def _setting_overrides(env: Any) -> dict[str, Any]:
    """The env's mission settings that its scenario's [mission] block does not give (Python-API overrides)."""
    from seaair.orchestrator.envs.settings import parse_settings

    own = parse_settings(env.scenario)
    return {f.name: getattr(env.base_settings, f.name) for f in fields(own)
            if getattr(env.base_settings, f.name) != getattr(own, f.name)}


def fit_offsets(env: Any, policy_for: Callable[[float, float], Any], grid: tuple[float, ...] = GRID,
                seeds: tuple[int, ...] = FIT_SEEDS, variant: str = "") -> tuple[float, float]:
    """The best (USV, UAV) offsets on the training seeds of `env`'s scenario and settings, in a fresh env of
    its own (`policy_for(usv, uav)` the acting policy, e.g. the hybrid with the contour tracker's headings):
    each pair scored by the mean UAV energy plus 1000 Wh for each training episode that did not read every
    USV and land (as a share of the episodes); searched along the grid one offset at a time (the UAV's with
    the USVs' at 0, the USVs' at the best of those, the UAV's again) until neither moves; ties to the smaller.
    `variant` tells fits of different kinds of policy_for apart (e.g. "shielded") in the per-process cache."""
    from seaair.agents.evaluate import run_episode
    from seaair.orchestrator.envs import make

    overrides = _setting_overrides(env)
    key = (repr(env.scenario), repr(sorted(overrides.items())), grid, seeds, variant)
    if key in _fitted:
        return _fitted[key]
    trial = make(env.scenario, **overrides)
    scores: dict[tuple[float, float], float] = {}

    def score(pair: tuple[float, float]) -> tuple[float, float]:
        if pair not in scores:
            policy = policy_for(*pair)
            runs = [run_episode(trial, policy, s) for s in seeds]
            scores[pair] = (float(np.mean([r["uav_energy_wh"] for r in runs]))
                            + 1000.0 * sum(not r["success"] for r in runs) / len(runs))
        return round(scores[pair], 6), abs(pair[0]) + abs(pair[1])

    try:
        best = (0.0, 0.0)
        for axis in (1, 0, 1, 0):
            moved = min(((best[0], g) if axis else (g, best[1]) for g in grid), key=score)
            if moved == best and axis == 0:
                break
            best = moved
    finally:
        trial.close()
    _fitted[key] = best
    return best
