"""The model-driven features in a real browser, answered over HTTP by the scripted local
OpenAI-compatible server (each test sets the next answer, then clicks): on-the-fly adaptation
by chat, learning from a failure, long-horizon planning, learning from a demonstration."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from tests.agent.programs import LONG_COMMAND, LONG_PROGRAM
from tests.web.conftest import MODEL, AgentPage

ROOT = Path(__file__).resolve().parents[2]
BUTTON = (ROOT / "programs" / "metaworld" / "button-press.txt").read_text()
BY_4 = BUTTON.replace("by 8 cm", "by 4 cm")
OUT_OF_REACH = BUTTON.replace("by 8 cm", "by 60 cm")


def _say(answers: Any, text: str) -> int:
    """The scripted model's next answer (every request until the next call); returns how
    many requests it has served so far."""
    answers.answers[MODEL] = text
    return len(answers.bodies.get(MODEL, []))


def _sent(answers: Any, since: int) -> str:
    bodies = answers.bodies.get(MODEL, [])[since:]
    assert bodies, "the page sent the model nothing"
    return json.dumps(bodies)


def _run_dir(ap: AgentPage) -> Path:
    m = re.search(r"run directory: (\S+)", ap.text("run-summary"))
    assert m, ap.text("run-summary")
    return Path(m.group(1))


def test_chat_turn_revises_the_program_and_shows_the_diff(model_page: AgentPage,
                                                          answers: Any) -> None:
    """"The distance is too large": the model's revision (8 → 4 cm) is current, its diff is in
    the chat and the diff box, stage 2's pose moves 4 cm, stage 1 is reused."""
    ap = model_page
    ap.load_scene("button-press", seed=0)
    _say(answers, BUTTON)
    assert ap.plan().startswith("planned 3 stages by the model")
    before = ap.poses()
    since = _say(answers, "Closer it is.\n\n```\n" + BY_4 + "```\n")
    ap.fill("chat-input", "the distance to the button is too large")
    status = ap.click("chat-send")
    assert status == "the model revised the program", status
    sent = _sent(answers, since)
    assert "the distance to the button is too large" in sent and "by 8 cm" in sent
    assert "by 4 cm" in ap.program()
    chat = ap.page.locator("#chatbot").inner_text()
    assert "the distance to the button is too large" in chat and "by 4 cm" in chat
    diff = ap.text("diff")
    assert "changes (chat), stages 2" in diff and "- sub-goal:" in diff and "by 4 cm" in diff
    moved = max(abs(a - b) for a, b in zip(ap.poses()[2], before[2], strict=True))
    assert moved == pytest.approx(0.04, abs=0.005)
    solve = {r[0]: r[5] for r in ap.table("stage-table")}
    assert solve["1"] == "reused" and solve["2"] == "solved now", solve


def test_learning_from_failure_with_the_model_then_re_run(model_page: AgentPage,
                                                           answers: Any) -> None:
    """A failed run's record and frames go to the model with the question; the revision is
    shown as a diff and the re-run succeeds."""
    ap = model_page
    ap.load_scene("button-press", seed=0)
    _say(answers, OUT_OF_REACH)
    ap.plan()
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: failed")
    since = _say(answers, "The goal was out of reach.\n```\n" + BUTTON + "```")
    ap.fill("ask-input", "why did it not press the button?")
    assert "from the failed run" in ap.click("ask")
    sent = _sent(answers, since)
    assert "why did it not press the button?" in sent and "image_url" in sent
    assert "from the failure" in ap.text("diff") and "by 8 cm" in ap.program()
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: success")


def test_long_horizon_command_runs_every_stage_with_its_loop(model_page: AgentPage,
                                                             answers: Any) -> None:
    """Several sentences → one program of five stages with a loop, listed stage by stage
    (table, poses, stage selector) and run to the end: the loop's stages ran twice."""
    ap = model_page
    ap.load_scene("basketball", seed=0)
    since = _say(answers, "```\n" + LONG_PROGRAM + "```")
    assert ap.plan(LONG_COMMAND).startswith("planned 5 stages by the model")
    assert "Raise it and lower it twice" in _sent(answers, since)
    assert [r[0] for r in ap.table("stage-table")] == ["1", "2", "3", "4", "5"]
    assert sorted(ap.poses()) == [1, 2, 3, 4, 5]
    ap.page.locator("#stage-pick input").click()
    options = ap.page.locator("#stage-pick li[role=option]").all_inner_texts()
    assert len(options) == 6 and "5: release the basketball" in options[-1], options
    ap.pick("stage-pick", "3:")
    ap.wait_until(lambda: {r[0] for r in ap.table("term-table")} == {"3"}, "stage 3's terms")
    assert ap.click("run", timeout_ms=180_000).startswith("run finished: success")
    result = json.loads((_run_dir(ap) / "result.json").read_text())
    visits = [v["stage"] for v in result["flow"]]
    assert visits.count(2) == 2 and visits.count(3) == 2 and 4 in visits, visits


def test_follow_a_recorded_demonstration(model_page: AgentPage, answers: Any) -> None:
    """A recorded episode video of ours is uploaded; its frames go to the model with the
    request; the revision is shown and runs."""
    ap = model_page
    ap.load_scene("button-press", seed=0)
    _say(answers, BUTTON)
    ap.plan()
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: success")
    video = _run_dir(ap) / "video.mp4"
    assert video.is_file()
    ap.upload("demo-video", video)
    since = _say(answers, "Like the demonstration.\n```\n" + BY_4 + "```")
    ap.fill("demo-request", "press it the way the video does")
    assert "from video.mp4" in ap.click("demo")
    sent = _sent(answers, since)
    assert "press it the way the video does" in sent and sent.count("image_url") >= 2
    assert "from the demonstration" in ap.text("diff") and "by 4 cm" in ap.program()
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: success")
