"""The agent session end to end, without a browser: real MuJoCo scenes, the real openai client
over HTTP to a local scripted :class:`~geomanip.bench.answer_server.AnswerServer`.

Each feature of the web page is a session method; these tests check what each one changes
(and what it must not change) before the browser tests check that the page shows it.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.agent.session import AgentSession, SessionConfig
from geomanip.bench.answer_server import AnswerServer
from geomanip.errors import AgentError, ConfigError
from geomanip.llm.config import LLMConfig
from geomanip.program.text import parse_program
from tests.agent.programs import (
    BASKETBALL,
    BY_5,
    BY_10,
    BY_20,
    CODE_PROGRAM,
    COST_CODE,
    LONG_COMMAND,
    LONG_PROGRAM,
    OUT_OF_REACH,
)

pytestmark = pytest.mark.timeout(180)


def _goal_z(session: AgentSession, stage: int) -> float:
    assert session.preview is not None
    return float(session.preview.stages[stage - 1].goal.translation[2])


@pytest.fixture(scope="module")
def offline(tmp_path_factory: pytest.TempPathFactory) -> Iterator[AgentSession]:
    s = AgentSession(SessionConfig(runs_root=tmp_path_factory.mktemp("runs")))
    s.load_scene("metaworld", "basketball", seed=0)
    yield s
    s.close()


@pytest.fixture(scope="module")
def server() -> Iterator[AnswerServer]:
    answers = {
        "chat": [BY_20, "Lowered it.\n\n```\n" + BY_10 + "```\n"],
        "long": "```\n" + LONG_PROGRAM + "```",
        "failure": [OUT_OF_REACH, "The goal was out of reach; lower it.\n" + BASKETBALL],
        "demo": [BY_20, BASKETBALL],
        "code": [CODE_PROGRAM, COST_CODE],
    }
    with AnswerServer(answers) as s:
        yield s


def _model_session(server: AnswerServer, model: str, root: Path, **kw: object) -> AgentSession:
    llm = LLMConfig(base_url=server.base_url, model=model, api_key_env="",
                    cache_dir=root / "cache", max_retries=0, timeout_s=20, repair_attempts=2)
    return AgentSession(SessionConfig(runs_root=root / "runs", llm=llm, **kw))  # type: ignore[arg-type]


# ------------------------------------------------------------------ offline


def test_before_a_scene_every_action_says_what_to_do_first(tmp_path: Path) -> None:
    s = AgentSession(SessionConfig(runs_root=tmp_path))
    for call in (lambda: s.plan("put the ball in"), s.run, lambda: s.collect([0])):
        with pytest.raises(AgentError, match="no scene is loaded"):
            call()
    with pytest.raises(AgentError, match="no run"):
        s.diagnose()
    s.close()
    s.close()  # idempotent
    with pytest.raises(AgentError, match="closed"):
        s.load_scene("metaworld", "basketball")


def test_a_bad_scene_name_lists_the_valid_ones(tmp_path: Path) -> None:
    s = AgentSession(SessionConfig(runs_root=tmp_path))
    with pytest.raises(ConfigError, match="basketball"):
        s.load_scene("metaworld", "basketbal")
    with pytest.raises(ConfigError, match="metaworld"):
        s.load_scene("robosuite", "lift")
    s.close()


def test_code_modes_need_a_model() -> None:
    with pytest.raises(ConfigError, match="endpoint"):
        SessionConfig(cost_mode="auto")
    with pytest.raises(ConfigError, match="typed, auto, code"):
        SessionConfig(cost_mode="magic")


def test_offline_plan_is_the_library_program_and_a_model_feature_says_how_to_get_one(
        offline: AgentSession) -> None:
    rev = offline.plan("")
    assert rev.source == "plan" and rev.program == parse_program(BASKETBALL)
    assert offline.preview is not None and len(offline.preview.stages) == 4
    assert not offline.has_model
    with pytest.raises(AgentError, match="--endpoint"):
        offline.chat("the height is too large")


def test_an_edit_re_solves_only_what_changed_and_moves_the_goal(offline: AgentSession) -> None:
    offline.plan("")
    z5 = _goal_z(offline, 3)
    edit = offline.edit(BASKETBALL.replace("by 5 cm", "by 15 cm"))
    assert edit.applied and edit.validation.ok
    assert edit.diff.changed_stages == (3,)
    assert edit.preview is not None
    assert 1 not in edit.preview.resolved and 2 not in edit.preview.resolved
    assert 3 in edit.preview.resolved
    assert edit.preview.stages[0].reused and edit.preview.stages[1].reused
    assert _goal_z(offline, 3) - z5 == pytest.approx(0.10, abs=0.01)
    assert all(t.satisfied for t in edit.preview.stages[2].terms)


def test_an_invalid_edit_is_refused_at_its_line_and_the_program_stays(offline: AgentSession) -> None:
    offline.plan("")
    before = offline.program_text
    lines = BASKETBALL.splitlines()
    bad_line = next(i for i, ln in enumerate(lines) if BY_5 in ln)
    lines[bad_line] = lines[bad_line].replace("directly above", "hovering magically over")
    edit = offline.edit("\n".join(lines) + "\n")
    assert not edit.applied and not edit.validation.ok
    assert any(i.line == bad_line + 1 for i in edit.validation.issues)
    assert offline.program_text == before and edit.text == before


def test_run_writes_the_run_directory_and_its_archive(offline: AgentSession) -> None:
    offline.plan("")
    out = offline.run()
    assert out.success, out.summary
    assert (out.run_dir / "result.json").is_file() and out.video is not None and out.video.is_file()
    assert json.loads((out.run_dir / "result.json").read_text())["success"] is True
    names = zipfile.ZipFile(out.archive).namelist()
    assert any(n.endswith("result.json") for n in names)
    assert offline.diagnose().failure == "success"
    assert (offline.dir / "history.jsonl").is_file()


def test_a_failure_is_diagnosed_the_proposal_waits_for_accept_and_then_succeeds(
        offline: AgentSession) -> None:
    offline.edit(OUT_OF_REACH)
    failed = offline.run()
    assert not failed.success
    diagnosis = offline.diagnose()
    assert diagnosis.failure == "unreachable" and diagnosis.stage == 3
    assert diagnosis.proposal is not None and not diagnosis.diff.empty
    assert offline.program_text == OUT_OF_REACH  # a proposal is not applied by itself
    edit = offline.accept(diagnosis.proposal)
    assert edit.applied and offline.program_text == diagnosis.proposal
    assert offline.run().success


def test_two_sessions_hold_their_own_scenes(tmp_path: Path, offline: AgentSession) -> None:
    other = AgentSession(SessionConfig(runs_root=tmp_path))
    try:
        other.load_scene("metaworld", "button-press", seed=1)
        other.plan("")
        offline.plan("")
        assert other.scene.env is not offline.scene.env
        assert other.scene.worker is not offline.scene.worker
        assert other.program_text != offline.program_text
        offline.edit(BASKETBALL.replace("by 5 cm", "by 12 cm"))
        assert "12 cm" not in other.program_text
        assert other.run().success
        assert other.dir != offline.dir
    finally:
        other.close()


def test_collect_writes_a_dataset(offline: AgentSession) -> None:
    offline.plan("")
    archive = offline.collect([0, 1])
    assert archive.is_file()
    index = json.loads((archive.with_suffix("") / "dataset.json").read_text())
    assert index["episodes"] == 2 and [r["seed"] for r in index["rows"]] == [0, 1]
    assert index["program"] == offline.program_text


# ------------------------------------------------------------------ with a model


def test_chat_revises_the_program_and_only_the_changed_stage_is_re_solved(
        server: AnswerServer, tmp_path: Path) -> None:
    s = _model_session(server, "chat", tmp_path)
    try:
        s.load_scene("metaworld", "basketball", seed=0)
        s.plan("put the basketball into the hoop")
        z20 = _goal_z(s, 3)
        rev = s.chat("the height is too large")
        assert rev.diff.changed_stages == (3,)
        (change,) = rev.diff.changes
        assert change.old.endswith("by 20 cm") and change.new.endswith("by 10 cm")
        assert s.last_edit is not None and s.last_edit.preview is not None
        assert 3 in s.last_edit.preview.resolved and 1 not in s.last_edit.preview.resolved
        assert z20 - _goal_z(s, 3) == pytest.approx(0.10, abs=0.01)
        body = server.bodies["chat"][-1]
        sent = json.dumps(body)
        assert "the height is too large" in sent and "by 20 cm" in sent
    finally:
        s.close()


def test_a_long_command_becomes_one_program_with_a_loop_and_runs_to_the_end(
        server: AnswerServer, tmp_path: Path) -> None:
    s = _model_session(server, "long", tmp_path)
    try:
        s.load_scene("metaworld", "basketball", seed=0)
        rev = s.plan(LONG_COMMAND)
        assert len(rev.program.stages) == 5 and rev.program.stages[2].flow is not None
        assert s.preview is not None and len(s.preview.stages) == 5
        out = s.run()
        assert out.success, out.summary
        visits = [v["stage"] for v in out.result["flow"]]
        assert visits.count(2) == 2 and visits.count(3) == 2  # the loop ran twice
    finally:
        s.close()


def test_learning_from_failure_sends_the_record_and_frames(server: AnswerServer,
                                                           tmp_path: Path) -> None:
    s = _model_session(server, "failure", tmp_path)
    try:
        s.load_scene("metaworld", "basketball", seed=0)
        s.plan("put the basketball into the hoop")
        assert not s.run().success
        rev = s.ask_failure("why did it not drop the ball into the hoop?")
        assert rev.source == "failure" and rev.diff.changed_stages == (3,)
        body = json.dumps(server.bodies["failure"][-1])
        assert "why did it not drop the ball" in body and "image_url" in body
        assert s.run().success
    finally:
        s.close()


def test_learning_from_a_demonstration_uses_the_recorded_video(server: AnswerServer,
                                                               tmp_path: Path) -> None:
    s = _model_session(server, "demo", tmp_path)
    try:
        s.load_scene("metaworld", "basketball", seed=0)
        s.plan("put the basketball into the hoop")
        with pytest.raises(AgentError, match="upload a video"):
            s.learn_demo("do it like this")
        recorded = s.run()
        assert recorded.video is not None
        rev = s.learn_demo("do it like in the video", video=recorded.video)
        assert rev.source == "demo" and not rev.diff.empty
        body = server.bodies["demo"][-1]
        frames = sum(1 for m in body["messages"] if isinstance(m["content"], list)
                     for p in m["content"] if p.get("type") == "image_url")
        assert frames == s.config.demo_frames
    finally:
        s.close()


def test_code_mode_shows_the_model_written_cost_and_solves_it(server: AnswerServer,
                                                              tmp_path: Path) -> None:
    s = _model_session(server, "code", tmp_path, cost_mode="auto")
    try:
        s.load_scene("metaworld", "basketball", seed=0)
        s.plan("put the basketball into the hoop")
        assert s.preview is not None
        stage3 = s.preview.stages[2]
        assert stage3.error is None, stage3.error
        (term,) = stage3.terms
        assert term.code is not None and "def stage_3_subgoal_constraint1" in term.code
        assert term.satisfied
        ball = s.preview.stages[2].goal.translation
        assert np.all(np.isfinite(ball))
    finally:
        s.close()
