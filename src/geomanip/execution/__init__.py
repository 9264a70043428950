"""geomanip.execution."""
