"""seaair agents: controllers for the missions (classical baselines and, with torch, DDPG / MADDPG)."""
