"""Policy checkpoints: `policy.pt` (tensors only, loaded with torch.load(weights_only=True)) and
`config.json` (algorithm, preset, hyper-parameters, scenario, the command that made it).

A file that is not a seaair checkpoint is refused with a message saying what it is and what was expected.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

FORMAT = "seaair.policy/1"


class CheckpointError(ValueError):
    pass


def save_policy(folder: Path, state: dict[str, Any], config: dict[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "policy.pt.tmp"
    torch.save({"format": FORMAT, **state}, tmp)
    tmp.replace(folder / "policy.pt")
    from .evaluate import json_safe

    (folder / "config.json").write_text(json.dumps(json_safe(config), indent=2, sort_keys=True, allow_nan=False) + "\n")


def load_policy_files(folder: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    folder = Path(folder)
    pt, cfg = folder / "policy.pt", folder / "config.json"
    if not pt.exists() or not cfg.exists():
        raise CheckpointError(f"{folder} is not a seaair policy: it needs policy.pt and config.json")
    try:
        state = torch.load(pt, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle and zip errors come in many types
        raise CheckpointError(f"{pt} is not a seaair checkpoint (torch.load(weights_only=True) failed: "
                              f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0][:200]})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{pt} is not a seaair checkpoint: format {got!r}, expected {FORMAT!r}")
    try:
        config = json.loads(cfg.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{cfg} is not valid JSON: {exc}") from None
    return state, config


def load_trained_policy(folder: Path, env: Any):
    """The acting policy stored in a folder, for the env it will run in."""
    state, config = load_policy_files(folder)
    algo = config.get("algo")
    if algo == "ddpg":
        from .trained import DDPGPolicy

        return DDPGPolicy.from_checkpoint(state, config, env, folder)
    if algo == "maddpg":
        from .trained import MADDPGPolicy

        return MADDPGPolicy.from_checkpoint(state, config, env, folder)
    raise CheckpointError(f"{folder}/config.json: unknown algo {algo!r} (expected ddpg or maddpg)")
