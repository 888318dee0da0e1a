"""Our environments driven by other RL libraries, the way their users drive them: Stable-Baselines3 checks
and trains on the Gymnasium env (vectorized in child processes, as SB3 users scale out, and reproducible from
its own seed), and PettingZoo's AEC tooling runs every mission's parallel env through parallel_to_aec."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test
from pettingzoo.utils.conversions import parallel_to_aec
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from seaair.orchestrator.envs import make, make_gym
from seaair.orchestrator.scenario import load_scenario


@pytest.fixture(autouse=True)
def sb3_logs_in_the_tests_folder(tmp_path, monkeypatch):
    """SB3's logger makes a folder for every model, in the system's temp folder unless told otherwise."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3"))


def gym_env(name: str = "isotherm-paper", duration: float = 40.0):
    return make_gym(load_scenario(name, {"duration": duration}))


@pytest.mark.parametrize("name", ["isotherm-paper", "isotherm-paper-random"])
def test_stable_baselines3s_checker_accepts_the_gym_env_without_a_warning(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym_env(name), warn=True)


def ppo_weights(vec_env_cls, seed: int = 0) -> list[np.ndarray]:
    venv = make_vec_env(gym_env, n_envs=2, seed=seed, vec_env_cls=vec_env_cls)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=2, seed=seed, device="cpu")
    model.learn(total_timesteps=128)
    weights = [p.detach().numpy().copy() for p in model.policy.parameters()]
    venv.close()
    return weights


def test_sb3_ppo_trains_in_child_processes_as_it_does_in_one_bit_for_bit():
    """SB3 seeds our envs through reset(seed=...): its training is a function of its seed, wherever the envs
    run."""
    here, children = ppo_weights(DummyVecEnv), ppo_weights(SubprocVecEnv)
    assert len(here) == len(children)
    assert all(np.array_equal(a, b) for a, b in zip(here, children))
    assert not all(np.array_equal(a, b) for a, b in zip(here, ppo_weights(DummyVecEnv, seed=1)))


def test_a_policy_sb3_trained_steers_whole_episodes_of_a_family():
    model = PPO("MlpPolicy", gym_env("isotherm-paper-random"), n_steps=40, batch_size=40, n_epochs=1, seed=1,
                device="cpu")
    model.learn(total_timesteps=40)
    env = Monitor(gym_env("isotherm-paper-random"))
    returns, lengths = evaluate_policy(model, env, n_eval_episodes=2, deterministic=True, return_episode_rewards=True)
    assert lengths == [40, 40] and all(np.isfinite(returns))


@pytest.mark.parametrize("name", ["isotherm-paper", "isotherm-eddy-random", "rendezvous-paper",
                                  "rendezvous-eddy-random", "fleet-24"])
def test_pettingzoos_aec_api_test_passes_through_parallel_to_aec(name):
    with warnings.catch_warnings():  # mission 2's USVs and UAVs observe and act in spaces of their own
        warnings.filterwarnings("ignore", message=".*different (observation|action) space sizes.*")
        warnings.filterwarnings("ignore", message="Observations are different shapes")
        api_test(parallel_to_aec(make(name)), num_cycles=30)
