"""geomanip.geometry."""
