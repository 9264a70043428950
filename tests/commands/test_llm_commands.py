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


# The model's answer with one constraint no typed relation reads and one undecidable flow.
DEGRADABLE_ANSWER = MODEL_ANSWER.replace(
    '    - <"grasp", "">\n',
    '    - <"grasp", "">\n    - <"flow constraints", "the crowd cheers"> (go to stage 1 if not satisfied)\n',
).replace(
    'by 8 centimeters">\n',
    'by 8 centimeters">\n    - <"sub-goal constraints", "the center of the gripper of the robot", '
    '"the center of the button of the red button", "the center of the gripper of the robot '
    'hums a tune near the center of the button of the red button">\n',
)


def test_run_degrades_the_last_answer_and_records_what_was_dropped(tmp_path: Path) -> None:
    """A repeated answer that fails only on one constraint and one flow runs after the repair
    budget without them; result.json lists each under program.dropped with its error."""
    assert DEGRADABLE_ANSWER.count("hums a tune") == 1 and "the crowd cheers" in DEGRADABLE_ANSWER
    out = tmp_path / "episode"
    with ScriptedServer() as server:
        server.push(*[DEGRADABLE_ANSWER] * 2)
        status = main(["run", f"metaworld:{TASK}", "--seed", "2", "--out", str(out),
                       "--repair-attempts", "2", *_llm_flags(server, tmp_path / "cache")])
        assert len(server.requests) == 2
    assert status == 0
    doc = json.loads((out / "result.json").read_text())
    dropped = doc["program"]["dropped"]
    assert sorted((d["stage"], d["kind"]) for d in dropped) == [(1, "flow"), (2, "sub-goal constraint")]
    assert all(set(d) == {"stage", "kind", "text", "error"} and d["error"] for d in dropped)
    assert "hums a tune" not in doc["program"]["text"]
    assert doc["error"] is None and doc["success"] is True


def test_strict_program_refuses_and_result_json_references_the_attempts(tmp_path: Path) -> None:
    """With --strict-program the planner gives up: result.json is still written (success false,
    the error, and the paths of the recorded attempts, each with its refusal), exit status 1."""
    out = tmp_path / "episode"
    with ScriptedServer() as server:
        server.push(*[DEGRADABLE_ANSWER] * 2)
        status = main(["run", f"metaworld:{TASK}", "--seed", "2", "--out", str(out),
                       "--repair-attempts", "2", "--strict-program",
                       *_llm_flags(server, tmp_path / "cache")])
    assert status == 1
    doc = json.loads((out / "result.json").read_text())
    assert doc["success"] is False and "no usable plan after 2 attempt(s)" in doc["error"]
    assert len(doc["llm_attempts"]) == 2
    for path in doc["llm_attempts"]:
        record = json.loads(Path(path).read_text())
        assert record["error"] and "hums a tune" in record["answer"]


def test_run_writes_result_json_when_the_endpoint_is_gone(tmp_path: Path) -> None:
    """No endpoint answering: the planner gives up, and result.json still says why."""
    out = tmp_path / "episode"
    with ScriptedServer() as server:
        flags = _llm_flags(server, tmp_path / "cache")
    status = main(["run", f"metaworld:{TASK}", "--out", str(out), *flags])
    assert status == 1
    doc = json.loads((out / "result.json").read_text())
    assert doc["success"] is False and doc["error"].startswith("LLMError")
