"""Mission 2's heading controllers: each USV's heading from the contour tracker or a trained mission-1 DDPG
policy (the paper's hybrid: DDPG headings, MADDPG speeds), and the mission settings a controller needs.

A DDPG policy observes the onboard estimator it was trained with, so the mission-2 env must sense the same
way: its estimator and that estimator's settings, and the heading range its actions are scaled by, come with
it (`heading_settings`). Settings that describe the mission rather than the sensing (the tolerance, the
rewards, the observation of the speed agents) stay the scenario's, and so does the decision period: the
shipped isotherm-eddy-ddpg decided every 60 s in training and steers rendezvous-eddy's 120 s decisions (README,
"Mission 2's headings"). Only what the policy's config records comes with it: a value its training scenario
fixed in its own file (isotherm-eddy's filter_tau) is the mission-2 scenario's to match.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from .baselines.contour import ContourTracker
from .checkpoint import CheckpointError, load_policy_files, policy_folder, read_config, trained_settings

# the trained mission settings that shape a heading controller's observation and action
HEADING_KEYS = ("estimator", "ekf_q", "ekf_q_omega", "filter_tau", "heading_range_deg", "T_scale")

__all__ = ["HEADING_KEYS", "heading_controller", "heading_settings"]


def _ddpg_folder(spec: str) -> tuple[Path, dict[str, Any]]:
    folder = policy_folder(spec)
    if folder is None:
        raise ValueError(f"heading controller {spec!r}: use contour or a trained DDPG policy folder or name")
    config = read_config(folder)
    if config["algo"] != "ddpg":
        raise CheckpointError(f"heading controller {spec!r}: a {config['algo']} policy; expected a mission-1 "
                              f"DDPG policy or contour")
    return folder, config


def heading_controller(spec: str) -> Any:
    """The USVs' mission-1 heading controller: the contour tracker or a trained DDPG policy."""
    if spec == "contour":
        return ContourTracker()
    from .ddpg import DDPGPolicy

    folder, _ = _ddpg_folder(spec)
    state, config = load_policy_files(folder)
    return DDPGPolicy.from_checkpoint(state, config, folder)


def heading_settings(spec: str) -> dict[str, Any]:
    """The mission settings the heading controller `spec` was trained with and needs to act (none for the
    contour tracker, which reads the scenario's own filter)."""
    if spec == "contour":
        return {}
    trained = trained_settings(_ddpg_folder(spec)[1])
    return {k: trained[k] for k in HEADING_KEYS if k in trained}
