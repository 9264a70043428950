"""``geomanip run`` and ``geomanip bench metaworld`` with ``--planner llm`` against the local
OpenAI-compatible test server: the program the model wrote is the one that ran, and the
result records where it came from."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from geomanip.cli import main
from tests.llm.server import ScriptedServer
from tests.planning.test_llm_episode import MODEL_ANSWER, TASK

pytestmark = pytest.mark.timeout(180)


def _llm_flags(server: ScriptedServer, cache: Path) -> list[str]:
    return ["--planner", "llm", "--endpoint", server.base_url, "--model", "scripted-vlm",
            "--api-key-env", "", "--cache-dir", str(cache), "--llm-retries", "0"]


def test_run_with_llm_planner_records_the_model_program(tmp_path: Path) -> None:
    out = tmp_path / "episode"
    with ScriptedServer() as server:
        server.push(MODEL_ANSWER)
        status = main(["run", f"metaworld:{TASK}", "--seed", "2", "--camera", "corner",
                       "--out", str(out), *_llm_flags(server, tmp_path / "cache")])
        assert len(server.requests) == 1
    assert status == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["success"] is True
    assert doc["program"]["source"] == "llm"
    assert "make a fist" in doc["program"]["text"], "the model's stage names must be in the record"
    assert any((out / "llm").rglob("*.json")), "the model attempts are recorded in the run folder"


def test_bench_with_llm_planner_plans_each_episode_and_keys_rows_by_planner(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    with ScriptedServer() as server:
        server.push(MODEL_ANSWER, MODEL_ANSWER)
        status = main(["bench", "metaworld", "--tasks", TASK, "--cameras", "corner",
                       "--seeds", "0-1", "--workers", "1", "--no-expert", "--no-progress",
                       "--out", str(out), *_llm_flags(server, tmp_path / "cache")])
        assert len(server.requests) == 2, "one planning request per episode"
    assert status == 0
    doc = json.loads(out.read_text())
    rows = [r for r in doc["rows"] if r["kind"] == "geomanip"]
    assert len(rows) == 2 and all(r["planner"] == "llm" and r["success"] for r in rows)
    assert doc["summary"]["protocol"]["planner"]["name"] == "llm"
    assert doc["summary"]["protocol"]["planner"]["model"] == "scripted-vlm"
