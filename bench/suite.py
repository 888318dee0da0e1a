"""The held-out evaluation suites (seaair.suites): each policy beside its baseline on every variant of the
suite and the same held-out seeds, as `seaair eval --suite NAME --json` runs them.

By default both shipped suites, mission1-heldout (the shipped DDPG policies against the contour tracker)
and mission2-heldout (the shipped MADDPG policies against the schedule planner), each variant with the
policy its suite names. Per variant: both aggregates (agents.evaluate), the spread of the headline metrics
(standard deviation, worst episode), each episode's headline values in seed order, and the ratio of the
policy's headline mean to the baseline's (mission 1: mean cross-track error; mission 2: UAV energy; below 1
the policy is better). A metric without a value is null.
Prints JSON and writes bench/results/suite.json.

    .venv/bin/python bench/suite.py [--suite NAME ...] [--policy P] [--episodes N] [--out FILE]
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

from seaair.suites import SPREAD, load_suite, run_suite  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "suite.json"
SUITES = ("mission1-heldout", "mission2-heldout")
HEADLINE = {"isotherm": ("cross_track_mean_m", "cross_track_mean_m"),
            "rendezvous": ("uav_energy_wh_mean", "uav_energy_wh"), "fleet": ("uav_energy_wh_mean", "uav_energy_wh")}
FLAGS = {"isotherm": "acquire_time_s", "rendezvous": "success", "fleet": "success"}


def compact(variant: dict[str, Any]) -> dict[str, Any]:
    """A variant's result without the full per-episode records: headline values per episode, in seed order."""
    mission = variant["mission"]
    mean_key, episode_key = HEADLINE.get(mission, (None, None))
    out = {k: variant[k] for k in ("name", "scenario", "sets", "mission", "family")}
    for role in ("policy", "baseline"):
        r = variant[role]
        per_episode = {key: [e.get(key) for e in r["episodes"]] for key in SPREAD.get(mission, {})}
        if mission in FLAGS:
            per_episode[FLAGS[mission]] = [e.get(FLAGS[mission]) for e in r["episodes"]]
        out[role] = {"name": r["name"], "metrics": r["metrics"], "spread": r["spread"], "per_episode": per_episode}
    if mean_key:
        p, b = out["policy"]["metrics"].get(mean_key), out["baseline"]["metrics"].get(mean_key)
        out["headline"] = {"metric": mean_key, "policy": p, "baseline": b,
                           "policy_over_baseline": p / b if p is not None and b else None}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", action="append", default=None, help=f"a suite (repeatable; default {', '.join(SUITES)})")
    ap.add_argument("--policy", default=None, help="evaluate this policy on every variant (default: the suite's)")
    ap.add_argument("--episodes", type=int, default=None, help="the first N of each suite's seeds (default all)")
    ap.add_argument("--out", type=Path, default=RESULT,
                    help="where to write the JSON (default bench/results/suite.json)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    t0 = time.perf_counter()
    suites = {}
    for name in args.suite or SUITES:
        t = time.perf_counter()
        result = run_suite(load_suite(name), args.policy, episodes=args.episodes, progress=not args.quiet)
        suites[name] = {"seeds": result["seeds"], "baseline": result["baseline"],
                        "variants": [compact(v) for v in result["variants"]],
                        "elapsed_s": round(time.perf_counter() - t, 1)}
    out = {
        "benchmark": "suite",
        "command": invocation(),
        "machine": machine(),
        "headline": {name: {v["name"]: v.get("headline") for v in s["variants"]} for name, s in suites.items()},
        "suites": suites,
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }
    publish(out, args.out)


if __name__ == "__main__":
    sys.exit(main())
