"""The MetaWorld benchmark runner: resume, parallel workers, crash rows, summary maths."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from geomanip.bench.metaworld_runner import (
    BenchProtocol,
    EpisodeSpec,
    default_episode,
    journal_path,
    markdown_table,
    parse_seeds,
    row_key,
    run_benchmark,
    summarize,
)
from geomanip.errors import ConfigError


class Interrupted(BaseException):
    """Stands in for Ctrl-C / a killed run (not an ``Exception``, so not an error row)."""


def fake_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Deterministic fake: even seeds succeed; seed 3 crashes; records its process id."""
    if spec.seed == 3:
        raise RuntimeError("boom on seed 3")
    return {"success": spec.seed % 2 == 0, "steps": 10 + spec.seed, "wall_s": 0.01,
            "replans": 0, "pid": os.getpid()}


def interrupting_episode(spec: EpisodeSpec) -> dict[str, Any]:
    if spec.kind == "geomanip" and spec.seed == 1:
        raise Interrupted()
    return fake_episode(spec)


def dying_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Kills its worker process outright on seed 2."""
    if spec.seed == 2 and spec.kind == "geomanip":
        os._exit(13)
    return fake_episode(spec)


def _rows(out: Path) -> list[dict[str, Any]]:
    return json.loads(out.read_text())["rows"]


def test_parse_seeds_ranges_and_lists() -> None:
    """'0-24' is 25 seeds; lists and ranges combine without duplicates."""
    assert parse_seeds("0-24") == tuple(range(25))
    assert parse_seeds("0,3,5-7,3") == (0, 3, 5, 6, 7)
    with pytest.raises(ConfigError, match="0-24"):
        parse_seeds("a-b")


def test_crash_becomes_error_row_and_run_continues(tmp_path: Path) -> None:
    """An episode that raises is an error row; every other episode still runs."""
    proto = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0, 1, 2, 3, 4),
                          expert=False)
    out = tmp_path / "r.json"
    res = run_benchmark(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    rows = _rows(out)
    assert len(rows) == 5 and res.ran == 5
    errors = [r for r in rows if r["error"]]
    assert [r["seed"] for r in errors] == [3]
    assert "boom on seed 3" in errors[0]["error"] and errors[0]["success"] is False
    assert res.summary["errors"] == 1
    assert res.summary["mean_success"] == pytest.approx(3 / 5)


def test_resume_after_interrupt_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    """An interrupted run keeps what finished; a re-run does only the rest, once each."""
    proto = BenchProtocol(tasks=("basketball", "hammer"), cameras=("corner", "corner2"),
                          seeds=(0, 1, 2), expert=True)
    out = tmp_path / "r.json"
    with pytest.raises(Interrupted):
        run_benchmark(proto, out, workers=1, episode_fn=interrupting_episode, progress=False)
    first = _rows(out)
    assert 0 < len(first) < 6 + 12  # experts done, some episodes done, interrupted midway
    res = run_benchmark(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    rows = _rows(out)
    keys = [row_key(r) for r in rows]
    assert len(keys) == len(set(keys)) == 6 + 12
    assert res.skipped == len(first) and res.ran == 18 - len(first)
    # Rows recorded before the interruption are kept as they were.
    before = {row_key(r): r for r in first}
    after = {row_key(r): r for r in rows}
    assert all(after[k] == v for k, v in before.items())
    # A third run has nothing to do.
    res3 = run_benchmark(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    assert res3.ran == 0 and len(_rows(out)) == 18
    # A finished run leaves no journal: every row is in the result file.
    assert not journal_path(out).exists()


def test_a_killed_run_resumes_from_its_journal(tmp_path: Path) -> None:
    """A run killed before writing its result file (only the journal survives, with a torn
    last line) resumes from the journal: nothing lost, nothing duplicated."""
    proto = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0, 1, 2, 4),
                          expert=False)
    out = tmp_path / "r.json"
    run_benchmark(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    rows = _rows(out)
    out.unlink()  # as if the result file had never been written
    jpath = journal_path(out)
    jpath.write_text("".join(json.dumps(r) + "\n" for r in rows[:2]) + '{"kind": "geo')
    res = run_benchmark(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    assert res.skipped == 2 and res.ran == 2
    keys = [row_key(r) for r in _rows(out)]
    assert len(keys) == len(set(keys)) == 4


def test_two_workers_run_in_separate_processes(tmp_path: Path) -> None:
    """With 2 workers the episodes run in spawned processes (not ours), results complete."""
    proto = BenchProtocol(tasks=("basketball",), cameras=("corner", "corner3"),
                          seeds=(0, 1, 2, 3), expert=False)
    out = tmp_path / "r.json"
    md = tmp_path / "r.md"
    res = run_benchmark(proto, out, workers=2, episode_fn=fake_episode, progress=False,
                        markdown=md)
    rows = _rows(out)
    assert len(rows) == 8 and res.summary["errors"] == 2
    pids = {r["pid"] for r in rows if not r["error"]}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert "| basketball |" in md.read_text()


def test_dead_worker_is_recorded_and_the_rest_finish(tmp_path: Path) -> None:
    """A worker killed mid-episode breaks its pool; the pool is rebuilt, the episode becomes an
    error row after its retries, and all others are recorded."""
    proto = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0, 1, 2, 4, 5),
                          expert=False)
    out = tmp_path / "r.json"
    run_benchmark(proto, out, workers=2, episode_fn=dying_episode, progress=False)
    rows = {r["seed"]: r for r in _rows(out)}
    assert sorted(rows) == [0, 1, 2, 4, 5]
    assert "died" in rows[2]["error"]
    assert all(rows[s]["error"] is None for s in (0, 1, 4, 5))


def test_summary_is_mean_over_task_camera_cells() -> None:
    """mean_success averages cells (task × camera), per_task averages a task's cameras, and the
    best camera is the argmax of its cells."""
    rows = []
    rates = {("a", "c1"): [1, 1, 1, 1], ("a", "c2"): [1, 0, 0, 0], ("b", "c1"): [0, 0, 0, 0],
             ("b", "c2"): [1, 1, 0, 0]}
    for (t, c), succ in rates.items():
        rows += [{"kind": "geomanip", "task": t, "camera": c, "seed": s, "success": bool(v),
                  "wall_s": 1.0 + s, "error": None} for s, v in enumerate(succ)]
    rows += [{"kind": "expert", "task": t, "camera": None, "seed": s, "success": True,
              "wall_s": 0.25, "error": None} for t in "ab" for s in range(4)]
    proto = BenchProtocol(tasks=("a", "b"), cameras=("c1", "c2"), seeds=(0, 1, 2, 3))
    s = summarize(rows, proto, {"cpu_count": 2})
    assert s["mean_success"] == pytest.approx((1 + 0.25 + 0 + 0.5) / 4)
    assert s["per_task"] == {"a": pytest.approx(0.625), "b": pytest.approx(0.25)}
    assert s["best_camera_per_task"] == {"a": "c1", "b": "c2"}
    assert s["median_episode_wall_s"] == pytest.approx(2.5)
    assert s["expert_median_episode_wall_s"] == pytest.approx(0.25)
    assert s["protocol"]["cameras"] == ["c1", "c2"] and s["episodes"] == 16


def test_markdown_lists_paper_baselines() -> None:
    """The Markdown table carries the paper's overall numbers beside ours."""
    proto = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0,))
    rows = [{"kind": "geomanip", "task": "basketball", "camera": "corner", "seed": 0,
             "success": True, "wall_s": 1.0, "error": None}]
    md = markdown_table(summarize(rows, proto, {}))
    assert "| AVDC |" in md and "38.0" in md and "71.1" in md and "100.0" in md


def test_resume_with_real_metaworld_episodes(tmp_path: Path) -> None:
    """Resume over real episodes (GeoManip and the scripted expert): the first run's rows
    survive bit-for-bit and the second run adds only the new seed's two rows."""
    out = tmp_path / "r.json"
    p1 = BenchProtocol(tasks=("button-press-topdown",), cameras=("corner",), seeds=(0,),
                       image_size=(240, 180))
    run_benchmark(p1, out, workers=1, episode_fn=default_episode, progress=False)
    first = {row_key(r): r for r in _rows(out)}
    assert len(first) == 2 and all(r["success"] for r in first.values())
    assert {r["kind"] for r in first.values()} == {"geomanip", "expert"}
    p2 = BenchProtocol(tasks=("button-press-topdown",), cameras=("corner",), seeds=(0, 1),
                       image_size=(240, 180))
    res = run_benchmark(p2, out, workers=1, episode_fn=default_episode, progress=False)
    rows = {row_key(r): r for r in _rows(out)}
    assert res.ran == 2 and len(rows) == 4
    assert all(rows[k] == v for k, v in first.items())
