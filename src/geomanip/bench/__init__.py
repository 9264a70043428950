"""geomanip.bench: benchmark problem generators and runners (importable from an installed package)."""
