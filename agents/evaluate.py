"""Evaluation: run a policy for some episodes and aggregate the ground-truth metrics.

The keys are an interface (`seaair eval --json`): `episodes` and, for mission 1, `cross_track_mean_m`,
`cross_track_rms_m`, `cross_track_max_m`, `acquire_time_s`, `laps`; for mission 2 `success_rate`,
`usvs_read_mean`, `uav_energy_wh_mean`, `uav_distance_km_mean` (and for the fleet mission `fraction_read_mean`,
`fraction_read_min`, `all_read_rate`, `usvs_read_per_wh_mean`, `time_to_read_all_s_mean`, `uav_near_misses_mean`,
`uavs_battery_empty_mean`). More keys may follow them.

Mission 1's cross-track statistics count every USV of every episode: from acquisition on, or over the whole
episode for one that never acquired its isotherm (orchestrator/envs/metrics.py). Beside them stand
`acquired_frac`, `lost_frac` (the USVs whose mean exceeded the mission's `lost_mean_m`) and the worst episode's
mean, `cross_track_mean_worst_m`.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def json_safe(obj: Any) -> Any:
    """NaN and infinities as null, so the output is strict JSON that any parser reads."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj


def run_episode(env: Any, policy: Any, seed: int, step_rewards: list[float] | None = None) -> dict[str, Any]:
    """One episode's metrics and return; `step_rewards`, if given, gets each decision's reward (the mean
    over the agents acting)."""
    obs, infos = env.reset(seed=seed)
    policy.reset(env)
    ret, last = 0.0, infos
    while env.agents:
        actions = policy.act({a: obs[a] for a in env.agents}, infos)
        obs, rewards, terms, truncs, infos = env.step(actions)
        r = float(np.mean(list(rewards.values()))) if rewards else 0.0
        ret += r
        if step_rewards is not None:
            step_rewards.append(r)
        last = infos
    metrics = next((i["episode_metrics"] for i in last.values() if "episode_metrics" in i), {})
    return {**metrics, "return": ret}


def _agg(values: list[float], how: str = "mean") -> float:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan
    return float(np.mean(v) if how == "mean" else np.var(v) if how == "var" else np.max(v))


def evaluate(env: Any, policy: Any, episodes: int = 5, seed: int = 10_000,
             step_rewards: list[float] | None = None) -> dict[str, Any]:
    """Mean metrics over `episodes` from `seed`; `step_rewards` gets the first episode's reward per decision."""
    runs = [run_episode(env, policy, seed + k, step_rewards if k == 0 else None) for k in range(episodes)]
    return aggregate(runs)


def evaluate_seeds(env: Any, policy: Any, seeds: list[int],
                   on_episode: Callable[[int, dict[str, Any]], None] | None = None,
                   ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """`evaluate` on the given episode seeds: the aggregate and each episode's metrics, with its `seed` and,
    for a scenario family, what it drew (`episode_parameters`). `on_episode(seed, run)` after each episode."""
    runs = []
    for seed in seeds:
        run = {"seed": int(seed), **run_episode(env, policy, int(seed))}
        drawn = getattr(env, "episode_parameters", None)
        if drawn:
            run["episode_parameters"] = dict(drawn)
        runs.append(run)
        if on_episode is not None:
            on_episode(int(seed), run)
    return aggregate(runs), runs


def selection_key(metrics: dict[str, Any]) -> tuple[float, ...]:
    """How `seaair train --select-best` ranks its periodic evaluations, the smallest first: mission 1 by the mean
    cross-track error (every episode counts); mission 2 by the success rate (the highest first), then the
    fraction read (the fleet mission), then the UAV energy. A missing or NaN value ranks last."""
    def value(key: str, missing: float) -> float:
        v = metrics.get(key)
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else missing

    if "cross_track_mean_m" in metrics:
        return (value("cross_track_mean_m", math.inf),)
    if "success_rate" in metrics:
        return (-value("success_rate", 0.0), -value("fraction_read_mean", 0.0), value("uav_energy_wh_mean", math.inf))
    return (-value("return_mean", -math.inf),)


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The evaluation's metrics over episodes' metrics (run_episode's): means, the largest cross-track error,
    fractions; NaN where no episode has a value."""
    episodes = len(runs)
    out: dict[str, Any] = {"episodes": episodes}
    if runs and "cross_track_mean_m" in runs[0]:
        for key in ("cross_track_mean_m", "cross_track_rms_m", "acquire_time_s", "laps", "within_tolerance_frac",
                    "cross_track_var_m2", "energy_wh"):
            out[key] = _agg([r.get(key) for r in runs])
        out["cross_track_max_m"] = _agg([r.get("cross_track_max_m") for r in runs], "max")
        out["cross_track_mean_worst_m"] = _agg([r.get("cross_track_mean_m") for r in runs], "max")  # worst episode
        # each episode's fraction of its USVs that acquired their isotherm / whose mean exceeded lost_mean_m
        out["acquired_frac"] = _agg([r.get("acquired") for r in runs])
        out["lost_frac"] = _agg([r.get("lost") for r in runs])
    elif runs and "usvs_read" in runs[0]:
        out["success_rate"] = float(np.mean([bool(r["success"]) for r in runs]))
        out["usvs_read_mean"] = _agg([r["usvs_read"] for r in runs])
        out["uav_energy_wh_mean"] = _agg([r["uav_energy_wh"] for r in runs])
        out["uav_distance_km_mean"] = _agg([r["uav_distance_km"] for r in runs])
        out["uav_energy_left_wh_mean"] = _agg([r["uav_energy_left_wh"] for r in runs])
        out["mission_time_s_mean"] = _agg([r["mission_time_s"] for r in runs])
        if "uav_distance_ratio" in runs[0]:  # against the link-aware lower bounds (orchestrator.envs.bounds)
            out["uav_distance_ratio_mean"] = _agg([r["uav_distance_ratio"] for r in runs])
            out["uav_energy_ratio_mean"] = _agg([r.get("uav_energy_ratio") for r in runs])
            out["uav_battery_empty_rate"] = float(np.mean([bool(r.get("uav_battery_empty")) for r in runs]))
            out["uav_reserve_return_rate"] = float(np.mean([bool(r.get("uav_reserve_return")) for r in runs]))
        if "usv_cross_track_mean_m" in runs[0]:  # the USVs' tracking while the mission needed them
            means = [r.get("usv_cross_track_mean_m") for r in runs]
            out["usv_cross_track_mean_m"] = _agg(means)
            out["usv_cross_track_mean_worst_m"] = _agg(means, "max")
            out["usv_cross_track_max_m"] = _agg([r.get("usv_cross_track_max_m") for r in runs], "max")
        if "fraction_read" in runs[0]:  # the fleet mission (orchestrator.envs.fleet)
            out["fraction_read_mean"] = _agg([r["fraction_read"] for r in runs])
            out["fraction_read_min"] = -_agg([-r["fraction_read"] for r in runs], "max")
            out["all_read_rate"] = float(np.mean([r["usvs_read"] == r["usvs"] for r in runs]))
            out["usvs_read_per_wh_mean"] = _agg([r["usvs_read_per_wh"] for r in runs])
            out["time_to_read_all_s_mean"] = _agg([r["time_to_read_all_s"] for r in runs])
            out["uav_near_misses_mean"] = _agg([r["uav_near_misses"] for r in runs])
            out["uavs_battery_empty_mean"] = _agg([r["uavs_battery_empty"] for r in runs])
            out["uavs_reserve_return_mean"] = _agg([r.get("uavs_reserve_return") for r in runs])
    out["return_mean"] = _agg([r["return"] for r in runs])
    return out
