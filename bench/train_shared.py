"""The shared-actor learner with mean-field critics (agents/shared.py) against MADDPG, measured:

(a) steps: wall-clock and CPU time per 1000 environment steps of training on rendezvous-paper, both with the
    default preset (residual over the schedule planner, contour headings, TD3), counted from the step at which
    the replay holds a batch (warm-up episodes off), so that every timed step is an env step, an act, the
    planner and one update. MADDPG and shared alternate over --rounds rounds (the order flips each round), so
    that a shared machine's load falls on both alike; the load average is recorded.
(b) scaling: one update (median over --update-reps, CPU time) on a synthetic replay of N USVs + M UAVs with
    rendezvous-sized observations (13 per USV, 19 per UAV with the planner's action): 3 + 1, 24 + 3, 100 + 8;
    shared with every agent's Q trained and with focal = 4; MADDPG up to 24 + 3 (at 100 + 8: 108 critics of
    2,268 inputs). Also each one's critic input width and the parameters of one sub-policy.

Writes bench/results/shared.json and prints it as JSON.

    .venv/bin/python bench/train_shared.py                 # both parts (about 10 min on the 2 cores)
    .venv/bin/python bench/train_shared.py --parts scaling
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from seaair.agents import maddpg, shared  # noqa: E402
from seaair.orchestrator.envs import make  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "shared.json"
D_USV, D_UAV = 13, 19


def learner(algo: str, env):
    mod = maddpg if algo == "maddpg" else shared
    cfg = mod.preset("default", warmup_episodes=0, seed=0)
    return (maddpg.MADDPGLearner if algo == "maddpg" else shared.SharedLearner)(env, cfg)


def steps_timing(algo: str, warm: int, timed: int) -> dict:
    """Train on rendezvous-paper from scratch; time steps warm .. warm + timed."""
    env = make("rendezvous-paper", **maddpg.preset("default").env)
    lr = learner(algo, env)
    steps, ep = 0, 0
    while True:
        lr.start_episode(ep)
        obs, infos = env.reset(seed=ep)
        if hasattr(lr, "bind_env"):
            lr.bind_env(env)
        while env.agents:
            if steps == warm:
                t0, c0, u0 = time.perf_counter(), time.process_time(), lr.updates_done()
            if steps == warm + timed:
                out = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                       "updates": lr.updates_done() - u0}
                env.close()
                return out
            actions = lr.act(obs, infos, explore=True)
            next_obs, rewards, terms, truncs, infos = env.step(actions)
            lr.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
            obs = {a: next_obs[a] for a in env.agents}
            steps += 1
        ep += 1


def median_ms(f, reps: int) -> float:
    f()
    ts = []
    for _ in range(reps):
        t = time.process_time()
        f()
        ts.append(time.process_time() - t)
    return float(np.median(ts) * 1e3)


def scaling(reps: int) -> dict:
    out = {}
    for n_usv, n_uav in ((3, 1), (24, 3), (100, 8)):
        rng = np.random.default_rng(0)
        s = shared.SharedMF({"usv": (D_USV, 1), "uav": (D_UAV, 1)}, shared.SharedConfig(td3=True, seed=0),
                            counts={"usv": n_usv, "uav": n_uav})
        for _ in range(300):
            row = {}
            for r, n, d in (("usv", n_usv, D_USV), ("uav", n_uav, D_UAV)):
                row.update({f"{r}.obs": rng.standard_normal((n, d)), f"{r}.act": rng.uniform(-1, 1, (n, 1)),
                            f"{r}.rew": rng.standard_normal(n), f"{r}.next_obs": rng.standard_normal((n, d)),
                            f"{r}.alive": np.ones(n), f"{r}.terminated": np.zeros(n)})
            s.buffers[0].add(**row)
        n = n_usv + n_uav
        reps_n = max(5, reps * 4 // n)
        res = {"shared_update_ms": median_ms(partial(s.update, 0), reps_n)}
        s.config.focal = 4
        res["shared_focal4_update_ms"] = median_ms(partial(s.update, 0), reps_n)
        res["shared_critic_inputs"] = s.nets[0].critics.in_features
        res["shared_parameters"] = sum(p.numel() for p in s.nets[0].parameters())
        if n <= 30:
            m = maddpg.MADDPG([D_USV] * n_usv + [D_UAV] * n_uav, 1, maddpg.MADDPGConfig(td3=True, seed=0))
            for _ in range(300):
                m.buffers[0].add(obs=rng.standard_normal((n, D_UAV)), act=rng.uniform(-1, 1, (n, 1)),
                                 rew=rng.standard_normal(n), next_obs=rng.standard_normal((n, D_UAV)),
                                 alive=np.ones(n), terminated=np.zeros(n))
            res["maddpg_update_ms"] = median_ms(partial(m.update, 0), reps_n)
            res["maddpg_critic_inputs"] = m.joint_dim
            res["maddpg_parameters"] = sum(p.numel() for p in m.nets[0].parameters())
        out[f"{n_usv}+{n_uav}"] = res
        print(n_usv, n_uav, res, flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--parts", default="steps,scaling")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--warm", type=int, default=300, help="steps before the timed ones (the replay fills a batch)")
    p.add_argument("--timed", type=int, default=1000)
    p.add_argument("--update-reps", type=int, default=60)
    args = p.parse_args()
    torch.set_num_threads(1)
    result = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    parts = args.parts.split(",")
    if "steps" in parts:
        rounds = []
        for r in range(args.rounds):
            for algo in (("maddpg", "shared") if r % 2 == 0 else ("shared", "maddpg")):
                load = os.getloadavg()[0]
                t = steps_timing(algo, args.warm, args.timed)
                rounds.append({"round": r, "algo": algo, "load_before": load, **t})
                print(rounds[-1], flush=True)
        ratio = [next(x for x in rounds if x["round"] == r and x["algo"] == "shared")[k]
                 / next(x for x in rounds if x["round"] == r and x["algo"] == "maddpg")[k]
                 for r in range(args.rounds) for k in ("wall_s",)]
        result["steps"] = {"scenario": "rendezvous-paper", "preset": "default", "timed_steps": args.timed,
                           "rounds": rounds, "shared_over_maddpg_wall": ratio}
    if "scaling" in parts:
        result["scaling"] = scaling(args.update_reps)
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
