"""geomanip.program."""
