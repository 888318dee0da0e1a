"""Policy checkpoints on disk: a folder with `policy.pt` (tensors only, loaded with
torch.load(weights_only=True)) and `config.json` (algorithm, preset, hyper-parameters, scenario, mission,
the command that made it), and where shipped ones lie (`pretrained/`).

A file that is not a seaair checkpoint is refused with a message that names it and says what was expected.
"""
from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from seaair.orchestrator.envs.settings import WORLD

from .evaluate import json_safe

FORMAT = "seaair.policy/1"
PRETRAINED = Path(__file__).resolve().parent / "pretrained"
ALGOS = ("ddpg", "maddpg", "shared")


class CheckpointError(ValueError):
    pass


def pretrained_names() -> list[str]:
    return sorted(p.name for p in PRETRAINED.iterdir() if (p / "config.json").is_file()) if PRETRAINED.is_dir() else []


def policy_folder(spec: str | Path) -> Path | None:
    """The folder of a trained policy given as a path or a shipped name, or None when there is none."""
    path = Path(spec)
    if path.is_dir():
        return path
    shipped = PRETRAINED / str(spec)
    return shipped if shipped.is_dir() and Path(str(spec)).name == str(spec) else None


def write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """`write(tmp)` writes a hidden temporary beside `path`, which then replaces `path`: a failure (a full
    disk, Ctrl-C) leaves the previous file as it was and no temporary behind."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_policy(folder: Path, state: dict[str, Any], config: dict[str, Any]) -> None:
    """Write policy.pt and config.json, each through a temporary file renamed on success."""
    import torch

    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "policy.pt", lambda tmp: torch.save({"format": FORMAT, **state}, tmp))
    save_config(folder, config)


def save_config(folder: Path, config: dict[str, Any]) -> None:
    """Write config.json (beside a policy.pt) through a temporary file renamed on success."""
    text = json.dumps(json_safe(config), indent=2, sort_keys=True, allow_nan=False) + "\n"
    write_atomic(folder / "config.json", lambda tmp: tmp.write_text(text, encoding="utf-8"))


def read_config(folder: Path) -> dict[str, Any]:
    """config.json of a policy folder, checked for what loading needs; errors name the file."""
    cfg = Path(folder) / "config.json"
    if not cfg.is_file():
        raise CheckpointError(f"{folder} is not a seaair policy: it needs policy.pt and config.json")
    try:
        config = json.loads(cfg.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{cfg}: not valid JSON: {exc}") from None
    if not isinstance(config, dict):
        raise CheckpointError(f"{cfg}: expected a JSON object, got {type(config).__name__}")
    if config.get("algo") not in ALGOS:
        raise CheckpointError(f"{cfg}: key 'algo': expected one of {', '.join(ALGOS)}, got {config.get('algo')!r}")
    hp = config.get("hyperparameters")
    if not isinstance(hp, dict):
        raise CheckpointError(f"{cfg}: key 'hyperparameters': expected an object, got {hp!r}")
    hidden = hp.get("hidden")
    if not (isinstance(hidden, list) and hidden and all(isinstance(h, int) and h > 0 for h in hidden)):
        raise CheckpointError(f"{cfg}: key 'hyperparameters.hidden': expected a list of layer widths, got {hidden!r}")
    if not isinstance(hp.get("env", {}), dict):
        raise CheckpointError(f"{cfg}: key 'hyperparameters.env': expected an object of mission settings")
    return config


def trained_settings(config: dict[str, Any]) -> dict[str, Any]:
    """The mission settings a policy was trained with: its preset's, and `seaair train --set mission.KEY=VALUE`
    (which newer configs hold in both, older ones only in `sets`)."""
    sets = {k.split(".", 1)[1]: v for k, v in (config.get("sets") or {}).items() if k.startswith("mission.")}
    return {**sets, **config["hyperparameters"].get("env", {})}


def acting_settings(config: dict[str, Any]) -> dict[str, Any]:
    """The trained mission settings a policy takes wherever it runs: not the world's (settings.WORLD: the radio
    range, launch time, comms, targets), which come from the scenario it runs in."""
    return {k: v for k, v in trained_settings(config).items() if k not in WORLD}


def load_tensors(path: Path, what: str) -> Any:
    """torch.load(weights_only=True) of a file of ours; one that needs more (pickled code, a foreign file) is
    refused naming the file, never with advice to load it unsafely."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle and zip errors come in many types
        raise CheckpointError(f"{path} is not a {what} that loads safely (torch.load with weights_only=True "
                              f"refused it: {type(exc).__name__}: {_refusal(exc)})") from None


# the paragraphs torch wraps round a weights_only refusal: they advise loading the file unsafely or allowlisting
# what it would call
TORCH_ADVICE = ("Weights only load failed", "Please file an issue", "Check the documentation", "(1)", "(2)")


def _refusal(exc: Exception) -> str:
    """Why torch refused a file (its first sentence), without torch's advice around it."""
    text = str(exc)
    text = text.split("WeightsUnpickler error:", 1)[-1]  # where torch says why, when it does
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    reasons = [line for line in lines if not line.startswith(TORCH_ADVICE)]
    return (reasons or lines or [""])[0].split(". ", 1)[0][:200]


def load_policy_files(folder: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(tensors of policy.pt, config.json) of a policy folder."""

    folder = Path(folder)
    config = read_config(folder)
    pt = folder / "policy.pt"
    if not pt.is_file():
        raise CheckpointError(f"{folder} is not a seaair policy: it needs policy.pt and config.json")
    state = load_tensors(pt, "seaair checkpoint")
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{pt} is not a seaair checkpoint: format {got!r}, expected {FORMAT!r}")
    return state, config
