"""Training, checkpoints and evaluation from the outside: a trained policy loads and acts exactly as it did
in memory, --resume continues where training stopped, a file that is not our checkpoint is refused with a
message naming it (and never executed), and `seaair eval --json` prints one strict JSON object."""
from __future__ import annotations

import json
import pickle
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import ROOT

from seaair import cli
from seaair.agents.checkpoint import CheckpointError
from seaair.agents.ddpg import DDPGConfig, DDPGLearner
from seaair.agents.evaluate import evaluate
from seaair.agents.policy import load_policy, load_trained_policy, policy_info
from seaair.agents.train import train
from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.settings import WORLD, FleetSettings, IsothermSettings, RendezvousSettings
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace
from seaair.runs import build, run

torch.set_num_threads(1)

SHORT = {"duration": 20.0}  # twenty 1 s decisions of mission 1


def isotherm(**overrides):
    return make(load_scenario("isotherm-paper", SHORT), **overrides)


def small_ddpg(**changes) -> DDPGConfig:
    base = dict(episodes=3, hidden=(16, 16), batch_size=16, buffer_size=1000, warmup_steps=5, eval_every=10,
                eval_episodes=1, seed=0)
    return DDPGConfig(**{**base, **changes})


def train_ddpg(out: Path, cfg: DDPGConfig, episodes: int, resume: bool = False, select_best: bool = False
               ) -> DDPGLearner:
    probe = isotherm(**cfg.env)
    learner = DDPGLearner(probe, cfg)
    probe.close()
    meta = {"algo": "ddpg", "preset": "test", "scenario": "isotherm-paper", "hyperparameters": cfg.to_json(),
            **learner.describe()}
    train(lambda: isotherm(**cfg.env), learner, episodes=episodes, out=out, seed=cfg.seed,
          eval_every=cfg.eval_every, eval_episodes=cfg.eval_episodes, config=meta, resume=resume, progress=False,
          select_best=select_best)
    return learner


def eval_records(out: Path) -> list[dict]:
    records = [p for trace in out.glob("training*.mcap") for _, p in read_trace(trace).messages("/train/eval")]
    return sorted(records, key=lambda r: r["episode"])


# ---- checkpoint round trip ----

def test_ddpg_checkpoint_round_trip_acts_identically(tmp_path):
    learner = train_ddpg(tmp_path, small_ddpg(), episodes=2)
    assert learner.updates_done() > 0 and learner.algo.norm.count > 1  # it trained and normalized
    for name in ("policy.pt", "config.json", "training_state.pt", "training.mcap", "history.json"):
        assert (tmp_path / name).exists(), name
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["algo"] == "ddpg" and config["episodes_trained"] == 2 and "eval" in config
    env = isotherm()
    loaded = load_policy(str(tmp_path), env)
    mine = learner.policy()
    rng = np.random.default_rng(0)
    for _ in range(20):
        o = {"usv_0": rng.uniform(-1, 1, learner.obs_dim).astype(np.float32)}
        np.testing.assert_array_equal(loaded.act(o, {})["usv_0"], mine.act(o, {})["usv_0"])
        np.testing.assert_array_equal(loaded.act(o, {})["usv_0"], learner.algo.act(o["usv_0"]))  # as it trained
    obs, infos = env.reset(seed=4)  # and on the env's own observations, through an episode
    loaded.reset(env)
    while env.agents:
        a = loaded.act(obs, infos)
        np.testing.assert_array_equal(a["usv_0"], mine.act(obs, infos)["usv_0"])
        obs, _, _, _, infos = env.step(a)
    env.close()


# ---- resume ----

def test_resume_reproduces_uninterrupted_training(tmp_path):
    straight = train_ddpg(tmp_path / "straight", small_ddpg(), episodes=3)
    train_ddpg(tmp_path / "split", small_ddpg(), episodes=2)
    resumed = train_ddpg(tmp_path / "split", small_ddpg(), episodes=3, resume=True)
    assert resumed.steps == straight.steps == 60
    assert resumed.updates_done() == straight.updates_done()
    for p, q in zip(straight.algo.actor.parameters(), resumed.algo.actor.parameters()):
        assert torch.equal(p, q)
    np.testing.assert_array_equal(straight.algo.buffer.data["obs"], resumed.algo.buffer.data["obs"])
    h1, h2 = ((tmp_path / run / "history.json").read_text() for run in ("straight", "split"))
    assert h1 == h2 and [row["episode"] for row in json.loads(h2)] == [0, 1, 2]
    assert (tmp_path / "split" / "training-from-2.mcap").exists()


# ---- which policy is kept ----

def test_select_best_keeps_the_best_evaluation_and_plain_training_the_last(tmp_path):
    cfg = small_ddpg(eval_every=2, eval_episodes=2)
    train_ddpg(tmp_path / "best", cfg, episodes=8, select_best=True)
    records = eval_records(tmp_path / "best")
    errors = [r["cross_track_mean_m"] for r in records]
    assert len(errors) == 4 and len(set(errors)) > 1  # the evaluations differ, so there is a choice
    chosen = errors.index(min(errors))  # the earliest of equals
    config = json.loads((tmp_path / "best" / "config.json").read_text())
    assert config["selected"]["episode"] == config["episodes_trained"] == 2 * (chosen + 1)
    assert config["eval"]["cross_track_mean_m"] == min(errors)
    assert [r["selected"] for r in records] == [e < min(errors[:k], default=np.inf) for k, e in enumerate(errors)]
    env = isotherm()  # the kept policy evaluates as it did when it was kept
    assert evaluate(env, load_policy(str(tmp_path / "best"), env), episodes=2)["cross_track_mean_m"] == min(errors)
    env.close()
    train_ddpg(tmp_path / "last", cfg, episodes=8)
    config = json.loads((tmp_path / "last" / "config.json").read_text())
    assert "selected" not in config and config["episodes_trained"] == 8
    assert config["eval"]["cross_track_mean_m"] == errors[-1]  # the same training, the last evaluation


def test_select_best_survives_a_resume(tmp_path):
    cfg = small_ddpg(eval_every=2, eval_episodes=2)
    train_ddpg(tmp_path / "straight", cfg, episodes=8, select_best=True)
    train_ddpg(tmp_path / "split", cfg, episodes=4, select_best=True)
    train_ddpg(tmp_path / "split", cfg, episodes=8, resume=True, select_best=True)
    straight, split = (json.loads((tmp_path / run / "config.json").read_text()) for run in ("straight", "split"))
    assert straight["selected"]["episode"] <= 4  # kept before the resume: the resumed run must remember it
    assert split["selected"] == straight["selected"] and split["eval"] == straight["eval"]
    assert (tmp_path / "split" / "policy.pt").read_bytes() == (tmp_path / "straight" / "policy.pt").read_bytes()


def test_cli_select_best_eval_episodes_and_eval_every_are_recorded(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["train", "isotherm-paper", "--algo", "ddpg", "--episodes", "7", "--eval-episodes", "2",
                     "--eval-every", "3", "--select-best", "--out", str(out), "--set", "duration=20", "-q"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["hyperparameters"]["eval_episodes"] == 2 and config["eval"]["episodes"] == 2
    assert config["hyperparameters"]["eval_every"] == 3
    assert [r["episode"] + 1 for r in eval_records(out)] == [3, 6, 7]  # every third episode, and the last
    assert config["selected"]["of_episodes"] == 7 and config["selected"]["episode"] in (3, 6, 7)
    assert "--select-best" in config["command"]
    assert f"the best evaluation's, after {config['selected']['episode']} episodes" in capsys.readouterr().out


def test_a_policy_takes_its_sensing_with_it_and_the_world_from_the_scenario_it_runs_in(tmp_path):
    """Trained with --set mission.ekf_q (its filter) and --set mission.start_jitter_m (a training condition), the
    policy runs anywhere with its own filter, and with the starts of the scenario it is run in; a --set of its
    filter where it is run wins, in this process and in a run's child process alike."""
    out = tmp_path / "run"
    assert cli.main(["train", "isotherm-paper", "--algo", "ddpg", "--episodes", "1", "--out", str(out), "-q",
                     "--set", "duration=20", "--set", "mission.ekf_q=0.2", "--set", "mission.start_jitter_m=500"]) == 0
    assert json.loads((out / "config.json").read_text())["hyperparameters"]["env"]["start_jitter_m"] == 500
    info = policy_info(str(out))
    assert info.env["ekf_q"] == 0.2 and "start_jitter_m" not in info.env
    observations = {}
    for name, sets, isolate, (ekf_q, jitter) in (("own", {}, False, (0.2, 0.0)),
                                                  ("set", {"mission.ekf_q": 0.3, "mission.start_jitter_m": 50.0},
                                                   False, (0.3, 50.0)),
                                                  ("child", {"mission.ekf_q": 0.3, "mission.start_jitter_m": 50.0},
                                                   True, (0.3, 50.0))):
        scenario = load_scenario("isotherm-paper", {"duration": 20.0, **sets})
        env, _ = build(scenario, str(out))
        assert (env.settings.ekf_q, env.settings.start_jitter_m) == (ekf_q, jitter)
        env.close()
        run(scenario, str(out), tmp_path / f"{name}.mcap", isolate=isolate)
        observations[name] = [m["observation"] for _, m in read_trace(tmp_path / f"{name}.mcap").messages(
            "/agents/usv_0")]
    assert observations["child"] == observations["set"] != observations["own"]
    with pytest.raises(ValueError, match=r"your --set of observation \(trained with observation='onboard'\)"):
        build(load_scenario("isotherm-paper", {"duration": 20.0, "mission.observation": "paper"}), str(out))


def test_every_world_setting_is_a_mission_setting():
    names = {f.name for cls in (IsothermSettings, RendezvousSettings, FleetSettings) for f in fields(cls)}
    assert WORLD <= names and not WORLD & {"observation", "estimator", "ekf_q", "heading_range_deg", "reward"}


def test_cli_train_resume_continues_episodes_and_history(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["train", "isotherm-paper", "--algo", "ddpg", "--out", str(out), "--set", "duration=20", "-q"]
    assert cli.main([*base, "--episodes", "2"]) == 0
    assert json.loads((out / "config.json").read_text())["episodes_trained"] == 2
    assert len(json.loads((out / "history.json").read_text())) == 2
    state = torch.load(out / "training_state.pt", weights_only=True)
    assert state["episode"] == 2
    assert cli.main([*base, "--episodes", "3", "--resume"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["episodes_trained"] == 3 and "--resume" in config["command"]
    history = json.loads((out / "history.json").read_text())
    assert [row["episode"] for row in history] == [0, 1, 2]
    assert torch.load(out / "training_state.pt", weights_only=True)["episode"] == 3
    assert (out / "training.mcap").exists() and (out / "training-from-2.mcap").exists()
    capsys.readouterr()
    assert cli.main([*base[:-1], "--out", str(tmp_path / "empty"), "--episodes", "1", "--resume", "-q"]) == 2
    assert "training_state.pt not found" in capsys.readouterr().err


# ---- what is not our checkpoint is refused, by name ----

def _side_effect(path: str) -> None:
    Path(path).write_text("executed\n")


class Payload:
    """Unpickling this would call _side_effect: what a malicious checkpoint does."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (_side_effect, (self.marker,))


def policy_folder(tmp_path: Path, name: str, config: dict | None = None) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    if config is not None:
        (folder / "config.json").write_text(json.dumps(config))
    return folder


DDPG_CONFIG = {"algo": "ddpg", "obs_dim": 8, "act_dim": 1, "hyperparameters": {"hidden": [16, 16], "env": {}}}


def refused(folder: Path, *fragments: str) -> str:
    with pytest.raises(CheckpointError) as err:
        load_trained_policy(folder, None)
    message = str(err.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def test_a_dict_without_our_format_key_is_refused(tmp_path):
    folder = policy_folder(tmp_path, "foreign", DDPG_CONFIG)
    torch.save({"actor": {"w": torch.zeros(3)}, "step": 10}, folder / "policy.pt")
    refused(folder, str(folder / "policy.pt"), "not a seaair checkpoint", "format")
    torch.save({"format": "someone-else/2", "actor": {}}, folder / "policy.pt")
    refused(folder, str(folder / "policy.pt"), "someone-else/2")
    torch.save([torch.zeros(2)], folder / "policy.pt")
    refused(folder, str(folder / "policy.pt"), "list")


def test_a_pickled_object_is_refused_by_weights_only_not_executed(tmp_path):
    marker = tmp_path / "executed.txt"
    folder = policy_folder(tmp_path, "evil", DDPG_CONFIG)
    torch.save({"format": "seaair.policy/1", "actor": Payload(marker)}, folder / "policy.pt")
    live = (folder / "policy.pt").read_bytes()
    message = refused(folder, str(folder / "policy.pt"), "weights_only", "_side_effect")  # why: what it would call
    assert "set to `False`" not in message and "will likely succeed" not in message  # not torch's unsafe advice
    torch.save(Payload(marker), folder / "policy.pt")
    refused(folder, str(folder / "policy.pt"), "weights_only")
    (folder / "policy.pt").write_bytes(pickle.dumps(Payload(marker), protocol=2))  # a bare pickle, not torch's zip
    refused(folder, str(folder / "policy.pt"))
    assert not marker.exists()
    # the payload really is live: a plain torch.load (weights_only=False) would have run it
    (folder / "policy.pt").write_bytes(live)
    torch.load(folder / "policy.pt", weights_only=False)
    assert marker.read_text() == "executed\n"


def test_a_file_that_is_not_a_zip_is_refused(tmp_path):
    folder = policy_folder(tmp_path, "text", DDPG_CONFIG)
    (folder / "policy.pt").write_text("these are my weights, honestly\n")
    refused(folder, str(folder / "policy.pt"), "not a seaair checkpoint")
    (folder / "policy.pt").write_bytes(b"")
    refused(folder, str(folder / "policy.pt"))


def test_a_missing_or_bad_config_is_refused(tmp_path):
    folder = policy_folder(tmp_path, "noconfig")
    torch.save({"format": "seaair.policy/1", "actor": {}}, folder / "policy.pt")
    refused(folder, str(folder), "config.json")
    (folder / "config.json").write_text("{not json")
    refused(folder, str(folder / "config.json"), "JSON")
    (folder / "config.json").write_text(json.dumps({"algo": "ppo"}))
    refused(folder, "config.json", "ppo")
    empty = policy_folder(tmp_path, "empty", DDPG_CONFIG)
    refused(empty, str(empty), "policy.pt")


def test_weights_that_do_not_fit_are_refused(tmp_path):
    train_ddpg(tmp_path / "run", small_ddpg(), episodes=1)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    config["hyperparameters"]["hidden"] = [32, 32]
    (tmp_path / "run" / "config.json").write_text(json.dumps(config))
    refused(tmp_path / "run", "does not fit", "hidden [32, 32]")


def test_load_policy_and_the_cli_report_a_foreign_checkpoint(tmp_path, capsys):
    folder = policy_folder(tmp_path, "foreign", DDPG_CONFIG)
    torch.save({"weights": torch.ones(2)}, folder / "policy.pt")
    env = isotherm()
    with pytest.raises(CheckpointError, match="policy.pt is not a seaair checkpoint"):
        load_policy(str(folder), env)
    env.close()
    assert cli.main(["eval", "isotherm-paper", "--policy", str(folder), "--episodes", "1", "--set",
                     "duration=5"]) == 2
    err = capsys.readouterr().err
    assert "seaair: error:" in err and str(folder / "policy.pt") in err


# ---- seaair eval --json ----

def seaair(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("seaair")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "seaair"]
    return subprocess.run([*cmd, *args], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          )


def strict_json(text: str) -> dict:
    def no_constants(name: str):
        raise AssertionError(f"not strict JSON: {name}")

    assert text.endswith("\n") and text.count("\n") == 1, repr(text)  # one line: nothing else on stdout
    obj = json.loads(text, parse_constant=no_constants)
    assert isinstance(obj, dict)
    return obj


@pytest.mark.parametrize("scenario, duration, keys", [
    ("isotherm-paper", 30, ["cross_track_mean_m", "cross_track_rms_m", "cross_track_max_m", "acquire_time_s", "laps"]),
    ("rendezvous-paper", 900, ["success_rate", "usvs_read_mean", "uav_energy_wh_mean", "uav_distance_km_mean"]),
])
def test_eval_json_prints_exactly_one_strict_json_object(scenario, duration, keys):
    done = seaair("eval", scenario, "--policy", "contour", "--episodes", "1", "--set", f"duration={duration}",
                  "--json")
    assert done.returncode == 0, done.stderr
    result = strict_json(done.stdout)
    assert result["episodes"] == 1
    for key in keys:
        assert key in result, key
        assert result[key] is None or isinstance(result[key], (int, float)), (key, result[key])


@pytest.mark.parametrize("scenario, algo, duration",
                         [("isotherm-paper", "ddpg", 20), ("rendezvous-paper", "maddpg", 900)])
def test_a_policy_trained_by_the_cli_evaluates_by_the_cli(tmp_path, capsys, scenario, algo, duration):
    out = tmp_path / algo
    assert cli.main(["train", scenario, "--algo", algo, "--episodes", "1", "--out", str(out), "--set",
                     f"duration={duration}", "-q"]) == 0
    capsys.readouterr()
    assert cli.main(["eval", scenario, "--policy", str(out), "--episodes", "1", "--set", f"duration={duration}",
                     "--json"]) == 0
    result = strict_json(capsys.readouterr().out)
    assert result["episodes"] == 1
    assert ("cross_track_mean_m" if algo == "ddpg" else "success_rate") in result
