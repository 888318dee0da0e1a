"""The classical baselines over seeds: what a learned controller has to beat.

Mission 1: the contour tracker (agents/baselines/contour.py) on isotherm-paper and isotherm-eddy, with the
scenario's sensor noise and without: means and medians over seeds of the episode metrics (for several
USVs, each episode's metric is the mean over its USVs).
Mission 2: the schedule planner (agents/baselines/planner.py, headings by the contour tracker) and, as a
reference, the contour tracker at nominal speeds (USVs at their start speed, the UAV at best range) on
rendezvous-paper and rendezvous-eddy, noise on and off, BeiDou messages and ideal communication: success
rate, USVs read, the UAV's energy and distance (mean and median), its distance over the scenario's lower
bound, and energy relative to the planner.

Seeds go through env.reset(seed=s). Without noise and with start_jitter_m = 0 (all shipped scenarios) an
episode does not depend on its seed, so noise-free configurations run --noise-free-seeds seeds (default
5; their spread is zero) and say so ("deterministic": true).
Prints JSON and writes bench/results/baselines.json.

    .venv/bin/python bench/baselines.py [--seeds 50] [--mission1-seeds 16] [--noise-free-seeds 5] [--procs 2]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from multiprocessing import get_context  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import acquired_fraction  # noqa: E402
from seaair.agents.policy import load_policy  # noqa: E402
from seaair.orchestrator.envs import make  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

RESULT = ROOT / "bench" / "results" / "baselines.json"
MISSION1 = ("isotherm-paper", "isotherm-eddy")
MISSION2 = ("rendezvous-paper", "rendezvous-eddy")
M1_KEYS = ("cross_track_mean_m", "cross_track_rms_m", "cross_track_max_m", "acquire_time_s", "laps",
           "within_tolerance_frac", "energy_wh")
M2_KEYS = ("uav_energy_wh", "uav_distance_km", "uav_distance_ratio", "uav_energy_ratio", "mission_time_s")
NOISE_OFF = {"eddy.noise_std": 0.0}
CHUNK = 5  # seeds per task: one env per task, reset between seeds

_ENVS: dict[str, object] = {}


def _env(scenario: str, sets: dict, mission: dict):
    """One env per configuration and worker process (fast reset between episodes)."""
    key = json.dumps([scenario, sets, mission], sort_keys=True)
    if key not in _ENVS:
        _ENVS[key] = make(load_scenario(scenario, sets or None), **mission)
    return _ENVS[key]


def run_task(task: tuple) -> tuple[str, list[dict]]:
    """Episodes of one configuration for a few seeds: [{"seed": s, **metrics}]."""
    key, scenario, spec, sets, mission, seeds = task
    env = _env(scenario, sets, mission)
    policy = load_policy(spec, env)
    out = []
    for seed in seeds:
        obs, infos = env.reset(seed=seed)
        policy.reset(env)
        metrics = None
        while env.agents:
            obs, _, _, _, infos = env.step(policy.act({a: obs[a] for a in env.agents}, infos))
            for info in infos.values():
                metrics = info.get("episode_metrics", metrics)
        out.append({"seed": seed, **(metrics or {})})
    return key, out


def _stats(values: list[float]) -> dict[str, float | None]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"mean": None, "median": None, "min": None, "max": None}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def summarize_mission1(runs: list[dict]) -> dict:
    out = {"episodes": len(runs)}
    for k in M1_KEYS:
        out[k] = _stats([r.get(k, math.nan) for r in runs])
    out["acquired_frac"] = acquired_fraction(runs)
    out["lap_ok_frac"] = float(np.mean([r.get("laps", 0.0) >= 1.0 for r in runs]))
    return out


def summarize_mission2(runs: list[dict]) -> dict:
    out = {"episodes": len(runs),
           "success_rate": float(np.mean([bool(r.get("success")) for r in runs])),
           "usvs_read_mean": float(np.mean([r.get("usvs_read", 0) for r in runs])),
           "all_read_rate": float(np.mean([r.get("usvs_read", 0) == len(r.get("read_times_s", {})) for r in runs])),
           "landed_rate": float(np.mean([bool(r.get("uav_landed")) for r in runs])),
           "battery_empty": int(sum(bool(r.get("uav_battery_empty")) for r in runs))}
    for k in M2_KEYS:
        out[k] = _stats([r.get(k, math.nan) for r in runs])
    return out


def configurations(args) -> list[dict]:
    """Every configuration: its place in the result, what it runs, and its seeds."""
    confs = []
    seeds = list(range(1, args.seeds + 1))
    seeds1 = list(range(1, args.mission1_seeds + 1))
    quiet = list(range(1, args.noise_free_seeds + 1))
    for sc in MISSION1:
        for noise, sets in (("noise", {}), ("noise_free", NOISE_OFF)):
            confs.append({"path": ("mission1", sc, noise), "scenario": sc, "policy": "contour", "sets": sets,
                          "mission": {}, "seeds": seeds1 if noise == "noise" else quiet})
    for sc in MISSION2:
        for comms in ("beidou", "ideal"):
            for noise, sets in (("noise", {}), ("noise_free", NOISE_OFF)):
                for label, spec in (("planner", "planner"), ("contour+nominal", "contour")):
                    confs.append({"path": ("mission2", sc, comms, noise, label), "scenario": sc, "policy": spec,
                                  "sets": sets, "mission": {"comms": comms},
                                  "seeds": seeds if noise == "noise" else quiet})
    return confs


def _put(tree: dict, path: tuple, value) -> None:
    for p in path[:-1]:
        tree = tree.setdefault(p, {})
    tree[path[-1]] = value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=50, help="seeds per mission-2 configuration with noise")
    ap.add_argument("--mission1-seeds", type=int, default=16, help="seeds per mission-1 configuration with noise")
    ap.add_argument("--noise-free-seeds", type=int, default=5, help="seeds per noise-free configuration")
    ap.add_argument("--procs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", type=Path, default=RESULT)
    args = ap.parse_args()

    confs = configurations(args)
    by_key = {json.dumps(c["path"]): c for c in confs}
    tasks = [(k, c["scenario"], c["policy"], c["sets"], c["mission"], c["seeds"][i:i + CHUNK])
             for k, c in by_key.items() for i in range(0, len(c["seeds"]), CHUNK)]
    tasks.sort(key=lambda t: t[1].startswith("isotherm"))  # long episodes first
    runs: dict[str, list[dict]] = {k: [] for k in by_key}
    t0 = time.perf_counter()
    total = sum(len(t[5]) for t in tasks)
    with get_context("fork" if sys.platform == "linux" else "spawn").Pool(args.procs) as pool, \
            tqdm(total=total, unit="episode", desc="baselines") as bar:
        for key, out in pool.imap_unordered(run_task, tasks):
            runs[key].extend(out)
            bar.update(len(out))
    elapsed = time.perf_counter() - t0

    result: dict = {
        "command": "python bench/baselines.py " + " ".join(sys.argv[1:]),
        "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(), "procs": args.procs},
        "elapsed_s": round(elapsed, 1),
        "notes": {
            "noise": "the scenario's eddy.noise_std (isotherm-paper, rendezvous-paper: 0.707 degC, the paper's "
                     "variance 0.5; the eddy scenarios: 0.05 degC); noise_free: eddy.noise_std = 0",
            "deterministic": "noise-free episodes do not depend on the seed (start_jitter_m = 0)",
            "mission1": "per episode, each metric is the mean over the scenario's USVs (cross-track after "
                        "acquisition, from ground truth)",
            "mission2": "success: every USV read and the UAV landed, in one round trip; uav_distance_ratio, "
                        "uav_energy_ratio: distance flown and energy used over the episode's link-aware lower "
                        "bounds (orchestrator.envs.bounds)",
        },
    }
    for key, c in by_key.items():
        rs = sorted(runs[key], key=lambda r: r["seed"])
        summary = summarize_mission1(rs) if c["path"][0] == "mission1" else summarize_mission2(rs)
        summary["seeds"] = [c["seeds"][0], c["seeds"][-1]]
        summary["deterministic"] = c["sets"] == NOISE_OFF
        _put(result, c["path"], summary)
    for sc in MISSION2:
        for comms in ("beidou", "ideal"):
            for noise in ("noise", "noise_free"):
                node = result["mission2"][sc][comms][noise]
                e_plan = node["planner"]["uav_energy_wh"]["mean"]
                e_ref = node["contour+nominal"]["uav_energy_wh"]["mean"]
                if e_plan and e_ref:
                    node["contour+nominal"]["energy_vs_planner"] = e_ref / e_plan
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
