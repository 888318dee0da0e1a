"""What the learners save to resume training exactly (agents/train.py writes it to training_state.pt), in one
place for the algorithms that keep the same parts."""
from __future__ import annotations

from typing import Any


class LearnerState:
    """A learner's state: its algorithm's (`self.algo`) and the environment steps it has taken."""

    algo: Any
    steps: int

    def policy_state(self) -> dict[str, Any]:
        return self.algo.policy_state()

    def training_state(self) -> dict[str, Any]:
        return {**self.algo.training_state(), "steps": self.steps}

    def load_training_state(self, state: dict[str, Any]) -> None:
        self.algo.load_training_state(state)
        self.steps = int(state["steps"])


class SubPolicyState:
    """The state of an algorithm with K sub-policies (MADDPG, the shared learner): per sub-policy its networks,
    targets, actor and critic optimizers and replay; the update count; numpy's and torch's generators."""

    # checkpoints written before the torch generator was saved resume without it (MADDPG's may be that old)
    TORCH_RNG_OPTIONAL = False
    nets: list[Any]
    targets: list[Any]
    actor_opts: list[Any]
    critic_opts: list[Any]
    buffers: list[Any]
    updates: int
    rng: Any
    gen: Any

    def policy_state(self) -> dict[str, Any]:
        return {"nets": [m.state_dict() for m in self.nets]}

    def training_state(self) -> dict[str, Any]:
        return {"nets": [m.state_dict() for m in self.nets], "targets": [t.state_dict() for t in self.targets],
                "actor_opts": [o.state_dict() for o in self.actor_opts],
                "critic_opts": [o.state_dict() for o in self.critic_opts],
                "buffers": [b.state_dict() for b in self.buffers], "updates": self.updates,
                "rng": self.rng.bit_generator.state, "torch_rng": self.gen.get_state()}

    def load_training_state(self, s: dict[str, Any]) -> None:
        for mods, states in ((self.nets, s["nets"]), (self.targets, s["targets"]), (self.actor_opts, s["actor_opts"]),
                             (self.critic_opts, s["critic_opts"]), (self.buffers, s["buffers"])):
            for m, ms in zip(mods, states):
                m.load_state_dict(ms)
        self.updates = int(s["updates"])
        self.rng.bit_generator.state = s["rng"]
        if not self.TORCH_RNG_OPTIONAL or "torch_rng" in s:
            self.gen.set_state(s["torch_rng"])
