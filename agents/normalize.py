"""Running observation normalization (Welford), part of a policy's checkpoint."""
from __future__ import annotations

import numpy as np
import torch


class RunningNorm:
    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-4):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = eps
        self.clip = clip

    def update(self, x: np.ndarray) -> None:
        x = np.atleast_2d(x)
        batch_mean, batch_var, n = x.mean(0), x.var(0), x.shape[0]
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def __call__(self, x: np.ndarray | torch.Tensor):
        std = np.sqrt(self.var) + 1e-8
        if isinstance(x, torch.Tensor):
            m = torch.as_tensor(self.mean, dtype=x.dtype)
            s = torch.as_tensor(std, dtype=x.dtype)
            return torch.clamp((x - m) / s, -self.clip, self.clip)
        return np.clip((x - self.mean) / std, -self.clip, self.clip)

    def state_dict(self) -> dict:
        return {"mean": torch.as_tensor(self.mean), "var": torch.as_tensor(self.var),
                "count": torch.tensor(float(self.count), dtype=torch.float64)}  # float32 would round it

    def load_state_dict(self, state: dict) -> None:
        self.mean = state["mean"].numpy().astype(float)
        self.var = state["var"].numpy().astype(float)
        self.count = float(state["count"])
