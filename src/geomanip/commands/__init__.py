"""geomanip.commands."""
