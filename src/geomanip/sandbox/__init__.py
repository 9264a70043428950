"""geomanip.sandbox."""
