"""DDPG on mission 1, measured: the paper's Table 3 replica, our default preset, and DDPG against the contour
baseline and Stable-Baselines3 TD3 at equal environment steps, with the wall-clock training time here.

Scenario: isotherm-paper (the paper's section 5.1: the 10 degC isotherm of a 300 m x 150 m elliptic eddy,
the USV at 1.5 m/s from (220, 20), one decision per second, the thermometer at 10 Hz). "noise-free" sets
eddy.noise_std = 0, "noisy" keeps the scenario's (and the paper's) sigma = 0.707 degC (variance 0.5).

(a) Table 3 replica: `--preset paper` (Table 2's hyper-parameters with the paper's observation {theta_t, K_t}
    and reward, eqs. 13 and 18-19), trained for 1000 episodes, noise-free and then noisy; the deterministic
    policy is evaluated at training episodes 110, 210, 410, 610, 710, 910 (and 1000). Training episodes are
    shorter than the scenario's 1200 s (`episode_duration_s`): the paper's episodes are about a hundred
    decisions (its Figure 13); evaluation episodes are the scenario's full 1200 s, about one lap.
(b) The same for our default preset (onboard observation with the compass filter, shaped reward, TD3
    refinements), evaluated at the same fractions of its (fewer) training episodes; each run's final policy
    is also evaluated in the other condition (`final_evaluated_noisy` / `final_evaluated_noise-free`): the
    shipped agents/pretrained/isotherm-paper-ddpg is the noise-free run's policy (same command, same
    `policy_sha256`).
(c) DDPG (default) vs the contour baseline (no training, the scenario's own mission settings) vs
    Stable-Baselines3 TD3 trained on the Gymnasium env `orchestrator.envs.make_gym("isotherm-paper", ...)`
    with the same observation, reward and training episodes as (b), for the same number of environment
    steps; SB3's defaults except the network (64, 64, as ours) and Gaussian exploration noise (sigma 0.1,
    SB3 has none by default).
(d) Wall-clock and CPU training time of every run on this machine, with the load average before and
    after (the machine may be shared: read wall-clock times against the load; CPU time is the idle-machine
    figure).

Evaluation: `agents.evaluate.evaluate` on the full-length scenario, seeds from 10000: noise-free 1 episode
(it is deterministic), noisy 5 episodes. Tracking error = |cross-track distance| to the true isotherm at every
decision after acquisition; `cross_track_var_m2` is its variance over the decisions of an episode (averaged
over episodes), `between_episode_var_m2` the variance of the episodes' means.

Every training run is the same as the `seaair train` command recorded beside it (same seeds, same updates):
the benchmark only adds evaluations between episodes, which touch no random state of the learner.

Writes bench/results/ddpg_table3.json (a, b) and bench/results/ddpg_vs_baselines.json (c, d) after every run
(runs already in the files and not redone are kept; `final` says whether every run of the full benchmark is
in) and prints both as JSON.

Mission 2 (MADDPG against the schedule planner) is bench/train_maddpg.py; `bench/train.py --algo maddpg
[ITS OPTIONS]` runs it.

    .venv/bin/python bench/train.py                 # everything (hours on a 2-core machine)
    .venv/bin/python bench/train.py --quick         # smoke run, a few minutes, into a temporary folder
    .venv/bin/python bench/train.py --runs paper/noise-free,sb3/noisy
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.ddpg import DDPGLearner, preset  # noqa: E402
from seaair.agents.evaluate import acquired_fraction, json_safe, run_episode  # noqa: E402
from seaair.agents.train import train  # noqa: E402
from seaair.orchestrator.envs import make, make_gym  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402

SCENARIO = "isotherm-paper"
PAPER_MILESTONES = (110, 210, 410, 610, 710, 910)
# The paper's Table 3 (noise-free): average tracking error [m] and its variance [1e-3 m^2] at training episodes.
PAPER_TABLE3 = {"episodes": list(PAPER_MILESTONES), "mean_m": [2.142, 1.786, 1.167, 0.815, 0.534, 0.399],
                "variance_1e-3_m2": [9.119, 6.981, 4.046, 2.473, 1.583, 1.042]}
NAMES = {"default": "ddpg (default preset)", "contour": "contour baseline", "sb3": "sb3 td3"}
CONDITIONS = {"noise-free": {"eddy.noise_std": 0.0}, "noisy": {}}
EVAL_SEED = 10_000
EVAL_EPISODES = {"noise-free": 1, "noisy": 5}
RUNS = ("paper/noise-free", "paper/noisy", "default/noise-free", "default/noisy", "contour/noise-free",
        "contour/noisy", "sb3/noise-free", "sb3/noisy")

# Training lengths: (episodes, training episode duration [s]). The default preset's are those of the shipped
# policy's command (agents/pretrained/isotherm-paper-ddpg/README.md).
FULL = {"paper": (1000, 200.0), "default": (preset("default").episodes, 600.0)}
QUICK = {"paper": (20, 60.0), "default": (4, 120.0)}


def scenario_sets(condition: str, duration: float | None) -> dict[str, Any]:
    sets = dict(CONDITIONS[condition])
    if duration is not None:
        sets["duration"] = duration
    return sets


def command(preset_name: str, condition: str, episodes: int, duration: float, seed: int) -> str:
    sets = [f"{k}={v:g}" for k, v in scenario_sets(condition, duration).items()]
    args = ["seaair", "train", SCENARIO, "--algo", "ddpg", "--preset", preset_name, "--episodes", str(episodes),
            "--seed", str(seed)] + [x for s in sets for x in ("--set", s)] + ["--out", f"OUT/{preset_name}-{condition}"]
    return shlex.join(args)


def evaluate_policy(policy: Any, condition: str, env_overrides: dict[str, Any], episodes: int | None = None) -> dict:
    """Full-length evaluation; per-episode metrics too, for the between-episode variance."""
    env = make(load_scenario(SCENARIO, CONDITIONS[condition]), **env_overrides)
    n = episodes or EVAL_EPISODES[condition]
    runs = [run_episode(env, policy, EVAL_SEED + k) for k in range(n)]
    env.close()
    means = np.array([r["cross_track_mean_m"] for r in runs], dtype=float)
    finite = means[np.isfinite(means)]
    out = {"eval_episodes": n}
    for key in ("cross_track_mean_m", "cross_track_var_m2", "cross_track_rms_m", "cross_track_max_m", "laps",
                "acquire_time_s", "within_tolerance_frac"):
        vals = np.array([r.get(key, math.nan) for r in runs], dtype=float)
        vals = vals[np.isfinite(vals)]
        out[key] = (float(vals.max()) if key == "cross_track_max_m" else float(vals.mean())) if vals.size else None
    out["between_episode_var_m2"] = float(finite.var()) if finite.size else None
    out["laps_min"] = float(min(r["laps"] for r in runs))
    out["acquired_frac"] = acquired_fraction(runs)
    return out


def machine() -> dict[str, Any]:
    return {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "torch": torch.__version__, "torch_threads": torch.get_num_threads()}


def git_rev() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip() + ("+dirty" if subprocess.run(
                                  ["git", "status", "--porcelain"], cwd=ROOT, capture_output=True,
                                  text=True).stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def run_ddpg(preset_name: str, condition: str, episodes: int, duration: float, milestones: list[int], seed: int,
             bar: tqdm) -> dict[str, Any]:
    config = preset(preset_name, seed=seed, episodes=episodes)
    scenario = load_scenario(SCENARIO, scenario_sets(condition, duration))

    def make_env():
        return make(scenario, **config.env)

    probe = make_env()
    learner = DDPGLearner(probe, config)
    probe.close()
    rows, eval_wall, eval_cpu = [], 0.0, 0.0

    def on_episode(done: int, lrn: Any) -> None:
        nonlocal eval_wall, eval_cpu
        bar.update(1)
        if done in milestones:
            t, c = time.monotonic(), time.process_time()
            rows.append({"episode": done, "env_steps": lrn.steps,
                         **evaluate_policy(lrn.policy(), condition, config.env)})
            eval_wall += time.monotonic() - t
            eval_cpu += time.process_time() - c
            bar.set_postfix(run=f"{preset_name}/{condition}", ep=done,
                            xtrack=f"{rows[-1]['cross_track_mean_m'] or math.nan:.2f}")

    load0, t0, c0 = os.getloadavg(), time.monotonic(), time.process_time()
    with tempfile.TemporaryDirectory(prefix="seaair-bench-") as tmp:
        meta = {"algo": "ddpg", "preset": preset_name, "scenario": SCENARIO, "seed": seed,
                "hyperparameters": config.to_json(), **learner.describe()}
        train(make_env, learner, episodes=episodes, out=Path(tmp), seed=seed, eval_every=config.eval_every,
              eval_episodes=config.eval_episodes, config=meta, progress=False, on_episode=on_episode)
        wall, cpu = time.monotonic() - t0, time.process_time() - c0
        digest = hashlib.sha256((Path(tmp) / "policy.pt").read_bytes()).hexdigest()
    other = "noisy" if condition == "noise-free" else "noise-free"
    cross = evaluate_policy(learner.policy(), other, config.env)
    return {"algo": "ddpg", "preset": preset_name, "condition": condition,
            "noise_std": load_scenario(SCENARIO, CONDITIONS[condition]).component("eddy").parameters.get(
                "noise_std", None),
            "episodes": episodes, "episode_duration_s": duration, "env_steps": learner.steps,
            "updates": learner.updates_done(), "seed": seed, "train_wall_s": round(wall - eval_wall, 1),
            "train_cpu_s": round(cpu - eval_cpu, 1), "milestone_eval_wall_s": round(eval_wall, 1),
            "load_avg_before": load0, "load_avg_after": os.getloadavg(),
            "command": command(preset_name, condition, episodes, duration, seed),
            "hyperparameters": config.to_json(), "policy_sha256": digest, "milestones": rows,
            "final": rows[-1] if rows else None, f"final_evaluated_{other}": cross}


class SB3Policy:
    """A Stable-Baselines3 model as a seaair policy (deterministic actions)."""

    name = "sb3-td3"

    def __init__(self, model: Any):
        self.model = model

    def reset(self, env: Any) -> None:
        pass

    def act(self, observations, infos):
        return {a: np.asarray(self.model.predict(o, deterministic=True)[0], dtype=np.float32)
                for a, o in observations.items()}


def run_sb3(condition: str, steps: int, duration: float, seed: int, bar: tqdm) -> dict[str, Any]:
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    env_overrides = dict(preset("default").env)
    env = make_gym(load_scenario(SCENARIO, scenario_sets(condition, duration)), **env_overrides)

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            if any(self.locals.get("dones", [])):
                bar.update(1)
            return True

    torch.set_num_threads(1)
    kwargs = {"policy_kwargs": {"net_arch": [64, 64]},
              "action_noise": NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))}
    load0, t0, c0 = os.getloadavg(), time.monotonic(), time.process_time()
    model = TD3("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=steps, callback=Progress())
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    env.close()
    ev = evaluate_policy(SB3Policy(model), condition, env_overrides)
    import stable_baselines3

    return {"algo": "sb3-td3", "stable_baselines3": stable_baselines3.__version__, "condition": condition,
            "env_steps": steps, "episode_duration_s": duration, "seed": seed, "train_wall_s": round(wall, 1),
            "train_cpu_s": round(cpu, 1), "load_avg_before": load0, "load_avg_after": os.getloadavg(),
            "settings": "TD3('MlpPolicy', make_gym('isotherm-paper', **default preset env), seed, net_arch [64, 64], "
                        "NormalActionNoise(0, 0.1)); SB3 defaults otherwise (lr 1e-3, batch 256, gamma 0.99, "
                        "tau 0.005, learning_starts 100, train_freq 1, policy_delay 2)",
            "env": env_overrides, "final": ev}


def run_contour(condition: str) -> dict[str, Any]:
    from seaair.agents.baselines.contour import ContourTracker

    t0 = time.monotonic()
    ev = evaluate_policy(ContourTracker(), condition, {})
    sets = " --set eddy.noise_std=0" if condition == "noise-free" else ""
    return {"algo": "contour", "condition": condition, "env_steps": 0, "train_wall_s": 0.0,
            "eval_wall_s": round(time.monotonic() - t0, 1),
            "command": f"seaair eval {SCENARIO} --policy contour --episodes {EVAL_EPISODES[condition]}{sets} --json",
            "final": ev}


def scaled_milestones(episodes: int) -> list[int]:
    ms = sorted({max(1, round(m * episodes / 1000)) for m in PAPER_MILESTONES} | {episodes})
    return ms


def load_runs(out: Path, quick: bool) -> dict[str, Any]:
    runs: dict[str, Any] = {}
    for name in ("ddpg_table3.json", "ddpg_vs_baselines.json"):
        if (out / name).exists():
            old = json.loads((out / name).read_text())
            if old.get("quick") == quick:
                runs.update(old.get("runs", {}))
    return runs


def write(out: Path, runs: dict[str, Any], args: argparse.Namespace) -> tuple[dict, dict]:
    """Write both files with these runs plus those already on disk (another process may be running other
    runs into the same folder)."""
    runs = {**load_runs(out, args.quick), **runs}
    stamp = {"generated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             "git": git_rev(), "machine": machine(), "quick": args.quick, "scenario": SCENARIO,
             "eval": {"episode_duration_s": load_scenario(SCENARIO).duration, "seed": EVAL_SEED,
                      "episodes": EVAL_EPISODES}}
    table_keys = [k for k in RUNS if k.split("/")[0] in ("paper", "default")]
    table = {"benchmark": "ddpg_table3", **stamp, "final": all(k in runs for k in table_keys),
             "paper_table3_noise_free": PAPER_TABLE3,
             "runs": {k: runs[k] for k in table_keys if k in runs}}
    versus = {"benchmark": "ddpg_vs_baselines", **stamp, "final": all(k in runs for k in RUNS), "rows": [],
              "runs": {k: runs[k] for k in RUNS if k in runs and k.split("/")[0] in ("contour", "sb3")}}
    for k in RUNS:
        if k.split("/")[0] in ("default", "contour", "sb3") and k in runs:
            r = runs[k]
            name = NAMES[k.split("/")[0]]
            versus["rows"].append({"controller": name, "condition": r["condition"],
                                   "trained": None if k.startswith("contour") else r["condition"],
                                   "env_steps": r["env_steps"], "train_wall_s": r["train_wall_s"],
                                   **(r["final"] or {}), "command": r.get("command") or r.get("settings")})
            if k == "default/noise-free" and r.get("final_evaluated_noisy"):
                versus["rows"].append({"controller": name, "condition": "noisy", "trained": "noise-free",
                                       "env_steps": r["env_steps"], "train_wall_s": r["train_wall_s"],
                                       **r["final_evaluated_noisy"], "command": r.get("command")})
    versus["training"] = {k: {"train_wall_s": runs[k]["train_wall_s"], "train_cpu_s": runs[k].get("train_cpu_s"),
                              "env_steps": runs[k]["env_steps"],
                              "load_avg_before": runs[k].get("load_avg_before"),
                              "load_avg_after": runs[k].get("load_avg_after")}
                          for k in RUNS if k in runs and k.split("/")[0] != "contour"}
    out.mkdir(parents=True, exist_ok=True)
    for name, doc in (("ddpg_table3.json", table), ("ddpg_vs_baselines.json", versus)):
        (out / name).write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")
    return table, versus


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    first = argparse.ArgumentParser(add_help=False)
    first.add_argument("--algo", choices=("ddpg", "maddpg"), default="ddpg")
    algo, rest = first.parse_known_args(argv)
    if algo.algo == "maddpg":
        import train_maddpg

        train_maddpg.main(rest)
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=("ddpg", "maddpg"), default="ddpg",
                   help="ddpg: this benchmark (mission 1); maddpg: bench/train_maddpg.py with the other options")
    p.add_argument("--quick", action="store_true", help="smoke run: a few short episodes per run")
    p.add_argument("--runs", default=",".join(RUNS), help=f"comma-separated subset of {', '.join(RUNS)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default bench/results; with --quick a temporary folder)")
    p.add_argument("--fresh", action="store_true", help="drop the runs already in the results files")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    selected = [r.strip() for r in args.runs.split(",") if r.strip()]
    unknown = [r for r in selected if r not in RUNS]
    if unknown:
        p.error(f"unknown runs {unknown}; choose from {', '.join(RUNS)}")
    out = args.out or (Path(tempfile.mkdtemp(prefix="seaair-bench-quick-")) if args.quick else ROOT / "bench/results")
    if args.fresh:
        for name in ("ddpg_table3.json", "ddpg_vs_baselines.json"):
            (out / name).unlink(missing_ok=True)
    runs: dict[str, Any] = {}
    plan = QUICK if args.quick else FULL
    d_eps, d_dur = plan["default"]
    d_steps = d_eps * int(round(d_dur / load_scenario(SCENARIO).mission.get("control_period", 1.0)))
    total = 0
    for r in selected:
        kind = r.split("/")[0]
        total += plan["paper"][0] if kind == "paper" else d_eps if kind in ("default", "sb3") else 0
    bar = tqdm(total=total, unit="ep", desc="bench/train", disable=args.no_progress, file=sys.stderr)
    for r in selected:
        kind, condition = r.split("/")
        bar.set_postfix(run=r)
        if kind == "paper":
            eps, dur = plan["paper"]
            ms = sorted(({m for m in PAPER_MILESTONES if m <= eps} | {eps}) if not args.quick
                        else set(scaled_milestones(eps)))
            runs[r] = run_ddpg("paper", condition, eps, dur, ms, args.seed, bar)
        elif kind == "default":
            runs[r] = run_ddpg("default", condition, d_eps, d_dur, scaled_milestones(d_eps), args.seed, bar)
        elif kind == "contour":
            runs[r] = run_contour(condition)
        else:
            steps = runs.get(f"default/{condition}", {}).get("env_steps") or d_steps
            runs[r] = run_sb3(condition, int(steps), d_dur, args.seed, bar)
        write(out, runs, args)
    bar.close()
    table, versus = write(out, runs, args)
    print(json.dumps(json_safe({"ddpg_table3": table, "ddpg_vs_baselines": versus, "results": str(out)}), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
