"""geomanip.solver."""
