"""geomanip.constraints."""
