"""Mission-2 learning on the random families (issue 16, items 3 and 7): MADDPG policies trained on
rendezvous-paper-random and rendezvous-eddy-random with the "mission" observation (the plan's launch time,
battery, radio range and BeiDou period), one per training seed, beside the schedule planner and "planner +
the best constant offset" (agents/baselines/offset.py, fitted on training seeds 0-4 of the same family) on
the same held-out seeds (from 1000000; sensor noise and BeiDou messages on, as the families are).

Per family and controller: success (all read, landed), UAV distance and energy over the link-aware lower
bounds (orchestrator/envs/bounds.py), UAV energy, crashes (battery empty) and reserve returns. Over the
training seeds: each seed's energy over each baseline's on the same seeds, their median, mean, spread and
worst seed, which seed is the median one, and the issue's targets (success >= 0.98, distance <= 1.10x the
bound, energy <= 0.95x the planner's and below planner-offset's, and planner-offset-shielded's: the same
inside the read shield, the baseline of a shielded residual) checked for the median seed. Prints JSON
and writes bench/results/mission2_learning.json.

    .venv/bin/python bench/mission2_learning.py [--episodes 100] [--family SCENARIO=DIR[,DIR...] ...] [--out FILE]

Default: the shipped policies (one seed each). The README's 5-seed result ran
--family rendezvous-paper-random=OUT/paper-s0,...,OUT/paper-s4 (and eddy), each trained by
seaair train SCENARIO --algo maddpg --seed S --set 'mission.observation="mission"' --out OUT/...-sS.
A fixed scenario is a family of one: --family rendezvous-paper=DIR,... evaluates the shipped fixed-scenario
policies' seeds the same way (bench/results/mission2_learning_fixed.json; --preset scratch's seeds on
rendezvous-paper-random: mission2_learning_scratch.json; the default preset's seeds trained with --episodes 600:
mission2_learning_600.json; the default preset's seeds with the read shield put round them at evaluation,
--shield: mission2_learning_shield_{eddy,paper}.json; --preset shielded's seeds, trained with the shield:
mission2_learning_shielded_{eddy,paper}.json; the default preset's seeds trained with --select-best
--eval-episodes 20, with half of the training's radio ranges from 2-2.6 km, and with half of its episodes at
both a 2-2.3 km radio and a late launch, without and with --shield: mission2_learning_select_best_{paper,
shield_paper}.json, mission2_learning_radio_{paper,shield_paper}.json and mission2_learning_hard_{...}.json).

Each family's baselines take the USVs' headings from the learned policies' heading controller (their config's
"heading"; --heading overrides), so that only the speeds differ: with a DDPG heading controller they run as
planner@POLICY, ..., and the classical hybrid (`planner`: contour headings) is evaluated beside them, with the
USVs' mean cross-track distance (usv_cross_track_mean_m) in every row (mission2_learning_hybrid_eddy.json and
_hybrid_eddy_random.json: the policies trained with --heading isotherm-eddy-ddpg).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from publish import invocation, machine, publish  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import evaluate_seeds, json_safe  # noqa: E402
from seaair.agents.policy import SHIELD_SUFFIX, policy_info  # noqa: E402
from seaair.orchestrator.families import HELDOUT_SEED_MIN  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.runs import build  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "mission2_learning.json"
FAMILIES = {"rendezvous-paper-random": "rendezvous-paper-random-maddpg",
            "rendezvous-eddy-random": "rendezvous-eddy-random-maddpg"}
BASELINES = ("planner", "planner-offset", "planner-offset-shielded")
KEYS = ("success_rate", "usvs_read_mean", "uav_energy_wh_mean", "uav_distance_km_mean", "uav_distance_ratio_mean",
        "uav_energy_ratio_mean", "uav_battery_empty_rate", "uav_reserve_return_rate", "usv_cross_track_mean_m",
        "usv_cross_track_mean_worst_m")


def ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def heading_of(spec: str) -> str:
    """The heading controller a trained mission-2 policy acts with."""
    return policy_info(spec).config["hyperparameters"].get("heading", "contour")


def evaluate(scenario: Any, spec: str, seeds: list[int], bar: Any, shield: bool = False) -> dict[str, Any]:
    # shield: a trained MADDPG residual, shielded at evaluation whatever its preset (`NAME+shield`)
    env, acting = build(scenario, spec + SHIELD_SUFFIX if shield else spec)
    try:
        summary, runs = evaluate_seeds(env, acting, seeds, on_episode=lambda *_: bar.update())
    finally:
        env.close()
    return {"metrics": {k: summary.get(k) for k in KEYS},
            "failed_seeds": [r["seed"] for r in runs if not r.get("success")]}


def over_seeds(per_seed: dict[str, dict[str, Any]], baselines: dict[str, Any]) -> dict[str, Any]:
    """Per training seed its energy over each baseline's; the median seed (by UAV energy, the upper median
    of an even count), mean, spread and worst seed; the targets for the median seed."""
    energy = {p: r["metrics"]["uav_energy_wh_mean"] for p, r in per_seed.items()}
    ranked = sorted(per_seed, key=lambda p: (energy[p] is None, energy[p] or 0.0))
    median = ranked[len(ranked) // 2]
    out: dict[str, Any] = {"median_seed": median, "worst_seed": ranked[-1], "seeds": len(ranked)}
    for b, r in baselines.items():
        ratios = [ratio(energy[p], r["metrics"]["uav_energy_wh_mean"]) for p in ranked]
        vals = [x for x in ratios if x is not None]
        out[f"energy_over_{b}"] = {"per_seed": dict(zip(ranked, ratios)), "median": ratios[len(ranked) // 2],
                                   "mean": sum(vals) / len(vals) if vals else None,
                                   "min": min(vals, default=None), "max": max(vals, default=None)}
    success = [per_seed[p]["metrics"]["success_rate"] or 0.0 for p in ranked]
    out["success_rate"] = {"median_seed": success[len(ranked) // 2], "min": min(success), "max": max(success)}
    m = per_seed[median]["metrics"]
    out["targets_median_seed"] = {
        "success_at_least_0_98": (m["success_rate"] or 0.0) >= 0.98,
        "distance_at_most_1_10_bound": (m["uav_distance_ratio_mean"] or 99.0) <= 1.10,
        "energy_at_most_0_95_planner": (out["energy_over_planner"]["median"] or 99.0) <= 0.95,
        "energy_below_planner_offset": (out["energy_over_planner-offset"]["median"] or 99.0) < 1.0,
        "energy_below_planner_offset_shielded": (out["energy_over_planner-offset-shielded"]["median"] or 99.0) < 1.0}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100, help="held-out seeds per family (default 100)")
    ap.add_argument("--family", action="append", default=None, metavar="SCENARIO=DIR[,DIR...]",
                    help="a family and its policies, one per training seed (repeatable; default: "
                         + ", ".join(f"{k}={v}" for k, v in FAMILIES.items()) + ")")
    ap.add_argument("--out", type=Path, default=RESULT, help="where to write the JSON")
    ap.add_argument("--shield", action="store_true",
                    help="evaluate the learned policies inside the read shield (agents/shield.py) "
                         "whatever preset trained them (the baselines as they are); the JSON's \"shielded\" records it")
    ap.add_argument("--heading", default=None, metavar="POLICY",
                    help="the USVs' heading controller of the baselines (contour or a DDPG policy: planner@POLICY "
                         "...; default: the learned policies', from their config); with a DDPG policy the contour "
                         "tracker's planner is evaluated beside them too, as the classical hybrid")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    families = ({k: v.split(",") for k, v in (f.split("=", 1) for f in args.family)} if args.family
                else {k: [v] for k, v in FAMILIES.items()})
    seeds = list(range(HELDOUT_SEED_MIN, HELDOUT_SEED_MIN + args.episodes))
    t0 = time.perf_counter()
    headings = {f: args.heading or heading_of(p[0]) for f, p in families.items()}
    runs = sum(len(p) + len(BASELINES) + (headings[f] != "contour") for f, p in families.items())  # per seed
    bar = tqdm(total=runs * len(seeds), disable=args.quiet, unit="episode", file=sys.stderr, dynamic_ncols=True)
    out: dict[str, Any] = {}
    for scenario_name, policies in families.items():
        scenario = load_scenario(scenario_name)
        rows: dict[str, Any] = {}
        heading = headings[scenario_name]
        baseline_specs = BASELINES if heading == "contour" else tuple(f"{b}@{heading}" for b in BASELINES)
        references = () if heading == "contour" else ("planner",)
        for spec in (*baseline_specs, *references, *policies):
            bar.set_description(f"{scenario_name}: {Path(spec).name}")
            rows[spec] = evaluate(scenario, spec, seeds, bar, shield=args.shield and spec in policies)
        baselines = {b: rows[spec] for b, spec in zip(BASELINES, baseline_specs)}
        out[scenario_name] = {"heading": heading, "controllers": rows,
                              "learned": over_seeds({p: rows[p] for p in policies}, baselines)}
    bar.close()
    publish(json_safe({"benchmark": "mission2_learning", "command": invocation(), "machine": machine(),
                       "seeds": [seeds[0], seeds[-1]], "shielded": args.shield, "families": out,
                       "elapsed_s": round(time.perf_counter() - t0, 1)}), args.out)


if __name__ == "__main__":
    sys.exit(main())
