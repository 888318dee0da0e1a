"""The fleet learner against the fleet planner (issue 17, item 4; issue 16, item 7): shared-actor policies
trained on fleet-24, one per training seed (agents/pretrained/fleet-24-shared, or --policy DIR ...), beside the
fleet planner on the same held-out seeds of fleet-24 and, zero-shot, of fleet-100 (the fleet-heldout suite's
variants and seeds), and their training curves.

Over the training seeds: each seed's fraction of USVs read and UAV energy over the planner's on both fleets,
their median, mean, min and max, and the median seed (ranked by the fraction read on fleet-24, the mission's
goal, then by its energy; the upper median of an even count), whose numbers stand under "fleet24" and
"fleet100_zero_shot" with the goals checked for it.

The curves come from each policy folder's history.json (every training episode: exploration on, seeds 0 ..
episodes - 1) and training.mcap (the evaluations during training, every eval_every episodes on seeds 10000
..); the planner runs on those evaluation seeds too, so each curve has the number to beat beside it. They are
drawn into bench/results/fleet_learning.png. Prints JSON and writes bench/results/fleet_learning.json.

    .venv/bin/python bench/fleet_learning.py [--policy DIR [DIR ...]] [--episodes N] [--workers N] [--out FILE]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from publish import machine, publish  # noqa: E402
from suite import compact  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import json_safe  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.suites import evaluate_variant, load_suite  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "fleet_learning.json"
POLICY = ROOT / "agents" / "pretrained" / "fleet-24-shared"
SUITE = "fleet-heldout"
KEYS = ("fraction_read_mean", "fraction_read_min", "all_read_rate", "success_rate", "uav_energy_wh_mean",
        "usvs_read_per_wh_mean", "time_to_read_all_s_mean", "uavs_battery_empty_mean", "uavs_reserve_return_mean",
        "uav_near_misses_mean")
ROLLING = 20  # training episodes per point of the exploration curve


def side_by_side(variant: dict[str, Any]) -> dict[str, Any]:
    pol, base = variant["policy"]["metrics"], variant["baseline"]["metrics"]
    e_p, e_b = pol.get("uav_energy_wh_mean"), base.get("uav_energy_wh_mean")
    ratio = e_p / e_b if e_p is not None and e_b else None
    read = pol.get("fraction_read_mean")
    return {"policy": {k: pol.get(k) for k in KEYS}, "planner": {k: base.get(k) for k in KEYS},
            "energy_over_planner": ratio,
            "goal": {"fraction_read_at_least_0_98": read is not None and read >= 0.98,
                     "energy_at_most_planner": ratio is not None and ratio <= 1.0}}


def training_curves(folder: Path, env_scenario: str) -> dict[str, Any]:
    """Exploration episodes (rolling means), evaluations during training, and the planner on the same
    evaluation seeds."""
    from seaair.agents.evaluate import evaluate
    from seaair.orchestrator.scenario import load_scenario
    from seaair.orchestrator.trace import read_trace
    from seaair.reports.data import load_training
    from seaair.runs import build

    config = json.loads((folder / "config.json").read_text(encoding="utf-8"))
    history = json.loads((folder / "history.json").read_text(encoding="utf-8"))
    evals = load_training(read_trace(folder / "training.mcap")).evals
    eval_episodes = int(config["hyperparameters"]["eval_episodes"])
    env, planner = build(load_scenario(env_scenario, config.get("sets") or {}), "planner")
    try:
        planner_eval = evaluate(env, planner, episodes=eval_episodes, seed=10_000)
    finally:
        env.close()

    def rolling(key: str) -> list[float | None]:
        vals = np.array([np.nan if r.get(key) is None else float(r[key]) for r in history])
        out = []
        for i in range(len(vals)):
            window = vals[max(0, i + 1 - ROLLING):i + 1]
            window = window[np.isfinite(window)]
            out.append(float(window.mean()) if window.size else None)
        return out

    def column(key: str) -> list[float | None]:
        return [None if not np.isfinite(x) else float(x) for x in np.asarray(evals.get(key, []), dtype=float)]

    return {"command": config.get("command"), "episodes": len(history), "eval_episodes": eval_episodes,
            "exploration": {"episode": [int(r["episode"]) for r in history], "rolling": ROLLING,
                            "fraction_read": rolling("fraction_read"), "uav_energy_wh": rolling("uav_energy_wh")},
            "evaluation": {"episode": [int(x) for x in evals.get("episode", [])],
                           "fraction_read_mean": column("fraction_read_mean"),
                           "uav_energy_wh_mean": column("uav_energy_wh_mean")},
            "planner_on_evaluation_seeds": {k: planner_eval.get(k) for k in KEYS}}


def evaluate_job(job: tuple[str, str, dict[str, Any], str, list[int]]) -> dict[str, Any]:
    """One controller on one fleet variant (a process of its own with --workers)."""
    _name, scenario, sets, spec, seeds = job
    return evaluate_variant(load_scenario(scenario, sets), spec, seeds)


def over_seeds(per_seed: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Each training seed's fraction read and energy over the planner's on both fleets; the median seed."""
    def key(p: str) -> tuple[float, float]:
        f24 = per_seed[p]["fleet24"]
        return -(f24["policy"]["fraction_read_mean"] or 0.0), f24["energy_over_planner"] or 99.0

    ranked = sorted(per_seed, key=key)  # best first
    out: dict[str, Any] = {"seeds": len(ranked), "median_seed": ranked[len(ranked) // 2], "best_seed": ranked[0],
                           "worst_seed": ranked[-1]}
    for fleet in ("fleet24", "fleet100_zero_shot"):
        for name, get in (("fraction_read", lambda r: r["policy"]["fraction_read_mean"]),
                          ("energy_over_planner", lambda r: r["energy_over_planner"])):
            per = {p: get(per_seed[p][fleet]) for p in ranked}
            vals = [x for x in per.values() if x is not None]
            out[f"{fleet}_{name}"] = {"per_seed": per, "median": statistics.median(vals) if vals else None,
                                      "mean": statistics.fmean(vals) if vals else None,
                                      "min": min(vals, default=None), "max": max(vals, default=None)}
    return out


def draw(curves: dict[str, dict[str, Any]], result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    median = result["over_seeds"]["median_seed"]
    first = curves[median]
    pl = first["planner_on_evaluation_seeds"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, key, eval_key, label, scale in (
            (axes[0], "fraction_read", "fraction_read_mean", "USVs read (%)", 100.0),
            (axes[1], "uav_energy_wh", "uav_energy_wh_mean", "UAV energy, all UAVs (Wh)", 1.0)):
        ex = first["exploration"]
        y = [np.nan if v is None else v * scale for v in ex[key]]
        ax.plot(ex["episode"], y, color="0.6", lw=1,
                label=f"median seed's training episodes (exploring; mean of {ex['rolling']})")
        for i, (policy, c) in enumerate(curves.items()):
            ev = c["evaluation"]
            y = [np.nan if v is None else v * scale for v in ev[eval_key]]
            mine = policy == median
            ax.plot(ev["episode"], y, "o-" if mine else "-", color="C0" if mine else f"C{i + 1}",
                    ms=4, lw=1.6 if mine else 0.8, alpha=1.0 if mine else 0.6,
                    label=f"{Path(policy).name}: evaluation ({c['eval_episodes']} seeds from 10000)"
                          + (", the median seed" if mine else ""))
        if pl.get(eval_key) is not None:
            ax.axhline(pl[eval_key] * scale, color="C3", ls="--", lw=1.2, label="fleet planner, same seeds")
        ax.set_xlabel("training episode")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, loc="lower right")
    f24 = result["fleet24"]
    fig.suptitle(f"shared actors on fleet-24, {len(curves)} training seeds: the median seed holds out "
                 f"{f24['policy']['fraction_read_mean'] * 100:.1f} % read, "
                 f"{f24['energy_over_planner']:.3f}x the planner's energy", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", type=Path, nargs="+", default=[POLICY],
                    help="trained shared policy folders, one per training seed (default: the shipped "
                         "fleet-24-shared); each needs config.json, history.json and training.mcap for the curves")
    ap.add_argument("--episodes", type=int, default=None, help="the first N of the suite's 20 seeds (default all)")
    ap.add_argument("--workers", type=int, default=1, help="processes evaluating controllers side by side")
    ap.add_argument("--out", type=Path, default=RESULT, help="where to write the JSON (default "
                    "bench/results/fleet_learning.json; the figure goes beside it as .png)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    if len(set(args.policy)) != len(args.policy):
        ap.error("--policy: each folder once")
    t0 = time.perf_counter()
    suite = load_suite(SUITE)
    seeds = suite.seeds[:args.episodes] if args.episodes else list(suite.seeds)
    specs = [suite.baseline, *map(str, args.policy)]
    jobs = [(v.name, v.scenario, v.sets, spec, seeds) for v in suite.variants for spec in specs]
    with ProcessPoolExecutor(max(1, args.workers)) as pool:
        done = list(tqdm(pool.map(evaluate_job, jobs), total=len(jobs), disable=args.quiet, unit="controller",
                         desc="fleet held out", file=sys.stderr, dynamic_ncols=True))
    rows = {(job[0], job[3]): r for job, r in zip(jobs, done)}
    mission = {v.name: load_scenario(v.scenario, v.sets).mission.get("kind") for v in suite.variants}

    def variant(v: Any, spec: str) -> dict[str, Any]:  # the suite's row for one policy
        return {"name": v.name, "scenario": v.scenario, "sets": v.sets, "mission": mission[v.name], "family": [],
                "policy": rows[(v.name, spec)], "baseline": rows[(v.name, suite.baseline)]}

    names = {"fleet-24": "fleet24", "fleet-100-zero-shot": "fleet100_zero_shot"}
    per_seed = {spec: {names[v.name]: side_by_side(variant(v, spec)) for v in suite.variants} for spec in specs[1:]}
    summary = over_seeds(per_seed)
    median = summary["median_seed"]
    result: dict[str, Any] = {
        "benchmark": "fleet_learning",
        "command": "python bench/fleet_learning.py"
                   + (" --policy " + " ".join(map(str, args.policy)) if args.policy != [POLICY] else "")
                   + (f" --episodes {args.episodes}" if args.episodes else "")
                   + (f" --workers {args.workers}" if args.workers > 1 else ""),
        "machine": machine(),
        "seeds": seeds,
        **per_seed[median],
        "over_seeds": summary,
        "per_seed": per_seed,
    }
    curves = {spec: training_curves(Path(spec), "fleet-24") for spec in specs[1:]}
    result["training"] = curves[median]
    result["training_per_seed"] = {spec: {k: c[k] for k in ("command", "episodes", "evaluation")}
                                   for spec, c in curves.items()}
    result["suite"] = [compact(variant(v, median)) for v in suite.variants]
    figure = args.out.with_suffix(".png")
    draw(curves, result, figure)
    result["figure"] = str(figure.relative_to(ROOT)) if figure.is_relative_to(ROOT) else str(figure)
    result["elapsed_s"] = round(time.perf_counter() - t0, 1)
    publish(json_safe(result), args.out)


if __name__ == "__main__":
    sys.exit(main())
