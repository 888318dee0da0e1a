"""Exploration noise for deterministic policies: Gaussian, and Ornstein-Uhlenbeck (Lillicrap et al.)."""
from __future__ import annotations

import numpy as np


class GaussianNoise:
    def __init__(self, dim: int, sigma: float, rng: np.random.Generator):
        self.dim, self.sigma, self.rng = dim, sigma, rng

    def reset(self) -> None:
        pass

    def __call__(self) -> np.ndarray:
        return self.sigma * self.rng.standard_normal(self.dim)


class OUNoise:
    """dx = theta (mu - x) dt + sigma sqrt(dt) dW: temporally correlated, as the DDPG paper used."""

    def __init__(self, dim: int, sigma: float, rng: np.random.Generator, theta: float = 0.15, dt: float = 1.0):
        self.dim, self.sigma, self.rng, self.theta, self.dt = dim, sigma, rng, theta, dt
        self.x = np.zeros(dim)

    def reset(self) -> None:
        self.x = np.zeros(self.dim)

    def __call__(self) -> np.ndarray:
        self.x += -self.theta * self.x * self.dt + self.sigma * np.sqrt(self.dt) * self.rng.standard_normal(self.dim)
        return self.x.copy()


def make_noise(kind: str, dim: int, sigma: float, rng: np.random.Generator):
    if kind == "gaussian":
        return GaussianNoise(dim, sigma, rng)
    if kind == "ou":
        return OUNoise(dim, sigma, rng)
    raise ValueError(f"exploration noise must be 'gaussian' or 'ou', not {kind!r}")
