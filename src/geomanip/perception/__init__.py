"""geomanip.perception."""
