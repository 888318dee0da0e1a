"""MADDPG on mission 2, measured: the shipped policies against the schedule planner, K = 1 vs K > 1 sub-policies,
the wall-clock training time here, and the batched vs per-agent-loop update speed.

(a) eval: the shipped policies agents/pretrained/rendezvous-{paper,eddy}-maddpg and the schedule planner
    (`--policy planner`) on the same seeds, with the scenario's sensor noise and without (eddy.noise_std = 0),
    with BeiDou short messages (the scenarios' setting) and with ideal communication: success rate (every USV
    read and the UAV landed, in one round trip), USVs read, the UAV's energy and distance (mean, median), and
    MADDPG's energy and distance over the planner's (ratio of the means; also the median of the per-seed
    ratios). Seeds from 10000 (those of `seaair eval`). Noise-free episodes do not depend on the seed (the
    shipped scenarios have no start jitter): they run --noise-free-seeds seeds, and the result says whether
    they were all identical ("deterministic").
    The paper (section 5.2, Figure 22) reads all three USVs without noise and misses one with noise: one test
    episode each.
(b) ensemble: the default preset with K = 1 and K = 3 sub-policies (policy ensembles, eqs. 30-31), short
    trainings of --ensemble-episodes episodes on rendezvous-paper with the same seed, each sub-policy k of the
    K = 3 run evaluated (the shipped policy acts with sub-policy 0), --ensemble-seeds noisy seeds.
(c) train: the shipped policies' own training commands (config.json "command"), rerun here into a temporary
    folder: wall-clock time with the load average before and after (the machine may be shared: read times
    against the load), whether the retrained policy.pt is the shipped one byte for byte, and its success and
    energy on --train-seeds noisy seeds; then the same commands with --preset scratch (MADDPG alone sets the
    speeds, no planner underneath) and, on rendezvous-paper, --preset paper (Table 4, for as many episodes),
    timed and evaluated the same way.
(d) updates: time per MADDPG update (median over --update-reps), batched networks (one torch.baddbmm over
    the agents) vs a Python loop over per-agent networks, at the default preset's sizes, for K = 1.

Writes bench/results/maddpg.json (after each part) and prints it as JSON.

    .venv/bin/python bench/train_maddpg.py                    # everything (hours on a loaded 2-core machine)
    .venv/bin/python bench/train_maddpg.py --quick            # smoke run, a few minutes, into a temporary file
    .venv/bin/python bench/train_maddpg.py --parts eval,updates --seeds 100
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from multiprocessing import get_context  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import json_safe, run_episode  # noqa: E402
from seaair.agents.maddpg import MADDPG, MADDPGLearner, preset  # noqa: E402
from seaair.agents.policy import PRETRAINED, load_policy, policy_env_overrides  # noqa: E402
from seaair.agents.train import train  # noqa: E402
from seaair.orchestrator.envs import make  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

RESULT = ROOT / "bench" / "results" / "maddpg.json"
SCENARIOS = ("rendezvous-paper", "rendezvous-eddy")
NOISE = {"noise": {}, "noise_free": {"eddy.noise_std": 0.0}}
COMMS = ("beidou", "ideal")
EVAL_SEED = 10_000
KEYS = ("usvs_read", "success", "uav_landed", "uav_battery_empty", "uav_energy_wh", "uav_distance_km",
        "uav_distance_ratio", "mission_time_s")
PAPER = {"source": "Hu et al. 2021, section 5.2 and Figure 22: one test episode each",
         "noise_free": {"usvs_read": 3}, "noise": {"usvs_read": 2}}
PARTS = ("eval", "ensemble", "train", "updates")


def shipped(scenario: str) -> Path:
    return PRETRAINED / f"{scenario}-maddpg"


# ---- (a) evaluation ----

def eval_task(task: tuple) -> tuple[str, list[dict]]:
    """Episodes of one (policy, scenario, noise, comms) for some seeds, in a worker process."""
    torch.set_num_threads(1)
    key, spec, scenario, sets, comms, seeds = task
    env = make(load_scenario(scenario, sets or None), **{**policy_env_overrides(spec), "comms": comms})
    policy = load_policy(spec, env)
    out = []
    for s in seeds:
        m = run_episode(env, policy, s)
        out.append({"seed": s, **{k: m.get(k) for k in KEYS}})
    env.close()
    return key, out


def _stats(values: list[Any]) -> dict[str, float | None]:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"mean": None, "median": None, "min": None, "max": None}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def summarize(runs: list[dict]) -> dict[str, Any]:
    return {"episodes": len(runs), "seeds": [runs[0]["seed"], runs[-1]["seed"]] if runs else None,
            "success_rate": float(np.mean([bool(r["success"]) for r in runs])),
            "usvs_read_mean": float(np.mean([r["usvs_read"] for r in runs])),
            "usvs_read_min": int(min(r["usvs_read"] for r in runs)),
            "battery_empty": int(sum(bool(r["uav_battery_empty"]) for r in runs)),
            **{k: _stats([r[k] for r in runs]) for k in ("uav_energy_wh", "uav_distance_km", "uav_distance_ratio",
                                                         "mission_time_s")}}


def brief(runs: list[dict]) -> dict[str, float]:
    """Success and the UAV's means over a short evaluation."""
    return {"success_rate": float(np.mean([bool(r["success"]) for r in runs])),
            "usvs_read_mean": float(np.mean([r["usvs_read"] for r in runs])),
            "uav_energy_wh_mean": float(np.mean([r["uav_energy_wh"] for r in runs])),
            "uav_distance_km_mean": float(np.mean([r["uav_distance_km"] for r in runs]))}


def identical(runs: list[dict]) -> bool:
    first = {k: v for k, v in runs[0].items() if k != "seed"}
    return all({k: v for k, v in r.items() if k != "seed"} == first for r in runs[1:])


def part_eval(args, bar: tqdm) -> dict[str, Any]:
    confs = {}
    for sc in SCENARIOS:
        spec = str(shipped(sc))
        if not (shipped(sc) / "policy.pt").exists():
            continue
        for noise, sets in NOISE.items():
            n = args.seeds if noise == "noise" else args.noise_free_seeds
            seeds = list(range(EVAL_SEED, EVAL_SEED + n))
            for comms in COMMS:
                for label, p in (("maddpg", spec), ("planner", "planner")):
                    confs[json.dumps([sc, noise, comms, label])] = (p, sc, sets, comms, seeds)
    chunk = 5
    tasks = [(k, p, sc, sets, comms, seeds[i:i + chunk]) for k, (p, sc, sets, comms, seeds) in confs.items()
             for i in range(0, len(seeds), chunk)]
    runs: dict[str, list[dict]] = {k: [] for k in confs}
    t0 = time.monotonic()
    with get_context("fork").Pool(args.procs) as pool:
        for key, out in pool.imap_unordered(eval_task, tasks):
            runs[key].extend(out)
            bar.update(len(out))
    result: dict[str, Any] = {"wall_s": round(time.monotonic() - t0, 1), "procs": args.procs, "paper": PAPER}
    for key, rs in runs.items():
        sc, noise, comms, label = json.loads(key)
        rs.sort(key=lambda r: r["seed"])
        node = result.setdefault(sc, {"policy": str(shipped(sc).relative_to(ROOT))}).setdefault(noise, {}) \
            .setdefault(comms, {})
        node[label] = summarize(rs)
        if noise == "noise_free":
            node[label]["deterministic"] = identical(rs)
        node.setdefault("_runs", {})[label] = rs
    for sc in SCENARIOS:
        for noise in NOISE:
            for comms in COMMS:
                node = result.get(sc, {}).get(noise, {}).get(comms)
                if not node:
                    continue
                m, p = node["maddpg"], node["planner"]
                ratio = {}
                for k in ("uav_energy_wh", "uav_distance_km"):
                    if m[k]["mean"] and p[k]["mean"]:
                        ratio[k] = m[k]["mean"] / p[k]["mean"]
                    per_seed = [a[k] / b[k] for a, b in zip(node["_runs"]["maddpg"], node["_runs"]["planner"])
                                if a["seed"] == b["seed"] and a[k] and b[k]]
                    ratio[f"{k}_median_per_seed"] = float(np.median(per_seed)) if per_seed else None
                # on the seeds where both succeed: the like-for-like cost of the same job
                both = [(a, b) for a, b in zip(node["_runs"]["maddpg"], node["_runs"]["planner"])
                        if a["success"] and b["success"]]
                ratio["uav_energy_wh_both_succeed"] = (float(np.mean([a["uav_energy_wh"] for a, _ in both])
                                                       / np.mean([b["uav_energy_wh"] for _, b in both]))
                                                      if both else None)
                ratio["seeds_both_succeed"] = len(both)
                ratio["energy_within_10pct"] = bool(ratio.get("uav_energy_wh") is not None
                                                    and ratio["uav_energy_wh"] <= 1.10)
                node["maddpg_vs_planner"] = ratio
                del node["_runs"]
    return result


# ---- (b) K = 1 vs K > 1 ----

def short_training(scenario: str, episodes: int, ensemble: int, seed: int, eval_seeds: int, sets: dict,
                   bar: tqdm) -> dict[str, Any]:
    config = preset("default", episodes=episodes, ensemble=ensemble, seed=seed)
    sc = load_scenario(scenario, sets or None)

    def make_env():
        return make(sc, **config.env)

    probe = make_env()
    learner = MADDPGLearner(probe, config)
    probe.close()
    load0, t0 = os.getloadavg(), time.monotonic()
    with tempfile.TemporaryDirectory(prefix="seaair-bench-") as tmp:
        meta = {"algo": "maddpg", "preset": "default", "scenario": scenario, "seed": seed,
                "hyperparameters": config.to_json(), **learner.describe()}
        train(make_env, learner, episodes=episodes, out=Path(tmp), seed=seed, eval_every=config.eval_every,
              eval_episodes=config.eval_episodes, config=meta, progress=False,
              on_episode=lambda done, lrn: bar.update(1))
    wall = time.monotonic() - t0
    env = make(load_scenario(scenario), **config.env)
    subs = []
    for k in range(ensemble):
        policy = learner.policy()
        policy.k = k
        rs = [run_episode(env, policy, EVAL_SEED + i) for i in range(eval_seeds)]
        bar.update(eval_seeds)
        subs.append({"k": k, **brief(rs)})
    env.close()
    sets_args = [x for k, v in sets.items() for x in ("--set", f"{k}={v}")]
    command = shlex.join(["seaair", "train", scenario, "--algo", "maddpg", "--episodes", str(episodes), "--seed",
                          str(seed), *sets_args, "--out", "OUT"]) + f"  # with MADDPGConfig.ensemble = {ensemble}"
    return {"ensemble": ensemble, "episodes": episodes, "seed": seed, "updates": learner.updates_done(),
            "train_wall_s": round(wall, 1), "load_avg_before": load0, "load_avg_after": os.getloadavg(),
            "command": command, "sub_policies": subs,
            "best_sub_policy_success_rate": max(s["success_rate"] for s in subs),
            "mean_sub_policy_success_rate": float(np.mean([s["success_rate"] for s in subs]))}


def part_ensemble(args, bar: tqdm) -> dict[str, Any]:
    sets = {"duration": args.ensemble_duration} if args.ensemble_duration else {}
    runs = [short_training("rendezvous-paper", args.ensemble_episodes, k, args.train_seed, args.ensemble_seeds, sets,
                           bar) for k in (1, 3)]
    return {"scenario": "rendezvous-paper", "runs": runs,
            "note": "short trainings (not the shipped length); evaluated with noise and BeiDou messages, "
                    f"{args.ensemble_seeds} seeds from {EVAL_SEED}"}


# ---- (c) training time of the shipped commands, and MADDPG alone ----

def retrain(command: str, extra: list[str], train_seeds: int) -> dict[str, Any]:
    """Rerun a `seaair train` command (with `extra` arguments) into a temporary folder; time and evaluate it."""
    argv = [*shlex.split(command), *extra]
    with tempfile.TemporaryDirectory(prefix="seaair-bench-") as tmp:
        i = argv.index("--out")
        argv[i + 1] = str(Path(tmp) / "policy")
        seaair = str(Path(sys.executable).with_name("seaair"))
        load0, t0 = os.getloadavg(), time.monotonic()
        done = subprocess.run([seaair, *argv[1:], "-q"], cwd=ROOT, capture_output=True, text=True)
        wall = time.monotonic() - t0
        load1 = os.getloadavg()
        shown = " ".join([command, *extra])
        if done.returncode != 0:
            return {"command": shown, "error": done.stderr[-2000:]}
        scenario = argv[2]
        env = make(load_scenario(scenario), **policy_env_overrides(argv[i + 1]))
        policy = load_policy(argv[i + 1], env)
        rs = [run_episode(env, policy, EVAL_SEED + k) for k in range(train_seeds)]
        env.close()
        digest = hashlib.sha256((Path(argv[i + 1]) / "policy.pt").read_bytes()).hexdigest()
    return {"command": shown, "train_wall_s": round(wall, 1), "train_wall_min": round(wall / 60.0, 1),
            "within_30_min": wall <= 1800.0, "load_avg_before": load0, "load_avg_after": load1,
            "policy_sha256": digest,
            "eval": {"episodes": train_seeds, **brief(rs)}}


def part_train(args, bar: tqdm) -> dict[str, Any]:
    """Each shipped policy's command (the default preset: residual over the planner), and the same command
    with --preset scratch (MADDPG alone setting the speeds) and, on the paper's scenario, --preset paper
    (Table 4's hyper-parameters, observation and reward, for the shipped command's episodes instead of
    20,000): same scenario and seed."""
    out = {}
    quick = ["--episodes", "3"] if args.quick else []  # the commands cut short: a smoke test of this part
    for sc in SCENARIOS:
        cfg_file = shipped(sc) / "config.json"
        if not cfg_file.exists():
            continue
        config = json.loads(cfg_file.read_text())
        node = {}
        if "shipped" in args.train_variants:
            node["shipped"] = retrain(config["command"], quick, args.train_seeds)
            shipped_sha = hashlib.sha256((shipped(sc) / "policy.pt").read_bytes()).hexdigest()
            node["shipped"]["reproduces_shipped_policy"] = node["shipped"].get("policy_sha256") == shipped_sha
            bar.update(1)
        for variant in ("scratch", "paper") if sc == "rendezvous-paper" else ("scratch",):
            if variant in args.train_variants:
                node[variant] = retrain(config["command"], [*quick, "--preset", variant], args.train_seeds)
                bar.update(1)
        out[sc] = node
    return out


# ---- (d) update speed ----

def part_updates(args, bar: tqdm) -> dict[str, Any]:
    torch.set_num_threads(1)
    env = make(load_scenario("rendezvous-paper"))
    base = preset("default")
    extra = 0 if base.base == "none" else 1  # a residual policy also observes its base action
    obs_dims = [int(np.prod(env.observation_space(a).shape)) + extra for a in env.possible_agents]
    env.close()
    out: dict[str, Any] = {"obs_dims": obs_dims, "batch_size": base.batch_size, "hidden": list(base.hidden),
                           "reps": args.update_reps, "torch_threads": 1}
    for batched in (True, False):
        algo = MADDPG(obs_dims, 1, preset("default", batched=batched, buffer_size=4096))
        rng = np.random.default_rng(0)
        n, w = algo.n, algo.obs_dim
        for _ in range(2048):
            alive = (rng.random(n) < 0.9).astype(np.float32)
            algo.buffers[0].add(obs=rng.standard_normal((n, w)) * alive[:, None], act=rng.uniform(-1, 1, (n, 1)),
                                rew=rng.standard_normal(n), next_obs=rng.standard_normal((n, w)), alive=alive,
                                terminated=np.zeros(n))
        for _ in range(10):
            algo.update(0)
        times = []
        for _ in range(args.update_reps):
            t = time.perf_counter()
            algo.update(0)
            times.append(time.perf_counter() - t)
            bar.update(1)
        out["batched" if batched else "per_agent_loop"] = {"median_ms": float(np.median(times) * 1e3),
                                                            "p90_ms": float(np.percentile(times, 90) * 1e3)}
    out["speedup"] = out["per_agent_loop"]["median_ms"] / out["batched"]["median_ms"]
    out["load_avg"] = os.getloadavg()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated, of {', '.join(PARTS)}")
    ap.add_argument("--seeds", type=int, default=100, help="seeds per noisy evaluation configuration")
    ap.add_argument("--noise-free-seeds", type=int, default=5, help="seeds per noise-free configuration")
    ap.add_argument("--procs", type=int, default=min(2, os.cpu_count() or 1), help="evaluation processes")
    ap.add_argument("--ensemble-episodes", type=int, default=200)
    ap.add_argument("--ensemble-duration", type=float, default=None, help="training episode duration [s]")
    ap.add_argument("--ensemble-seeds", type=int, default=20)
    ap.add_argument("--train-seeds", type=int, default=20, help="noisy seeds to evaluate a retrained policy")
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--train-variants", default="shipped,scratch,paper",
                    help="part train: which of shipped, scratch, paper to retrain (comma-separated)")
    ap.add_argument("--update-reps", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="a smoke run: few seeds, tiny trainings, temporary file")
    ap.add_argument("--out", type=Path, default=None)
    argv = sys.argv[1:] if argv is None else argv
    args = ap.parse_args(argv)
    parts = [p for p in args.parts.split(",") if p]
    args.train_variants = [v for v in args.train_variants.split(",") if v]
    for v in args.train_variants:
        if v not in ("shipped", "scratch", "paper"):
            ap.error(f"--train-variants: unknown variant {v!r}; variants are shipped, scratch, paper")
    for p in parts:
        if p not in PARTS:
            ap.error(f"--parts: unknown part {p!r}; parts are {', '.join(PARTS)}")
    if args.quick:
        args.seeds, args.noise_free_seeds, args.ensemble_episodes, args.ensemble_seeds = 2, 2, 3, 1
        args.ensemble_duration, args.train_seeds, args.update_reps = 12000.0, 1, 20
    out = args.out or (Path(tempfile.gettempdir()) / "seaair-maddpg-quick.json" if args.quick else RESULT)
    result: dict[str, Any] = {}
    if out.exists() and not args.quick:
        result = json.loads(out.read_text())  # parts not rerun are kept
    result.update({"command": "python bench/train_maddpg.py " + " ".join(argv),
                   "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(),
                               "torch": torch.__version__, "platform": platform.platform()},
                   "quick": args.quick})
    n_eval = len(SCENARIOS) * len(COMMS) * 2 * (args.seeds + args.noise_free_seeds)  # x 2: maddpg and planner
    total = {"eval": n_eval, "ensemble": 2 * args.ensemble_episodes + 4 * args.ensemble_seeds,
             "train": sum(len(SCENARIOS) if v != "paper" else 1 for v in args.train_variants),
             "updates": 2 * args.update_reps}
    with tqdm(total=sum(total[p] for p in parts), unit="unit", desc="bench maddpg", file=sys.stderr) as bar:
        for p in parts:
            bar.set_postfix(part=p)
            t0 = time.monotonic()
            node = {"eval": part_eval, "ensemble": part_ensemble, "train": part_train, "updates": part_updates}[p](
                args, bar)
            node["part_wall_s"] = round(time.monotonic() - t0, 1)
            result[p] = node
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(json_safe(result), indent=2, allow_nan=False) + "\n")
    print(json.dumps(json_safe(result), indent=2, allow_nan=False))


if __name__ == "__main__":
    main()
