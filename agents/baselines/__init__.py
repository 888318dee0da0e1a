"""Classical baselines run on the same scenarios as the learned controllers, so RL results mean something."""
