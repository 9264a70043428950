"""geomanip.envs."""
