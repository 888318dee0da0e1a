"""Mission-1 learning over training seeds (issue 16, items 4 and 7): DDPG policies, one per training seed, beside
the contour tracker on the same held-out seeds (from 1000000, which training never uses).

Groups of variants, each with its own policies:
- eddy: isotherm-eddy and isotherm-eddy-random. Targets for the median training seed: mean cross-track <= 0.8x the
  tracker's on each, with a smaller spread over the episodes (standard deviation of the episodes' means).
- paper: isotherm-paper-random at sensor noise 0, 1, 2 and 3 times the paper's (sigma = 0.707 degC). Targets:
  <= 1.0x the tracker's at every level, with a smaller spread.
- isotherm-paper: the paper replica itself (its fixed start and ellipse) at sensor noise 0, 1 and 2 times the
  paper's, for the policies trained on it alone (the shipped isotherm-paper-ddpg's command, one per seed).
  Target: <= 1.0x the tracker's at every level, with a smaller spread.

Per variant and controller: the mean cross-track error over every USV of every episode (one that never acquires
counts with its whole episode), its spread over the episodes, the worst episode, the acquired and lost fractions,
the mean laps in the commanded direction and the worst episode's (negative: it ran the wrong way round).
Over the training seeds: each seed's mean over the tracker's per variant, the median seed (by its mean ratio over
the group's variants; the upper median of an even count), the ratios' median, mean, min and max, and the targets
checked for the median seed. Prints JSON and writes bench/results/mission1_learning.json.

    .venv/bin/python bench/mission1_learning.py [--episodes 30] [--workers 1] [--group GROUP[:LABEL]=DIR[,DIR...]] ...

Default: the shipped policies (isotherm-eddy-ddpg for eddy, isotherm-paper-ddpg for paper and isotherm-paper; one
seed each). A group
may come more than once under labels (eddy:default=..., eddy:residual=...: one preset's seeds each). The README's
5-seed results ran one such group per preset, each policy trained by the command in its config.json.
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from publish import invocation, machine, publish  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import evaluate_seeds, json_safe  # noqa: E402
from seaair.orchestrator.families import HELDOUT_SEED_MIN  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.runs import build  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "mission1_learning.json"
BASELINE = "contour"
PAPER_NOISE = 0.7071067811865476  # degC: the paper replica's sensor noise
# group -> (variants: name -> (scenario, sets), target ratio to the tracker, shipped policy)
GROUPS: dict[str, tuple[dict[str, tuple[str, dict[str, Any]]], float, str]] = {
    "eddy": ({"isotherm-eddy": ("isotherm-eddy", {}),
              "isotherm-eddy-random": ("isotherm-eddy-random", {})}, 0.8, "isotherm-eddy-ddpg"),
    "paper": ({f"isotherm-paper-random-{k}x-noise": ("isotherm-paper-random", {"eddy.noise_std": k * PAPER_NOISE})
               for k in (0, 1, 2, 3)}, 1.0, "isotherm-paper-ddpg"),
    "isotherm-paper": ({f"isotherm-paper-{k}x-noise": ("isotherm-paper", {"eddy.noise_std": k * PAPER_NOISE})
                        for k in (0, 1, 2)}, 1.0, "isotherm-paper-ddpg"),
}
KEYS = ("cross_track_mean_m", "cross_track_mean_worst_m", "acquired_frac", "lost_frac", "within_tolerance_frac", "laps")


def evaluate(scenario_name: str, sets: dict[str, Any], spec: str, seeds: list[int]) -> dict[str, Any]:
    env, acting = build(load_scenario(scenario_name, sets), spec)
    try:
        summary, runs = evaluate_seeds(env, acting, seeds)
    finally:
        env.close()
    means = [r["cross_track_mean_m"] for r in runs if r.get("cross_track_mean_m") is not None]
    laps = [r["laps"] for r in runs if r.get("laps") is not None]
    return {"metrics": {**{k: summary.get(k) for k in KEYS},
                        "cross_track_mean_std_m": statistics.pstdev(means) if len(means) > 1 else None,
                        "laps_min": min(laps, default=None)}}  # < 0: the worst episode ran the wrong way round


def over_seeds(rows: dict[str, dict[str, Any]], policies: list[str], target: float) -> dict[str, Any]:
    """Each seed's ratios to the tracker, the median seed and the targets for it."""
    def m(variant: str, spec: str, key: str = "cross_track_mean_m") -> float | None:
        return rows[variant][spec]["metrics"][key]

    ratio = {p: {v: (m(v, p) / m(v, BASELINE) if m(v, p) is not None and m(v, BASELINE) else None) for v in rows}
             for p in policies}
    score = {p: statistics.fmean([r if r is not None else 99.0 for r in ratio[p].values()]) for p in policies}
    ranked = sorted(policies, key=lambda p: score[p])
    median = ranked[len(ranked) // 2]
    out: dict[str, Any] = {"seeds": len(ranked), "median_seed": median, "best_seed": ranked[0],
                           "worst_seed": ranked[-1], "mean_ratio_per_seed": score, "target_ratio": target}
    for v in rows:
        vals = [ratio[p][v] for p in ranked if ratio[p][v] is not None]
        out[v] = {"ratio_per_seed": {p: ratio[p][v] for p in ranked}, "median_seed_ratio": ratio[median][v],
                  "median": statistics.median(vals) if vals else None,
                  "mean": statistics.fmean(vals) if vals else None,
                  "min": min(vals, default=None), "max": max(vals, default=None)}
    out["targets_median_seed"] = {
        v: {"ratio_at_most_target": (ratio[median][v] or 99.0) <= target,
            "smaller_spread": (m(v, median, "cross_track_mean_std_m") or 1e9)
            < (m(v, BASELINE, "cross_track_mean_std_m") or 0.0)} for v in rows}
    out["targets_met"] = all(all(t.values()) for t in out["targets_median_seed"].values())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=30, help="held-out seeds per variant (default 30)")
    ap.add_argument("--group", action="append", default=None, metavar="GROUP[:LABEL]=DIR[,DIR...]",
                    help="a group (" + ", ".join(GROUPS) + "), a label and its policies, one per training seed "
                         "(repeatable; default: " + ", ".join(f"{g}={v[2]}" for g, v in GROUPS.items()) + ")")
    ap.add_argument("--workers", type=int, default=1, help="processes evaluating controllers side by side")
    ap.add_argument("--out", type=Path, default=RESULT, help="where to write the JSON")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    groups = ({k: v.split(",") for k, v in (g.split("=", 1) for g in args.group)} if args.group
              else {g: [v[2]] for g, v in GROUPS.items()})
    unknown = sorted({g.split(":", 1)[0] for g in groups} - set(GROUPS))
    if unknown:
        ap.error(f"unknown group {', '.join(unknown)}; groups are {', '.join(GROUPS)}")
    seeds = list(range(HELDOUT_SEED_MIN, HELDOUT_SEED_MIN + args.episodes))
    t0 = time.perf_counter()
    jobs = {(group, name, spec): (scenario_name, sets, spec, seeds)
            for group, policies in groups.items()
            for name, (scenario_name, sets) in GROUPS[group.split(":", 1)[0]][0].items()
            for spec in (BASELINE, *policies)}
    bar = tqdm(total=len(jobs), disable=args.quiet, unit="controller", file=sys.stderr, dynamic_ncols=True)
    with ProcessPoolExecutor(args.workers) as pool:  # each controller on a variant's seeds, in its own process
        futures = {key: pool.submit(evaluate, *job) for key, job in jobs.items()}
        for f in futures.values():
            f.add_done_callback(lambda _: bar.update())
        done = {key: f.result() for key, f in futures.items()}
    bar.close()
    out: dict[str, Any] = {}
    for group, policies in groups.items():
        variants, target, _ = GROUPS[group.split(":", 1)[0]]
        rows = {name: {spec: done[group, name, spec] for spec in (BASELINE, *policies)} for name in variants}
        out[group] = {"variants": {v: {"sets": variants[v][1], "scenario": variants[v][0], "controllers": rows[v]}
                                   for v in rows},
                      "learned": over_seeds(rows, policies, target)}
    publish(json_safe({"benchmark": "mission1_learning", "command": invocation(), "machine": machine(),
                       "seeds": [seeds[0], seeds[-1]], "groups": out,
                       "elapsed_s": round(time.perf_counter() - t0, 1)}), args.out)


if __name__ == "__main__":
    sys.exit(main())
