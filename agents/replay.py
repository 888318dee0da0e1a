"""Experience replay: a fixed-size ring buffer of transitions in numpy, sampled with its own seeded RNG.

`terminated` marks transitions after which there is no future (no bootstrap); a truncated episode is
stored as not terminated, so its last value is fully bootstrapped."""
from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    def __init__(self, capacity: int, fields: dict[str, tuple[int, ...]], seed: int = 0):
        self.capacity = int(capacity)
        self.data = {k: np.zeros((self.capacity, *shape), dtype=np.float32) for k, shape in fields.items()}
        self.size = 0
        self.pos = 0
        self.rng = np.random.default_rng(seed)

    def add(self, **values: np.ndarray | float) -> None:
        for k, arr in self.data.items():
            arr[self.pos] = values[k]
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        idx = self.rng.integers(0, self.size, size=batch_size)
        return {k: v[idx] for k, v in self.data.items()}

    def __len__(self) -> int:
        return self.size

    def state_dict(self) -> dict:
        # tensors, not numpy arrays, so a resume file loads with torch.load(weights_only=True)
        return {"data": {k: torch.from_numpy(v[: self.size].copy()) for k, v in self.data.items()}, "pos": self.pos,
                "size": self.size, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.pos = int(state["size"]), int(state["pos"])
        for k, v in state["data"].items():
            self.data[k][: len(v)] = v.numpy()
        self.rng.bit_generator.state = state["rng"]
