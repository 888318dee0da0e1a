"""Training infrastructure shared by DDPG and MADDPG: the episode loop over a PettingZoo env, exploration
schedule, periodic evaluation, checkpoints with resume, a progress bar, and a training trace (MCAP) with
per-episode return, length, losses and Q values - what the paper's Figures 12-13 and 16-17 show.

A learner implements: start_episode(episode), act(obs, infos, explore) -> actions,
observe(obs, actions, rewards, next_obs, terms, truncs, infos) -> list of update stats, policy(),
policy_state(), training_state(), load_training_state(state), describe(); optionally bind_env(env), called
with the training env after each reset.
"""
from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from seaair.orchestrator.families import HELDOUT_SEED_MIN
from seaair.orchestrator.trace import TraceWriter

from .checkpoint import CheckpointError, load_tensors, save_config, save_policy, write_atomic
from .evaluate import evaluate, json_safe, selection_key

EPISODE_SCHEMA = {"type": "object", "title": "One training episode",
                  "properties": {"episode": {"type": "integer"}, "return": {"type": "number"},
                                 "length": {"type": "integer"}}}
UPDATE_SCHEMA = {"type": "object", "title": "Learning updates of one episode (means)",
                 "properties": {"step": {"type": "integer"}, "episode": {"type": "integer"},
                                "critic_loss": {"type": ["number", "null"]}, "actor_loss": {"type": ["number", "null"]},
                                "q_mean": {"type": ["number", "null"]}}}
EVAL_SCHEMA = {"type": "object", "title": "Evaluation of the deterministic policy"}
EVAL_REWARDS_SCHEMA = {"type": "object", "title": "Reward per decision of the first evaluation episode",
                       "properties": {"episode": {"type": "integer"}, "control_period_s": {"type": "number"},
                                      "reward": {"type": "array", "items": {"type": "number"}}}}


@dataclass
class TrainResult:
    out: Path
    episodes: int
    wall_s: float
    final_eval: dict[str, Any]  # the kept policy's evaluation
    kept_episode: int | None = None  # with select_best, the episode of the kept policy


def training_config(preset: Callable[..., Any], name: str, sets: Mapping[str, Any], **changes: Any) -> Any:
    """The config `seaair train` trains with: preset `name` with the command's option changes (--episodes,
    --seed, --heading, --focal), a DDPG heading controller's sensing (agents/heading.py), then the command's
    `--set mission.KEY=VALUE`, which wins and which the policy keeps."""
    config = preset(name, **changes)
    if changes.get("heading") not in (None, "none"):  # a DDPG heading controller senses as it was trained to
        from .heading import heading_settings

        config.env.update(heading_settings(changes["heading"]))
    config.env.update({k.split(".", 1)[1]: v for k, v in sets.items() if k.startswith("mission.")})
    return config


def _mean(stats: list[dict[str, float]], key: str) -> float | None:
    vals = [s[key] for s in stats if key in s]
    return float(np.mean(vals)) if vals else None


def check_training_seeds(seed: int, episodes: int, eval_seed: int, eval_episodes: int) -> None:
    """Training episodes (seed ... seed + episodes - 1) and its evaluations (eval_seed ...) stay below the
    evaluation suites' held-out seeds (HELDOUT_SEED_MIN up): a policy is never trained on what it is judged by."""
    for what, first, n in (("training", seed, episodes), ("evaluation during training", eval_seed, eval_episodes)):
        if first < 0 or first + n > HELDOUT_SEED_MIN:
            raise ValueError(f"{what} would use episode seeds {first} to {first + n - 1}: seeds from "
                             f"{HELDOUT_SEED_MIN} up are held out for evaluation suites (seaair eval --suite); "
                             f"choose a seed below {HELDOUT_SEED_MIN - n + 1}")


def train(make_env: Callable[[], Any], learner: Any, *, episodes: int, out: Path, seed: int, eval_every: int,
          eval_episodes: int, config: dict[str, Any], resume: bool = False, progress: bool = True,
          eval_seed: int = 10_000, on_episode: Callable[[int, Any], None] | None = None,
          select_best: bool = False) -> TrainResult:
    """Train `learner` for `episodes` on envs from `make_env`; writes out/policy.pt, config.json,
    training_state.pt (for --resume), eval.json and out/training.mcap. `on_episode(episodes_done, learner)`,
    if given, is called after each episode (benchmarks evaluate there at chosen episodes).

    policy.pt is the last evaluation's policy, or with `select_best` the best evaluation's (by
    evaluate.selection_key; the earliest of equals): DDPG's last iterate can be a worse policy than one it had
    passed, and the evaluation seeds (from `eval_seed`) are apart from training's and from the held-out ones."""
    check_training_seeds(seed, episodes, eval_seed, eval_episodes)
    torch.set_num_threads(1)  # small networks: threads cost more than they give, and results stay reproducible
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    state_file = out / "training_state.pt"
    start_episode, history = 0, []
    best: dict[str, Any] | None = None  # the selected evaluation: its key, episode and metrics
    if resume:
        if not state_file.exists():
            raise FileNotFoundError(f"--resume: {state_file} not found; train without --resume first")
        saved = load_tensors(state_file, "training state")
        if not (isinstance(saved, dict) and {"learner", "episode", "history"} <= set(saved)):
            raise CheckpointError(f"{state_file} is not a seaair training state (expected learner, episode and "
                                  f"history); train without --resume, or into a new --out folder")
        learner.load_training_state(saved["learner"])
        start_episode = int(saved["episode"])
        history = json.loads(saved["history"])
        best = json.loads(saved["best"]) if saved.get("best") else None
    env = make_env()
    eval_env = make_env()
    trace_path = out / ("training.mcap" if start_episode == 0 else f"training-from-{start_episode}.mcap")
    wall0 = time.monotonic()
    final_eval: dict[str, Any] = {}
    metadata = {"seaair.training": {"config": json.dumps(config, sort_keys=True), "algo": config.get("algo", ""),
                                    "preset": config.get("preset", ""), "scenario": config.get("scenario", "")}}
    with TraceWriter(trace_path, metadata=metadata) as trace:
        trace.add_channel("/train/episode", "seaair.TrainEpisode", EPISODE_SCHEMA)
        trace.add_channel("/train/update", "seaair.TrainUpdate", UPDATE_SCHEMA)
        trace.add_channel("/train/eval", "seaair.TrainEval", EVAL_SCHEMA)
        trace.add_channel("/train/eval_rewards", "seaair.TrainEvalRewards", EVAL_REWARDS_SCHEMA)
        bar = tqdm(range(start_episode, episodes), initial=start_episode, total=episodes, disable=not progress,
                   desc=f"{config.get('algo', 'train')} {config.get('scenario', '')}", unit="ep", file=sys.stderr)
        for ep in bar:
            learner.start_episode(ep)
            obs, infos = env.reset(seed=seed + ep)
            if hasattr(learner, "bind_env"):  # a learner that plans on the env it trains in (agents/shared.py)
                learner.bind_env(env)
            ep_return, length, stats = 0.0, 0, []
            last_infos = infos
            while env.agents:
                actions = learner.act(obs, infos, explore=True)
                next_obs, rewards, terms, truncs, infos = env.step(actions)
                stats += learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
                ep_return += float(np.mean(list(rewards.values()))) if rewards else 0.0
                length += 1
                obs = {a: next_obs[a] for a in env.agents}
                last_infos = infos
            metrics = next((i["episode_metrics"] for i in last_infos.values() if "episode_metrics" in i), {})
            row = {"episode": ep, "return": ep_return, "length": length,
                   **{k: v for k, v in metrics.items() if isinstance(v, (int, float, bool))}}
            history.append(row)
            trace.write("/train/episode", ep, row)
            trace.write("/train/update", ep, {
                "step": learner.updates_done(), "episode": ep, "critic_loss": _mean(stats, "critic_loss"),
                "actor_loss": _mean(stats, "actor_loss"), "q_mean": _mean(stats, "q_mean")})
            postfix = {"return": f"{ep_return:.2f}"}
            if metrics.get("cross_track_mean_m") is not None and math.isfinite(metrics["cross_track_mean_m"]):
                postfix["xtrack_m"] = f"{metrics['cross_track_mean_m']:.2f}"
            if "usvs_read" in metrics:
                postfix["read"] = metrics["usvs_read"]
            bar.set_postfix(postfix)
            if (ep + 1) % eval_every == 0 or ep + 1 == episodes:
                step_rewards: list[float] = []  # the paper's "timing reward" (Figure 18)
                final_eval = evaluate(eval_env, learner.policy(), episodes=eval_episodes, seed=eval_seed,
                                      step_rewards=step_rewards)
                key = list(selection_key(final_eval))
                improved = best is None or key < best["key"]
                trace.write("/train/eval", ep, {"episode": ep, **final_eval, **({"selected": improved}
                                                                               if select_best else {})})
                trace.write("/train/eval_rewards", ep, {"episode": ep, "reward": step_rewards,
                                                        "control_period_s": eval_env.settings.control_period})
                if improved:
                    best = {"key": key, "episode": ep + 1, "eval": final_eval}
                if not select_best:
                    save_policy(out, learner.policy_state(), {**config, "episodes_trained": ep + 1, "eval": final_eval})
                else:  # config.json follows the training; policy.pt stays the best evaluation's
                    selected = {**config, "episodes_trained": best["episode"], "eval": best["eval"],
                                "selected": {"by": "seaair train --select-best", "episode": best["episode"],
                                             "of_episodes": ep + 1}}
                    if improved:
                        save_policy(out, learner.policy_state(), selected)
                    else:
                        save_config(out, selected)
                state = {"learner": learner.training_state(), "episode": ep + 1, "history": json.dumps(history),
                         "best": json.dumps(best)}
                write_atomic(state_file, lambda tmp, state=state: torch.save(state, tmp))
            if on_episode is not None:
                on_episode(ep + 1, learner)
        bar.close()
    env.close()
    eval_env.close()
    wall = time.monotonic() - wall0
    text = json.dumps(json_safe(history), allow_nan=False) + "\n"
    write_atomic(out / "history.json", lambda tmp: tmp.write_text(text, encoding="utf-8"))
    if select_best and best:
        return TrainResult(out, episodes, wall, best["eval"], best["episode"])
    return TrainResult(out, episodes, wall, final_eval)
