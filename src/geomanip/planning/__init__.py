"""geomanip.planning."""
