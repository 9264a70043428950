"""``geomanip demo --solver-only`` solves the knife stage and writes a picture offscreen."""

from __future__ import annotations

import json

from geomanip.cli import main


def test_solver_demo_writes_picture_and_costs(tmp_path) -> None:
    assert main(["demo", "--solver-only", "--out", str(tmp_path)]) == 0
    png = tmp_path / "solver" / "solver_demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    summary = json.loads((tmp_path / "solver" / "solver_demo.json").read_text())
    assert summary["satisfied"] is True and len(summary["costs"]) == 3
    assert all(summary["costs"][k] < summary["tolerances"][k] for k in summary["costs"])


def test_demo_program_is_the_benchmark_knife_stage() -> None:
    """The demo parses the paper's text form; it must be the stage the solver benchmark times."""
    from geomanip.bench.solver_problems import knife_above_carrot_stage
    from geomanip.commands.demo import KNIFE_PROGRAM
    from geomanip.program.text import parse_program

    assert parse_program(KNIFE_PROGRAM).stages == (knife_above_carrot_stage(),)


def test_demo_episode_runs_with_the_run_commands_defaults(tmp_path) -> None:
    """`geomanip demo` (what `make demo` runs) records the MetaWorld episode with a video: its
    episode arguments come from the run command's own parser, so no run flag is missing."""
    assert main(["demo", "--out", str(tmp_path)]) == 0
    episode = tmp_path / "metaworld-basketball-seed0"
    doc = json.loads((episode / "result.json").read_text())
    assert doc["success"] is True and doc["protocol"]["self_calibrate"] is True
    assert (episode / "video.mp4").stat().st_size > 10_000
