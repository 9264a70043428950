"""``geomanip bench solver --quick`` runs end to end and writes its JSON and Markdown."""

from __future__ import annotations

import json

from geomanip.cli import main

SUMMARY = ("ours", "baseline_first", "baseline_warm", "ours_path")
STATS = ("median_s", "p95_s", "solved_fraction", "median_final_cost")


def test_quick_bench_writes_results(tmp_path, capsys) -> None:
    out = tmp_path / "res" / "solver.json"
    assert main(["bench", "solver", "--quick", "--no-progress", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["problems"] == 2 and len(data["rows"]) == 2 and data["quick"] is True
    assert "numpy" in data["machine"] and "scipy" in data["machine"]
    for k in SUMMARY:
        assert all(s in data["summary"][k] for s in STATS)
    for k in ("ours", "baseline_first", "baseline_warm"):
        e = data["summary"][k]
        assert e["count"] == 2 and 0.0 <= e["solved_fraction"] <= 1.0 and e["median_s"] > 0
    assert data["summary"]["ours"]["solved_fraction"] == 1.0
    sp = data["summary"]["speedup"]
    assert sp["baseline_first_over_ours_median"] > 1.0
    for r in data["rows"]:
        assert r["known_pose_satisfied"] and r["ours"]["solved"]
    md = out.with_suffix(".md").read_text()
    assert "| ours |" in md and "baseline_first" in md
    assert "wrote" in capsys.readouterr().out
