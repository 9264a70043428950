"""`geomanip bench sandbox`: jailed and unjailed figures from one run, with their ratio."""

from __future__ import annotations

import json
from pathlib import Path

from geomanip.cli import main


def test_bench_sandbox_writes_both_modes_and_their_ratio(tmp_path: Path) -> None:
    """One start and one batch per mode: positive times for both, ratios of their medians."""
    out = tmp_path / "sandbox.json"
    assert main(["bench", "sandbox", "--repeats", "1", "--batches", "1", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["batch_poses"] == 13
    for mode in ("jailed", "unjailed"):
        assert doc[mode]["start"]["median_ms"] > 0 and doc[mode]["batch"]["median_ms"] > 0
    ratio = doc["ratio_jailed_over_unjailed"]
    assert ratio["start"] == doc["jailed"]["start"]["median_ms"] / doc["unjailed"]["start"]["median_ms"]
    assert doc["before"]["start_ms"] == 170.0
